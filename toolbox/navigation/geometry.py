"""Obstacle shapes: spheres, vertical cylinders, capsules, and boxes covered
by one of them.

Every shape is convex and offers

- ``segment_hit(a, b)``: the parameters ``(t_in, t_out)`` in [0, 1] of the
  part of the segment ``a + t (b - a)`` inside the shape (a cylinder's caps
  included), or None;
- ``distance(p)``: the signed distance from ``p`` to the surface (negative
  inside), in m;
- ``inflated(m)``: the same shape grown by ``m`` (m);
- ``segment_distance(a, b)``: the smallest signed distance over a segment
  (the signed distance of a convex set is convex along a line, so a golden
  section search finds it; closed forms for spheres and capsules).

Formulas follow the ERRATA of the dissertation: for a sphere of centre C,
``a = |d|^2``, ``b = 2 (P_i - C) . d``, ``c = |P_i - C|^2 - r^2`` with
discriminant ``b^2 - 4 a c``; a cylinder uses the same form in x and y and
also checks its caps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from toolbox.errors import ToolboxError

__all__ = ["GeometryError", "Sphere", "Cylinder", "Capsule", "Box", "point_segment_distance",
           "segment_segment_distance", "shortest_length_around_sphere"]


class GeometryError(ToolboxError, ValueError):
    """A shape that cannot exist (a non-positive radius, a NaN coordinate...)."""


def _vec(p, what: str) -> np.ndarray:
    a = np.asarray(p, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise GeometryError(f"{what} must be three finite coordinates in m, got {p!r}")
    return a


def _positive(x, what: str) -> float:
    x = float(x)
    if not (math.isfinite(x) and x > 0):
        raise GeometryError(f"{what} must be a positive number of metres, got {x!r}")
    return x


def point_segment_distance(p, a, b) -> float:
    d = b - a
    dd = float(d @ d)
    t = 0.0 if dd == 0 else min(1.0, max(0.0, float((p - a) @ d) / dd))
    return float(np.linalg.norm(p - (a + t * d)))


def segment_segment_distance(p0, p1, q0, q1) -> float:
    """Smallest distance between segments p0p1 and q0q1."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a <= 1e-18 and e <= 1e-18:
        return float(np.linalg.norm(r))
    if a <= 1e-18:
        s, t = 0.0, min(1.0, max(0.0, f / e))
    else:
        c = float(d1 @ r)
        if e <= 1e-18:
            t, s = 0.0, min(1.0, max(0.0, -c / a))
        else:
            b = float(d1 @ d2)
            den = a * e - b * b
            s = min(1.0, max(0.0, (b * f - c * e) / den)) if den > 1e-18 else 0.0
            t = (b * s + f) / e
            if t < 0:
                t, s = 0.0, min(1.0, max(0.0, -c / a))
            elif t > 1:
                t, s = 1.0, min(1.0, max(0.0, (b - c) / a))
    return float(np.linalg.norm((p0 + s * d1) - (q0 + t * d2)))


def shortest_length_around_sphere(P, G, C, R: float) -> float:
    """Length (m) of the shortest path from ``P`` to ``G`` outside the sphere
    of centre ``C`` and radius ``R``: the straight line if it misses the
    sphere, else tangent segment, great-circle arc, tangent segment (in the
    plane of P, G and C)."""
    P, G, C = (np.asarray(v, float) for v in (P, G, C))
    a, b = P - C, G - C
    dP, dG = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    th = math.acos(float(np.clip(a @ b / (dP * dG), -1.0, 1.0)))
    arc = th - math.acos(R / dP) - math.acos(R / dG)
    if arc <= 0:
        return float(np.linalg.norm(G - P))
    return math.sqrt(dP * dP - R * R) + math.sqrt(dG * dG - R * R) + R * arc


def _quadratic_interval(a, b, c):
    """The t-interval where a t^2 + b t + c <= 0 (a > 0), or None."""
    disc = b * b - 4 * a * c
    if a <= 0 or disc <= 0:
        return None
    s = math.sqrt(disc)
    return (-b - s) / (2 * a), (-b + s) / (2 * a)


def _clip01(lo, hi):
    lo, hi = max(lo, 0.0), min(hi, 1.0)
    return (lo, hi) if hi > lo else None


