"""The extended limit-cycle method of Sec. 2.3 (Fig. 2.3), the method the
dissertation's ray-tracing planner improves on.

The 2D limit-cycle method (:func:`toolbox.navigation.plan_2d`) plans in the
horizontal plane around every obstacle's horizontal cross-section taken at
its widest (a sphere's equator, a cylinder's disc, a capsule's shadow), as
if the obstacles were infinitely tall; the altitude follows the angle Psi
of Fig. 2.3: from the current point A, with B the goal's horizontal position
at A's altitude and C the goal, ``tan Psi = BC / AB``, so each horizontal
step of length h climbs (or descends) ``h tan Psi``. The path therefore
always goes round the side of an obstacle, at whatever height the line from
start to goal happens to have there (the drawbacks of Sec. 2.4, Figs. 2.4
and 2.5), even when going over it would be far shorter.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from toolbox.navigation.geometry import Capsule, Cylinder, Sphere
from toolbox.navigation.limit_cycle import PlanningError, plan_2d, point
from toolbox.navigation.planner import Path, path_clearance

__all__ = ["plan_extended", "horizontal_circle"]


def horizontal_circle(shape) -> tuple:
    """``(centre (2,), radius)`` of a shape's widest horizontal cross-section."""
    if isinstance(shape, Sphere):
        return np.array(shape.center[:2]), shape.radius
    if isinstance(shape, Cylinder):
        return np.array(shape.base_center[:2]), shape.radius
    if isinstance(shape, Capsule):
        a, b = np.array(shape.p0[:2]), np.array(shape.p1[:2])
        return (a + b) / 2, float(np.linalg.norm(b - a)) / 2 + shape.radius
    raise PlanningError(f"plan_extended: no horizontal cross-section for a "
                        f"{type(shape).__name__}: use spheres, cylinders or capsules")


def plan_extended(start, goal, obstacles: Sequence = (), *, spacing: float = 1.0,
                  margin: float = 0.5, max_steps: int | None = None) -> Path:
    """Plan from ``start`` to ``goal`` (m) by the extended limit-cycle method
    (module docs); ``spacing`` is the horizontal step (m), ``margin`` the
    safety margin (m) added to every cross-section."""
    wall = time.perf_counter()
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    for name, q in (("start", start), ("goal", goal)):
        if q.shape != (3,) or not np.all(np.isfinite(q)):
            raise PlanningError(f"the {name} must be three finite coordinates in m, got "
                                f"{point(q) if np.size(q) else 'nothing'}")
    obstacles = list(obstacles)
    circles = [horizontal_circle(ob) for ob in obstacles]
    for k, (c, r) in enumerate(circles):
        for name, q in (("start", start), ("goal", goal)):
            if np.linalg.norm(q[:2] - c) < r + margin:
                raise PlanningError(
                    f"the extended method cannot go round obstacle {k} "
                    f"({type(obstacles[k]).__name__}): its widest horizontal section, with the "
                    f"{margin:g} m margin a circle of radius {r + margin:.2f} m about "
                    f"({c[0]:.2f}, {c[1]:.2f}), holds the {name} "
                    f"({q[0]:.2f}, {q[1]:.2f}); the method treats every obstacle as that "
                    "circle, infinitely tall")
    if np.linalg.norm(goal[:2] - start[:2]) < 1e-9:
        raise PlanningError("plan_extended: start and goal are on one vertical line; the "
                            "extended limit-cycle method plans in the horizontal plane")
    flat = plan_2d(start[:2], goal[:2], circles, spacing=spacing, margin=margin,
                   max_steps=max_steps)
    xy = flat.waypoints
    z = [float(start[2])]
    for a, b in zip(xy[:-1], xy[1:]):
        h = float(np.linalg.norm(b - a))
        AB = float(np.linalg.norm(goal[:2] - a))        # A to B, the goal at A's altitude
        BC = float(goal[2] - z[-1])                      # B to C, signed (climb or descend)
        tan_psi = BC / AB if AB > 1e-12 else 0.0
        z.append(z[-1] + h * tan_psi)
    wp = np.column_stack([xy, z])
    wp[-1] = goal
    path = Path(wp, {k: sense for k, sense in flat.avoided})
    path.clearance = path_clearance(wp, obstacles) if obstacles else math.inf
    path.planning_time = time.perf_counter() - wall
    return path
