"""Mamdani fuzzy inference with an exact centroid.

Membership functions are piecewise linear (triangles, trapezoids and
shoulders). A :class:`MamdaniModule` has two inputs (an error ``e`` and its
rate ``de``) and one output, and infers with AND = min, implication = min
(clipping) and aggregation = max. The centroid of the aggregated set is
computed exactly, by integrating the piecewise-linear aggregated membership
between all of its breakpoints, not by sampling a universe.

Two exact paths compute it:

- the general one (any piecewise-linear output sets): the breakpoints are
  the sets' vertices, the points where a set's edges meet any clipping
  level, and the crossings of edges of different sets; between two of
  them the aggregate is linear, so trapezoid sums are exact;
- a closed form for evenly spaced triangles whose feet are the
  neighbouring peaks (the dissertation's sets): on each interval between
  two peaks only the two neighbouring sets are non-zero, and
  ``max(a, b) = a + b - min(a, b)`` gives the area and moment with min and
  max only. The same formulas, written with CasADi, give the module as a
  symbolic expression for code generation (:meth:`MamdaniModule.casadi`);
- the same closed form from the active sets only, when the inputs' sets are
  such triangles too and the rule table is banded (the output term's index
  ``clamp(c + a i + b j)``, ``a, b = +-1``, as Table 4.1 is): each input
  lies between two neighbouring sets, so at most four rules fire and they
  clip at most three neighbouring output sets, whose union's area and
  moment are three clipped triangles less their two pairwise overlaps
  (neighbours only meet each other). Everything is arithmetic on the
  inputs (the active sets' indices by ``floor``, the window of output sets
  by comparison), with no lookup and no branch, in numpy and in CasADi:
  the cost is that of the four firing rules, not of all 49.

Inputs beyond an input universe count as its edge value (the shoulders
then hold). An input that is NaN raises :class:`FuzzyError`. If no rule
fires (possible with user sets that leave gaps), the output is the
module's ``default`` (0.0 unless given) and
:meth:`MamdaniModule.fired` tells where it happened.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from toolbox.errors import ToolboxError
from toolbox.runtime import checkpoint

__all__ = ["FuzzyError", "MF", "triangle", "trapezoid", "left_shoulder", "right_shoulder",
           "Variable", "RuleBase", "MamdaniModule", "seed_module", "TERMS", "TABLE_4_1",
           "module_system", "module_from_system", "seed_system", "mf_term"]


class FuzzyError(ToolboxError, ValueError):
    """A malformed fuzzy set, variable, rule base, or a bad input value."""


@dataclass(frozen=True)
class MF:
    """A piecewise-linear membership function: vertices ``xs`` (increasing)
    with grades ``ys`` in [0, 1]; outside ``[xs[0], xs[-1]]`` it is ``left``
    and ``right`` (by default the end grades, as for shoulders)."""

    xs: tuple[float, ...]
    ys: tuple[float, ...]
    left: float | None = None
    right: float | None = None

    def __post_init__(self):
        xs, ys = np.asarray(self.xs, float), np.asarray(self.ys, float)
        if xs.ndim != 1 or xs.shape != ys.shape or len(xs) < 2:
            raise FuzzyError("a membership function needs at least two vertices")
        if np.any(np.diff(xs) <= 0) or not np.all(np.isfinite(xs)):
            raise FuzzyError(f"membership vertices {self.xs} must be finite and increasing")
        if np.any((ys < 0) | (ys > 1)):
            raise FuzzyError(f"membership grades {self.ys} must lie in [0, 1]")

    def __call__(self, x):
        return np.interp(x, self.xs, self.ys, left=self.left, right=self.right)

    @property
    def outer(self) -> tuple[float, float]:
        return (self.ys[0] if self.left is None else self.left,
                self.ys[-1] if self.right is None else self.right)

    @property
    def peak(self) -> float:
        """The middle of the points of largest grade."""
        ys = np.asarray(self.ys)
        idx = np.flatnonzero(ys == ys.max())
        return float(np.mean([self.xs[idx[0]], self.xs[idx[-1]]]))


def triangle(a: float, b: float, c: float) -> MF:
    """0 at ``a``, 1 at ``b``, 0 at ``c`` (``a == b`` or ``b == c`` for a half-triangle)."""
    if not a <= b <= c or a == c:
        raise FuzzyError(f"triangle({a}, {b}, {c}) needs a <= b <= c and a < c")
    if a == b:
        return MF((a, c), (1.0, 0.0), left=0.0, right=0.0)
    if b == c:
        return MF((a, c), (0.0, 1.0), left=0.0, right=0.0)
    return MF((a, b, c), (0.0, 1.0, 0.0))


def trapezoid(a: float, b: float, c: float, d: float) -> MF:
    """0 at ``a``, 1 from ``b`` to ``c``, 0 at ``d``."""
    if not a <= b <= c <= d or a == d:
        raise FuzzyError(f"trapezoid({a}, {b}, {c}, {d}) needs a <= b <= c <= d and a < d")
    xs, ys = [a, b, c, d], [0.0, 1.0, 1.0, 0.0]
    keep = [0] + [i for i in range(1, 4) if xs[i] > xs[i - 1]]
    xs, ys = [xs[i] for i in keep], [ys[i] for i in keep]
    if a == b:
        ys[0] = 1.0
    if c == d:
        ys[-1] = 1.0
    return MF(tuple(xs), tuple(ys), left=0.0, right=0.0)


def left_shoulder(b: float, c: float) -> MF:
    """1 up to ``b``, falling to 0 at ``c`` (and 1 for any input below)."""
    if not b < c:
        raise FuzzyError(f"left_shoulder({b}, {c}) needs b < c")
    return MF((b, c), (1.0, 0.0))


def right_shoulder(a: float, b: float) -> MF:
    """0 up to ``a``, rising to 1 at ``b`` (and 1 for any input above)."""
    if not a < b:
        raise FuzzyError(f"right_shoulder({a}, {b}) needs a < b")
    return MF((a, b), (0.0, 1.0))


class Variable:
    """A linguistic variable: a universe ``[lo, hi]`` and named terms."""

    def __init__(self, name: str, universe: tuple[float, float], terms: Mapping[str, MF]):
        lo, hi = (float(v) for v in universe)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise FuzzyError(f"variable '{name}': universe {universe} must be finite, lo < hi")
        if not terms:
            raise FuzzyError(f"variable '{name}' has no terms")
        self.name, self.lo, self.hi = name, lo, hi
        self.terms = dict(terms)
        self.names = list(self.terms)

    def grades(self, x) -> np.ndarray:
        """Membership grades ``(..., n_terms)`` of ``x`` clipped to the universe."""
        xc = np.clip(x, self.lo, self.hi)
        return np.stack([mf(xc) for mf in self.terms.values()], axis=-1)

    def index(self, term: str) -> int:
        try:
            return self.names.index(term)
        except ValueError:
            raise FuzzyError(f"variable '{self.name}' has no term '{term}'; its terms: "
                             f"{', '.join(self.names)}") from None


class RuleBase:
    """Rules ``IF e is A AND de is B THEN u is C``, as an index table.

    ``table[i, j]`` is the output term index for e-term i and de-term j, or
    -1 where no rule is given.
    """

    def __init__(self, table: np.ndarray, e: Variable, de: Variable, out: Variable):
        self.table = np.asarray(table, dtype=int)
        self.e, self.de, self.out = e, de, out

    @classmethod
    def from_table(cls, rows: Sequence[Sequence[str]], e: Variable, de: Variable,
                   out: Variable) -> RuleBase:
        """Rows indexed by the e-terms, columns by the de-terms (like Table 4.1);
        an entry is an output term name, or ``None``/``""`` for no rule."""
        if len(rows) != len(e.names):
            raise FuzzyError(f"rule table has {len(rows)} rows but '{e.name}' has "
                             f"{len(e.names)} terms ({', '.join(e.names)})")
        table = -np.ones((len(e.names), len(de.names)), dtype=int)
        for i, row in enumerate(rows):
            if len(row) != len(de.names):
                raise FuzzyError(f"rule table row {i} ({e.names[i]}) has {len(row)} entries "
                                 f"but '{de.name}' has {len(de.names)} terms")
            for j, term in enumerate(row):
                if term:
                    table[i, j] = out.index(term)
        return cls(table, e, de, out)

    @classmethod
    def from_list(cls, rules: Sequence[tuple[str, str, str]], e: Variable, de: Variable,
                  out: Variable) -> RuleBase:
        """Rules as ``(e_term, de_term, out_term)`` triples."""
        table = -np.ones((len(e.names), len(de.names)), dtype=int)
        for rule in rules:
            if len(rule) != 3:
                raise FuzzyError(f"rule {rule!r} is not (e_term, de_term, out_term)")
            i, j, k = e.index(rule[0]), de.index(rule[1]), out.index(rule[2])
            if table[i, j] >= 0 and table[i, j] != k:
                raise FuzzyError(f"rules conflict for ({rule[0]}, {rule[1]}): "
                                 f"{out.names[table[i, j]]} and {rule[2]}")
            table[i, j] = k
        return cls(table, e, de, out)

    def as_list(self) -> list[tuple[str, str, str]]:
        return [(self.e.names[i], self.de.names[j], self.out.names[k])
                for (i, j), k in np.ndenumerate(self.table) if k >= 0]


def _uniform_triangles(var: Variable):
    """(peaks, spacing) when the terms are evenly spaced triangles with feet at
    the neighbouring peaks and half-triangles at the universe's ends; else None."""
    peaks = []
    n = len(var.terms)
    if n < 2:
        return None
    for mf in var.terms.values():
        peaks.append(mf.peak)
    peaks = np.array(peaks)
    d = np.diff(peaks)
    if np.any(d <= 0) or not np.allclose(d, d[0], rtol=1e-12, atol=1e-12):
        return None
    step = d[0]
    if not (math.isclose(peaks[0], var.lo, abs_tol=1e-12)
            and math.isclose(peaks[-1], var.hi, abs_tol=1e-12)):
        return None
    grid = np.linspace(var.lo, var.hi, 8 * (n - 1) + 1)
    for k, mf in enumerate(var.terms.values()):
        ideal = np.maximum(0.0, 1.0 - np.abs(grid - peaks[k]) / step)
        if not np.allclose(mf(grid), ideal, atol=1e-12):
            return None
    return peaks, step


