"""FMUs as blocks: FMI 2.0 and 3.0, co-simulation and model exchange.

The FMU is extracted once, into a temporary folder removed by :meth:`close`
(or when the block is garbage-collected, or at interpreter exit; folders of
processes that died are swept at the next extraction). Each run of the master
calls ``start``: the first instantiates the FMU, later ones reset the same
instance, so a study reruns it without extracting or loading again.

Co-simulation
    The FMU's ``doStep`` advances it over each macro step. A terminate
    request (FMI 2 ``fmi2Discard`` with ``fmi2Terminated``, FMI 3
    ``terminateSimulation``) ends the run cleanly
    (:class:`~toolbox.errors.SimulationTerminated`): the master keeps the
    result up to there.
Model exchange
    The block integrates the FMU's continuous states inside its own step with
    a fixed-step solver (``solver="euler"`` or ``"rk4"``, ``substeps`` steps
    per macro step), stepping exactly to time events, detecting state events
    (an event indicator that changes sign) at the end of the solver step in
    which they happen, and step events (``completedIntegratorStep``); at each
    event it runs the event iteration of the standard (``newDiscreteStates``
    / ``updateDiscreteStates`` until no update is needed). With
    ``solver="euler"`` the results equal FMPy's fixed-step ``Euler`` solver
    at the same step, which keeps the indicators from before an event as the
    reference for the next sign test; ``"rk4"`` refreshes them after the
    event.

Every FMI type has its own get and set (an FMI 3 Enumeration as Int64);
FMI 3 arrays become vector (or matrix) ports whose dimensions may come from
structural parameters; strings and binaries are read with :meth:`get` and set
through ``start=``. The FMI 2 / 3 differences live in
:mod:`toolbox.fmi.adapters`, the ports in :func:`toolbox.fmi.description.interface`.

The hot path calls the FMI functions of the shared library directly with
preallocated value-reference and value arrays; a status above warning raises
:class:`FmuError` naming the file, the call and the status, with the FMU's
last log messages. ``isolate=True`` runs the FMU in a worker process of its
own (:mod:`toolbox.fmi.isolated`), so a crash or a hang of the FMU becomes an
error instead of the end of the Python process.
"""
from __future__ import annotations

import ctypes
import math
import shutil
import weakref
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from toolbox import runtime
from toolbox.core.block import Block
from toolbox.errors import ConfigurationError, FmuError, PortError, SimulationTerminated
from toolbox.fmi.adapters import adapter_for
from toolbox.fmi.archive import check_archive, extract_fmu
from toolbox.fmi.description import coerce_start, interface, read_description, read_xml_attributes
from toolbox.fmi.model_exchange import ModelExchange
from toolbox.fmi.native import NativeHooks

__all__ = ["FmuBlock", "InProcessFmuBlock", "read_description", "open_fmu"]

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_NP = {"float": np.float64, "int": np.int64, "bool": np.bool_}
SOLVERS = ("euler", "rk4", "cvode")
_INT64_MAX = 2 ** 63 - 1


def _doing_fn(who: ctypes.Array):
    """``doing(who or None)``: say that the FMU ``who`` names runs now (or
    that none does), to the crash line of the compiled runtime
    (:func:`toolbox.core.compiled.crash_reporter`) and to the interrupt
    watchdog (:data:`toolbox.runtime.doing`)."""
    from toolbox.core.compiled import crash_reporter

    say = crash_reporter()
    text, addr = who.value.decode("utf-8", "replace"), ctypes.addressof(who)

    def doing(w):
        if w is None:
            runtime.doing = None
            if say is not None:
                say(None)
        else:
            runtime.doing = text
            if say is not None:
                say(addr)
    return doing


def _status_name(s: int) -> str:
    return _STATUS[s] if 0 <= s < len(_STATUS) else f"illegal status {s}"


MAX_SUBSTEPS = 1_000_000     # integrator steps per communication step (model exchange)

def _log_categories(cats):
    """``log_categories`` as the adapters take it: None (errors and
    warnings), "all", or a list of category names (a comma-separated str
    is split)."""
    if cats is None or cats == "all":
        return cats
    if isinstance(cats, str):
        cats = [c.strip() for c in cats.split(",") if c.strip()]
    cats = list(cats)
    if not cats or not all(isinstance(c, str) and c for c in cats):
        raise ConfigurationError(f"log_categories {cats!r}: give category names, or 'all'")
    return cats


def open_fmu(path, interface_kind: str | None = None):
    """Check an FMU archive and read its model description (nothing is
    extracted); return ``(path, md, interface kind, model identifier)``."""
    path = str(check_archive(path))
    md = read_description(path)
    have = {"cs": md.coSimulation, "me": md.modelExchange}
    if have["cs"] is None and have["me"] is None:
        se = getattr(md, "scheduledExecution", None) is not None
        raise FmuError(f"'{path}' offers neither co-simulation nor model exchange"
                       + (" (only scheduled execution, with clocks)" if se else "")
                       + ": clocks and scheduled execution are not supported by the toolbox; "
                       "export the model as co-simulation or model exchange", path=path)
    if interface_kind is None:
        interface_kind = "cs" if have["cs"] is not None else "me"
    if interface_kind not in have:
        raise ConfigurationError(f"interface {interface_kind!r} is not 'cs' (co-simulation) or "
                                 "'me' (model exchange)")
    if have[interface_kind] is None:
        names = {"cs": "co-simulation", "me": "model exchange"}
        offered = [names[k] for k, v in have.items() if v is not None] or ["neither interface"]
        raise FmuError(f"'{path}' has no {names[interface_kind]} interface (it offers "
                       f"{' and '.join(offered)}); choose interface="
                       f"{'me' if interface_kind == 'cs' else 'cs'!r}", path=path)
    return path, md, interface_kind, have[interface_kind].modelIdentifier


