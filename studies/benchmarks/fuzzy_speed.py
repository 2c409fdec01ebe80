"""Speed of the fuzzy module and of the nine-module controller step, against
scikit-fuzzy's ControlSystemSimulation on the same rule base, in one run.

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


def main() -> None:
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
    print(f"  nine-module control step, JIT          {t_step[True] * 1e6:10.2f} us")


if __name__ == "__main__":
    main()
