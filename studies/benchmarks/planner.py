"""Planner benchmark, in one run.

1. Median planning time per dissertation scenario (studies/scenarios).
2. Random scenarios with one sphere across the straight line: the path
   length over the geometric optimum (tangent, great-circle arc, tangent
   around the sphere grown by the margin), and the planning time.
3. Where the ``ompl`` package installs (PyPI), RRT* on the same random
   scenarios with the same time budget as our planner took, and with ten
   times that budget, side by side.
4. Scale: time per plan against the number of obstacles, for spheres in a
   row on the straight line (1 to 10) and for random fields of 1,000 to
   10,000 spheres (radius 1-3 m) between start and goal.

Run: ``.venv/bin/python studies/benchmarks/planner.py [--n 50]``
"""
from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

import numpy as np
from targets import target

from toolbox.navigation import Sphere, plan_path
from toolbox.navigation.geometry import shortest_length_around_sphere
from toolbox.navigation.scenario import load_scenario
from toolbox.navigation.study import random_field, random_sphere_scenarios

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def rrt_star(P, G, C, Rg, budget):
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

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


def scale() -> None:
    print("\nscale: spheres of radius 5 m in a row, 36 m apart, on the straight line")
    for n in (1, 2, 3, 4, 5, 10):
        obs = [Sphere((36.0 * (k + 1), 0.0, 10.0), 5.0) for k in range(n)]
        t0 = time.perf_counter()
        p = plan_path((0.0, 0.0, 10.0), (36.0 * (n + 1), 0.0, 10.0), obs, spacing=1.0,
                      margin=0.5)
        print(f"  {n:2d} spheres: {time.perf_counter() - t0:6.2f} s, {len(p.choice)} avoided")
    row = [Sphere((20.0 * (k + 1), 0.0, 10.0), 3.0) for k in range(10)]
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan_path((0.0, 0.0, 10.0), (220.0, 0.0, 10.0), row, spacing=1.0, margin=0.5)
        times.append(time.perf_counter() - t0)
    one = [Sphere((20.0, 0.0, 10.0), 3.0)]
    t0 = time.perf_counter()
    plan_path((0.0, 0.0, 10.0), (220.0, 0.0, 10.0), one, spacing=1.0, margin=0.5)
    t_one = time.perf_counter() - t0
    print(f"  ten spheres of 3 m, 20 m apart, in a row: {statistics.median(times):6.2f} s "
          f"(one of them alone {t_one:.3f} s)")
    target("planning ten spheres in a row (3 m, 20 m apart, margin 0.5 m)",
           statistics.median(times), "s", at_most=1.0,
           peer=f"the same planner on one of them {t_one:.3f} s")
    print("scale: random spheres (radius 1-3 m), median of 3 fields")
    for n, size in ((1000, (120, 120, 60)), (3000, (300, 300, 100)), (10000, (300, 300, 100))):
        ts, met = [], []
        for seed in range(3):
            P, G, obs = random_field(n, seed, size)
            t0 = time.perf_counter()
            p = plan_path(P, G, obs, spacing=1.0, margin=0.5)
            ts.append(time.perf_counter() - t0)
            met.append(len(p.choice))
        print(f"  {n:5d} obstacles in {size} m: {statistics.median(ts):6.2f} s per plan "
              f"(max {max(ts):.2f}), {statistics.median(met):.0f} avoided")
        if n == 1000:
            t_1000 = statistics.median(ts)
        if n == 10000:
            target("planning through 10,000 random spheres (median of 3 fields)",
                   statistics.median(ts), "s", at_most=5.0,
                   peer=f"the same planner on 1,000 spheres {t_1000:.2f} s")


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
    scale()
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
    target(f"path length / geometric optimum, mean of {len(cases)} sphere scenarios",
           r.mean(), "x", at_most=1.10, peer="the optimum itself (RRT* below, when installed)")
    target(f"path length / geometric optimum, worst of {len(cases)} sphere scenarios",
           r.max(), "x", at_most=1.25, peer="the optimum itself (RRT* below, when installed)")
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
