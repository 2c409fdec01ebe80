"""Loop margins at hover: the toolbox's broken loops (the whole 12-state
plant with every other loop closed) against python-control's margins of
transfer functions built by hand for the decoupled axes (z through u1, yaw
through u4), and the gain margins against the closed loop's eigenvalues."""
import math

import control
import numpy as np
import pytest

from toolbox.analysis.margins import hover_loop, loop_margins, margins_study
from toolbox.control.fuzzy import seed_module
from toolbox.control.fuzzy_controller import load_gains
from toolbox.control.lqr import design_lqr
from toolbox.control.pid import PidTargets, design_pid
from toolbox.plants import build_model, hover
from toolbox.plants.quadrotor import MIX
from toolbox.plants.vehicle import load_vehicle

T = 0.01


def _axis(state: int, rate: int, channel: int):
    """Discrete (ZOH at T) systems from u_channel to the position and the
    rate of one decoupled axis, off the hover linearisation."""
    m = build_model()
    ss = m.linearize(*hover(m))
    A, B = np.asarray(ss.A), np.asarray(ss.B) @ np.linalg.inv(MIX)
    Aa = A[np.ix_([state, rate], [state, rate])]
    Ba = B[[state, rate], channel:channel + 1]
    d = control.c2d(control.ss(Aa, Ba, np.eye(2), np.zeros((2, 1))), T, method="zoh")
    return d[0, 0], d[1, 0]


def _compare(hand, mine):
    """Every crossover of python-control's margins of ``hand`` (a state-space
    interconnection of the hand-built factors, its frequency response taken
    by python-control on a dense grid below the Nyquist frequency) against
    the toolbox's, to 1e-6. (python-control's polynomial method is not used:
    with three poles near z = 1 the polynomial coefficients lose the
    low-frequency response and it reports crossovers that do not exist.)"""
    w_top = math.pi / T * (1 - 1e-6)
    F = control.frd(control.ss(hand), np.logspace(-3, math.log10(w_top), 20000))
    GM, PM, _, w180, wc, _ = control.stability_margins(F, returnall=True)

    def inside(ws, vals):
        return [v for x, v in zip(ws, vals) if 1e-3 < x < w_top]

    mine_w180 = inside(mine["phase_crossovers_rad_s"], mine["phase_crossovers_rad_s"])
    mine_gm = inside(mine["phase_crossovers_rad_s"], mine["gain_margins"])
    assert len(w180) == len(mine_w180) and len(wc) == len(mine["gain_crossovers_rad_s"])
    np.testing.assert_allclose(np.sort(w180), np.sort(mine_w180), rtol=1e-6)
    np.testing.assert_allclose(np.sort(GM), np.sort(mine_gm), rtol=1e-6)
    np.testing.assert_allclose(np.sort(wc), np.sort(mine["gain_crossovers_rad_s"]), rtol=1e-6)
    np.testing.assert_allclose(np.sort(PM), np.sort(mine["phase_margins_deg"]), rtol=1e-6)
    gm, pm, wcg, wcp = control.margin(F)
    if np.isfinite(gm):
        assert gm == pytest.approx(mine_gm[int(np.argmin(np.abs(np.log(mine_gm))))], rel=1e-6)
    assert pm == pytest.approx(mine["phase_margin_deg"], rel=1e-6)
    assert wcp == pytest.approx(mine["gain_crossover_rad_s"], rel=1e-6)


@pytest.mark.slow
def test_pid_z_and_yaw_loops_match_python_control_on_the_hand_built_axes():
    g, t, veh = design_pid(), PidTargets(), load_vehicle("os4").values()
    z = control.tf([1, 0], [1], T)
    hl = hover_loop("pid")
    # z: u1 = m a, a = Kp e_v + I, I+ = I + T Ki e_v, e_v = Kp_p (0 - z) - zdot
    Pz, Pv = _axis(2, 8, 0)
    C = control.ss(veh["m"] * (g["vz"]["Kp"] + T * g["vz"]["Ki"] / (z - 1)))
    _compare(C * (g["pz"]["Kp"] * Pz + Pv), hl.margins("u1"))
    # yaw: PID on -psi, derivative on the measurement filtered, backward Euler
    Ppsi, _ = _axis(5, 11, 3)
    k = g["yaw"]
    Tf = k["Kd"] / k["Kp"] / t.derivative_filter
    C = (control.ss(k["Kp"] + T * k["Ki"] / (z - 1))
         + control.ss(k["Kd"] * (z - 1) / ((Tf + T) * z - Tf)))
    _compare(C * Ppsi, hl.margins("u4"))


@pytest.mark.slow
def test_lqr_z_loop_matches_python_control_on_the_hand_built_axis():
    K = MIX @ design_lqr()[0]                 # u = MIX F, F = u0 - K dx
    kz, kv, ki = K[0, 2], K[0, 8], K[0, 14]
    z = control.tf([1, 0], [1], T)
    Pz, Pv = _axis(2, 8, 0)
    # u1 = -(kz z + kv zdot + ki xi), xi+ = xi - T z
    _compare(control.ss(kz - ki * T / (z - 1)) * Pz + kv * Pv, hover_loop("lqr").margins("u1"))


