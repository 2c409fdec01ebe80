"""FMUs as blocks: FMI 2.0 and FMI 3.0 co-simulation through FMPy.

The FMU is extracted once, into a temporary folder removed by :meth:`close`
(or when the block is garbage-collected, or at interpreter exit). Each run of
the master calls ``start``: the first instantiates the FMU, later ones reset
the same instance, so a study reruns it without extracting or loading again.

Model-exchange-only FMUs are refused with a clear error: the block would
need an integrator and event handling of its own, and every FMU the toolbox
exports is co-simulation.

The hot path calls the FMI functions of the shared library directly with
preallocated value-reference and value arrays (FMPy loads the library and
declares the C signatures); a status above warning raises :class:`FmuError`
naming the file, the call and the status, with the FMU's last log messages.
"""
from __future__ import annotations

import ctypes
import re
import shutil
import weakref
from collections import deque
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from toolbox.core.block import Block
from toolbox.core.ports import Param, Port
from toolbox.errors import FmuError
from toolbox.fmi.archive import check_archive, extract_fmu

__all__ = ["FmuBlock", "read_description"]

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_FLOAT = {"Real", "Float64"}
_INT = {"Integer", "Int32", "Enumeration"}
_BOOL = {"Boolean"}
_ARRAY = re.compile(r"^(.+)\[(\d+)\]$")
_NP = {"float": np.float64, "int": np.int64, "bool": np.bool_}


def _status_name(s: int) -> str:
    return _STATUS[s] if 0 <= s < len(_STATUS) else f"illegal status {s}"


def read_description(folder: Path, path: str):
    """Read and check the model description of an extracted FMU."""
    from fmpy import read_model_description

    if not (folder / "modelDescription.xml").is_file():
        raise FmuError(f"'{path}' has no modelDescription.xml at its top level, so it is not an "
                       "FMU", path=path)
    import xml.etree.ElementTree as ET

    try:
        version = ET.parse(folder / "modelDescription.xml").getroot().get("fmiVersion")
    except ET.ParseError as exc:
        raise FmuError(f"'{path}': modelDescription.xml could not be read: {exc}",
                       path=path) from None
    if version != "2.0" and not str(version).startswith("3."):
        raise FmuError(f"'{path}' is an FMI {version} FMU; FmuBlock runs FMI 2.0 and 3.0 "
                       "co-simulation FMUs (convert it with its exporting tool)", path=path)
    try:
        md = read_model_description(str(folder), validate=False)
    except Exception as exc:
        raise FmuError(f"'{path}': modelDescription.xml could not be read: {exc}",
                       path=path) from None
    return md


def _unit(v) -> str:
    if v.unit:
        return v.unit
    dt = v.declaredType
    return getattr(dt, "unit", None) or "" if dt is not None else ""


def _start(v):
    if v.start is None:
        return None
    if v.type in _FLOAT:
        return float(v.start)
    if v.type in _INT:
        return int(float(v.start))
    if v.type in _BOOL:
        return v.start in ("true", "1", True)
    return v.start


