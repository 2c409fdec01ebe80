"""The 2D limit-cycle navigation method (Sec. 2.2, Eqs. 2.8 to 2.10).

The direction field around an obstacle circle of centre ``c`` and radius
``r_v`` (the obstacle radius plus the safety margin) is Eq. 2.10 written in
coordinates scaled by ``r_v`` (ERRATA: the radius term is ``r^2 - x^2 - y^2``;
scaling makes the shape of the trajectories independent of the units)::

    x' = s y + x (1 - x^2 - y^2),   y' = -s x + y (1 - x^2 - y^2)

with ``x, y`` relative to the centre over ``r_v``. Every trajectory winds
onto the circle; ``s = +1`` turns clockwise, ``s = -1`` counter-clockwise.
The side is chosen so that the vehicle passes the obstacle on the side of
the line away from its centre (the shorter detour); with the centre on the
line it turns right (the rules of the air). Waypoints are taken at a fixed
spacing along the normalised field; an obstacle stops being followed when
the straight line to the goal no longer crosses its circle.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from toolbox.errors import ToolboxError

__all__ = ["PlanningError", "field_direction", "rotation_sense", "follow_limit_cycle",
           "plan_2d", "Path2D", "segment_crosses_circle", "limit_cycle_trajectory"]


class PlanningError(ToolboxError, ValueError):
    """A planning problem with no answer, or bad input to the planner."""


def point(q, digits: int = 3) -> str:
    """A point for a message: ``(15, 35.5, 60)``, not numpy's reprs."""
    return "(" + ", ".join(f"{round(float(v), digits):g}" for v in np.ravel(q)) + ")"


def field_direction(p, centre, radius: float, s: int) -> np.ndarray:
    """The unit direction of the limit-cycle field at ``p`` (2D)."""
    x = (p[0] - centre[0]) / radius
    y = (p[1] - centre[1]) / radius
    k = 1.0 - x * x - y * y
    d = np.array([s * y + x * k, -s * x + y * k])
    n = math.hypot(d[0], d[1])
    if n == 0.0:              # the centre itself: leave along +x
        return np.array([1.0, 0.0])
    return d / n


def limit_cycle_trajectory(start, s: int, duration: float = 10.0, h: float = 1e-3,
                           centre=(0.0, 0.0), radius: float = 1.0) -> np.ndarray:
    """A trajectory of Eq. 2.10 itself (not normalised: the dynamics whose
    phase portrait is Fig. 2.1) from ``start``, RK4 at ``h`` for
    ``duration``: ``(N, 2)`` points. In polar coordinates about the centre
    (scaled by ``radius``) the radius obeys ``r' = r (1 - r^2)``, so every
    trajectory but the centre winds onto the circle; the angle turns at
    ``-s`` rad per unit time (``s = +1`` clockwise)."""
    c = np.asarray(centre, float)

    def f(q):
        x, y = (q - c) / radius
        k = 1.0 - x * x - y * y
        return radius * np.array([s * y + x * k, -s * x + y * k])

    q = np.asarray(start, float).copy()
    out = [q.copy()]
    for _ in range(int(round(duration / h))):
        k1 = f(q)
        k2 = f(q + 0.5 * h * k1)
        k3 = f(q + 0.5 * h * k2)
        k4 = f(q + h * k3)
        q = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(q.copy())
    return np.array(out)


def rotation_sense(p, goal, centre) -> int:
    """``+1`` (clockwise) or ``-1`` (counter-clockwise) so that the path
    passes on the side of the line p-goal away from the centre; with the
    centre on the line, pass on the right (``-1``: the obstacle then stays on
    the vehicle's left, as when turning right)."""
    u = np.asarray(goal, float) - np.asarray(p, float)
    w = np.asarray(centre, float) - np.asarray(p, float)
    cross = u[0] * w[1] - u[1] * w[0]
    # centre left of the line (cross > 0): pass on the right, the obstacle on our
    # left, counter-clockwise; centre right: clockwise; on the line: turn right
    return 1 if cross < 0 else -1


def segment_crosses_circle(a, b, centre, radius) -> bool:
    a, b, c = (np.asarray(v, float) for v in (a, b, centre))
    d, m = b - a, a - c
    A, B, C = float(d @ d), 2 * float(m @ d), float(m @ m) - radius * radius
    disc = B * B - 4 * A * C
    if A == 0 or disc <= 0:
        return False
    s = math.sqrt(disc)
    t1, t2 = (-B - s) / (2 * A), (-B + s) / (2 * A)
    return t2 > 0 and t1 < 1


