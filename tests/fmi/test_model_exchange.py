"""Model exchange in FmuBlock against FMPy's own loop: Euler at the same step
must give FMPy's numbers (state events, time events, step events, event
iteration), RK4 must converge at 4th order to CVode at tight tolerance, and
co-simulation of the same FMUs must give FMPy's co-simulation results."""
import fmpy
import numpy as np
import pytest

from tests.fmi.conftest import fmpy_rows_at, run_fmu
from toolbox.core import Diagram, Master
from toolbox.fmi import FmuBlock

CASES = [("bouncing_ball", 0.01, 3.0, ("h", "v", "ticks")),
         ("vanderpol", 0.01, 10.0, ("x0", "x1", "positive"))]


@pytest.mark.slow
@pytest.mark.parametrize("name,h,stop,outs", CASES, ids=[c[0] for c in CASES])
def test_euler_equals_fmpy_euler(standalone, version, name, h, stop, outs):
    path = str(standalone[name, version])
    ours = run_fmu(path, h, stop, interface="me", solver="euler")
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="Euler", step_size=h,
                            output_interval=h, stop_time=stop)
    assert ours.status == "finished" and len(ours) == round(stop / h) + 1
    rows = fmpy_rows_at(ref, ours.time)
    for o in outs:
        np.testing.assert_allclose(ours[f"fmu.{o}"], rows[o].astype(float), rtol=0, atol=1e-9,
                                   err_msg=o)


def test_the_bouncing_ball_meets_its_events(standalone, version):
    """What the comparison rests on: impacts (state events) reverse v, the
    tick (a time event every 0.137 s, off the 0.01 s grid) counts."""
    res = run_fmu(str(standalone["bouncing_ball", version]), 0.01, 3.0, interface="me")
    v = res["fmu.v"]
    assert np.sum((v[:-1] < 0) & (v[1:] > 0)) >= 3             # it bounced
    assert res["fmu.h"].min() > -0.05                           # it never sank far
    assert res["fmu.ticks"][-1] == int(3.0 / 0.137)             # 21 ticks by 3 s
    k = np.searchsorted(res.time, 0.137 * 5, side="right")
    assert res["fmu.ticks"][k - 1] == 4 and res["fmu.ticks"][k] == 5


def test_step_events_are_handled(standalone, version):
    """VanDerPol's `positive` changes only at step events
    (completedIntegratorStep), so it lags the sign of x0 by at most a step."""
    res = run_fmu(str(standalone["vanderpol", version]), 0.01, 10.0, interface="me")
    assert np.array_equal(res["fmu.positive"], res["fmu.x0"] > 0)


def test_rk4_converges_at_fourth_order_to_cvode(standalone, version):
    path = str(standalone["vanderpol", version])
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                            relative_tolerance=1e-12, output_interval=0.1, stop_time=2.0)
    errors = []
    for sub in (2, 4, 8):
        ours = run_fmu(path, 0.1, 2.0, interface="me", solver="rk4", substeps=sub)
        errors.append(abs(ours["fmu.x0"][-1] - ref["x0"][-1]))
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    assert all(12 < r < 20 for r in ratios), (errors, ratios)    # 2^4 = 16 per halving
    assert errors[-1] < 1e-7


def test_euler_is_first_order(standalone):
    path = str(standalone["vanderpol", 2])
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode",
                            relative_tolerance=1e-12, output_interval=0.1, stop_time=2.0)
    e = [abs(run_fmu(path, 0.1, 2.0, interface="me", substeps=s)["fmu.x0"][-1] - ref["x0"][-1])
         for s in (20, 40)]
    assert 1.7 < e[0] / e[1] < 2.3


@pytest.mark.parametrize("name", ["bouncing_ball", "vanderpol", "feedthrough"])
def test_co_simulation_equals_fmpy(standalone, version, name):
    path = str(standalone[name, version])
    ours = run_fmu(path, 0.01, 2.0, interface="cs")
    ref = fmpy.simulate_fmu(path, fmi_type="CoSimulation", output_interval=0.01, stop_time=2.0)
    rows = fmpy_rows_at(ref, ours.time)
    for o in ref.dtype.names[1:]:
        np.testing.assert_allclose(np.asarray(ours[f"fmu.{o}"], float), rows[o].astype(float),
                                   rtol=0, atol=1e-9, err_msg=o)


def test_model_exchange_reruns_after_a_reset(standalone, version):
    blk = FmuBlock(standalone["bouncing_ball", version], "bb", interface="me")
    d = Diagram()
    d.add(blk)
    m = Master(d, 0.01)
    a, b = m.run(1.0), m.run(1.0)
    np.testing.assert_array_equal(a["bb.h"], b["bb.h"])
    blk.close()


def test_the_interface_defaults_to_co_simulation_and_is_checked(standalone):
    blk = FmuBlock(standalone["vanderpol", 2])
    assert blk.interface == "cs"
    blk.close()
    from toolbox.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="solver 'heun' is not one of"):
        FmuBlock(standalone["vanderpol", 2], interface="me", solver="heun")
    with pytest.raises(ConfigurationError, match="substeps 0 must be a whole number"):
        FmuBlock(standalone["vanderpol", 2], interface="me", substeps=0)


def test_discrete_inputs_change_in_event_mode(standalone, version, tmp_path):
    """A discrete input that changes is set in event mode, with an event
    iteration; the FMU's output follows it at that communication point."""
    from toolbox.cli import main

    csv = tmp_path / "in.csv"
    csv.write_text("time,Int32_input,Float64_input\n0,1,0\n0.5,1,1\n0.5,7,1\n1,7,2\n")
    out = tmp_path / "out.csv"
    assert main(["fmu", "simulate", str(standalone["feedthrough", version]), "--interface",
                 "me", "--input", str(csv), "--stop", "1", "--step", "0.1",
                 "--out", str(out)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    np.testing.assert_array_equal(rows["Int32_output"], np.where(rows["time"] < 0.5 - 1e-9, 1, 7))
    np.testing.assert_allclose(rows["Float64_output"], np.interp(rows["time"], [0, 0.5, 1],
                                                                 [0, 1, 2]), atol=1e-12)