class MamdaniModule:
    """A two-input, one-output Mamdani module (min, min, max, centroid).

    Calling it on scalars or arrays ``(e, de)`` (broadcast together) returns
    ``u`` of the broadcast shape.

    Parameters
    ----------
    rules : RuleBase
    defuzz : {"centroid", "bisector", "mom"}
        Centroid (exact), bisector (the point splitting the area in half,
        exact), or mean of maximum (of the aggregated set).
    default : float
        The output where no rule fires.
    """

    def __init__(self, rules: RuleBase, *, defuzz: str = "centroid", default: float = 0.0):
        if defuzz not in ("centroid", "bisector", "mom"):
            raise FuzzyError(f"defuzz {defuzz!r} is not one of centroid, bisector, mom")
        self.rules = rules
        self.e, self.de, self.out = rules.e, rules.de, rules.out
        self.defuzz = defuzz
        self.default = float(default)
        self._uniform = _uniform_triangles(self.out)
        # uniform input terms are evaluated in closed form; the end terms act as
        # shoulders because inputs are clipped to the universe
        self._uni_e = _uniform_triangles(self.e)
        self._uni_de = _uniform_triangles(self.de)
        self._masks = [(self.rules.table == k) for k in range(len(self.out.names))]
        self._band = _banded(self.rules.table, len(self.out.names)) \
            if self._uniform is not None and self._uni_e is not None \
            and self._uni_de is not None and len(self.out.names) >= 3 else None
        self._prepare_general()
        self._scalar = None
        if self._uniform is not None and self.defuzz == "centroid" and self._uni_e is not None \
                and self._uni_de is not None:
            self._build_scalar()

    # exchange formats (toolbox.control.fuzzy_io)
    def to_fis(self, path, name: str = "module"):
        """Write as a MATLAB FIS file."""
        from toolbox.control.fuzzy_io import to_fis
        return to_fis(self, path, name)

    def to_fcl(self, path, name: str = "module"):
        """Write as an IEC 61131-7 FCL function block."""
        from toolbox.control.fuzzy_io import to_fcl
        return to_fcl(self, path, name)

    def to_fll(self, path, name: str = "module", resolution: int = 100):
        """Write in the fuzzylite language."""
        from toolbox.control.fuzzy_io import to_fll
        return to_fll(self, path, name, resolution)

    @classmethod
    def from_fis(cls, path) -> MamdaniModule:
        from toolbox.control.fuzzy_io import from_fis
        return from_fis(path)

    @classmethod
    def from_fcl(cls, path) -> MamdaniModule:
        from toolbox.control.fuzzy_io import from_fcl
        return from_fcl(path)

    @classmethod
    def from_fll(cls, path) -> MamdaniModule:
        from toolbox.control.fuzzy_io import from_fll
        return from_fll(path)

    def _build_scalar(self):
        """Scalar calls go through the CasADi form of the same closed formula,
        evaluated into preallocated buffers (about a microsecond a call)."""
        import casadi as ca

        es, ds = ca.SX.sym("e"), ca.SX.sym("de")
        f = ca.Function("fuzzy_module", [es, ds], [self.casadi(es, ds)])
        buf, ev = f.buffer()
        self._sargs = (np.zeros(1), np.zeros(1), np.zeros(1))
        buf.set_arg(0, memoryview(self._sargs[0]))
        buf.set_arg(1, memoryview(self._sargs[1]))
        buf.set_res(0, memoryview(self._sargs[2]))
        self._scalar = (f, buf, ev)

    def _scalar_eval(self, e, de):
        e, de = float(e), float(de)
        if e != e or de != de:
            bad = "e" if e != e else "de"
            raise FuzzyError(f"fuzzy module input '{bad}' is NaN: the module needs finite "
                             "inputs (check the signal feeding it)")
        a, b, r = self._sargs
        a[0], b[0] = e, de
        self._scalar[2]()
        return float(r[0])

    # ------------------------------------------------------------ firing
    def _grades(self, var, uni, x):
        if uni is not None:
            peaks, step = uni
            xc = np.clip(x, var.lo, var.hi)[..., None]
            return np.maximum(0.0, 1.0 - np.abs(xc - peaks) / step)
        return var.grades(x)

    def strengths(self, e, de) -> np.ndarray:
        """Clipping level of each output term, shape ``(..., n_out)``."""
        e, de = np.broadcast_arrays(np.asarray(e, float), np.asarray(de, float))
        if np.isnan(e).any() or np.isnan(de).any():
            bad = "e" if np.isnan(e).any() else "de"
            raise FuzzyError(f"fuzzy module input '{bad}' is NaN: the module needs finite "
                             "inputs (check the signal feeding it)")
        ge = self._grades(self.e, self._uni_e, e)
        gd = self._grades(self.de, self._uni_de, de)
        fire = np.minimum(ge[..., :, None], gd[..., None, :])
        out = np.zeros(e.shape + (len(self.out.names),))
        for k, mask in enumerate(self._masks):
            if mask.any():
                out[..., k] = fire[..., mask].max(axis=-1)
        return out

    def fired(self, e, de) -> np.ndarray:
        """True where at least one rule fires."""
        return self.strengths(e, de).max(axis=-1) > 0

    def aggregate(self, e, de, u) -> np.ndarray:
        """The aggregated output membership at the points ``u`` (last axis)."""
        w = self.strengths(e, de)
        u = np.asarray(u, float)
        grades = self.out.grades(u)                      # (M, n_out)
        return np.minimum(grades, w[..., None, :]).max(axis=-1)

    # -------------------------------------------------------- the output
    def __call__(self, e, de):
        if self._scalar is not None and np.ndim(e) == 0 and np.ndim(de) == 0:
            return self._scalar_eval(e, de)
        if self._band is not None and self.defuzz == "centroid":
            e, de = np.broadcast_arrays(np.asarray(e, float), np.asarray(de, float))
            if np.isnan(e).any() or np.isnan(de).any():
                bad = "e" if np.isnan(e).any() else "de"
                raise FuzzyError(f"fuzzy module input '{bad}' is NaN: the module needs finite "
                                 "inputs (check the signal feeding it)")
            num, den = self._active_parts(e, de, np)
            u = num / den              # den > 0: some rule always fires (the sets cover)
            return u if u.ndim else float(u)
        w = self.strengths(e, de)
        if self.defuzz == "centroid" and self._uniform is not None:
            num, den = _uniform_centroid_parts(w, *self._uniform, np)
        else:
            return self._general(w)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(den > 0, num / np.where(den > 0, den, 1.0), self.default)
        return u if u.ndim else float(u)

    # ----------------------------------------------- general exact path
    def _prepare_general(self):
        segs = []                       # (slope, intercept, x0, x1, term index)
        verts = []
        for k, mf in enumerate(self.out.terms.values()):
            xs, ys = np.asarray(mf.xs), np.asarray(mf.ys)
            verts += list(xs)
            # constant extensions to the universe ends
            left, right = mf.outer
            xs_ext = np.concatenate([[min(self.out.lo, xs[0])], xs, [max(self.out.hi, xs[-1])]])
            ys_ext = np.concatenate([[left], ys, [right]])
            for a in range(len(xs_ext) - 1):
                x0, x1 = xs_ext[a], xs_ext[a + 1]
                if x1 <= x0:
                    continue
                slope = (ys_ext[a + 1] - ys_ext[a]) / (x1 - x0)
                segs.append((slope, ys_ext[a] - slope * x0, x0, x1, k))
        self._segs = np.array(segs)
        fixed = [self.out.lo, self.out.hi] + verts
        # crossings of edges of different sets (independent of the input)
        s = self._segs
        for i in range(len(s)):
            for j in range(i + 1, len(s)):
                if s[i, 4] == s[j, 4] or s[i, 0] == s[j, 0]:
                    continue
                x = (s[j, 1] - s[i, 1]) / (s[i, 0] - s[j, 0])
                if max(s[i, 2], s[j, 2]) <= x <= min(s[i, 3], s[j, 3]):
                    fixed.append(x)
        fixed = np.array(fixed)
        self._fixed = np.unique(fixed[(fixed >= self.out.lo) & (fixed <= self.out.hi)])

    def _general(self, w: np.ndarray):
        """Exact defuzzification for any piecewise-linear output sets."""
        shape = w.shape[:-1]
        W = w.reshape(-1, w.shape[-1])                   # (N, K)
        s = self._segs
        sloped = s[s[:, 0] != 0]
        # where each sloped edge meets each clipping level
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (W[:, None, :] - sloped[None, :, 1, None]) / sloped[None, :, 0, None]
        ok = (x >= sloped[None, :, 2, None]) & (x <= sloped[None, :, 3, None])
        x = np.where(ok, x, self.out.lo).reshape(len(W), -1)
        pts = np.concatenate([np.broadcast_to(self._fixed, (len(W), len(self._fixed))), x],
                             axis=1)
        pts = np.sort(np.clip(pts, self.out.lo, self.out.hi), axis=1)
        grades = np.stack([mf(pts) for mf in self.out.terms.values()], axis=-1)
        mu = np.minimum(grades, W[:, None, :]).max(axis=-1)          # (N, P)
        dx = np.diff(pts, axis=1)
        ma, mb, xa, xb = mu[:, :-1], mu[:, 1:], pts[:, :-1], pts[:, 1:]
        area_seg = 0.5 * (ma + mb) * dx
        area = area_seg.sum(axis=1)
        if self.defuzz == "centroid":
            moment = (dx / 6.0 * (xa * (2 * ma + mb) + xb * (ma + 2 * mb))).sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                u = np.where(area > 0, moment / np.where(area > 0, area, 1.0), self.default)
        elif self.defuzz == "bisector":
            u = np.array([_bisect(p, m, a, self.default) for p, m, a in zip(pts, mu, area)])
        else:  # mean of maximum
            top = mu.max(axis=1, keepdims=True)
            u = np.array([_mom(p, m, t[0], self.default) for p, m, t in zip(pts, mu, top)])
        u = u.reshape(shape)
        return u if u.ndim else float(u)

    # ------------------------------------------------- the active sets
    def _active_parts(self, e, de, lib):
        """Moment and area of the aggregated set from the active sets only
        (module docs), with numpy (``lib = np``) or CasADi."""
        if lib is np:
            fmin, fmax, floor = np.minimum, np.maximum, np.floor

            def eq(x, y):
                return (x == y) * 1.0
        else:
            fmin, fmax, floor = lib.fmin, lib.fmax, lib.floor

            def eq(x, y):
                return x == y

        def clamp(x, lo, hi):
            return fmin(fmax(x, lo), hi)

        def active(x, var, uni):
            n = len(uni[0])
            xc = clamp(x, var.lo, var.hi)
            pos = (xc - var.lo) * ((n - 1) / (var.hi - var.lo))   # 0 .. n - 1 over the sets
            i = clamp(floor(pos), 0, n - 2)                # the left active set
            t = pos - i                                    # 0 .. 1 across the pair
            return i, (1 - t, t)

        i, ge = active(e, self.e, self._uni_e)
        j, gd = active(de, self.de, self._uni_de)
        c, a, b = self._band
        n = len(self._uniform[0])
        lo = self.out.lo
        D = (self.out.hi - lo) / (n - 1)
        s0 = c + a * i + b * j                             # the output index of rule (i, j)
        base = clamp(s0 + min(0, a) + min(0, b), 0, n - 3)  # the window of 3 output sets
        level = [0.0, 0.0, 0.0]
        for di in (0, 1):
            for dj in (0, 1):
                w = fmin(ge[di], gd[dj])
                q = clamp(s0 + a * di + b * dj, 0, n - 1) - base
                for r in range(3):
                    level[r] = fmax(level[r], w * eq(q, r))
        area = moment = 0.0
        for r in range(3):
            k, w = base + r, level[r]
            first, last = eq(k, 0), eq(k, n - 1)          # the half-triangles at the ends
            A = D * w * (2 - w) * (1 - 0.5 * first - 0.5 * last)
            v = 1 - w
            area = area + A
            moment = moment + (lo + k * D) * A + D * D * (1 - v * v * v) / 6 * (first - last)
            if r < 2:                                      # the overlap with the next set
                m = fmin(fmin(w, level[r + 1]), 0.5)
                Ao = D / 4 - D * (0.5 - m) * (0.5 - m)
                area = area - Ao
                moment = moment - Ao * (lo + (k + 0.5) * D)
        return moment, area

    # ------------------------------------------------------------ CasADi
    def casadi(self, e, de, form: str = "auto"):
        """The module as a CasADi expression of ``e`` and ``de`` (SX or MX
        scalars): exact centroid with the closed form of uniform triangles,
        from the active sets (``form="active"``, the default where the rule
        table is banded) or from every rule (``form="full"``)."""
        import casadi as ca

        if self._uniform is None or self.defuzz != "centroid" or self._uni_e is None \
                or self._uni_de is None:
            raise FuzzyError("the CasADi form needs evenly spaced triangular sets on inputs "
                             "and output (like the dissertation's) and centroid "
                             "defuzzification")
        if form not in ("auto", "active", "full"):
            raise FuzzyError(f"form {form!r} is not one of auto, active, full")
        if form == "active" and self._band is None:
            raise FuzzyError("the active-set form needs a banded rule table (the output "
                             "term's index clamp(c + a i + b j), a, b = +-1, as Table 4.1)")
        if form != "full" and self._band is not None:
            num, den = self._active_parts(e, de, ca)
            out = num / den
            checkpoint()
            return out

        def grades(x, var, uni):
            peaks, step = uni
            xc = ca.fmin(ca.fmax(x, var.lo), var.hi)
            return [ca.fmax(0, 1 - ca.fabs(xc - p) / step) for p in peaks]

        ge = grades(e, self.e, self._uni_e)
        gd = grades(de, self.de, self._uni_de)
        w = []
        for mask in self._masks:
            cells = [ca.fmin(ge[i], gd[j]) for i, j in zip(*np.nonzero(mask))]
            if not cells:
                w.append(ca.DM(0.0))
                continue
            acc = cells[0]
            for c in cells[1:]:
                acc = ca.fmax(acc, c)
            w.append(acc)
        num, den = _uniform_centroid_parts(w, *self._uniform, ca)
        out = ca.if_else(den > 0, num / ca.fmax(den, 1e-300), self.default)
        checkpoint()          # CasADi's wrappers may have dropped a Ctrl-C
        return out