def follow_limit_cycle(start, goal, centre, radius: float, s: int, spacing: float,
                       clear: Callable[[np.ndarray], bool], max_steps: int,
                       clear_many: Callable[[np.ndarray], np.ndarray] | None = None
                       ) -> list[np.ndarray]:
    """Waypoints from ``start`` along the field until ``clear(point)`` (the
    line to the goal is free of this obstacle); the start is not included.
    ``clear_many(points)`` (an (n, 2) array -> n booleans), where given,
    asks the same of many points at once: the field is followed some steps
    ahead and the first clear point of them ends the detour (the same
    waypoints, fewer calls)."""
    p = np.asarray(start, float)
    goal = np.asarray(goal, float)
    out = []
    # a chord of length `spacing` sags spacing^2 / (8 r) inside the circle
    r = radius + spacing * spacing / (8 * radius)
    if clear_many is not None:
        if np.linalg.norm(goal - p) <= spacing and clear(p):
            return out
        return _follow_ahead(p, centre, r, s, spacing, clear_many, max_steps)
    for _ in range(max_steps):
        if clear(p) and out:
            return out
        if np.linalg.norm(goal - p) <= spacing and clear(p):
            return out
        p = p + spacing * field_direction(p, centre, r, s)
        out.append(p)
    raise PlanningError(f"the limit cycle around the obstacle at {point(centre)} "
                        f"did not release the path within {max_steps} steps")


def _follow_ahead(p, centre, r: float, s: int, spacing: float, clear_many, max_steps: int):
    """:func:`follow_limit_cycle` ``chunk`` steps at a time: the waypoints
    ``p_1, p_2, ...`` in floats (the same arithmetic as
    :func:`field_direction`, term by term), then ``clear_many`` of them."""
    px, py = float(p[0]), float(p[1])
    cx, cy = float(centre[0]), float(centre[1])
    pts: list = []
    chunk, k = 24, 0
    while k < max_steps - 1:
        new = []
        for _ in range(min(chunk, max_steps - 1 - k)):
            x, y = (px - cx) / r, (py - cy) / r
            q = 1.0 - x * x - y * y
            dx, dy = s * y + x * q, -s * x + y * q
            n = math.hypot(dx, dy)
            if n == 0.0:          # the centre itself: leave along +x
                dx, dy, n = 1.0, 0.0, 1.0
            px, py = px + spacing * (dx / n), py + spacing * (dy / n)
            new.append((px, py))
        Q = np.array(new)
        ok = np.flatnonzero(clear_many(Q))
        pts.extend(Q[:ok[0] + 1] if len(ok) else Q)
        if len(ok):
            return list(pts)
        k += len(new)
        chunk = min(2 * chunk, 1024)
    raise PlanningError(f"the limit cycle around the obstacle at {point(centre)} "
                        f"did not release the path within {max_steps} steps")


class Path2D:
    """Waypoints (N, 2) in m, the order in which obstacles were avoided and
    the sense of rotation used for each."""

    def __init__(self, waypoints, avoided):
        self.waypoints = np.asarray(waypoints, float)
        self.avoided = avoided

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())


def plan_2d(start, goal, circles: Sequence[tuple], *, spacing: float = 1.0,
            margin: float = 0.0, max_steps: int | None = None) -> Path2D:
    """The 2D limit-cycle method among circular obstacles ``(centre, radius)``.

    At each waypoint the nearest disturbing obstacle (its circle, grown by
    ``margin``, crosses the line to the goal) is followed until the line
    clears it; with none the vehicle heads straight for the goal.
    """
    p = np.asarray(start, float).reshape(-1)
    g = np.asarray(goal, float).reshape(-1)
    if p.shape != (2,) or g.shape != (2,) or not np.all(np.isfinite(np.r_[p, g])):
        raise PlanningError("start and goal must be finite 2D points (m)")
    if not (math.isfinite(spacing) and spacing > 0):
        raise PlanningError(f"spacing {spacing!r} must be a positive number of metres")
    obs = []
    for k, (c, r) in enumerate(circles):
        c = np.asarray(c, float)
        if not (np.all(np.isfinite(c)) and math.isfinite(r) and r > 0):
            raise PlanningError(f"obstacle {k}: centre {point(c)} and radius {float(r):g} must "
                                "be finite, r > 0")
        rv = r + margin
        for name, q in (("start", p), ("goal", g)):
            if np.linalg.norm(q - c) < rv:
                raise PlanningError(f"the {name} {point(q)} is inside obstacle {k} (centre "
                                    f"{point(c)}, radius {float(r):g} m + margin {margin:g} m)")
        obs.append((c, rv))
    limit = max_steps or int(50 * np.linalg.norm(g - p) / spacing + 2000)
    pts, avoided = [p], []
    steps = 0
    while True:
        if np.linalg.norm(g - p) <= spacing and not any(
                segment_crosses_circle(p, g, c, rv) for c, rv in obs):
            pts.append(g)
            return Path2D(pts, avoided)
        disturbing = [(np.linalg.norm(c - p) - rv, k) for k, (c, rv) in enumerate(obs)
                      if segment_crosses_circle(p, g, c, rv)]
        if not disturbing:
            n = int(math.ceil(np.linalg.norm(g - p) / spacing))
            pts += [p + (g - p) * i / n for i in range(1, n + 1)]
            return Path2D(pts, avoided)
        _, k = min(disturbing)
        c, rv = obs[k]
        s = rotation_sense(p, g, c)
        avoided.append((k, "clockwise" if s > 0 else "counter-clockwise"))
        seg = follow_limit_cycle(p, g, c, rv, s, spacing,
                                 lambda q: not segment_crosses_circle(q, g, c, rv),
                                 limit - steps)
        steps += len(seg)
        pts += seg
        p = pts[-1]
        if steps >= limit:
            raise PlanningError(f"the goal was not reached within {limit} steps")
