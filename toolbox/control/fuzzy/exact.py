"""Exact defuzzification of an aggregated fuzzy set (``mode="exact"``).

The output range is cut once, when the system is built, into *cells*: at
every vertex of a piecewise-linear term, every point where a smooth term is
not analytic or has an extremum, and every crossing of two terms' curves.
Inside a cell each term is one line (or one smooth monotone arc), and the
terms keep their order. At evaluation, the activation degrees add the
points where a clipped set meets a level (``min(mu, d)`` bends where
``mu = d``), where two scaled sets cross (``d_p mu_p = d_q mu_q`` under the
product), and where a bounded sum reaches 1; these few points per cell are
sorted by a min/max network, so the same code runs on numpy arrays and on
CasADi symbols. Between two consecutive points the aggregated membership is
a polynomial (piecewise-linear terms: a line) or a smooth arc:

- lines (min or product implication, maximum or sum aggregation, every term
  piecewise linear): trapezoids give the area and ``dx/6 (x0 (2 f0 + f1) +
  x1 (f0 + 2 f1))`` the moment, exactly;
- polynomials (S/Z/Pi shapes, the algebraic sum): Gauss-Legendre with as
  many nodes as the degree needs, exactly;
- smooth arcs (Gaussian, bell, sigmoid, cosine, ...; Einstein and Hamacher
  norms): 10-node Gauss-Legendre on cells no wider than half the term's
  scale, to about 1e-13 of the range.

The bisector solves the half area inside the right piece (a quadratic on a
line, Newton's method on an arc); the smallest, mean and largest of maximum
come from the set where the membership equals its maximum (the mean over
that whole set, MATLAB's definition in the limit of fine sampling).
"""
from __future__ import annotations

import math

import numpy as np

from toolbox.control.fuzzy.norms import SNORMS, TNORMS
from toolbox.control.fuzzy.ops import NP, merge_sorted, sort_network

__all__ = ["Geometry", "integrate", "KNOWN_KINKS"]

_GL = {n: np.polynomial.legendre.leggauss(n) for n in range(1, 13)}
_BISECT = 60
#: implications and aggregations whose bends the integrator places exactly
KNOWN_KINKS = {"implication": ("Minimum", "AlgebraicProduct", "BoundedDifference",
                               "NilpotentMinimum", "DrasticProduct", "EinsteinProduct",
                               "HamacherProduct"),
               "aggregation": ("Maximum", "UnboundedSum", "AlgebraicSum", "EinsteinSum",
                               "HamacherSum", "BoundedSum", "DrasticSum")}
_SMOOTH_NORMS = ("EinsteinProduct", "HamacherProduct", "EinsteinSum", "HamacherSum")


class Cell:
    __slots__ = ("a", "b", "lines", "active", "rising", "panels")

    def __init__(self, a, b):
        self.a, self.b = a, b
        self.lines = {}        # term index -> (slope, intercept) of a linear term
        self.active = []       # term indices not (machine-) zero here
        self.rising = {}       # term index -> +1 / -1 / 0 for a smooth term
        self.panels = 1        # Gauss-Legendre panels per piece (smooth terms)


#: below this fraction of its height a smooth term counts as zero on a cell
#: (a Gaussian beyond 8.6 standard deviations): it changes no integral above rounding
_NEGLIGIBLE = 1e-17


