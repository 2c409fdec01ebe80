"""Planner benchmark, in one run.

1. Median planning time per dissertation scenario (studies/scenarios).
2. Random scenarios with one sphere across the straight line: the path
   length over the geometric optimum (tangent, great-circle arc, tangent
   around the sphere grown by the margin), and the planning time.
3. Where the ``ompl`` package installs (PyPI), RRT* on the same random
   scenarios with the same time budget as our planner took, and with ten
   times that budget, side by side.

Run: ``.venv/bin/python studies/benchmarks/planner.py [--n 50]``
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np

from toolbox.navigation import Sphere, plan_path
from toolbox.navigation.geometry import shortest_length_around_sphere
from toolbox.navigation.scenario import load_scenario
from toolbox.navigation.study import random_sphere_scenarios

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def rrt_star(P, G, C, Rg, budget):
    from ompl import base as ob, geometric as og, util as ou

    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    space = ob.RealVectorStateSpace(3)
    lo = np.minimum(P, G) - 3 * Rg - 5
    hi = np.maximum(P, G) + 3 * Rg + 5
    b = ob.RealVectorBounds(3)
    for i in range(3):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(hi[i]))
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    c0, c1, c2, r2 = float(C[0]), float(C[1]), float(C[2]), Rg * Rg
    ss.setStateValidityChecker(lambda s: (s[0] - c0) ** 2 + (s[1] - c1) ** 2
                               + (s[2] - c2) ** 2 > r2)
    start, goal = space.allocState(), space.allocState()
    for i in range(3):
        start[i], goal[i] = float(P[i]), float(G[i])
    ss.setStartAndGoalStates(start, goal)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(0.002)
    ss.setPlanner(og.RRTstar(si))
    ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    ss.solve(budget)
    if not ss.haveExactSolutionPath():
        return math.nan
    return ss.getSolutionPath().length()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print("dissertation scenarios: median planning time of", args.repeats, "runs")
    for f in sorted(SCENARIOS.glob("*.toml")):
        sc = load_scenario(f)
        for i, s in enumerate(sc.starts):
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                p = plan_path(s, sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                              moving=sc.moving, speed=sc.speed, uav_radius=sc.uav_radius)
                times.append(time.perf_counter() - t0)
            print(f"  {sc.name:8s} start {i}: {1e3 * statistics.median(times):7.1f} ms, "
                  f"length {p.length:6.2f} m, choice {p.choice or '-'}")
    cases = random_sphere_scenarios(args.n)
    ratios, times = [], []
    for P, G, C, R, m in cases:
        t0 = time.perf_counter()
        p = plan_path(P, G, [Sphere(tuple(C), R)], spacing=1.0, margin=m)
        times.append(time.perf_counter() - t0)
        ratios.append(p.length / shortest_length_around_sphere(P, G, C, R + m))
    r = np.array(ratios)
    print(f"\n{len(cases)} random sphere scenarios, length / geometric optimum:")
    print(f"  limit-cycle planner: mean {r.mean():.4f}, max {r.max():.4f} "
          f"(targets 1.10 and 1.25), median time {1e3 * statistics.median(times):.1f} ms")
    try:
        import ompl  # noqa: F401
    except ImportError:
        print("  ompl is not installed: no RRT* comparison")
        return
    for factor in (1, 10):
        rr = []
        for (P, G, C, R, m), t in zip(cases, times):
            L = rrt_star(P, G, C, R + m, max(0.01, factor * t))
            rr.append(L / shortest_length_around_sphere(P, G, C, R + m))
        rr = np.array(rr)
        ok = np.isfinite(rr)
        print(f"  OMPL RRT*, {factor:2d}x our time: mean {np.nanmean(rr):.4f}, max "
              f"{np.nanmax(rr):.4f}, solved {ok.sum()}/{len(rr)}")


if __name__ == "__main__":
    main()
