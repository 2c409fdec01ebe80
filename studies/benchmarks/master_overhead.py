"""Master overhead against a bare, hand-written FMPy loop, in one run.

A one-FMU system (Van der Pol) and a two-FMU chain (Van der Pol -> first-order
lag), stepped N times through the toolbox master and through a loop over
FMPy's ``FMU2Slave`` (``doStep``, ``getReal``, ``setReal``), which records the
same outputs into a list. Prints microseconds per step (median of repeats)
and the ratio master / bare. Target: ratio <= 1.3.

Run: ``.venv/bin/python studies/benchmarks/master_overhead.py [--steps N]``
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from toolbox.core import Diagram, Master
from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import build_example

H = 1e-3


def bare_loop(paths: list[Path], n: int) -> float:
    """Seconds for n steps of the chain in a bare FMPy loop."""
    fmus, dirs = [], []
    for p in paths:
        md = read_model_description(str(p))
        d = extract(str(p))
        dirs.append(d)
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=p.stem)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmus.append((f, vr))
    vdp, vr0 = fmus[0]
    out0 = [vr0["x0"], vr0["x1"]]
    rows = []
    t0 = time.perf_counter()
    if len(fmus) == 1:
        for k in range(n):
            t = k * H
            rows.append(vdp.getReal(out0))
            vdp.doStep(t, H)
    else:
        lag, vr1 = fmus[1]
        in1, out1 = [vr1["u"]], [vr1["y"]]
        for k in range(n):
            t = k * H
            y0 = vdp.getReal(out0)
            lag.setReal(in1, y0[:1])
            y1 = lag.getReal(out1)
            rows.append((y0, y1))
            vdp.doStep(t, H)
            lag.doStep(t, H)
    elapsed = time.perf_counter() - t0
    for (f, _), d in zip(fmus, dirs):
        f.terminate()
        f.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return elapsed


def master_loop(paths: list[Path], n: int) -> float:
    d = Diagram()
    blocks = [FmuBlock(paths[0], "vdp")]
    if len(paths) > 1:
        blocks.append(FmuBlock(paths[1], "lag"))
    d.add(*blocks)
    if len(paths) > 1:
        d.connect("vdp.x0", "lag.u")
    m = Master(d, H)
    t0 = time.perf_counter()
    m.run((n - 1) * H)
    elapsed = time.perf_counter() - t0
    for b in blocks:
        b.close()
    return elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-"))
    try:
        vdp = build_example("vdp", tmp, 2)
        lag = build_example("lag", tmp, 2)
        print(f"{args.steps} steps of {H * 1e3:g} ms, median of {args.repeats} repeats, FMI 2.0")
        print(f"{'system':<10}{'bare FMPy us/step':>20}{'master us/step':>18}{'ratio':>8}")
        for label, paths in (("one FMU", [vdp]), ("two FMUs", [vdp, lag])):
            bare, mast = [], []
            for _ in range(args.repeats):   # interleaved, so load drifts hit both alike
                bare.append(bare_loop(paths, args.steps) / args.steps * 1e6)
                mast.append(master_loop(paths, args.steps) / args.steps * 1e6)
            b, m = statistics.median(bare), statistics.median(mast)
            print(f"{label:<10}{b:>20.2f}{m:>18.2f}{m / b:>8.2f}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
