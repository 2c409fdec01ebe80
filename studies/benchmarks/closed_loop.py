"""Closed-loop speed: the same 3D step response (controller at 100 Hz, the
quad-rotor's RK4 at 1 kHz: master step 10 ms, 10 sub-steps) through

(a) the master block by block (the blocks JIT-compiled),
(b) the fused loop (one compiled function for controller and plant),
(c) a batch of 1,000 flights of the fused loop (CasADi map, 2 threads),

in microseconds per 10 ms control step and as a real-time factor, for the
fuzzy, PID and LQR controllers; then the Monte Carlo study of 1,000
flights per controller (fuzzy, PID, LQR: 3,000 flights of 15 s) on the
machine's cores, compile time included once; and the peer figure: RotorPy's
hover-to-point flight (its Multirotor, SE3 controller and a hover
trajectory, at its default 100 Hz), timed in this same run when
``rotorpy`` is installed (``make bench`` installs it).

Then a plant FMU (the exported quad-rotor) under the fuzzy controller:
block by block, the master's Python loop with the fused group, and the
compiled executor (``toolbox.core.compiled``: the FMU and the group in C),
and a Monte Carlo of ``--flights`` flights over the plant FMU on two
threads (``toolbox.core.master.run_batch``).

The floor beside them: the quad-rotor alone fused under its hover thrust
(its 10 RK4 sub-steps per 10 ms step), its SX instructions per step and
their cost; each loop's instruction count at that cost is the fastest its
arithmetic allows (``FusedLoop.instructions``).

Targets (this 2-core machine): fused loop real-time factor >= 3,000;
3,000 Monte Carlo flights <= 30 s; the plant FMU with the fuzzy controller
compiled >= 1,000. Medians of repeats; the machine is shared.

Run: ``.venv/bin/python studies/benchmarks/closed_loop.py [--repeats 5] [--flights 1000]``
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
from targets import target

from toolbox.analysis.studies import Case, build_case
from toolbox.core import Diagram, Master
from toolbox.core.fused_loop import FusedLoop
from toolbox.core.library import Constant
from toolbox.plants import CasadiBlock

STOP, STEP = 15.0, 0.01


def _diagram(controller: str, jit: bool):
    d, *_ = build_case(Case(controller, "xyz", 10.0, stop=STOP, step=STEP))
    if jit:                                     # the unfused blocks compiled, as a mission has them
        from toolbox.control import make_controller
        from toolbox.plants import CasadiBlock

        for q in ("ctrl", "plant"):
            blk = d.blocks[q]
            new = make_controller(controller, jit=True) if q == "ctrl" else \
                CasadiBlock(blk.model, "plant", substeps=blk.substeps, jit=True)
            d.blocks[q] = new
    return d


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def plant_alone(repeats: int) -> tuple[float, int]:
    """The floor of every fused flight: the quad-rotor alone (10 RK4 steps
    of 1 ms per 10 ms step) fused under its hover thrust, in us per step,
    and its SX instructions per step."""
    from toolbox.plants import hover, model_kind

    model = model_kind("quadrotor").build()
    d = Diagram("plant_alone")
    d.add(Constant("F", hover(model)[1], unit="N"), CasadiBlock(model, "plant", substeps=10))
    d.connect("F.y", "plant.F")
    m = Master(d, STEP)
    m.run(STOP)
    t = _median_time(lambda: m.run(STOP), repeats)
    return 1e6 * t / round(STOP / STEP), FusedLoop.of(d, STEP).instructions()


def rotorpy_rtf(repeats: int) -> float | None:
    try:
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.hover_traj import HoverTraj
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None

    def fly():
        env = Environment(vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
                          trajectory=HoverTraj(x0=np.array([1.0, 1.0, 1.0])), sim_rate=100)
        env.run(t_final=STOP, use_mocap=False, terminate=False, plot=False,
                animate_bool=False, verbose=False)

    return STOP / _median_time(fly, repeats)


def _fmu_diagram(controller: str = "fuzzy"):
    """The exported quad-rotor FMU (FMI 2.0 co-simulation, 10 RK4 steps of
    1 ms per 10 ms) under ``controller``, with a constant reference."""
    from toolbox.control import make_controller
    from toolbox.core import closed_loop
    from toolbox.core.library import Constant
    from toolbox.plants import make_plant, model_kind

    kind = model_kind("quadrotor")
    return closed_loop("fmu_loop", make_plant("fmu", kind.build(), substeps=10, step=STEP),
                       make_controller(controller), measure={s: s for s in kind.measured},
                       actuate={i: i for i in kind.inputs},
                       inputs={"ctrl.ref": Constant("ref", np.array([2.0, 3.0, 10.0]),
                                                    unit="m")})


def fmu_plant(args, peer_text: str) -> None:
    """A plant FMU under the fuzzy controller: block by block, the master's
    Python loop with the fused group, and the compiled executor (FMU and
    group in C); then a Monte Carlo of ``--flights`` flights over the plant
    FMU (the mass drawn in +-20 %) on two threads, wall time."""
    from toolbox.core.master import Master as _M
    from toolbox.core.master import run_batch

    steps = round(STOP / STEP)
    d = _fmu_diagram()
    plain = Master(d, STEP, fuse=False)
    comp = Master(d, STEP, fuse=True)
    comp.run(STOP)
    orig = _M._compiled_loop
    _M._compiled_loop = lambda self, *a, **k: None      # the Python loop, the group kept
    try:
        group = Master(d, STEP, fuse=True)
        group.run(STOP)
        t_g = _median_time(lambda: group.run(STOP), args.repeats)
    finally:
        _M._compiled_loop = orig
    t_p = _median_time(lambda: plain.run(STOP), args.repeats)
    t_c = _median_time(lambda: comp.run(STOP), args.repeats)
    assert comp.run(STOP).meta["executor"] == "compiled"
    print(f"\nplant FMU (the exported quad-rotor, FMI 2.0) with the fuzzy controller, "
          f"{STOP:g} s: us per 10 ms step, real-time factor (target >= 1,000 compiled)")
    for label, t in (("block by block", t_p), ("Python loop, fused group", t_g),
                     ("compiled executor", t_c)):
        print(f"  {label:<26} {1e6 * t / steps:8.2f} us   RTF {STOP / t:8.0f}")
    target("plant FMU under the fuzzy controller, compiled executor", STOP / t_c,
           "x real time", at_least=1000, peer=f"block by block {STOP / t_p:.0f} x")
    rng = np.random.default_rng(3)
    settings = [{"plant.m": 0.65 * f} for f in rng.uniform(0.8, 1.2, args.flights)]
    t0 = time.perf_counter()
    res = run_batch(_fmu_diagram, settings, STOP, STEP, threads=2, record=["plant.pos"])
    wall = time.perf_counter() - t0
    ok = sum(1 for r in res if not isinstance(r, Exception)
             and np.all(np.abs(r["plant.pos"][-1] - (2.0, 3.0, 10.0)) < 0.1))
    print(f"  Monte Carlo over the plant FMU: {args.flights} flights of {STOP:g} s on 2 threads "
          f"in {wall:.1f} s wall ({args.flights * STOP / wall:.0f}x real time), "
          f"{ok} within 0.1 m of the target at the end")
    target("Monte Carlo over the plant FMU, wall per 5 s flight (2 threads)",
           1e3 * wall / args.flights * 5.0 / STOP, "ms", at_most=5.0,
           peer=f"one flight block by block {1e3 * t_p * 5.0 / STOP:.0f} ms per 5 s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--flights", type=int, default=1000)
    args = ap.parse_args()
    steps = round(STOP / STEP)
    print(f"3D step (2, 3, 10) m, {STOP:g} s: {steps} control steps of 10 ms "
          f"(plant RK4 at 1 kHz); median of {args.repeats}")
    print(f"{'controller':<10} {'master us/step':>15} {'fused us/step':>14} "
          f"{'batch us/flight-step':>21} {'RTF master':>11} {'RTF fused':>10} {'RTF batch':>10}")
    peer = rotorpy_rtf(max(1, args.repeats // 2))
    peer_text = ("RotorPy not installed (make bench installs it)" if peer is None else
                 f"RotorPy hover-to-point {peer:.1f} x real time")
    single = {"fuzzy": 3000, "fuzzy_i": 3000, "pid": 5000, "lqr": 5000}
    us_plant, n_plant = plant_alone(args.repeats)
    ns = 1e3 * us_plant / n_plant                # per instruction, at the plant's own rate
    floors = {}
    for c in single:
        plain = Master(_diagram(c, jit=True), STEP, fuse=False)
        d = _diagram(c, jit=False)
        fused = Master(d, STEP)
        fused.run(STOP)                          # compiles (or loads from the cache)
        assert fused.run(STOP).meta.get("fused")
        loop = FusedLoop.of(d, STEP, record=("plant.pos",))
        params = [{"plant.m": 0.65 * f} for f in np.linspace(0.8, 1.2, args.flights)]
        loop.batch(steps, params=params[:2], threads=2)
        t_a = _median_time(lambda: plain.run(STOP), args.repeats)
        t_b = _median_time(lambda: fused.run(STOP), args.repeats)
        t_c = _median_time(lambda: loop.batch(steps, params=params, threads=2),
                           max(1, args.repeats // 2))
        us = [1e6 * t / steps for t in (t_a, t_b)] + [1e6 * t_c / steps / args.flights]
        rtf = [STOP / t_a, STOP / t_b, STOP * args.flights / t_c]
        print(f"{c:<10} {us[0]:>15.1f} {us[1]:>14.2f} {us[2]:>21.2f} {rtf[0]:>11.0f} "
              f"{rtf[1]:>10.0f} {rtf[2]:>10.0f}")
        n = loop.instructions()
        floors[c] = (n, STEP / (n * ns * 1e-9))
        floor = (f"floor {floors[c][1]:.0f} x: {n} instructions per step at the plant "
                 f"alone's {ns:.3f} ns each; {peer_text}")
        target(f"3D step, {c}, one fused flight", rtf[1], "x real time", at_least=single[c],
               peer=floor)
        target(f"3D step, {c}, fused batch of {args.flights} on 2 threads, per core",
               rtf[2] / 2, "x real time", at_least=3000, peer=floor)
    print(f"floor: the quad-rotor alone fused under its hover thrust {us_plant:.2f} us per "
          f"step ({STEP / (us_plant * 1e-6):.0f} x real time), {n_plant} SX instructions, "
          f"{ns:.3f} ns each; with a controller, at that rate: " + ", ".join(
              f"{c} {n} instructions, {f:.0f} x" for c, (n, f) in floors.items()))
    from toolbox.analysis.montecarlo import default_study, montecarlo_study

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        r = montecarlo_study(default_study(), f"{tmp}/mc", controllers=("fuzzy", "pid", "lqr"),
                             samples=args.flights, progress=False)
        wall = time.perf_counter() - t0
    print(f"Monte Carlo: {3 * args.flights} flights of {STOP:g} s in {wall:.1f} s wall "
          f"(target <= 30 s for 3,000), failure rates "
          + ", ".join(f"{c} {100 * f.failure_rate:.1f} %" for c, f in r.controllers.items()))
    target(f"Monte Carlo study, 3 x {args.flights} flights of {STOP:g} s, wall (3,000: 30 s)",
           wall * 3000 / (3 * args.flights), "s per 3,000 flights", at_most=30, peer=peer_text)
    fmu_plant(args, peer_text)
    print("RotorPy hover-to-point, 100 Hz: " + ("not installed (make bench installs it)"
                                                if peer is None else
                                                f"real-time factor {peer:.1f}"))


if __name__ == "__main__":
    main()
