"""A compiled executor for co-simulations with FMUs: the master's step loop in C.

The master (:class:`toolbox.core.Master`) runs the FMU blocks of a diagram
by calling their FMI functions from Python at every step, and its CasADi
blocks through the compiled functions of a fused group
(:class:`toolbox.core.fused_group.FusedGroup`). For a diagram made of
in-process FMUs (FMI 2 or 3; co-simulation, or model exchange under the
block's fixed-step solver, Euler or RK4, without discrete inputs) with
float, integer and boolean ports (scalars or vectors) and, optionally,
that fused group, :class:`FmuLoop` runs the same
schedule in C (``c/tb_loop.c``, compiled once per machine and cached like
the fused loops; integer and boolean values ride in the loop's doubles,
exactly): a table of operations built once per run from the
master's own plan (the evaluation order, Gauss-Seidel or Jacobi, every
block's ratio, which blocks set their inputs before their outputs), each
an FMI call through the function pointer of the FMU the block has already
loaded, with the block's own value references and buffers, or a call of
the group's generated function (the one its Python caller uses). One call
from Python runs a whole chunk of steps and writes the recorded signals
into the master's chunk buffers, so the master's checks (non-finite
values, the recorder, partial results) are the same code for both, and
the FMUs and the group see the very calls, in the very order, with the
very values of the Python loop: the results are equal bitwise.

A status the loop does not pass over (an error, a discard, a terminate
request) returns to the master at the operation that got it; the master
reports it through the block, as the Python loop would, and finishes the
run in Python. A model-exchange FMU's events (time events, state events
seen as sign changes of its event indicators, step events from
completedIntegratorStep) stop the loop too: the block runs the event
iteration and the rest of that step in Python, and the C loop goes on
from the next step. Blocks of other kinds, CVode, discrete inputs of
model exchange, isolated FMUs, UInt64 or matrix ports, and ``stop_when``
keep the diagram on the Python loop.
"""
from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

__all__ = ["FmuLoop", "eligible"]

_SOURCE = Path(__file__).with_name("c") / "tb_loop.c"
_LIB: list = []             # the loaded runtime, once per process
_P = ctypes.c_void_p


class _Op(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("advance", ctypes.c_int), ("version", ctypes.c_int),
                ("ratio", ctypes.c_int), ("fn", _P), ("c", _P), ("vr", _P),
                ("n", ctypes.c_size_t), ("buf", _P), ("slots", _P), ("flag", _P * 3),
                ("last", _P), ("arg", _P), ("res", _P), ("iw", _P), ("w", _P), ("dst", _P),
                ("nvr", ctypes.c_size_t), ("vtype", ctypes.c_int), ("me", _P * 6),
                ("solver", ctypes.c_int), ("substeps", ctypes.c_int), ("info", _P),
                ("z", _P), ("zp", _P), ("nz", ctypes.c_size_t), ("next_event", _P),
                ("who", _P)]


SET, GET, STEP, LOAD, TIME, CALL, STORE, COPY, INTEGRATE, LOOP, ITER = range(11)
EVENT = 100                 # a model-exchange advance stopped at an event
# how an algebraic loop stopped (the status of its TB_ITER)
LOOP_FAILED = {10: "not converged", 11: "singular", 12: "not finite"}


def _library(when: str):
    """The compiled runtime (``c/tb_loop.c``, built into the fusion cache
    once per machine; :class:`toolbox.core.compile_cache.NotYet` under
    ``when="auto"`` the first time), loaded once per process."""
    if _LIB:
        return _LIB[1]
    from toolbox.core.compile_cache import library

    text = _SOURCE.read_text()
    path, _ = library("tb_loop\n" + text, lambda: (text, ["tb_run"]), "tb_loop", when)
    lib = ctypes.CDLL(str(path))
    lib.tb_doing.argtypes = [_P]
    lib.tb_doing.restype = None
    lib.tb_now.restype = ctypes.c_char_p
    from toolbox import runtime

    # what the C loop runs now, for the watchdog's line (an FMU that hangs there)
    runtime.probe = lambda: (lib.tb_now() or b"").decode("utf-8", "replace") or None
    lib.tb_arm.restype = lib.tb_arm_crash.restype = None
    fn = lib.tb_run
    fn.restype = ctypes.c_int
    fn.argtypes = [_P, ctypes.c_int, _P, _P, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                   ctypes.c_long, ctypes.c_long, ctypes.c_int, ctypes.c_int, _P, _P, _P, _P,
                   ctypes.c_int, ctypes.c_long, ctypes.POINTER(ctypes.c_long),
                   ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int)]
    _LIB.extend([fn, lib])
    return lib


