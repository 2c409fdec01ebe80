"""An FMU in a worker process of its own: the same block, over a pipe.

``FmuBlock(path, ..., isolate=True)`` makes an :class:`IsolatedFmuBlock`.
The parent reads the model description and extracts the FMU (so it owns,
and always removes, the folder); a worker process (``python -m
toolbox.fmi.worker``) loads the binary into an ordinary in-process
:class:`~toolbox.fmi.FmuBlock` and runs it on the parent's orders.

Protocol
    A step's inputs and outputs travel through a shared-memory block (a
    memfd both processes map): one float64, int64 and uint8 area each for
    inputs and outputs, laid out port by port in the order of the ports, the
    time and step, a few control words (command and reply sequence numbers,
    the status) and a message area (JSON: an error, a terminate request).
    Each side spins on the sequence numbers for a while and then sleeps on a
    pipe, on which the other side writes a wake-up frame when it sees it
    asleep; so a busy run never waits for the kernel's scheduler, and an idle
    worker costs nothing. The rare commands (load, start, get, terminate)
    go through the pipe with a JSON payload. A step is one round trip:
    ``advance`` sets the inputs, steps, and writes the outputs that depend on
    no input at the new time, which the next ``output`` then reads without
    asking. Outputs with direct feedthrough cost a second round trip (set
    inputs, get outputs).
Crashes and hangs
    A worker that dies (a segfault, ``abort()`` or ``exit()`` inside the FMU)
    closes the pipe: the block raises :class:`~toolbox.errors.FmuError`
    naming the FMU, the FMI call, the time and the signal or exit status, and
    the master keeps the partial result. With ``timeout`` (s), a call that
    takes longer kills the worker and raises the same kind of error. Ctrl-C
    interrupts the wait at once and kills the worker. The next ``start``
    launches a new worker. The worker ignores SIGINT, ends when the pipe
    closes (its parent is gone), and is killed with its parent even inside a
    hanging FMU call (``PR_SET_PDEATHSIG``, asked for when the block is
    created on the main thread: prctl(2) ties it to the spawning thread).
"""
from __future__ import annotations

import json
import math
import mmap
import os
import platform
import select
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np

from toolbox.errors import ConfigurationError, FmuError, SimulationTerminated
from toolbox.fmi.archive import extract_fmu
from toolbox.fmi.block import FmuBlock, _log_categories
from toolbox.fmi.description import interface as describe

__all__ = ["IsolatedFmuBlock", "Layout", "encode", "decode", "put_message", "get_message"]

OK, ERROR, TERMINATED, WAKE = 0, 1, 2, 255
# the shared block: t, dt (float64); control words (int64); a message area
CMD_SEQ, OP, REP_SEQ, STATUS, WORKER_SLEEPS, PARENT_SLEEPS, MSG_LEN = range(7)
_CTL = 8
_MSG = 1 << 14
_HEAD = 16 + 8 * _CTL + _MSG
# Waiting: spin on the shared block for a while (a wake-up through the kernel
# costs tens of microseconds on a virtual machine), then sleep on the pipe.
# Spinning relies on x86's ordered stores (outputs are written before the
# sequence number); elsewhere every message also goes through the pipe, whose
# system calls order memory.
# sequence-number checks before sleeping (TOOLBOX_ISOLATED_SPIN overrides; 0: pipe only)
SPIN = int(os.environ.get("TOOLBOX_ISOLATED_SPIN", 4000 if platform.machine().lower() in
                          ("x86_64", "amd64", "i686", "x86") else 0))
WAKE_FRAME = bytes([WAKE]) + struct.pack("<I", 0)
_KINDS = (("float", np.float64), ("int", np.int64), ("bool", np.uint8))


def encode(value):
    """JSON-able form of a start or parameter value (bytes as hex)."""
    if isinstance(value, (bytes, bytearray)):
        return {"hex": bytes(value).hex()}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def decode(value):
    if isinstance(value, dict) and set(value) == {"hex"}:
        return bytes.fromhex(value["hex"])
    return value


