"""The compiled executor's hooks of an in-process FMU
(:mod:`toolbox.core.compiled`): whether the C loop can call it, the FMI
calls it makes in its place, and how the block's own bookkeeping and errors
are handed back where the C loop stops. A mixin of
:class:`~toolbox.fmi.block.FmuBlock`.
"""
from __future__ import annotations

import ctypes

#: the compiled loop's code of each buffer type (toolbox/core/c/tb_loop.c; an FMI 2
#: Boolean is an int)
_VTYPE = {"Real": 0, "Float64": 0, "Float32": 1, "Int8": 2, "UInt8": 3, "Int16": 4,
          "UInt16": 5, "Int32": 6, "Integer": 6, "UInt32": 7, "Int64": 8, "Boolean": 9}

__all__ = ["NativeHooks"]


class NativeHooks:
    """The block protocol's ``_native_*`` hooks for an in-process FMU."""

    # (toolbox.core.compiled: the master's loop in C calls the FMI functions
    # through these pointers, with the block's own value references and buffers)
    def _native_ready(self) -> bool:
        """Whether the compiled loop can call this FMU: in process;
        co-simulation, or model exchange with the fixed-step solvers
        (``euler``, ``rk4``) and no discrete inputs (they are set in event
        mode); float, integer and boolean ports (scalars or vectors) of
        every FMI type but UInt64 (whose values a double does not hold)."""
        from toolbox.fmi.block import InProcessFmuBlock  # a subclass may change the C calls

        if type(self) is not InProcessFmuBlock or self._adapter is None or self.recording != "toolbox" \
                or self.input_derivatives:
            return False
        if self.interface == "me" and (self.solver not in ("euler", "rk4") or self._me_discrete):
            return False
        if any(len(p.shape) > 1 for p in (*self.inputs, *self.outputs)):
            return False
        return all(g.access in _VTYPE for g in (*self._in, *self._out))

    def _native_calls(self, what: str) -> list:
        """The FMI calls of ``what`` (``"free"``: the outputs that depend
        on no input; ``"all"``: inputs set first if they feed through, then
        the outputs, those of a ``"free"`` call before it left out;
        ``"advance"``: inputs set unless the evaluation set them, then
        doStep, or for model exchange the solver's steps) as dicts: ``kind``
        (``set``, ``get``, ``step``, ``integrate``), ``fn`` (the function's
        address), ``c`` (the instance), and for set and get the group's
        value references, counts, buffer and port layout, for step the FMI 3
        flags, for integrate the functions (get states, get derivatives,
        set states, set time, get event indicators, completedIntegratorStep
        or None), the state, derivative and event-indicator arrays, the next
        time event's getter, the solver and its substeps; ``call`` names the
        function."""
        ad, v = self._adapter, self.fmi_version
        who = ctypes.addressof(self._who)

        def group(kind, g):
            fn = g.get if kind == "get" else g.set
            # an FMI 2 Boolean is a C int: the loop's int32 type
            vtype = 6 if (v, g.access) == (2, "Boolean") else _VTYPE[g.access]
            return {"kind": kind, "fn": ctypes.cast(fn, ctypes.c_void_p).value, "c": ad.c,
                    "vr": ctypes.addressof(g.vrs), "nvr": g.n, "n": g.nvalues,
                    "buf": ctypes.addressof(g.buf), "vtype": vtype, "who": who,
                    "layout": [(n, size) for n, _, size, _ in g.layout],
                    "call": f"fmi{v}{'Get' if kind == 'get' else 'Set'}{g.access}"}
        if what == "free":
            return [group("get", g) for g in self._out_free]
        if what in ("all", "after free"):
            sets = [group("set", g) for g in self._in] if self._direct else []
            outs = self._out_dep if what == "after free" else self._out
            return sets + [group("get", g) for g in outs]
        sets = [group("set", g) for g in self._in] if self.inputs and not self._direct else []
        if self.interface == "me":
            fns = [self._get_x, self._get_dx, self._set_x, getattr(ad.dll, f"fmi{v}SetTime"),
                   self._get_z]
            me = [ctypes.cast(f, ctypes.c_void_p).value for f in fns]
            me.append(ctypes.cast(getattr(ad.dll, f"fmi{v}CompletedIntegratorStep"),
                                  ctypes.c_void_p).value if self._needs_completed else None)
            return sets + [{"kind": "integrate", "c": ad.c, "call": "integrate", "version": v,
                            "who": who,
                            "me": me, "x": self._x, "dx": self._dx, "z": self._z,
                            "zp": self._zp, "next_event": lambda: self._next_event,
                            "solver": ("euler", "rk4").index(self.solver),
                            "substeps": self.substeps,
                            "calls": {2: f"fmi{v}SetContinuousStates", 3: f"fmi{v}SetTime",
                                      4: f"fmi{v}CompletedIntegratorStep",
                                      5: f"fmi{v}GetContinuousStates",
                                      6: f"fmi{v}{self._dx_name}",
                                      7: f"fmi{v}GetEventIndicators",
                                      8: "non-finite event indicator"}}]
        step = {"kind": "step", "c": ad.c, "call": f"fmi{v}DoStep", "version": v, "who": who}
        if v == 2:
            step["fn"] = ctypes.cast(ad.dll.fmi2DoStep, ctypes.c_void_p).value
        else:
            step["fn"] = ctypes.cast(ad.dll.fmi3DoStep, ctypes.c_void_p).value
            step["flags"] = [ctypes.addressof(b) for b in ad._b[:3]]
            step["last"] = ctypes.addressof(ad._d)
        return sets + [step]

    def _native_resume(self, t: float, inputs_set: bool, last_advance: float) -> None:
        """The block's own bookkeeping as the Python loop leaves it, where
        the compiled loop hands the run back at ``t``."""
        self._inputs_set_at = t if (inputs_set and self._direct) else None
        self._free_cache = (None, None)
        self._t = last_advance

    def _native_status(self, call: str, status: int, t: float, dt: float,
                       detail: dict | None = None) -> None:
        """What the compiled loop stopped on (``status`` of ``call`` in the
        step from ``t`` over ``dt``), as the Python loop reports it: the
        error, or the terminate request (:class:`SimulationTerminated`).
        For model exchange ``detail`` says where the solver was (``at``, its
        time; ``substep``; ``event``: what happened there, when it stopped
        at an event): the event is handled and the step finished here."""
        if call.endswith("DoStep"):
            self._step_done(t, dt, *self._adapter.step_result(status, t, dt))
        elif detail is not None and detail.get("event"):
            self._integrate(t, t + dt, resume=(detail["at"], detail["substep"],
                                               detail["event"]))
        elif call == "non-finite event indicator":
            self._indicators_bad(detail["at"])
        elif detail is not None:          # a model-exchange call: at the solver's time
            self._fail(call, status, detail["at"])
        else:
            self._fail(call, status)

    def _terminate_call(self) -> str:
        return ("fmi2DoStep returned fmi2Discard with fmi2Terminated" if self.fmi_version == 2
                else "fmi3DoStep set terminateSimulation")
