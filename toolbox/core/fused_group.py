"""Part of a diagram fused: the CasADi blocks of one rate in a diagram that
also has blocks that cannot fuse (Python blocks, FMUs), run through compiled
functions while the master steps the others (:func:`group`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np

from toolbox.core import schedule
from toolbox.core.compile_cache import NotYet, compiled
from toolbox.core.fusion import _Caller, _default, _eval_events, _slices

__all__ = ["FusedGroup", "group"]


class FusedGroup:
    """The CasADi blocks of one rate in a diagram that also has blocks that
    cannot fuse (Python blocks, FMUs): the master keeps the others and runs
    these through compiled functions, one per run of consecutive group
    events in the system's order (a *segment*: their outputs at once) and
    one for their advance. The master's slots, names and semantics stay;
    only the calls change (:meth:`toolbox.core.master.Master._plan`)."""

    def __init__(self, system, members: Sequence[str], ratio: int, step: float,
                 when: str = "always"):
        self.system, self.members, self.ratio, self.h = system, list(members), int(ratio), step
        self.name = "+".join(self.members)
        self.pieces = {q: system.blocks[q]._fusion() for q in self.members}
        xs, nx = _slices({q: len(self.pieces[q].x0) for q in self.members})
        ps, np_ = _slices({q: len(self.pieces[q].p) for q in self.members})
        self.x_slices, self.p_slices, self.nx, self.np_ = xs, ps, nx, np_
        mine = set(self.members)
        sch = schedule.build(system, {q: self.ratio for q in system.blocks}, step)
        self.segments = []                # runs of consecutive group events
        run: list = []
        for ev in sch.evaluations:
            if ev.name in mine:
                run.append(ev)
            elif run:
                self.segments.append(run)
                run = []
        if run:
            self.segments.append(run)
        X, P, T = ca.MX.sym("x", nx), ca.MX.sym("p", np_), ca.MX.sym("t")
        x = {q: X[xs[q]] for q in self.members}
        p = {q: P[ps[q]] for q in self.members}
        exposed = system.exposed_defaults_by_input()
        # a member whose inputs are final at its last event gets its next state
        # from that evaluation (Piece.both): its segment returns it
        final = {a.name for a in sch.advances
                 if a.final and a.name in mine and self.pieces[a.name].both is not None}
        self.dt = self.ratio * step
        fns, specs = [], []

        def reader(vals, syms):
            """Inputs from this group's values, or from the master's slots
            (a symbol per slot read: the function's inputs)."""
            def read(q, port):
                path = f"{q}.{port.name}"
                if path not in system.wires:
                    return _default(system, exposed, q, port)
                src = system.wires[path]
                if src in vals:
                    return vals[src]
                if src not in syms:
                    syms[src] = ca.MX.sym(src.replace(".", "_"), port.size)
                return syms[src]
            return read

        self.early = []                  # per segment: members whose next state it returns
        later = [set(e.name for e in seg) for seg in self.segments]
        for k, seg in enumerate(self.segments):
            vals, syms = {}, {}
            ends_here = {q for q in final if not any(q in s_ for s_ in later[k + 1:])}
            nxt = _eval_events(system, seg, self.pieces, x, p, T, reader(vals, syms), vals,
                               ends_here, lambda q: self.dt)
            outs = list(dict.fromkeys(f"{e.name}.{name}" for e in seg for name, _ in e.outputs))
            early = [q for q in self.members if q in nxt]
            fns.append(ca.Function(f"segment{k}", [X, P, T, *syms.values()],
                                   [vals[o] for o in outs]
                                   + [ca.vertcat(*[nxt[q] for q in early]) if early
                                      else ca.MX(0, 1)]))
            specs.append((list(syms), outs))
            self.early.append(early)
        self.late = [q for q in self.members
                     if self.pieces[q].advance is not None and q not in final]
        syms = {}
        read = reader({}, syms)
        nxt = [self.pieces[q].advance(x[q], {port.name: read(q, port)
                                             for port in system.blocks[q].inputs},
                                      p[q], T, ca.MX(0, 1), self.dt) for q in self.late]
        fns.append(ca.Function("advance", [X, P, T, *syms.values()],
                               [ca.vertcat(*nxt) if nxt else ca.MX(0, 1)]))
        self.advance_inputs = list(syms)
        self._reader, self._final, self._x, self._p, self._T = reader, final, x, p, T
        self._X, self._P = X, P
        key = "\n".join(f.serialize() for f in fns)
        compiled_fns, self.library = compiled(key, lambda: fns, "group", when, with_path=True)
        self.callers = [_Caller(f) for f in compiled_fns]
        self.specs = specs
        self.shapes = {f"{q}.{o.name}": o.shape for q in self.members
                       for o in system.blocks[q].outputs}
        self.x = np.zeros(nx)
        self.p = np.zeros(np_)
        self.x_next = np.zeros(nx)       # the next state, as the segments return it

    def build_inner(self, R: int) -> None:
        """``R - 1`` steps in one compiled call, for the steps at which no
        other block of the diagram is evaluated: the group's inputs from
        outside are held, its outputs go to the master's slots row by row
        (:meth:`inner`)."""
        system, x, p, T = self.system, dict(self._x), self._p, self._T
        vals, syms = {}, {}
        read = self._reader(vals, syms)
        events = [ev for seg in self.segments for ev in seg]
        nxt = _eval_events(system, events, self.pieces, x, p, T, read, vals, self._final,
                           lambda q: self.dt)
        for q in self.late:
            u = {port.name: read(q, port) for port in system.blocks[q].inputs}
            nxt[q] = self.pieces[q].advance(x[q], u, p[q], T, ca.MX(0, 1), self.dt)
        order = [f"{q}.{o.name}" for q in self.members for o in system.blocks[q].outputs]
        xn = ca.vertcat(*[nxt.get(q, x[q]) for q in self.members])
        step = ca.Function("inner_step", [self._X, self._P, T, *syms.values()],
                           [xn, ca.vertcat(*[vals[o] for o in order])])

        def make():
            acc = step.mapaccum(R - 1)
            sym = [ca.MX.sym("x", self.nx), ca.MX.sym("p", self.np_), ca.MX.sym("t", 1, R - 1),
                   *[ca.MX.sym(f"u{i}", step.size_in(3 + i)) for i in range(len(syms))]]
            return [ca.Function("inner", sym, acc(*sym))]

        (fn,) = compiled(f"inner {R}\n{step.serialize()}", make, "group")
        self._inner = _Caller(fn)
        self.inner_inputs = list(syms)
        self.inner_outputs, r = [], 0
        for o in order:
            n = int(np.prod(self.shapes[o])) if self.shapes[o] else 1
            self.inner_outputs.append((o, r, r + n, not self.shapes[o]))
            r += n
        self.R = R

    def inner(self, t0: float, k: int, u: list):
        """``(states after each step, outputs at each step)`` of the ``R - 1``
        inner steps from step ``k`` (times ``t0 + k h``, as the master's)."""
        times = t0 + np.arange(k, k + self.R - 1) * self.h
        xs, ys = self._inner(self.x, self.p, times.reshape(1, -1), *u)
        return xs, ys

    # the group as the master sees it (a block without ports of its own)
    outputs: tuple = ()
    inputs: tuple = ()

    def _inputs_held(self, values) -> None:
        """The master's hook (:meth:`toolbox.core.Block._inputs_held`): the
        group has no ports of its own."""

    def _start(self, t0):
        for q in self.members:
            pc = self.pieces[q]
            x0, p = pc.current() if pc.current is not None else (pc.x0, pc.p)
            self.x[self.x_slices[q]] = np.asarray(x0, float).ravel()
            self.x_next[self.x_slices[q]] = self.x[self.x_slices[q]]
            self.p[self.p_slices[q]] = np.asarray(p, float).ravel()

    def segment(self, k: int):
        """``fn(t, u) -> {output path: value}`` of segment ``k``, for the
        master's evaluation plan; ``u`` maps the input paths to values."""
        caller, (ins, outs) = self.callers[k], self.specs[k]
        scalar = [not self.shapes[o] for o in outs]
        call, x, p, x_next = caller.columns, self.x, self.p, self.x_next
        early = [self.x_slices[q] for q in self.early[k]]

        def fn(t, u):
            res = call(x, p, t, *[u[i] for i in ins])
            a = 0
            for sl in early:
                n = sl.stop - sl.start
                x_next[sl] = res[-1][a:a + n]
                a += n
            return {o: (float(r[0]) if s else r.copy()) for o, r, s in zip(outs, res, scalar)}
        return fn

    def _advance(self, t, dt, u):
        if self.late:
            (xn,) = self.callers[-1].columns(self.x, self.p, t,
                                              *[u[i] for i in self.advance_inputs])
            a = 0
            for q in self.late:
                sl = self.x_slices[q]
                n = sl.stop - sl.start
                self.x_next[sl] = xn[a:a + n]
                a += n
        self.x[:] = self.x_next

    def _stop(self):
        for q in self.members:
            if self.pieces[q].set_state is not None:
                self.pieces[q].set_state(self.x[self.x_slices[q]].copy())


def group(system, ratios: Mapping[str, int], step: float, when: str = "always"):
    """The largest set of fusable blocks of one rate (none with exogenous
    inputs) of a diagram that does not fuse whole, with its constants (a
    ``Constant`` joins a group of any rate: evaluated at the group's samples,
    its value holds between them); at least two blocks."""
    by_rate: dict = {}
    constants = []
    for q, blk in system.blocks.items():
        if getattr(blk, "_fusion", None) is None:
            continue
        if any(len(p.shape) > 1 or p.kind != "float" for p in (*blk.inputs, *blk.outputs)):
            continue
        piece = blk._fusion()
        if piece.nw:                  # exogenous draws (noise): whole loops only
            continue
        if piece.constant:
            constants.append(q)
            continue
        by_rate.setdefault(ratios[q], []).append(q)
    if not by_rate:
        return None
    ratio, members = max(by_rate.items(), key=lambda kv: len(kv[1]))
    chosen = set(members) | set(constants)
    members = [q for q in system.blocks if q in chosen]          # in the system's order
    if len(members) < 2:
        return None
    try:
        return FusedGroup(system, members, ratio, step, when)
    except NotYet:
        return NotYet
