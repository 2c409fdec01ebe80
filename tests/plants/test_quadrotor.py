"""The quad-rotor of chapter 3 against analytic results: hover trim, the
small-angle linearisation entry by entry, free fall, vertical thrust, a yaw
spin, conservation laws of the rigid-body variant, and RK4's order."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toolbox.config import ConfigError
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.plants import CasadiBlock, build_model, hover
from toolbox.plants.quadrotor import STATE_NAMES, mixer
from toolbox.plants.vehicle import VehicleError, load_vehicle

P = load_vehicle("os4").values()
M, G = P["m"], P["g"]
C = P["d"] / P["b"]


@pytest.fixture(scope="module")
def model():
    return build_model()


def fly(model, F, stop, x0=None, step=0.01, substeps=10):
    """Run the plant with constant thrusts F (N) through the master."""
    d = Diagram()
    d.add(Constant("F", np.asarray(F, float), unit="N"),
          CasadiBlock(model, "plant", substeps=substeps, x0=x0))
    d.connect("F.y", "plant.F")
    return Master(d, step).run(stop)


def test_hover_trim_is_m_g_over_four_per_rotor(model):
    x0, u0 = hover(model, position=(1.0, -2.0, 5.0), yaw=0.4)
    np.testing.assert_allclose(u0, M * G / 4, rtol=1e-9)
    np.testing.assert_allclose(x0, [1, -2, 5, 0, 0, 0.4, 0, 0, 0, 0, 0, 0], atol=1e-9)


def analytic_hover_linearisation():
    """Small-angle model at hover with yaw 0, written out by hand."""
    A = np.zeros((12, 12))
    A[0:3, 6:9] = np.eye(3)
    A[3:6, 9:12] = np.eye(3)
    A[6, 4] = G                       # xddot = g theta
    A[7, 3] = -G                      # yddot = -g phi
    A[6, 6] = -P["K_fx"] / M
    A[7, 7] = -P["K_fy"] / M
    A[8, 8] = -P["K_fz"] / M
    A[9, 9] = -P["l"] * P["K_rx"] / P["Ixx"]
    A[10, 10] = -P["l"] * P["K_ry"] / P["Iyy"]
    A[11, 11] = -P["K_rz"] / P["Izz"]
    B = np.zeros((12, 4))
    B[8, :] = 1 / M                                   # zddot = sum(F) / m
    B[9, :] = P["l"] / P["Ixx"] * np.array([0, -1, 0, 1])   # u2 = F4 - F2
    B[10, :] = P["l"] / P["Iyy"] * np.array([-1, 0, 1, 0])  # u3 = F3 - F1
    B[11, :] = C / P["Izz"] * np.array([1, -1, 1, -1])       # c u4
    return A, B


@pytest.mark.parametrize("rigid", [False, True], ids=["dissertation", "rigid-body"])
def test_linearisation_at_hover_equals_the_small_angle_model(rigid):
    m = build_model(rigid_body=rigid)
    x0, u0 = hover(m)
    ss = m.linearize(x0, u0)
    A, B = analytic_hover_linearisation()
    np.testing.assert_allclose(ss.A, A, atol=1e-12)
    np.testing.assert_allclose(ss.B, B, rtol=1e-12, atol=1e-12)
    assert list(ss.state_labels) == list(STATE_NAMES)
    assert list(ss.input_labels) == ["F1", "F2", "F3", "F4"]
    # outputs: pos, vel, att, rates are the states; thrust follows F; saturation is 0
    assert ss.output_labels[:3] == ["x", "y", "z"]
    np.testing.assert_allclose(ss.D[12:16], np.eye(4), atol=0)
    np.testing.assert_allclose(ss.D[16:20], 0, atol=0)


def test_linearisation_drag_terms_follow_the_parameters():
    m = build_model(params={"K_fx": 0.3, "K_fz": 0.7})
    ss = m.linearize(*hover(m))
    assert ss.A[6, 6] == pytest.approx(-0.3 / M)
    assert ss.A[8, 8] == pytest.approx(-0.7 / M)


def test_free_fall_with_linear_drag(model):
    res = fly(model, np.zeros(4), 3.0, x0={"z": 100.0})
    t, k = res.time, P["K_fz"] / M
    z = 100.0 - G / k * t + G / k ** 2 * (1 - np.exp(-k * t))
    np.testing.assert_allclose(res["plant.pos"][:, 2], z, atol=1e-9)
    np.testing.assert_allclose(res["plant.pos"][:, :2], 0, atol=1e-15)


def test_pure_vertical_thrust(model):
    T = 9.0                                  # N, more than the weight 6.38 N
    res = fly(model, np.full(4, T / 4), 2.0)
    t, k, a = res.time, P["K_fz"] / M, T / M - G
    vz = a / k * (1 - np.exp(-k * t))
    z = a / k * t - a / k ** 2 * (1 - np.exp(-k * t))
    np.testing.assert_allclose(res["plant.vel"][:, 2], vz, atol=1e-10)
    np.testing.assert_allclose(res["plant.pos"][:, 2], z, atol=1e-10)


def test_yaw_spin(model):
    delta = 0.05                             # N: u4 = 4 delta, u1 = m g
    F = M * G / 4 + delta * np.array([1, -1, 1, -1])
    res = fly(model, F, 5.0)
    t, a = res.time, P["K_rz"] / P["Izz"]
    w = 4 * C * delta / P["K_rz"]
    psi = w * (t - (1 - np.exp(-a * t)) / a)
    np.testing.assert_allclose(res["plant.att"][:, 2], psi, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res["plant.pos"], 0, atol=1e-12)   # hover thrust, no tilt


def test_saturation_is_applied_and_reported(model):
    F = np.array([10.0, -1.0, 1.0, 2.0])
    res = fly(model, F, 0.1)
    applied = np.clip(F, 0, P["F_max"])
    np.testing.assert_allclose(res["plant.thrust"][-1], applied)
    np.testing.assert_allclose(res["plant.saturation"][-1], F - applied)


def test_rotor_dynamics_is_a_first_order_lag():
    m = build_model(rotor_dynamics=True)
    res = fly(m, np.full(4, 1.0), 0.3, x0={"z": 10.0})
    expected = 1.0 - np.exp(-res.time / P["tau_m"])
    np.testing.assert_allclose(res["plant.thrust"][:, 0], expected, atol=1e-9)


def test_rigid_body_conserves_angular_momentum_and_energy():
    # no damping, equal thrusts (no torque, no net rotor momentum), tumbling
    m = build_model(rigid_body=True, params={"K_rx": 0, "K_ry": 0, "K_rz": 0, "g": 0,
                                             "K_fx": 0, "K_fy": 0, "K_fz": 0})
    x0 = {"rates": [1.0, -0.7, 2.0], "att": [0.1, 0.2, 0.3]}
    res = fly(m, np.full(4, 1.0), 2.0, x0=x0, step=0.001)
    I = np.diag([P["Ixx"], P["Iyy"], P["Izz"]])
    H, E = [], []
    for (phi, th, psi), (dphi, dth, dpsi) in zip(res["plant.att"], res["plant.rates"]):
        W = np.array([[1, 0, -math.sin(th)],
                      [0, math.cos(phi), math.sin(phi) * math.cos(th)],
                      [0, -math.sin(phi), math.cos(phi) * math.cos(th)]])
        w = W @ [dphi, dth, dpsi]
        cph, sph, cth, sth, cps, sps = (math.cos(phi), math.sin(phi), math.cos(th),
                                        math.sin(th), math.cos(psi), math.sin(psi))
        R = np.array([[cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps],
                      [cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps],
                      [-sth, sph * cth, cph * cth]])
        H.append(R @ I @ w)
        E.append(0.5 * w @ I @ w)
    H, E = np.array(H), np.array(E)
    np.testing.assert_allclose(H, np.broadcast_to(H[0], H.shape), rtol=0, atol=1e-9)
    np.testing.assert_allclose(E, np.full_like(E, E[0]), rtol=1e-9)


def test_rk4_global_error_shrinks_with_order_four(model):
    # an aggressive manoeuvre with constant thrusts; reference by DOP853
    F = mixer([8.0, 0.05, -0.04, 0.02])
    x0 = np.zeros(12)
    x0[2] = 10.0
    p = model.p_values()

    def rhs(t, x):
        return np.array(model.f_fun(x, F, p)).ravel()

    ref = solve_ivp(rhs, (0, 2.0), x0, method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for n in (2, 4, 8):
        res = fly(model, F, 2.0, x0=x0, step=0.05, substeps=n)
        xT = np.concatenate([res["plant.pos"][-1], res["plant.att"][-1],
                             res["plant.vel"][-1], res["plant.rates"][-1]])
        errors.append(np.abs(xT - ref).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 12) & (ratios < 20)), (errors, ratios)   # 2^4 = 16


def test_vehicle_file_errors(tmp_path):
    good = (load_vehicle("os4").path)
    text = open(good).read()
    bad_unit = tmp_path / "a.toml"
    bad_unit.write_text(text.replace('unit = "kg"\ndoc = "mass"', 'unit = "g"\ndoc = "mass"'))
    with pytest.raises(ConfigError, match=r"a.toml: params.m.unit: expected the model's unit "
                                          r"\[kg\].*; given \[g\]"):
        load_vehicle(bad_unit)
    extra = tmp_path / "b.toml"
    extra.write_text(text + '\n[params.wingspan]\nvalue = 1.0\nunit = "m"\nsource = "x"\n')
    with pytest.raises(ConfigError, match="params.wingspan: unknown key; the keys here are: m, l"):
        load_vehicle(extra)
    for value, given in (("-0.65", "-0.65"), ("true", "true"), ('"0.65"', '"0.65"'),
                         ("nan", "nan")):
        neg = tmp_path / "c.toml"
        neg.write_text(text.replace("value = 0.65", f"value = {value}"))
        with pytest.raises(ConfigError, match=r"c.toml: params.m.value: expected a finite number "
                                              rf"> 0 \[kg\]; given {given}$"):
            load_vehicle(neg)
    with pytest.raises(VehicleError, match="no vehicle file .*vehicles: os4"):
        load_vehicle("nope")
