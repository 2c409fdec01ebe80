"""Master overhead against a bare, hand-written FMPy loop, in one run.

A one-FMU system (Van der Pol) and a two-FMU chain (Van der Pol -> first-order
lag), and a Reference-FMU-like chain into a many-typed FMU (our standalone
Van der Pol -> Feedthrough, FMI 2.0: Real, Integer, Boolean, Enumeration),
stepped N times through the toolbox master and through a loop over
FMPy's ``FMU2Slave`` (``doStep``, ``getReal``, ``setReal``), which records the
same outputs into a list. Prints microseconds per step (median of repeats)
and the ratio master / bare. Target: ratio <= 1.3.

Isolated FMUs (``isolate=True``, each FMU in a worker process) are timed on
the same systems, beside the floor of any design that talks to a worker over
a pipe: one Python-to-Python round trip of a single byte, measured here too.
libcosim's proxy FMUs (proxyfmu, a Thrift RPC per FMI call) are not on PyPI:
the libcosimpy wheel does not ship the proxyfmu executable, so they cannot be
timed here.

The same systems through the compiled executor (``Master(..., fuse=True)``:
:mod:`toolbox.core.compiled`, the step loop in C calling the FMUs' FMI
functions directly) and, where installed, libcosim (libcosimpy, C++:
its fixed-step algorithm, the connection made in libcosim, the outputs
recorded by its time-series observer) and Ecos (ecospy, C++, which needs
Debian's ``libtbb12``; its own connection, no recording), in the same run.
Targets of issue 22: the compiled executor at most 0.3x the bare FMPy
loop (below libcosim); the moonshot, at or below Ecos.

Model exchange: the DC motor (a CasADi model) exported with model exchange,
integrated by forward Euler at the master step, once by a bare FMPy loop
over ``FMU2Model`` (set the input, get the outputs, states and derivatives,
set the states and the time: the calls of FMPy's own Euler solver), once by
the master's Python loop and once by the compiled executor, which
integrates it in C with the same calls.

Run: ``.venv/bin/python studies/benchmarks/master_overhead.py [--steps N]``
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from bare_fmpy import close_fmu, open_fmu
from targets import target

from toolbox.core import Diagram, Master
from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import build_example, build_standalone

H = 1e-3


def _open(paths: list[Path]):
    """FMPy co-simulation instances of ``paths``, initialised, with their
    value references by name, and the folders they were extracted to."""
    opened = [open_fmu(p) for p in paths]
    return [(f, vr) for f, vr, *_ in opened], [d for _, _, d, _ in opened]


def _close(fmus, dirs) -> None:
    for (f, _), d in zip(fmus, dirs):
        close_fmu(f, d)


def bare_loop(paths: list[Path], n: int) -> float:
    """Seconds for n steps of the chain in a bare FMPy loop."""
    fmus, dirs = _open(paths)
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
    _close(fmus, dirs)
    return elapsed


def bare_typed_loop(vdp: Path, ft: Path, n: int) -> float:
    """Seconds for n steps of the Reference-FMU-like chain in a bare FMPy
    loop: Van der Pol (Real and Boolean outputs) into the many-typed
    Feedthrough (its Real input set; its Real, Integer, Boolean and
    Enumeration outputs read), FMI 2.0."""
    fmus, dirs = _open([vdp, ft])
    (a, va), (b, vb) = fmus
    real0, bool0 = [va["x0"], va["x1"]], [va["positive"]]
    fin, rout = [vb["Float64_input"]], [vb["Float64_output"]]
    iout, bout = [vb["Int32_output"], vb["Enumeration_output"]], [vb["Boolean_output"]]
    rows = []
    t0 = time.perf_counter()
    for k in range(n):
        t = k * H
        y0, p0 = a.getReal(real0), a.getBoolean(bool0)
        b.setReal(fin, y0[:1])
        rows.append((y0, p0, b.getReal(rout), b.getInteger(iout), b.getBoolean(bout)))
        a.doStep(t, H)
        b.doStep(t, H)
    elapsed = time.perf_counter() - t0
    _close(fmus, dirs)
    return elapsed


def bare_me_loop(path: Path, n: int) -> float:
    """Seconds for n forward-Euler steps of a model-exchange FMU (FMI 2.0)
    in a bare FMPy loop, recording its outputs."""
    import ctypes

    import numpy as np

    f, vr, d, md = open_fmu(path, model_exchange=True)
    nx = md.numberOfContinuousStates
    x, dx = np.zeros(nx), np.zeros(nx)
    px, pdx = (a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in (x, dx))
    outs, ins = [vr["w"], vr["i"]], [vr["V"]]
    rows = []
    t0 = time.perf_counter()
    for k in range(n):
        t = k * H
        rows.append(f.getReal(outs))
        f.setReal(ins, [0.0])
        f.getContinuousStates(px, nx)
        f.getDerivatives(pdx, nx)
        x += H * dx
        f.setContinuousStates(px, nx)
        f.setTime(t + H)
    elapsed = time.perf_counter() - t0
    close_fmu(f, d)
    return elapsed


def _timed(blocks, wires, n: int, fuse) -> float:
    """Seconds for n steps of ``blocks`` wired by ``wires`` in the master."""
    d = Diagram()
    d.add(*blocks)
    for a, b in wires:
        d.connect(a, b)
    m = Master(d, H, fuse=fuse)
    t0 = time.perf_counter()
    m.run((n - 1) * H)
    elapsed = time.perf_counter() - t0
    for b in blocks:
        b.close()
    return elapsed


def typed_master_loop(vdp: Path, ft: Path, n: int, fuse: bool) -> float:
    return _timed([FmuBlock(vdp, "vdp"), FmuBlock(ft, "ft")], [("vdp.x0", "ft.Float64_input")],
                  n, fuse)


def libcosim_loop(paths: list[Path], n: int) -> float | None:
    """Seconds for n steps of the chain in libcosim, or None if it is not
    installed: the lag's input connected to the oscillator's x0 in libcosim,
    every output recorded by a time-series observer."""
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError:
        return None
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(int(round(H * 1e9)))
    idx, vrs = [], []
    for p in paths:
        i = ex.add_local_slave(CosimLocalSlave(fmu_path=str(p), instance_name=p.stem))
        idx.append(i)
        vrs.append({v.name.decode(): v.reference for v in ex.slave_variables(i)})
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    if len(paths) > 1:
        ex.connect_real_variables(idx[0], vrs[0]["x0"], idx[1], vrs[1]["u"])
    outs = [(idx[0], vrs[0]["x0"]), (idx[0], vrs[0]["x1"])]
    if len(paths) > 1:
        outs.append((idx[1], vrs[1]["y"]))
    for i, vr in outs:
        obs.start_time_series(i, value_reference=vr, variable_type=CosimVariableType.REAL)
    t0 = time.perf_counter()
    ex.simulate_until(int(round((n - 1) * H * 1e9)))
    return time.perf_counter() - t0


def ecos_loop(paths: list[Path], n: int) -> float | None:
    """Seconds for n steps of the chain in Ecos, or None if ecospy (or the
    libtbb12 it loads) is not installed: the lag's input connected to the
    oscillator's x0 in Ecos, nothing recorded."""
    try:
        from ecospy import EcosSimulation, EcosSimulationStructure
    except (ImportError, OSError):
        return None
    ss = EcosSimulationStructure()
    ss.add_model("vdp", str(paths[0]))
    if len(paths) > 1:
        ss.add_model("lag", str(paths[1]))
        ss.make_real_connection("vdp::x0", "lag::u")
    sim = EcosSimulation(structure=ss, step_size=H)
    sim.init()
    t0 = time.perf_counter()
    sim.step(n - 1)
    elapsed = time.perf_counter() - t0
    sim.terminate()
    sim.free()
    return elapsed