class _Group:
    """Values of one access type that move in one FMI call."""

    __slots__ = ("access", "kind", "vrs", "n", "buf", "view", "layout", "nvalues", "get",
                 "set", "args", "scalars")

    def __init__(self, adapter, access, kind, specs):
        self.access, self.kind = access, kind
        refs, layout, off = [], [], 0
        for spec in specs:
            refs += [e.vr for e in spec.elements]
            size = spec.port.size
            layout.append((spec.port.name, off, size, spec.port.shape))
            off += size
        self.vrs = adapter.vrs(refs)
        self.n = len(refs)
        self.nvalues = off
        self.buf = adapter.buffer(access, off)
        self.view = np.ctypeslib.as_array(self.buf)
        self.layout = layout
        # all ports scalar: their names in buffer order (read with one tolist)
        self.scalars = [name for name, _, _, shape in layout] \
            if all(shape == () for *_, shape in layout) else None
        self.get = adapter.function("Get", access)
        self.set = adapter.function("Set", access)
        self.args = None

    def bind(self, adapter):
        self.args = adapter.args(self.vrs, self.n, self.buf, self.nvalues)


def _groups(adapter, specs) -> list[_Group]:
    by_access: dict[str, list] = {}
    for spec in specs:
        by_access.setdefault(spec.access, []).append(spec)
    return [_Group(adapter, a, s[0].port.kind, s) for a, s in by_access.items()]