def _banded(table: np.ndarray, n_out: int):
    """``(c, a, b)`` when ``table[i, j] == clamp(c + a i + b j, 0, n_out - 1)``
    everywhere with ``a, b`` in (+1, -1) (Table 4.1: c = -3, a = b = 1),
    else None (a rule missing, or another pattern)."""
    t = np.asarray(table)
    if (t < 0).any():
        return None
    I, J = np.indices(t.shape)
    for a in (1, -1):
        for b in (1, -1):
            for c in range(-2 * max(t.shape) - n_out, 2 * max(t.shape) + n_out + 1):
                if np.array_equal(np.clip(c + a * I + b * J, 0, n_out - 1), t):
                    return c, a, b
    return None


def _uniform_centroid_parts(w, peaks, step, lib):
    """Moment and area of the aggregated set of evenly spaced triangles
    clipped at levels ``w[..., k]``, in closed form (numpy or CasADi)."""
    if lib is np:
        fmin = np.minimum
        wk = [w[..., k] for k in range(w.shape[-1])]
    else:
        fmin = lib.fmin
        wk = list(w)
    D = step
    num = 0.0
    den = 0.0
    for k in range(len(peaks) - 1):
        wa, wb = wk[k], wk[k + 1]
        va, vb = 1 - wa, 1 - wb
        # falling edge of set k clipped at wa, rising edge of set k+1 at wb
        A_a = D * (1 - va * va) / 2
        M_a = D * D * (1 - va * va * va) / 6
        A_b = D * (1 - vb * vb) / 2
        M_b = D * A_b - D * D * (1 - vb * vb * vb) / 6
        # their minimum: the tent of height 1/2 clipped at min(wa, wb)
        c = fmin(fmin(wa, wb), 0.5)
        A_m = D / 4 - D * (0.5 - c) * (0.5 - c)
        M_m = A_m * D / 2
        area = A_a + A_b - A_m
        num = num + peaks[k] * area + (M_a + M_b - M_m)
        den = den + area
    return num, den


