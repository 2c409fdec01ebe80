"""Loop fusion: how a diagram whose blocks are all CasADi-expressible
becomes one CasADi graph.

A block takes part when it describes itself symbolically
(``block._fusion()`` returns a :class:`Piece`): the CasADi block (plants
and controllers), ``Constant``, ``Source(..., symbolic=True)``,
``GaussianNoise`` (its seeded draws become a precomputed input, so runs
stay reproducible) and the waypoint sequencer. From the built
:class:`~toolbox.core.diagram.System` this module makes one *super-step*
(:func:`_superstep`): the ``M`` master steps of the longest sample period,
unrolled, with the master's semantics (outputs in the system's event order,
Gauss-Seidel; a block with a sample period evaluated and advanced every
``m`` steps, its outputs held between; every recorded output kept at every
step), and the text that fixes it without building it
(:func:`content_key`). The result equals the block-by-block run to rounding
(tested to 1e-12).

Three modules use it: :mod:`toolbox.core.fused_loop` (the whole diagram as
one compiled chunk), :mod:`toolbox.core.fused_group` (the CasADi blocks of
a diagram that also has others) and, for both, the compile cache
(:mod:`toolbox.core.compile_cache`). :class:`~toolbox.core.master.Master`
uses fusion by itself when it can (``Master(..., fuse=False)`` or
``TOOLBOX_FUSE=0`` opts out).
"""
from __future__ import annotations

import functools
import hashlib
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox.core import schedule
from toolbox.errors import ConfigurationError
from toolbox.runtime import checkpoint

__all__ = ["Piece", "can_fuse", "content_key", "CHUNK"]

#: super-steps per call of the compiled chunk
CHUNK = 100


@dataclass
class Piece:
    """A block as fusion sees it.

    ``output(x, u, p, t, w) -> {port: MX column}`` and
    ``advance(x, u, p, t, w, dt) -> MX`` (None: no state) in CasADi
    symbols; ``u`` maps input names to columns, ``w`` is the block's
    exogenous values at this step (``nw`` of them, from
    ``exogenous(n_steps, ratio, seed)``: an array ``(nw, n_steps)``).
    ``x0`` and ``p`` are the start state and the parameter values (a batch
    may vary both); ``p_names`` names the parameters ``p`` holds."""

    x0: np.ndarray
    p: np.ndarray
    output: Callable
    advance: Callable | None = None
    nw: int = 0
    exogenous: Callable | None = None
    p_names: tuple = ()
    seed: int | None = None
    current: Callable | None = None      # () -> (x0, p): the block's values now
    both: Callable | None = None         # (x, u, p, t, w, dt) -> (outputs, x_next) at once
    set_state: Callable | None = None    # (x) -> None: the block takes the state a fused
                                         # run ended with
    constant: bool = False               # outputs from its parameters only: no state, no
                                         # input, no time (it may join a group of any rate)
    key: Callable | None = None          # () -> str: what its functions compute, x0, p and
                                         # w aside (equal keys, equal graphs); None: unknown


def can_fuse(system) -> bool:
    """Whether every block of ``system`` describes itself symbolically and
    every port is a scalar or a vector of floats, integers or booleans (held
    as floats inside the fused loop, given back in their own type)."""
    for blk in system.blocks.values():
        if getattr(blk, "_fusion", None) is None:
            return False
        for p in (*blk.inputs, *blk.outputs):
            if len(p.shape) > 1 or p.kind not in ("float", "int", "bool"):
                return False
    return True


def _col(v, size):
    """A value as a CasADi column of ``size``."""
    if isinstance(v, (ca.MX, ca.SX, ca.DM)):
        out = ca.reshape(v, size, 1)
    else:
        out = ca.DM(np.asarray(v, float).reshape(size, 1))
    checkpoint()              # CasADi's wrappers may have dropped a Ctrl-C
    return out


@dataclass
class _Layout:
    names: list                      # blocks, in system order
    pieces: dict
    x_slices: dict
    p_slices: dict
    w_slices: dict
    ratios: dict
    nx: int
    np_: int
    nw: int
    slots: list                      # every output path, in a fixed order
    sizes: dict
    shapes: dict = field(default_factory=dict)
    out_slots: list = field(default_factory=list)    # the ones the function returns


def _slices(sizes: Mapping[str, int]) -> tuple[dict, int]:
    """Consecutive slices of a stacked vector, by block, and its length."""
    out, n = {}, 0
    for q, size in sizes.items():
        out[q] = slice(n, n + size)
        n += size
    return out, n


