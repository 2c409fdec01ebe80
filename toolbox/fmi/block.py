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
import shutil
import weakref
from collections import deque
from pathlib import Path
from typing import Any, Mapping

from toolbox.core.block import Block
from toolbox.core.ports import Param, Port
from toolbox.errors import FmuError
from toolbox.fmi.archive import check_archive, extract_fmu

__all__ = ["FmuBlock", "read_description"]

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_FLOAT = {"Real", "Float64"}
_INT = {"Integer", "Int32", "Enumeration"}
_BOOL = {"Boolean"}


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

    Attributes
    ----------
    model_description : fmpy.model_description.ModelDescription
    fmi_version : int
        2 or 3.
    skipped : list of str
        Variables not exposed as ports (string, binary, clock, array, and
        sized integer or 32-bit float variables).
    """

    def __init__(self, path, name: str | None = None, params: Mapping[str, Any] | None = None):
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
        ins, outs, prms = [], [], []
        self._vars = {}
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
            elif v.causality == "input":
                ins.append(Port(_portname(v.name), (), _unit(v), v.description or "", kind,
                                default=_start(v)))
            else:
                outs.append(Port(_portname(v.name), (), _unit(v), v.description or "", kind))
        self._port_var = {_portname(n): v for n, v in self._vars.items()}
        self.inputs, self.outputs, self.params = tuple(ins), tuple(outs), tuple(prms)
        input_names = {p.name for p in ins}
        ft = {}
        declared = {u.variable.name: u for u in md.outputs}
        for p in outs:
            var = self._port_var[p.name]
            unk = declared.get(var.name)
            if unk is None or unk.dependencies is None:
                ft[p.name] = tuple(input_names)          # not declared: assume direct
            else:
                ft[p.name] = tuple(_portname(d.name) for d in unk.dependencies
                                   if _portname(d.name) in input_names)
        self.feedthrough = ft
        super().__init__(name or self._ident, params)
        self._fmu = None
        self._state = "new"
        self._log: deque[str] = deque(maxlen=20)
        self._prepare_arrays()

    # ------------------------------------------------------------ helpers
    def _prepare_arrays(self):
        c_vr = ctypes.c_uint32 if self.fmi_version == 3 else ctypes.c_uint
        c_int = ctypes.c_int32 if self.fmi_version == 3 else ctypes.c_int
        c_bool = ctypes.c_bool if self.fmi_version == 3 else ctypes.c_int
        ctype = {"float": ctypes.c_double, "int": c_int, "bool": c_bool}

        def group(ports):
            out = {}
            for kind in ("float", "int", "bool"):
                names = [p.name for p in ports if p.kind == kind]
                if names:
                    vrs = [self._port_var[n].valueReference for n in names]
                    out[kind] = (names, (c_vr * len(vrs))(*vrs), (ctype[kind] * len(vrs))(),
                                 len(vrs))
            return out

        self._in = group(self.inputs)
        self._out = group(self.outputs)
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

    def _set_values(self, group: dict, values: Mapping[str, Any] | None, t=None):
        for kind, (names, vrs, buf, n) in group.items():
            if values is not None:
                for k, name in enumerate(names):
                    buf[k] = values[name]
            args = (vrs, n, buf) if self.fmi_version == 2 else (vrs, n, buf, n)
            s = self._set[kind](self._c, *args)
            if s > 1:
                self._fail(self._set_name[kind], s, t)

    def _apply_params(self):
        groups: dict[str, tuple[list, list]] = {}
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
        self._t = t0

    def _input_defaults(self):
        return {p.name: (p.default if p.default is not None else
                         {"float": 0.0, "int": 0, "bool": False}[p.kind]) for p in self.inputs}

    def _output(self, t: float, u: dict) -> dict:
        if self._direct:
            self._set_values(self._in, u, t)
        y = {}
        v2 = self.fmi_version == 2
        for kind, (names, vrs, buf, n) in self._out.items():
            s = self._get[kind](self._c, vrs, n, buf) if v2 else \
                self._get[kind](self._c, vrs, n, buf, n)
            if s > 1:
                self._fail(self._get_name[kind], s, t)
            if kind == "bool":
                for k, name in enumerate(names):
                    y[name] = bool(buf[k])
            else:
                for k, name in enumerate(names):
                    y[name] = buf[k]
        return y

    def _advance(self, t: float, dt: float, u: dict) -> None:
        if self._in:
            self._set_values(self._in, u, t)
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