def _bisect(pts, mu, area, default):
    if area <= 0:
        return default
    half, acc = area / 2, 0.0
    for a in range(len(pts) - 1):
        x0, x1, m0, m1 = pts[a], pts[a + 1], mu[a], mu[a + 1]
        seg = 0.5 * (m0 + m1) * (x1 - x0)
        if acc + seg >= half and seg > 0:
            # solve int_x0^x (m0 + s (x - x0)) = half - acc, s = slope
            need, dx = half - acc, x1 - x0
            s = (m1 - m0) / dx
            if abs(s) < 1e-15:
                return x0 + need / m0
            t = (-m0 + math.sqrt(m0 * m0 + 2 * s * need)) / s
            return x0 + t
        acc += seg
    return float(pts[-1])


def _mom(pts, mu, top, default):
    if top <= 0:
        return default
    # the maximum is reached on whole segments or at points; average the set
    on = np.isclose(mu, top, rtol=0, atol=1e-12)
    lengths, mids = [], []
    for a in range(len(pts) - 1):
        if on[a] and on[a + 1] and pts[a + 1] > pts[a]:
            lengths.append(pts[a + 1] - pts[a])
            mids.append(0.5 * (pts[a] + pts[a + 1]))
    if lengths:
        return float(np.average(mids, weights=lengths))
    return float(np.mean(pts[on]))


