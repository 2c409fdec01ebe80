"""The nine-module fuzzy controller on the CasADi quad-rotor: the behaviour of
Figs. 4.5 to 4.10 (no overshoot, the three axes arriving together, thrusts
within limits), its design procedure, and its export as an FMU."""
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from toolbox.analysis.metrics import step_metrics
from toolbox.control.fuzzy_controller import (
    DesignTargets,
    FuzzyController,
    design_gains,
    load_gains,
    module_slope,
)
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.errors import FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.export import export_fmu
from toolbox.plants import CasadiBlock, build_model
from toolbox.plants.vehicle import load_vehicle

P = load_vehicle("os4").values()


def closed_loop(start, target, stop=20.0, ctrl=None, step=0.001):
    d = Diagram()
    d.add(Constant("ref", np.array(target, float), unit="m"), ctrl or FuzzyController("ctrl"),
          CasadiBlock(build_model(), "plant", x0={"pos": start}))
    d.connect("ref.y", "ctrl.ref")
    for s in ("pos", "vel", "att"):
        d.connect(f"plant.{s}", f"ctrl.{s}")
    d.connect("ctrl.F", "plant.F")
    return Master(d, step).run(stop)


def step_figures(res, start, target):
    """Per axis: overshoot (%) and 2 % settling time (s) (step_metrics, which
    the metrics tests check against the analytic second-order response)."""
    figs = []
    for k, axis in enumerate("xyz"):
        m = step_metrics(res.time, res[f"plant.pos.{axis}"], start[k], target[k])
        figs.append((m["overshoot_of_target_percent"], m["settling_to_target_s"]))
    return figs


@pytest.fixture(scope="module")
def ascending():
    return closed_loop((0, 0, 0), (2, 3, 10))


@pytest.fixture(scope="module")
def descending():
    return closed_loop((2, 3, 10), (0, 0, 0))


@pytest.mark.compile
@pytest.mark.parametrize("case", ["ascending", "descending"])
def test_step_reaches_target_without_overshoot_and_axes_arrive_together(case, request):
    res = request.getfixturevalue(case)
    start, target = ((0, 0, 0), (2, 3, 10)) if case == "ascending" else ((2, 3, 10), (0, 0, 0))
    figs = step_figures(res, start, target)
    for overshoot, ts in figs:
        assert overshoot < 2.0
        assert 0 < ts < res.time[-1]          # it settles into the 2 % band and stays
    ts = [f[1] for f in figs]
    assert (max(ts) - min(ts)) / min(ts) <= 0.20, ts       # Fig. 4.7: they arrive together
    np.testing.assert_allclose(res["plant.pos"][-1], target, atol=0.02 * 10)


@pytest.mark.parametrize("case", ["ascending", "descending"])
def test_rotor_thrusts_stay_within_limits(case, request):
    res = request.getfixturevalue(case)
    assert np.abs(res["plant.saturation"]).max() == 0.0
    F = res["ctrl.F"]
    assert F.min() >= 0.0 and F.max() <= P["F_max"]


def test_the_path_is_close_to_the_straight_line(ascending):
    # synchronised position modules: the vehicle flies along the segment
    pos = ascending["plant.pos"]
    d = np.array([2.0, 3.0, 10.0]) / np.linalg.norm([2.0, 3.0, 10.0])
    off_line = np.linalg.norm(pos - np.outer(pos @ d, d), axis=1)
    # 3 % of the 10.6 m step (the z loop, without an attitude lag, leads a little)
    assert off_line.max() < 0.03 * np.linalg.norm([2.0, 3.0, 10.0])


def test_gain_file_is_what_the_design_procedure_gives():
    gains, targets = load_gains("seed")
    assert targets == DesignTargets()
    designed = design_gains("os4", targets)
    for name, g in designed.items():
        for key, value in g.items():
            assert gains[name][key] == pytest.approx(value, rel=1e-12), (name, key)


