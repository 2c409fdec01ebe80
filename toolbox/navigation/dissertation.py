"""The ray-tracing planner of Sec. 2.5.2 as the text writes it.

:func:`toolbox.navigation.plan_static` (``method = "enhanced"``) is our
planner; this module is the dissertation's, kept beside it so that every
chapter-2 figure can be planned both ways:

- the covers (the scenario's spheres, cylinders and capsules) *are* the
  safety margin ("the sphere and the cylinder covering the obstacle
  designate the safety margin boundary", Sec. 2.6): no further margin;
- the line from the current point to the goal is traced against the covers;
  at the first one it enters, with chord Ia-Ib, the path goes either over or
  beside, chosen by Sec. 2.5.2's distance rule: from the point of the line
  nearest the cover's centre, the distance up to the top of the cover
  against the distance sideways to its side; the shorter wins;
- the limit cycle is centred on the midpoint of Ia-Ib; going over, its
  radius is half the chord seen in the xy-plane and it runs in the vertical
  plane of the line; going beside, its radius is half the chord seen in the
  xz-plane and it runs in the horizontal plane, the altitude following the
  line. The text's "x-axis" is the axis its scenarios fly along; here it is
  the horizontal direction of travel, so that the method does not depend on
  how the world's axes are drawn;
- beside passes on the side away from the cover's centre (on the right when
  the centre is on the line, the rules of the air).

Nothing checks that the circle holds the cover: where the centre is off the
line the path can cut into the cover, as the text's method would; the
path's ``clearance`` (negative inside a cover) says so, and the comparison
tables report it.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from toolbox.navigation.limit_cycle import PlanningError, follow_limit_cycle, point
from toolbox.navigation.planner import Path, check_request, path_clearance, path_length

__all__ = ["plan_dissertation", "DISSERTATION_CANDIDATES"]

DISSERTATION_CANDIDATES = ("over", "beside")
_EZ = np.array([0.0, 0.0, 1.0])


def _exit_distance(shape, q, d, reach: float) -> float:
    """How far from ``q`` along the unit ``d`` the ray leaves ``shape`` (0
    when ``q`` is outside it)."""
    hit = shape.segment_hit(q, q + reach * d)
    if hit is None or hit[0] > 1e-12:
        return 0.0
    return float(hit[1]) * reach


def _frames(P, G, cover):
    """(x along the horizontal direction of travel, the beside side s)."""
    flat = np.array([G[0] - P[0], G[1] - P[1], 0.0])
    n = float(np.linalg.norm(flat))
    if n < 1e-9:
        raise PlanningError("the dissertation's method plans in planes parallel to the "
                            "direction of travel: start and goal are on one vertical line")
    x = flat / n
    right = np.cross(x, _EZ)                  # the right-hand side of the direction of travel
    off = (cover.c - P) @ right
    s = right if off <= 1e-9 * np.linalg.norm(G - P) else -right
    return x, s


def _choose(P, G, cover, chord, s) -> tuple[str, dict]:
    """Sec. 2.5.2's rule: from the point of the line nearest the cover's
    centre (within the chord), up to the top against sideways to the side."""
    a, b = chord
    d = b - a
    t = float(np.clip((cover.c - a) @ d / max(d @ d, 1e-300), 0.0, 1.0))
    Q = a + t * d
    reach = 10.0 * (np.linalg.norm(G - P) + np.linalg.norm(Q - cover.c) + 1.0)
    dz = _exit_distance(cover, Q, _EZ, reach)
    dy = _exit_distance(cover, Q, s, reach)
    return ("over" if dz <= dy else "beside"), {"up_m": float(dz), "side_m": float(dy)}


def plan_dissertation(start, goal, covers: Sequence, *, spacing: float = 1.0,
                      candidates: Sequence[str] = DISSERTATION_CANDIDATES,
                      max_steps: int | None = None, lookahead: int = 2) -> Path:
    """Plan from ``start`` to ``goal`` (m) around ``covers`` by the method of
    Sec. 2.5.2 as written (module docs). ``candidates``: the directions
    allowed (both by default). The lengths of both candidates' whole paths
    are recorded for the first ``lookahead`` decisions (``Path.candidates``,
    as Sec. 2.6 reports 82.43 m over and 89.1 m beside); the choice is the
    distance rule's (``Path.rule`` holds its two distances per cover); when
    the chosen direction cannot get round, the other is taken."""
    wall = time.perf_counter()
    start, goal = check_request(start, goal, spacing)
    bad = [c for c in candidates if c not in DISSERTATION_CANDIDATES]
    if bad or not candidates:
        raise PlanningError(f"unknown candidates {bad}: the dissertation's method has "
                            f"{', '.join(DISSERTATION_CANDIDATES)}")
    covers = list(covers)
    straight = float(np.linalg.norm(goal - start))
    for name, q in (("start", start), ("goal", goal)):
        for k, cv in enumerate(covers):
            if cv.distance(q) < 0:
                raise PlanningError(f"the {name} {point(q)} is inside cover {k} "
                                    f"({type(cv).__name__}): move it or the obstacle")
    limit = max_steps or int(20 * straight / spacing + 5000)
    record: dict = {}
    rules: dict = {}
    shapes_of: dict = {}

    def detour(P, k, name, chord, x, s):
        """The waypoints round cover ``k`` (chord Ia-Ib, frame x, s) going ``name``."""
        cover = covers[k]
        a, b = chord
        M = 0.5 * (a + b)
        if name == "over":
            # the vertical plane of the line; radius: the chord in the xy-plane
            v = _EZ
            radius = 0.5 * abs(float((b - a) @ x))

            def to3(q2):
                return P + q2[0] * x + q2[1] * v
        else:
            # the horizontal plane, the altitude following the line; radius:
            # the chord in the xz-plane
            v = s
            radius = 0.5 * math.hypot(float((b - a) @ x), float(b[2] - a[2]))
            run = float((goal - P) @ x)
            climb = float(goal[2] - P[2])

            def to3(q2):
                return P + q2[0] * x + q2[1] * v + (q2[0] / run * climb) * _EZ
        if radius <= 0:
            raise PlanningError(f"cover {k}: the chord has no extent in the {name} plane")
        to2 = lambda q: np.array([(q - P) @ x, (q - P) @ v])      # noqa: E731

        def clear(q2):
            return cover.segment_hit(to3(q2), goal) is None

        pts2 = follow_limit_cycle(np.zeros(2), to2(goal), to2(M), radius, +1, spacing,
                                  clear, limit)
        return [to3(q) for q in pts2]

    def plan_from(P, depth, branch):
        hits = []
        for k, cv in enumerate(covers):
            h = cv.segment_hit(P, goal)
            if h is not None and h[1] > h[0] + 1e-12 and h[1] > 1e-9:
                hits.append((h[0], k))
        if not hits:
            n = max(1, int(math.ceil(np.linalg.norm(goal - P) / spacing)))
            return [P + (goal - P) * i / n for i in range(1, n + 1)], {}
        if depth > 3 * len(covers) + 3:
            raise PlanningError("the planner went around the covers more times than there "
                                "are covers: no path found")
        _, k = min(hits)
        cover = covers[k]
        h = cover.segment_hit(P, goal)
        chord = (P + h[0] * (goal - P), P + h[1] * (goal - P))
        x, s = _frames(P, goal, cover)
        pick, dist = _choose(P, goal, cover, chord, s)
        if pick not in candidates:
            pick = candidates[0]
        order = [pick] + [c for c in candidates if c != pick]
        rules.setdefault(k, {**dist, "rule": pick})
        best = None
        lengths = {}
        for name in order:
            if best is not None and branch <= 0:
                break               # beyond the look-ahead: the rule's choice when it works
            try:
                seg = detour(P, k, name, chord, x, s)
                rest, ch = plan_from(seg[-1], depth + 1, max(0, branch - 1))
            except PlanningError:
                continue
            pts = seg + rest
            lengths[name] = path_length(np.vstack([P] + pts))
            if k not in record:
                shapes_of.setdefault(k, {})[name] = np.vstack([P] + pts)
            if best is None:        # the rule's choice, or the other when it failed
                best = (pts, {**ch, k: name})
        if k not in record:
            record[k] = lengths
        if best is None:
            raise PlanningError(f"neither over nor beside gets around cover {k}")
        return best

    pts, choice = plan_from(start, 0, lookahead)
    wp = np.vstack([start] + pts)
    wp[-1] = goal
    path = Path(wp, dict(sorted(choice.items())), record)
    path.candidate_paths = shapes_of
    path.rule = rules
    path.clearance = path_clearance(wp, covers) if covers else math.inf
    path.planning_time = time.perf_counter() - wall
    return path