TERMS = ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")

#: The dissertation's rule base (Table 4.1): rows e, columns de.
TABLE_4_1 = (
    ("NB", "NB", "NB", "NB", "NM", "NS", "ZO"),
    ("NB", "NB", "NB", "NM", "NS", "ZO", "PS"),
    ("NB", "NB", "NM", "NS", "ZO", "PS", "PM"),
    ("NB", "NM", "NS", "ZO", "PS", "PM", "PB"),
    ("NM", "NS", "ZO", "PS", "PM", "PB", "PB"),
    ("NS", "ZO", "PS", "PM", "PB", "PB", "PB"),
    ("ZO", "PS", "PM", "PB", "PB", "PB", "PB"),
)


def seed_terms(shoulders: bool) -> dict[str, MF]:
    """Seven evenly spaced sets on [-1, 1], peaks at k/3, feet at the
    neighbouring peaks; NB and PB are shoulders (inputs) or half-triangles
    (output)."""
    peaks = [k / 3 for k in range(-3, 4)]
    terms = {}
    for k, name in enumerate(TERMS):
        p = peaks[k]
        if k == 0:
            terms[name] = left_shoulder(p, peaks[1]) if shoulders else triangle(p, p, peaks[1])
        elif k == 6:
            terms[name] = right_shoulder(peaks[5], p) if shoulders else triangle(peaks[5], p, p)
        else:
            terms[name] = triangle(peaks[k - 1], p, peaks[k + 1])
    return terms


