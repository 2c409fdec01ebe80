"""The 3D planner (Secs. 2.3 to 2.5): ray tracing against the obstacles and
limit cycles in planes through the line to the goal.

From the current point P the line to the goal G is traced against every
obstacle grown by the safety margin. The first one it enters is avoided by
a limit cycle (:mod:`toolbox.navigation.limit_cycle`) in a plane through the
line; the candidates are

- ``over``: the vertical plane through the line, passing above;
- ``beside``: the plane through the line and the horizontal perpendicular to
  it, passing on the side away from the obstacle's centre (on the right when
  the centre is on the line);
- ``plane``: the plane through the line and the obstacle's centre, passing
  on the side away from it (for a sphere, the plane of the shortest path);
- ``horizontal``: the text's beside (Sec. 2.5.2): the horizontal plane, on
  the side away from the centre, the altitude following the line.

When every one of them is blocked (another obstacle on that side, the
ground), beside, plane and horizontal are tried on the side of the centre
(:data:`FAR_SIDE`: ``"beside (far side)"``...), so a plan is found wherever
one side of the obstacle is free.

This is the enhanced method (``method = "enhanced"`` of a scenario); the
text's method as written is :mod:`toolbox.navigation.dissertation`. Each
addition here is there because the text's alone loses length or clearance:
the inclined ``beside`` and the ``plane`` candidate follow the line where it
climbs; the lower circles give flat arcs over roofs; the margin beyond the
covers keeps the polyline's chords (which cut inside a circle) off them; and
the extended limit-cycle method's path (Sec. 2.3) is planned too and kept
where it is shorter, so this planner is never longer than the method it
improves on (``planners.md`` of the demo checks it on every scenario).
With a ``ground`` (m, a scenario's ``[planner] ground``, 0 by default there)
no candidate goes below it by less than the margin: an inclined plane may
otherwise pass under a building's base, through the earth.

In each plane the circle is centred at the midpoint M of the chord Ia-Ib of
the line through the grown obstacle (Sec. 2.5.2) and its radius is the
largest distance from M to the obstacle's cross-section on the side the path
passes, found by tracing rays from M (the shapes are convex). For a sphere
this is the half chord the dissertation uses when the centre lies on the far
side, and it grows to cover the obstacle when the centre is on the near
side, so the path never enters it. Circles centred lower than M (on the far
side of the line) are tried too: over a flat-topped shape such as a
building's roof they give a flatter, shorter arc. The path follows the circle until the
line to the goal clears the obstacle, then planning goes on from there. Each
candidate's whole path to the goal is planned (several obstacles in
sequence) and the shortest is kept (Sec. 2.6: 82.43 m over against 89.1 m
beside).
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from toolbox.navigation.geometry import Sphere, spheres_hit
from toolbox.navigation.limit_cycle import PlanningError, follow_limit_cycle, point

__all__ = ["Path", "plan_static", "CANDIDATES", "path_clearance", "path_length", "BoxIndex",
           "MAX_WAYPOINTS"]

#: a path may have at most this many waypoints: a smaller spacing is refused
MAX_WAYPOINTS = 200_000
#: the ray tests of a detour over many rays or segments at once (numpy); False:
#: one at a time, the reference the tests compare the paths with
VECTOR = True
#: the extended method's path is compared up to this many obstacles (its 2D
#: limit cycles test every obstacle at every step, with no broad phase)
BASELINE_MAX = 200

CANDIDATES = ("over", "beside", "plane", "horizontal")
#: a candidate only ever forced: the beside plane on the right of the direction
#: of travel whatever the obstacle's offset (the first rule of the air)
FORCED_ONLY = ("right",)
#: the candidates on the side towards the obstacle's centre: tried only when
#: every candidate above is blocked (by another obstacle, or the ground)
FAR_SIDE = ("beside (far side)", "plane (far side)", "horizontal (far side)")
_EZ = np.array([0.0, 0.0, 1.0])


@dataclass
class Path:
    """A planned path.

    Attributes
    ----------
    waypoints : ndarray (N, 3)
        From the start to the goal, in m.
    choice : dict
        Obstacle index -> the candidate kept for it (``over``, ``beside``,
        ``plane``; ``virtual`` obstacles of the rules of the air are named
        ``v0``, ``v1``...).
    candidates : dict
        Obstacle index -> {candidate: whole path length in m} of the first
        decision about it.
    clearance : float
        Smallest distance from the polyline to any obstacle surface, m.
    times : ndarray (N,), optional
        Time stamps at the planned speed (dynamic planning), s.
    waits : list of (t_start, t_end, position)
        Where and when the vehicle holds for a crossing obstacle.
    """

    waypoints: np.ndarray
    choice: dict = field(default_factory=dict)
    candidates: dict = field(default_factory=dict)
    clearance: float = math.inf
    planning_time: float = 0.0
    times: np.ndarray | None = None
    waits: list = field(default_factory=list)
    conflicts: list = field(default_factory=list)
    candidate_paths: dict = field(default_factory=dict)   # obstacle -> {candidate: (N, 3)}
    #: the dissertation's method: per cover, Sec. 2.5.2's two distances (m)
    #: and the direction they choose
    rule: dict = field(default_factory=dict)
    #: the enhanced planner: the extended method's length (m) it compared
    #: against, None when that method could not plan or came too close
    baseline_m: float | None = None

    @property
    def length(self) -> float:
        return path_length(self.waypoints)


class _Grid:
    """A uniform grid over boxes: each box listed in the cells it overlaps
    (cells twice the median box's longest side; a box of more than
    :data:`SPREAD` cells is listed apart, as met by every query), so that a
    query box finds the few boxes near it without a scan of all of them. A
    query returns a superset of the boxes that overlap it (a shared point
    lies in a shared cell: the cell of a coordinate is monotone in it), in
    index order; or None where it covers more than :data:`MAX_CELLS` cells
    (the caller then scans them all)."""

    SPREAD = 64
    MAX_CELLS = 4096

    def __init__(self, lo: np.ndarray, hi: np.ndarray):
        self.h = self._size(lo, hi)
        self.o = lo.min(axis=0)
        i0, i1 = self._cell(lo), self._cell(hi)
        self.n = i1.max(axis=0) + 1
        span = i1 - i0 + 1
        big = span.prod(axis=1) > self.SPREAD
        self.apart = np.flatnonzero(big)
        keys, ids = [], []
        reach = span[~big].max(axis=0) if (~big).any() else np.zeros(3, int)
        for dx in range(reach[0]):
            for dy in range(reach[1]):
                for dz in range(reach[2]):
                    m = np.flatnonzero(~big & (span[:, 0] > dx) & (span[:, 1] > dy)
                                       & (span[:, 2] > dz))
                    keys.append(self._key(i0[m] + (dx, dy, dz)))
                    ids.append(m)
        keys, ids = np.concatenate(keys or [np.zeros(0, np.int64)]), \
            np.concatenate(ids or [np.zeros(0, np.int64)])
        order = np.argsort(keys, kind="stable")
        self.keys, self.ids = keys[order], ids[order]

    @staticmethod
    def _size(lo: np.ndarray, hi: np.ndarray) -> float:
        """The cell's side (m): twice the median box's longest side."""
        return max(2.0 * float(np.median((hi - lo).max(axis=1))), 1e-9)

    @classmethod
    def fits(cls, lo: np.ndarray, hi: np.ndarray) -> bool:
        """Whether a grid of these boxes has cell keys that fit in 63 bits."""
        n = np.floor((hi.max(axis=0) - lo.min(axis=0)) / cls._size(lo, hi)) + 1
        return bool(np.all(np.isfinite(n)) and float(np.prod(n)) < 2.0 ** 62)

    def _cell(self, x):
        return np.floor((x - self.o) / self.h).astype(np.int64)

    def _key(self, c):
        return (c[..., 0] * self.n[1] + c[..., 1]) * self.n[2] + c[..., 2]

    def query(self, lo, hi) -> np.ndarray | None:
        c0 = np.maximum(self._cell(np.asarray(lo, float)), 0)
        c1 = np.minimum(self._cell(np.asarray(hi, float)), self.n - 1)
        if np.any(c1 < c0):                      # outside every box listed in cells
            return self.apart
        count = c1 - c0 + 1
        if int(np.prod(count)) > self.MAX_CELLS:
            return None
        cells = np.stack(np.meshgrid(*[np.arange(c0[i], c1[i] + 1) for i in range(3)],
                                     indexing="ij"), axis=-1).reshape(-1, 3)
        ks = self._key(cells)
        left = np.searchsorted(self.keys, ks, "left")
        right = np.searchsorted(self.keys, ks, "right")
        lengths = right - left
        total = int(lengths.sum())
        if total == 0:
            return self.apart
        at = np.repeat(left - np.cumsum(lengths) + lengths, lengths) + np.arange(total)
        return np.union1d(self.ids[at], self.apart)


class BoxIndex:
    """The broad phase of the ray tests: the axis-aligned boxes of the shapes
    in arrays, so that one numpy slab test over them picks the few a segment
    can meet (thousands of obstacles cost one vector operation per segment
    instead of a Python call each); from :data:`GRID_MIN` boxes on, a
    uniform grid (:class:`_Grid`) first picks the boxes near the query, so
    the cost follows the obstacles a query meets, not their number."""

    GRID_MIN = 64

    def __init__(self, shapes):
        b = np.array([s.bounds() for s in shapes]) if len(shapes) else np.zeros((0, 2, 3))
        self.lo, self.hi = b[:, 0], b[:, 1]
        self._grid = _Grid(self.lo, self.hi) if VECTOR and len(self.lo) >= self.GRID_MIN \
            and _Grid.fits(self.lo, self.hi) else None

    def near(self, lo, hi) -> np.ndarray | None:
        """Indices (in order) of a superset of the boxes that overlap the box
        ``lo``..``hi``, or None: every box is a candidate."""
        if self._grid is None:
            return None
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        pad = 1e-9 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))   # rounding of the exact tests
        return self._grid.query(lo - pad, hi + pad)

    def along(self, a, b) -> np.ndarray:
        """Indices of the boxes the segment ``a``-``b`` meets, in index order."""
        if not len(self.lo):
            return np.zeros(0, int)
        a, b = np.asarray(a, float), np.asarray(b, float)
        d = b - a
        cand = self.near(np.minimum(a, b), np.maximum(a, b))
        lo, hi = (self.lo, self.hi) if cand is None else (self.lo[cand], self.hi[cand])
        zero = d == 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(zero, 0.0, 1.0 / np.where(zero, 1.0, d))
            t1 = (lo - a) * inv
            t2 = (hi - a) * inv
        tmin, tmax = np.minimum(t1, t2), np.maximum(t1, t2)
        if zero.any():                      # parallel to a slab: inside it or never
            inside = (a >= lo) & (a <= hi)
            tmin = np.where(zero, np.where(inside, -np.inf, np.inf), tmin)
            tmax = np.where(zero, np.where(inside, np.inf, -np.inf), tmax)
        t0 = np.maximum(tmin.max(axis=1), 0.0)
        t1 = np.minimum(tmax.min(axis=1), 1.0)
        hit = np.flatnonzero(t0 <= t1)
        return hit if cand is None else cand[hit]

    def overlapping(self, lo, hi) -> np.ndarray:
        """Indices of the boxes that overlap the box ``lo``..``hi``."""
        cand = self.near(lo, hi)
        if cand is None:
            return np.flatnonzero(np.all((self.lo <= hi) & (self.hi >= lo), axis=1))
        return cand[np.all((self.lo[cand] <= hi) & (self.hi[cand] >= lo), axis=1)]

    def subset(self, idx) -> BoxIndex:
        sub = BoxIndex(())
        sub.lo, sub.hi = self.lo[idx], self.hi[idx]
        return sub

    def box_distance(self, a, b, idx=None) -> np.ndarray:
        """A lower bound of the distance from the segment to each shape (of
        ``idx``, or all): the distance between the segment's box and the
        shape's."""
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        blo, bhi = (self.lo, self.hi) if idx is None else (self.lo[idx], self.hi[idx])
        gap = np.maximum(0.0, np.maximum(blo - hi, lo - bhi))
        return np.sqrt((gap * gap).sum(axis=1))


