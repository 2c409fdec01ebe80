"""Linearisation of a model-exchange FMU at an operating point.

:func:`linearize_fmu` gives ``dx/dt = A dx + B du``, ``dy = C dx + D du``
of an FMU (FMI 2.0 or 3.0, its model-exchange interface: the states are
what is differentiated) as a python-control ``StateSpace`` with the FMU's
names, from

- the FMU's own directional derivatives (``fmi2GetDirectionalDerivative``,
  ``fmi3GetDirectionalDerivative``) when its description says it provides
  them: one call per column, exact to the FMU's arithmetic; or
- central differences otherwise (or with ``method="differences"``): each
  state and each input moved by ``+-h`` (relative to its size), the
  derivatives and outputs read, and the FMU put back with
  ``get/setFMUstate`` when it can (else by setting the states and inputs
  back, which restores a model without discrete states).

Inputs and outputs are the FMU's real (Float64) ones; integer, Boolean and
string signals are held at their values.
"""
from __future__ import annotations

import ctypes
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.errors import FmuError

__all__ = ["FmuLinearization", "linearize_fmu"]


@dataclass
class FmuLinearization:
    """The result of :func:`linearize_fmu`."""

    ss: Any                  # control.StateSpace (continuous time)
    x0: np.ndarray           # states at the operating point
    u0: np.ndarray           # real inputs
    y0: np.ndarray           # real outputs
    dx0: np.ndarray          # derivatives there (zero at an equilibrium)
    method: str              # how the Jacobians were obtained


def _real_access(version: int) -> str:
    return "Real" if version == 2 else "Float64"


def _provides(md, version: int, path) -> tuple[bool, bool]:
    """(directional derivatives, get/set FMU state) of the ME interface."""
    me = md.modelExchange
    directional = bool(getattr(me, "providesDirectionalDerivative", False))
    state = bool(getattr(me, "canGetAndSetFMUstate", False))
    if version == 3:          # FMPy reads these FMI 3 attributes under other names
        from toolbox.fmi.description import read_xml_attributes

        attrs = read_xml_attributes(path, "ModelExchange")
        directional = attrs.get("providesDirectionalDerivatives", "false") in ("true", "1")
        state = attrs.get("canGetAndSetFMUState", "false") in ("true", "1")
    return directional, state


def linearize_fmu(path: str | Path, *, start: Mapping[str, Any] | None = None,
                  inputs: Mapping[str, Any] | None = None, x=None, t: float = 0.0,
                  method: str = "auto", h: float = 1e-6) -> FmuLinearization:
    """Linearise the model-exchange FMU ``path`` after initialisation at time
    ``t`` with the start values ``start`` and the input values ``inputs``
    (others at their defaults), at the continuous states ``x`` (default:
    the states after initialisation). ``method``: ``"auto"`` (directional
    derivatives if provided, else differences), ``"directional"`` or
    ``"differences"``."""
    import control

    from toolbox.fmi import FmuBlock

    if method not in ("auto", "directional", "differences"):
        raise ValueError(f"linearize_fmu: method {method!r}: use 'auto', 'directional' or "
                         "'differences'")
    from toolbox.fmi.description import read_description

    if read_description(path).modelExchange is None:
        raise FmuError(f"FMU '{path}' is co-simulation only: linearize_fmu needs the "
                       "model-exchange interface (its continuous states and derivatives); "
                       "export the model for model exchange, or linearise its source model",
                       path=path)
    blk = FmuBlock(path, "linearize", interface="me", start=start)
    try:
        version = blk.fmi_version
        directional, has_state = _provides(blk.model_description, version, blk.path)
        if method == "directional" and not directional:
            raise FmuError(f"FMU '{path}' does not provide directional derivatives (its "
                           "description does not say so): use method='differences'", path=path)
        use_dd = directional and method != "differences"
        blk._start(t)
        u = {**blk._input_defaults(), **dict(inputs or {})}
        unknown = set(inputs or {}) - {p.name for p in blk.inputs}
        if unknown:
            raise FmuError(f"FMU '{path}' has no input '{sorted(unknown)[0]}'; its inputs: "
                           f"{', '.join(p.name for p in blk.inputs) or 'none'}", path=path)
        blk._set_groups(blk._in, u)
        if x is not None:
            x = np.asarray(x, float).ravel()
            if x.size != blk._nx:
                raise FmuError(f"FMU '{path}' has {blk._nx} continuous states; x has {x.size} "
                               "values", path=path)
            _Linearizer.set_states(blk, x)
        lin = _Linearizer(blk, version)
        if use_dd:
            A, B, C, D = lin.directional()
            how = f"fmi{version}GetDirectionalDerivative"
        else:
            A, B, C, D = lin.differences(h, has_state)
            how = ("central differences, the FMU restored with "
                   f"fmi{version}{'GetFMUstate' if version == 2 else 'GetFMUState'}"
                   if has_state else "central differences, the states and inputs set back")
        ss = control.ss(A, B, C, D, states=lin.x_names, inputs=lin.u_names,
                        outputs=lin.y_names, name=Path(str(path)).stem)
        return FmuLinearization(ss, lin.x0, lin.u0, lin.y0, lin.dx0, how)
    finally:
        blk.close()


def _flat_names(var, count: int) -> list[str]:
    return [var.name] if count == 1 and not var.dimensions else \
        [f"{var.name}[{i}]" for i in range(count)]


