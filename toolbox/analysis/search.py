"""The one search of the tuners: ``toolbox tune`` on the quad-rotor's
objective and ``toolbox tune --loop`` on a loop file's.

Both move parameters in coordinates where a step means the same everywhere
(the logarithm of a gain, a fraction of a variable's range), between
bounds, with SciPy's derivative-free Nelder-Mead (or Powell): the objective
is a simulation with saturations and switching penalties, whose gradient
jumps (:mod:`toolbox.analysis.tuning` says why). What is theirs alone is
the objective; the budget, the start simplex, the clipping to the bounds
and the record of every evaluation are here.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Evaluation", "Search", "minimise", "reporter"]


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of the objective: its number (from 1), the value, the
    point (clipped to the bounds) and what the objective said beside it."""

    number: int
    objective: float
    x: np.ndarray
    detail: object = None


@dataclass
class Search:
    """Every evaluation in order, the best one, and SciPy's last word."""

    evaluations: list[Evaluation] = field(default_factory=list)
    best: Evaluation | None = None
    message: str = ""

    @property
    def first(self) -> Evaluation:
        """The evaluation at the start point."""
        return self.evaluations[0]

    def history_csv(self, names: list, values: Callable) -> str:
        """``history.csv`` of every tuner: each evaluation's number, its
        objective ``J`` and ``values(x)``, the parameters by ``names``."""
        lines = [",".join(["evaluation", "J", *names])]
        lines += [",".join([str(ev.number), repr(ev.objective), *map(repr, values(ev.x))])
                  for ev in self.evaluations]
        return "\n".join(lines) + "\n"


def minimise(f: Callable, x0, lo, hi, *, budget: int, steps=None, method: str = "Nelder-Mead",
             xatol: float = 1e-3, fatol: float = 1e-4, report: Callable | None = None) -> Search:
    """Minimise ``f`` from ``x0`` within ``[lo, hi]`` in at most ``budget``
    evaluations.

    Parameters
    ----------
    f : callable
        ``f(x) -> (J, detail)``, called with ``x`` clipped to the bounds;
        ``detail`` is kept with the evaluation.
    x0, lo, hi : array_like
        The start and the bounds, one per coordinate.
    budget : int
        The most evaluations (Powell, which may overrun SciPy's ``maxfev``,
        gets a value above the best beyond it, unrecorded).
    steps : array_like, optional
        Nelder-Mead's first simplex: ``x0`` and ``x0`` moved by ``steps[i]``
        along each axis ``i`` (backwards where forwards leaves the bounds);
        None: SciPy's own.
    method : {"Nelder-Mead", "Powell"}
    xatol, fatol : float
        The convergence tolerances on ``x`` and on ``J`` (SciPy's ``xatol``,
        ``fatol``; ``xtol``, ``ftol`` for Powell).
    report : callable, optional
        ``report(evaluation, best)`` after each evaluation (the tuners'
        progress lines).
    """
    from scipy.optimize import minimize

    x0, lo, hi = (np.asarray(v, float) for v in (x0, lo, hi))
    search = Search()

    def g(x):
        if len(search.evaluations) >= budget:
            return search.best.objective + 1.0 if search.best else math.inf
        x = np.clip(x, lo, hi)
        J, detail = f(x)
        ev = Evaluation(len(search.evaluations) + 1, float(J), x.copy(), detail)
        search.evaluations.append(ev)
        if search.best is None or ev.objective < search.best.objective:
            search.best = ev
        if report:
            report(ev, search.best)
        return ev.objective

    options: dict[str, object]
    if method == "Nelder-Mead":
        options = {"maxfev": budget, "xatol": xatol, "fatol": fatol}
        if steps is not None:
            simplex = [x0]
            for i, s in enumerate(np.broadcast_to(np.asarray(steps, float), x0.shape)):
                e = np.zeros(len(x0))
                e[i] = s if x0[i] + s <= hi[i] else -s
                simplex.append(x0 + e)
            options["initial_simplex"] = np.array(simplex)
    else:
        options = {"maxfev": budget, "xtol": xatol, "ftol": fatol}
    res = minimize(g, x0, method=method, bounds=list(zip(lo, hi)), options=options)
    search.message = str(res.message)
    return search


def reporter(label: str, budget: int, progress: Callable | None, values: Callable | None = None):
    """The tuners' one progress line, a ``report`` for :func:`minimise`:
    after each evaluation, ``progress(text)`` with its number of
    ``budget``, J, the best J, ``values(x)`` (``{name: value}``) and the
    rate and time left; nothing without ``progress``."""
    import time

    from toolbox.progress import pace

    started = time.perf_counter()

    def report(ev: Evaluation, best: Evaluation) -> None:
        if progress:
            shown = "".join(f"  {n} {v:.4g}" for n, v in (values(ev.x) if values else {}).items())
            progress(f"{label} {ev.number:3d}/{budget}  J {ev.objective:9.4g}  best "
                     f"{best.objective:9.4g}{shown}  "
                     + pace(ev.number, budget, time.perf_counter() - started, "evaluation"))
    return report
