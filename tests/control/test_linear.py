"""PID and LQR: the LQR gain against SciPy's Riccati solution, closed-loop
stability at the sample rate, and agreement of the nonlinear and the
linearised plant for small steps."""
import numpy as np
import pytest
import scipy.linalg

from toolbox.analysis.linear import closed_loop_eigenvalues, controller_jacobians
from toolbox.control.fuzzy_controller import controller_model
from toolbox.control.lqr import LqrController, LqrWeights, design_lqr, lqr_model
from toolbox.control.pid import PidController, PidTargets, design_pid, pid_margins, pid_model
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.plants import CasadiBlock, build_model, hover


def test_lqr_gain_equals_the_riccati_solution_of_scipy():
    K, Ad, Bd, Q, R, _ = design_lqr()
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    K_ref = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    np.testing.assert_allclose(K, K_ref, rtol=1e-8, atol=1e-10)
    assert np.abs(np.linalg.eigvals(Ad - Bd @ K)).max() < 1.0


def test_bryson_weights_come_from_the_file():
    w = LqrController("c").weights
    assert w == LqrWeights()          # models/control/lqr.toml holds the defaults
    _, _, _, Q, R, _ = design_lqr()
    assert Q[0, 0] == pytest.approx(w.sample_period / w.pos_max ** 2)
    assert R[0, 0] == pytest.approx(w.sample_period / w.thrust_max ** 2)


def test_pid_gains_place_the_poles_where_the_design_says():
    t = PidTargets()
    g = design_pid()
    m = build_model()
    ss = m.linearize(*hover(m))
    b = ss.B[9, 3]                      # d phiddot / d F4 = l / Ixx (u2 = F4 - F2)
    # roll loop b / s^2 with PID: s^3 + b Kd s^2 + b Kp s + b Ki = (s + w)^3
    poles = np.roots([1, b * g["roll"]["Kd"], b * g["roll"]["Kp"], b * g["roll"]["Ki"]])
    np.testing.assert_allclose(np.sort(poles.real), [-t.omega_att] * 3, rtol=1e-3)
    margins = pid_margins()
    assert margins["roll"]["phase_margin_deg"] > 45
    assert margins["velocity_xy"]["gain_margin"] > 2


def test_pid_exact_and_finite_difference_jacobians_agree():
    model = pid_model()
    z0 = np.zeros(13)
    z0[12] = 1.0
    Ac, Bc, Cc, Dc = controller_jacobians(model, z0, np.zeros(model.nu))
    ss = model.linearize(z0, np.zeros(model.nu))
    np.testing.assert_allclose(Ac, ss.A, atol=1e-6)
    np.testing.assert_allclose(Dc, ss.D, atol=1e-6)


@pytest.mark.parametrize("name", ["pid", "lqr", "fuzzy"])
def test_discrete_closed_loops_are_stable_at_100_hz(name):
    if name == "pid":
        z0 = np.zeros(13)
        z0[12] = 1.0
        eig = closed_loop_eigenvalues(pid_model(), z0)
    elif name == "lqr":
        eig = closed_loop_eigenvalues(lqr_model(), np.zeros(3))
    else:
        z0 = np.zeros(25)
        z0[9] = 1.0
        z0[13:16] = 1.0
        eig = closed_loop_eigenvalues(controller_model(), z0, holds=range(10, 16))
    assert np.abs(eig).max() < 1.0 - 1e-4


def _fly(ctrl, plant_model, target, x0, u0):
    d = Diagram()
    d.add(Constant("ref", np.asarray(target, float), unit="m"), ctrl,
          CasadiBlock(plant_model, "plant", x0=x0))
    d.connect("ref.y", "ctrl.ref")
    for s in ("pos", "vel", "att", "rates"):
        d.connect(f"plant.{s}", f"ctrl.{s}")
    d.connect("ctrl.F", "plant.F")
    return Master(d, 0.001).run(6.0)["plant.pos"]


@pytest.mark.compile
@pytest.mark.parametrize("make", [PidController, LqrController], ids=["pid", "lqr"])
def test_small_steps_agree_with_the_linearised_plant(make):
    model = build_model()
    x0, u0 = hover(model)
    linear = model.linearized(x0, u0)
    errors = []
    for size in (0.05, 0.1):
        target = [size, 0.6 * size, 0.3 * size]
        nl = _fly(make("ctrl"), model, target, x0, u0)
        li = _fly(make("ctrl"), linear, target, x0, u0)
        assert np.abs(nl[-1] - target).max() < 0.2 * size      # it really moved
        errors.append(np.abs(nl - li).max())
    assert errors[0] < 0.01 * 0.05                             # within 1 % of the step
    # the linearisation error is of second order in the step
    assert 3.0 < errors[1] / errors[0] < 5.0, errors
