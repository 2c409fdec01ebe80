"""The master's stepping schedule, as named records every executor reads.

At step ``k`` of a run (``t = t0 + k h``) the master evaluates, in the
system's event order, every :class:`Evaluation` whose block's ratio ``m``
divides ``k`` (its inputs read from the slots, its outputs written to
them; a block evaluated ``"free"`` first gives the outputs that depend on
no input), records the step, and then advances every :class:`Advance`
whose ratio divides ``k`` over ``dt = m h``; between its samples a
block's outputs hold. The Python loop (:meth:`toolbox.core.Master.run`)
and the compiled executor (:mod:`toolbox.core.compiled`) both step this
one :class:`Schedule`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

__all__ = ["Schedule", "Evaluation", "Advance"]


class Evaluation(NamedTuple):
    """One event of step ``k``: block ``name`` evaluated when ``k % ratio == 0``."""

    name: str
    block: Any
    ratio: int
    inputs: tuple          # (port or path, slot)
    outputs: tuple         # (port or path, slot)
    fn: Callable           # fn(t, u) -> {port: value}
    slot: int              # where its last inputs are kept (Gauss-Seidel advances)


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
        return [e.name + (" (free)" if getattr(e.fn, "__name__", "") == "_output_free" else "")
                for e in self.evaluations if self.active(k, e.ratio)]

    def advanced(self, k: int) -> list[str]:
        """The blocks advanced at step ``k``, in order."""
        return [a.name for a in self.advances if self.active(k, a.ratio)]
