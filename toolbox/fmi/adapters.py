"""One small adapter per FMI version: the calls whose names, types and
signatures differ between FMI 2.0 and FMI 3.0, behind one interface.

FMPy loads the shared library and declares the C signatures; the adapters
call the library's functions directly (the block's hot path keeps the bound
functions and argument tuples they hand out). Every call that returns a
status above warning goes through ``fail(call, status)``, which raises.
"""
from __future__ import annotations

import ctypes
from collections.abc import Callable

__all__ = ["Fmi2", "Fmi3", "adapter_for"]

_C3 = {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8,
       "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
       "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64,
       "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool}
_C2 = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}


class _Adapter:
    version = 0
    prefix = ""
    ctypes_of: dict = {}

    def __init__(self, md, folder: str, ident: str, lib: str, interface: str, name: str,
                 fail: Callable[[str, int], None], log: Callable[[int, str], None],
                 log_categories=None):
        self.md, self.folder, self.ident, self.lib = md, folder, ident, lib
        self.log_categories = log_categories
        self.fatal = False      # after a fatal status no call is allowed (FMI 2 2.1.3, FMI 3 2.2.3)
        self.me = interface == "me"
        self.name = name
        self.fail = fail
        self._log = log
        self.fmu = None
        self.c = None
        self.dll = None
        self.vr_type = ctypes.c_uint

    def call(self, fn: str, *args) -> int:
        s = getattr(self.dll, self.prefix + fn)(self.c, *args)
        if s > 1:
            self.fail(self.prefix + fn, s)
        return s

    def vrs(self, refs) -> ctypes.Array:
        return (self.vr_type * len(refs))(*refs)

    def buffer(self, access: str, n: int) -> ctypes.Array:
        return (self.ctypes_of[access] * n)()

    def function(self, verb: str, access: str):
        """The C function that gets or sets values of one access type."""
        return getattr(self.dll, f"{self.prefix}{verb}{access}")

    def get_strings(self, refs):
        n = len(refs)
        out = (ctypes.c_char_p * n)()
        self.call("GetString", *self.args(self.vrs(refs), n, out, n)[1:])
        return [v.decode("utf-8", "replace") if v is not None else "" for v in out]

    def set_strings(self, refs, values):
        n = len(refs)
        arr = (ctypes.c_char_p * n)(*[v.encode("utf-8") for v in values])
        self.call("SetString", *self.args(self.vrs(refs), n, arr, n)[1:])

    def free(self):
        if self.fmu is not None:
            if self.fatal:
                # the standard allows no further call, fmiXFreeInstance included, and
                # unloading the library under a live instance can crash the process:
                # the instance, its library and the callbacks it was given (which it
                # may still call: its memory functions, its logger) are left as they
                # are for good, past the interpreter's own clearing at exit
                _abandon((self.fmu, getattr(self, "_callbacks", None)))
            else:
                try:
                    self.fmu.freeInstance()
                except Exception:
                    pass
            self.fmu = None
            self.c = None
        if not self.fatal:
            _LOGGERS.pop(getattr(self, "_log_key", None), None)

    def debug_logging(self):
        """The FMU's logging: on from instantiation (``loggingOn``, as FMPy's
        ``debug_logging`` has it), which most FMUs read as every category; with
        ``log_categories`` (a list of declared names, or "all") narrowed or
        widened by ``fmiXSetDebugLogging``. No call by default: some FMUs
        (PythonFMU's) then log nothing of a category list."""
        want = self.log_categories
        if want is None:
            return
        cats = [] if want == "all" else list(want)
        n = len(cats)
        arr = (ctypes.c_char_p * max(1, n))(*[c.encode("utf-8") for c in cats])
        s = getattr(self.dll, self.prefix + "SetDebugLogging")(self.c, True, n, arr)
        if s > 1:
            self.fail(self.prefix + "SetDebugLogging", s)


_ABANDONED: list = []   # instances after a fatal status: never freed, never unloaded


def _abandon(what) -> None:
    """Keep ``what`` for the process's life: a reference the interpreter
    never gives back, so that not even its clearing of modules at exit frees
    the objects an FMU may still point into."""
    _ABANDONED.append(what)
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(what))


