"""CVode's accuracy, the toolbox's against FMPy's, at the same tolerance.

Four model-exchange FMUs built from the toolbox's stand-ins for the
Reference FMUs of those names (``toolbox/fmi/examples/standalone``):
Dahlquist (x' = -x), Van der Pol (mu = 1), the bouncing ball (a state
event at every impact) and Robertson's stiff kinetics. Each runs over its
default experiment through ``toolbox.fmi.simulate.simulate_fmu(...,
solver="cvode", rtol=...)`` and through ``fmpy.simulate_fmu(...,
solver="CVode", relative_tolerance=...)``, recorded at the default
experiment's step; both are compared with a reference that is neither:
the analytic solution (Dahlquist, the bouncing ball's parabolas between
impacts), or SciPy's Radau at rtol 1e-12, atol 1e-14 on the same
equations (Van der Pol, Robertson). The error is the largest absolute
difference over the recorded points of every state.

    .venv/bin/python studies/benchmarks/cvode_accuracy.py [--rtol 1e-6]

Prints one row per FMU: both errors, their ratio (ours / FMPy's: at most
1 means at least as accurate), and how often each solver was
re-initialised (the toolbox's count: the start and every event; FMPy's
is the same). Both take FMPy's longest step, a fiftieth of the run.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile

import fmpy
import numpy as np
from scipy.integrate import solve_ivp

from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import build_standalone

CASES = {   # name -> (states, the reference's f or the analytic solution)
    "dahlquist": ("x",),
    "vanderpol": ("x0", "x1"),
    "bouncing_ball": ("h", "v"),
    "roberts": ("r1", "r2", "r3"),
}


def vdp(t, x, mu=1.0):
    return [x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]]


def robertson(t, r):
    return [-0.04 * r[0] + 1e4 * r[1] * r[2],
            0.04 * r[0] - 1e4 * r[1] * r[2] - 3e7 * r[1] ** 2,
            3e7 * r[1] ** 2]


def bouncing(t, h0=1.0, g=9.81, e=0.7, v_min=0.1):
    """The ball's height and velocity at the times ``t`` (s): free fall from
    ``h0``, each impact reversing the velocity times ``e``, at rest once the
    rebound is slower than ``v_min`` (the stand-in's rules)."""
    h, v = np.zeros_like(t), np.zeros_like(t)
    t_imp = math.sqrt(2 * h0 / g)
    first = t < t_imp
    h[first], v[first] = h0 - 0.5 * g * t[first] ** 2, -g * t[first]
    vr = e * g * t_imp
    while vr >= v_min:
        t_next = t_imp + 2 * vr / g
        seg = (t >= t_imp) & (t < t_next)
        s = t[seg] - t_imp
        h[seg], v[seg] = vr * s - 0.5 * g * s ** 2, vr - g * s
        t_imp, vr = t_next, e * vr
    return np.stack([h, v], axis=1)


def reference(name, t):
    if name == "dahlquist":
        return np.exp(-t)[:, None]
    if name == "bouncing_ball":
        return bouncing(t)
    f, x0 = (vdp, [2.0, 0.0]) if name == "vanderpol" else (robertson, [1.0, 0.0, 0.0])
    sol = solve_ivp(f, (t[0], t[-1]), x0, method="Radau", t_eval=t, rtol=1e-12, atol=1e-14)
    return sol.y.T


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rtol", type=float, default=1e-6)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, states in CASES.items():
            path = build_standalone(name, tmp, 2)
            md = fmpy.read_model_description(str(path))
            de = md.defaultExperiment
            stop, h = float(de.stopTime), float(de.stepSize)
            n = int(round(stop / h))
            t = np.arange(n + 1) * h
            ref = reference(name, t)
            fm = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode",
                                   relative_tolerance=args.rtol, stop_time=stop,
                                   output_interval=h, output=list(states))
            # FMPy records an event's time twice (before and after): keep its last row
            keep = [np.flatnonzero(np.isclose(fm["time"], tk, rtol=0, atol=1e-9 * h))[-1]
                    for tk in t]
            fmpy_x = np.stack([fm[s][keep] for s in states], axis=1)
            from toolbox.core import Diagram, Master

            blk = FmuBlock(str(path), "fmu", interface="me", solver="cvode", rtol=args.rtol,
                           max_step=stop / 50)
            try:
                d = Diagram("one")
                d.add(blk)
                res = Master(d, h).run(stop)
                resets = blk._cvode.resets
            finally:
                blk.close()
            ours = np.stack([np.asarray(res[f"fmu.{s}"], float) for s in states], axis=1)
            e_ours = float(np.max(np.abs(ours - ref)))
            e_fmpy = float(np.max(np.abs(fmpy_x - ref)))
            apart = float(np.max(np.abs(ours - fmpy_x)))
            rows.append((name, e_ours, e_fmpy, e_ours / e_fmpy if e_fmpy else math.inf, resets,
                         apart))
    print(f"CVode at rtol {args.rtol:g} against the analytic / Radau 1e-12 reference "
          "(largest absolute error over the recorded points)")
    print(f"{'FMU':<14} {'toolbox':>10} {'FMPy':>10} {'ratio':>9} {'apart':>9} "
          f"{'re-inits':>9}  verdict")
    worst = 0.0
    for name, a, b, r, n, apart in rows:
        worst = max(worst, r)
        print(f"{name:<14} {a:10.3g} {b:10.3g} {r:9.6f} {apart:9.2g} {n:9d}  "
              + ("met (at least as accurate, to rounding)" if r <= 1 + 1e-6 else "not met"))
        from targets import target  # here: the tests import this file as a module

        target(f"CVode error / FMPy's CVode error, {name}, rtol {args.rtol:g}", r, "x",
               at_most=1 + 1e-6, peer=f"FMPy's error {b:.3g}")
    print("ratio: ours / FMPy's; apart: the largest difference between the two runs; "
          "met: a ratio of at most 1 + 1e-6")
    return 0 if worst <= 1 + 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