def path_clearance(points: np.ndarray, obstacles, index: BoxIndex | None = None) -> float:
    """Smallest signed distance from the polyline to the obstacles' surfaces:
    where it is negative, minus the depth of the deepest penetration
    (obstacles examined nearest first by their boxes; one whose box the
    segment misses by more than the best distance so far cannot be nearer,
    but every one whose box the segment meets is examined, since its
    signed distance can be anywhere below zero)."""
    obstacles = list(obstacles)
    index = index or BoxIndex(obstacles)
    best = math.inf
    for a, b in zip(points[:-1], points[1:]):
        best = _nearest(a, b, obstacles, index, best)
    return best


def _nearest(a, b, obstacles, index: BoxIndex, best: float) -> float:
    """``min(best, the signed distance of the segment to each obstacle)``;
    with a grid, only the obstacles within ``r`` of the segment's box are
    looked at, ``r`` growing until the answer is at most ``r`` (one farther
    away is more than ``r`` from the segment: it cannot be nearer)."""
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    r = index._grid.h if index._grid is not None else math.inf
    while True:
        cand = index.near(lo - r, hi + r) if math.isfinite(r) else None
        lb = index.box_distance(a, b, cand)
        for j in np.argsort(lb, kind="stable"):
            if lb[j] > 0 and lb[j] >= best:
                break
            best = min(best, obstacles[j if cand is None else cand[j]].segment_distance(a, b))
        if cand is None or best <= r:
            return best
        r *= 4.0


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else None