def seed_module(**kwargs) -> MamdaniModule:
    """The dissertation's module: normalised universes [-1, 1], seven sets
    NB..PB, the 49 rules of Table 4.1, Mamdani max-min, centroid."""
    e = Variable("e", (-1, 1), seed_terms(True))
    de = Variable("de", (-1, 1), seed_terms(True))
    u = Variable("u", (-1, 1), seed_terms(False))
    return MamdaniModule(RuleBase.from_table(TABLE_4_1, e, de, u), **kwargs)


# ------------------------------------------------- the module as a FuzzySystem
_DEFUZZ_KIND = {"centroid": "Centroid", "bisector": "Bisector", "mom": "MeanOfMaximum"}


def mf_term(name: str, mf: MF, lo: float, hi: float):
    """A piecewise-linear set as the fuzzy engine's term, equal on ``[lo, hi]``:
    a Triangle, Trapezoid or Ramp (a shoulder) where it is one, else a
    Discrete through its vertices."""
    from toolbox.control.fuzzy.terms import Discrete, Ramp, Trapezoid, Triangle

    xs, ys = list(mf.xs), list(mf.ys)
    out_l, out_r = mf.outer
    if all(y == 1.0 for y in ys) and out_l == 1.0 and out_r == 1.0:
        return Discrete(name, ((lo, 1.0), (hi, 1.0)))          # 1 everywhere
    if all(y == 1.0 for y in ys) and (out_l == 1.0 or xs[0] <= lo) and \
            (out_r == 1.0 or xs[-1] >= hi):
        return Trapezoid(name, min(xs[0], lo), min(xs[0], lo), max(xs[-1], hi), max(xs[-1], hi))
    if len(xs) == 2 and ys == [1.0, 0.0] and (out_l == 1.0 or xs[0] <= lo) and \
            (out_r == 0.0 or xs[1] >= hi):
        return Ramp(name, xs[1], xs[0])
    if len(xs) == 2 and ys == [0.0, 1.0] and (out_r == 1.0 or xs[1] >= hi) and \
            (out_l == 0.0 or xs[0] <= lo):
        return Ramp(name, xs[0], xs[1])
    if len(xs) == 2 and ys == [1.0, 0.0] and out_l == 0.0:
        return Triangle(name, xs[0], xs[0], xs[1])
    if len(xs) == 2 and ys == [0.0, 1.0] and out_r == 0.0:
        return Triangle(name, xs[0], xs[1], xs[1])
    if len(xs) == 3 and ys == [0.0, 1.0, 0.0] and out_l == 0.0 and out_r == 0.0:
        return Triangle(name, *xs)
    if len(xs) == 4 and ys == [0.0, 1.0, 1.0, 0.0] and out_l == 0.0 and out_r == 0.0:
        return Trapezoid(name, *xs)
    if (xs[0] > lo and out_l != ys[0]) or (xs[-1] < hi and out_r != ys[-1]):
        raise FuzzyError(f"set '{name}' jumps at the end of its vertices inside the range "
                         f"[{lo:g}, {hi:g}]; no term of the engine represents a vertical edge "
                         "there")
    return Discrete(name, tuple(zip(map(float, xs), map(float, ys))))


