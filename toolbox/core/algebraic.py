"""Algebraic loops solved at every communication point.

A loop of direct-feedthrough connections (every block on it feeds an input
straight through to an output) has no evaluation order: the outputs at
``t_k`` are the solution of ``x = g(x)``, where ``x`` are the *tear*
signals (the outputs on the loop read before they are written in one pass)
and ``g`` is one Gauss-Seidel pass of the loop's evaluations in the
system's order. The master refuses such a loop unless it is asked to solve
it (``Master(..., algebraic=...)``, ``[solver] algebraic`` in a loop file);
then, at every step where the loop's blocks are evaluated, :class:`Solver`
iterates (as OMSimulator, CoFmuPy and PyFMI's master do):

``"newton"``
    Newton's method on ``F(x) = g(x) - x``, the Jacobian of ``g`` refreshed
    at every iteration: with ``jacobian="auto"`` (the default) from the
    blocks' own derivatives of their outputs by their inputs where every
    block of the loop has them (FMUs that provide directional derivatives,
    chained along the pass), else by forward differences (one pass per
    tear element, step ``sqrt(eps)`` times ``max(1, |x_i|)``);
    ``"directional"`` or ``"differences"`` force one. A linear loop
    converges in one update.
``"fixed-point"``
    ``x <- x + w (g(x) - x)`` with the relaxation ``w`` in (0, 1]
    (``relaxation``); it converges where ``g`` contracts.

The iteration starts from the tear signals' last values (the previous
step's solution) and ends when every element of ``F`` is within
``tolerance * (1 + |x_i|)``: the slots then hold the last pass, whose
inputs are the converged tear values, and each block's advance gets the
inputs of that pass. A loop that does not converge in ``max_iterations``
is an :class:`~toolbox.errors.AlgebraicLoopError` naming its blocks, the
worst signal and its residual.

Only float signals can be tear signals, the loop's blocks must share one
sample period, and the coupling must be Gauss-Seidel (under Jacobi every
connection lags a step, so there is no algebraic loop to solve).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolbox.errors import AlgebraicLoopError, ConfigurationError

__all__ = ["Settings", "Solver", "settings"]

METHODS = ("newton", "fixed-point")


@dataclass(frozen=True)
class Settings:
    """How algebraic loops are solved (module docs)."""

    method: str = "newton"
    tolerance: float = 1e-10
    max_iterations: int = 50
    relaxation: float = 1.0
    jacobian: str = "auto"

    def __post_init__(self):
        if self.jacobian not in ("auto", "directional", "differences"):
            raise ConfigurationError(f"algebraic jacobian {self.jacobian!r} is not one of "
                                     "'auto', 'directional', 'differences'")
        if self.method not in METHODS:
            raise ConfigurationError(f"algebraic method {self.method!r} is not one of "
                                     + ", ".join(repr(m) for m in METHODS))
        if not (isinstance(self.tolerance, (int, float)) and math.isfinite(self.tolerance)
                and self.tolerance > 0):
            raise ConfigurationError(f"algebraic tolerance {self.tolerance!r}: give a positive "
                                     "number (the residual allowed, relative to 1 + |x|)")
        if not (isinstance(self.max_iterations, int) and not isinstance(self.max_iterations, bool)
                and self.max_iterations >= 1):
            raise ConfigurationError(f"algebraic max_iterations {self.max_iterations!r}: give "
                                     "a whole number of at least 1")
        if not (isinstance(self.relaxation, (int, float)) and 0 < self.relaxation <= 1):
            raise ConfigurationError(f"algebraic relaxation {self.relaxation!r}: give a number "
                                     "in (0, 1]")


def settings(value) -> Settings | None:
    """``algebraic=`` as the master takes it: None (loops refused), a
    method name, a mapping of :class:`Settings` fields, or Settings."""
    if value is None or isinstance(value, Settings):
        return value
    if isinstance(value, str):
        return Settings(method=value)
    if isinstance(value, dict):
        unknown = set(value) - {"method", "tolerance", "max_iterations", "relaxation",
                                "jacobian"}
        if unknown:
            raise ConfigurationError(f"algebraic setting '{sorted(unknown)[0]}' is unknown; "
                                     "give method, tolerance, max_iterations, relaxation, "
                                     "jacobian")
        return Settings(**value)
    raise ConfigurationError(f"algebraic={value!r}: give None, 'newton', 'fixed-point' or a "
                             "dict of method, tolerance, max_iterations, relaxation")


def _solve(A: np.ndarray, b: np.ndarray):
    """``A^-1 b`` by Gaussian elimination with partial pivoting, one float
    operation at a time in the order of the compiled loop's (``c/tb_loop.c``,
    tb_newton_update), so that both give the same bits; None when ``A`` is
    singular. The loops are small (one row per tear value)."""
    n = len(b)
    A = [[float(v) for v in row] for row in A]
    b = [float(v) for v in b]
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(A[i][c]) > abs(A[p][c]):
                p = i
        if A[p][c] == 0.0 or not math.isfinite(A[p][c]):
            return None
        if p != c:
            A[c], A[p] = A[p], A[c]
            b[c], b[p] = b[p], b[c]
        for i in range(c + 1, n):
            f = A[i][c] / A[c][c]
            for j in range(c, n):
                A[i][j] = A[i][j] - f * A[c][j]
            b[i] = b[i] - f * b[c]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s = s - A[i][j] * b[j]
        b[i] = s / A[i][i]
    return np.array(b)


class Solver:
    """The evaluations of one algebraic loop, iterated to convergence; it
    stands in the schedule as one evaluation (its ``evaluate``) of a block
    without ports of its own."""

    inputs: tuple = ()
    outputs: tuple = ()

    def __init__(self, members, tears, values, settings_: Settings, ports):
        self.members = list(members)            # the loop's Evaluations, in order
        self.blocks = list(dict.fromkeys(e.name for e in self.members))
        self.name = "loop(" + ", ".join(self.blocks) + ")"
        self.tears = list(tears)                # (path, slot)
        self.vals = values
        self.s = settings_
        self.shapes = [np.shape(values[i]) for _, i in self.tears]
        self.sizes = [int(np.prod(s)) if s else 1 for s in self.shapes]
        self.ports = ports
        ready = [m.block._directional_ready() for m in self.members]
        if settings_.jacobian == "directional" and not all(ready):
            lack = [m.name for m, r in zip(self.members, ready) if not r]
            raise ConfigurationError(f"algebraic jacobian 'directional': block "
                                     f"'{lack[0]}' of the loop through {', '.join(self.blocks)} "
                                     "gives no derivatives of its outputs by its inputs (an "
                                     "FMU that provides directional derivatives does); take "
                                     "'auto' or 'differences'")
        self.directional = settings_.method == "newton" and settings_.jacobian != \
            "differences" and all(ready)
        self.run = None
        self.iterations = 0                     # over the run, for the result's meta
        self.worst = 0                          # the most any step took

    def bind(self, run) -> None:
        """The run whose slots and last inputs the passes write."""
        self.run = run
        self.iterations = self.worst = 0

    def _check_outputs(self, y, t):
        return y

    # ------------------------------------------------------------ passes
    def _x(self) -> np.ndarray:
        return np.concatenate([np.ravel(np.asarray(self.vals[i], float)) for _, i in self.tears])

    def _put(self, x: np.ndarray) -> None:
        o = 0
        for (_, i), shape, n in zip(self.tears, self.shapes, self.sizes):
            self.vals[i] = float(x[o]) if shape == () else x[o:o + n].reshape(shape).copy()
            o += n

    def _pass(self, t: float, x: np.ndarray, first: bool) -> np.ndarray:
        """g(x): the tear slots set to ``x``, the loop's evaluations in order."""
        self._put(x)
        vals, run = self.vals, self.run
        for q, blk, _m, ins, outs, fn, b, _ in self.members:
            run.where = (q, "output")
            u = {n: vals[i] for n, i in ins}
            run.last_u[b] = u
            y = fn(t, u)
            if first:
                y = blk._check_outputs(y, t) if len(outs) == len(blk.outputs) else y
            for n, i in outs:
                vals[i] = y[n]
        return self._x()

    def evaluate(self, t: float, u) -> dict:
        s, tol = self.s, self.s.tolerance
        first = self.run.k == 0
        x = self._x()
        for it in range(1, s.max_iterations + 1):
            g = self._pass(t, x, first)
            first = False
            r = g - x
            if not np.all(np.isfinite(r)):
                raise self._error(t, r, it, "a residual is not finite")
            if np.all(np.abs(r) <= tol * (1.0 + np.abs(g))):
                self._done(it)
                return {}
            if s.method == "fixed-point":
                x = x + s.relaxation * r
                continue
            J = self._chained() if self.directional else self._differences(t, x, g)
            dx = _solve(J - np.eye(x.size), r)
            if dx is None:
                raise self._error(t, r, it, "the loop's Jacobian is singular "
                                  "(try method = \"fixed-point\")")
            x = x - dx
        raise self._error(t, r, s.max_iterations, None)

    def _differences(self, t, x, g) -> np.ndarray:
        J = np.empty((x.size, x.size))
        for j in range(x.size):
            d = math.sqrt(np.finfo(float).eps) * max(1.0, abs(x[j]))
            xp = x.copy()
            xp[j] += d
            J[:, j] = (self._pass(t, xp, False) - g) / d
        return J

    def _chained(self) -> np.ndarray:
        """dg/dx from each block's derivatives of its outputs by its inputs
        at the last pass, chained in the pass's order (forward mode: each
        slot's derivative by the tear values)."""
        n = sum(self.sizes)
        tangent, o = {}, 0
        for (_, i), k in zip(self.tears, self.sizes):
            tangent[i] = np.eye(n)[o:o + k]
            o += k
        for q, blk, _m, ins, outs, _fn, _b, _ in self.members:
            fed = [(name, i) for name, i in ins if i in tangent]
            if not fed:
                continue
            outs = [(name, i) for name, i in outs if self.ports[f"{q}.{name}"].kind == "float"]
            D = blk._directional([name for name, _ in outs], [name for name, _ in fed])
            T = np.vstack([tangent[i] for _, i in fed])
            Y = D @ T
            r = 0
            for _name, i in outs:
                k = int(np.size(self.vals[i]))
                tangent[i] = Y[r:r + k]
                r += k
        return np.vstack([tangent[i] for _, i in self.tears])

    def _done(self, it: int) -> None:
        self.iterations += it
        self.worst = max(self.worst, it)

    def _error(self, t, r, it, why) -> AlgebraicLoopError:
        r = np.nan_to_num(np.abs(r), nan=np.inf)
        k = int(np.argmax(r))
        o, name = 0, self.tears[0][0]
        for (path, _), n in zip(self.tears, self.sizes):
            if k < o + n:
                name = path if n == 1 else f"{path}[{k - o}]"
                break
            o += n
        s = self.s
        text = why or (f"did not converge in {it} iteration{'s' if it != 1 else ''} "
                       f"({s.method}" + (f", relaxation {s.relaxation:g}"
                                         if s.method == "fixed-point" else "") + ")")
        err = AlgebraicLoopError(
            f"algebraic loop through blocks {', '.join(self.blocks)} at t = {t:g} s: {text}; "
            f"the largest residual is {r[k]:.3g} on '{name}' (tolerance {s.tolerance:g} x "
            "(1 + |value|)). Give more iterations (max_iterations), a smaller relaxation, the "
            "other method, or break the loop with a block without direct feedthrough",
            cycle=[p for p, _ in self.tears])
        err.block = self.blocks[0]
        err.time = t
        return err