def _runtime(when: str):
    """The runtime's ``tb_run``, with SIGINT and SIGTERM seen at every step."""
    lib = _library(when)
    lib.tb_arm()                   # in front of the handlers of now (they may have changed)
    return _LIB[0]


def crash_reporter():
    """The runtime's ``tb_doing`` (say what runs now: the crash line's
    FMU) with its crash handler in front of SIGSEGV, SIGBUS, SIGFPE, SIGILL
    and SIGABRT; None where the runtime is not built yet (it is built the
    second time a compiled loop is asked for, :func:`_library`) or cannot
    be (no C compiler)."""
    from toolbox.core.compile_cache import NotYet
    from toolbox.errors import ConfigurationError

    try:
        lib = _library("auto")
    except (NotYet, ConfigurationError, OSError):
        return None
    lib.tb_arm_crash()
    return lib.tb_doing


def eligible(system, group=None) -> bool:
    """Whether every block of ``system`` is one the compiled loop calls (a
    block offering ``_native_ready()``: an in-process FMU, see the module
    docs) or a member of the fused ``group`` (compiled to a library,
    dense arguments), and there is at least one such block. Asked after the
    blocks started."""
    members = set(group.members) if group is not None else set()
    if group is not None and (getattr(group, "library", None) is None or not all(
            c.fn.sparsity_in(i).is_dense() for c in group.callers for i in range(c.fn.n_in()))
            or not all(c.fn.sparsity_out(i).is_dense() for c in group.callers
                       for i in range(c.fn.n_out()))):
        return False
    native = [b for q, b in system.blocks.items() if q not in members]
    return bool(native) and all(b._native_ready() for b in native)


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


