"""Dynamic obstacles (Sec. 2.7): collision prediction and the rules of the air.

A moving obstacle is a sphere with a constant velocity. The vehicle, a
sphere of radius ``uav_radius``, flies the planned path at ``speed``. On
each segment both move in straight lines, so with ``A = P - O`` and
``B = V_P - V_O`` at the start of the segment (ERRATA: the squared distance
is ``|A + t B|^2``), the first contact is the smaller root of
``|A + t B|^2 = (r_P + r_O)^2``, sought within the look-ahead ``horizon``
(s, real time).

For the earliest predicted contact:

- the headings differ by more than 90 degrees (they meet from opposite
  sides): turn right — a virtual static sphere of radius ``r_P + r_O``
  (ERRATA) at the predicted collision point, passed on the right, and
  re-plan;
- 90 degrees or less (crossing or overtaking): wait at the last waypoint
  before the conflict until the path is clear, then continue.

Several moving obstacles are handled pairwise, the earliest conflict first,
until none is left (a bounded number of rounds).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from toolbox.navigation.geometry import Sphere, _positive, _vec
from toolbox.navigation.limit_cycle import PlanningError
from toolbox.navigation.planner import CANDIDATES, Path, plan_static

__all__ = ["MovingSphere", "first_contact", "plan_path", "timestamps"]


@dataclass(frozen=True)
class MovingSphere:
    """A sphere at ``p0`` (m) at t = 0, moving at ``velocity`` (m/s)."""

    p0: tuple
    velocity: tuple
    radius: float

    def __post_init__(self):
        object.__setattr__(self, "p0", tuple(_vec(self.p0, "moving obstacle p0")))
        object.__setattr__(self, "velocity", tuple(_vec(self.velocity,
                                                        "moving obstacle velocity")))
        object.__setattr__(self, "radius", _positive(self.radius, "moving obstacle radius"))

    def at(self, t: float) -> np.ndarray:
        return np.array(self.p0) + t * np.array(self.velocity)


def first_contact(A, B, R: float, t_max: float) -> float | None:
    """Smallest t in [0, t_max] with ``|A + t B| = R`` when the spheres
    approach, 0 if they already overlap, or None."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    c = float(A @ A) - R * R
    if c <= 0:
        return 0.0
    a, b = float(B @ B), float(A @ B)
    if a <= 1e-18:
        return None                      # same velocity: the distance never changes
    disc = b * b - a * c
    if disc < 0:
        return None
    t = (-b - math.sqrt(disc)) / a
    return t if 0.0 <= t <= t_max else None


