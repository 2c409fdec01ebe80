"""The numbers an engineer acts on, on plants of their own (issue 37): the
DC motor (nominal, and stiff in model exchange with CVode), and two tanks
written as a CasADi model beside their loop file.

Expectations from outside the code under test: python-control's margins of
loops built here from the plants' transfer functions (the motor's is the
tutorial's, the tanks' their linearisation worked by hand) and from
python-control's own ``dlqr``; the tanks' equilibrium flow by Torricelli;
FMPy driving the exported controller FMUs with the plant FMU.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path

import control
import numpy as np
import pytest

from toolbox.analysis.loop_studies import loop_margins, run_loop
from toolbox.cli import main
from toolbox.loops import load_loop
from toolbox.resources import studies_dir

LOOPS = studies_dir() / "loops"
R, K, J, B = 1.0, 0.01, 0.01, 0.1


def motor_tf(L=0.5):
    """The tutorial's speed transfer function K / ((J s + b)(L s + R) + K^2)."""
    return control.tf([K], [J * L, J * R + B * L, B * R + K ** 2])


def tank_ss(h=0.2, A=28e-4, a=0.071e-4, g=9.81):
    """The tanks linearised at a level h in both (the same areas): d(a sqrt(2 g h))/dh =
    a g / sqrt(2 g h); states h1, h2, input q, output h2."""
    k = a * g / math.sqrt(2 * g * h)
    return control.ss([[-k / A, 0.0], [k / A, -k / A]], [[1 / A], [0.0]], [[0.0, 1.0]], [[0.0]])


def pi_z(kp, ki, h):
    """The loop file's PI: u_k = kp e_k + ki h sum_{j<k} e_j."""
    return kp + control.tf([ki * h], [1, -1], h)


def lqr_loop(P, h, size, duration, umax, measure_states=True):
    """The LQR with integral action the loop file's rule designs, built here:
    the ZOH plant, the output's integrator, python-control's dlqr with
    Bryson's weights (1 / size^2 on the output, 1 / (size T)^2 on its
    integral, T a tenth of the duration, 1 / umax^2 on the input); the loop
    broken at the input, u = -[Kx Kz] [x; z]."""
    sys = control.ss(P)
    Pd = control.c2d(sys, h, "zoh")
    Ad, Bd, C = (np.asarray(m, float) for m in (Pd.A, Pd.B, Pd.C))
    nx = Ad.shape[0]
    Aa = np.block([[Ad, np.zeros((nx, 1))], [-h * C, np.eye(1)]])
    Ba = np.vstack([Bd, [[0.0]]])
    T = duration / 10
    Q = np.block([[C.T @ C / size ** 2, np.zeros((nx, 1))],
                  [np.zeros((1, nx)), np.array([[1 / (size * T) ** 2]])]])
    Kd, _, _ = control.dlqr(Aa, Ba, Q, np.array([[1 / umax ** 2]]))
    return control.ss(Aa, Ba, np.asarray(Kd), [[0.0]], h), Kd, sys


def _pc(L):
    """python-control's margins of L: its gain margin (the one nearest 1 of
    all phase crossovers), phase margin, and its crossover. A phase crossover
    exactly at the Nyquist frequency (z = -1, where a sampled loop is real)
    python-control leaves out; it is a gain margin all the same (1 / |L(-1)|
    brings a closed-loop pole to z = -1), so it is added here."""
    # on python-control's own frequency response, densely up to the Nyquist frequency
    # (its polynomial method loses digits on the tanks' tiny coefficients)
    w = np.logspace(-6, math.log10(math.pi / L.dt), 40_000)[:-1]
    gms, pms, _, _, wgcs, _ = control.stability_margins(control.frd(L, w, smooth=True),
                                                        returnall=True)
    gms = list(np.atleast_1d(gms))
    Lm1 = complex(L(-1.0))
    if Lm1.real < 0 and abs(Lm1.imag) <= 1e-9 * abs(Lm1):
        gms.append(1.0 / abs(Lm1))
    gm = min(gms, key=lambda g: abs(math.log(g))) if gms else math.inf
    pms, wgcs = np.atleast_1d(pms), np.atleast_1d(wgcs)
    k = int(np.argmin(np.abs(pms)))
    return gm, float(pms[k]), float(wgcs[k])


