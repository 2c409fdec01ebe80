"""How close a path comes to every body and every cover, and how deep it cuts.

A path's clearance against a shape is the smallest signed distance from
the path to the shape's surface over the whole path (negative inside: then
its magnitude is the depth of the deepest penetration), with the point
where it is reached. The signed distance of a convex shape is convex along
a straight segment, so on each segment between two waypoints a golden
section search finds the exact minimum (60 iterations: the parameter to
1e-12 of the segment; both points evaluated anew each time); all segments
are searched at once. Bodies (the
scenario's boxes, spheres, cylinders, capsules) and covers (the shapes the
planner sees) are reported apart: a path can cut deep into a cover and
still miss the body inside, or not.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["body_distances", "deepest", "penetrations"]

_GOLD = (math.sqrt(5) - 1) / 2


def body_distances(body, pos: np.ndarray) -> np.ndarray:
    """Distance (m) from each point of ``pos`` (N x 3) to the surface of a
    scenario body or cover (negative inside): a sphere, cylinder, capsule or
    box."""
    from toolbox.navigation.geometry import Box, Capsule, Cylinder, Sphere

    pos = np.asarray(pos, float)
    if isinstance(body, Sphere):
        return np.linalg.norm(pos - body.c, axis=1) - body.radius
    if isinstance(body, Capsule):
        a, b = np.array(body.p0), np.array(body.p1)
        ab = b - a
        s = np.clip((pos - a) @ ab / (ab @ ab), 0.0, 1.0)
        return np.linalg.norm(pos - (a + s[:, None] * ab), axis=1) - body.radius
    if isinstance(body, Cylinder):
        base = np.array(body.base_center)
        dr = np.hypot(pos[:, 0] - base[0], pos[:, 1] - base[1]) - body.radius
        dz = np.maximum(base[2] - pos[:, 2], pos[:, 2] - (base[2] + body.height))
        return np.hypot(np.maximum(dr, 0), np.maximum(dz, 0)) + np.minimum(np.maximum(dr, dz), 0)
    if isinstance(body, Box):
        lo, hi = np.array(body.lo), np.array(body.hi)
        out = np.linalg.norm(np.maximum(np.maximum(lo - pos, pos - hi), 0.0), axis=1)
        inside = np.minimum(pos - lo, hi - pos).min(axis=1)
        return np.where(inside > 0, -inside, out)
    return np.array([body.distance(q) for q in pos])      # pragma: no cover


def deepest(points, shape) -> dict:
    """The smallest signed distance (m) from the polyline ``points`` (N x 3)
    to ``shape``'s surface and where: ``{"clearance_m", "depth_m" (0 when
    the path stays outside), "at_m" (the point), "segment"}``."""
    P = np.asarray(points, float).reshape(-1, 3)
    if len(P) == 1:
        d = float(body_distances(shape, P)[0])
        return _record(d, P[0], 0)
    a, d_ = P[:-1], P[1:] - P[:-1]
    lo, hi = np.zeros(len(a)), np.ones(len(a))

    def f(t):
        return body_distances(shape, a + t[:, None] * d_)

    x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(60):            # both points anew each time: simple, 2 x 60 calls
        left = f1 < f2                         # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
        f1, f2 = f(x1), f(x2)
    cand_t = np.stack([np.zeros(len(a)), np.ones(len(a)), x1, x2], axis=1)
    cand_f = np.stack([f(cand_t[:, 0]), f(cand_t[:, 1]), f1, f2], axis=1)
    k = np.unravel_index(int(np.argmin(cand_f)), cand_f.shape)
    seg, t = int(k[0]), float(cand_t[k])
    return _record(float(cand_f[k]), a[seg] + t * d_[seg], seg)


def _record(d: float, at, seg: int) -> dict:
    return {"clearance_m": d, "depth_m": max(0.0, -d),
            "at_m": [float(v) for v in np.asarray(at, float)], "segment": seg}


def penetrations(points, bodies, covers, names=None, cover_names=None) -> dict:
    """The path against every body and every cover (:func:`deepest` of
    each, named), and the smallest of each kind: ``{"bodies": [...],
    "covers": [...], "body_clearance_m", "cover_clearance_m"}`` (inf where
    there is none)."""
    def each(shapes, labels, kind):
        out = []
        for k, s in enumerate(shapes):
            r = deepest(points, s)
            r["name"] = labels[k] if labels else f"{kind} {k} ({type(s).__name__})"
            out.append(r)
        return out

    b = each(list(bodies), names, "body")
    c = each(list(covers), cover_names, "cover")
    return {"bodies": b, "covers": c,
            "body_clearance_m": min((r["clearance_m"] for r in b), default=math.inf),
            "cover_clearance_m": min((r["clearance_m"] for r in c), default=math.inf)}
