"""CVode as FMPy runs it, and as accurate (issue 38): communication times
t0 + k h never taken for an input change, re-initialisation at events
only, tolerances and the longest step settable.

The expectations are outside the code: FMPy's CVode on the same FMU at
the same tolerance, and references that are neither run (the analytic
solutions of Dahlquist's equation and of the bouncing ball between
impacts, SciPy's Radau at rtol 1e-12 on the Van der Pol and Robertson
equations) -- the cases of ``studies/benchmarks/cvode_accuracy.py``."""
import importlib.util
import math

import fmpy
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.resources import studies_dir

spec = importlib.util.spec_from_file_location(
    "cvode_accuracy", studies_dir() / "benchmarks" / "cvode_accuracy.py")
bench = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bench)


def _ours(path, stop, h, **kw):
    from toolbox.core import Diagram, Master
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(path, "fmu", interface="me", solver="cvode", **kw)
    try:
        d = Diagram("one")
        d.add(blk)
        return Master(d, h).run(stop), blk._cvode.resets
    finally:
        blk.close()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(bench.CASES))
@pytest.mark.parametrize("rtol", [1e-6, 1e-9])
def test_cvode_is_as_accurate_as_fmpys_at_the_same_tolerance(standalone, name, rtol):
    path = str(standalone[name, 2])
    states = bench.CASES[name]
    de = fmpy.read_model_description(path).defaultExperiment
    stop, h = float(de.stopTime), float(de.stepSize)
    t = np.arange(int(round(stop / h)) + 1) * h
    ref = bench.reference(name, t)
    fm = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                           relative_tolerance=rtol, stop_time=stop, output_interval=h,
                           output=list(states))
    keep = [np.flatnonzero(np.isclose(fm["time"], tk, rtol=0, atol=1e-9 * h))[-1] for tk in t]
    theirs = np.stack([fm[s][keep] for s in states], axis=1)
    res, resets = _ours(path, stop, h, rtol=rtol, max_step=stop / 50)
    ours = np.stack([np.asarray(res[f"fmu.{s}"], float) for s in states], axis=1)
    e_ours, e_fmpy = np.max(np.abs(ours - ref)), np.max(np.abs(theirs - ref))
    assert e_ours <= e_fmpy * (1 + 1e-6)
    if name != "bouncing_ball":    # the ball's error is where CVode finds the impacts
        assert e_ours < 1e3 * rtol                 # accurate in itself
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)
    if name in ("dahlquist", "roberts"):           # no events: started once
        assert resets == 1


def test_the_van_der_pol_run_is_started_only_at_its_events(standalone):
    """2,000 steps of 0.01 s: before, every step whose start differed from
    the last stop by rounding re-initialised CVode (483 times); now the
    start and the step events of x0's sign (7) do."""
    path = str(standalone["vanderpol", 2])
    res, resets = _ours(path, 20.0, 0.01)
    crossings = int(np.sum(np.diff(np.sign(np.asarray(res["fmu.x0"]))) != 0))
    assert resets == 1 + crossings


def test_the_tolerance_is_settable_from_the_cli_and_tightens_the_result(standalone, tmp_path):
    path = str(standalone["dahlquist", 2])
    errs = []
    for rtol in ("1e-4", "1e-10"):
        out = tmp_path / f"{rtol}.csv"
        assert main(["fmu", "simulate", path, "--interface", "me", "--solver", "cvode",
                     "--rtol", rtol, "--atol", "1e-12", "--max-step", "0.5",
                     "--out", str(out)]) == 0
        r = np.genfromtxt(out, delimiter=",", names=True)
        errs.append(np.max(np.abs(r["x"] - np.exp(-r["time"]))))
    assert errs[1] < errs[0] / 1e3
    assert errs[1] < 1e-8


def test_the_robertson_masses_sum_to_one(standalone):
    """A conservation law: r1 + r2 + r3 = 1 for all t."""
    res, _ = _ours(str(standalone["roberts", 2]), 40.0, 0.1, rtol=1e-8, atol=1e-12)
    total = sum(np.asarray(res[f"fmu.r{k}"], float) for k in (1, 2, 3))
    assert np.max(np.abs(total - 1.0)) < 1e-7
    assert math.isclose(float(res["fmu.r1"][-1]), 0.7158, abs_tol=1e-3)  # Hairer-Wanner IV.1
