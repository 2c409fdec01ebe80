"""Speed of the general fuzzy engine against pyfuzzylite, of the fuzzy
module and of the nine-module controller step, against scikit-fuzzy's
ControlSystemSimulation on the same rule base, in one run.

The general engine (first part), on ``studies/loops/motor_gauss.fis`` (a
2-input Mamdani, Gaussian sets, 3 x 3 rules, exact centroid): evaluations
per second in numpy batches in each mode, against pyfuzzylite 7 on the same
file (its own evaluation, one point at a time; its mode is "fuzzylite");
and the DC motor loop of ``studies/loops/dcmotor_fis.toml`` with that FIS
as its controller, fused and compiled, in times real time, against a plain
Python loop calling pyfuzzylite at the controller's 100 Hz (its fuzzy
calls alone; the motor costs it nothing here). Targets: at least 1e6
evaluations per second at exact centroid, and the fused loop at least 1,000
times real time.

Prints (medians of repeats): one scalar module evaluation (a scalar call,
which goes through the module's CasADi form with preallocated buffers; the
bare buffer call; and the numpy path on one pair), the cost per pair in a batch of 10,000, one full nine-module
control step (the controller block's output and advance), and
scikit-fuzzy's cost per evaluation; and the CasADi form from the active
sets against the one over all 49 rules (instructions, per call, per pair in
a mapped batch). Targets: scalar evaluation at least 1000
times faster than scikit-fuzzy; a full control step in at most 50 us.

Run: ``.venv/bin/python studies/benchmarks/fuzzy_speed.py``
"""
from __future__ import annotations

import statistics
import time

import casadi as ca
import numpy as np
from targets import target

from toolbox.control.fuzzy import _uniform_centroid_parts, seed_module
from toolbox.control.fuzzy_controller import FuzzyController
from toolbox.control.fuzzy_reference import skfuzzy_seed_simulation


def per_call(f, n, repeats=5):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        out.append((time.perf_counter() - t0) / n)
    return statistics.median(out)


def general_engine() -> None:
    import tempfile
    from pathlib import Path

    import fuzzylite as fl

    from toolbox.analysis.loop_studies import run_loop
    from toolbox.control.fuzzy import FuzzySystem
    from toolbox.loops import load_loop

    loops = Path(__file__).resolve().parents[1] / "loops"
    system = FuzzySystem.from_file(loops / "motor_gauss.fis")
    rng = np.random.default_rng(2)
    X = list(rng.uniform(-1, 1, (2, 100_000)))
    rate = {m: 1 / (per_call(lambda: system.evaluate(X, m), 3, repeats=5) / len(X[0]))
            for m in ("exact", "matlab", "fuzzylite")}
    with tempfile.TemporaryDirectory() as tmp:
        system.to_file(Path(tmp) / "g.fll")
        eng = fl.FllImporter().from_file(str(Path(tmp) / "g.fll"))
    pts = iter(rng.uniform(-1, 1, (10_000, 2)))

    def pyfl():
        e, de = next(pts)
        eng.restart()
        eng.input_variables[0].value, eng.input_variables[1].value = e, de
        eng.process()

    t_fl = per_call(pyfl, 100, repeats=5)
    print("general engine: motor_gauss.fis (Mamdani, Gaussian sets, 3 x 3 rules), median of "
          "repeats")
    print(f"  pyfuzzylite 7, one point               {t_fl * 1e3:10.3f} ms / evaluation")
    for m, r in rate.items():
        print(f"  toolbox {m:9s} numpy batch 100,000  {r:12,.0f} evaluations/s   "
              f"x{r * t_fl:,.0f} pyfuzzylite")
    ok = target("fuzzy engine, exact centroid, numpy batch (motor_gauss.fis)", rate["exact"],
                "evaluations/s", at_least=1e6,
                peer=f"pyfuzzylite {1 / t_fl:,.0f} evaluations/s")
    print(f"  target >= 1e6 evaluations/s at exact centroid: "
          f"{'met' if ok else 'NOT met'} ({rate['exact']:,.0f}/s)")
    loop = load_loop(loops / "dcmotor_fis.toml")
    run_loop(loop, "gauss")                 # the compiled loop built once, then cached
    rtf = {}
    for d in (5.0, 200.0):
        loop.duration = d
        walls = [run_loop(loop, "gauss").wall_s for _ in range(5)]
        rtf[d] = (d, statistics.median(walls))
    (d1, w1), (d2, w2) = rtf[5.0], rtf[200.0]
    marginal = (d2 - d1) / (w2 - w1)
    py_rtf = 1 / (100 * t_fl)            # 100 fuzzy calls per simulated second
    print("  DC motor loop, controller motor_gauss.fis, fused (1 ms plant step, 100 Hz FIS)")
    print(f"    a 5 s step, whole run                {d1 / w1:10,.0f} x real time  "
          f"({w1 * 1e3:.1f} ms: the run's set-up, the fused graph, is most of it)")
    print(f"    a 200 s run                          {d2 / w2:10,.0f} x real time")
    print(f"    per simulated second (200 s - 5 s)   {marginal:10,.0f} x real time   "
          f"x{marginal / py_rtf:,.0f} a loop calling pyfuzzylite ({py_rtf:.2f} x)")
    ok = target("DC motor loop with a FIS controller, fused, per simulated second", marginal,
                "x real time", at_least=1000,
                peer=f"a loop calling pyfuzzylite {py_rtf:.2f} x real time")
    print(f"  target >= 1,000 x real time (the fused loop's rate): "
          f"{'met' if ok else 'NOT met'}; a 5 s step pays a fixed set-up of "
          f"{(w1 - d1 / marginal) * 1e3:.1f} ms")