def _frames(P, G, ob, grown):
    """Candidate planes as (name, u, v): the path passes on the +v side."""
    u = _unit(G - P)
    out = []
    w = _unit(_EZ - (_EZ @ u) * u)
    if w is not None:
        out.append(("over", u, w))
    h = _unit(np.cross(u, _EZ))           # the right-hand side of the direction of travel
    c = ob.c
    off = (P - c) - ((P - c) @ u) * u     # from the centre to the line
    if h is not None:
        side = h if (c - P) @ h <= 1e-9 * np.linalg.norm(G - P) else -h
        out.append(("beside", u, side))
        out.append(("right", u, h))
    v = _unit(off)
    if v is None:                         # centre on the line: turn right
        v = h if h is not None else w
    if v is not None:
        out.append(("plane", u, v))
    flat = _unit(np.array([G[0] - P[0], G[1] - P[1], 0.0]))
    if flat is not None and h is not None:
        # the text's beside (Sec. 2.5.2): the horizontal plane, the altitude
        # following the line
        out.append(("horizontal", flat, side))
    return out


def _boundary(P, G, grown, u, v, t_in, t_out, n: int = 181) -> tuple[np.ndarray, np.ndarray]:
    """The chord midpoint M and the boundary of the obstacle's cross-section
    on the +v side of the line, as points traced by rays from M (which is
    inside the convex shape)."""
    M = P + 0.5 * (t_in + t_out) * (G - P)
    reach = 10.0 * (np.linalg.norm(G - P) + np.linalg.norm(M - grown.c) + 1.0)
    phis = np.linspace(0.0, math.pi, n)
    cos, sin = (np.array([f(phi) for phi in phis]) for f in (math.cos, math.sin))
    dirs = cos[:, None] * u + sin[:, None] * v
    if not VECTOR:
        pts = []
        for d in dirs:
            hit = grown.segment_hit(M, M + reach * d)
            if hit:
                pts.append(M + hit[1] * reach * d)
        return M, np.array(pts)
    _, out = grown.segments_hit(np.broadcast_to(M, dirs.shape), M + reach * dirs)
    ok = ~np.isnan(out)
    return M, M + (out[ok] * reach)[:, None] * dirs[ok]