# FMPy formats FMI 2 log messages (printf-style variadic calls) in a native
# proxy that forwards to ONE process-wide Python logger, the last registered.
# So the toolbox registers one logger that lives as long as the process and
# dispatches on the component environment; messages of other instances (FMPy's
# own) are printed as FMPy prints them.
_LOGGERS: dict[int, Callable] = {}
_KEYS = iter(range(1, 1 << 62))
_FMI2_LOGGER = None


def _register(fn) -> int:
    key = next(_KEYS)
    _LOGGERS[key] = fn
    return key


def _dispatch(env, instance, status, category, message):
    fn = _LOGGERS.get(env or 0)
    if fn is not None:
        fn(status, message)
    else:
        from fmpy.fmi2 import printLogMessage

        printLogMessage(env, instance, status, category, message)


def _fmi2_logger():
    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)
    return _FMI2_LOGGER


class Fmi2(_Adapter):
    version = 2
    prefix = "fmi2"
    ctypes_of = _C2

    def instantiate(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.logging import addLoggerProxy

        cls = FMU2Model if self.me else FMU2Slave
        fmu = cls(guid=self.md.guid, unzipDirectory=self.folder, modelIdentifier=self.ident,
                  instanceName=self.name, libraryPath=self.lib)
        cb = fmi2CallbackFunctions()
        cb.logger = _fmi2_logger()
        self._log_key = _register(self._log)
        cb.componentEnvironment = self._log_key
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        self._callbacks = cb
        fmu.instantiate(callbacks=cb, loggingOn=True)
        self.fmu, self.dll, self.c = fmu, fmu.dll, fmu.component
        self.debug_logging()
        from fmpy.fmi2 import fmi2EventInfo

        self._event_info = fmi2EventInfo()
        self._flags = (ctypes.c_int(), ctypes.c_int())
        self._status = ctypes.c_int()
        self._real = ctypes.c_double()

    def args(self, vrs, n, buf, nvalues):
        return (self.c, vrs, n, buf)

    def enter_initialization(self, t0: float):
        self.call("SetupExperiment", 0, 0.0, t0, 0, 0.0)
        self.call("EnterInitializationMode")

    def exit_initialization(self):
        self.call("ExitInitializationMode")

    def do_step(self, t: float, h: float) -> tuple[bool, float]:
        """(terminate requested, last successful time)."""
        return self.step_result(self.dll.fmi2DoStep(self.c, t, h, 1), t, h)

    def step_result(self, s: int, t: float, h: float) -> tuple[bool, float]:
        """What the status ``s`` of ``fmi2DoStep(t, h)`` means: (terminate
        requested, last successful time), or the error raised."""
        if s == 0 or s == 1:
            return False, t + h
        if s == 2:      # discard: a terminate request, or a step the FMU refused
            self.dll.fmi2GetBooleanStatus.argtypes = [ctypes.c_void_p, ctypes.c_int,
                                                      ctypes.POINTER(ctypes.c_int)]
            q = self.dll.fmi2GetBooleanStatus(self.c, 3, ctypes.byref(self._status))  # fmi2Terminated
            if q == 0 and self._status.value:
                self.dll.fmi2GetRealStatus.argtypes = [ctypes.c_void_p, ctypes.c_int,
                                                       ctypes.POINTER(ctypes.c_double)]
                r = self.dll.fmi2GetRealStatus(self.c, 2, ctypes.byref(self._real))  # LastSuccessfulTime
                return True, self._real.value if r == 0 else t
        self.fail("fmi2DoStep", s)
        return False, t

    # model exchange
    def set_time(self, t: float):
        s = self.dll.fmi2SetTime(self.c, t)
        if s > 1:
            self.fail("fmi2SetTime", s)

    def completed_step(self) -> tuple[bool, bool]:
        a, b = self._flags
        self.call("CompletedIntegratorStep", 1, ctypes.byref(a), ctypes.byref(b))
        return bool(a.value), bool(b.value)

    def enter_event_mode(self):
        self.call("EnterEventMode")

    def update_discrete_states(self):
        """(more updates needed, terminate, states changed, next event time or None)."""
        ev = self._event_info
        self.call("NewDiscreteStates", ctypes.byref(ev))
        return (bool(ev.newDiscreteStatesNeeded), bool(ev.terminateSimulation),
                bool(ev.valuesOfContinuousStatesChanged),
                ev.nextEventTime if ev.nextEventTimeDefined else None)

    def enter_continuous_time_mode(self):
        self.call("EnterContinuousTimeMode")

    def derivatives_fn(self):
        return self.dll.fmi2GetDerivatives

    def get_binaries(self, refs):
        raise NotImplementedError("FMI 2.0 has no Binary type")

    set_binaries = get_binaries


class Fmi3(_Adapter):
    version = 3
    prefix = "fmi3"
    ctypes_of = _C3

    def instantiate(self):
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        cls = FMU3Model if self.me else FMU3Slave
        fmu = cls(guid=self.md.guid, unzipDirectory=self.folder, modelIdentifier=self.ident,
                  instanceName=self.name, libraryPath=self.lib)
        fmu.instantiate(loggingOn=True,
                        logMessage=lambda env, status, cat, msg: self._log(status, msg))
        self.fmu, self.dll, self.c = fmu, fmu.dll, fmu.component
        self.vr_type = ctypes.c_uint32
        self.debug_logging()
        self._b = tuple(ctypes.c_bool() for _ in range(5))
        self._d = ctypes.c_double()
        self._step_refs = (ctypes.byref(self._b[0]), ctypes.byref(self._b[1]),
                           ctypes.byref(self._b[2]), ctypes.byref(self._d))

    def args(self, vrs, n, buf, nvalues):
        return (self.c, vrs, n, buf, nvalues)

    def enter_initialization(self, t0: float):
        self.call("EnterInitializationMode", False, 0.0, t0, False, 0.0)

    def exit_initialization(self):
        self.call("ExitInitializationMode")

    def do_step(self, t: float, h: float) -> tuple[bool, float]:
        return self.step_result(self.dll.fmi3DoStep(self.c, t, h, True, *self._step_refs), t, h)

    def step_result(self, s: int, t: float, h: float) -> tuple[bool, float]:
        """What the status ``s`` of ``fmi3DoStep(t, h)`` and its flags
        (``_b``, ``_d``) mean: (terminate requested, last successful time)."""
        if s > 1:
            self.fail("fmi3DoStep", s)
        event, terminate, early = (b.value for b in self._b[:3])
        if terminate:
            return True, self._d.value
        if early:       # not allowed (instantiated with earlyReturnAllowed false)
            self.fail("fmi3DoStep (returned early, which was not allowed)", 3)
        return False, t + h

    def set_time(self, t: float):
        s = self.dll.fmi3SetTime(self.c, t)
        if s > 1:
            self.fail("fmi3SetTime", s)

    def completed_step(self) -> tuple[bool, bool]:
        a, b = self._b[0], self._b[1]
        self.call("CompletedIntegratorStep", True, ctypes.byref(a), ctypes.byref(b))
        return bool(a.value), bool(b.value)

    def enter_event_mode(self):
        self.call("EnterEventMode")

    def update_discrete_states(self):
        b = self._b
        self.call("UpdateDiscreteStates", *(ctypes.byref(x) for x in b), ctypes.byref(self._d))
        return (b[0].value, b[1].value, b[3].value, self._d.value if b[4].value else None)

    def enter_continuous_time_mode(self):
        self.call("EnterContinuousTimeMode")

    def derivatives_fn(self):
        return self.dll.fmi3GetContinuousStateDerivatives

    def get_binaries(self, refs):
        n = len(refs)
        sizes = (ctypes.c_size_t * n)()
        ptrs = (ctypes.POINTER(ctypes.c_uint8) * n)()
        self.call("GetBinary", self.vrs(refs), n, sizes, ptrs, n)
        return [ctypes.string_at(p, sizes[i]) if p else b"" for i, p in enumerate(ptrs)]

    def set_binaries(self, refs, values):
        n = len(refs)
        sizes = (ctypes.c_size_t * n)(*[len(v) for v in values])
        keep = [(ctypes.c_uint8 * max(1, len(v))).from_buffer_copy(v or b"\0") for v in values]
        ptrs = (ctypes.POINTER(ctypes.c_uint8) * n)(
            *[ctypes.cast(k, ctypes.POINTER(ctypes.c_uint8)) for k in keep])
        self.call("SetBinary", self.vrs(refs), n, sizes, ptrs, n)


def adapter_for(version: int):
    return Fmi2 if version == 2 else Fmi3
