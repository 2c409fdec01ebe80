"""Loop files: any plant, generic controllers, against references from
outside the code (the motor's transfer function, python-control's sampled
loop, the final-value theorem)."""
import json
import math

import control
import numpy as np
import pytest

from toolbox.analysis.loop_studies import run_loop
from toolbox.cli import main
from toolbox.loops import load_loop, lqr_gains
from toolbox.resources import studies_dir

DCMOTOR = studies_dir() / "loops" / "dcmotor.toml"
R, L, K, J, B = 1.0, 0.5, 0.01, 0.01, 0.1


def motor_tf(K=K, J=J):
    """The tutorial's speed transfer function K / ((J s + b)(L s + R) + K^2)."""
    return control.tf([K], [J * L, J * R + B * L, B * R + K ** 2])


def _loop(tmp_path, text, name="l.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


P_ONLY = """[plant]
model = "toolbox.plants.dc_motor:dc_motor"
inputs = ["V"]
outputs = ["w"]
step = 0.001
[controllers.p]
kind = "pid"
period = 0.01
kp = {kp}
[step]
size = 1.0
duration = 10.0
"""


@pytest.mark.parametrize("kp", [5.0, 20.0, 100.0])
def test_proportional_control_ends_at_the_final_value_theorem_and_equals_the_sampled_loop(
        tmp_path, kp):
    """No limits: the loop is linear. At the sample instants the response
    equals python-control's step response of the ZOH-discretised loop
    (feedback(kp c2d(G), 1)); it ends at kp G(0) / (1 + kp G(0))."""
    r = run_loop(_loop(tmp_path, P_ONLY.format(kp=kp)), "p")
    G0 = K / (B * R + K ** 2)
    assert r.figures["w"]["final_value"] == pytest.approx(kp * G0 / (1 + kp * G0), rel=1e-6)
    Td = control.feedback(kp * control.c2d(motor_tf(), 0.01, "zoh"), 1)
    ts = np.arange(0, 1001) * 0.01
    _, yd = control.step_response(Td, ts)
    ours = r.y["w"][::10]
    np.testing.assert_allclose(ours, yd, atol=1e-7)       # RK4 at 1 ms against exact ZOH
    # python-control's figures of python-control's own response, and the run's under
    # their names (overshoot and settling against the final value, not the target)
    from toolbox.analysis.metrics import STEP_INFO, step_metrics

    info = control.step_info(yd, ts)
    mine = step_metrics(ts, ours, 0.0, 1.0)["step_info"]
    for k in STEP_INFO:
        if k == "PeakTime" and info["Overshoot"] < 0.1:
            continue                   # a monotone response: its peak is where it ends
        assert mine[k] == pytest.approx(info[k], rel=1e-4, abs=1e-6), k
    if kp == 100.0:                    # the P loop: 28.58 % of its final value
        assert mine["Overshoot"] == pytest.approx(28.58, abs=0.01)
        assert r.figures["w"]["overshoot_of_target_percent"] < mine["Overshoot"]


@pytest.mark.compile
def test_pi_and_lqr_reach_zero_steady_state_error_in_every_variant():
    loop = load_loop(DCMOTOR)
    for v in (None, 0, 1):
        for c in ("pi", "pid", "lqr", "fuzzy_pi"):
            r = run_loop(loop, c, v)
            m = r.figures["w"]
            assert abs(m["final_value"] - 1.0) < 2e-4, (c, v, m)
            assert not math.isnan(m["settling_to_target_s"]) and not m["diverged"]


def test_the_lqr_design_is_stabilising_and_integrates_the_error():
    loop = load_loop(DCMOTOR)
    d = lqr_gains(loop, "lqr")
    assert np.all(np.abs(d["closed_loop_poles"]) < 1)
    assert d["Kx"].shape == (1, 2) and d["Kz"].shape == (1, 1) and d["Kz"][0, 0] < 0
    # the plant's linearisation is the tutorial's transfer function
    A, Bm, C, D, names, *_ = __import__("toolbox.loops", fromlist=["x"]).plant_linearization(loop)
    ss = control.ss(A, Bm, C[[names.index("w")]], D[[names.index("w")]])
    np.testing.assert_allclose(control.dcgain(ss), control.dcgain(motor_tf()), rtol=1e-12)


def test_a_limit_saturates_and_is_reported(tmp_path):
    text = P_ONLY.format(kp=100.0).replace("step = 0.001\n",
                                           "step = 0.001\n[plant.limits]\nV = [-5.0, 5.0]\n")
    r = run_loop(_loop(tmp_path, text), "p")
    assert max(r.u["V"]) == pytest.approx(5.0) and r.saturation_s["V"] > 0.1


@pytest.mark.compile
@pytest.mark.slow
def test_an_fmu_plant_goes_through_step_and_compare(tmp_path, capsys):
    """The toolbox's lag FMU (T dy/dt = k u - y; co-simulation) as a user's
    plant: PI control reaches the target, and the CLI runs both studies."""
    from toolbox.fmi.examples import build_example

    fmu = build_example("lag", tmp_path, 2)
    loop = _loop(tmp_path, f"""[plant]
fmu = "{fmu.name}"
inputs = ["u"]
outputs = ["y"]
step = 0.01
[plant.parameters]
T = 0.5
[controllers.pi]
kind = "pid"
period = 0.05
kp = 2.0
ki = 4.0
[controllers.fuzzy]
kind = "fuzzy"
integral = true
period = 0.05
kp = 2.0
ki = 4.0
[step]
size = 2.0
duration = 10.0
[[variants]]
name = "slow"
parameters = {{ T = 1.0 }}
""")
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "s")]) == 0
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["controller"] == "pi" and s["figures"]["y"]["final_value"] == pytest.approx(2.0,
                                                                                        abs=1e-3)
    assert main(["study", "compare", "--loop", str(loop), "--workers", "1", "--out",
                 str(tmp_path / "c")]) == 0
    c = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert len(c["runs"]) == 4 and {r["variant"] for r in c["runs"]} == {"nominal", "slow"}
    assert all(abs(r["figures"]["y"]["final_value"] - 2.0) < 1e-2 for r in c["runs"])
    assert "| pi | slow | y | settled |" in (tmp_path / "c" / "table.md").read_text()