def _circles(M, boundary, v, half_chord):
    """Candidate circles (centre, radius) that hold the cross-section's +v
    part: centred at M (Sec. 2.5.2) and lower, on the -v side, which gives a
    flatter arc over flat-topped shapes (a building's roof)."""
    out = []
    for k in (0.0, 0.5, 1.0, 2.0, 4.0):
        c = M - k * half_chord * v
        r = float(np.linalg.norm(boundary - c, axis=1).max()) * (1 + 1e-6) + 1e-9
        out.append((c, r))
    return out


def _detour(P, G, ob_index, keep_out, grown, frame, spacing, max_steps, index=None,
            soft=frozenset()):
    """Waypoints of one candidate detour around obstacle ``ob_index``: the
    shortest (detour plus straight line to the goal) of its circles that
    enters no obstacle."""
    name, u, v = frame
    g = grown[ob_index]
    hit = g.segment_hit(P, G)
    M, boundary = _boundary(P, G, g, u, v, hit[0], hit[1])
    half = 0.5 * (hit[1] - hit[0]) * float(np.linalg.norm(G - P))
    to2 = lambda q: np.array([(q - P) @ u, (q - P) @ v])      # noqa: E731
    if name.startswith("horizontal"):      # u horizontal: the altitude follows the line
        run, climb = float((G - P) @ u), float(G[2] - P[2])
        to3 = lambda q2: P + q2[0] * u + q2[1] * v + (q2[0] / run * climb) * _EZ  # noqa: E731
    else:
        to3 = lambda q2: P + q2[0] * u + q2[1] * v            # noqa: E731
    G2 = to2(G)

    def clear(q2):
        return g.segment_hit(to3(q2), G) is None

    def to3_many(Q2):
        """``to3`` of many points (n, 2) at once, term by term."""
        A = P + Q2[:, :1] * u + Q2[:, 1:] * v
        if name.startswith("horizontal"):
            A = A + (Q2[:, :1] / run * climb) * _EZ
        return A

    def clear_many(Q2):
        """``clear`` of many points (n, 2) at once."""
        A = to3_many(Q2)
        return np.isnan(g.segments_hit(A, np.broadcast_to(G, A.shape))[0])

    best = None
    circles = _circles(M, boundary, v, half)
    if name == "right":
        # centred on the line: the field's pull towards a centre on the -v
        # side would first take the vehicle left of its course
        circles = circles[:1]
    for c, r in circles:
        try:
            pts2 = follow_limit_cycle(np.zeros(2), G2, to2(c), r, +1, spacing, clear,
                                      max_steps, clear_many if VECTOR else None)
        except PlanningError:
            continue
        pts = list(to3_many(np.array(pts2))) if VECTOR else [to3(q) for q in pts2]
        if _enters([P] + pts, keep_out, exclude=soft, index=index):
            continue
        est = path_length(np.vstack([P] + pts)) + float(np.linalg.norm(G - pts[-1]))
        if best is None or est < best[0]:
            best = (est, pts)
    if best is None:
        raise PlanningError(f"no {name} circle gets around obstacle {ob_index}")
    return best[1]