def _dots(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Row-wise dot products of two (n, 3) arrays."""
    return X[:, 0] * Y[:, 0] + X[:, 1] * Y[:, 1] + X[:, 2] * Y[:, 2]


def spheres_hit(A: np.ndarray, B: np.ndarray, C, R) -> tuple[np.ndarray, np.ndarray]:
    """The part of each segment ``A[i]``-``B[i]`` inside the sphere of centre
    ``C[i]`` and radius ``R[i]`` (or one sphere for all): ``(lo, hi)`` of the
    segment's parameter, NaN where it stays outside (Sphere.segment_hit's
    arithmetic, pair by pair)."""
    d, m = B - A, A - C
    a, b, c = _dots(d, d), 2 * _dots(m, d), _dots(m, m) - np.asarray(R, float) ** 2
    disc = b * b - 4 * a * c
    ok = (a > 0) & (disc > 0)
    sq, a2 = np.sqrt(np.where(ok, disc, 0.0)), np.where(ok, 2 * a, 1.0)
    lo, hi = np.maximum((-b - sq) / a2, 0.0), np.minimum((-b + sq) / a2, 1.0)
    ok &= hi > lo
    return np.where(ok, lo, np.nan), np.where(ok, hi, np.nan)


class _Shape:
    def contains(self, p, tol: float = 0.0) -> bool:
        return self.distance(np.asarray(p, float)) < -tol

    def segments_hit(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """For each segment ``A[i]``-``B[i]`` (arrays (n, 3)), the part of
        it inside the shape as :meth:`segment_hit` gives it: ``(lo, hi)``
        arrays of the segment's parameter, NaN where it stays outside."""
        out = np.full((2, len(A)), np.nan)
        for i, (a, b) in enumerate(zip(A, B)):
            h = self.segment_hit(a, b)
            if h is not None:
                out[:, i] = h
        return out[0], out[1]

    def segment_distance(self, a, b) -> float:
        a, b = np.asarray(a, float), np.asarray(b, float)
        lo, hi = 0.0, 1.0
        g = (math.sqrt(5) - 1) / 2
        f = lambda t: self.distance(a + t * (b - a))  # noqa: E731
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1), f(x2)
        for _ in range(60):
            if f1 < f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)
        return min(f1, f2, f(0.0), f(1.0))


@dataclass(frozen=True)
class Sphere(_Shape):
    """A sphere of ``center`` (m) and ``radius`` (m)."""

    center: tuple
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(_vec(self.center, "sphere centre")))
        object.__setattr__(self, "radius", _positive(self.radius, "sphere radius"))

    @property
    def c(self) -> np.ndarray:
        return np.array(self.center)

    def distance(self, p) -> float:
        return float(np.linalg.norm(np.asarray(p, float) - self.c)) - self.radius

    def segment_distance(self, a, b) -> float:
        return point_segment_distance(self.c, np.asarray(a, float), np.asarray(b, float)) \
            - self.radius

    def segment_hit(self, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        d, m = b - a, a - self.c
        iv = _quadratic_interval(float(d @ d), 2 * float(m @ d), float(m @ m) - self.radius ** 2)
        return _clip01(*iv) if iv else None

    def segments_hit(self, A, B):
        """:meth:`segment_hit` of many segments at once (see the base class)."""
        return spheres_hit(np.asarray(A, float), np.asarray(B, float), self.c, self.radius)

    def bounds(self) -> np.ndarray:
        """``[lo, hi]``: the axis-aligned box around the shape (m)."""
        return np.array([self.c - self.radius, self.c + self.radius])

    def inflated(self, margin: float) -> Sphere:
        return Sphere(self.center, self.radius + margin)

    def surface(self, n: int = 24):
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n // 2))
        c, r = self.c, self.radius
        return (c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                c[2] + r * np.cos(v))


@dataclass(frozen=True)
class Cylinder(_Shape):
    """A vertical cylinder: base centre (m), radius (m), height (m)."""

    base_center: tuple
    radius: float
    height: float

    def __post_init__(self):
        object.__setattr__(self, "base_center", tuple(_vec(self.base_center, "cylinder base")))
        object.__setattr__(self, "radius", _positive(self.radius, "cylinder radius"))
        object.__setattr__(self, "height", _positive(self.height, "cylinder height"))

    @property
    def c(self) -> np.ndarray:
        b = np.array(self.base_center)
        return b + np.array([0, 0, self.height / 2])

    def distance(self, p) -> float:
        p = np.asarray(p, float)
        b = np.array(self.base_center)
        dr = math.hypot(p[0] - b[0], p[1] - b[1]) - self.radius
        dz = max(b[2] - p[2], p[2] - (b[2] + self.height))
        return math.hypot(max(dr, 0.0), max(dz, 0.0)) + min(max(dr, dz), 0.0)

    def segment_hit(self, a, b):
        a, bb = np.asarray(a, float), np.asarray(b, float)
        base = np.array(self.base_center)
        d, m = bb - a, a - base
        # lateral surface: the same form as the sphere with x and y only
        A = d[0] ** 2 + d[1] ** 2
        C = m[0] ** 2 + m[1] ** 2 - self.radius ** 2
        if A <= 1e-18:            # a vertical segment
            if C >= 0:
                return None
            lat = (-math.inf, math.inf)
        else:
            lat = _quadratic_interval(A, 2 * (m[0] * d[0] + m[1] * d[1]), C)
            if lat is None:
                return None
        # between the caps
        if abs(d[2]) <= 1e-18:
            if not (0 <= m[2] <= self.height):
                return None
            cap = (-math.inf, math.inf)
        else:
            t1, t2 = (0 - m[2]) / d[2], (self.height - m[2]) / d[2]
            cap = (min(t1, t2), max(t1, t2))
        return _clip01(max(lat[0], cap[0]), min(lat[1], cap[1]))

    def bounds(self) -> np.ndarray:
        """``[lo, hi]``: the axis-aligned box around the shape (m)."""
        b, r = np.array(self.base_center), self.radius
        return np.array([b - [r, r, 0.0], b + [r, r, self.height]])

    def inflated(self, margin: float) -> Cylinder:
        b = np.array(self.base_center) - np.array([0, 0, margin])
        return Cylinder(tuple(b), self.radius + margin, self.height + 2 * margin)

    def surface(self, n: int = 24):
        u, h = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, self.height, 2))
        b = np.array(self.base_center)
        return (b[0] + self.radius * np.cos(u), b[1] + self.radius * np.sin(u), b[2] + h)


