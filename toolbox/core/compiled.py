"""A compiled executor for diagrams of FMUs: the master's step loop in C.

The master (:class:`toolbox.core.Master`) runs the FMU blocks of a diagram
by calling their FMI functions from Python at every step. For a diagram
made of in-process co-simulation FMUs (FMI 2 or 3) whose ports are float
scalars, :class:`FmuLoop` runs the same schedule in C (``c/tb_loop.c``,
compiled once per machine and cached like the fused loops): a table of
operations built once per run from the master's own plan (the evaluation
order, Gauss-Seidel or Jacobi, every block's ratio, which blocks set their
inputs before their outputs), each operation an FMI call through the
function pointer of the FMU the block has already loaded, with the block's
own value references and buffers. One call from Python runs a whole chunk
of steps and writes the recorded signals into the master's chunk buffers,
so the master's checks (non-finite values, the recorder, partial results)
are the same code for both, and the FMUs see the very calls, in the very
order, with the very values of the Python loop: the results are equal
bitwise.

A status the loop does not pass over (an error, a discard, a terminate
request) returns to the master at the operation that got it; the master
reports it through the block, as the Python loop would, and finishes the
run in Python. Blocks of other kinds, model exchange, isolated FMUs,
integer, boolean, string or array ports, and ``stop_when`` keep the
diagram on the Python loop.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

__all__ = ["FmuLoop", "eligible"]

_SOURCE = Path(__file__).with_name("c") / "tb_loop.c"
_LIB: list = []             # the loaded runtime, once per process


class _Op(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("advance", ctypes.c_int), ("version", ctypes.c_int),
                ("ratio", ctypes.c_int), ("fn", ctypes.c_void_p), ("c", ctypes.c_void_p),
                ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t), ("buf", ctypes.c_void_p),
                ("slots", ctypes.c_void_p), ("flag", ctypes.c_void_p * 3),
                ("last", ctypes.c_void_p)]


SET, GET, STEP = 0, 1, 2


def _runtime(when: str):
    """The compiled runtime's ``tb_run`` (built into the fusion cache once
    per machine; :class:`toolbox.core.fusion.NotYet` under ``when="auto"``
    the first time)."""
    if _LIB:
        return _LIB[0]
    from toolbox.core.fusion import library

    text = _SOURCE.read_text()
    lib, _ = library("tb_loop\n" + text, lambda: (text, ["tb_run"]), "tb_loop", when)
    fn = ctypes.CDLL(str(lib)).tb_run
    fn.restype = ctypes.c_int
    P = ctypes.c_void_p
    fn.argtypes = [P, ctypes.c_int, P, P, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                   ctypes.c_long, ctypes.c_long, ctypes.c_int, ctypes.c_int, P, P, ctypes.c_int,
                   ctypes.c_long, ctypes.POINTER(ctypes.c_long), ctypes.POINTER(ctypes.c_int),
                   ctypes.POINTER(ctypes.c_int)]
    _LIB.append(fn)
    return fn


def eligible(system) -> bool:
    """Whether every block of ``system`` is an in-process co-simulation FMU
    (FMI 2 or 3) with float scalar ports only."""
    from toolbox.fmi.block import FmuBlock

    if not system.blocks:
        return False
    for blk in system.blocks.values():
        if type(blk) is not FmuBlock or blk.interface != "cs":
            return False
        for p in (*blk.inputs, *blk.outputs):
            if p.kind != "float" or p.shape != ():
                return False
        access = {v.access for v in (*blk._iface.inputs, *blk._iface.outputs)}
        if not access <= {"Real", "Float64"}:
            return False
    return True


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


class FmuLoop:
    """The operations of one run (module docs), built after the blocks
    started (their FMUs instantiated): ``plan`` and ``advances`` are the
    master's (:meth:`Master._plan`), ``vals`` its signal slots."""

    def __init__(self, plan, advances, nslots: int, h: float, t0: float, jacobi: bool,
                 when: str = "always"):
        self._run = _runtime(when)
        self.h, self.t0, self.jacobi = float(h), float(t0), bool(jacobi)
        self.S = np.zeros(nslots)
        self.P = np.zeros(nslots)
        self._keep: list = []          # slot arrays the table points to
        ops, self.where = [], []       # where[o]: (block name, phase, call, advance index)
        freed = set()                  # blocks whose free outputs were read this step
        for q, blk, m, ins, outs, fn, _ in plan:
            slot_in, slot_out = dict(ins), dict(outs)
            if fn.__name__ == "_output_free":
                groups = blk._out_free
                freed.add(q)
            else:
                if blk._direct:
                    for g in blk._in:
                        ops.append(self._op(SET, 0, blk, m, g, [slot_in[n] for n, *_ in g.layout]))
                        self.where.append((q, "output", f"fmi{blk.fmi_version}Set{g.access}", -1))
                groups = blk._out_dep if q in freed else blk._out
            for g in groups:
                ops.append(self._op(GET, 0, blk, m, g, [slot_out[n] for n, *_ in g.layout]))
                self.where.append((q, "output", f"fmi{blk.fmi_version}Get{g.access}", -1))
        for a, (q, blk, m, ins, final, _) in enumerate(advances):
            slot_in = dict(ins)
            if blk.inputs and not blk._direct:
                for g in blk._in:
                    ops.append(self._op(SET, 1, blk, m, g, [slot_in[n] for n, *_ in g.layout]))
                    self.where.append((q, "advance", f"fmi{blk.fmi_version}Set{g.access}", a))
            ops.append(self._step(blk, m))
            self.where.append((q, "advance", f"fmi{blk.fmi_version}DoStep", a))
        self.ops = (_Op * len(ops))(*ops)
        self.n_ops = len(ops)
        self._k, self._rows, self._status = ctypes.c_long(), ctypes.c_int(), ctypes.c_int()
        self._rec = None

    def _op(self, kind, advance, blk, m, g, slots):
        sl = np.asarray(slots, dtype=np.intc)
        self._keep.append(sl)
        return _Op(kind, advance, blk.fmi_version, m, _address(g.get if kind == GET else g.set),
                   blk._adapter.c, ctypes.addressof(g.vrs), g.n, ctypes.addressof(g.buf),
                   sl.ctypes.data, (ctypes.c_void_p * 3)(), None)

    def _step(self, blk, m):
        ad = blk._adapter
        if blk.fmi_version == 2:
            return _Op(STEP, 1, 2, m, _address(ad.dll.fmi2DoStep), ad.c, None, 0, None, None,
                       (ctypes.c_void_p * 3)(), None)
        flags = (ctypes.c_void_p * 3)(*(ctypes.addressof(b) for b in ad._b[:3]))
        return _Op(STEP, 1, 3, m, _address(ad.dll.fmi3DoStep), ad.c, None, 0, None, None,
                   flags, ctypes.addressof(ad._d))

    def record_into(self, bufs: list[tuple[int, np.ndarray]]) -> None:
        """The master's chunk buffers: ``(slot, float64 array (chunk,))``."""
        self._bufs = [b for _, b in bufs]
        self._rec_slots = np.asarray([i for i, _ in bufs], dtype=np.intc)
        self._rec = (ctypes.c_void_p * max(1, len(bufs)))(*(b.ctypes.data for b in self._bufs))

    def hand_over(self, advances, k: int, phase: str, a: int) -> None:
        """The blocks' own bookkeeping as the Python loop leaves it at step
        ``k`` in ``phase`` (``"output"``, or ``"advance"`` up to advance
        ``a``): inputs already set by a direct-feedthrough evaluation, no
        cached free outputs, the time of the last advance (the blocks'
        messages say it)."""
        t0, h = self.t0, self.h
        for i, (_, blk, m, *_) in enumerate(advances):
            blk._inputs_set_at = t0 + k * h if (phase == "advance" and blk._direct) else None
            blk._free_cache = (None, None)
            upto = k if (phase == "advance" and i <= a) else k - 1
            blk._t = t0 + (upto - upto % m) * h if upto >= 0 else t0

    def run(self, vals: list, k: int, j: int, rows: int, n_steps: int):
        """Run up to ``rows`` steps from step ``k``, row ``j`` of the chunk;
        ``vals`` (the master's slots) in and out. Returns ``(k, rows done,
        None)`` or, where an operation stopped it, ``(k, rows done, (op
        index, status))``."""
        S = self.S
        S[:] = vals
        stopped = self._run(ctypes.addressof(self.ops), self.n_ops, S.ctypes.data,
                            self.P.ctypes.data, len(S), self.t0, self.h, k, n_steps, rows,
                            int(self.jacobi), ctypes.addressof(self._rec),
                            self._rec_slots.ctypes.data, len(self._rec_slots), j,
                            ctypes.byref(self._k), ctypes.byref(self._rows),
                            ctypes.byref(self._status))
        vals[:] = S.tolist()
        event = None if stopped < 0 else (stopped, self._status.value)
        return self._k.value, self._rows.value, event