class Geometry:
    """The fixed partition of one output variable's range (see the module)."""

    def __init__(self, var, subdivide: int = 1):
        from toolbox.control.fuzzy.module import FuzzyError

        self.lo, self.hi = float(var.lo), float(var.hi)
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise FuzzyError(f"output '{var.name}': range [{var.lo}, {var.hi}] must be finite "
                             "with lo < hi for an integral defuzzifier")
        self.names = list(var.terms)
        self.terms = [var.terms[n] for n in self.names]
        for t in self.terms:
            if t.dynamic:
                raise FuzzyError(f"output '{var.name}': term '{t.name}' ({t.kind}) of an "
                                 "integral defuzzifier depends on the inputs; exact "
                                 "integration needs fixed sets (use mode='fuzzylite' or "
                                 "'matlab', which sample it)")
        self.segs = [t.segments() for t in self.terms]
        self.linear = all(s is not None for s in self.segs)
        self.degree = max((t.degree for t in self.terms), default=1) \
            if all(t.degree is not None for t in self.terms) else None
        self.subdivide = subdivide
        knots = {self.lo, self.hi}
        for t, sg in zip(self.terms, self.segs):
            pts = [q for seg in sg for q in seg[:2]] if sg is not None else t.breaks()
            knots.update(q for q in pts if self.lo < q < self.hi)
        knots = self._crossings(sorted(knots))
        self.cells = [self._cell(a, b) for a, b in zip(knots, knots[1:]) if b > a]

    def _line(self, k, a, b):
        """(slope, intercept) of linear term ``k`` on the cell (a, b)."""
        mid = 0.5 * (a + b)
        for x0, x1, y0, y1 in self.segs[k]:
            if x0 <= mid <= x1:
                if math.isinf(x0) or math.isinf(x1) or x1 == x0:
                    return 0.0, float(y0)
                sl = (y1 - y0) / (x1 - x0)
                return sl, y0 - sl * x0
        return 0.0, 0.0

    def _crossings(self, knots):
        extra = []
        for a, b in zip(knots, knots[1:]):
            if self.linear:
                lines = [self._line(k, a, b) for k in range(len(self.terms))]
                for i in range(len(lines)):
                    for j in range(i + 1, len(lines)):
                        (si, ki), (sj, kj) = lines[i], lines[j]
                        if si != sj:
                            x = (kj - ki) / (si - sj)
                            if a < x < b:
                                extra.append(x)
                continue
            xs = np.linspace(a, b, 65)
            with np.errstate(all="ignore"):
                ys = [np.asarray(t.mu(xs), float) for t in self.terms]
            for i in range(len(ys)):
                for j in range(i + 1, len(ys)):
                    d = ys[i] - ys[j]
                    for k in np.flatnonzero(d[:-1] * d[1:] < 0):
                        lo, hi = xs[k], xs[k + 1]
                        for _ in range(_BISECT):
                            m = 0.5 * (lo + hi)
                            with np.errstate(all="ignore"):
                                dm = float(self.terms[i].mu(np.array(m)) -
                                           self.terms[j].mu(np.array(m)))
                            if (dm < 0) == (d[k] < 0):
                                lo = m
                            else:
                                hi = m
                        extra.append(0.5 * (lo + hi))
        return sorted(set(knots) | {x for x in extra if self.lo < x < self.hi})

    def _cell(self, a, b):
        c = Cell(a, b)
        scale = math.inf
        for k, t in enumerate(self.terms):
            if self.segs[k] is not None:
                sl, i = self._line(k, a, b)
                c.lines[k] = (sl, i)
                if sl * a + i != 0 or sl * b + i != 0:
                    c.active.append(k)
                continue
            xs = np.linspace(a, b, 17)
            with np.errstate(all="ignore"):
                ys = np.asarray(t.mu(xs), float)
            h = abs(getattr(t, "height", 1.0)) or 1.0
            if np.any(np.abs(ys) > _NEGLIGIBLE * h):
                c.active.append(k)
                scale = min(scale, t.scale())
            ya, yb = ys[0], ys[-1]
            c.rising[k] = 1 if yb > ya else -1 if yb < ya else 0
        if math.isfinite(scale):
            c.panels = min(64, max(1, math.ceil((b - a) / (0.5 * scale))))
        c.panels *= self.subdivide
        return c

    # ------------------------------------------------------------ pieces
    def mu(self, cell, k, x, L, mode):
        if k in cell.lines:
            sl, i = cell.lines[k]
            return sl * x + i
        return self.terms[k].mu(x, L, mode)

    def level_point(self, cell, k, c, L, mode):
        """Where term ``k`` reaches level ``c`` inside the cell (the cell's
        start where it does not)."""
        a, b = cell.a, cell.b
        if k in cell.lines:
            sl, i = cell.lines[k]
            if sl == 0:
                return None
            x = (c - i) / sl
            return L.where(L.and_(x > a, x < b), x, a + 0.0 * c)
        t = self.terms[k]
        r = cell.rising.get(k, 0)
        if r == 0:
            return None
        with np.errstate(all="ignore"):
            ya, yb = float(t.mu(np.array(a))), float(t.mu(np.array(b)))
        inside = L.and_(c > min(ya, yb), c < max(ya, yb))
        x = t.inverse(L.where(inside, c, 0.5 * (ya + yb) + 0.0 * c), 0.5 * (a + b), r > 0, L)
        if x is None:                  # no closed form: bisect the monotone arc
            lo, hi = a + 0.0 * c, b + 0.0 * c
            for _ in range(_BISECT):
                m = 0.5 * (lo + hi)
                above = t.mu(m, L, mode) > c
                if r > 0:
                    hi, lo = L.where(above, m, hi), L.where(above, lo, m)
                else:
                    lo, hi = L.where(above, m, lo), L.where(above, hi, m)
            x = 0.5 * (lo + hi)
        x = L.minimum(L.maximum(x, a), b)
        return L.where(inside, x, a + 0.0 * c)

    def crossing(self, cell, p, q, fp, fq, L):
        """Where the pieces ``fp(x)`` and ``fq(x)`` cross inside the cell."""
        a, b = cell.a, cell.b
        ga, gb = fp(a) - fq(a), fp(b) - fq(b)
        if p in cell.lines and q in cell.lines:
            # linear in x on the cell: one root
            den = ga - gb
            x = a + (b - a) * ga / L.where(den != 0, den, 1.0)
            ok = L.and_(ga * gb < 0, den != 0)
            return L.where(ok, x, a + 0.0 * ga)
        lo, hi = a + 0.0 * ga, b + 0.0 * ga
        neg_a = ga < 0
        for _ in range(_BISECT):
            m = 0.5 * (lo + hi)
            gm = fp(m) - fq(m)
            same = (gm < 0) == neg_a
            lo, hi = L.where(same, m, lo), L.where(same, hi, m)
        return L.where(ga * gb < 0, 0.5 * (lo + hi), a + 0.0 * ga)


