"""The worker process of an isolated FMU (see :mod:`toolbox.fmi.isolated`).

``python -m toolbox.fmi.worker CMD_FD REPLY_FD SHM_FD SHM_SIZE``: reads
commands from CMD_FD, answers on REPLY_FD, moves values through the shared
block. It ignores SIGINT (the parent handles Ctrl-C and kills it) and dies
with its parent.
"""
from __future__ import annotations

import ctypes
import json
import mmap
import os
import signal
import struct
import sys

OK, ERROR, TERMINATED = 0, 1, 2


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


def main(argv):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent()
    cmd, rep, shm_fd, size = (int(a) for a in argv)
    buf = mmap.mmap(shm_fd, size)

    from toolbox.errors import SimulationTerminated, ToolboxError
    from toolbox.fmi.block import FmuBlock
    from toolbox.fmi.isolated import _DTYPES, Layout, _read, _write, decode, encode

    def reply(status, body=None):
        data = b"" if body is None else json.dumps(body).encode()
        os.write(rep, bytes([status]) + struct.pack("<I", len(data)) + data)

    blk = layout = head = areas = None
    in_names = free_names = all_names = []
    while True:
        header = _read_exact(cmd, 5)
        if header is None:                  # the parent is gone
            break
        op, n = header[:1], struct.unpack("<I", header[1:])[0]
        payload = json.loads(_read_exact(cmd, n)) if n else None
        if op == b"Q":
            break
        try:
            if op == b"I":
                o = payload
                blk = FmuBlock(o["path"], o["name"], {k: decode(v) for k, v in
                                                      o["params"].items()},
                               interface=o["interface"], solver=o["solver"],
                               substeps=o["substeps"], vectors=o["vectors"],
                               start={k: decode(v) for k, v in o["start"].items()},
                               extracted=o["extracted"])
                layout = Layout(blk.inputs, blk.outputs)
                head, areas = layout.views(buf)
                in_names = [p.name for p in blk.inputs]
                free_names = [p.name for p in blk.outputs if not blk.depends_on(p.name)]
                all_names = [p.name for p in blk.outputs]
                reply(OK, {"ports": [[p.name, list(p.shape), p.kind]
                                     for p in blk.inputs + blk.outputs]})
            elif op == b"S":
                for k, v in payload["params"].items():
                    blk.set_param(k, decode(v))
                blk._start(payload["t0"])
                _write(areas, layout, "out", free_names, blk._output_free(payload["t0"], {}))
                reply(OK)
            elif op == b"A":
                t, dt = float(head[0]), float(head[1])
                blk._advance(t, dt, _read(areas, layout, "in", in_names, _DTYPES))
                _write(areas, layout, "out", free_names, blk._output_free(t + dt, {}))
                reply(OK)
            elif op == b"F":
                _write(areas, layout, "out", free_names, blk._output_free(float(head[0]), {}))
                reply(OK)
            elif op == b"O":
                t = float(head[0])
                y = blk._output(t, _read(areas, layout, "in", in_names, _DTYPES))
                _write(areas, layout, "out", all_names, y)
                reply(OK)
            elif op == b"T":
                blk._stop()
                reply(OK)
            elif op == b"G":
                reply(OK, {"value": encode(blk.get(payload["name"]))})
            else:
                reply(ERROR, {"type": "ProtocolError", "message": f"unknown command {op!r}"})
        except SimulationTerminated as exc:
            reply(TERMINATED, {"message": str(exc), "time": exc.time,
                               "completed": exc.completed})
        except ToolboxError as exc:
            reply(ERROR, {"type": "FmuError" if type(exc).__name__ == "FmuError" else
                          type(exc).__name__, "message": str(exc),
                          "call": getattr(exc, "call", None),
                          "status": getattr(exc, "status", None)})
        except Exception as exc:      # a bug, or a bad value: say it, keep serving
            reply(ERROR, {"type": type(exc).__name__, "message": str(exc)})
    if blk is not None:
        blk.close()


if __name__ == "__main__":
    main(sys.argv[1:])
