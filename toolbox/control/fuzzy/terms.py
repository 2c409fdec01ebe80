"""Linguistic terms: every membership function of MATLAB and of fuzzylite.

Each term is a frozen dataclass whose parameters are in fuzzylite's order
(the FLL form ``term: NAME Kind p1 p2 ... [height]``), with the MATLAB name
and parameter order it maps to where MATLAB has one (:data:`MATLAB`). The
formula is written once against an arithmetic namespace (``ops.NP`` for
numpy, ``ops.CA`` for CasADi) and follows fuzzylite's definition, branch for
branch, so that ``mode="fuzzylite"`` gives fuzzylite's values; where MATLAB
defines a function differently (``dsigmf`` has no absolute value) the
``mode`` argument says which.

What the exact integrator needs is declared beside the formula:

- :meth:`Term.segments`: a piecewise-linear term as line segments covering
  the real line (None for the others);
- :meth:`Term.breaks`: the points where a smooth term is not analytic or
  has an extremum (so it is monotone and smooth between them);
- :meth:`Term.scale`: a length over which it changes (cells are subdivided
  to it for Gauss-Legendre quadrature);
- :meth:`Term.tsukamoto`: the point where a monotone term reaches a level
  (Tsukamoto's inference), exactly; ``tsukamoto_fl`` is fuzzylite's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from toolbox.control.fuzzy.ops import NP

__all__ = ["Term", "TERMS", "MATLAB", "make_term", "Triangle", "Trapezoid", "Rectangle",
           "Discrete", "Gaussian", "GaussianProduct", "Bell", "PiShape", "SShape", "ZShape",
           "Sigmoid", "SigmoidDifference", "SigmoidProduct", "Ramp", "Cosine", "Concave",
           "Spike", "Binary", "Constant", "Linear", "Function", "ABS_TOLERANCE"]

#: fuzzylite's tolerance for equality (``fl.lib.abs_tolerance``)
ABS_TOLERANCE = 1e-5
INF = math.inf


def _eq(a, b, L):
    """fuzzylite's ``Op.eq``: equal within its tolerance."""
    return L.or_(a == b, L.abs(a - b) < ABS_TOLERANCE)


class Term:
    """Base of the membership functions (see the module)."""

    kind: ClassVar[str] = ""
    #: the term's membership does not depend on x but on the inputs (Linear, Function)
    dynamic: ClassVar[bool] = False
    #: the degree of its polynomial pieces (1: piecewise linear), None if not polynomial
    degree: ClassVar[int | None] = None
    monotone: ClassVar[bool] = False

    def mu(self, x, L=NP, mode: str = "exact", env=None):
        raise NotImplementedError

    def params(self) -> tuple:
        """The parameters in fuzzylite's order (with the height last if not 1)."""
        vals = tuple(getattr(self, f.name) for f in fields(self)
                     if f.name not in ("name", "height"))
        h = getattr(self, "height", 1.0)
        return vals + ((h,) if h != 1.0 else ())

    def segments(self):
        return None

    def breaks(self) -> list:
        return []

    def scale(self) -> float:
        return INF

    def inverse(self, c, mid: float, rising: bool, L=NP):
        """Where the term reaches level ``c`` on the monotone arc around
        ``mid`` (rising or falling there), in closed form; None where there
        is none (the integrator then bisects)."""
        return None

    def tsukamoto(self, w, L=NP):
        raise ValueError(f"term '{self.name}' ({self.kind}) is not monotone: Tsukamoto's "
                         "inference needs Ramp, Sigmoid, SShape, ZShape, Concave or a "
                         "monotone Discrete")

    def tsukamoto_fl(self, w, L=NP):
        """fuzzylite 7's Tsukamoto value: its membership at the degree, except
        where it overrides it (Ramp, Concave)."""
        return self.mu(w, L, "fuzzylite")

    def with_name(self, name: str) -> Term:
        from dataclasses import replace

        return replace(self, name=name)


def _check(cond, term, what):
    if not cond:
        from toolbox.control.fuzzy.module import FuzzyError

        raise FuzzyError(f"term '{term.name}' ({term.kind} {' '.join(repr(p) for p in term.params())}): "
                         f"{what}")