@dataclass(frozen=True)
class Capsule(_Shape):
    """All points within ``radius`` (m) of the segment ``p0``-``p1`` (m): two
    spheres and a cylinder, the cover of a long box."""

    p0: tuple
    p1: tuple
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "p0", tuple(_vec(self.p0, "capsule end p0")))
        object.__setattr__(self, "p1", tuple(_vec(self.p1, "capsule end p1")))
        object.__setattr__(self, "radius", _positive(self.radius, "capsule radius"))
        if np.linalg.norm(np.subtract(self.p1, self.p0)) < 1e-9:
            raise GeometryError(f"capsule ends p0 = p1 = {tuple(map(float, self.p0))}: a "
                                "capsule needs two "
                                "distinct ends; for a ball use a sphere")

    @property
    def c(self) -> np.ndarray:
        return (np.array(self.p0) + np.array(self.p1)) / 2

    def distance(self, p) -> float:
        return point_segment_distance(np.asarray(p, float), np.array(self.p0),
                                      np.array(self.p1)) - self.radius

    def segment_distance(self, a, b) -> float:
        return segment_segment_distance(np.asarray(a, float), np.asarray(b, float),
                                        np.array(self.p0), np.array(self.p1)) - self.radius

    def segment_hit(self, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        p0, p1 = np.array(self.p0), np.array(self.p1)
        parts = [Sphere(self.p0, self.radius).segment_hit(a, b),
                 Sphere(self.p1, self.radius).segment_hit(a, b)]
        # the cylinder around the axis, between the two end planes
        axis = p1 - p0
        L = float(np.linalg.norm(axis))
        if L > 0:
            w = axis / L
            d, m = b - a, a - p0
            dp, mp = d - (d @ w) * w, m - (m @ w) * w
            lat = _quadratic_interval(float(dp @ dp), 2 * float(mp @ dp),
                                      float(mp @ mp) - self.radius ** 2)
            if lat is not None:
                dw, mw = float(d @ w), float(m @ w)
                if abs(dw) > 1e-18:
                    s1, s2 = (0 - mw) / dw, (L - mw) / dw
                    lo, hi = max(lat[0], min(s1, s2)), min(lat[1], max(s1, s2))
                elif 0 <= mw <= L:
                    lo, hi = lat
                else:
                    lo, hi = 1.0, 0.0
                parts.append(_clip01(lo, hi))
        parts = [p for p in parts if p]
        if not parts:
            return None
        return min(p[0] for p in parts), max(p[1] for p in parts)   # convex: one interval

    def bounds(self) -> np.ndarray:
        """``[lo, hi]``: the axis-aligned box around the shape (m)."""
        a, b = np.array(self.p0), np.array(self.p1)
        return np.array([np.minimum(a, b) - self.radius, np.maximum(a, b) + self.radius])

    def inflated(self, margin: float) -> Capsule:
        return Capsule(self.p0, self.p1, self.radius + margin)

    def surface(self, n: int = 24):
        p0, p1 = np.array(self.p0), np.array(self.p1)
        w = (p1 - p0) / max(np.linalg.norm(p1 - p0), 1e-12)
        a = np.cross(w, [0, 0, 1.0])
        if np.linalg.norm(a) < 1e-9:
            a = np.cross(w, [1.0, 0, 0])
        a /= np.linalg.norm(a)
        bv = np.cross(w, a)
        # the whole surface: the end cap at p0, the cylinder, the end cap at p1
        # (the ring at the equator twice, once about each end)
        m = max(2, n // 4)
        phi = np.concatenate([np.linspace(0, np.pi / 2, m), np.linspace(np.pi / 2, np.pi, m)])
        end = np.concatenate([np.zeros(m), np.ones(m)])
        u, ph = np.meshgrid(np.linspace(0, 2 * np.pi, n), phi)
        e = np.repeat(end[:, None], n, axis=1)
        r = self.radius
        pts = [p0[i] + e * (p1[i] - p0[i]) - r * np.cos(ph) * w[i]
               + r * np.sin(ph) * (np.cos(u) * a[i] + np.sin(u) * bv[i]) for i in range(3)]
        return tuple(pts)


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``lo``..``hi`` (m), to be covered by a round shape."""

    lo: tuple
    hi: tuple

    def __post_init__(self):
        lo, hi = _vec(self.lo, "box corner lo"), _vec(self.hi, "box corner hi")
        if np.any(hi <= lo):
            raise GeometryError(f"box corners {self.lo} .. {self.hi}: every coordinate of hi "
                                "must exceed lo")
        object.__setattr__(self, "lo", tuple(lo))
        object.__setattr__(self, "hi", tuple(hi))

    def covering(self, margin: float = 0.0, style: str = "auto"):
        """The cover of the dissertation, grown by ``margin``.

        ``style="auto"`` (Sec. 2.5.1, Fig. 2.13): a vertical cylinder for a
        box at least as tall as it is wide, a capsule along the long side of
        a box more than twice as long as its other sides, and a sphere
        otherwise. ``style="sphere+cylinder"`` (Fig. 2.7(b), Sec. 2.6: "the
        sphere and the cylinder covering the obstacle"): a tuple of a vertical
        cylinder round the footprint from the ground to the roof and a sphere
        centred on the roof that holds the roof's corners (the dome whose
        top the over-path passes, "the top of the sphere" of Sec. 2.5.2)."""
        lo, hi = np.array(self.lo), np.array(self.hi)
        ext = hi - lo
        centre = (lo + hi) / 2
        if style == "sphere+cylinder":
            r = 0.5 * math.hypot(ext[0], ext[1]) + margin
            cyl = Cylinder((centre[0], centre[1], lo[2] - margin), r, ext[2] + margin)
            return cyl, Sphere((centre[0], centre[1], hi[2]), r)
        if style != "auto":
            raise GeometryError(f"box cover style {style!r}: use 'auto' or 'sphere+cylinder'")
        if ext[2] >= max(ext[0], ext[1]):
            r = 0.5 * math.hypot(ext[0], ext[1]) + margin
            return Cylinder((centre[0], centre[1], lo[2] - margin), r, ext[2] + 2 * margin)
        k = int(np.argmax(ext))
        others = [i for i in range(3) if i != k]
        if ext[k] > 2 * max(ext[others[0]], ext[others[1]]):
            r = 0.5 * math.hypot(ext[others[0]], ext[others[1]]) + margin
            p0, p1 = centre.copy(), centre.copy()
            p0[k], p1[k] = lo[k], hi[k]
            return Capsule(tuple(p0), tuple(p1), r)
        return Sphere(tuple(centre), 0.5 * float(np.linalg.norm(ext)) + margin)

    def corners(self) -> np.ndarray:
        lo, hi = np.array(self.lo), np.array(self.hi)
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                         for z in (lo[2], hi[2])])