class FmuBlock(Block):
    """An FMU as a block: ``FmuBlock(path, ...)`` makes an
    :class:`InProcessFmuBlock` (the FMU's library loaded in this process),
    or with ``isolate=True`` an :class:`~toolbox.fmi.isolated.IsolatedFmuBlock`
    (in a worker process of its own); both are ``FmuBlock`` and share the
    description, the ports and the value checks defined here.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str, optional
        The block name; the model identifier by default.
    params : mapping, optional
        Values of parameters by name (unknown names are an error).
    interface : {"cs", "me"}, optional
        Co-simulation or model exchange; co-simulation when the FMU has both.
    solver : {"euler", "rk4"}
        Model exchange: the fixed-step solver.
    substeps : int
        Model exchange: solver steps per macro step.
    rtol, atol, max_step : float, optional
        ``solver="cvode"``: the relative tolerance (default: the default
        experiment's, else 1e-6, as FMPy), the absolute one (default: each
        state's nominal times ``rtol``, as FMPy) and the longest step in s
        (default: none).
    vectors : bool
        Group structured array names (``pos[0]``, ``pos[1]``...) into one
        vector port ``pos``. Dots in names become underscores in port names.
    sample_period : float, optional
        Step the FMU only every ``sample_period`` s (a whole multiple of the
        master's step).
    start : mapping, optional
        Start values, by FMI name, of variables that are not ports:
        structural parameters (which may size arrays), states, string and
        binary inputs. Values are checked against the variable's type and
        range.
    isolate : bool
        Run the FMU in a worker process of its own (see
        :mod:`toolbox.fmi.isolated`); ``timeout`` (s) then bounds every FMI
        call.
    log_categories : None, "all" or list of str
        The FMU's logging is on from instantiation; its error and warning
        messages go into every error. Categories given here (of those its
        description declares, or "all") are switched on with
        ``fmiXSetDebugLogging`` and every message is also printed to stderr.
    recording : {"toolbox", "fmpy"}
        Co-simulation: the outputs at a communication point after that
        point's inputs are set (``"toolbox"``, the default: an output with
        direct feedthrough shows the input at the same time), or as the FMU
        gives them after its step, before (``"fmpy"``: FMPy's
        ``simulate_fmu``; the first point after the inputs, as FMPy sets
        them in initialisation). Outputs without direct feedthrough are the
        same either way.
    input_derivatives : bool
        FMI 2 co-simulation FMUs that declare ``canInterpolateInputs``: give
        each step the first derivative of every float input (the slope from
        the previous communication point, as FMPy's
        ``set_input_derivatives`` on an input sampled there), so that the
        FMU interpolates it inside the step; the inputs are held otherwise
        (the default, and FMPy's).
    feedthrough : None, False or mapping of str to list of str
        For outputs whose dependencies the model description does not declare
        (read as depending on every input, as PythonFMU's): ``False`` says no
        output depends directly on an input, a mapping names the inputs each
        output depends on. An output that declares its dependencies cannot be
        stated otherwise.

    Only the parameters and start values given are set (as FMPy does); every
    other variable keeps the start value the FMU holds itself, and an input no
    wire feeds that keeps its start value is never set.

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    interface : str
        "cs" or "me".
    skipped : list of str
        Variables not exposed as ports (strings, binaries, clocks, array
        parameters); :meth:`get` reads them.
    """


    def __new__(cls, *args, isolate: bool = False, **kwargs):
        if cls is FmuBlock:              # the family: the in-process or the isolated block
            if isolate:
                from toolbox.fmi.isolated import IsolatedFmuBlock

                cls = IsolatedFmuBlock
            else:
                cls = InProcessFmuBlock
        return super().__new__(cls)

    def get(self, name: str):
        """The current value of any variable, by FMI name (each block of the family says how)."""
        raise NotImplementedError

    def close(self) -> None:
        """Free the FMU's instance and remove its extracted folder; a second call does nothing."""
        raise NotImplementedError

    def _describe(self, path, interface_kind, solver, substeps):
        if solver not in SOLVERS:
            raise ConfigurationError(f"solver {solver!r} is not one of {SOLVERS}")
        if not (isinstance(substeps, int) and not isinstance(substeps, bool) and substeps >= 1):
            raise ConfigurationError(f"substeps {substeps!r} must be a whole number >= 1")
        if substeps > MAX_SUBSTEPS:
            raise ConfigurationError(f"substeps {substeps} is more than {MAX_SUBSTEPS:,} "
                                     "integrator steps per communication step: take a smaller "
                                     "step instead")
        self.path, md, self.interface, self._ident = open_fmu(path, interface_kind)
        self.model_description = md
        self.fmi_version = 2 if md.fmiVersion == "2.0" else 3
        self.solver, self.substeps = solver, substeps
        self._md_vars = {v.name: v for v in md.modelVariables}

    def _cvode_settings(self, rtol, atol, max_step):
        """CVode's relative and absolute tolerances and longest step (s),
        checked: None takes the defaults (:meth:`FmuBlock._new_cvode`)."""
        given = {k: v for k, v in (("rtol", rtol), ("atol", atol), ("max_step", max_step))
                 if v is not None}
        for k, v in given.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ConfigurationError(f"{k} {v!r} must be a positive number")
        if given and self.solver != "cvode":
            verb = "sets" if len(given) == 1 else "set"
            raise ConfigurationError(f"{', '.join(given)} {verb} the CVode solver: give "
                                     "solver='cvode' (model exchange), or leave them out")
        self.cvode_options = {k: (None if v is None else float(v)) for k, v in
                              (("rtol", rtol), ("atol", atol), ("max_step", max_step))}

    def _check_input_derivatives(self, on: bool) -> None:
        """``input_derivatives``: an FMI 2 co-simulation FMU that declares
        ``canInterpolateInputs``, or an error saying why not."""
        self.input_derivatives = bool(on)
        if not on:
            return
        cs = self.model_description.coSimulation
        if self.fmi_version != 2 or self.interface != "cs":
            raise ConfigurationError(f"FMU '{self.path}': input derivatives are FMI 2 "
                                     "co-simulation's (fmi2SetRealInputDerivatives); FMI 3 and "
                                     "model exchange take none: leave input_derivatives out")
        if not (cs is not None and cs.canInterpolateInputs):
            raise ConfigurationError(f"FMU '{self.path}' does not declare "
                                     "canInterpolateInputs: it holds its inputs over a step; "
                                     "leave input_derivatives out")

    def _adopt(self, it, feedthrough=None):
        """Take ports, parameters and feedthrough from an Interface, the
        feedthrough stated by the user (``feedthrough``) where the
        description is silent."""
        self._iface = it
        self.skipped = it.skipped
        self.inputs = tuple(s.port for s in it.inputs)
        self.outputs = tuple(s.port for s in it.outputs)
        self.params = tuple(p for p, _ in it.params)
        self.feedthrough = self._stated_feedthrough(it, feedthrough)
        self._param_el = {p.name: e for p, e in it.params}

    def _feedthrough_origin(self, output: str, input: str) -> str:
        where = f"the modelDescription.xml of FMU '{self.path}'"
        if output in self._iface.undeclared and output in self._stated_free:
            return (f"'{self.name}.{output}' depends on '{input}' as stated (feedthrough=)")
        if output in self._iface.undeclared:
            return (f"{where} declares no dependencies for output '{output}' (read as "
                    f"depending on every input): if it does not depend on its inputs "
                    f"directly, say so with feedthrough = false (FmuBlock(..., "
                    f"feedthrough=False), or plant.feedthrough in a loop file)")
        return (f"{where} declares that output '{output}' depends on input '{input}' "
                "(ModelStructure/Outputs)")

    def _stated_feedthrough(self, it, stated):
        """The description's feedthrough with ``stated`` (False: no output
        depends directly on an input; a mapping output -> the inputs it
        depends on) for the outputs whose dependencies it does not declare."""
        ft = dict(it.feedthrough)
        self._stated_free = set()
        if stated is None or stated is True:
            return ft
        outs, ins = [p.name for p in self.outputs], {p.name for p in self.inputs}
        if stated is False:
            stated = {o: () for o in outs}
        elif not isinstance(stated, Mapping):
            raise ConfigurationError(f"feedthrough {stated!r} (FMU '{self.path}'): give false "
                                     "(no output depends directly on an input) or a table "
                                     "output -> the inputs it depends on")
        for o, deps in stated.items():
            if o not in ft:
                raise PortError(f"feedthrough names '{o}', which is not an output of FMU "
                                f"'{self.path}'; its outputs: {', '.join(outs) or '(none)'}")
            deps = (deps,) if isinstance(deps, str) else tuple(deps)
            bad = [d for d in deps if d not in ins]
            if bad:
                raise PortError(f"feedthrough of '{o}' names '{bad[0]}', which is not an input "
                                f"of FMU '{self.path}'; its inputs: {', '.join(sorted(ins))}")
            if o not in it.undeclared:
                if set(deps) != set(ft[o]):
                    raise ConfigurationError(
                        f"FMU '{self.path}': output '{o}' declares its dependencies in "
                        f"modelDescription.xml (ModelStructure/Outputs: on "
                        f"{', '.join(ft[o]) or 'no input'}); a stated feedthrough applies only "
                        "to outputs whose dependencies the description leaves out")
                continue
            ft[o] = tuple(sorted(set(deps)))
            self._stated_free.add(o)
        return ft

    def check_value(self, name: str, value):
        """``value`` checked against the type and range of variable ``name``
        (an FMI name): a scalar, a flat list, a str or bytes, or an FmuError."""
        el = self._iface.variables.get(name)
        if el is None:
            raise FmuError(f"FMU '{self.path}' has no variable '{name}'", path=self.path)
        out = coerce_start(self._md_vars[name], el, value, self.path)
        return out[0] if isinstance(out, list) and el.shape == () else out

    def set_param(self, name: str, value: Any) -> None:
        if name in getattr(self, "_param_el", {}):
            self.check_value(name, value)
        super().set_param(name, value)

    def _param_changed(self, name: str) -> None:
        # the parameters given (here or at construction): the only ones set at a
        # start, as FMPy sets only the start values it is given
        self.__dict__.setdefault("_given", set()).add(name)

    def _inputs_held(self, values: Mapping[str, Any]) -> None:
        # the inputs no wire feeds keep one value for the whole run: set once,
        # before initialisation, as FMPy sets the start values it is given (and
        # not at all when it is the FMU's own start value: some FMUs refuse a
        # set of an input they compute from others)
        self._held = set(values)
        self._held_values = {n: v for n, v in values.items()
                             if not self._port_default_equal(n, v)}
        if getattr(self, "_adapter", None) is not None:
            self._input_groups()

    def start(self, t0: float = 0.0) -> None:
        """Prepare a run at ``t0`` (s) driven by hand: every input is set by
        the calls that give it (the master's runs hold the unwired ones)."""
        self._inputs_held({})
        super().start(t0)

    def _port_default_equal(self, name: str, value) -> bool:
        p = next((p for p in self.inputs if p.name == name), None)
        return p is not None and p.default is not None and \
            np.array_equal(np.asarray(p.default), np.asarray(value))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def extracted_to(self) -> Path:
        """The temporary folder the FMU was extracted into."""
        return self._dir