@pytest.mark.slow
def test_fuzzy_small_signal_z_loop_is_the_modules_slope_times_the_gains():
    gains, targets = load_gains("seed")
    m = seed_module()
    h = 1e-7
    sigma_e = (m(h, 0.0) - m(-h, 0.0)) / (2 * h)
    sigma_de = (m(0.0, h) - m(0.0, -h)) / (2 * h)
    alpha = targets.rate_filter / (targets.rate_filter + T)
    z = control.tf([1, 0], [1], T)
    R = (1 - alpha) / T * (z - 1) / (z - alpha)      # filtered error rate (Eq. 4.1 / T)
    p, v = gains["pos_z"], gains["vel_z"]
    Cp = p["G"] * (sigma_e * p["S_e"] + sigma_de * p["S_de"] * R)     # span cancels
    Cv = v["G"] * (sigma_e * v["S_e"] + sigma_de * v["S_de"] * R)
    Pz, Pv = _axis(2, 8, 0)
    L = load_vehicle("os4").values()["m"] * control.ss(Cv) * (control.ss(Cp) * Pz + Pv)
    hl = hover_loop("fuzzy")
    assert "small signal" in hl.jacobian
    _compare(L, hl.margins("u1"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pid", "lqr", "fuzzy"])
def test_the_gain_margins_put_a_closed_loop_pole_on_the_unit_circle(name):
    hl = hover_loop(name)
    for point in ("u1", "u2", "vel_x", "att_yaw"):
        L = hl.loop(point)
        A, B, C = (np.asarray(x) for x in (L.A, L.B, L.C))
        keep = [i for i in range(A.shape[0]) if i < 12 or (i - 12) not in set(hl.holds)]

        def radius(k):
            Ak = A - k * B @ C
            return np.abs(np.linalg.eigvals(Ak[np.ix_(keep, keep)])).max()

        # k = 1 is the loop as it flies: the closed loop's own eigenvalues
        assert radius(1.0) == pytest.approx(np.abs(hl.eigenvalues()).max(), abs=1e-9)
        assert radius(1.0) < 1.0
        mg = hl.margins(point)
        for k in (mg["gain_margin"], mg["gain_margin_lower"]):
            if 0 < k < math.inf:
                assert radius(k) == pytest.approx(1.0, abs=1e-6), (point, k)
                assert radius(k * (1.02 if k > 1 else 0.98)) > 1.0   # just beyond: unstable


def test_loop_margins_of_a_known_loop():
    # L = K / (z - 1) (an integrator at T): |L| = 1 at 2 sin(w T / 2) = K;
    # phase -90 - wT/2, so PM = 90 - w T / 2 degrees-wise; GM at Nyquist = 2 / K
    K = 0.3
    L = control.ss(control.tf([K], [1, -1], T))
    mg = loop_margins(L)
    wc = 2 / T * math.asin(K / 2)
    assert mg["gain_crossover_rad_s"] == pytest.approx(wc, rel=1e-9)
    assert mg["phase_margin_deg"] == pytest.approx(90 - math.degrees(wc * T / 2), rel=1e-9)
    assert mg["gain_margin"] == pytest.approx(2 / K, rel=1e-9)
    assert mg["delay_margin_s"] == pytest.approx(math.radians(mg["phase_margin_deg"]) / wc)


@pytest.mark.slow
def test_margins_study_writes_the_table_and_the_bode_plots(tmp_path):
    s = margins_study(tmp_path, ("pid", "lqr"))
    table = (tmp_path / "table.md").read_text()
    loops = {c: {m["input"]: m for m in r["loops"]} for c, r in s["controllers"].items()}
    pid = loops["pid"]["u1"]
    assert f"| pid | pid | u1 | {pid['gain_margin']:.3g} | {pid['gain_margin_dB']:.1f} |" in table
    assert pid["gain_margin"] == hover_loop("pid").margins("u1")["gain_margin"]
    assert set(loops["lqr"]) >= {"u1", "pos_z", "rates_roll"}
    assert "rates_roll" not in loops["pid"]                  # PID does not read rates
    assert [m["where"] for m in s["controllers"]["pid"]["loops"][:5]] == ["input"] * 4 + ["measurement"]
    for f in ("bode.png", "bode_measurements.png", "summary.json"):
        assert (tmp_path / f).stat().st_size > 1000


def test_the_bode_phase_is_on_the_branch_where_the_phase_margin_is_read():
    """Unwrapped, then shifted by whole turns: at the gain crossover the
    phase lies in [-360, 0), so phase + 180 is python-control's phase margin,
    whatever branch np.unwrap started on (a double integrator with a lead
    starts near -180, a triple near -270)."""
    import control

    from toolbox.analysis.margins import bode_phase, loop_margins, point_words

    h = 0.01
    for L in (control.c2d(control.tf([4.0, 4.0], [1, 0, 0]), h, "zoh"),
              control.c2d(control.tf([2.0, 6.0, 4.0], [1, 0, 0, 0.5]), h, "zoh"),
              control.c2d(control.tf([10.0], [1, 2, 0]), h, "zoh")):
        m = loop_margins(control.ss(L))
        w = np.logspace(-2, np.log10(np.pi / h) - 1e-3, 800)
        resp = np.array([complex(L(np.exp(1j * x * h))) for x in w])
        ph = bode_phase(resp, w, m["gain_crossover_rad_s"])
        at = float(np.interp(np.log(m["gain_crossover_rad_s"]), np.log(w), ph))
        assert -360.0 <= at < 0.0
        pm = control.stability_margins(L, method="frd")[1]
        assert at + 180.0 == pytest.approx(pm, abs=0.5)
        assert np.all(np.abs(np.diff(ph)) < 90)          # unwrapped: no jump of a turn
    assert point_words("u2") == "the roll torque u2"
    assert point_words("vel_x") == "the x velocity measurement"
