"""Fit the building of Figs. 2.11, 2.12 and 4.11 to the dissertation's numbers.

The dissertation gives the start (15, 35, 60) m, the goal (90, 55, 70) m
and the lengths of the two candidate paths around the building, 82.43 m
over and 89.1 m beside (Sec. 2.6), but not the building. Its cover is a
cylinder and a sphere (Fig. 2.7(b), ``Box.covering(style="sphere+cylinder")``)
grown by the 2 m margin. This script searches the box (centre across the
line, footprint, roof height) so that the planner's two candidates come out
at the published lengths, and so that the straight lines from the three
starts of Fig. 2.12 all meet the cover (the dissertation's three paths all
go round it). It prints the box to put in the scenario files.

Run: ``.venv/bin/python studies/fit_fig2_11.py``
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from toolbox.navigation import plan_path
from toolbox.navigation.geometry import Box

START, GOAL = np.array([15.0, 35.0, 60.0]), np.array([90.0, 55.0, 70.0])
STARTS = [START, np.array([30.0, 25.0, 40.0]), np.array([20.0, 65.0, 20.0])]
OVER, BESIDE = 82.43, 89.1          # m, Sec. 2.6
MARGIN = 2.0                         # m, the scenarios' margin


def building(x):
    """The box of parameters x: centre (x, y), half footprint (a, b), roof height."""
    cx, cy, a, b, h = x
    return Box((cx - a, cy - b, 0.0), (cx + a, cy + b, h))


def candidates(box):
    shapes = list(box.covering(0.0, "sphere+cylinder"))
    p = plan_path(START, GOAL, shapes, spacing=1.0, margin=MARGIN,
                  candidates=("over", "beside"))
    first = min(p.candidates)                 # the first obstacle met decides
    return p.candidates[first], shapes


def misses(shapes):
    """How many of the three starts' straight lines miss the grown cover,
    and how many starts (or the goal) lie inside it (each counts ten)."""
    grown = [s.inflated(MARGIN) for s in shapes]
    inside = sum(any(g.distance(q) < 0.5 for g in grown) for q in STARTS + [GOAL])
    return sum(all(g.segment_hit(s, GOAL) is None for g in grown) for s in STARTS) + 10 * inside


def cost(x):
    if x[2] <= 1 or x[3] <= 1 or x[4] <= 5:
        return 1e6
    try:
        c, shapes = candidates(building(x))
    except Exception:
        return 1e6
    if "over" not in c or "beside" not in c:
        return 1e6
    err = ((c["over"] - OVER) / OVER) ** 2 + ((c["beside"] - BESIDE) / BESIDE) ** 2
    return err + 0.01 * misses(shapes)


def starts_clear(shapes):
    return misses(shapes) == 0


def main():
    x0 = np.array([52.5, 45.0, 7.5, 10.0, 50.0])
    best = minimize(cost, x0, method="Nelder-Mead",
                    options={"maxfev": 400, "xatol": 1e-3, "fatol": 1e-10,
                             "initial_simplex": np.vstack([x0, x0 + np.diag([3.0, 3.0, 2.0,
                                                                              2.0, 5.0])])})
    box = building(best.x)
    c, shapes = candidates(box)
    print(f"box lo = {[round(float(v), 2) for v in box.lo]}, hi = {[round(float(v), 2) for v in box.hi]}")
    print(f"over {c['over']:.2f} m (published {OVER}), beside {c['beside']:.2f} m "
          f"(published {BESIDE}); starts whose line misses the cover: {misses(shapes)}")


if __name__ == "__main__":
    main()
