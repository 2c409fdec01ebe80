"""The worker process of an isolated FMU (see :mod:`toolbox.fmi.isolated`).

``python -m toolbox.fmi.worker CMD_FD REPLY_FD SHM_FD SHM_SIZE DIE_WITH_PARENT``: runs an
in-process FmuBlock on the parent's commands: the step commands through the
shared block, the rare ones through the pipe. It ignores SIGINT (the parent
handles Ctrl-C and kills it) and dies with its parent.
"""
from __future__ import annotations

import ctypes
import json
import mmap
import os
import select
import signal
import struct
import sys


def _die_with_parent():
    try:
        libc = ctypes.CDLL(None)
        libc.prctl(1, signal.SIGKILL)          # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:
        sys.exit(0)


def _read_exact(fd, n):
    out = b""
    while len(out) < n:
        chunk = os.read(fd, n - len(out))
        if not chunk:
            return None
        out += chunk
    return out


class Worker:
    def __init__(self, cmd, rep, buf):
        from toolbox.fmi import isolated as iso

        self.iso = iso
        self.cmd, self.rep, self.buf = cmd, rep, buf
        self.blk = None
        self.layout = iso.Layout((), ())
        self.head, self.ctl, self.msg, self.areas = self.layout.views(buf)

    # ------------------------------------------------------- the rare commands
    def control(self, op, payload):
        from toolbox.fmi.block import FmuBlock

        iso, blk = self.iso, self.blk
        if op == b"I":
            o = payload
            blk = self.blk = FmuBlock(
                o["path"], o["name"], {k: iso.decode(v) for k, v in o["params"].items()},
                interface=o["interface"], solver=o["solver"], substeps=o["substeps"],
                vectors=o["vectors"], start={k: iso.decode(v) for k, v in o["start"].items()},
                extracted=o["extracted"], log_categories=o.get("log_categories"),
                feedthrough=o.get("feedthrough"), recording=o.get("recording", "toolbox"),
                input_derivatives=o.get("input_derivatives", False),
                **o.get("cvode", {}))
            self.layout = iso.Layout(blk.inputs, blk.outputs)
            self.head, self.ctl, self.msg, self.areas = self.layout.views(self.buf)
            self.in_names = [p.name for p in blk.inputs]
            self.free_names = [p.name for p in blk.outputs if not blk.depends_on(p.name)]
            self.all_names = [p.name for p in blk.outputs]
            return {"ports": [[p.name, list(p.shape), p.kind] for p in blk.inputs + blk.outputs]}
        if op == b"S":
            for k, v in payload["params"].items():
                blk.set_param(k, iso.decode(v))
            blk._inputs_held({k: iso.decode(v) for k, v in payload.get("held", {}).items()})
            blk._start(payload["t0"])
            iso._write(self.areas, self.layout, "out", self.free_names,
                       blk._output_free(payload["t0"], {}))
            return {}
        if op == b"T":
            blk._stop()
            return {}
        if op == b"G":
            return {"value": iso.encode(blk.get(payload["name"]))}
        raise ValueError(f"unknown command {op!r}")

    # ------------------------------------------------------------ a step
    def hot(self, op):
        iso, blk, L, A = self.iso, self.blk, self.layout, self.areas
        if op == ord("A"):
            t, dt = float(self.head[0]), float(self.head[1])
            blk._advance(t, dt, iso._read(A, L, "in", self.in_names, iso._DTYPES))
            iso._write(A, L, "out", self.free_names, blk._output_free(t + dt, {}))
        elif op == ord("F"):
            iso._write(A, L, "out", self.free_names, blk._output_free(float(self.head[0]), {}))
        elif op == ord("O"):
            y = blk._output(float(self.head[0]), iso._read(A, L, "in", self.in_names,
                                                          iso._DTYPES))
            iso._write(A, L, "out", self.all_names, y)
        else:
            raise ValueError(f"unknown step command {op!r}")

    @staticmethod
    def failure(exc):
        from toolbox.errors import SimulationTerminated, ToolboxError

        if isinstance(exc, SimulationTerminated):
            return 2, {"message": str(exc), "time": exc.time, "completed": exc.completed}
        if isinstance(exc, ToolboxError):
            return 1, {"type": "FmuError" if type(exc).__name__ == "FmuError" else
                       type(exc).__name__, "message": str(exc),
                       "call": getattr(exc, "call", None), "status": getattr(exc, "status", None)}
        return 1, {"type": type(exc).__name__, "message": str(exc)}

    # ------------------------------------------------------------- serving
    def run(self):
        iso = self.iso
        last = 0
        while True:
            ctl = self.ctl
            for k in range(iso.SPIN):
                if ctl[iso.CMD_SEQ] != last:
                    break
                if k & 63 == 63:
                    os.sched_yield()
            else:
                ctl[iso.WORKER_SLEEPS] = 1
                try:
                    while ctl[iso.CMD_SEQ] == last:
                        ready, _, _ = select.select([self.cmd], [], [],
                                                    0.001 if iso.SPIN else None)
                        if not ready:
                            continue
                        header = _read_exact(self.cmd, 5)
                        if header is None or header[:1] == b"Q":
                            return
                        op, n = header[:1], struct.unpack("<I", header[1:])[0]
                        if op[0] == iso.WAKE:
                            continue
                        payload = json.loads(_read_exact(self.cmd, n)) if n else None
                        try:
                            body, status = self.control(op, payload), iso.OK
                        except BaseException as exc:  # noqa: B902 - say it, keep serving
                            status, body = self.failure(exc)
                        data = json.dumps(body).encode()
                        os.write(self.rep, bytes([status]) + struct.pack("<I", len(data)) + data)
                        ctl = self.ctl           # the layout may have changed
                finally:
                    ctl[iso.WORKER_SLEEPS] = 0
            seq = int(ctl[iso.CMD_SEQ])
            try:
                self.hot(int(ctl[iso.OP]))
                ctl[iso.STATUS] = iso.OK
            except Exception as exc:
                status, body = self.failure(exc)
                iso.put_message(ctl, self.msg, body)
                ctl[iso.STATUS] = status
            last = seq
            ctl[iso.REP_SEQ] = seq
            if not iso.SPIN or ctl[iso.PARENT_SLEEPS]:
                os.write(self.rep, iso.WAKE_FRAME)


def main(argv):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cmd, rep, shm_fd, size, with_parent = (int(a) for a in argv)
    if with_parent:
        _die_with_parent()
    w = Worker(cmd, rep, mmap.mmap(shm_fd, size))
    try:
        w.run()
    finally:
        if w.blk is not None:
            w.blk.close()
    # the FMU is closed (or, after a fatal status, left as it is): the worker ends
    # here, without the interpreter's teardown and the libraries' destructors at
    # exit, where an FMU of another tool may still crash (PythonFMU 0.7.0's)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv[1:])