@pytest.mark.parametrize("edit, key, expected", [
    (('outputs = ["w"]', 'outputs = ["speed"]'), "plant.outputs", "ports of the plant: w, i"),
    (('kp = 100.0', 'kp = 100.0\n[plant.parameters]\nZ = 1.0'), "plant.parameters.Z",
     "a parameter of model 'dc_motor'"),
    (('step = 0.001\n', 'step = 0.001\n[plant.limits]\nV = [5.0, -5.0]\n'), "plant.limits.V",
     "[min, max] with min < max"),
    (('step = 0.001\n', 'step = 0.001\n[plant.limits]\nI = [0.0, 1.0]\n'), "plant.limits.I",
     "an actuated input: one of V"),
    (('period = 0.01', 'period = 0.0105'), "controllers.p.period",
     "a whole multiple of the plant's step 0.001 s"),
    (('kind = "pid"', 'kind = "pd"'), "controllers.p.kind", 'one of "pid", "lqr", "fuzzy", "fis"'),
    (('kp = 100.0', 'kp = [1.0, 2.0]'), "controllers.p.kp", "a number or a list of 1"),
])
def test_a_loop_file_with_a_mistake_is_one_line_naming_file_and_key(tmp_path, capsys, edit,
                                                                     key, expected):
    loop = _loop(tmp_path, P_ONLY.format(kp=100.0).replace(*edit))
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"{loop}: {key}" in err and expected in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.compile
@pytest.mark.slow
def test_an_lqr_on_a_co_simulation_only_fmu_says_what_is_missing(tmp_path, capsys):
    from toolbox.fmi.examples import build_example

    fmu = build_example("lag", tmp_path, 2)
    loop = _loop(tmp_path, f"""[plant]
fmu = "{fmu.name}"
inputs = ["u"]
outputs = ["y"]
step = 0.01
[controllers.lqr]
kind = "lqr"
period = 0.05
[step]
duration = 1.0
""")
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "plant.fmu: expected a model-exchange FMU for an LQR design (this one is " \
           "co-simulation only" in err