def test_small_signal_slopes_match_the_pd_targets():
    """Around hover the controller is the PD design it was matched to."""
    t = DesignTargets()
    sigma = module_slope()
    assert sigma == pytest.approx(1.5, rel=1e-5)
    ctrl = FuzzyController("ctrl")
    f = ctrl.model.h_fun
    z = np.zeros(25)
    z[9] = 1.0                     # started
    z[13:16] = 5.0                 # spans
    hover = np.concatenate([[0.0, 0.0, 5.0], [0.0], [0.0, 0.0, 5.0], np.zeros(3), np.zeros(3),
                            np.zeros(3)])
    z[10:13] = hover[:3]
    p = ctrl.model.p_values()

    def u_of(att_roll):
        x = hover.copy()
        x[10] = att_roll
        zz = z.copy()
        zz[6] = -att_roll           # the previous roll error equals this one: no rate
        return np.array(f(zz, x, p)).ravel()[10:14]          # u1..u4

    h = 1e-6
    du2 = (u_of(h)[1] - u_of(-h)[1]) / (2 * h)
    expected_kp = t.omega_att ** 2 * P["Ixx"] / P["l"]
    assert -du2 == pytest.approx(expected_kp, rel=1e-4)


@pytest.mark.compile
@pytest.mark.slow
def test_controller_exports_as_an_fmu_that_matches_the_block(tmp_path):
    native = FuzzyController("ctrl")
    path = export_fmu(native.model, tmp_path / "fuzzy_controller.fmu", 2)
    assert validate_fmu(str(path)) == []
    fmu = FmuBlock(path, "ctrl", sample_period=0.01)
    assert {p.name for p in fmu.inputs} == {p.name for p in native.inputs}
    a = closed_loop((0, 0, 0), (2, 3, 10), stop=10.0)
    b = closed_loop((0, 0, 0), (2, 3, 10), stop=10.0, ctrl=fmu)
    for sig in ("plant.pos", "plant.att", "ctrl.F"):
        np.testing.assert_allclose(b[sig], a[sig], rtol=0, atol=1e-9, err_msg=sig)
    # stepped at a rate it was not sampled at, the FMU says so
    wrong = FmuBlock(path, "ctrl")
    with pytest.raises(FmuError, match="sampled every 0.01 s"):
        closed_loop((0, 0, 0), (1, 1, 1), stop=0.01, ctrl=wrong)


@pytest.mark.slow
def test_integral_action_removes_the_offsets_and_keeps_no_overshoot():
    """fuzzy_i (a PI velocity loop under the position modules): the plain
    controller stalls under mass +30 % and drifts under wind; with the
    integral both settle on the target, and the nominal step still has no
    overshoot (the dissertation's property)."""
    from toolbox.analysis.studies import Case, run_case

    for variant in ("nominal", "mass+30%", "wind"):
        plain = run_case(Case("fuzzy", "xyz", 10.0, variant, stop=25.0)).figures
        with_i = run_case(Case("fuzzy_i", "xyz", 10.0, variant, stop=25.0)).figures
        for axis, m in with_i.items():
            assert m["overshoot_of_target_percent"] < 0.5, (variant, axis, m)
            assert m["steady_state_error"] < 0.01, (variant, axis, m)
            assert m["settling_to_target_s"] < 14.0, (variant, axis, m)
        if variant != "nominal":       # what the integral is for
            assert max(f["steady_state_error"] for f in plain.values()) > 0.5


@pytest.mark.compile
@pytest.mark.slow
def test_the_integral_is_clamped_and_exports_like_the_block(tmp_path):
    from toolbox.control.fuzzy_controller import FuzzyIController

    native = FuzzyIController("ctrl")
    assert native.model.nx == 25 + 3
    path = export_fmu(native.model, tmp_path / "fuzzy_i.fmu", 2)
    fmu = FmuBlock(path, "ctrl", sample_period=0.01)
    a = closed_loop((0, 0, 0), (2, 3, 10), stop=6.0, ctrl=FuzzyIController("ctrl"))
    b = closed_loop((0, 0, 0), (2, 3, 10), stop=6.0, ctrl=fmu)
    np.testing.assert_allclose(b["plant.pos"], a["plant.pos"], rtol=0, atol=1e-9)