def _enters(points, real, exclude=(), index: BoxIndex | None = None):
    """Whether the polyline enters one of the shapes ``real`` (``index``: the
    boxes of shapes that hold them, for the broad phase)."""
    if VECTOR:
        return _enters_at_once(np.asarray(points, float), real, exclude, index)
    if index is not None:        # only the shapes whose boxes overlap the polyline's box
        pts = np.asarray(points, float)
        near = index.overlapping(pts.min(axis=0), pts.max(axis=0))
        if not len(near):
            return False
        sub = index.subset(near)
    for a, b in zip(points[:-1], points[1:]):
        for k in (near[sub.along(a, b)] if index is not None else range(len(real))):
            if k in exclude:
                continue
            if real[k].segment_hit(a, b) is not None:
                return True
    return False


def _enters_at_once(pts: np.ndarray, real, exclude, index: BoxIndex | None) -> bool:
    """:func:`_enters` over all the segments at once (the one-segment-at-a-
    time form is the reference: ``VECTOR = False``): one broad phase of
    every (segment, shape) pair whose boxes overlap, then the spheres' pairs
    in one vector test and each other shape over its segments."""
    A, B = pts[:-1], pts[1:]
    near = index.overlapping(pts.min(axis=0), pts.max(axis=0)) if index is not None \
        else range(len(real))
    near = [k for k in near if k not in exclude]
    if not near:
        return False
    if index is not None:
        kn = np.array(near)
        lo, hi = np.minimum(A, B), np.maximum(A, B)
        over = np.all((lo[:, None] <= index.hi[kn]) & (hi[:, None] >= index.lo[kn]), axis=2)
    else:
        over = np.ones((len(A), len(near)), bool)
    ball = np.array([type(real[k]) is Sphere for k in near])
    seg, j = np.nonzero(over[:, ball])
    if len(seg):
        balls = [real[k] for k, b_ in zip(near, ball) if b_]
        C = np.array([s.c for s in balls])
        R = np.array([s.radius for s in balls])
        if not np.isnan(spheres_hit(A[seg], B[seg], C[j], R[j])[0]).all():
            return True
    for col in np.flatnonzero(~ball):
        sel = np.flatnonzero(over[:, col])
        if len(sel) and not np.isnan(real[near[col]].segments_hit(A[sel], B[sel])[0]).all():
            return True
    return False


