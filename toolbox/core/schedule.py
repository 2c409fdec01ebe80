"""The master's stepping schedule, as named records every executor reads.

At step ``k`` of a run (``t = t0 + k h``) the master evaluates, in the
system's event order, every :class:`Evaluation` whose block's ratio ``m``
divides ``k`` (its inputs read from the slots, its outputs written to
them; a block evaluated ``"free"`` first gives the outputs that depend on
no input), records the step, and then advances every :class:`Advance`
whose ratio divides ``k`` over ``dt = m h``; between its samples a
block's outputs hold. :func:`build` makes it from a built
:class:`~toolbox.core.diagram.System` and :func:`ratios`; the master's
executors (:mod:`toolbox.core.executors`: the Python loop and the compiled
loop), the fused loops and group (:mod:`toolbox.core.fusion`, which unroll
it symbolically) and a diagram run as a block all step this one record.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from toolbox.errors import ConfigurationError

__all__ = ["Schedule", "Evaluation", "Advance", "build", "ratios", "superstep"]


class Evaluation(NamedTuple):
    """One event of step ``k``: block ``name`` evaluated when ``k % ratio == 0``."""

    name: str
    block: Any
    ratio: int
    inputs: tuple          # (port or path, slot)
    outputs: tuple         # (port or path, slot)
    fn: Callable           # fn(t, u) -> {port: value}
    slot: int              # where its last inputs are kept (Gauss-Seidel advances)
    kind: str = "all"      # "free": only the outputs that depend on no input


class Advance(NamedTuple):
    """Block ``name`` advanced over ``ratio * h`` when ``k % ratio == 0``."""

    name: str
    block: Any
    ratio: int
    inputs: tuple          # (port or path, slot)
    final: bool            # its inputs are final at its last evaluation of the step
    slot: int


@dataclass
class Schedule:
    """What runs at every step (module docs): the signal slots (``index``:
    path -> slot, their ``ports`` and start ``values``), the evaluations and
    the advances in order, the step ``h`` and start ``t0`` (s)."""

    h: float
    t0: float
    index: dict
    ports: dict
    values: list
    evaluations: list
    advances: list
    unwired: dict | None = None   # input path -> its constant slot (the inputs no wire feeds)

    def t(self, k: int) -> float:
        """The time of step ``k`` (s): ``t0 + k h``, as every executor computes it."""
        return self.t0 + k * self.h

    def dt(self, ratio: int) -> float:
        """The advance of a block of ``ratio`` (s)."""
        return ratio * self.h

    @staticmethod
    def active(k: int, ratio: int) -> bool:
        """Whether a block of ``ratio`` is evaluated and advanced at step ``k``."""
        return k % ratio == 0

    def evaluated(self, k: int) -> list[str]:
        """The evaluations at step ``k``, in order (``name`` or ``name (free)``)."""
        return [e.name + (" (free)" if e.kind == "free" else "")
                for e in self.evaluations if self.active(k, e.ratio)]

    def advanced(self, k: int) -> list[str]:
        """The blocks advanced at step ``k``, in order."""
        return [a.name for a in self.advances if self.active(k, a.ratio)]


def runnable(diagram, h: float, algebraic: bool = False):
    """``(system, ratios)``: the built, checked system of ``diagram`` (a
    ``Diagram``, or a ``System`` built already) and each block's
    :func:`ratios` at master step ``h`` (s), as every executor runs it.
    An error says what to change: a step that is not a positive number, a
    system built with its algebraic loops kept that no solver is given for
    (``algebraic``), exposed inputs with nothing to feed them."""
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise ConfigurationError(f"step {h!r} must be a positive number of seconds")
    from toolbox.core.diagram import Diagram

    system = diagram.build(algebraic=algebraic) if isinstance(diagram, Diagram) else diagram
    if system.loops and not algebraic:
        raise ConfigurationError(f"system '{system.name}' was built with its algebraic "
                                 "loops kept: give the master algebraic= to solve them")
    missing = [n for n in system.exposed_in if system.exposed_defaults.get(n) is None]
    if missing:
        raise ConfigurationError(
            f"diagram '{system.name}' has exposed inputs without defaults "
            f"({', '.join(missing)}): the master has nothing to feed them; connect them "
            "inside the diagram or give them a default")
    return system, ratios(system, float(h))


def ratios(system, h: float) -> dict[str, int]:
    """Each block's sample period in steps of ``h`` (s): 1 for a block
    without one; a period that is not a whole multiple of ``h`` is an
    error."""
    out = {}
    for q, blk in system.blocks.items():
        if blk.sample_period is None:
            out[q] = 1
            continue
        m = blk.sample_period / h
        if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
            raise ConfigurationError(
                f"block '{q}' has sample_period {blk.sample_period:g} s, which is not a "
                f"whole multiple of the master step {h:g} s: choose a step that "
                "divides every sample period")
        out[q] = int(round(m))
    return out


def build(system, ratio: Mapping[str, int], h: float, t0: float = 0.0,
          algebraic=None) -> Schedule:
    """The schedule of ``system`` (built) with each block's ``ratio``
    (:func:`ratios`), step ``h`` and start ``t0`` (s): a slot for every
    output and for every input no wire feeds (its exposed default or the
    port's default), the evaluations in the system's event order, the
    advances in block order; each of the system's algebraic loops one
    evaluation of its :class:`~toolbox.core.algebraic.Solver` (with the
    ``algebraic`` settings)."""
    index: dict[str, int] = {}
    ports = {}
    for q, blk in system.blocks.items():
        for p in blk.outputs:
            index[f"{q}.{p.name}"] = len(index)
            ports[f"{q}.{p.name}"] = p
    # every slot starts at zero of its port's type, so that an early
    # ("free") evaluation of a block can read its not-yet-computed inputs
    vals: list[Any] = [p.coerce(np.zeros(p.shape)) for p in ports.values()]
    exposed = system.exposed_defaults_by_input()
    inputs, unwired = {}, {}
    for q, blk in system.blocks.items():
        ins = []
        for p in blk.inputs:
            path = f"{q}.{p.name}"
            if path in system.wires:
                ins.append((p.name, index[system.wires[path]]))
            else:  # a constant slot with the default value
                v = exposed.get(path)
                vals.append(p.coerce(v) if v is not None else p.default)
                unwired[path] = len(vals) - 1
                ins.append((p.name, len(vals) - 1))
        inputs[q] = tuple(ins)
    evals = []
    slot_of = {q: b for b, q in enumerate(system.blocks)}
    for q, kind in system.events:
        blk = system.blocks[q]
        outs = tuple((p.name, index[f"{q}.{p.name}"]) for p in blk.outputs
                     if kind == "all" or not blk.depends_on(p.name))
        fn = blk._output if kind == "all" else blk._output_free
        evals.append(Evaluation(q, blk, ratio[q], inputs[q], outs, fn, slot_of[q], kind))
    if system.loops:
        evals = _loops_solved(system, evals, vals, ports, algebraic)
    # a block whose every input is final before its last evaluation can be
    # advanced with the very inputs that evaluation got (Gauss-Seidel; with
    # Jacobi they are the previous step's anyway)
    final = system.final_at_last_event()
    advances = [Advance(q, blk, ratio[q], inputs[q], q in final, slot_of[q])
                for q, blk in system.blocks.items()]
    return Schedule(float(h), float(t0), index, ports, vals, evals, advances, unwired)


def _loops_solved(system, evals, vals, ports, algebraic):
    """``evals`` with each algebraic loop's run of evaluations as one
    evaluation of its solver; the tear signals are the outputs on the loop
    read before they are written in one pass."""
    from toolbox.core import algebraic as alg

    settings = alg.settings(algebraic) or alg.Settings()
    looped, solvers = set(), {}
    for run in system.loops:
        members = [evals[e] for e in run]
        names = list(dict.fromkeys(m.name for m in members))
        if len({m.ratio for m in members}) > 1:
            raise ConfigurationError(f"the algebraic loop through blocks {', '.join(names)} "
                                     "mixes sample periods: give its blocks one period")
        path_of = {i: f"{m.name}.{n}" for m in members for n, i in m.outputs}
        written: set = set()
        tears: dict = {}                  # in the order the pass reads them
        for m in members:
            tears.update((i, None) for _, i in m.inputs if i in path_of and i not in written)
            written.update(i for _, i in m.outputs)
        bad = [path_of[i] for i in tears if ports[path_of[i]].kind != "float"]
        if bad:
            raise ConfigurationError(f"the algebraic loop through blocks {', '.join(names)} "
                                     f"carries the {ports[bad[0]].kind} signal '{bad[0]}': only "
                                     "float signals can be iterated; break the loop there")
        solver = alg.Solver(members, [(path_of[i], i) for i in tears], vals, settings, ports)
        solvers[run[0]] = Evaluation(solver.name, solver, members[0].ratio, (), (),
                                     solver.evaluate, members[0].slot, "loop")
        looped.update(run)
    return [solvers[e] if e in solvers else ev for e, ev in enumerate(evals)
            if e in solvers or e not in looped]


def superstep(ratio: Mapping[str, int]) -> int:
    """The steps after which every block's samples repeat: the least common
    multiple of the ratios."""
    return math.lcm(*[int(r) for r in ratio.values()]) if ratio else 1