def _finite(term, *vals):
    _check(all(isinstance(v, (int, float)) and not math.isnan(v) for v in vals), term,
           "parameters must be numbers")


@dataclass(frozen=True)
class Triangle(Term):
    name: str
    left: float
    top: float
    right: float
    height: float = 1.0
    kind: ClassVar[str] = "Triangle"
    degree: ClassVar[int] = 1

    def __post_init__(self):
        _finite(self, self.left, self.top, self.right, self.height)
        _check(self.left <= self.top <= self.right, self, "needs left <= top <= right")

    def mu(self, x, L=NP, mode="exact", env=None):
        a, b, c, h = self.left, self.top, self.right, self.height
        up = h if a == -INF else h * (x - a) / (b - a) if b != a else h
        down = h if c == INF else h * (c - x) / (c - b) if c != b else h
        return L.where(L.or_(x < a, x > c), 0.0 * x,
                       L.where(x < b, up, L.where(x == b, h + 0.0 * x, down)))

    def segments(self):
        a, b, c, h = self.left, self.top, self.right, self.height
        return _pl([(-INF, 0.0), (a, 0.0 if a > -INF else h), (b, h),
                    (c, 0.0 if c < INF else h), (INF, 0.0)], jumps_ok=True)


@dataclass(frozen=True)
class Trapezoid(Term):
    name: str
    bottom_left: float
    top_left: float
    top_right: float
    bottom_right: float
    height: float = 1.0
    kind: ClassVar[str] = "Trapezoid"
    degree: ClassVar[int] = 1

    def __post_init__(self):
        _finite(self, self.bottom_left, self.top_left, self.top_right, self.bottom_right,
                self.height)
        _check(self.bottom_left <= self.top_left <= self.top_right <= self.bottom_right,
               self, "needs its four vertices in increasing order")

    def mu(self, x, L=NP, mode="exact", env=None):
        a, b, c, d, h = (self.bottom_left, self.top_left, self.top_right, self.bottom_right,
                         self.height)
        up = h if a == -INF else h * (x - a) / (b - a) if b != a else h
        down = h if d == INF else h * (d - x) / (d - c) if d != c else h
        return L.where(L.or_(x < a, x > d), 0.0 * x,
                       L.where(x < b, up, L.where(x <= c, h + 0.0 * x,
                                                  L.where(x > c, down, 0.0 * x))))

    def segments(self):
        a, b, c, d, h = (self.bottom_left, self.top_left, self.top_right, self.bottom_right,
                         self.height)
        return _pl([(-INF, 0.0), (a, 0.0 if a > -INF else h), (b, h), (c, h),
                    (d, 0.0 if d < INF else h), (INF, 0.0)], jumps_ok=True)


