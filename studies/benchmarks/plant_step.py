"""Cost of one 1 ms RK4 step of the quad-rotor, three ways, in one run.

1. ``CasadiBlock`` in the master (CasADi Functions through preallocated buffers);
2. the exported FMU (FMI 2.0, our C wrapper around CasADi-generated code) in
   the master, through ``FmuBlock``;
3. the same FMU in a bare FMPy loop (``setReal``, ``doStep``, ``getReal`` of
   the 12 state outputs).

Each with one RK4 sub-step per 1 ms step (``substeps=1``) and hover thrust
held. Prints microseconds per step (median of repeats) and ratios.

Run: ``.venv/bin/python studies/benchmarks/plant_step.py [--steps N]``
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from bare_fmpy import close_fmu, open_fmu

from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.fmi import FmuBlock
from toolbox.fmi.export import export_fmu
from toolbox.plants import CasadiBlock, build_model

H = 1e-3


def in_master(plant, n: int) -> float:
    d = Diagram()
    d.add(Constant("F", np.full(4, 0.65 * 9.81 / 4), unit="N"), plant)
    d.connect("F.y", "plant.F")
    m = Master(d, H)
    t0 = time.perf_counter()
    m.run((n - 1) * H)
    return time.perf_counter() - t0


def bare_fmpy(path: Path, n: int) -> float:
    fmu, vr, folder, _ = open_fmu(path)
    ins = [vr[f"F[{i}]"] for i in range(4)]
    outs = [vr[f"{g}[{i}]"] for g in ("pos", "vel", "att", "rates") for i in range(3)]
    F = [0.65 * 9.81 / 4] * 4
    rows = []
    t0 = time.perf_counter()
    for k in range(n):
        rows.append(fmu.getReal(outs))
        fmu.setReal(ins, F)
        fmu.doStep(k * H, H)
    elapsed = time.perf_counter() - t0
    close_fmu(fmu, folder)
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    model = build_model()
    tmp = Path(tempfile.mkdtemp(prefix="bench-"))
    try:
        path = export_fmu(model, tmp / "quadrotor.fmu", 2, substeps=1)
        cases = {
            "CasadiBlock in master": lambda: in_master(CasadiBlock(model, "plant", substeps=1),
                                                       args.steps),
            "exported FMU in master": lambda: in_master(FmuBlock(path, "plant"), args.steps),
            "exported FMU, bare FMPy": lambda: bare_fmpy(path, args.steps),
        }
        times = {k: [] for k in cases}
        for _ in range(args.repeats):
            for k, f in cases.items():
                times[k].append(f() / args.steps * 1e6)
        med = {k: statistics.median(v) for k, v in times.items()}
        ref = med["exported FMU, bare FMPy"]
        print(f"quad-rotor, {args.steps} steps of 1 ms (one RK4 step each), "
              f"median of {args.repeats}")
        print(f"{'case':<28}{'us/step':>10}{'vs bare FMPy':>14}")
        for k, v in med.items():
            print(f"{k:<28}{v:>10.2f}{v / ref:>14.2f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