class FmuLoop:
    """The operations of one run (module docs), built after the blocks
    started (their FMUs instantiated) from the master's
    :class:`~toolbox.core.schedule.Schedule` (its slots, floats and vectors,
    flattened here into one array)."""

    def __init__(self, schedule, jacobi: bool, group=None, when: str = "always"):
        self._run = _runtime(when)
        plan, advances, vals = schedule.evaluations, schedule.advances, schedule.values
        self.h, self.t0, self.jacobi = float(schedule.h), float(schedule.t0), bool(jacobi)
        sizes = [int(np.size(v)) for v in vals]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.sizes = sizes
        self.vector = [np.ndim(v) > 0 for v in vals]
        # each slot's kind, to give the master its values back as they were
        self.kinds = ["bool" if np.asarray(v).dtype == bool else
                      "int" if np.issubdtype(np.asarray(v).dtype, np.integer) else "float"
                      for v in vals]
        n = int(self.offsets[-1])
        self.S, self.P = np.zeros(n), np.zeros(n)
        self._keep: list = []          # what the table points to, kept alive
        self._group_lib = None         # the fused group's library, once loaded
        # op index -> (call names, info, solver time, next time event, its getter)
        self._integrations = {}
        ops, self.where = [], []       # where[o]: (block name, phase, call, advance index)
        self.freed = set()             # blocks whose free outputs were read this step
        self.solvers = {}              # TB_ITER's op index -> (algebraic loop's solver, iw)
        seg = 0
        for q, blk, m, ins, outs, _, _, kind in plan:
            if group is not None and blk is group:
                self._group_segment(ops, group, seg, m, ins, outs)
                seg += 1
                continue
            if kind == "loop":
                self._algebraic(ops, blk, m)
                continue
            self._evaluation(ops, q, blk, m, ins, outs, kind)
        for a, (q, blk, m, ins, _final, _) in enumerate(advances):
            if group is not None and blk is group:
                self._group_advance(ops, group, m, ins, a)
                continue
            for call in blk._native_calls("advance"):
                ops.append(self._native(call, 1, m, dict(ins), dict(ins)))
                self.where.append((q, "advance", call["call"], a))
        self.ops = (_Op * len(ops))(*ops)
        self.n_ops = len(ops)
        self._k, self._rows, self._status = ctypes.c_long(), ctypes.c_int(), ctypes.c_int()

    # ----------------------------------------------------------- the table
    def _evaluation(self, ops, q, blk, m, ins, outs, kind):
        slots = {**dict(ins), **dict(outs)}          # port names: inputs, outputs
        if kind == "free":
            what = "free"
            self.freed.add(q)
        else:
            what = "after free" if q in self.freed else "all"
        for call in blk._native_calls(what):
            ops.append(self._native(call, 0, m, slots, dict(ins)))
            self.where.append((q, "output", call["call"], -1))

    def _algebraic(self, ops, solver, m):
        """An algebraic loop (:class:`toolbox.core.algebraic.Solver`): TB_LOOP,
        its members' evaluations, TB_ITER jumping back to the first member
        until the tear values converge (the C side's notes)."""
        idx = [i for _, slot in solver.tears for i in self._index(slot)]
        n = len(idx)
        w = self._array(6 * n + 2 * n * n)
        iw = (ctypes.c_longlong * 4)()
        par = np.array([solver.s.tolerance, solver.s.relaxation])
        self._keep += [iw, par]
        begin = len(ops)
        where = (solver.name, "output", "algebraic loop", -1)
        ops.append(_Op(LOOP, 0, 0, m, n=n, slots=self._slots(idx), w=w.ctypes.data,
                       iw=ctypes.addressof(iw), dst=par.ctypes.data,
                       substeps=solver.s.max_iterations,
                       solver=0 if solver.s.method == "newton" else 1))
        self.where.append(where)
        for q, blk, mm, ins, outs, _, _, kind in solver.members:
            self._evaluation(ops, q, blk, mm, ins, outs, kind)
        self.solvers[len(ops)] = (solver, iw, w, n)
        ops.append(_Op(ITER, 0, 0, m, nvr=begin))
        self.where.append(where)

    def loop_counts(self) -> None:
        """The algebraic loops' iterations the C loop counted, into their
        solvers (as the Python loop counts them)."""
        for solver, iw, *_ in self.solvers.values():
            solver.iterations += int(iw[2])
            solver.worst = max(solver.worst, int(iw[3]))
            iw[2] = iw[3] = 0

    def loop_error(self, o: int, status: int, t: float):
        """The error of the algebraic loop whose TB_ITER (op ``o``) stopped."""
        solver, iw, w, n = self.solvers[o]
        r = np.array(w[2 * n:3 * n])
        why = {11: "the loop's Jacobian is singular (try method = \"fixed-point\")",
               12: "a residual is not finite"}.get(status)
        return solver._error(t, r, solver.s.max_iterations, why)

    def _index(self, slot: int) -> list[int]:
        o = int(self.offsets[slot])
        return list(range(o, o + self.sizes[slot]))

    def _values(self, layout, slot_of) -> list[int]:
        """The S index of every value of a call's group, in its buffer's order."""
        out: list[int] = []
        for name, size in layout:
            idx = self._index(slot_of[name])
            if len(idx) != size:
                raise ValueError(f"port '{name}': {size} values, its slot {len(idx)}")
            out += idx
        return out

    def _slots(self, idx) -> int:
        a = np.asarray(idx, dtype=np.intc)
        self._keep.append(a)
        return a.ctypes.data

    def _array(self, n: int) -> np.ndarray:
        a = np.zeros(max(1, n))
        self._keep.append(a)
        return a

    def _native(self, call: dict, advance: int, m: int, slots: dict, ins: dict):
        """One of a block's own calls (``_native_calls``) as an operation."""
        if call["kind"] == "integrate":
            x, dx, z, zp = call["x"], call["dx"], call["z"], call["zp"]
            info, at, ne = (ctypes.c_int * 3)(), ctypes.c_double(), ctypes.c_double()
            fns = (_P * 6)(*call["me"])
            self._keep += [x, dx, z, zp, info, at, ne, fns]
            self._integrations[len(self.where)] = (call["calls"], info, at, ne,
                                                   call["next_event"])
            return _Op(INTEGRATE, advance, call["version"], m, None, call["c"], n=len(x),
                       buf=x.ctypes.data, dst=dx.ctypes.data,
                       w=self._array(4 * len(x)).ctypes.data, last=ctypes.addressof(at),
                       me=fns, solver=call["solver"], substeps=call["substeps"],
                       info=ctypes.addressof(info), z=z.ctypes.data, zp=zp.ctypes.data,
                       nz=len(z), next_event=ctypes.addressof(ne), who=call.get("who"))
        if call["kind"] == "step":
            flags = (_P * 3)(*call.get("flags", (None, None, None)))
            self._keep.append(flags)
            return _Op(STEP, advance, call["version"], m, call["fn"], call["c"], flag=flags,
                       last=call.get("last"), who=call.get("who"))
        kind = GET if call["kind"] == "get" else SET
        idx = self._values(call["layout"], slots if kind == GET else ins)
        if len(idx) != call["n"]:
            raise ValueError(f"{call['call']}: {call['n']} values mapped to {len(idx)}")
        return _Op(kind, advance, 2 if call["call"].startswith("fmi2") else 3, m, call["fn"],
                   call["c"], call["vr"], call["n"], call["buf"], self._slots(idx),
                   nvr=call["nvr"], vtype=call["vtype"], who=call.get("who"))

    def _call(self, group, i: int):
        """(op, input buffers, output buffers) of the group's function ``i``:
        its arguments x, p, t, then the inputs, as the Python caller passes
        them; its results into buffers of their own."""
        fn = group.callers[i].fn
        if self._group_lib is None:                          # loaded once per run
            self._group_lib = ctypes.CDLL(str(group.library))
        lib = self._group_lib
        name = fn.name()
        c_fn, work = getattr(lib, name), getattr(lib, f"{name}_work")
        work.restype = ctypes.c_int
        sz = [ctypes.c_longlong() for _ in range(4)]
        work(*(ctypes.byref(v) for v in sz))
        n_arg, n_res, n_iw, n_w = (max(1, v.value) for v in sz)
        ins = [group.x, group.p, self._array(1)] + [self._array(fn.nnz_in(j))
                                                   for j in range(3, fn.n_in())]
        outs = [self._array(fn.nnz_out(j)) for j in range(fn.n_out())]
        arg = (_P * n_arg)(*(a.ctypes.data for a in ins))
        res = (_P * n_res)(*(a.ctypes.data for a in outs))
        iw = (ctypes.c_longlong * n_iw)()
        w = self._array(n_w)
        self._keep += [arg, res, iw]
        op = _Op(CALL, 0, 0, 1, _address(c_fn), arg=ctypes.addressof(arg),
                 res=ctypes.addressof(res), iw=ctypes.addressof(iw), w=w.ctypes.data)
        return op, ins, outs

    def _loads(self, ops, phase, m, ins, bufs, where):
        """The time and the inputs (``ins``: (path, slot)) into the buffers."""
        ops.append(_Op(TIME, phase, 0, m, buf=bufs[2].ctypes.data, n=1))
        self.where.append(where)
        for (_, slot), b in zip(ins, bufs[3:]):
            idx = self._index(slot)
            ops.append(_Op(LOAD, phase, 0, m, buf=b.ctypes.data, n=len(idx),
                           slots=self._slots(idx)))
            self.where.append(where)

    def _copy_state(self, ops, phase, m, group, members, src, where, offset=0):
        """The next states the function returned (in ``src``, members in
        order) into the group's ``x_next``."""
        a = offset
        for q in members:
            sl = group.x_slices[q]
            n = sl.stop - sl.start
            ops.append(_Op(COPY, phase, 0, m, buf=src.ctypes.data + 8 * a, n=n,
                           dst=group.x_next.ctypes.data + 8 * sl.start))
            self.where.append(where)
            a += n

    def _group_segment(self, ops, group, k, m, ins, outs):
        where = (group.name, "output", f"segment {k}", -1)
        op, bufs, res = self._call(group, k)
        self._loads(ops, 0, m, ins, bufs, where)
        op.ratio = m
        ops.append(op)
        self.where.append(where)
        for (_, slot), r in zip(outs, res):
            idx = self._index(slot)
            ops.append(_Op(STORE, 0, 0, m, buf=r.ctypes.data, n=len(idx),
                           slots=self._slots(idx)))
            self.where.append(where)
        if group.early[k]:
            self._copy_state(ops, 0, m, group, group.early[k], res[-1], where)

    def _group_advance(self, ops, group, m, ins, a):
        where = (group.name, "advance", "advance", a)
        if group.late:
            op, bufs, (xn,) = self._call(group, len(group.callers) - 1)
            self._loads(ops, 1, m, ins, bufs, where)
            op.advance, op.ratio = 1, m
            ops.append(op)
            self.where.append(where)
            self._copy_state(ops, 1, m, group, group.late, xn, where)
        ops.append(_Op(COPY, 1, 0, m, buf=group.x_next.ctypes.data, n=group.nx,
                       dst=group.x.ctypes.data))
        self.where.append(where)

    def record_into(self, bufs: list) -> None:
        """The master's chunk buffers: ``(slot, array (chunk, ...))`` of
        float64, int64 or bool."""
        ptr, src, stride, kind = [], [], [], []
        for slot, b in bufs:
            if b.dtype not in (np.float64, np.int64, np.bool_):
                raise ValueError(f"a chunk buffer of {b.dtype}")
            row = int(np.prod(b.shape[1:])) if b.ndim > 1 else 1
            for e, i in enumerate(self._index(slot)):
                ptr.append(b.ctypes.data + b.itemsize * e)
                src.append(i)
                stride.append(row)
                kind.append(0 if b.dtype == np.float64 else 1 if b.dtype == np.int64 else 2)
        self._bufs = [b for _, b in bufs]
        self._rec = (_P * max(1, len(ptr)))(*ptr)
        self._rec_slots = np.asarray(src, dtype=np.intc)
        self._stride = np.asarray(stride, dtype=np.int_)
        self._rec_type = np.asarray(kind, dtype=np.intc)
        self.n_rec = len(ptr)

    # ------------------------------------------------------------- running
    def hand_over(self, advances, k: int, phase: str, a: int) -> None:
        """The blocks' own bookkeeping as the Python loop leaves it at step
        ``k`` in ``phase`` (``"output"``, or ``"advance"`` up to advance
        ``a``): inputs already set by a direct-feedthrough evaluation, no
        cached free outputs, the time of the last advance (the blocks'
        messages say it)."""
        t0, h = self.t0, self.h
        for i, (_, blk, m, *_) in enumerate(advances):
            resume = getattr(blk, "_native_resume", None)
            if resume is None:
                continue                       # the group: its state is in x, x_next
            upto = k if (phase == "advance" and i <= a) else k - 1
            resume(t0 + k * h, phase == "advance",
                   t0 + (upto - upto % m) * h if upto >= 0 else t0)

    def _to_s(self, vals):
        S, off = self.S, self.offsets
        for i, v in enumerate(vals):
            if self.vector[i]:
                S[off[i]:off[i + 1]] = np.ravel(v)
            else:
                S[off[i]] = v

    def _from_s(self, vals):
        S, off = self.S, self.offsets
        flat = S.tolist()
        cast = {"float": float, "int": int, "bool": bool}
        for i in range(len(vals)):
            if self.vector[i]:
                vals[i] = S[off[i]:off[i + 1]].reshape(np.shape(vals[i])).astype(
                    np.asarray(vals[i]).dtype)
            else:
                vals[i] = cast[self.kinds[i]](flat[off[i]])

    def run(self, vals: list, k: int, j: int, rows: int, n_steps: int):
        """Run up to ``rows`` steps from step ``k``, row ``j`` of the chunk;
        ``vals`` (the master's slots) in and out. Returns ``(k, rows done,
        None)`` or, where an operation stopped it, ``(k, rows done, (op
        index, status, detail))`` (``detail``: for a model-exchange
        advance, the call that failed or the event it stopped at, and the
        solver's time and substep; else None)."""
        self._to_s(vals)
        for *_, ne, next_event in self._integrations.values():   # the blocks' time events
            t_next = next_event()
            ne.value = float("nan") if t_next is None else t_next
        stopped = self._run(ctypes.addressof(self.ops), self.n_ops, self.S.ctypes.data,
                            self.P.ctypes.data, len(self.S), self.t0, self.h, k, n_steps, rows,
                            int(self.jacobi), ctypes.addressof(self._rec),
                            self._rec_slots.ctypes.data, self._stride.ctypes.data,
                            self._rec_type.ctypes.data, self.n_rec,
                            j, ctypes.byref(self._k), ctypes.byref(self._rows),
                            ctypes.byref(self._status))
        self._from_s(vals)
        event = None if stopped < 0 else (stopped, self._status.value, None)
        if stopped in self._integrations:  # the solver's failed call, or its event; where
            names, info, at, *_ = self._integrations[stopped]
            status = self._status.value
            event = (stopped, status, {"at": at.value, "substep": info[1],
                                       "event": info[2] if status == EVENT else 0,
                                       "call": None if status == EVENT else names[info[0]]})
        return self._k.value, self._rows.value, event

    def start_values(self) -> list:
        """The slots at the start of the step that stopped (Jacobi reads
        them), in the master's form."""
        out = [None] * len(self.sizes)
        P, off = self.P, self.offsets
        cast = {"float": float, "int": int, "bool": bool}
        for i in range(len(out)):
            out[i] = P[off[i]:off[i + 1]].copy() if self.vector[i] else \
                cast[self.kinds[i]](P[off[i]])
        return out