def _layout(system, ratios, record=None) -> _Layout:
    pieces = {q: blk._fusion() for q, blk in system.blocks.items()}
    xs, nx = _slices({q: len(pc.x0) for q, pc in pieces.items()})
    ps, np_ = _slices({q: len(pc.p) for q, pc in pieces.items()})
    ws, nw = _slices({q: pc.nw for q, pc in pieces.items()})
    slots, sizes, shapes = [], {}, {}
    for q, blk in system.blocks.items():
        for o in blk.outputs:
            path = f"{q}.{o.name}"
            slots.append(path)
            sizes[path] = o.size
            shapes[path] = o.shape
    if record is not None:
        bad = [r for r in record if r not in sizes]
        if bad:
            raise ConfigurationError(f"fused loop: no signal '{bad[0]}'; signals: "
                                     f"{', '.join(slots)}")
    out = [s for s in slots if record is None or s in set(record)]
    return _Layout(list(system.blocks), pieces, xs, ps, ws, dict(ratios), nx, np_, nw, slots,
                   sizes, shapes, out)


class _Caller:
    """A Function evaluated straight into numpy arrays (``Function.buffer``:
    no DM conversion of large outputs). Arrays are (rows, columns) as
    CasADi's; the buffers hold them column-major, so the numpy side keeps
    them transposed."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.buf, self.trigger = fn.buffer()
        self.ins = [np.zeros(fn.size_in(i)[::-1]) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.size_out(i)[::-1]) for i in range(fn.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))
        # columns (the per-step calls) are written and read as flat views
        self.in_flat = [a[0] if a.shape[0] == 1 else None for a in self.ins]
        self.out_flat = [a[0] if a.shape[0] == 1 else None for a in self.outs]

    def __call__(self, *args):
        for dst, a in zip(self.ins, args):
            dst[...] = np.asarray(a, float).reshape(dst.shape[::-1]).T
        self.trigger()
        return [o.T for o in self.outs]

    def columns(self, *args):
        """As calling it, for column inputs and outputs: the outputs as flat
        views of the buffers (valid until the next call)."""
        for flat, a in zip(self.in_flat, args):
            flat[...] = a
        self.trigger()
        return self.out_flat


def _eval_events(system, events, pieces, x, p, t, read, vals, final, dt, w=None) -> dict:
    """Evaluate ``events`` (the schedule's :class:`~toolbox.core.schedule.Evaluation`
    records, in order) in CasADi symbols, as the master does: each block's
    inputs from ``read(q, port)``, the outputs an evaluation produces put in
    ``vals``. A block of ``final`` (its inputs final at its last
    evaluation: the schedule's ``Advance.final``) gets, at its last event
    here, outputs and next state from one function (``Piece.both``):
    ``{block: next state}`` is returned."""
    last = {e.name: i for i, e in enumerate(events)}
    nxt = {}
    for i, e in enumerate(events):
        q = e.name
        blk, pc = system.blocks[q], pieces[q]
        u = {port.name: read(q, port) for port in blk.inputs}
        wq = w(q) if w is not None else ca.MX(0, 1)
        if q in final and pc.both is not None and i == last[q]:
            y, nxt[q] = pc.both(x[q], u, p[q], t, wq, dt(q))
        else:
            y = pc.output(x[q], u, p[q], t, wq)
        for name, _ in e.outputs:
            vals[f"{q}.{name}"] = _col(y[name], blk.output_port(name).size)
    return nxt


def _default(system, exposed, q, port):
    """The value of an input that no wire feeds."""
    path = f"{q}.{port.name}"
    return _col(exposed[path] if path in exposed else port.default, port.size)


def _superstep(system, lay: _Layout, h: float, M: int, states: bool = False) -> ca.Function:
    """One super-step of ``M`` master steps of the system's
    :class:`~toolbox.core.schedule.Schedule`, unrolled:
    ``(x, p, t, w) -> (x_next, y)`` with ``y`` the outputs at each of the
    ``M`` steps (one column each); with ``states`` also ``xs``, the state at
    the start of each step (where a run that stops there leaves it)."""
    sch = schedule.build(system, lay.ratios, h)
    X = ca.MX.sym("x", lay.nx)
    P = ca.MX.sym("p", lay.np_)
    T = ca.MX.sym("t", 1, M)        # the time of each step, as the master computes it
    W = ca.MX.sym("w", lay.nw, M)
    x = {q: X[lay.x_slices[q]] for q in lay.names}
    p = {q: P[lay.p_slices[q]] for q in lay.names}
    exposed = system.exposed_defaults_by_input()
    final = {a.name for a in sch.advances if a.final}
    held: dict = {}                 # every output, as of its block's last sample
    cols, starts = [], []
    for i in range(M):
        starts.append(ca.vertcat(*[x[q] for q in lay.names]) if lay.nx else ca.MX(0, 1))
        vals: dict = {}
        for q in lay.names:         # held since their last sample
            if not sch.active(i, lay.ratios[q]):
                for o in system.blocks[q].outputs:
                    vals[f"{q}.{o.name}"] = held[f"{q}.{o.name}"]

        def read(q, port, evaluating=True):
            """An input now; while outputs are evaluated, an input whose source
            comes later in the event order is one they do not depend on (the
            system's order says so): zeros stand in."""
            path = f"{q}.{port.name}"
            if path not in system.wires:
                return _default(system, exposed, q, port)
            src = system.wires[path]
            return vals[src] if src in vals or not evaluating else ca.MX.zeros(port.size, 1)

        events = [e for e in sch.evaluations if sch.active(i, e.ratio)]
        nxt = _eval_events(system, events, lay.pieces, x, p, T[0, i], read, vals, final,
                           lambda q: sch.dt(lay.ratios[q]), lambda q: W[lay.w_slices[q], i])
        held.update(vals)
        cols.append(ca.vertcat(*[vals[s] for s in lay.out_slots]))
        for a in sch.advances:
            if not sch.active(i, a.ratio):
                continue
            q, pc = a.name, lay.pieces[a.name]
            if q in nxt:
                x[q] = nxt[q]
            elif pc.advance is not None:
                u = {port.name: read(q, port, False) for port in system.blocks[q].inputs}
                x[q] = pc.advance(x[q], u, p[q], T[0, i], W[lay.w_slices[q], i], sch.dt(a.ratio))
    x_next = ca.vertcat(*[x[q] for q in lay.names]) if lay.nx else ca.MX(0, 1)
    outs, names = [x_next, ca.horzcat(*cols)], ["x_next", "y"]
    if states:
        outs.append(ca.horzcat(*starts))
        names.append("xs")
    return ca.Function("superstep", [X, P, T, W], outs, ["x", "p", "t", "w"], names)


@functools.cache
def _source_digest(path: str) -> str:
    """The content hash of a module's source file (a change of the code that
    builds a graph is a change of the graph)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "unreadable " + path


def content_key(system, lay: _Layout, h: float, M: int, states: bool,
                sources: Sequence[str] = ()) -> str | None:
    """A text that fixes the fused functions without building them: what
    every piece computes (its :attr:`Piece.key`; None when one has none),
    the wiring, the defaults of the inputs no wire feeds (constants of the
    graph), the schedule's events and advances in order, the step, the
    ratios, the signals returned, and the source of the modules that build
    the graph (this one, the schedule's, each block's, and ``sources``)."""
    parts = [ca.__version__, str(CHUNK), str(states), repr(float(h)), str(M),
             repr(lay.out_slots)]
    mods = {inspect.getfile(schedule), __file__, *sources}
    exposed = system.exposed_defaults_by_input()
    for q in lay.names:
        pc, blk = lay.pieces[q], system.blocks[q]
        if pc.key is None:
            return None
        mods.add(inspect.getfile(type(blk)))
        ports = [(p.name, p.size, p.kind, system.wires.get(f"{q}.{p.name}"),
                  None if f"{q}.{p.name}" in system.wires else
                  np.asarray(_default(system, exposed, q, p)).tolist()) for p in blk.inputs]
        parts += [q, type(blk).__qualname__, str(lay.ratios[q]), repr(ports),
                  repr([(p.name, p.size, p.kind) for p in blk.outputs]),
                  repr((len(pc.x0), len(pc.p), pc.nw)), pc.key()]
    sch = schedule.build(system, lay.ratios, h)
    parts.append(repr([(e.name, e.ratio, e.kind, [(getattr(a, "name", a), b) for a, b in
                                                  e.inputs]) for e in sch.evaluations]))
    parts.append(repr([(a.name, a.ratio, a.final) for a in sch.advances]))
    parts += [_source_digest(m) for m in sorted(mods)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