class InProcessFmuBlock(NativeHooks, ModelExchange, FmuBlock):
    """An FMU as a block in this process (FMPy loads its library): what
    ``FmuBlock(path, ...)`` makes; its parameters are :class:`FmuBlock`'s."""

    _doing = staticmethod(lambda who: None)   # until an instance exists (_instantiate)

    def __init__(self, path, name: str | None = None, params: Mapping[str, Any] | None = None,
                 *, interface: str | None = None, solver: str = "euler", substeps: int = 1,
                 vectors: bool = True, start: Mapping[str, Any] | None = None,
                 sample_period: float | None = None, isolate: bool = False,
                 timeout: float | None = None, extracted: str | None = None,
                 log_categories=None, feedthrough=None, rtol: float | None = None,
                 atol: float | None = None, max_step: float | None = None,
                 recording: str = "toolbox", input_derivatives: bool = False):
        if recording not in ("toolbox", "fmpy"):
            raise ConfigurationError(f"recording {recording!r} is not 'toolbox' or 'fmpy'")
        self.recording = recording
        if isolate:
            raise ConfigurationError("InProcessFmuBlock runs the FMU in this process: make "
                                     "FmuBlock(..., isolate=True) or an IsolatedFmuBlock")
        if timeout is not None:
            raise ConfigurationError("timeout= needs isolate=True: a call inside this process "
                                     "cannot be interrupted")
        self._describe(path, interface, solver, substeps)
        self._cvode_settings(rtol, atol, max_step)
        self._check_input_derivatives(input_derivatives)
        self._adapter = None
        if extracted is None:
            self._dir = extract_fmu(self.path)
            self._cleanup = weakref.finalize(self, shutil.rmtree, str(self._dir), True)
        else:             # an isolated worker: the parent owns the folder
            self._dir = Path(extracted)
            self._cleanup = None
        try:
            self._setup(name, params, dict(start or {}), vectors, sample_period,
                        _log_categories(log_categories), feedthrough)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------- set-up
    def _setup(self, name, params, starts, vectors, sample_period, log_categories=None,
               feedthrough=None):
        md = self.model_description
        import fmpy

        plat = fmpy.platform if self.fmi_version == 2 else fmpy.platform_tuple
        root = self._dir.resolve()
        lib = (root / "binaries" / plat / f"{self._ident}{fmpy.sharedLibraryExtension}")
        if root not in lib.resolve().parents:
            raise FmuError(f"'{self.path}' is refused: its binary would lie outside the FMU "
                           "folder; nothing was loaded", path=self.path)
        if not lib.is_file():
            have = sorted(p.name for p in (root / "binaries").glob("*")) \
                if (root / "binaries").is_dir() else []
            raise FmuError(f"'{self.path}' has no binary for this platform ({plat}); it has: "
                           f"{', '.join(have) or 'none'}. Rebuild it for {plat}, or from its "
                           "sources/ if it ships them", path=self.path)
        self._lib = lib
        from toolbox.fmi.description import INT_RANGES, check_range

        for key, value in starts.items():     # they size the arrays: checked first
            v = self._md_vars.get(key)
            if v is not None and v.causality == "structuralParameter" and \
                    isinstance(value, (int, float)) and not isinstance(value, bool):
                lo, hi = INT_RANGES.get(v.type, (-math.inf, math.inf))
                if lo <= value <= hi:           # outside its type: the type check says so
                    check_range(v, [value], self.path, "start value")
        it = interface(md, vectors=vectors, start=starts, path=self.path)
        self._adopt(it, feedthrough)
        md_vars = self._md_vars
        self._start_vars = []
        params = dict(params or {})
        for key, value in starts.items():
            if key in self._param_el and key not in params:
                params[key] = value         # a parameter's start value is its value
                continue
            v = md_vars.get(key)
            if v is None:
                raise FmuError(f"FMU '{self.path}': start= names '{key}', which is not a "
                               "variable of the FMU", path=self.path)
            # an output (or local) with initial exact or approx takes a start value (FMI 2
            # 3.2.3, FMI 3 2.4.7.5: set in the instantiated state): a state's, for one
            if v.causality in ("independent", "calculatedParameter") or \
                    (v.causality == "output" and v.initial not in ("exact", "approx")) or \
                    v.variability == "constant" or v.initial == "calculated":
                raise FmuError(f"FMU '{self.path}': variable '{key}' ({v.causality}, initial "
                               f"{v.initial}) cannot be given a start value", path=self.path)
            port = it.port_of(key)
            if port is not None and any(g.port.name == port for g in it.inputs):
                raise FmuError(f"FMU '{self.path}': '{key}' is the input port '{port}': "
                               "connect it, or feed it a Constant, instead of a start value",
                               path=self.path)
            el = it.variables[key]
            self._start_vars.append((el, coerce_start(v, el, value, self.path)))
        for pname, value in (params or {}).items():
            if pname in self._param_el:
                self.check_value(pname, value)
        self._given = set()
        self._held, self._held_values = set(), {}
        if isinstance(log_categories, list):
            declared = [c.name for c in getattr(md, "logCategories", None) or []]
            unknown = [c for c in log_categories if c not in declared]
            if unknown:
                raise FmuError(f"FMU '{self.path}' declares no log category '{unknown[0]}'; it "
                               f"declares: {', '.join(declared) or '(none)'} (or give 'all')",
                               path=self.path)
        self.log_categories = log_categories
        super().__init__(name or self._ident, params, sample_period=sample_period)
        self._state = "new"
        self._t = None
        self._log: deque[str] = deque(maxlen=20)
        if self.interface == "me":
            self._nx = sum(it.variables[d.variable.name].count for d in md.derivatives)
            nz = getattr(md, "eventIndicators", None)
            self._nz = (sum(it.variables[u.variable.name].count for u in nz) if nz
                        else md.numberOfEventIndicators)
            self._needs_completed = bool(md.modelExchange.needsCompletedIntegratorStep)

    # ---------------------------------------------------------- FMI calls
    def _fail(self, call: str, status: int, t: float | None = None):
        if status == 4 and self._adapter is not None:
            self._adapter.fatal = True
        msgs = "; ".join(self._log) if self._log else "the FMU logged nothing"
        t = self._t if t is None else t
        when = f" at t = {t:g} s" if t is not None else ""
        self._state = "failed"
        raise FmuError(f"FMU '{self.path}' (block '{self.name}'): {call} returned "
                       f"{_status_name(status)}{when}. FMU log: {msgs}",
                       path=self.path, call=call, status=_status_name(status))

    def _logged(self, status, message):
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        line = f"[{_status_name(status)}] {text}"
        self._log.append(line)
        if self.log_categories is not None:      # asked for: shown as it comes
            import sys

            print(f"FMU '{self.name}' {line}", file=sys.stderr)

    @property
    def log(self) -> list[str]:
        """The FMU's last messages (up to 20), ``[status] text``."""
        return list(self._log)

    def _instantiate(self):
        # what the crash line and the interrupt watchdog name while the FMU runs
        self._who = ctypes.create_string_buffer(f"FMU '{self.path}' (block '{self.name}')"
                                                .encode("utf-8", "replace"))
        self._doing = _doing_fn(self._who)
        self._doing(self._who)
        ad = adapter_for(self.fmi_version)(self.model_description, str(self._dir), self._ident,
                                           str(self._lib), self.interface, self.name,
                                           lambda call, s: self._fail(call, s), self._logged,
                                           self.log_categories)
        try:
            ad.instantiate()
        except FmuError:
            raise
        except Exception as exc:
            raise FmuError(f"FMU '{self.path}': could not load or instantiate it: {exc}. FMU log: "
                           f"{'; '.join(self._log) or 'nothing'}", path=self.path,
                           call="instantiate") from None
        self._adapter = ad
        it = self._iface
        self._out = _groups(ad, it.outputs)
        self._out_free = _groups(ad, [s for s in it.outputs if not self.feedthrough[s.port.name]])
        self._out_dep = _groups(ad, [s for s in it.outputs if self.feedthrough[s.port.name]])
        for g in self._out + self._out_free + self._out_dep:
            g.bind(ad)
        self._direct = self.has_feedthrough       # asked at every output: computed once
        self._cs = self.interface == "cs"
        self._me_discrete = False
        if self.interface == "me":
            self._x = np.zeros(self._nx)
            self._dx = np.zeros(self._nx)
            self._z = np.zeros(self._nz)
            self._zp = np.zeros(self._nz)
            p = ctypes.POINTER(ctypes.c_double)
            self._px, self._pdx, self._pz = (a.ctypes.data_as(p) for a in (self._x, self._dx,
                                                                            self._z))
            self._get_x = getattr(ad.dll, f"fmi{self.fmi_version}GetContinuousStates")
            self._set_x = getattr(ad.dll, f"fmi{self.fmi_version}SetContinuousStates")
            self._get_dx = ad.derivatives_fn()
            self._dx_name = ("GetDerivatives" if self.fmi_version == 2
                             else "GetContinuousStateDerivatives")
            self._get_z = getattr(ad.dll, f"fmi{self.fmi_version}GetEventIndicators")
            self._discrete_in = {s.port.name for s in it.inputs if any(
                self._md_vars[e.name].variability != "continuous" for e in s.elements)}
            self._me_discrete = bool(self._discrete_in)
        self._input_groups()

    def _input_groups(self):
        """The groups of the inputs that are set: all but those held at the
        FMU's own start value (``_inputs_held``); for model exchange the
        continuous ones apart from the discrete ones, which are set in event
        mode only (FMI 2 3.2.3, FMI 3 3.2.4)."""
        ad, it = self._adapter, self._iface
        ins = [s for s in it.inputs if s.port.name not in self._held]
        self._in = _groups(ad, ins)
        self._in_held = _groups(ad, [s for s in it.inputs
                                     if s.port.name in getattr(self, "_held_values", {})])
        groups = self._in + self._in_held
        if self.interface == "me":
            self._in_cont = _groups(ad, [s for s in ins if s.port.name not in self._discrete_in])
            self._in_disc = _groups(ad, [s for s in ins if s.port.name in self._discrete_in])
            groups += self._in_cont + self._in_disc
        for g in groups:
            g.bind(ad)

    def _set_groups(self, groups, values: Mapping[str, Any]):
        for g in groups:
            view = g.view
            for name, off, size, shape in g.layout:
                try:
                    if shape == ():
                        view[off] = values[name]
                    elif len(shape) == 1:
                        view[off:off + size] = values[name]
                    else:
                        view[off:off + size] = np.ravel(values[name])
                except OverflowError:
                    raise FmuError(f"FMU '{self.path}' (block '{self.name}'): input '{name}' "
                                   f"got {values[name]!r}, outside the range of its type "
                                   f"{g.access}", path=self.path) from None
            s = g.set(*g.args)
            if s > 1:
                self._fail(f"fmi{self.fmi_version}Set{g.access}", s)

    def _get_groups(self, groups) -> dict:
        y = {}
        for g in groups:
            s = g.get(*g.args)
            if s > 1:
                self._fail(f"fmi{self.fmi_version}Get{g.access}", s)
            if g.access == "UInt64" and g.nvalues and int(g.view.max()) > _INT64_MAX:
                name = next(n for n, off, size, _ in g.layout
                            if int(g.view[off:off + size].max()) > _INT64_MAX)
                raise FmuError(f"FMU '{self.path}' (block '{self.name}'): output '{name}' "
                               f"(UInt64) is {int(g.view.max())}, beyond the toolbox's 64-bit "
                               "signed integer signals; read it with get()", path=self.path)
            if g.scalars is not None:              # the common case: Python scalars at once
                vals = g.view.tolist()
                if g.kind == "bool":
                    vals = [bool(v) for v in vals]
                elif g.kind == "float" and g.access == "Float32":
                    vals = [float(v) for v in vals]
                y.update(zip(g.scalars, vals))
                continue
            vals = g.view.astype(_NP[g.kind])      # one fresh array; ports are views of it
            for name, off, size, shape in g.layout:
                y[name] = vals[off].item() if shape == () else vals[off:off + size] \
                    if len(shape) == 1 else vals[off:off + size].reshape(shape)
        return y

    def _apply_starts(self):
        """Set what was given, and only that (as FMPy does): the start values
        of ``start=`` and the parameters given or set; everything else keeps
        the start value the FMU holds itself."""
        items = list(self._start_vars)
        for prm in self.params:
            if prm.name in self._given and self.p[prm.name] is not None:
                el = self._param_el[prm.name]
                items.append((el, [self.p[prm.name]]))
        structural = [it for it in items
                      if self._md_vars[it[0].name].causality == "structuralParameter"]
        if structural and self.fmi_version == 3:
            # FMI 3: structural parameters are set in configuration mode only
            self._adapter.call("EnterConfigurationMode")
            self._set_items(structural)
            self._adapter.call("ExitConfigurationMode")
            items = [it for it in items if it not in structural]
        self._set_items(items)

    def _set_items(self, items):
        """Set start values and parameters one variable per call (a run sets
        them once), so that a refusal names the variable."""
        ad = self._adapter
        for el, value in items:
            what = f"fmi{self.fmi_version}Set{el.access} of '{el.name}' (a start value)"
            if el.access in ("String", "Binary"):
                setter = ad.set_strings if el.access == "String" else ad.set_binaries
                try:
                    setter([el.vr], [value])
                except FmuError as exc:        # the adapter names the call, not the variable
                    raise FmuError(f"{exc} (setting {what})", path=self.path, call=exc.call,
                                   status=exc.status) from None
                continue
            buf = ad.buffer(el.access, len(value))
            for k, v in enumerate(value):
                buf[k] = v
            s = ad.function("Set", el.access)(*ad.args(ad.vrs([el.vr]), 1, buf, len(value)))
            if s > 1:
                self._fail(what, s)

    # ---------------------------------------------------------- lifecycle
    def _in_fmu(self, fn, *args):
        """``fn(*args)`` with the crash line and the watchdog naming this FMU
        (:func:`_doing_fn`), and naming none after, however it ends."""
        self._doing(self._who)
        try:
            return fn(*args)
        finally:
            self._doing(None)

    def _start(self, t0: float) -> None:
        try:                       # _instantiate says this FMU runs (it makes its name)
            self._start_instance(t0)
        finally:
            self._doing(None)      # whatever stopped it: the crash line names no FMU after

    def _start_instance(self, t0: float) -> None:
        if self._closed:
            raise FmuError(f"FMU block '{self.name}' was closed: create a new FmuBlock",
                           path=self.path)
        self._log.clear()
        self._t = t0
        self._start_t = t0
        self._ider_prev = None
        if self._adapter is not None and self._adapter.c is not None and \
                self._state in ("terminated", "ready"):
            self._adapter.call("Reset")
        elif self._adapter is not None:
            self._adapter.free()
            self._adapter = None
        if self._adapter is None:
            self._instantiate()
        ad = self._adapter
        # the inputs no wire feeds are set here, once; the others keep their start
        # values through initialisation and are set at the first evaluation or advance
        if self.fmi_version == 3:
            self._apply_starts()
            self._set_groups(self._in_held, self._held_values)
            ad.enter_initialization(t0)
        else:
            ad.call("SetupExperiment", 0, 0.0, t0, 0, 0.0)
            self._apply_starts()
            self._set_groups(self._in_held, self._held_values)
            ad.call("EnterInitializationMode")
        ad.exit_initialization()
        self._state = "running"
        if self.interface == "me":
            self._next_event = None
            if self._event_iteration(t0):
                raise FmuError(f"FMU '{self.path}' asked to terminate during its initial event "
                               "update", path=self.path, call="event iteration")
            ad.enter_continuous_time_mode()
            if self._nz:
                self._indicators(t0)
            defaults = self._input_defaults()      # what initialisation set
            self._last_discrete = {n: np.copy(self._held_values.get(n, defaults[n]))
                                   for n in self._discrete_in}
            self._cvode = self._new_cvode(t0) if self.solver == "cvode" else None
            self._cv_inputs, self._cv_time = None, None
        self._inputs_set_at = None
        self._free_cache = (None, None)

    @property
    def _closed(self) -> bool:
        return self._cleanup is not None and not self._cleanup.alive

    def _input_defaults(self):
        return {p.name: (p.default if p.default is not None else
                         p.coerce(np.zeros(p.shape))) for p in self.inputs}

    def _output_free(self, t: float, u: dict) -> dict:
        """Only the outputs that depend on no input; the inputs are not set.
        Kept until the full evaluation at the same t, which then reads only
        the outputs that depend on the inputs."""
        y = self._in_fmu(self._get_groups, self._out_free)
        self._free_cache = (t, y)
        return y

    def _output(self, t: float, u: dict) -> dict:
        return self._in_fmu(self._evaluate, t, u)

    def _evaluate(self, t: float, u: dict) -> dict:
        if self._direct and (self.recording == "toolbox" or not self._cs or
                             self._start_t == t):
            self._set_inputs(u, t)
            self._inputs_set_at = t   # the master advances next with the same inputs
        t_free, free = self._free_cache
        self._free_cache = (None, None)
        if t_free == t and free is not None:
            y = {**free, **self._get_groups(self._out_dep)}
        else:
            y = self._get_groups(self._out)
        return y

    def _set_inputs(self, u: dict, t: float):
        if self._me_discrete:
            self._set_groups(self._in_cont, u)
            now = {n: np.copy(u[n]) for n in self._discrete_in}
            if any(not np.array_equal(now[n], self._last_discrete[n]) for n in now):
                # discrete inputs change only in event mode
                self._adapter.enter_event_mode()
                self._set_groups(self._in_disc, u)
                if self._event_iteration(t):
                    raise SimulationTerminated(f"FMU '{self.path}' asked to terminate the "
                                               f"simulation at t = {t:g} s", time=t,
                                               completed=False)
                self._adapter.enter_continuous_time_mode()
                self._last_discrete = now
            return
        self._set_groups(self._in, u)

    def advance(self, t: float, dt: float, u: Mapping[str, Any] | None = None) -> None:
        """Public advance: always sets the inputs given here."""
        self._inputs_set_at = None
        self._free_cache = (None, None)
        super().advance(t, dt, u)

    def _advance(self, t: float, dt: float, u: dict) -> None:
        self._in_fmu(self._step, t, dt, u)

    def _step(self, t: float, dt: float, u: dict) -> None:
        self._t = t
        if self.inputs and self._inputs_set_at != t:
            self._set_inputs(u, t)
        self._inputs_set_at = None
        if self._cs:
            if self.input_derivatives:
                self._set_input_derivatives(t, u)
            self._step_done(t, dt, *self._adapter.do_step(t, dt))
        else:
            self._integrate(t, t + dt)

    # ------------------------------------ directional derivatives (loops)
    def _directional_ready(self) -> bool:
        """Whether the FMU gives the derivatives of its outputs by its inputs
        (``providesDirectionalDerivative(s)`` of the interface in use; an
        in-process block)."""
        if type(self) is not InProcessFmuBlock:
            return False
        if self.fmi_version == 2:
            iface = self.model_description.coSimulation if self.interface == "cs" else \
                self.model_description.modelExchange
            return bool(getattr(iface, "providesDirectionalDerivative", False))
        # FMI 3's providesDirectionalDerivatives (FMPy 0.3.32 does not read it)
        attrs = read_xml_attributes(self.path, "CoSimulation" if self.interface == "cs"
                                    else "ModelExchange")
        return attrs.get("providesDirectionalDerivatives", "false") in ("true", "1")

    def _directional(self, outputs, inputs) -> np.ndarray:
        """d(the values of ``outputs``) / d(the values of ``inputs``) (port
        names, float ports) at the inputs last set, by the FMU's
        fmiXGetDirectionalDerivative: one call per input value."""
        spec = {s.port.name: s for s in self._iface.inputs + self._iface.outputs}
        unk = [e.vr for o in outputs for e in spec[o].elements]
        kno = [e.vr for i in inputs for e in spec[i].elements]
        nu, nk = len(unk), len(kno)
        U, K = (ctypes.c_uint * max(1, nu))(*unk), (ctypes.c_uint * max(1, nk))(*kno)
        seed, out = (ctypes.c_double * max(1, nk))(), (ctypes.c_double * max(1, nu))()
        fn = getattr(self._adapter.dll, f"fmi{self.fmi_version}GetDirectionalDerivative")
        J = np.zeros((nu, nk))
        for j in range(nk):
            for m in range(nk):
                seed[m] = 1.0 if m == j else 0.0
            s = fn(self._adapter.c, U, nu, K, nk, seed, out) if self.fmi_version == 2 else \
                fn(self._adapter.c, U, nu, K, nk, seed, nk, out, nu)
            if s > 1:
                self._fail(f"fmi{self.fmi_version}GetDirectionalDerivative", s)
            J[:, j] = out[:nu]
        return J

    def _set_input_derivatives(self, t: float, u: dict) -> None:
        """The first derivatives of the float inputs over the coming step:
        the slope from the previous advance's inputs to these (0 at the
        first), FMPy's ``set_input_derivatives`` on an input sampled at the
        communication points (it takes the slope of the table's segment
        ending at t)."""
        prev = self._ider_prev
        refs, vals = [], []
        for spec in self._iface.inputs:
            if spec.port.kind != "float" or spec.port.name in self._held:
                continue
            now = np.ravel(np.asarray(u[spec.port.name], float))
            slope = np.zeros_like(now) if prev is None else \
                (now - prev[1][spec.port.name]) / (t - prev[0])
            refs += [e.vr for e in spec.elements]
            vals += list(slope)
        self._ider_prev = (t, {s.port.name: np.ravel(np.asarray(u[s.port.name], float)).copy()
                               for s in self._iface.inputs if s.port.kind == "float"})
        if not refs:
            return
        n = len(refs)
        s = self._adapter.dll.fmi2SetRealInputDerivatives(
            self._adapter.c, (ctypes.c_uint * n)(*refs), n, (ctypes.c_int * n)(*([1] * n)),
            (ctypes.c_double * n)(*vals))
        if s > 1:
            self._fail("fmi2SetRealInputDerivatives", s, t)

    def _step_done(self, t: float, dt: float, terminate: bool, last: float) -> None:
        """After a co-simulation step from ``t`` over ``dt``: a terminate
        request ends the run (the master keeps the result up to there)."""
        if terminate:
            self._state = "terminated_by_fmu"
            raise SimulationTerminated(
                f"FMU '{self.path}' (block '{self.name}') asked to end the simulation at "
                f"t = {last:g} s ({self._terminate_call()})", time=last,
                completed=math.isclose(last, t + dt, rel_tol=1e-9, abs_tol=1e-12))

    # ----------------------------------------------------------- reading
    def get(self, name: str):
        """The current value of any variable, by FMI name: a number, an
        array, a str (String) or bytes (Binary). The FMU must be running."""
        el = self._iface.variables.get(name)
        if el is None:
            raise FmuError(f"FMU '{self.path}' has no variable '{name}'", path=self.path)
        if self._adapter is None or self._adapter.c is None:
            raise FmuError(f"FMU block '{self.name}' is not running: get('{name}') needs a "
                           "started FMU (run it in a Master first)", path=self.path)
        ad = self._adapter
        if el.access == "String":
            return ad.get_strings([el.vr])[0]
        if el.access == "Binary":
            return ad.get_binaries([el.vr])[0]
        if el.access == "Clock":
            raise FmuError(f"FMU '{self.path}': '{name}' is a clock; clocks are not supported",
                           path=self.path)
        buf = ad.buffer(el.access, el.count)
        s = ad.function("Get", el.access)(*ad.args(ad.vrs([el.vr]), 1, buf, el.count))
        if s > 1:
            self._fail(f"fmi{self.fmi_version}Get{el.access}", s)
        arr = np.ctypeslib.as_array(buf).copy()
        return arr[0].item() if el.shape == () else arr.reshape(el.shape)

    # ------------------------------------------------------------ the end
    def _stop(self) -> None:
        ad = self._adapter
        if ad is None or ad.c is None:
            return
        if self._state in ("running", "terminated_by_fmu"):
            s = getattr(ad.dll, f"fmi{self.fmi_version}Terminate")(ad.c)
            self._state = "terminated" if s <= 1 else "failed"
        if self._state == "failed":
            ad.free()
            self._adapter = None
            self._state = "new"

    def reset(self) -> None:
        """Forget the current run; the next ``start`` resets the FMU instance
        (fmi2Reset / fmi3Reset) without extracting or loading it again."""
        if self._adapter is not None and self._state == "running":
            self._stop()

    def close(self) -> None:
        """Free the instance and remove the extracted folder."""
        if getattr(self, "_adapter", None) is not None:
            self._adapter.free()
            self._adapter = None
        if getattr(self, "_cleanup", None) is not None:
            self._cleanup()