def module_system(module: MamdaniModule, name: str = "module"):
    """The module as a :class:`~toolbox.control.fuzzy.system.FuzzySystem`:
    two inputs bounded to their ranges (the module clips them), one output,
    one rule block of AND = min, implication = min, aggregation = max."""
    from toolbox.control.fuzzy.rules import And, Conclusion, Prop, Rule, RuleBlock
    from toolbox.control.fuzzy.system import Defuzzifier, FuzzySystem, InputVariable, OutputVariable

    def terms(v):
        return {t: mf_term(t, mf, v.lo, v.hi) for t, mf in v.terms.items()}

    e = InputVariable(module.e.name, module.e.lo, module.e.hi, terms(module.e), lock_range=True)
    de = InputVariable(module.de.name, module.de.lo, module.de.hi, terms(module.de),
                       lock_range=True)
    out = OutputVariable(module.out.name, module.out.lo, module.out.hi, terms(module.out),
                         aggregation="Maximum",
                         defuzzifier=Defuzzifier(_DEFUZZ_KIND[module.defuzz]),
                         default=module.default)
    rules = [Rule(And(Prop(e.name, (), a), Prop(de.name, (), b)),
                  (Conclusion(out.name, (), c),)) for a, b, c in module.rules.as_list()]
    block = RuleBlock("rules", rules, conjunction="Minimum", disjunction="Maximum",
                      implication="Minimum")
    return FuzzySystem(name, [e, de], [out], [block])


