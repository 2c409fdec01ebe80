"""Real-time factor of the navigation mission (simulated s per wall s).

The Fig. 4.11 mission (first start) through the master: the quad-rotor at
1 kHz RK4 (10 sub-steps of 1 ms per 10 ms communication step), the fuzzy
controller at 100 Hz, the sequencer at 20 Hz; once with the CasADi plant
(JIT-compiled) fused whole (with no moving obstacles the sequencer
describes itself to :mod:`toolbox.core.fusion`, so the mission is one
compiled loop) and block by block, and once with the exported FMI 2.0 plant FMU (which cannot
fuse: the controller alone is then a block), in one run. Beside them the
mission as ``toolbox mission`` flies it (:func:`run_mission`: a new
diagram each time, the arrival check at every step as the fused loop's
``stop_when``, the real-time factor it reports, setup included; two
warm-up runs compile what the "auto" policy leaves for the second run).
Prints the median of repeats. Target: at least 1,500 fused. Published
figures for peers: gym-pybullet-drones about 16, safe-control-gym about 9.

Run: ``.venv/bin/python studies/benchmarks/mission.py [--repeats 5]``
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from targets import target

from toolbox.core import Master
from toolbox.navigation.mission import RECORD, build_mission, mission_settings, run_mission
from toolbox.navigation.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "fig4_11.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--stop", type=float, default=90.0, help="simulated seconds per run")
    args = ap.parse_args()
    sc = load_scenario(SCENARIO)
    cfg = mission_settings(sc)
    rtf = {}
    masters = {}
    for plant, fuse in (("native", True), ("native", False), ("fmu", True)):
        d, _, T = build_mission(sc, cfg, plant=plant)
        masters[f"{plant}, {'fused' if fuse else 'block by block'}"] = Master(d, T, fuse=fuse)
    for plant in masters:
        rtf[plant] = []
    command = "native, run_mission"
    rtf[command] = []
    for _ in range(2):
        run_mission(SCENARIO)
    for _ in range(args.repeats):           # interleaved: load drifts hit both
        for plant, m in masters.items():
            t0 = time.perf_counter()
            m.run(args.stop, record=RECORD)
            rtf[plant].append(args.stop / (time.perf_counter() - t0))
        rtf[command].append(run_mission(SCENARIO).real_time_factor)
    print(f"mission {sc.name}, {args.stop:g} s simulated, median of {args.repeats}")
    for plant, v in rtf.items():
        print(f"  plant {plant:22s}: real-time factor {statistics.median(v):7.1f} "
              f"(min {min(v):.1f}, max {max(v):.1f}; target 1500 fused)")
    peer = (f"block by block {statistics.median(rtf['native, block by block']):.0f} x; "
            "gym-pybullet-drones about 16 x (published)")
    target("Fig. 4.11 mission, fused loop", statistics.median(rtf["native, fused"]),
           "x real time", at_least=1500, peer=peer)
    target("Fig. 4.11 mission as toolbox mission reports it (set-up included)",
           statistics.median(rtf[command]), "x real time", at_least=1500, peer=peer)


if __name__ == "__main__":
    main()