MOTOR_FMU = """[plant]
fmu = "{fmu}"
interface = "{interface}"
solver = "rk4"
substeps = 10
inputs = ["V"]
outputs = ["w"]
step = 0.001
[plant.limits]
V = [-24.0, 24.0]
[controllers.pi]
kind = "pid"
period = 0.01
kp = 100.0
ki = 200.0
[controllers.lqr]
kind = "lqr"
period = 0.01
measurements = ["w", "i"]
q = [0.0, 1.0]
q_integral = 100.0
r = 0.01
[step]
size = 1.0
duration = 3.0
[[variants]]
name = "heavy rotor"
parameters = {{ J = 0.02 }}
"""


@pytest.fixture(scope="module")
def motor_fmu(example_fmu):
    return example_fmu("dc_motor")


@pytest.mark.compile
@pytest.mark.slow
def test_the_motor_fmu_and_the_casadi_motor_give_the_same_loops(tmp_path, motor_fmu):
    """The motor FMU of our own C (model exchange, RK4 with 10 sub-steps: the
    CasADi block's integrator) against the CasADi motor, PI and LQR (the
    LQR designed on the FMU's own directional derivatives), nominal and with
    the heavier rotor: equal to 1e-9. Co-simulation (the FMU's internal
    Euler at 10 us) to 1e-3."""
    ours = load_loop(DCMOTOR)
    me = _loop(tmp_path, MOTOR_FMU.format(fmu=motor_fmu, interface="me"), "me.toml")
    cs = _loop(tmp_path, MOTOR_FMU.format(fmu=motor_fmu, interface="cs"), "cs.toml")
    for c in ("pi", "lqr"):
        for v in (None, 0):
            a, b = run_loop(ours, c, v), run_loop(me, c, v)
            n = len(b.time)
            np.testing.assert_allclose(b.y["w"], a.y["w"][:n], rtol=0, atol=1e-9)
            np.testing.assert_allclose(b.u["V"], a.u["V"][:n], rtol=0, atol=1e-7)
    a, b = run_loop(ours, "pi"), run_loop(cs, "pi")
    n = len(b.time)
    np.testing.assert_allclose(b.y["w"], a.y["w"][:n], rtol=0, atol=1e-3)
    Kfmu, Kcas = lqr_gains(load_loop(me), "lqr")["K"], lqr_gains(ours, "lqr")["K"]
    np.testing.assert_allclose(Kfmu, Kcas, rtol=1e-9)