def _ours_like_pc(m):
    up, low = m["gain_margin"], m["gain_margin_lower"]
    gm = up if (low == 0 or abs(math.log(up)) <= abs(math.log(low))) else low
    return gm, m["phase_margin_deg"], m["gain_crossover_rad_s"]


def _same_margins(ours, L):
    gm, pm, wgc = _pc(L)
    mg, mp, mw = _ours_like_pc(ours)
    assert mg == pytest.approx(gm, rel=1e-6) if math.isfinite(gm) else not math.isfinite(mg)
    assert mp == pytest.approx(pm, rel=1e-6, abs=1e-6)
    assert mw == pytest.approx(wgc, rel=1e-6)
    assert ours["delay_margin_s"] == pytest.approx(math.radians(pm) / wgc, rel=1e-6)


# ---------------------------------------------------------------- margins
@pytest.fixture(scope="module")
def stiff(tmp_path_factory):
    """The motor with L = 1e-4 H as a model-exchange FMU (our standalone
    DCMotor), integrated by CVode, under the dcmotor.toml controllers."""
    from toolbox.fmi.examples import build_standalone

    d = tmp_path_factory.mktemp("stiff")
    fmu = build_standalone("dc_motor", d, 2)
    text = (LOOPS / "dcmotor.toml").read_text().replace(
        'model = "toolbox.plants.dc_motor:dc_motor"',
        f'fmu = "{fmu}"\ninterface = "me"\nsolver = "cvode"') + "\n[plant.parameters]\nL = 1e-4\n"
    (d / "stiff.toml").write_text(text)
    return d / "stiff.toml"


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["nominal", "stiff"])
def test_every_margin_of_the_motor_equals_python_controls_on_the_same_loop(plant, stiff):
    loop = load_loop(LOOPS / "dcmotor.toml" if plant == "nominal" else stiff)
    P = motor_tf(0.5 if plant == "nominal" else 1e-4)
    h = 0.01
    Pd = control.c2d(P, h, "zoh")
    for name, C in (("p", control.tf([100.0], [1], h)), ("pi", pi_z(100.0, 200.0, h))):
        _same_margins(loop_margins(loop, name), C * Pd)
    m = loop_margins(loop, "lqr")        # dcmotor.toml's LQR: its own weights
    c = loop.controllers["lqr"]
    sysd = control.c2d(control.ss(P), h, "zoh")
    # the toolbox's state order is (i, w); python-control's realisation differs, so the
    # loop is built from the toolbox's K on its own (i, w) model of the motor
    L_ = 0.5 if plant == "nominal" else 1e-4
    A = np.array([[-R / L_, -K / L_], [K / J, -B / J]])
    Bm = np.array([[1 / L_], [0.0]])
    Cw = np.array([[0.0, 1.0]])
    sd = control.c2d(control.ss(A, Bm, Cw, [[0.0]]), h, "zoh")
    Ad, Bd = np.asarray(sd.A), np.asarray(sd.B)
    Aa = np.block([[Ad, np.zeros((2, 1))], [-h * Cw, np.eye(1)]])
    Ba = np.vstack([Bd, [[0.0]]])
    Q = np.diag(c["q"] + [c["q_integral"]])
    Kd, _, _ = control.dlqr(Aa, Ba, Q, np.array([[c["r"]]]))
    _same_margins(m, control.ss(Aa, Ba, np.asarray(Kd), [[0.0]], h))
    assert sysd.nstates == 2


@pytest.mark.slow
def test_the_tanks_margins_at_their_operating_point_equal_python_controls():
    loop = load_loop(LOOPS / "two_tank.toml")
    P, h = tank_ss(), 1.0
    c = loop.controllers["pi"]
    _same_margins(loop_margins(loop, "pi"), pi_z(c["kp"][0], c["ki"][0], h) *
                  control.c2d(P, h, "zoh"))
    q_eq = 0.071e-4 * math.sqrt(2 * 9.81 * 0.2)
    L, _, _ = lqr_loop(P, h, 0.05, 600.0 - 20.0, min(q_eq, 5e-5 - q_eq))
    _same_margins(loop_margins(loop, "lqr"), L)