@dataclass(frozen=True)
class Rectangle(Term):
    name: str
    start: float
    end: float
    height: float = 1.0
    kind: ClassVar[str] = "Rectangle"
    degree: ClassVar[int] = 1

    def __post_init__(self):
        _finite(self, self.start, self.end, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        return L.where(L.and_(self.start <= x, x <= self.end), self.height + 0.0 * x, 0.0 * x)

    def segments(self):
        s, e, h = self.start, self.end, self.height
        if not s < e:
            return [(-INF, INF, 0.0, 0.0)]
        return [(-INF, s, 0.0, 0.0), (s, e, h, h), (e, INF, 0.0, 0.0)]


@dataclass(frozen=True)
class Discrete(Term):
    name: str
    xy: tuple = ()
    height: float = 1.0
    kind: ClassVar[str] = "Discrete"
    degree: ClassVar[int] = 1

    def __post_init__(self):
        _check(len(self.xy) >= 1, self, "needs at least one (x, y) pair")
        xs = [p[0] for p in self.xy]
        _finite(self, *xs, *[p[1] for p in self.xy], self.height)
        _check(all(b >= a for a, b in zip(xs, xs[1:])), self, "its x values must be sorted")

    @property
    def monotone(self):
        ys = [p[1] for p in self.xy]
        d = np.diff(ys)
        return len(ys) > 1 and (bool(np.all(d >= 0)) or bool(np.all(d <= 0))) and ys[0] != ys[-1]

    def params(self):
        flat = tuple(v for p in self.xy for v in p)
        return flat + ((self.height,) if self.height != 1.0 else ())

    def mu(self, x, L=NP, mode="exact", env=None):
        xs = [p[0] for p in self.xy]
        ys = [p[1] for p in self.xy]
        h = self.height
        out = h * ys[-1] + 0.0 * x
        # from the right: each interval (x_{i-1}, x_i] overrides what lies to its right
        for i in range(len(xs) - 1, 0, -1):
            x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
            if x1 > x0:
                inner = h * ((y1 - y0) / (x1 - x0) * (x - x0) + y0)
            else:
                inner = h * y1 + 0.0 * x
            if mode == "fuzzylite":     # fuzzylite takes the upper vertex within its tolerance
                inner = L.where(_eq(x, x1, L), h * y1 + 0.0 * x, inner)
            out = L.where(x <= x1, inner, out)
        out = L.where(x <= xs[0], h * ys[0] + 0.0 * x, out)
        return L.where(x >= xs[-1], h * ys[-1] + 0.0 * x, out)

    def segments(self):
        h = self.height
        pts = [(-INF, h * self.xy[0][1])] + [(x, h * y) for x, y in self.xy] + \
            [(INF, h * self.xy[-1][1])]
        return _pl(pts, jumps_ok=True)

    def tsukamoto(self, w, L=NP):
        if not self.monotone:
            super().tsukamoto(w, L)
        xs = [p[0] for p in self.xy]
        ys = [self.height * p[1] for p in self.xy]
        if ys[0] > ys[-1]:
            xs, ys = xs[::-1], ys[::-1]
        out = xs[-1] + 0.0 * w
        for i in range(len(xs) - 1, 0, -1):
            if ys[i] > ys[i - 1]:
                inner = xs[i - 1] + (w - ys[i - 1]) * (xs[i] - xs[i - 1]) / (ys[i] - ys[i - 1])
                out = L.where(w <= ys[i], inner, out)
        return L.where(w <= ys[0], xs[0] + 0.0 * w, out)

    def tsukamoto_fl(self, w, L=NP):
        raise ValueError("fuzzylite 7 has no Tsukamoto value for a Discrete term")


@dataclass(frozen=True)
class Gaussian(Term):
    name: str
    mean: float
    standard_deviation: float
    height: float = 1.0
    kind: ClassVar[str] = "Gaussian"

    def __post_init__(self):
        _finite(self, self.mean, self.standard_deviation, self.height)
        _check(self.standard_deviation != 0, self, "needs a non-zero standard deviation")

    def mu(self, x, L=NP, mode="exact", env=None):
        m, s = self.mean, self.standard_deviation
        return self.height * L.exp((-(x - m) * (x - m)) / (2.0 * s * s))

    def breaks(self):
        return [self.mean]

    def scale(self):
        return abs(self.standard_deviation)

    def inverse(self, c, mid, rising, L=NP):
        r = abs(self.standard_deviation) * L.sqrt(L.maximum(-2.0 * L.log(c / self.height), 0.0))
        return self.mean - r if rising else self.mean + r


@dataclass(frozen=True)
class GaussianProduct(Term):
    name: str
    mean_a: float
    standard_deviation_a: float
    mean_b: float
    standard_deviation_b: float
    height: float = 1.0
    kind: ClassVar[str] = "GaussianProduct"

    def __post_init__(self):
        _finite(self, self.mean_a, self.standard_deviation_a, self.mean_b,
                self.standard_deviation_b, self.height)
        _check(self.standard_deviation_a != 0 and self.standard_deviation_b != 0, self,
               "needs non-zero standard deviations")

    def mu(self, x, L=NP, mode="exact", env=None):
        ma, sa, mb, sb = (self.mean_a, self.standard_deviation_a, self.mean_b,
                          self.standard_deviation_b)
        a = L.where(x < ma, L.exp((-(x - ma) * (x - ma)) / (2.0 * sa * sa)), 1.0 + 0.0 * x)
        b = L.where(x > mb, L.exp((-(x - mb) * (x - mb)) / (2.0 * sb * sb)), 1.0 + 0.0 * x)
        return self.height * a * b

    def breaks(self):
        ma, sa, mb, sb = (self.mean_a, self.standard_deviation_a, self.mean_b,
                          self.standard_deviation_b)
        out = [ma, mb]
        if mb < ma:                    # the two tails overlap: the product peaks between
            out.append((ma * sb * sb + mb * sa * sa) / (sa * sa + sb * sb))
        return out

    def scale(self):
        return min(abs(self.standard_deviation_a), abs(self.standard_deviation_b))

    def inverse(self, c, mid, rising, L=NP):
        ma, sa, mb, sb = (self.mean_a, self.standard_deviation_a, self.mean_b,
                          self.standard_deviation_b)
        lv = L.sqrt(L.maximum(-2.0 * L.log(c / self.height), 0.0))
        if mid < ma and mid <= mb:         # the left tail alone
            return ma - abs(sa) * lv
        if mid > mb and mid >= ma:         # the right tail alone
            return mb + abs(sb) * lv
        return None


@dataclass(frozen=True)
class Bell(Term):
    name: str
    center: float
    width: float
    slope: float
    height: float = 1.0
    kind: ClassVar[str] = "Bell"

    def __post_init__(self):
        _finite(self, self.center, self.width, self.slope, self.height)
        _check(self.width != 0, self, "needs a non-zero width")

    def mu(self, x, L=NP, mode="exact", env=None):
        c, w, s = self.center, self.width, self.slope
        return self.height * (1.0 / (1.0 + L.pow(L.abs((x - c) / w), 2.0 * s)))

    def breaks(self):
        return [self.center]

    def scale(self):
        return abs(self.width) / max(1.0, abs(self.slope))

    def inverse(self, c, mid, rising, L=NP):
        if self.slope == 0:
            return None
        r = abs(self.width) * L.pow(L.maximum(self.height / c - 1.0, 0.0), 0.5 / self.slope)
        return self.center - r if mid < self.center else self.center + r


def _sshape(x, s, e, L):
    return L.where(x <= s, 0.0 * x,
                   L.where(x <= 0.5 * (s + e), 2.0 * ((x - s) / (e - s)) ** 2,
                           L.where(x < e, 1.0 - 2.0 * ((x - e) / (e - s)) ** 2, 1.0 + 0.0 * x)))


def _zshape(x, s, e, L):
    return L.where(x <= s, 1.0 + 0.0 * x,
                   L.where(x <= 0.5 * (s + e), 1.0 - 2.0 * ((x - s) / (e - s)) ** 2,
                           L.where(x < e, 2.0 * ((x - e) / (e - s)) ** 2, 0.0 * x)))


@dataclass(frozen=True)
class PiShape(Term):
    name: str
    bottom_left: float
    top_left: float
    top_right: float
    bottom_right: float
    height: float = 1.0
    kind: ClassVar[str] = "PiShape"
    degree: ClassVar[int] = 4

    def __post_init__(self):
        _finite(self, self.bottom_left, self.top_left, self.top_right, self.bottom_right,
                self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        bl, tl, tr, br = self.bottom_left, self.top_left, self.top_right, self.bottom_right
        s = L.where(x <= bl, 0.0 * x,
                    L.where(x <= 0.5 * (bl + tl), 2.0 * ((x - bl) / (tl - bl)) ** 2,
                            L.where(x < tl, 1.0 - 2.0 * ((x - tl) / (tl - bl)) ** 2,
                                    1.0 + 0.0 * x)))
        z = L.where(x <= tr, 1.0 + 0.0 * x,
                    L.where(x <= 0.5 * (tr + br), 1.0 - 2.0 * ((x - tr) / (br - tr)) ** 2,
                            L.where(x < br, 2.0 * ((x - br) / (br - tr)) ** 2, 0.0 * x)))
        return self.height * s * z

    def breaks(self):
        bl, tl, tr, br = self.bottom_left, self.top_left, self.top_right, self.bottom_right
        return [bl, 0.5 * (bl + tl), tl, tr, 0.5 * (tr + br), br]

    def inverse(self, c, mid, rising, L=NP):
        bl, tl, tr, br = self.bottom_left, self.top_left, self.top_right, self.bottom_right
        if bl < mid < tl and mid <= tr and tl > bl:
            return SShape("", bl, tl, self.height).tsukamoto(c, L)
        if tr < mid < br and mid >= tl and br > tr:
            return ZShape("", tr, br, self.height).tsukamoto(c, L)
        return None


@dataclass(frozen=True)
class SShape(Term):
    name: str
    start: float
    end: float
    height: float = 1.0
    kind: ClassVar[str] = "SShape"
    degree: ClassVar[int] = 2
    monotone: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, self.start, self.end, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        return self.height * _sshape(x, self.start, self.end, L)

    def breaks(self):
        return [self.start, 0.5 * (self.start + self.end), self.end]

    def tsukamoto(self, w, L=NP):
        s, e, h = self.start, self.end, self.height
        r = w / h
        lo = s + (e - s) * L.sqrt(L.maximum(r, 0.0) / 2.0)
        hi = e - (e - s) * L.sqrt(L.maximum(1.0 - r, 0.0) / 2.0)
        return L.where(r <= 0.5, lo, hi)

    def inverse(self, c, mid, rising, L=NP):
        return self.tsukamoto(c, L) if self.end > self.start else None


@dataclass(frozen=True)
class ZShape(Term):
    name: str
    start: float
    end: float
    height: float = 1.0
    kind: ClassVar[str] = "ZShape"
    degree: ClassVar[int] = 2
    monotone: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, self.start, self.end, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        return self.height * _zshape(x, self.start, self.end, L)

    def breaks(self):
        return [self.start, 0.5 * (self.start + self.end), self.end]

    def tsukamoto(self, w, L=NP):
        s, e, h = self.start, self.end, self.height
        r = w / h
        lo = s + (e - s) * L.sqrt(L.maximum(1.0 - r, 0.0) / 2.0)
        hi = e - (e - s) * L.sqrt(L.maximum(r, 0.0) / 2.0)
        return L.where(r >= 0.5, lo, hi)

    def inverse(self, c, mid, rising, L=NP):
        return self.tsukamoto(c, L) if self.end > self.start else None


@dataclass(frozen=True)
class Sigmoid(Term):
    name: str
    inflection: float
    slope: float
    height: float = 1.0
    kind: ClassVar[str] = "Sigmoid"
    monotone: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, self.inflection, self.slope, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        return self.height * 1.0 / (1.0 + L.exp(-self.slope * (x - self.inflection)))

    def scale(self):
        return 1.0 / abs(self.slope) if self.slope else INF

    def tsukamoto(self, w, L=NP):
        return self.inflection - L.log(self.height / w - 1.0) / self.slope

    def inverse(self, c, mid, rising, L=NP):
        return self.tsukamoto(c, L) if self.slope else None


@dataclass(frozen=True)
class SigmoidDifference(Term):
    name: str
    left: float
    rising: float
    falling: float
    right: float
    height: float = 1.0
    kind: ClassVar[str] = "SigmoidDifference"

    def __post_init__(self):
        _finite(self, self.left, self.rising, self.falling, self.right, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        a = 1.0 / (1.0 + L.exp(-self.rising * (x - self.left)))
        b = 1.0 / (1.0 + L.exp(-self.falling * (x - self.right)))
        return self.height * (a - b if mode == "matlab" else L.abs(a - b))   # MATLAB's dsigmf

    def breaks(self):
        return _numeric_breaks(self, (self.left, self.right))

    def scale(self):
        s = max(abs(self.rising), abs(self.falling))
        return 1.0 / s if s else INF


@dataclass(frozen=True)
class SigmoidProduct(Term):
    name: str
    left: float
    rising: float
    falling: float
    right: float
    height: float = 1.0
    kind: ClassVar[str] = "SigmoidProduct"

    def __post_init__(self):
        _finite(self, self.left, self.rising, self.falling, self.right, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        a = 1.0 + L.exp(-self.rising * (x - self.left))
        b = 1.0 + L.exp(-self.falling * (x - self.right))
        return self.height * 1.0 / (a * b)

    def breaks(self):
        return _numeric_breaks(self, (self.left, self.right))

    def scale(self):
        s = max(abs(self.rising), abs(self.falling))
        return 1.0 / s if s else INF


@dataclass(frozen=True)
class Ramp(Term):
    name: str
    start: float
    end: float
    height: float = 1.0
    kind: ClassVar[str] = "Ramp"
    degree: ClassVar[int] = 1
    monotone: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, self.start, self.end, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        s, e, h = self.start, self.end, self.height
        if s == e:
            return 0.0 * x
        if s < e:
            return L.where(x <= s, 0.0 * x, L.where(x >= e, h + 0.0 * x, h * (x - s) / (e - s)))
        return L.where(x >= s, 0.0 * x, L.where(x <= e, h + 0.0 * x, h * (s - x) / (s - e)))

    def segments(self):
        s, e, h = self.start, self.end, self.height
        if s == e:
            return [(-INF, INF, 0.0, 0.0)]
        if s < e:
            return [(-INF, s, 0.0, 0.0), (s, e, 0.0, h), (e, INF, h, h)]
        return [(-INF, e, h, h), (e, s, h, 0.0), (s, INF, 0.0, 0.0)]

    def tsukamoto(self, w, L=NP):
        return (self.end - self.start) / (self.height - 0.0) * (w - 0.0) + self.start

    def tsukamoto_fl(self, w, L=NP):
        return self.tsukamoto(w, L)


@dataclass(frozen=True)
class Cosine(Term):
    name: str
    center: float
    width: float
    height: float = 1.0
    kind: ClassVar[str] = "Cosine"

    def __post_init__(self):
        _finite(self, self.center, self.width, self.height)
        _check(self.width != 0, self, "needs a non-zero width")

    def mu(self, x, L=NP, mode="exact", env=None):
        c, w = self.center, self.width
        return L.where(L.or_(x < c - 0.5 * w, x > c + 0.5 * w), 0.0 * x,
                       self.height * 0.5 * (1.0 + L.cos(2.0 / w * math.pi * (x - c))))

    def breaks(self):
        return [self.center - 0.5 * self.width, self.center, self.center + 0.5 * self.width]

    def scale(self):
        return abs(self.width) / 4

    def inverse(self, c, mid, rising, L=NP):
        th = L.acos(L.minimum(L.maximum(2.0 * c / self.height - 1.0, -1.0), 1.0))
        r = th * abs(self.width) / (2.0 * math.pi)
        return self.center - r if mid < self.center else self.center + r


@dataclass(frozen=True)
class Concave(Term):
    name: str
    inflection: float
    end: float
    height: float = 1.0
    kind: ClassVar[str] = "Concave"
    monotone: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, self.inflection, self.end, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        i, e, h = self.inflection, self.end, self.height
        if i <= e:
            return L.where(x < e, h * (e - i) / (2.0 * e - i - x), h + 0.0 * x)
        return L.where(x > e, h * (i - e) / (i - 2.0 * e + x), h + 0.0 * x)

    def breaks(self):
        return [self.end]

    def scale(self):
        return max(abs(self.end - self.inflection), 1e-12)

    def tsukamoto(self, w, L=NP):
        i, e, h = self.inflection, self.end, self.height
        return (i - e) * h / w + 2 * e - i

    def inverse(self, c, mid, rising, L=NP):
        return self.tsukamoto(c, L)

    def tsukamoto_fl(self, w, L=NP):
        i, e = self.inflection, self.end
        return (i - e) / self.mu(w, L, "fuzzylite") + 2 * e - i


@dataclass(frozen=True)
class Spike(Term):
    name: str
    center: float
    width: float
    height: float = 1.0
    kind: ClassVar[str] = "Spike"

    def __post_init__(self):
        _finite(self, self.center, self.width, self.height)
        _check(self.width != 0, self, "needs a non-zero width")

    def mu(self, x, L=NP, mode="exact", env=None):
        return self.height * L.exp(-L.abs(10.0 / self.width * (x - self.center)))

    def breaks(self):
        return [self.center]

    def scale(self):
        return abs(self.width) / 10

    def inverse(self, c, mid, rising, L=NP):
        r = -L.log(c / self.height) * abs(self.width) / 10.0
        return self.center - r if mid < self.center else self.center + r


@dataclass(frozen=True)
class Binary(Term):
    name: str
    start: float
    direction: float
    height: float = 1.0
    kind: ClassVar[str] = "Binary"
    degree: ClassVar[int] = 1

    def __post_init__(self):
        _finite(self, self.start, self.direction, self.height)

    def mu(self, x, L=NP, mode="exact", env=None):
        s, d, h = self.start, self.direction, self.height
        if d > s:
            return L.where(x >= s, h + 0.0 * x, 0.0 * x)
        if d < s:
            return L.where(x <= s, h + 0.0 * x, 0.0 * x)
        return 0.0 * x

    def segments(self):
        s, d, h = self.start, self.direction, self.height
        if d > s:
            return [(-INF, s, 0.0, 0.0), (s, INF, h, h)]
        if d < s:
            return [(-INF, s, h, h), (s, INF, 0.0, 0.0)]
        return [(-INF, INF, 0.0, 0.0)]


@dataclass(frozen=True)
class Constant(Term):
    name: str
    value: float
    kind: ClassVar[str] = "Constant"
    degree: ClassVar[int] = 0

    def __post_init__(self):
        _finite(self, self.value)

    def params(self):
        return (self.value,)

    def mu(self, x, L=NP, mode="exact", env=None):
        return self.value + 0.0 * x

    def segments(self):
        return [(-INF, INF, self.value, self.value)]


@dataclass(frozen=True)
class Linear(Term):
    """``sum_i c_i v_i + k`` over the input variables' values, in their order
    (fuzzylite's Linear; MATLAB's ``linear``). Fewer coefficients than
    inputs: the rest count as 0; one more: the constant."""

    name: str
    coefficients: tuple = ()
    kind: ClassVar[str] = "Linear"
    dynamic: ClassVar[bool] = True

    def __post_init__(self):
        _finite(self, *self.coefficients)

    def params(self):
        return tuple(self.coefficients)

    def mu(self, x, L=NP, mode="exact", env=None):
        inputs = env["__inputs__"]
        c = self.coefficients
        out = 0.0 * x
        for i, v in enumerate(inputs):
            if i < len(c):
                out = out + c[i] * v
        if len(c) > len(inputs):
            out = out + c[len(inputs)]
        return out


@dataclass(frozen=True)
class Function(Term):
    """A formula of ``x`` and of the variables' values, parsed by the safe
    expression parser (:mod:`toolbox.control.fuzzy.expr`), never ``eval``."""

    name: str
    formula: str
    tree: object = field(default=None, compare=False, repr=False)
    kind: ClassVar[str] = "Function"
    dynamic: ClassVar[bool] = True

    def __post_init__(self):
        from toolbox.control.fuzzy.expr import parse

        if self.tree is None:
            object.__setattr__(self, "tree", parse(self.formula, where=f"term '{self.name}'"))

    def params(self):
        return (self.formula,)

    def mu(self, x, L=NP, mode="exact", env=None):
        from toolbox.control.fuzzy.expr import evaluate

        values = {k: v for k, v in (env or {}).items() if k != "__inputs__"}
        values["x"] = x
        return evaluate(self.tree, values, L) + 0.0 * x

    def variables(self) -> set:
        from toolbox.control.fuzzy.expr import names

        return names(self.tree) - {"x"}


def _pl(points, jumps_ok=False):
    """Segments through ``points`` (x increasing, a repeated x for a jump)."""
    segs = []
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        if x1 > x0:
            if x0 == -INF or x1 == INF:
                y = y1 if x0 == -INF else y0
                segs.append((x0, x1, y, y))
            else:
                segs.append((x0, x1, y0, y1))
    return segs


def _numeric_breaks(term, around) -> list:
    """Extrema and kinks of a smooth term with no closed form for them, found
    on a fine grid and refined by bisection of the slope's sign."""
    with np.errstate(all="ignore"):
        return _numeric_breaks_(term, around)


def _numeric_breaks_(term, around) -> list:
    lo, hi = min(around), max(around)
    span = max(hi - lo, 1.0 / max(term.scale(), 1e-12) if term.scale() < INF else 1.0)
    xs = np.linspace(lo - 4 * span, hi + 4 * span, 8001)
    with np.errstate(all="ignore"):
        y = term.mu(xs)
    d = np.diff(y)
    out = []
    for k in range(1, len(d)):
        if d[k - 1] * d[k] < 0 or (d[k - 1] != 0 and d[k] == 0):
            a, b = xs[k - 1], xs[k + 1]
            for _ in range(80):        # golden section on the extremum
                m1, m2 = a + 0.382 * (b - a), a + 0.618 * (b - a)
                f1, f2 = term.mu(np.array(m1)), term.mu(np.array(m2))
                if (f1 < f2) == (d[k - 1] > 0):
                    a = m1
                else:
                    b = m2
            out.append(float(0.5 * (a + b)))
    return out


#: the term classes by fuzzylite name
TERMS = {c.kind: c for c in (Triangle, Trapezoid, Rectangle, Discrete, Gaussian, GaussianProduct,
                             Bell, PiShape, SShape, ZShape, Sigmoid, SigmoidDifference,
                             SigmoidProduct, Ramp, Cosine, Concave, Spike, Binary, Constant,
                             Linear, Function)}

#: MATLAB's membership functions: name -> (fuzzylite kind, MATLAB parameter
#: index of each fuzzylite parameter); fuzzylite's own FIS names for the
#: others follow their FLL order
MATLAB = {
    "trimf": ("Triangle", (0, 1, 2)), "trapmf": ("Trapezoid", (0, 1, 2, 3)),
    "gaussmf": ("Gaussian", (1, 0)), "gauss2mf": ("GaussianProduct", (1, 0, 3, 2)),
    "gbellmf": ("Bell", (2, 0, 1)), "sigmf": ("Sigmoid", (1, 0)),
    "dsigmf": ("SigmoidDifference", (1, 0, 2, 3)), "psigmf": ("SigmoidProduct", (1, 0, 2, 3)),
    "smf": ("SShape", (0, 1)), "zmf": ("ZShape", (0, 1)), "pimf": ("PiShape", (0, 1, 2, 3)),
    "linsmf": ("Ramp", (0, 1)), "linzmf": ("Ramp", (1, 0)),
    "constant": ("Constant", None), "linear": ("Linear", None),
    # fuzzylite's FIS names for its own terms (parameters in FLL order)
    "rampmf": ("Ramp", (0, 1)), "rectmf": ("Rectangle", (0, 1)),
    "cosinemf": ("Cosine", (0, 1)), "concavemf": ("Concave", (0, 1)),
    "spikemf": ("Spike", (0, 1)), "binarymf": ("Binary", (0, 1)),
    "discretemf": ("Discrete", None), "function": ("Function", None),
}


def make_term(kind: str, name: str, values) -> Term:
    """A term from its fuzzylite kind and parameters (numbers, or the formula
    for a Function): ``values`` in FLL order, the height last when given."""
    from toolbox.control.fuzzy.module import FuzzyError

    if kind not in TERMS:
        raise FuzzyError(f"term '{name}': unknown kind '{kind}'; the kinds are "
                         + ", ".join(TERMS))
    cls = TERMS[kind]
    if cls is Function:
        return Function(name, values if isinstance(values, str) else " ".join(map(str, values)))
    vals = [float(v) for v in values]
    if cls is Discrete:
        h = 1.0
        if len(vals) % 2:
            h = vals.pop()
        if not vals:
            raise FuzzyError(f"term '{name}': Discrete needs (x, y) pairs")
        return Discrete(name, tuple(zip(vals[0::2], vals[1::2])), h)
    if cls is Linear:
        return Linear(name, tuple(vals))
    if cls is Constant:
        if len(vals) != 1:
            raise FuzzyError(f"term '{name}': Constant takes one value, not {len(vals)}")
        return Constant(name, vals[0])
    n = len([f for f in fields(cls) if f.name not in ("name", "height")])
    if len(vals) not in (n, n + 1):
        raise FuzzyError(f"term '{name}': {kind} takes {n} parameters (and an optional "
                         f"height), not {len(vals)}")
    return cls(name, *vals)