@pytest.mark.slow
def test_a_monte_carlo_over_an_fmu_plant_reproduces_a_hand_run_flight(tmp_path, motor_fmu):
    from toolbox.analysis.montecarlo import draw, montecarlo_study

    text = MOTOR_FMU.format(fmu=motor_fmu, interface="cs") + \
        "[montecarlo]\nsamples = 6\nseed = 4\n[montecarlo.parameters]\nJ = [0.008, 0.02]\n"
    loop_file = _loop(tmp_path, text)
    s = montecarlo_study(loop_file, tmp_path / "mc", controllers=["pi"], workers=2,
                         progress=False)
    assert s.samples == 6 and s.controllers["pi"].failure_rate == 0.0
    rows = (tmp_path / "mc" / "flights.csv").read_text().splitlines()
    header = rows[0].split(",")
    plants = draw(load_loop(loop_file))
    assert all(0.008 <= p["parameters"]["J"] <= 0.02 for p in plants)
    hand = run_loop(load_loop(loop_file), "pi", plants[3])      # the same flight by hand
    row = dict(zip(header, rows[1 + 3].split(",")))
    assert float(row["J"]) == plants[3]["parameters"]["J"]
    for m in ("settling_to_target_s", "iae", "overshoot_of_target_percent"):
        assert float(row[f"w.{m}"]) == hand.figures["w"][m]


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("controllers", [["pi", "fuzzy_pi", "lqr"]])
def test_a_monte_carlo_on_one_loop_gives_the_flights_built_one_by_one(tmp_path, monkeypatch,
                                                                       controllers):
    """The DC motor's Monte Carlo: PI and the fuzzy PI fly every sample on
    one loop (a fused batch), LQR (designed per sample) one loop per sample;
    the summary equals the one where every flight is built by run_loop."""
    import json

    from toolbox.analysis import montecarlo
    from toolbox.analysis.montecarlo import draw, montecarlo_study

    loop = load_loop(DCMOTOR)
    plants = draw(loop, 12)
    assert montecarlo._on_one_loop(loop, "lqr", plants, 0.02) is None
    assert len(montecarlo._on_one_loop(loop, "pi", plants, 0.02)) == 12
    runs = {}
    for reuse in (True, False):
        if not reuse:
            monkeypatch.setattr(montecarlo, "_on_one_loop", lambda *a: None)
        montecarlo_study(DCMOTOR, tmp_path / str(reuse), samples=12,
                         controllers=controllers, workers=1, progress=False)
        runs[reuse] = json.loads((tmp_path / str(reuse) / "summary.json").read_text())
    a, b = runs[True], runs[False]
    assert a["controllers"].keys() == b["controllers"].keys()
    for c in controllers:
        fa, fb = a["controllers"][c], b["controllers"][c]
        assert fa["failure_rate"] == fb["failure_rate"] and fa["worst"] == fb["worst"]
        assert fa["percentiles"].keys() == fb["percentiles"].keys()
        for m, q in fb["percentiles"].items():
            for k, v in q.items():
                assert fa["percentiles"][m][k] == (None if v is None else pytest.approx(
                    v, rel=1e-12, abs=1e-15))


def test_a_run_that_is_not_whole_super_steps_is_flown_as_the_master_flies_it(tmp_path):
    """5.005 s at 1 ms with a controller at 10 ms: not a whole number of the
    fused loop's super-steps, so the samples of one loop are flown by the
    master (as run_loop flies each), with run_loop's figures."""
    from toolbox.analysis import montecarlo
    from toolbox.analysis.montecarlo import draw

    text = DCMOTOR.read_text().replace("duration = 5.0", "duration = 5.005")
    assert text != DCMOTOR.read_text()
    loop = load_loop(_loop(tmp_path, text))
    plants = draw(loop, 3)
    got = montecarlo._on_one_loop(loop, "pi", plants, 0.02)
    for r, p in zip(got, plants):
        ref = run_loop(loop, "pi", p)
        assert len(r.time) == len(ref.time) == 5006
        for m, v in ref.figures["w"].items():
            if isinstance(v, float):
                assert r.figures["w"][m] == pytest.approx(v, rel=1e-12, abs=1e-15, nan_ok=True)