def test_a_loop_without_integral_action_or_crossover_says_so(tmp_path):
    loop = load_loop(LOOPS / "dcmotor.toml")
    words = loop_margins(loop, "p")["loops"][0]["words"]
    G0 = K / (B * R + K ** 2)
    assert any(f"its gain at zero frequency is {100 * G0:.4g}" in w for w in words)
    text = (LOOPS / "dcmotor.toml").read_text() + '\n[controllers.weak]\nkind = "pid"\n' \
        'period = 0.01\nkp = 1.0\n'
    (tmp_path / "weak.toml").write_text(text)
    words = loop_margins(tmp_path / "weak.toml", "weak")["loops"][0]["words"]
    assert any("never crosses 1" in w and "below 1 throughout" in w for w in words)


@pytest.mark.slow
def test_a_linearisation_on_a_limit_is_said_and_not_halved(tmp_path):
    """The tanks without their operating point: linearised at q = 0, on the
    pump's lower limit; the margins are the unsaturated loop's (python-control
    on the plant linearised where the tanks start), and the table says why."""
    text = (LOOPS / "two_tank.toml").read_text().split("[operating_point]")[0] + \
        (LOOPS / "two_tank.toml").read_text().split("trim = true")[1].split("\n", 1)[1]
    shutil.copy(LOOPS / "two_tank.py", tmp_path / "two_tank.py")
    (tmp_path / "t.toml").write_text(text)
    m = loop_margins(tmp_path / "t.toml", "pi")
    assert any("sits on its lower limit" in n for n in m["notes"])
    # at q = 0 the tanks are at 0.2 m each, draining: the same A as at equilibrium
    c = load_loop(tmp_path / "t.toml").controllers["pi"]
    _same_margins(m, pi_z(c["kp"][0], c["ki"][0], 1.0) * control.c2d(tank_ss(), 1.0, "zoh"))


# ---------------------------------------------------------------- operating point
@pytest.mark.compile
def test_the_tanks_rest_at_their_equilibrium_until_the_step(tmp_path):
    loop = load_loop(LOOPS / "two_tank.toml")
    op = loop.operating()
    q_eq = 0.071e-4 * math.sqrt(2 * 9.81 * 0.2)           # Torricelli, a2 sqrt(2 g h2)
    assert op.all_inputs["q"] == pytest.approx(q_eq, rel=1e-9)
    assert op.x == pytest.approx([0.2, 0.2], rel=1e-9)    # equal outlets: h1 = h2
    for c in ("pi", "lqr"):
        r = run_loop(loop, c)
        before = r.time < loop.step_start
        assert np.max(np.abs(r.y["h2"][before] - 0.2)) < 1e-12, c
        assert np.allclose(r.u["q"][before], q_eq, rtol=1e-12), c
        assert r.figures["h2"]["rest_drift"] < 1e-12
        assert abs(r.figures["h2"]["final_value"] - 0.25) < 1e-3, c
    # without the operating point the controllers start from q = 0: the tanks drain
    text = (LOOPS / "two_tank.toml").read_text().replace("[operating_point]\ntrim = true",
                                                         "")
    shutil.copy(LOOPS / "two_tank.py", tmp_path / "two_tank.py")
    (tmp_path / "t.toml").write_text(text)
    r = run_loop(tmp_path / "t.toml", "pi")
    assert np.min(r.y["h2"][r.time < 20.0]) < 0.2 - 1e-4