class _Linearizer:
    """The real states, inputs and outputs of a started ME FmuBlock."""

    def __init__(self, blk, version: int):
        self.blk, self.version = blk, version
        ad = blk._adapter
        self.ad, self.c = ad, ad.c
        it = blk._iface
        md = blk.model_description
        real = _real_access(version)
        self.nx = blk._nx
        self.der = [(d.variable, it.variables[d.variable.name].count) for d in md.derivatives]
        self.states = [(d.derivative, n) for d, n in self.der]
        self.ins = [(blk._md_vars[e.name], e.count) for s in it.inputs for e in s.elements
                    if e.access == real]
        self.outs = [(blk._md_vars[e.name], e.count) for s in it.outputs for e in s.elements
                     if e.access == real]
        self.x_names = [n for v, c in self.states for n in _flat_names(v, c)]
        self.u_names = [n for v, c in self.ins for n in _flat_names(v, c)]
        self.y_names = [n for v, c in self.outs for n in _flat_names(v, c)]
        self.nu, self.ny = len(self.u_names), len(self.y_names)
        self.get_real = ad.function("Get", real)
        self.set_real = ad.function("Set", real)
        self.x0 = self._x()
        self.dx0 = self._dx()
        self.u0 = self._read(self.ins, self.nu)
        self.y0 = self._read(self.outs, self.ny)

    @staticmethod
    def set_states(blk, x):
        x = np.ascontiguousarray(x, float)
        s = blk._set_x(blk._adapter.c, x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                       blk._nx)
        if s > 1:
            blk._fail(f"fmi{blk.fmi_version}SetContinuousStates", s)

    # -- raw access
    def _call(self, name, status):
        if status > 1:
            self.blk._fail(f"fmi{self.version}{name}", status)

    def _x(self):
        x = np.zeros(self.nx)
        self._call("GetContinuousStates", self.blk._get_x(
            self.c, x.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), self.nx))
        return x

    def _set_x(self, x):
        self.set_states(self.blk, x)

    def _dx(self):
        dx = np.zeros(self.nx)
        self._call("GetDerivatives", self.blk._get_dx(
            self.c, dx.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), self.nx))
        return dx

    def _io(self, variables, n, values=None):
        vrs = self.ad.vrs([v.valueReference for v, _ in variables])
        buf = (ctypes.c_double * n)(*(values if values is not None else [0.0] * n))
        args = self.ad.args(vrs, len(variables), buf, n)
        fn = self.get_real if values is None else self.set_real
        self._call(("Get" if values is None else "Set") + _real_access(self.version),
                   fn(*args))
        return np.array(buf[:], float)

    def _read(self, variables, n):
        return self._io(variables, n) if n else np.zeros(0)

    def _write(self, variables, values):
        if len(values):
            self._io(variables, len(values), list(map(float, values)))

    # -- directional derivatives: one column per state and input element
    def directional(self):
        unknowns = [v for v, _ in self.der] + [v for v, _ in self.outs]
        n_unknown = self.nx + self.ny
        vr_u = self.ad.vrs([v.valueReference for v in unknowns])
        cols_x = self._columns(self.states, unknowns, vr_u, n_unknown)
        cols_u = self._columns(self.ins, unknowns, vr_u, n_unknown)
        J = np.hstack([cols_x, cols_u]) if self.nu else cols_x
        nx = self.nx
        return J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:]

    def _columns(self, knowns, unknowns, vr_u, n_unknown):
        fn = getattr(self.ad.dll, f"fmi{self.version}GetDirectionalDerivative")
        cols = []
        for var, count in knowns:
            vr_k = self.ad.vrs([var.valueReference])
            for i in range(count):
                seed = (ctypes.c_double * count)()
                seed[i] = 1.0
                out = (ctypes.c_double * n_unknown)()
                if self.version == 2:
                    s = fn(self.c, vr_u, len(unknowns), vr_k, 1, seed, out)
                else:
                    s = fn(self.c, vr_u, len(unknowns), vr_k, 1, seed, count, out, n_unknown)
                self._call("GetDirectionalDerivative", s)
                cols.append(np.array(out[:], float))
        return np.array(cols).T if cols else np.zeros((n_unknown, 0))

    # -- central differences
    def differences(self, h: float, has_state: bool):
        fmu_state = self._get_state() if has_state else None
        try:
            cols_x = self._central(self.x0, self._set_x, fmu_state, h)
            cols_u = self._central(self.u0, lambda u: self._write(self.ins, u), fmu_state, h)
        finally:
            if fmu_state is not None:
                self._free_state(fmu_state)
        n = self.nx + self.ny
        Jx = np.array(cols_x).T if cols_x else np.zeros((n, 0))
        Ju = np.array(cols_u).T if cols_u else np.zeros((n, 0))
        nx = self.nx
        return Jx[:nx], Ju[:nx], Jx[nx:], Ju[nx:]

    def _central(self, base, apply, fmu_state, h):
        """Columns d(derivatives, outputs) / d base[i] by central differences,
        ``apply`` putting a moved ``base`` into the FMU, which is restored
        after every evaluation."""
        cols = []
        for i in range(len(base)):
            d = h * max(1.0, abs(base[i]))
            f = []
            for sign in (1.0, -1.0):
                v = base.copy()
                v[i] += sign * d
                apply(v)
                f.append(np.concatenate([self._dx(), self._read(self.outs, self.ny)]))
                self._restore(fmu_state)
            cols.append((f[0] - f[1]) / (2 * d))
        return cols

    def _state_fn(self, verb):
        return getattr(self.ad.dll, f"fmi{self.version}{verb}"
                       f"{'FMUstate' if self.version == 2 else 'FMUState'}")

    def _get_state(self):
        state = ctypes.c_void_p()
        self._call("GetFMUstate", self._state_fn("Get")(self.c, ctypes.byref(state)))
        return state

    def _restore(self, state):
        if state is not None:
            self._call("SetFMUstate", self._state_fn("Set")(self.c, state))
        else:
            self._set_x(self.x0)
            self._write(self.ins, self.u0)

    def _free_state(self, state):
        self._state_fn("Free")(self.c, ctypes.byref(state))
