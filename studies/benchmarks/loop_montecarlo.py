"""A loop file's Monte Carlo, as ``toolbox study montecarlo --loop`` runs it.

The DC motor of ``studies/loops/dcmotor.toml`` (plant at 1 ms, controllers
at 100 Hz, 5 s steps), its mass-like parameters drawn: once with the
CasADi plant, whose flights of one controller are one fused batch, and
once with the motor as an FMU (the standalone DCMotor, FMI 2.0), whose
flights run one after the other on the same instances through the
compiled executor: in co-simulation (the FMU's own forward Euler at 10 us:
100 internal steps per 1 ms, the floor of that case) and in model exchange
(the compiled executor's RK4 at 1 ms). Beside each,
the same study with every flight built one by one (the loop, its blocks
and its compiled loop made again for each sample: how it ran before),
timed in this run on fewer samples. One worker process, so the figures
are per core. Targets: the fused batch at 3,000 x real time or more per
core; the FMU plant (model exchange) at 5 ms or less per 5 s flight.

Run: ``.venv/bin/python studies/benchmarks/loop_montecarlo.py [--samples 400]``
"""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from targets import target

from toolbox.analysis import montecarlo
from toolbox.analysis.montecarlo import draw, montecarlo_study
from toolbox.fmi.examples import build_standalone
from toolbox.loops import load_loop

LOOPS = Path(__file__).resolve().parents[1] / "loops"


def per_flight(loop_file, samples: int, controllers, one_by_one: bool = False) -> float:
    """Wall seconds per flight as a worker of the study flies them (the
    flights and their figures, one chunk of ``samples`` per controller)."""
    real = montecarlo._on_one_loop
    if one_by_one:
        montecarlo._on_one_loop = lambda *a: None
    try:
        loop = load_loop(loop_file)
        flights = draw(loop, samples)
        band = loop.montecarlo["failure"]["settle_band"]
        t0 = time.perf_counter()
        for c in controllers:
            montecarlo._chunk((str(loop_file), c, flights, band))
        return (time.perf_counter() - t0) / (samples * len(controllers))
    finally:
        montecarlo._on_one_loop = real


def study_per_flight(loop_file, out, samples: int, controllers) -> float:
    """Wall seconds per flight of the whole study (its files and plots too)."""
    t0 = time.perf_counter()
    montecarlo_study(loop_file, out, samples=samples, controllers=controllers, workers=1,
                     progress=False)
    return (time.perf_counter() - t0) / (samples * len(controllers))


def arithmetic(loop_file, samples: int, controllers) -> tuple[float, int]:
    """The floor of the fused batch: its compiled calls alone (no figures),
    seconds per flight, and the SX instructions per super-step of the first
    controller's loop."""
    loop = load_loop(loop_file)
    flights = draw(loop, samples)
    montecarlo._on_one_loop(loop, controllers[0], flights[:2], 0.02)     # built (cached code)
    fused = loop._ops[("_batch", controllers[0])].fused
    n = round(loop.duration / loop.step)
    params = [{f"plant.{k}": v for k, v in {**loop.parameters, **f["parameters"]}.items()}
              for f in flights]
    t0 = time.perf_counter()
    fused.batch(n, params=params)
    return (time.perf_counter() - t0) / samples, fused.instructions()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=400)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-"))
    try:
        fmu = build_standalone("dc_motor", tmp, 2)
        text = (LOOPS / "dcmotor.toml").read_text()
        fmu_cs, fmu_me = tmp / "motor_cs.toml", tmp / "motor_me.toml"
        fmu_cs.write_text(text.replace('model = "toolbox.plants.dc_motor:dc_motor"',
                                       f'fmu = "{fmu}"'))
        fmu_me.write_text(text.replace('model = "toolbox.plants.dc_motor:dc_motor"',
                                       f'fmu = "{fmu}"\ninterface = "me"\nsolver = "rk4"'))
        few = max(10, args.samples // 20)
        print(f"loop-file Monte Carlo, DC motor, 5 s flights, one worker; {args.samples} samples "
              f"(one by one: {few})")
        for label, loop_file, controllers in (("CasADi plant", LOOPS / "dcmotor.toml",
                                               ["pi", "fuzzy_pi"]),
                                              ("FMU plant, CS", fmu_cs, ["pi"]),
                                              ("FMU plant, ME", fmu_me, ["pi"])):
            per_flight(loop_file, 4, controllers)                     # compile once
            fast = per_flight(loop_file, args.samples, controllers)
            slow = per_flight(loop_file, few, controllers, one_by_one=True)
            whole = study_per_flight(loop_file, tmp / "study", args.samples, controllers)
            print(f"  {label:13s} {1e3 * fast:7.2f} ms per flight ({5.0 / fast:7.0f} x real "
                  f"time); built one by one {1e3 * slow:7.2f} ms ({slow / fast:.1f} x slower); "
                  f"the whole study {1e3 * whole:.2f} ms per flight")
            peer = f"each flight built one by one {1e3 * slow:.1f} ms ({5.0 / slow:.0f} x)"
            if label == "CasADi plant":
                t_calc, n_ins = arithmetic(loop_file, args.samples, controllers)
                print(f"  floor: the compiled batch alone {1e3 * t_calc:.2f} ms per flight "
                      f"({5.0 / t_calc:.0f} x), {n_ins} SX instructions per 10 ms ({controllers[0]}"
                      ": 10 plant steps of 10 RK4 sub-steps)")
                target("loop-file Monte Carlo, CasADi plant, fused batch, per core",
                       5.0 / fast, "x real time", at_least=3000,
                       peer=f"floor: the compiled batch alone {5.0 / t_calc:.0f} x ({n_ins} "
                       f"instructions per 10 ms); {peer}")
            elif label.endswith("ME"):
                target("loop-file Monte Carlo, FMU plant (model exchange, RK4 at 1 ms), per 5 s "
                       "flight, one core", 1e3 * fast, "ms", at_most=5.0, peer=peer)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