def test_the_margins_of_the_sampled_loop_equal_python_controls_on_the_zoh_plant():
    """PI (forward-Euler integral: C(z) = kp + ki h / (z - 1)) and P on the
    ZOH-discretised motor, the loop written by hand here: python-control's
    margins of C(z) c2d(G, h, "zoh") are the study's."""
    from toolbox.analysis.loop_studies import loop_margins

    loop = load_loop(DCMOTOR)
    h = 0.01
    z = control.tf([1, 0], [1], h)
    Pd = control.c2d(motor_tf(), h, "zoh")
    for name, C in (("p", 100.0 + 0 * z), ("pi", 100.0 + 200.0 * h / (z - 1))):
        gm, pm, _, wpc, wgc, _ = control.stability_margins(C * Pd, method="frd")
        m = loop_margins(loop, name)
        assert m["gain_margin"] == pytest.approx(gm, rel=1e-6)
        assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
        assert m["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-6)
        assert m["closed_loop_stable"]
    # scaling the PI by its gain margin puts the loop on the edge of stability
    m = loop_margins(loop, "pi")
    C = m["gain_margin"] * 1.02 * (100.0 + 200.0 * h / (z - 1))
    poles = control.feedback(C * Pd, 1).poles()
    assert np.abs(poles).max() > 1


@pytest.mark.compile
def test_a_requirement_file_names_a_loop_file_and_a_controller(tmp_path, capsys):
    """`toolbox test` on loop-file tests: the P's steady-state error under
    the weak magnet (K = 0.008) is 1 - kp G(0) / (1 + kp G(0))."""
    from toolbox import testing

    spec = tmp_path / "spec.toml"
    spec.write_text(f"""[[test]]
name = "pi"
loop = "{DCMOTOR}"
controller = "pi"
[test.require]
settling_max_s = 1.5
steady_state_error_max = 0.001
[[test]]
name = "p weak"
loop = "{DCMOTOR}"
controller = "p"
variant = "weak magnet"
[test.require]
steady_state_error_max = 0.001
""")
    results = testing.run_spec(spec, workers=1)
    assert testing.passed(results[0]) and not testing.passed(results[1])
    G0 = 0.008 / (B * R + 0.008 ** 2)
    (v,) = results[1]["verdicts"]
    assert v.measured == pytest.approx(1 - 100 * G0 / (1 + 100 * G0), rel=1e-5)
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[[test]]\nname = "x"\nloop = "{DCMOTOR}"\ncontroller = "nope"\n')
    assert main(["test", str(bad)]) == 2
    assert "test 'x'.controller: expected a controller of dcmotor.toml: one of p, pi, pid, " \
           "lqr, fuzzy_pi" in capsys.readouterr().err


@pytest.mark.compile
def test_tune_a_loop_controller_and_use_its_table(tmp_path, capsys):
    """`toolbox tune --loop`: the objective does not rise, and the tuned
    table, pasted into the loop file, gives the objective the tuner reported."""
    from toolbox.analysis.loop_studies import loop_cost

    assert main(["--quiet", "tune", "--loop", str(DCMOTOR), "--controller", "pi",
                 "--max-evaluations", "8", "--out", str(tmp_path / "t")]) == 0
    s = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert s["evaluations"] == 8 and s["objective_after"] <= s["objective_before"]
    text = DCMOTOR.read_text()
    head, rest = text.split("[controllers.pi]", 1)
    rest = rest.split("[controllers.pid]", 1)[1]
    tuned = (tmp_path / "t" / "pi_tuned.toml").read_text()
    mine = _loop(tmp_path, head + tuned + "\n[controllers.pid]" + rest, "tuned.toml")
    loop = load_loop(mine)
    runs = [run_loop(loop, "pi", v) for v in (None, 0, 1)]
    assert loop_cost(runs) == pytest.approx(s["objective_after"], rel=1e-9)


@pytest.mark.parametrize("model, expected", [
    ("nosuch.module:fn", "plant.model: module 'nosuch' was not found (looked beside the loop "
     "file"),
    ("toolbox.plants.dc_motor:DC_MOTOR", "(this names a dict)"),
    ("toolbox.plants.dc_motor:", "plant.model: expected MODULE:FUNCTION"),
    ("toolbox.plants.dc_motor:nope", "module 'toolbox.plants.dc_motor' has no function 'nope'"),
    ("missing.py:build", "no Python file"),
    ("math:sqrt", "plant.model: calling it raised TypeError"),
])
def test_a_model_that_is_no_model_function_is_one_line(tmp_path, capsys, model, expected):
    loop = _loop(tmp_path, P_ONLY.format(kp=1.0).replace(
        "toolbox.plants.dc_motor:dc_motor", model))
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.compile
def test_a_loop_that_blows_up_is_reported_as_diverged_not_as_an_error(tmp_path, capsys):
    """Positive feedback (kp < 0) on the motor: the speed grows without bound
    (to inf); the step says DIVERGED and exits 1, the comparison keeps the
    other runs."""
    text = P_ONLY.format(kp=-5000.0).replace("step = 0.001", "step = 0.01").replace(
        "duration = 10.0", "duration = 20.0")
    loop = _loop(tmp_path, text)
    r = run_loop(loop, "p")
    assert r.figures["w"]["diverged"] and math.isnan(r.figures["w"]["overshoot_of_target_percent"])
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 1
    assert "DIVERGED" in capsys.readouterr().out