def main() -> None:
    general_engine()
    mod = seed_module()
    rng = np.random.default_rng(1)
    e, de = rng.uniform(-1, 1, 2)
    t_scalar = per_call(lambda: mod(e, de), 20000)
    t_numpy = per_call(lambda: mod(np.array([e]), np.array([de])), 2000)
    es, ds = ca.SX.sym("e"), ca.SX.sym("de")
    t_form, n_ins, keep = {}, {}, []
    for form in ("active", "full"):
        f = ca.Function("fz", [es, ds], [mod.casadi(es, ds, form=form)])
        buf, ev = f.buffer()
        a, b, r = np.array([e]), np.array([de]), np.zeros(1)
        buf.set_arg(0, memoryview(a))
        buf.set_arg(1, memoryview(b))
        buf.set_res(0, memoryview(r))
        keep.append((buf, a, b, r))
        t_form[form] = per_call(ev, 20000)
        n_ins[form] = f.n_instructions()
        # the compiled loop's view: one call over a batch (map), per pair
        fm = f.map(10_000)
        E, D = rng.uniform(-1.2, 1.2, (2, 10_000))
        t_form[form + "_map"] = per_call(lambda: fm(E, D), 20) / len(E)
    t_casadi = t_form["active"]
    E, D = rng.uniform(-1.2, 1.2, (2, 10_000))
    t_batch = per_call(lambda: mod(E, D), 20) / len(E)
    t_all = per_call(lambda: _uniform_centroid_parts(mod.strengths(E, D), *mod._uniform, np),
                     5) / len(E)
    u = {"ref": np.array([2.0, 3.0, 10.0]), "yaw_ref": 0.0, "pos": np.zeros(3),
         "vel": np.zeros(3), "att": np.zeros(3), "rates": np.zeros(3)}
    t_step = {}
    for jit in (False, True):
        ctrl = FuzzyController("ctrl", jit=jit)
        ctrl.start(0.0)

        def control_step():
            ctrl._output(0.0, u)
            ctrl._advance(0.0, 0.01, u)

        control_step()
        t_step[jit] = per_call(control_step, 5000)
    sim = skfuzzy_seed_simulation(n_in=2001, n_out=2001, cache=False)
    pairs = iter(rng.uniform(-1, 1, (1000, 2)))

    def sk():
        sim.input["e"], sim.input["de"] = next(pairs)
        sim.compute()

    t_sk = per_call(sk, 10, repeats=3)
    print("fuzzy module (Table 4.1, 7 sets), median of repeats")
    print(f"  scikit-fuzzy ControlSystemSimulation   {t_sk * 1e3:10.2f} ms / evaluation")
    print(f"  toolbox, scalar call (module(e, de))   {t_scalar * 1e6:10.2f} us   "
          f"x{t_sk / t_scalar:,.0f} faster")
    print(f"  toolbox, bare CasADi buffer            {t_casadi * 1e6:10.2f} us   "
          f"x{t_sk / t_casadi:,.0f} faster")
    print(f"  toolbox, numpy path, one pair          {t_numpy * 1e6:10.2f} us   "
          f"x{t_sk / t_numpy:,.0f} faster")
    print(f"  toolbox, batch of 10,000 (numpy)       {t_batch * 1e6:10.3f} us / pair   "
          f"(active sets; all 49 rules: {t_all * 1e6:.3f} us, x{t_all / t_batch:.1f})")
    print("  CasADi form, active sets against all 49 rules (the exact centroid either way)")
    for form in ("active", "full"):
        print(f"    {form:6s}: {n_ins[form]:4d} instructions, buffer call "
              f"{t_form[form] * 1e6:6.3f} us, batch (map) {t_form[form + '_map'] * 1e9:7.1f} ns"
              " / pair")
    print(f"    ratio full / active: buffer x{t_form['full'] / t_form['active']:.2f}, batch "
          f"x{t_form['full_map'] / t_form['active_map']:.2f}")
    print(f"  nine-module control step (block)       {t_step[False] * 1e6:10.2f} us   "
          f"(target <= 50 us)")
    target("nine-module fuzzy control step, as a block", t_step[False] * 1e6, "us",
           at_most=50, peer=f"scikit-fuzzy one module {t_sk * 1e6:,.0f} us")
    print(f"  nine-module control step, JIT          {t_step[True] * 1e6:10.2f} us")


if __name__ == "__main__":
    main()