def _term_mf(term, lo, hi) -> MF:
    """A piecewise-linear term as an :class:`MF` on ``[lo, hi]``."""
    segs = term.segments()
    if segs is None:
        raise FuzzyError(f"term '{term.name}' ({term.kind}) is not piecewise linear")
    pts = []
    for x0, x1, y0, y1 in segs:
        if x1 <= lo or x0 >= hi:
            continue
        a, b = max(x0, lo), min(x1, hi)
        if math.isinf(x0) or math.isinf(x1) or x1 == x0:       # a flat piece
            ya = yb = y0
        else:
            ya = y0 + (y1 - y0) * (a - x0) / (x1 - x0)
            yb = y0 + (y1 - y0) * (b - x0) / (x1 - x0)
        if pts and pts[-1][0] == a:
            if pts[-1][1] != ya:
                raise FuzzyError(f"term '{term.name}' jumps at {a:g}")
            pts.append((b, yb))
        else:
            pts += [(a, ya), (b, yb)]
    xs, ys = [], []
    for x, y in pts:
        if xs and x == xs[-1]:
            continue
        xs.append(x)
        ys.append(y)
    if len(xs) < 2:
        raise FuzzyError(f"term '{term.name}' has no extent on [{lo:g}, {hi:g}]")
    return MF(tuple(xs), tuple(ys))


def module_from_system(system) -> MamdaniModule:
    """The system as a :class:`MamdaniModule`, where it is one: two inputs,
    one output, one rule block of single-set AND rules of weight 1 with min
    implication, max aggregation and a centroid, bisector or mean-of-maximum
    defuzzifier over piecewise-linear sets."""

    why = _not_a_module(system)
    if why:
        raise FuzzyError(f"system '{system.name}' is not a two-input Mamdani module ({why}); "
                         "use toolbox.control.fuzzy.FuzzySystem for it")
    e, de = system.inputs
    out = system.outputs[0]

    def var(v):
        return Variable(v.name, (v.lo, v.hi), {t: _term_mf(term, v.lo, v.hi)
                                               for t, term in v.terms.items()})

    ve, vde, vo = var(e), var(de), var(out)
    triples = []
    for r in system.blocks[0].rules:
        a, b = r.antecedent.left, r.antecedent.right
        if a.variable != e.name:
            a, b = b, a
        triples.append((a.term, b.term, r.conclusions[0].term))
    defuzz = {v: k for k, v in _DEFUZZ_KIND.items()}[out.defuzzifier.kind]
    default = out.default if math.isfinite(out.default) else out.mid
    return MamdaniModule(RuleBase.from_list(triples, ve, vde, vo), defuzz=defuzz, default=default)


def _not_a_module(system) -> str:
    from toolbox.control.fuzzy.rules import And, Prop

    if len(system.inputs) != 2 or len(system.outputs) != 1 or len(system.blocks) != 1:
        return (f"{len(system.inputs)} inputs, {len(system.outputs)} outputs, "
                f"{len(system.blocks)} rule blocks")
    b = system.blocks[0]
    out = system.outputs[0]
    if (b.conjunction, b.implication, out.aggregation) != ("Minimum", "Minimum", "Maximum"):
        return f"AND {b.conjunction}, implication {b.implication}, aggregation {out.aggregation}"
    if b.activation.kind != "General":
        return f"activation {b.activation.kind}"
    if out.defuzzifier.kind not in _DEFUZZ_KIND.values():
        return f"defuzzifier {out.defuzzifier.kind}"
    if out.lock_range or out.lock_previous or not all(v.enabled for v in
                                                      (*system.inputs, out)) or not b.enabled:
        return "a lock or a disabled part"
    names = {system.inputs[0].name, system.inputs[1].name}
    for r in b.rules:
        a = r.antecedent
        if r.weight != 1.0 or len(r.conclusions) != 1 or r.conclusions[0].hedges or \
                not isinstance(a, And) or not isinstance(a.left, Prop) or \
                not isinstance(a.right, Prop) or a.left.hedges or a.right.hedges or \
                {a.left.variable, a.right.variable} != names:
            return f"the rule '{r.text()}' is not 'if e is A and de is B then u is C'"
    for v in (*system.inputs, out):
        for t in v.terms.values():
            if t.segments() is None or (hasattr(t, "height") and t.height != 1.0):
                return f"term '{t.name}' of '{v.name}' is not piecewise linear"
    return ""


def seed_form(system):
    """The fast form of a system that is the dissertation's kind of module
    (the engine picks it for ``mode="exact"``): a :class:`MamdaniModule` with
    evenly spaced triangles on both inputs and the output, a complete banded
    table, centroid, inputs bounded to their ranges, and a default equal to
    the module's; None otherwise."""
    if _not_a_module(system) or not all(v.lock_range for v in system.inputs):
        return None
    out = system.outputs[0]
    if out.defuzzifier.kind != "Centroid":
        return None
    try:
        m = module_from_system(system)
    except FuzzyError:
        return None
    if m._band is None or m._scalar is None:
        return None
    if len(system.blocks[0].rules) != m.rules.table.size:
        return None
    return m


def seed_system(**kwargs):
    """The dissertation's module as a FuzzySystem (Table 4.1, seven sets)."""
    return module_system(seed_module(**kwargs), "seed")