class Layout:
    """Where each port's values live in the shared block; both processes
    build it from the same ports."""

    def __init__(self, inputs, outputs):
        self.size = _HEAD
        self.areas = {}
        self.ports = {}
        for side, ports in (("in", inputs), ("out", outputs)):
            for kind, dtype in _KINDS:
                chosen = [p for p in ports if p.kind == kind]
                n = sum(p.size for p in chosen)
                off = self.size
                self.areas[side, kind] = (off, n, dtype)
                k = 0
                for p in chosen:
                    self.ports[side, p.name] = (kind, k, p.size, p.shape)
                    k += p.size
                self.size += -(-n * np.dtype(dtype).itemsize // 8) * 8
        self.size = max(self.size, mmap.PAGESIZE)

    def views(self, buf):
        head = np.frombuffer(buf, np.float64, 2, 0)
        ctl = np.frombuffer(buf, np.int64, _CTL, 16)
        msg = np.frombuffer(buf, np.uint8, _MSG, 16 + 8 * _CTL)
        areas = {key: np.frombuffer(buf, dtype, n, off) for key, (off, n, dtype) in
                 self.areas.items()}
        return head, ctl, msg, areas


def put_message(ctl, msg, body: dict):
    data = json.dumps(body).encode()[:_MSG]
    msg[:len(data)] = np.frombuffer(data, np.uint8)
    ctl[MSG_LEN] = len(data)


def get_message(ctl, msg) -> dict:
    try:
        return json.loads(bytes(msg[:int(ctl[MSG_LEN])]).decode("utf-8", "replace"))
    except ValueError:
        return {"type": "ProtocolError", "message": "unreadable reply from the worker"}


def _write(areas, layout, side, names, values):
    for name in names:
        kind, off, size, shape = layout.ports[side, name]
        area = areas[side, kind]
        if shape == ():
            area[off] = values[name]
        else:
            area[off:off + size] = np.ravel(values[name])


def _read(areas, layout, side, names, dtypes):
    y = {}
    for name in names:
        kind, off, size, shape = layout.ports[side, name]
        v = areas[side, kind][off:off + size].astype(dtypes[kind])
        y[name] = v[0].item() if shape == () else v.reshape(shape)
    return y


_DTYPES = {"float": np.float64, "int": np.int64, "bool": np.bool_}


def _kill(proc):
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def _cleanup(folder, state):
    _kill(state.get("proc"))
    shutil.rmtree(folder, ignore_errors=True)


class IsolatedFmuBlock(FmuBlock):
    """An :class:`~toolbox.fmi.FmuBlock` running in a worker process: what
    ``FmuBlock(path, ..., isolate=True)`` makes.

    Takes the arguments of ``FmuBlock`` and ``timeout`` (s, the longest any
    call into the worker may take; None waits for ever, and Ctrl-C still
    interrupts).
    """

    def __init__(self, path, name: str | None = None, params: Mapping[str, Any] | None = None,
                 *, interface: str | None = None, solver: str = "euler", substeps: int = 1,
                 vectors: bool = True, start: Mapping[str, Any] | None = None,
                 sample_period: float | None = None, timeout: float | None = None,
                 log_categories=None, feedthrough=None, rtol: float | None = None,
                 atol: float | None = None, max_step: float | None = None,
                 recording: str = "toolbox", input_derivatives: bool = False,
                 isolate: bool = True):
        if not isolate:
            raise ConfigurationError("IsolatedFmuBlock runs the FMU in a worker process: make "
                                     "FmuBlock(...) for one in this process")
        if timeout is not None and not (isinstance(timeout, (int, float)) and
                                        math.isfinite(timeout) and timeout > 0):
            raise ConfigurationError(f"timeout {timeout!r} must be a positive number of seconds")
        self._describe(path, interface, solver, substeps)
        self._cvode_settings(rtol, atol, max_step)
        self._check_input_derivatives(input_derivatives)
        self.timeout = timeout
        self._held_values: dict = {}
        self._dir = extract_fmu(self.path)
        self._state = {"proc": None}
        self._cleanup = weakref.finalize(self, _cleanup, str(self._dir), self._state)
        try:
            self._adopt(describe(self.model_description, vectors=vectors, start=start,
                                 path=self.path), feedthrough)
            for pname, value in (params or {}).items():
                if pname in self._param_el:
                    self.check_value(pname, value)
            super().__init__(name or self._ident, params, sample_period=sample_period)
            self._options = {"path": self.path, "name": self.name, "interface": self.interface,
                             "solver": solver, "substeps": substeps, "vectors": vectors,
                             "start": {k: encode(v) for k, v in (start or {}).items()},
                             "params": {k: encode(v) for k, v in (params or {}).items()},
                             "extracted": str(self._dir),
                             "log_categories": _log_categories(log_categories),
                             "cvode": self.cvode_options, "recording": recording,
                             "input_derivatives": bool(input_derivatives),
                             # as resolved here (checked): output -> its inputs
                             "feedthrough": None if feedthrough is None else
                             {k: list(v) for k, v in self.feedthrough.items()}}
            self._layout = Layout(self.inputs, self.outputs)
            self._in_names = [p.name for p in self.inputs]
            self._free_names = [p.name for p in self.outputs if not self.depends_on(p.name)]
            self._all_names = [p.name for p in self.outputs]
            self._t = None
            self._spawn()       # loads the FMU: a broken one fails here, as in-process
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ worker
    def _spawn(self):
        fd = os.memfd_create("toolbox-fmu")
        os.ftruncate(fd, self._layout.size)
        self._shm = mmap.mmap(fd, self._layout.size)
        self._head, self._ctl, self._msg, self._areas = self._layout.views(self._shm)
        cmd_r, cmd_w = os.pipe()
        rep_r, rep_w = os.pipe()
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "toolbox.fmi.worker", str(cmd_r), str(rep_w), str(fd),
                 str(self._layout.size),
                 # the kernel's parent-death signal follows the spawning *thread*
                 # (prctl(2)): only ask for it from the main thread; elsewhere the
                 # pipe's end-of-file still ends an idle worker
                 "1" if threading.current_thread() is threading.main_thread() else "0"],
                pass_fds=(cmd_r, rep_w, fd), stdin=subprocess.DEVNULL, stdout=sys.stderr.fileno()
                if _has_fileno(sys.stderr) else subprocess.DEVNULL, close_fds=True)
        finally:
            os.close(cmd_r)
            os.close(rep_w)
            os.close(fd)
        self._state["proc"] = proc
        self._cmd, self._rep = cmd_w, rep_r
        self._prefetched = None
        reply = self._ask(b"I", self._options, call="loading and instantiating the FMU")
        expect = [[p.name, list(p.shape), p.kind] for p in self.inputs + self.outputs]
        if reply.get("ports") != expect:
            raise FmuError(f"FMU '{self.path}': the worker sees other ports than this process "
                           f"({reply.get('ports')} against {expect})", path=self.path)

    def _alive(self) -> bool:
        proc = self._state.get("proc")
        return proc is not None and proc.poll() is None

    def _ask(self, op: bytes, payload=None, *, call: str):
        data = b"" if payload is None else json.dumps(payload).encode()
        try:
            os.write(self._cmd, op + struct.pack("<I", len(data)) + data)
            status = WAKE
            while status == WAKE:
                head = self._recv(5, call)
                status, n = head[0], struct.unpack("<I", head[1:])[0]
            body = json.loads(self._recv(n, call)) if n else {}
        except BrokenPipeError:
            raise self._died(call) from None
        except BaseException:       # Ctrl-C, a timeout: the worker cannot be trusted any more
            self._drop_worker()
            raise
        if status == OK:
            return body
        self._raise(status, body, call)

    def _raise(self, status: int, body: dict, call: str):
        """The worker's report of a failed command, raised here."""
        if status == TERMINATED:
            raise SimulationTerminated(body["message"], time=body["time"],
                                       completed=body["completed"])
        self._prefetched = None
        if body.get("type") == "FmuError":
            raise FmuError(body["message"], path=self.path, call=body.get("call"),
                           status=body.get("status"))
        raise FmuError(f"FMU '{self.path}' (block '{self.name}', isolated): "
                       f"{body.get('type')}: {body.get('message')}", path=self.path, call=call)

    def _hot(self, op: bytes, call: str) -> None:
        """One step's command through the shared block: spin for the reply,
        then sleep on the pipe (checking the worker and the timeout)."""
        ctl = self._ctl
        seq = int(ctl[CMD_SEQ]) + 1
        ctl[OP] = op[0]
        ctl[CMD_SEQ] = seq
        try:
            if not SPIN or ctl[WORKER_SLEEPS]:
                os.write(self._cmd, WAKE_FRAME)
            for k in range(SPIN):
                if ctl[REP_SEQ] == seq:
                    break
                if k & 63 == 63:
                    os.sched_yield()    # a busy core lets the worker (or another) run
            else:
                self._sleep_until(seq, call)
        except BrokenPipeError:
            raise self._died(call) from None
        except BaseException:
            self._drop_worker()
            raise
        status = int(ctl[STATUS])
        if status == OK:
            return
        self._raise(status, get_message(ctl, self._msg), call)

    def _sleep_until(self, seq: int, call: str):
        ctl = self._ctl
        ctl[PARENT_SLEEPS] = 1
        start = time.monotonic()
        proc = self._state["proc"]
        try:
            while ctl[REP_SEQ] != seq:
                ready, _, _ = select.select([self._rep], [], [], 0.001 if SPIN else 0.05)
                if ready and not os.read(self._rep, 5):
                    raise self._died(call)
                if proc.poll() is not None and ctl[REP_SEQ] != seq:
                    raise self._died(call)
                if self.timeout is not None and time.monotonic() - start > self.timeout:
                    raise self._timed_out(call)
        finally:
            ctl[PARENT_SLEEPS] = 0

    def _recv(self, n: int, call: str) -> bytes:
        out = b""
        while len(out) < n:
            ready, _, _ = select.select([self._rep], [], [], self.timeout)
            if not ready:
                raise self._timed_out(call)
            chunk = os.read(self._rep, n - len(out))
            if not chunk:
                raise self._died(call)
            out += chunk
        return out

    def _when(self) -> str:
        return f" at t = {self._t:g} s" if self._t is not None else ""

    def _died(self, call: str) -> FmuError:
        proc = self._state.get("proc")
        rc = proc.wait() if proc is not None else None
        self._drop_worker()
        if rc is not None and rc < 0:
            sig = signal.Signals(-rc)
            how = f"was killed by signal {sig.name} ({signal.strsignal(sig)})"
        else:
            how = f"exited with status {rc}"
        return FmuError(f"FMU '{self.path}' (block '{self.name}', isolated) crashed its worker "
                        f"process in {call}{self._when()}: the worker {how}. The run stopped "
                        "there; the result up to the last good step is kept",
                        path=self.path, call=call, status="crashed")

    def _timed_out(self, call: str) -> FmuError:
        self._drop_worker()
        return FmuError(f"FMU '{self.path}' (block '{self.name}', isolated) did not return from "
                        f"{call} within the timeout of {self.timeout:g} s{self._when()}; its "
                        "worker process was killed", path=self.path, call=call,
                        status="timeout")

    def _drop_worker(self):
        _kill(self._state.get("proc"))
        self._state["proc"] = None
        for fd in ("_cmd", "_rep"):
            if getattr(self, fd, None) is not None:
                try:
                    os.close(getattr(self, fd))
                except OSError:
                    pass
                setattr(self, fd, None)
        self._prefetched = None

    def _step_call(self) -> str:
        v = self.fmi_version
        return f"fmi{v}DoStep" if self.interface == "cs" else \
            f"the model-exchange step (fmi{v}GetDerivatives and the event functions)"

    # --------------------------------------------------------- lifecycle
    def _start(self, t0: float) -> None:
        if not self._cleanup.alive:
            raise FmuError(f"FMU block '{self.name}' was closed: create a new FmuBlock",
                           path=self.path)
        self._t = t0
        if not self._alive():
            self._spawn()
        given = getattr(self, "_given", ())
        self._ask(b"S", {"t0": t0,
                         "params": {k: encode(v) for k, v in self.p.items() if k in given},
                         "held": {k: encode(v) for k, v in self._held_values.items()}},
                  call="instantiation and initialisation")
        self._prefetched = t0

    def _inputs_held(self, values) -> None:
        self._held_values = dict(values)     # the worker's FmuBlock decides at the start

    def _output_free(self, t: float, u: dict) -> dict:
        self._t = t
        if self._prefetched is None or not math.isclose(t, self._prefetched, rel_tol=1e-12,
                                                        abs_tol=1e-15):
            self._head[0] = t
            self._hot(b"F", f"getting the outputs (fmi{self.fmi_version}Get*)")
            self._prefetched = t
        return _read(self._areas, self._layout, "out", self._free_names, _DTYPES)

    def _output(self, t: float, u: dict) -> dict:
        self._t = t
        if not self.has_feedthrough:
            return self._output_free(t, u)
        _write(self._areas, self._layout, "in", self._in_names, u)
        self._head[0] = t
        self._hot(b"O", f"setting inputs and getting outputs (fmi{self.fmi_version}Set* and "
                        "Get*)")
        return _read(self._areas, self._layout, "out", self._all_names, _DTYPES)

    def _advance(self, t: float, dt: float, u: dict) -> None:
        self._t = t
        _write(self._areas, self._layout, "in", self._in_names, u)
        self._head[0], self._head[1] = t, dt
        self._prefetched = None
        self._hot(b"A", self._step_call())
        self._prefetched = t + dt

    def _stop(self) -> None:
        if self._alive():
            try:
                self._ask(b"T", call=f"fmi{self.fmi_version}Terminate")
            except FmuError:
                pass

    def get(self, name: str):
        """The current value of any variable, by FMI name (see FmuBlock.get)."""
        if not self._alive():
            raise FmuError(f"FMU block '{self.name}' has no running worker: run it first",
                           path=self.path)
        return decode(self._ask(b"G", {"name": name}, call=f"reading '{name}'")["value"])

    def reset(self) -> None:
        pass

    def close(self) -> None:
        """End the worker and remove the extracted folder."""
        if self._alive():
            try:
                os.write(self._cmd, b"Q" + struct.pack("<I", 0))
                self._state["proc"].wait(timeout=2)
            except Exception:
                pass
        if getattr(self, "_cmd", None) is not None or self._state.get("proc") is not None:
            self._drop_worker()
        if getattr(self, "_cleanup", None) is not None:
            self._cleanup()

    @property
    def worker_pid(self) -> int | None:
        """The worker process's id, or None when none runs."""
        proc = self._state.get("proc")
        return proc.pid if proc is not None and proc.poll() is None else None


def _has_fileno(stream) -> bool:
    try:
        stream.fileno()
        return True
    except (AttributeError, OSError, ValueError):
        return False