@pytest.mark.parametrize("table,says", [
    ("[operating_point]\ninputs = { q = 0.0 }", "sits on its lower limit"),
    ("[operating_point]\ninputs = { q = 1e-3 }", "beyond its upper limit"),
    ("[operating_point]\noutputs = { h2 = 10.0 }", "beyond its upper limit"),
    ("[operating_point]\ntrim = true\n[plant.parameters]\na1 = 0.0", "no equilibrium"),
    ("[operating_point]\noutputs = { h9 = 0.2 }", "operating_point.outputs.h9"),
    ("[operating_point]\n", "an empty table"),
    ("[operating_point]\ninputs = { Q = 1.0 }", "operating_point.inputs.Q"),
])
def test_an_operating_point_that_cannot_be_is_one_line(tmp_path, capsys, table, says):
    text = (LOOPS / "two_tank.toml").read_text().replace("[operating_point]\ntrim = true", table)
    shutil.copy(LOOPS / "two_tank.py", tmp_path / "two_tank.py")
    (tmp_path / "t.toml").write_text(text)
    assert main(["study", "step", "--loop", str(tmp_path / "t.toml"), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1, err


def test_the_trim_of_a_casadi_plant_is_the_analytic_one_and_prints_nothing(tmp_path, capfd):
    """KINSOL holds the motor at w = 1 rad/s: V = w (b R + K^2) / K, i = b w / K;
    its internal warning (a step below its tolerance, which the residual
    check after it covers) is not printed on the terminal."""
    text = (LOOPS / "dcmotor.toml").read_text() + "\n[operating_point]\noutputs = { w = 1.0 }\n"
    (tmp_path / "m.toml").write_text(text)
    op = load_loop(tmp_path / "m.toml").operating()
    assert op.all_inputs["V"] == pytest.approx((B * R + K ** 2) / K, rel=1e-9)
    assert op.y["i"] == pytest.approx(B / K, rel=1e-9)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


@pytest.mark.compile
@pytest.mark.slow
def test_an_fmu_plant_rests_at_its_operating_point(tmp_path):
    """The motor FMU (model exchange) held at w = 1 rad/s: Newton on its
    derivatives finds V = w (b R + K^2) / K and the current b w / K; the PI
    holds it there, then steps to 2 rad/s (20 V, inside the 24 V supply)."""
    from toolbox.fmi.examples import build_standalone

    fmu = build_standalone("dc_motor", tmp_path, 2)
    text = (LOOPS / "dcmotor.toml").read_text().replace(
        'model = "toolbox.plants.dc_motor:dc_motor"', f'fmu = "{fmu}"\ninterface = "me"') + \
        "\n[operating_point]\noutputs = { w = 1.0 }\n"
    text = text.replace("duration = 5.0                # s", "duration = 5.0\nstart = 0.5")
    (tmp_path / "m.toml").write_text(text)
    loop = load_loop(tmp_path / "m.toml")
    op = loop.operating()
    assert op.all_inputs["V"] == pytest.approx(1.0 * (B * R + K ** 2) / K, rel=1e-8)
    assert dict(zip(op.state_names, op.x))["i"] == pytest.approx(B * 1.0 / K, rel=1e-8)
    r = run_loop(loop, "pi")
    assert np.max(np.abs(r.y["w"][r.time < 0.5] - 1.0)) < 1e-9
    assert r.figures["w"]["final_value"] == pytest.approx(2.0, abs=1e-3)


# ---------------------------------------------------------------- defaults
def test_an_lqr_with_default_weights_settles_the_motors_step(tmp_path):
    text = (LOOPS / "dcmotor.toml").read_text().replace(
        "q = [0.0, 1.0]                # per state (i, w)\nq_integral = 100.0\nr = 0.01\n", "")
    assert "q_integral" not in text
    (tmp_path / "d.toml").write_text(text)
    f = run_loop(tmp_path / "d.toml", "lqr").figures["w"]
    assert abs(f["final_value"] - 1.0) < 1e-3 and math.isfinite(f["settling_to_target_s"])


@pytest.mark.compile
@pytest.mark.slow
def test_the_fuzzy_pi_is_scaled_to_its_step_and_a_saturated_one_is_flagged(tmp_path, capsys):
    loop = load_loop(LOOPS / "dcmotor.toml")
    r = run_loop(loop, "fuzzy_pi")
    assert r.universe_edge_s and all(v == 0.0 for v in r.universe_edge_s.values())
    text = (LOOPS / "dcmotor.toml").read_text().replace(
        "[controllers.fuzzy_pi]\nkind = \"fuzzy\"", "[controllers.fuzzy_pi]\nkind = \"fuzzy\"\n"
        "e_max = 1.0")
    (tmp_path / "s.toml").write_text(text)
    r = run_loop(tmp_path / "s.toml", "fuzzy_pi")
    assert sum(r.universe_edge_s.values()) > 0.0
    assert main(["study", "compare", "--loop", str(tmp_path / "s.toml"), "--controllers",
                 "fuzzy_pi,pi", "--workers", "1", "--out", str(tmp_path / "c")]) == 0
    table = (tmp_path / "c" / "table.md").read_text()
    assert "fuzzy inputs at their universe's edge" in table and "| pi | nominal" in table
    assert "| p | nominal" not in table                  # --controllers picked two


# ---------------------------------------------------------------- export
@pytest.mark.compile
@pytest.mark.slow
def test_every_controller_exported_runs_in_fmpy_with_the_plant_fmu_as_in_the_toolbox(tmp_path):
    """Each controller of the motor's loop file as an FMU, driven by a plain
    FMPy loop with the motor FMU (co-simulation, 1 ms; the controller at its
    10 ms period: set its inputs, read its command, doStep), equals the
    toolbox's loop on the same plant FMU."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from toolbox.fmi.examples import build_standalone

    plant = build_standalone("dc_motor", tmp_path, 2)
    text = (LOOPS / "dcmotor.toml").read_text().replace(
        'model = "toolbox.plants.dc_motor:dc_motor"', f'fmu = "{plant}"')
    (tmp_path / "f.toml").write_text(text)
    loop = load_loop(tmp_path / "f.toml")

    def slave(path, name):
        md = read_model_description(str(path))
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s, {v.name: v.valueReference for v in md.modelVariables}

    for name in loop.controllers:
        path = tmp_path / f"{name}.fmu"
        assert main(["export", "controller", "--loop", str(tmp_path / "f.toml"),
                     "--controller", name, "--out", str(path)]) == 0
        md = read_model_description(str(path))
        ports = {v.name: (v.causality, v.unit) for v in md.modelVariables}
        assert ports["w_ref"] == ("input", "rad/s") and ports["V"] == ("output", "V")
        assert ports["V_max"][0] == "parameter" and "period" in ports
        r = run_loop(loop, name)
        p, pv = slave(plant, "plant")
        c, cv = slave(path, name)
        meas = loop.controllers[name].get("measurements", ["w"])
        t, h, every = r.time, 0.001, 10
        w = [p.getReal([pv["w"]])[0]]
        for k in range(len(t) - 1):
            if k % every == 0:
                c.setReal([cv["w_ref"]] + [cv[m] for m in meas],
                          [1.0] + [p.getReal([pv[m]])[0] for m in meas])
                p.setReal([pv["V"]], c.getReal([cv["V"]]))
                c.doStep(t[k], every * h)
            p.doStep(t[k], h)
            w.append(p.getReal([pv["w"]])[0])
        for s in (p, c):
            s.terminate()
            s.freeInstance()
        np.testing.assert_allclose(w, r.y["w"], rtol=0, atol=1e-9, err_msg=name)


# ---------------------------------------------------------------- reports
def _page(folder: Path) -> str:
    from tests.test_report import CHROMIUM, render

    if CHROMIUM is None:
        pytest.skip("chromium is not installed: `bash .ci/browser` installs it")
    seen = render(folder / "index.html")
    assert seen["broken-images"] == "0" and seen["script-errors"] == "0"
    return seen["dom"]


@pytest.mark.compile
@pytest.mark.slow
def test_the_step_monte_carlo_and_test_pages_carry_their_numbers(tmp_path):
    """Read in headless Chromium: the step page its figures, the Monte Carlo
    page the failure rate per controller, the parameter ranges, the
    percentiles and the worst sample, the test page each requirement, limit,
    measured value and verdict (the numbers of summary.json)."""
    import json

    loop = LOOPS / "dcmotor.toml"
    assert main(["-q", "study", "step", "--loop", str(loop), "--controller", "pi", "--out",
                 str(tmp_path / "step")]) == 0
    dom = _page(tmp_path / "step")
    f = json.loads((tmp_path / "step" / "summary.json").read_text())["figures"]["w"]
    for text in ("rise to target [s]", "SettlingTime [s]", f"{f['rise_to_target_s']:.3f}",
                 f"{f['settling_to_target_s']:.3f}", f"{f['step_info']['Overshoot']:.2f}"):
        assert text in dom, text
    assert main(["-q", "study", "montecarlo", "--loop", str(loop), "--samples", "4",
                 "--controllers", "p,pi", "--workers", "1", "--out", str(tmp_path / "mc")]) == 0
    dom = _page(tmp_path / "mc")
    s = json.loads((tmp_path / "mc" / "summary.json").read_text())
    assert "failed [%]" in dom and "worst flights" in dom
    for c, figs in s["controllers"].items():
        assert f"<td>{c}</td><td>{100 * figs['failure_rate']:.1f}</td>" in dom
    for k, d in s["parameters"].items():
        assert f"<td>{k}</td><td>uniform</td><td>{d['low']:.4g}</td><td>{d['high']:.4g}</td>" \
            in dom
    assert dom.count("<img") == 2                    # the box plots and the worst flights
    spec = tmp_path / "spec.toml"
    spec.write_text(f'[[test]]\nname = "pi step"\nloop = "{loop}"\ncontroller = "pi"\n'
                    "require = { overshoot_max_pct = 0.5, settling_max_s = 2.0 }\n")
    assert main(["-q", "test", str(spec), "--out", str(tmp_path / "t")]) == 1
    dom = _page(tmp_path / "t")
    t = json.loads((tmp_path / "t" / "summary.json").read_text())["tests"][0]
    for v in t["requirements"]:
        assert f"{v['measured']:.4g}" in dom and f"&lt;= {v['limit']:g}" in dom
    assert "<td>FAIL</td>" in dom and "<td>pass</td>" in dom


@pytest.mark.compile
def test_the_loop_figure_carries_units_limits_and_distinct_curves():
    """Read from matplotlib's artists: every axis labelled with its unit,
    the supply's limits drawn on the command, the PI and the fuzzy PI (which
    lie almost on each other) in different line styles."""
    from toolbox.analysis.loop_studies import loop_figure

    loop = load_loop(LOOPS / "dcmotor.toml")
    runs = [run_loop(loop, c) for c in ("pi", "fuzzy_pi")]
    fig = loop_figure(runs, "t", loop)
    ax_w, ax_v = fig.axes
    assert ax_w.get_ylabel() == "w [rad/s]" and ax_v.get_ylabel() == "command V [V]"
    assert ax_v.get_xlabel() == "t [s]"
    limits = sorted(ln.get_ydata()[0] for ln in ax_v.lines if ln.get_linestyle() == "--"
                    and ln.get_color() == "tab:red")
    assert limits == [-24.0, 24.0]
    styles = {ln.get_label(): ln.get_linestyle() for ln in ax_w.lines}
    assert styles["pi"] != styles["fuzzy_pi"]


def test_a_failed_baseline_plot_draws_the_baseline_its_band_and_the_first_time_out(tmp_path):
    from toolbox import testing

    t = np.linspace(0, 2, 201)
    base = 1 - np.exp(-t)
    y = base.copy()
    y[150:] += 0.01                               # leaves a 1e-9 band at t = 1.5 s
    resp = testing.StepResponse("r", "fmu", t, {"y": y}, {"y": 0.0}, {"y": 1.0}, {})
    c = testing.compare_traces(t, y, t, base, abs_tol=1e-9)
    resp.baseline = {"y": {"lower": c["lower"], "upper": c["upper"], "of": "b.csv"}}
    fig = testing.response_figure(resp)
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.lines]
    assert "baseline of y" in labels
    marker = [ln for ln in ax.lines if ln.get_label().startswith("first out of the band")]
    assert marker and marker[0].get_xdata()[0] == pytest.approx(1.5)
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert np.ptp(band) > 0 and band.max() - band.min() >= 0.008 * np.ptp(y) - 1e-12