def master_loop(paths: list[Path], n: int, isolate: bool = False,
                fuse: bool | None = False) -> float:
    blocks = [FmuBlock(paths[0], "vdp", isolate=isolate)]
    if len(paths) > 1:
        blocks.append(FmuBlock(paths[1], "lag", isolate=isolate))
    return _timed(blocks, [("vdp.x0", "lag.u")] if len(paths) > 1 else [], n, fuse)


_ECHO = ("import os,sys\nr,w=int(sys.argv[1]),int(sys.argv[2])\n"
         "while True:\n b=os.read(r,1)\n if not b: break\n os.write(w,b)\n")


def pipe_round_trip(n: int) -> float:
    """Seconds for n one-byte round trips to a Python process over pipes."""
    import os
    import subprocess
    import sys

    a_r, a_w = os.pipe()
    b_r, b_w = os.pipe()
    proc = subprocess.Popen([sys.executable, "-c", _ECHO, str(a_r), str(b_w)],
                            pass_fds=(a_r, b_w))
    os.close(a_r)
    os.close(b_w)
    os.write(a_w, b"x")
    os.read(b_r, 1)
    t0 = time.perf_counter()
    for _ in range(n):
        os.write(a_w, b"x")
        os.read(b_r, 1)
    elapsed = time.perf_counter() - t0
    os.close(a_w)
    proc.wait()
    os.close(b_r)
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
        print(f"{args.steps} steps of {H * 1e3:g} ms, median of {args.repeats} repeats, FMI 2.0;"
              " us/step and the ratio to the bare FMPy loop")
        print(f"{'system':<10}{'bare FMPy':>11}{'master (Python)':>19}{'compiled':>15}"
              f"{'libcosim':>15}{'Ecos':>15}")
        master_loop([vdp], 10, fuse=True)             # the executor's runtime built, once
        for label, paths in (("one FMU", [vdp]), ("two FMUs", [vdp, lag])):
            rows: dict = {"bare": [], "python": [], "compiled": [], "libcosim": [], "ecos": []}
            for _ in range(args.repeats):   # interleaved, so load drifts hit all alike
                rows["bare"].append(bare_loop(paths, args.steps))
                rows["python"].append(master_loop(paths, args.steps))
                rows["compiled"].append(master_loop(paths, args.steps, fuse=True))
                for k, peer in (("libcosim", libcosim_loop), ("ecos", ecos_loop)):
                    c = peer(paths, args.steps)
                    if c is not None:
                        rows[k].append(c)
            us = {k: statistics.median(v) / args.steps * 1e6 for k, v in rows.items() if v}
            b = us["bare"]

            def cell(k):
                return f"{us[k]:8.2f} {us[k] / b:4.2f}x" if k in us else "not installed"
            print(f"{label:<10}{b:>11.2f}{cell('python'):>19}{cell('compiled'):>15}"
                  f"{cell('libcosim'):>15}{cell('ecos'):>15}")
            peer = (f"bare FMPy {b:.2f} us/step; libcosim {us['libcosim'] / b:.2f}x"
                    if "libcosim" in us else f"bare FMPy {b:.2f} us/step; libcosim not installed")
            target(f"master (Python loop) / bare FMPy, {label}", us["python"] / b, "x",
                   at_most=1.3, peer=peer)
            target(f"compiled executor / bare FMPy, {label}", us["compiled"] / b, "x",
                   at_most=0.3, peer=peer)
        vdp_s = build_standalone("vanderpol", tmp, 2)
        ft = build_standalone("feedthrough", tmp, 2)
        rows = {"bare": [], "python": [], "compiled": []}
        for _ in range(args.repeats):
            rows["bare"].append(bare_typed_loop(vdp_s, ft, args.steps))
            rows["python"].append(typed_master_loop(vdp_s, ft, args.steps, False))
            rows["compiled"].append(typed_master_loop(vdp_s, ft, args.steps, True))
        us = {k: statistics.median(v) / args.steps * 1e6 for k, v in rows.items()}
        b = us["bare"]
        print(f"{'typed chain':<10}{b:>11.2f}{us['python']:>10.2f} {us['python'] / b:4.2f}x"
              f"{us['compiled']:>9.2f} {us['compiled'] / b:4.2f}x"
              "  (Van der Pol -> the many-typed Feedthrough: Real, Integer, Boolean, "
              "Enumeration)")
        from toolbox.fmi.export import export_fmu
        from toolbox.plants import MODELS

        motor = export_fmu(MODELS["dc_motor"].build(), tmp / "motor.fmu", 2,
                           model_exchange=True)
        rows = {"bare": [], "python": [], "compiled": []}
        for _ in range(args.repeats):
            rows["bare"].append(bare_me_loop(motor, args.steps))
            for k, fuse in (("python", False), ("compiled", True)):
                rows[k].append(_timed([FmuBlock(motor, "motor", interface="me",
                                                solver="euler")], [], args.steps, fuse))
        us = {k: statistics.median(v) / args.steps * 1e6 for k, v in rows.items()}
        b = us["bare"]
        print(f"{'ME motor':<10}{b:>11.2f}{us['python']:>10.2f} {us['python'] / b:4.2f}x"
              f"{us['compiled']:>9.2f} {us['compiled'] / b:4.2f}x"
              "  (the DC motor in model exchange, forward Euler)")
        n_iso = max(1000, args.steps // 5)
        print(f"\nisolated (isolate=True, a worker process per FMU), {n_iso} steps")
        print(f"{'system':<10}{'us/step':>12}{'x bare':>9}{'round trips per step':>22}")
        floor = statistics.median(pipe_round_trip(n_iso) / n_iso * 1e6
                                  for _ in range(args.repeats))
        for label, paths, trips in (("one FMU", [vdp], 1), ("two FMUs", [vdp, lag], 3)):
            iso, bare = [], []
            for _ in range(args.repeats):
                bare.append(bare_loop(paths, n_iso) / n_iso * 1e6)
                iso.append(master_loop(paths, n_iso, isolate=True) / n_iso * 1e6)
            i, b = statistics.median(iso), statistics.median(bare)
            print(f"{label:<10}{i:>12.2f}{i / b:>9.1f}{trips:>22}")
        print(f"floor: one 1-byte pipe round trip to a Python process {floor:.2f} us "
              "(the lag's input feeds through, so its step needs two round trips)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