def _sag(spacing: float, ob, margin: float) -> float:
    """How far inside a circle of the obstacle's grown radius R a chord of
    one waypoint spacing runs: R (1 - cos(asin(s / 2R))), about s^2 / 8R
    (m); 5 % of the margin where the shape has no radius."""
    R = getattr(ob, "radius", None)
    if R is None:
        return 0.05 * margin
    R = R + margin
    half = min(spacing / 2, R)
    return R - math.sqrt(R * R - half * half)


def path_length(points) -> float:
    """The length of a polyline (N, 3), m."""
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _baseline(start, goal, obstacles, spacing, margin, max_steps):
    """The extended limit-cycle method's path (Sec. 2.3) when it plans and
    keeps the margin to every obstacle, else None."""
    from toolbox.navigation.extended import plan_extended

    try:
        path = plan_extended(start, goal, obstacles, spacing=spacing, margin=margin,
                             max_steps=max_steps)
    except PlanningError:
        return None
    return path if path.clearance >= margin * (1 - 1e-9) else None


def check_request(start, goal, spacing: float):
    """``start`` and ``goal`` as arrays (3,), checked finite, and the
    waypoint ``spacing`` (m) checked positive and not too fine."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    for name, q in (("start", start), ("goal", goal)):
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise PlanningError(f"the {name} must be three finite coordinates in m, got "
                                f"{point(q) if np.size(q) else 'nothing'}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise PlanningError(f"spacing {spacing!r} must be a positive number of metres")
    straight = float(np.linalg.norm(goal - start))
    if straight / spacing > MAX_WAYPOINTS:
        raise PlanningError(f"spacing {spacing!r} m gives more than {MAX_WAYPOINTS} waypoints "
                            f"on the {straight:.3g} m from start to goal: use a spacing of at "
                            f"least {straight / MAX_WAYPOINTS:.3g} m")
    return start, goal


def plan_static(start, goal, obstacles: Sequence, *, spacing: float = 1.0,
                margin: float = 0.5, candidates: Sequence[str] = CANDIDATES,
                forced: dict | None = None, max_steps: int | None = None,
                lookahead: int = 2, soft=(), baseline: bool = True,
                ground: float | None = None) -> Path:
    """Plan among static obstacles (see the module docs); ``forced`` maps an
    obstacle index to the only candidate allowed for it. The candidates'
    whole paths are compared for the first ``lookahead`` obstacles met;
    after them the shortest-looking candidate that gets through is kept.
    ``soft`` obstacles (the virtual ones of the rules of the air) are gone
    around when the line to the goal meets them, but a detour may cross
    them: they are not there, and the timed path is checked against the
    moving obstacle itself. ``baseline``: the extended limit-cycle method's
    path (Sec. 2.3) is planned too and kept when it is shorter and keeps the
    margin (``choice`` then names ``extended`` for each obstacle it went
    round), so the planner is never longer than the method it improves on;
    not with ``forced`` or ``soft`` obstacles (the rules of the air decide
    there), nor among more than :data:`BASELINE_MAX` obstacles. ``ground``
    (m, or None: no ground): no detour comes nearer to it than the margin
    (nor below the start or the goal, where they are lower)."""
    wall = time.perf_counter()
    start, goal = check_request(start, goal, spacing)
    if not (math.isfinite(margin) and margin >= 0):
        raise PlanningError(f"margin {margin!r} must be a non-negative number of metres")
    bad = [c for c in candidates if c not in CANDIDATES]
    if bad or not candidates:
        raise PlanningError(f"unknown candidates {bad}: use some of {', '.join(CANDIDATES)}")
    obstacles = list(obstacles)
    soft = frozenset(soft)
    floor = -math.inf
    if ground is not None:
        for name, q in (("start", start), ("goal", goal)):
            if q[2] < ground:
                raise PlanningError(f"the {name} {point(q)} is below the ground "
                                    f"(z = {ground:g} m): raise it or lower the ground")
        floor = min(ground + margin, start[2], goal[2]) - 1e-9
    # the limit cycles run on the obstacles grown by the margin and by the sag of
    # a chord of one spacing on the grown circle (s^2 / 8R), and candidates may
    # not come closer than the margin itself to any obstacle: the waypoints'
    # polyline cuts inside the circle by that sag, so the clearance of a path
    # is never below the margin
    grown = [ob.inflated(margin + _sag(spacing, ob, margin)) for ob in obstacles]
    index = BoxIndex(grown)         # the grown shapes' boxes hold the keep-out shapes too
    keep_out = [ob.inflated(margin) for ob in obstacles] if margin > 0 else obstacles
    for name, q in (("start", start), ("goal", goal)):
        for k in index.along(q, q):
            if k in soft:
                continue
            g = grown[k]
            if g.distance(q) < 0:
                inside = "inside" if obstacles[k].distance(q) < 0 else "within the margin of"
                raise PlanningError(f"the {name} {point(q)} is {inside} obstacle "
                                    f"{k} ({type(obstacles[k]).__name__}, margin {margin} m): "
                                    "move it or the obstacle")
    limit = max_steps or int(20 * np.linalg.norm(goal - start) / spacing + 5000)
    forced = forced or {}
    state = {"steps": 0}
    record: dict = {}
    shapes_of: dict = {}            # the first decision's candidate paths, per obstacle

    def plan_from(P, depth, done, branch):
        """(points after P, choice) of the best path from P to the goal: every
        candidate's whole path is compared for the first ``branch``
        decisions (Sec. 2.6); beyond them the candidates are tried in the
        order of their detour plus the straight line from its end to the goal
        (a lower bound of their whole path), the first that reaches the goal
        kept, so the cost grows linearly with the obstacles met, not as
        3^n."""
        hits = []
        for k in index.along(P, goal).tolist():
            h = grown[k].segment_hit(P, goal)
            if h is not None and h[1] > h[0] + 1e-12 and h[1] > 1e-9:
                hits.append((h[0], k))
        if not hits:
            n = max(1, int(math.ceil(np.linalg.norm(goal - P) / spacing)))
            return [P + (goal - P) * i / n for i in range(1, n + 1)], {}
        _, k = min(hits)
        if depth == 0:
            state["root"] = k
        if depth > 3 * len(obstacles) + 3:
            raise PlanningError("the planner went around the obstacles more times than there "
                                "are obstacles: no path found (obstacles too close together?)")
        names = [forced[k]] if k in forced else list(candidates)
        frames = [f for f in _frames(P, goal, obstacles[k], grown[k]) if f[0] in names]
        best, lengths = around(P, k, frames, depth, done, branch)
        if best is None and k not in forced:
            # every side away from the centre is blocked: the same planes on its side
            far = [(f"{name} (far side)", u, -v) for name, u, v in frames
                   if f"{name} (far side)" in FAR_SIDE]
            best, more = around(P, k, far, depth, done, branch)
            lengths.update(more)
        if k not in record:
            record[k] = lengths
        if best is None:
            under = "" if ground is None else f" or going below the ground (z = {ground:g} m)"
            raise PlanningError(f"no candidate ({', '.join(names)}, nor on the side of the "
                                f"obstacle's centre) gets around obstacle {k} without entering "
                                f"another obstacle{under}")
        return best[1], best[2]

    def around(P, k, frames, depth, done, branch):
        """``(best (length, points, choice) or None, {candidate: length})``
        of the detours ``frames`` around obstacle ``k`` from P (see
        ``plan_from``)."""
        segs = []
        for frame in frames:
            try:
                seg = _detour(P, goal, k, keep_out, grown, frame, spacing,
                              max(10, limit - state["steps"]), index, soft)
            except PlanningError:
                continue
            state["steps"] += len(seg)
            if state["steps"] > limit:
                raise PlanningError(f"the goal was not reached within {limit} steps")
            if min(q[2] for q in seg) < floor:     # (_detour keeps out of every obstacle)
                continue
            bound = path_length(np.vstack([P] + seg)) + float(np.linalg.norm(goal - seg[-1]))
            segs.append((bound, frame[0], seg))
        # by the bound, equal bounds (to 1e-9 m) in the order of CANDIDATES
        order = CANDIDATES + FORCED_ONLY + FAR_SIDE
        segs.sort(key=lambda item: (round(item[0], 9), order.index(item[1])))
        best = None
        lengths = {}
        for _bound, name, seg in segs:
            try:
                rest, ch = plan_from(seg[-1], depth + 1, done | {k}, max(0, branch - 1))
            except PlanningError:
                continue
            pts = seg + rest
            L = path_length(np.vstack([P] + pts))
            lengths[name] = L
            if k not in record:
                shapes_of.setdefault(k, {})[name] = np.vstack([P] + pts)
            if best is None or L < best[0] - 1e-9:
                best = (L, pts, {**ch, k: name})
            if branch <= 0:
                break                      # beyond the look-ahead: the first that works
        return best, lengths

    compare = baseline and not forced and not soft and len(obstacles) <= BASELINE_MAX
    try:
        pts, choice = plan_from(start, 0, frozenset(), lookahead)
        wp = np.vstack([start] + pts)
        wp[-1] = goal
    except PlanningError as exc:
        if not compare:
            raise
        wp, choice, failed = None, {}, exc
    # the straight line to the goal cannot be beaten: the baseline only after a detour
    base = _baseline(start, goal, obstacles, spacing, margin, max_steps) \
        if compare and (wp is None or choice) else None
    if wp is None and base is None:
        raise failed
    if base is not None and state.get("root") is not None:
        # a whole path from the start, beside the candidates of the first decision
        record.setdefault(state["root"], {})["extended"] = base.length
    if base is not None and (wp is None or base.length < path_length(wp) - 1e-9):
        wp, choice = base.waypoints, {k: "extended" for k in base.choice}
    path = Path(wp, dict(sorted(choice.items())), record)
    path.baseline_m = base.length if base is not None else None
    path.candidate_paths = shapes_of
    real = [ob for k, ob in enumerate(obstacles) if k not in soft]
    path.clearance = path_clearance(wp, real) if real else math.inf
    path.planning_time = time.perf_counter() - wall
    return path