class FmuBlock(Block):
    """A co-simulation FMU as a block.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    name : str, optional
        The block name; the model identifier by default.
    params : mapping, optional
        Start values of parameters by name (unknown names are an error).
    vectors : bool
        Group inputs and outputs with FMI structured array names
        (``pos[0]``, ``pos[1]``, ``pos[2]``, indices from 0 or 1, one unit)
        into one vector port ``pos`` of shape (3,). Dots in names become
        underscores in port names.
    sample_period : float, optional
        Step the FMU only every ``sample_period`` s (a whole multiple of the
        master's step), for a sampled FMU such as an exported controller.
    start : mapping, optional
        Start values, by FMI name, of other variables that may be set before
        initialisation (for example the states ``state.x`` of an exported
        model).

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    skipped : list of str
        Variables not exposed as ports (string, binary, clock, array, and
        sized integer or 32-bit float variables).
    """

    def __init__(self, path, name: str | None = None, params: Mapping[str, Any] | None = None,
                 *, vectors: bool = True, start: Mapping[str, Any] | None = None,
                 sample_period: float | None = None):
        self._vectors = vectors
        self._sample_period_arg = sample_period
        self._start_values = dict(start or {})
        self.path = str(check_archive(path))
        self._fmu = None
        self._dir = extract_fmu(self.path)
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self._dir), True)
        try:
            self._setup(name, params)
        except BaseException:
            self.close()
            raise

    def _setup(self, name, params):
        md = read_description(self._dir, self.path)
        self.model_description = md
        self.fmi_version = 2 if md.fmiVersion == "2.0" else 3
        if md.coSimulation is None:
            kind = "model exchange only" if md.modelExchange is not None else "no interface"
            raise FmuError(f"'{self.path}' is {kind}: FmuBlock runs co-simulation FMUs. Export "
                           "it for co-simulation, or wrap it with a solver (for example FMPy's "
                           "simulate_fmu)", path=self.path, call=None)
        import fmpy

        self._ident = md.coSimulation.modelIdentifier
        plat = fmpy.platform if self.fmi_version == 2 else fmpy.platform_tuple
        lib = self._dir / "binaries" / plat / f"{self._ident}{fmpy.sharedLibraryExtension}"
        if not lib.is_file():
            have = sorted(p.name for p in (self._dir / "binaries").glob("*")) \
                if (self._dir / "binaries").is_dir() else []
            raise FmuError(f"'{self.path}' has no binary for this platform ({plat}); it has: "
                           f"{', '.join(have) or 'none'}. Rebuild it for {plat}, or from its "
                           "sources/ if it ships them", path=self.path)
        self._lib = lib
        self.skipped = []
        prms = []
        self._vars = {}
        scalars = []            # (causality, kind, variable) of every port element
        for v in md.modelVariables:
            kind = ("float" if v.type in _FLOAT else "int" if v.type in _INT
                    else "bool" if v.type in _BOOL else None)
            if v.causality not in ("input", "output", "parameter"):
                continue
            if kind is None or v.dimensions:
                self.skipped.append(v.name)
                continue
            self._vars[v.name] = v
            if v.causality == "parameter":
                prms.append(Param(v.name, _start(v), _unit(v), v.description or ""))
            else:
                scalars.append((v.causality, kind, v))
        # ports: scalars, or vectors from structured names base[0], base[1], ...
        self._elements: dict[str, list] = {}     # port name -> its variables, in order
        ports = {"input": [], "output": []}
        groups: dict[tuple, list] = {}
        for caus, kind, v in scalars:
            m = _ARRAY.match(v.name) if self._vectors else None
            key = (caus, kind, m.group(1)) if m else (caus, kind, v.name, "scalar")
            groups.setdefault(key, []).append((int(m.group(2)) if m else None, v))
        for key, items in groups.items():
            caus, kind, base = key[:3]
            idx = [i for i, _ in items]
            units = {_unit(v) for _, v in items}
            if len(key) == 3 and len(units) == 1 and \
                    sorted(idx) in (list(range(len(idx))), list(range(1, len(idx) + 1))):
                items = sorted(items, key=lambda iv: iv[0])
                pname, shape = _portname(base), (len(items),)
            elif len(key) == 3:   # not a clean array: keep the elements as scalars
                for _, v in items:
                    self._add_port(ports, (caus, kind, v), [v], ())
                continue
            else:
                pname, shape = _portname(base), ()
            self._add_port(ports, (caus, kind, items[0][1]), [v for _, v in items], shape,
                           pname)
        self.inputs, self.outputs, self.params = (tuple(ports["input"]), tuple(ports["output"]),
                                                  tuple(prms))
        by_name = {v.name: v for v in md.modelVariables}
        self._start_vars = []
        for key, value in self._start_values.items():
            v = by_name.get(key)
            if v is None or v.type not in _FLOAT | _INT | _BOOL:
                raise FmuError(f"FMU '{self.path}': start= names '{key}', which is not a "
                               "variable of a real, integer or boolean type", path=self.path)
            if v.causality in ("input", "output", "independent") or \
                    v.variability == "constant" or (v.initial == "calculated"):
                raise FmuError(f"FMU '{self.path}': variable '{key}' ({v.causality}, initial "
                               f"{v.initial}) cannot be given a start value", path=self.path)
            kind = "float" if v.type in _FLOAT else "int" if v.type in _INT else "bool"
            self._start_vars.append((kind, v.valueReference, value))
        owner = {v.name: p.name for p in self.inputs for v in self._elements[p.name]}
        ft = {}
        declared = {u.variable.name: u for u in md.outputs}
        for p in self.outputs:
            deps: set[str] = set()
            for v in self._elements[p.name]:
                unk = declared.get(v.name)
                if unk is None or unk.dependencies is None:
                    deps |= set(owner.values())        # not declared: assume direct
                else:
                    deps |= {owner[d.name] for d in unk.dependencies if d.name in owner}
            ft[p.name] = tuple(sorted(deps))
        self.feedthrough = ft
        super().__init__(name or self._ident, params, sample_period=self._sample_period_arg)
        self._state = "new"
        self._log: deque[str] = deque(maxlen=20)
        self._prepare_arrays()

    def _add_port(self, ports, head, variables, shape, pname=None):
        caus, kind, v = head
        pname = pname or _portname(v.name)
        if pname in self._elements:
            raise FmuError(f"FMU '{self.path}': two variables map to the port name '{pname}'; "
                           "open it with vectors=False", path=self.path)
        self._elements[pname] = variables
        doc = v.description or ""
        start = [_start(w) for w in variables]
        default = None
        if caus == "input" and all(s is not None for s in start):
            default = start[0] if shape == () else np.array(start)
        ports[caus].append(Port(pname, shape, _unit(v), doc, kind, default=default))

    # ------------------------------------------------------------ helpers
    def _prepare_arrays(self):
        c_vr = ctypes.c_uint32 if self.fmi_version == 3 else ctypes.c_uint
        c_int = ctypes.c_int32 if self.fmi_version == 3 else ctypes.c_int
        c_bool = ctypes.c_bool if self.fmi_version == 3 else ctypes.c_int
        ctype = {"float": ctypes.c_double, "int": c_int, "bool": c_bool}

        def group(ports):
            """kind -> (ports as (name, offset, size, scalar), vrs, ctypes values,
            a numpy view on them, n)"""
            out = {}
            for kind in ("float", "int", "bool"):
                chosen = [p for p in ports if p.kind == kind]
                if not chosen:
                    continue
                layout, vrs = [], []
                for p in chosen:
                    elems = self._elements[p.name]
                    layout.append((p.name, len(vrs), len(elems), p.shape == ()))
                    vrs += [v.valueReference for v in elems]
                buf = (ctype[kind] * len(vrs))()
                view = np.ctypeslib.as_array(buf)
                out[kind] = (layout, (c_vr * len(vrs))(*vrs), buf, view, len(vrs))
            return out

        self._in = group(self.inputs)
        self._out = group(self.outputs)
        self._out_free = group([p for p in self.outputs if not self.depends_on(p.name)])
        self._out_dep = group([p for p in self.outputs if self.depends_on(p.name)])
        self._free_cache = (None, None)
        self._direct = self.has_feedthrough
        self._ctype = ctype
        self._c_vr = c_vr

    def _fail(self, call: str, status: int, t: float | None = None):
        msgs = "; ".join(self._log) if self._log else "the FMU logged nothing"
        when = f" at t = {t:g} s" if t is not None else ""
        self._state = "failed"
        raise FmuError(f"FMU '{self.path}' (block '{self.name}'): {call} returned "
                       f"{_status_name(status)}{when}. FMU log: {msgs}",
                       path=self.path, call=call, status=_status_name(status))

    def _logger2(self, env, instance, status, category, message):
        self._log.append(f"[{_status_name(status)}] {message.decode('utf-8', 'replace')}")

    def _logger3(self, env, status, category, message):
        self._log.append(f"[{_status_name(status)}] {message.decode('utf-8', 'replace')}")

    def _instantiate(self):
        md = self.model_description
        try:
            if self.fmi_version == 2:
                from fmpy import calloc, free
                from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                                       fmi2CallbackLoggerTYPE)
                from fmpy.logging import addLoggerProxy

                fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(self._dir),
                                modelIdentifier=self._ident, instanceName=self.name,
                                libraryPath=str(self._lib))
                cb = fmi2CallbackFunctions()
                cb.logger = fmi2CallbackLoggerTYPE(self._logger2)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                addLoggerProxy(ctypes.byref(cb))
                self._callbacks = cb
                fmu.instantiate(callbacks=cb)
            else:
                from fmpy.fmi3 import FMU3Slave

                fmu = FMU3Slave(guid=md.guid, unzipDirectory=str(self._dir),
                                modelIdentifier=self._ident, instanceName=self.name,
                                libraryPath=str(self._lib))
                fmu.instantiate(logMessage=self._logger3)
        except FmuError:
            raise
        except Exception as exc:
            raise FmuError(f"FMU '{self.path}': could not load or instantiate it: {exc}. FMU log: "
                           f"{'; '.join(self._log) or 'nothing'}", path=self.path,
                           call="instantiate") from None
        self._fmu = fmu
        dll, c = fmu.dll, fmu.component
        p = "fmi2" if self.fmi_version == 2 else "fmi3"
        getter = {"float": "GetReal", "int": "GetInteger", "bool": "GetBoolean"} \
            if self.fmi_version == 2 else {"float": "GetFloat64", "int": "GetInt32",
                                          "bool": "GetBoolean"}
        self._get_name = {k: p + n for k, n in getter.items()}
        self._set_name = {k: p + n.replace("Get", "Set") for k, n in getter.items()}
        self._get = {k: getattr(dll, n) for k, n in self._get_name.items()}
        self._set = {k: getattr(dll, n) for k, n in self._set_name.items()}
        self._c = c
        self._do_step = getattr(dll, p + "DoStep")
        if self.fmi_version == 3:
            self._flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
            self._flag_refs = tuple(ctypes.byref(f) for f in self._flags)

    def _call(self, name: str, *args, t=None):
        fn = getattr(self._fmu.dll, name)
        s = fn(self._c, *args)
        if s > 1:
            self._fail(name, s, t)
        return s

    def _set_values(self, group: dict, values: Mapping[str, Any], t=None):
        v2 = self.fmi_version == 2
        for kind, (layout, vrs, buf, view, n) in group.items():
            for name, off, size, scalar in layout:
                if scalar:
                    view[off] = values[name]
                else:
                    view[off:off + size] = values[name]
            s = self._set[kind](self._c, vrs, n, buf) if v2 else \
                self._set[kind](self._c, vrs, n, buf, n)
            if s > 1:
                self._fail(self._set_name[kind], s, t)

    def _apply_params(self):
        groups: dict[str, tuple[list, list]] = {}
        for kind, vr, value in self._start_vars:
            groups.setdefault(kind, ([], []))
            groups[kind][0].append(vr)
            groups[kind][1].append(value)
        for prm in self.params:
            v = self._vars[prm.name]
            value = self.p[prm.name]
            if value is None:
                continue
            kind = "float" if v.type in _FLOAT else "int" if v.type in _INT else "bool"
            groups.setdefault(kind, ([], []))
            groups[kind][0].append(v.valueReference)
            groups[kind][1].append(value)
        for kind, (vrs, vals) in groups.items():
            n = len(vrs)
            arr_vr = (self._c_vr * n)(*vrs)
            arr = (self._ctype[kind] * n)(*vals)
            args = (arr_vr, n, arr) if self.fmi_version == 2 else (arr_vr, n, arr, n)
            s = self._set[kind](self._c, *args)
            if s > 1:
                self._fail(self._set_name[kind] + " (parameters)", s)

    # ---------------------------------------------------------- lifecycle
    def _start(self, t0: float) -> None:
        if self._cleanup is None or not self._cleanup.alive:
            raise FmuError(f"FMU block '{self.name}' was closed: create a new FmuBlock",
                           path=self.path)
        self._log.clear()
        if self._fmu is not None and self._state in ("terminated", "ready"):
            self._call(("fmi2" if self.fmi_version == 2 else "fmi3") + "Reset")
        elif self._fmu is not None:
            self._free()
        if self._fmu is None:
            self._instantiate()
        if self.fmi_version == 2:
            self._call("fmi2SetupExperiment", 0, 0.0, t0, 0, 0.0)
            self._apply_params()
            self._set_values(self._in, self._input_defaults())
            self._call("fmi2EnterInitializationMode")
            self._call("fmi2ExitInitializationMode")
        else:
            self._apply_params()
            self._set_values(self._in, self._input_defaults())
            self._call("fmi3EnterInitializationMode", False, 0.0, t0, False, 0.0)
            self._call("fmi3ExitInitializationMode")
        self._state = "running"
        self._inputs_set_at = None
        self._free_cache = (None, None)

    def _input_defaults(self):
        return {p.name: (p.default if p.default is not None else
                         p.coerce(np.zeros(p.shape))) for p in self.inputs}

    def _output_free(self, t: float, u: dict) -> dict:
        """Only the outputs that depend on no input; the inputs are not set.
        Kept until the full evaluation at the same t, which then reads only
        the outputs that depend on the inputs."""
        y = self._get_outputs(self._out_free, t)
        self._free_cache = (t, y)
        return y

    def _output(self, t: float, u: dict) -> dict:
        if self._direct:
            self._set_values(self._in, u, t)
            self._inputs_set_at = t   # the master advances next with the same inputs
        t_free, free = self._free_cache
        self._free_cache = (None, None)
        if t_free == t and free is not None:
            return {**free, **self._get_outputs(self._out_dep, t)}
        return self._get_outputs(self._out, t)

    def _get_outputs(self, groups, t: float) -> dict:
        y = {}
        v2 = self.fmi_version == 2
        for kind, (layout, vrs, buf, view, n) in groups.items():
            s = self._get[kind](self._c, vrs, n, buf) if v2 else \
                self._get[kind](self._c, vrs, n, buf, n)
            if s > 1:
                self._fail(self._get_name[kind], s, t)
            vals = view.astype(_NP[kind])       # one fresh array; ports are views of it
            for name, off, size, scalar in layout:
                if scalar:
                    y[name] = vals[off].item()
                else:
                    y[name] = vals[off:off + size]
        return y

    def advance(self, t: float, dt: float, u: Mapping[str, Any] | None = None) -> None:
        """Public advance: always sets the inputs given here."""
        self._inputs_set_at = None
        self._free_cache = (None, None)
        super().advance(t, dt, u)

    def _advance(self, t: float, dt: float, u: dict) -> None:
        if self._in and self._inputs_set_at != t:
            self._set_values(self._in, u, t)
        self._inputs_set_at = None
        if self.fmi_version == 2:
            s = self._do_step(self._c, t, dt, 1)
            if s > 1:
                self._fail("fmi2DoStep", s, t)
        else:
            s = self._do_step(self._c, t, dt, True, *self._flag_refs)
            if s > 1:
                self._fail("fmi3DoStep", s, t)
            if self._flags[1].value:
                self._state = "failed"
                raise FmuError(f"FMU '{self.path}' (block '{self.name}') asked to terminate the "
                               f"simulation at t = {t:g} s (fmi3DoStep terminateSimulation)",
                               path=self.path, call="fmi3DoStep", status="terminate")

    def _stop(self) -> None:
        if self._fmu is None:
            return
        if self._state == "running":
            p = "fmi2" if self.fmi_version == 2 else "fmi3"
            s = getattr(self._fmu.dll, p + "Terminate")(self._c)
            self._state = "terminated" if s <= 1 else "failed"
        if self._state == "failed":
            self._free()

    def _free(self):
        if self._fmu is not None:
            try:
                self._fmu.freeInstance()
            except Exception:
                pass
            self._fmu = None
            self._state = "new"

    def reset(self) -> None:
        """Forget the current run; the next ``start`` resets the FMU instance
        (fmi2Reset / fmi3Reset) without extracting or loading it again."""
        if self._fmu is not None and self._state == "running":
            self._stop()

    def close(self) -> None:
        """Free the instance and remove the extracted folder."""
        self._free()
        if getattr(self, "_cleanup", None) is not None:
            self._cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def extracted_to(self) -> Path:
        """The temporary folder the FMU was extracted into."""
        return self._dir


def _portname(name: str) -> str:
    """FMI names may hold dots (``body.pos[1]``); port names may not."""
    return name.replace(".", "_")