def timestamps(points: np.ndarray, speed: float, waits=()) -> np.ndarray:
    """Times (s) at the waypoints flying at ``speed``; ``waits`` inserts holds
    as (index, duration)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1) / speed
    t = np.concatenate([[0.0], np.cumsum(seg)])
    for idx, dur in waits:
        t[idx + 1:] += dur
    return t


def _conflicts(points, times, moving, rp, horizon):
    """All first contacts as (time, obstacle index, segment index)."""
    out = []
    for j, ob in enumerate(moving):
        R = rp + ob.radius
        vo = np.array(ob.velocity)
        for i in range(len(points) - 1):
            t0, t1 = times[i], times[i + 1]
            if t0 > horizon:
                break
            p0 = points[i]
            dt = t1 - t0
            vp = (points[i + 1] - p0) / dt if dt > 0 else np.zeros(3)
            tc = first_contact(p0 - ob.at(t0), vp - vo, R, min(dt, horizon - t0))
            if tc is not None:
                out.append((t0 + tc, j, i))
                break
    return sorted(out)


def plan_path(start, goal, obstacles: Sequence = (), *, spacing: float = 1.0,
              margin: float = 0.5, moving: Sequence[MovingSphere] = (),
              speed: float | None = None, uav_radius: float = 0.5,
              horizon: float | None = None, candidates: Sequence[str] = CANDIDATES,
              max_rounds: int = 12, max_steps: int | None = None) -> Path:
    """Plan from ``start`` to ``goal`` (m) around static ``obstacles`` and,
    with ``speed`` (m/s), around ``moving`` obstacles.

    Returns a :class:`Path`; with moving obstacles it has ``times`` (s),
    ``waits`` as ``(t_start, t_end, position)`` and ``conflicts``, one entry
    per predicted contact and the rule applied.
    """
    moving = list(moving)
    if not moving:
        return plan_static(start, goal, obstacles, spacing=spacing, margin=margin,
                           candidates=candidates, max_steps=max_steps)
    if speed is None or not (math.isfinite(speed) and speed > 0):
        raise PlanningError("moving obstacles need the vehicle's speed (m/s, > 0) to predict "
                            "collisions: pass speed=")
    rp = _positive(uav_radius, "uav_radius")
    static = list(obstacles)
    virtual: list = []
    forced: dict = {}
    holds: list = []                    # (waypoint index, duration) on the current path
    log = []
    for _ in range(max_rounds):
        path = plan_static(start, goal, static + virtual, spacing=spacing, margin=margin,
                           candidates=candidates, forced=forced, max_steps=max_steps)
        pts = path.waypoints
        hold_list = [h for h in holds if h[0] < len(pts) - 1]
        times = timestamps(pts, speed, hold_list)
        look = horizon if horizon is not None else times[-1] + 1.0
        found = _conflicts(pts, times, moving, rp, look)
        # a hold must itself be safe: the obstacle must not run into the hovering vehicle
        if not found:
            path.times = times
            path.waits = [(float(times[i]), float(times[i] + d), pts[i].tolist())
                          for i, d in hold_list if d > 0]
            path.conflicts = log
            path.choice = {(k if k < len(static) else f"v{k - len(static)}"): c
                           for k, c in path.choice.items()}
            return path
        tc, j, i = found[0]
        ob = moving[j]
        dt = times[i + 1] - times[i]
        heading = (pts[i + 1] - pts[i]) / dt if dt > 0 else np.zeros(3)
        vo = np.array(ob.velocity)
        cosang = float(heading @ vo) / max(np.linalg.norm(heading) * np.linalg.norm(vo), 1e-12)
        angle = math.degrees(math.acos(max(-1.0, min(1.0, cosang))))
        where = pts[i] + heading * (tc - times[i])
        if angle > 90.0:
            v = Sphere(tuple(where), rp + ob.radius)
            if v.inflated(margin).distance(np.asarray(start, float)) < 0 or \
                    v.inflated(margin).distance(np.asarray(goal, float)) < 0:
                angle_rule = "wait"          # too close to start or goal to turn away
            else:
                forced[len(static) + len(virtual)] = "beside"   # passed on the right
                virtual.append(v)
                log.append({"obstacle": j, "time": tc, "point": where.tolist(),
                            "angle_deg": angle, "rule": "turn right"})
                holds = []
                continue
        else:
            angle_rule = "wait"
        # wait at waypoint i (or earlier) for the shortest time that clears it
        log.append({"obstacle": j, "time": tc, "point": where.tolist(), "angle_deg": angle,
                    "rule": angle_rule})
        holds = _plan_wait(pts, speed, moving, rp, look, holds, i, j)
    raise PlanningError(f"conflicts with the moving obstacles remain after {max_rounds} rounds "
                        "of re-planning: lower the speed or widen the horizon")


def _plan_wait(pts, speed, moving, rp, look, holds, i, j, dt: float = 0.1,
               t_max: float = 600.0):
    """The holds after adding the shortest wait at a waypoint at or before
    ``i`` that removes the conflict with obstacle ``j`` (the hold itself must
    be safe from every obstacle); conflicts with the others are the next
    rounds' business."""
    for k in range(i, -1, -1):
        base = [h for h in holds if h[0] != k]
        extra = dict(holds).get(k, 0.0)
        d = extra
        while d <= t_max:
            trial = sorted(base + [(k, d)])
            times = timestamps(pts, speed, trial)
            left = [c for c in _conflicts(pts, times, moving, rp, look + d) if c[1] == j]
            if not left and _hold_safe(pts[k], times[k], d, moving, rp):
                return trial
            d += dt
    raise PlanningError("no wait at any waypoint before the conflict clears it")


def _hold_safe(p, t0, d, moving, rp) -> bool:
    for ob in moving:
        if first_contact(p - ob.at(t0), -np.array(ob.velocity), rp + ob.radius, d) is not None:
            return False
    return True