class Piece:
    """One activated term: term index, degree, implication, complemented set."""

    __slots__ = ("k", "d", "imp", "neg")

    def __init__(self, k, d, imp, neg=False):
        self.k, self.d, self.imp, self.neg = k, d, imp, neg


def _value(geom, cell, piece, x, L, mode):
    mu = geom.mu(cell, piece.k, x, L, mode)
    if piece.neg:
        mu = 1.0 - mu
    return TNORMS[piece.imp](mu, piece.d, L)


def _aggregate(values, agg, L):
    out = 0.0 * values[0]
    for v in values:
        out = SNORMS[agg](out, v, L)
    return out


def integrate(geom: Geometry, pieces: list, agg: str, kind: str, L=NP, mode="exact"):
    """``(value, measure)`` of the defuzzifier ``kind`` (Centroid, Bisector,
    Smallest/Mean/LargestOfMaximum) on the set aggregated by ``agg`` from
    ``pieces``; ``measure`` is the area (or the maximum), 0 where nothing
    is there to defuzzify."""
    if not pieces:
        z = 0.0
        return z, z
    like = pieces[0].d
    zero = 0.0 * like
    imps = {p.imp for p in pieces}
    smooth_norm = bool((imps | {agg}) & set(_SMOOTH_NORMS))
    # norms that jump inside a cell: each piece between two points is then
    # sampled inside (its one-sided values), not at the points themselves
    jumps = bool((imps | {agg}) & {"NilpotentMinimum", "DrasticProduct", "DrasticSum",
                                   "NilpotentMaximum"})
    linear = (geom.linear and geom.degree is not None and geom.degree <= 1
              and agg in ("Maximum", "UnboundedSum", "BoundedSum", "DrasticSum",
                          "NilpotentMaximum", "NormalizedSum")
              and imps <= {"Minimum", "AlgebraicProduct", "BoundedDifference",
                           "NilpotentMinimum", "DrasticProduct"})
    if geom.linear and geom.degree is not None and not smooth_norm:
        deg = geom.degree * (len(pieces) if agg == "AlgebraicSum" else 1)
        n_gl = max(1, min(12, (deg + 2 + 1) // 2))
    else:
        n_gl = 10
    segs = []                          # (x0, x1, f0, f1, area, moment, cell, fx)
    area = zero
    moment = zero
    for cell in geom.cells:
        act = [p for p in pieces if p.k in cell.active]
        if not act:
            segs.append((cell.a, cell.b, zero, zero, zero, zero, cell, None))
            continue
        cand = []
        for p in act:
            levels = []
            if p.imp in ("Minimum", "NilpotentMinimum"):
                levels.append(p.d)
            if p.imp in ("BoundedDifference", "NilpotentMinimum"):
                levels.append(1.0 - p.d)
            if agg == "Maximum" and p.imp == "Minimum":
                levels += [q.d for q in act if q is not p]
            for c in levels:
                lv = 1.0 - c if p.neg else c
                x = geom.level_point(cell, p.k, lv, L, mode)
                if x is not None:
                    cand.append(x)
        if agg == "Maximum":
            for i, p in enumerate(act):
                for q in act[i + 1:]:
                    if p.imp == "Minimum" and q.imp == "Minimum":
                        continue       # the level points above are all their bends
                    if p.k == q.k and p.imp == q.imp and p.neg == q.neg:
                        continue
                    fp = (lambda x, p=p: _value(geom, cell, p, x, L, mode))
                    fq = (lambda x, q=q: _value(geom, cell, q, x, L, mode))
                    cand.append(geom.crossing(cell, p.k, q.k, fp, fq, L))

        def f(x, act=act, cell=cell):
            return _aggregate([_value(geom, cell, p, x, L, mode) for p in act], agg, L)

        inner = sort_network(cand, L)
        m = cell.panels if (not linear and n_gl == 10) else 1
        if m > 1:                      # the quadrature's panels, merged with the bends
            step = (cell.b - cell.a) / m
            inner = merge_sorted(inner, [cell.a + step * j + zero for j in range(1, m)], L)
        pts = [cell.a + zero] + inner + [cell.b + zero]
        if agg in ("BoundedSum", "NilpotentMaximum", "NormalizedSum"):   # the sum reaches 1
            more = [pts[0]]
            for x0, x1 in zip(pts, pts[1:]):
                s0 = sum(_value(geom, cell, p, x0, L, mode) for p in act)
                s1 = sum(_value(geom, cell, p, x1, L, mode) for p in act)
                den = s1 - s0
                t = (1.0 - s0) / L.where(den != 0, den, 1.0)
                ok = L.and_((s0 - 1.0) * (s1 - 1.0) < 0, den != 0)
                more += [L.where(ok, x0 + t * (x1 - x0), x0), x1]
            pts = more
        for x0, x1 in zip(pts, pts[1:]):
            dx = x1 - x0
            if linear:
                if jumps:
                    g1, g2 = f(x0 + dx / 3.0), f(x0 + 2.0 * dx / 3.0)
                    f0, f1 = 2.0 * g1 - g2, 2.0 * g2 - g1
                else:
                    f0, f1 = f(x0), f(x1)
                A = 0.5 * (f0 + f1) * dx
                M = dx / 6.0 * (x0 * (2 * f0 + f1) + x1 * (f0 + 2 * f1))
                segs.append((x0, x1, f0, f1, A, M, cell, None))
            else:
                xi, wi = _GL[n_gl]
                A = zero
                M = zero
                mid, half = 0.5 * (x0 + x1), 0.5 * dx
                for s_, w in zip(xi, wi):
                    xs = mid + half * s_
                    v = f(xs)
                    A = A + w * half * v
                    M = M + w * half * xs * v
                segs.append((x0, x1, f(x0), f(x1), A, M, cell, f))
            area = area + A
            moment = moment + M
    if kind == "Centroid":
        return moment / L.where(area > 0, area, 1.0), area
    if kind == "Bisector":
        return _bisector(segs, area, L), area
    return _maximum(segs, kind, L, zero)


def _bisector(segs, area, L):
    half = 0.5 * area
    cum = 0.0 * area
    out = 0.0 * area + segs[-1][1]
    done = area != area if L.symbolic else np.zeros(np.shape(area), bool)
    for x0, x1, f0, f1, A, _M, _cell, f in segs:
        r = half - cum
        hit = L.and_(L.not_(done), L.and_(cum + A >= half, A > 0))
        dx = x1 - x0
        if f is None:                  # a line: solve the quadratic, stably
            s = (f1 - f0) / L.where(dx != 0, dx, 1.0)
            den = f0 + L.sqrt(L.maximum(f0 * f0 + 2.0 * s * r, 0.0))
            u = 2.0 * r / L.where(den != 0, den, 1.0)
            x = x0 + L.minimum(L.maximum(u, 0.0 * u), dx)
        else:                          # an arc: Newton on the partial area
            x = x0 + dx * r / L.where(A > 0, A, 1.0)
            xi, wi = _GL[10]
            m = 1
            for _ in range(12):
                F = 0.0 * area
                for j in range(m):
                    pa, pb = x0 + (x - x0) * (j / m), x0 + (x - x0) * ((j + 1) / m)
                    mid, hw = 0.5 * (pa + pb), 0.5 * (pb - pa)
                    for s_, w in zip(xi, wi):
                        F = F + w * hw * f(mid + hw * s_)
                fx = f(x)
                x = x - (F - r) / L.where(fx > 0, fx, 1.0)
                x = L.minimum(L.maximum(x, x0), x1)
        out = L.where(hit, x, out)
        done = L.or_(done, hit)
        cum = cum + A
    return out


def _maximum(segs, kind, L, zero):
    top = zero
    for s in segs:
        top = L.maximum(top, L.maximum(s[2], s[3]))
    tol = 1e-12 * top
    at = [(L.and_(s[2] >= top - tol, top > 0), L.and_(s[3] >= top - tol, top > 0)) for s in segs]
    if kind == "SmallestOfMaximum":
        out = zero + segs[-1][1]
        for s, (a0, a1) in reversed(list(zip(segs, at))):
            out = L.where(a1, s[1] + zero, out)
            out = L.where(a0, s[0] + zero, out)
        return out, top
    if kind == "LargestOfMaximum":
        out = zero + segs[0][0]
        for s, (a0, a1) in zip(segs, at):
            out = L.where(a0, s[0] + zero, out)
            out = L.where(a1, s[1] + zero, out)
        return out, top
    # the mean of the set at the maximum: its plateaus by length, else its points
    length = zero
    first_moment = zero
    count = zero
    total = zero
    for i, (s, (a0, a1)) in enumerate(zip(segs, at)):
        dx = s[1] - s[0]
        plateau = L.num(L.and_(a0, a1))
        length = length + plateau * dx
        first_moment = first_moment + plateau * dx * 0.5 * (s[0] + s[1])
        w0 = 0.5 + (0.5 if i == 0 else 0.0)
        w1 = 0.5 + (0.5 if i == len(segs) - 1 else 0.0)
        pos = L.num(dx > 0)
        count = count + pos * (w0 * L.num(a0) + w1 * L.num(a1))
        total = total + pos * (w0 * L.num(a0) * s[0] + w1 * L.num(a1) * s[1])
    by_points = total / L.where(count > 0, count, 1.0)
    return L.where(length > 0, first_moment / L.where(length > 0, length, 1.0), by_points), top
