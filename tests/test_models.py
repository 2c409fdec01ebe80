"""The model registry: the quad-rotor as one entry among others, a user's
plant in three files, and the quad-rotor's comparison as a loop file."""
import json
import math
from pathlib import Path

import control
import numpy as np
import pytest

from toolbox.analysis.loop_studies import run_loop
from toolbox.cli import main
from toolbox.loops import load_loop
from toolbox.plants import MODELS, model_kind
from toolbox.resources import studies_dir

QUAD_LOOP = studies_dir() / "loops" / "quadrotor.toml"


def test_the_registry_holds_the_quadrotor_and_the_dc_motor_with_their_parameter_files():
    from toolbox.plants.dc_motor import DC_MOTOR

    assert {"quadrotor", "dc_motor"} <= set(MODELS)
    # the motor's parameter file holds the tutorial's values (the module's table)
    assert model_kind("dc_motor").nominal() == DC_MOTOR
    quad = model_kind("quadrotor")
    model = quad.build()
    x0, u0 = quad.trim(model)
    p = quad.nominal()
    # hover: each rotor carries a quarter of the weight; the mixer of Eq. 3.10
    np.testing.assert_allclose(u0, p["m"] * p["g"] / 4, rtol=1e-9)
    np.testing.assert_allclose(quad.mixer @ u0, [p["m"] * p["g"], 0, 0, 0], atol=1e-12)
    assert set(quad.controller_kinds()) == {"fuzzy", "fuzzy_i", "pid", "lqr"}


@pytest.mark.compile
@pytest.mark.slow
def test_linearize_and_export_take_any_built_in_model(tmp_path, capsys):
    """`toolbox linearize dc_motor` gives the armature and shaft equations'
    matrices; `toolbox export dc_motor` an FMU that FMPy runs to the motor's
    static gain K / (b R + K^2)."""
    import fmpy

    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1
    out = tmp_path / "lin.json"
    assert main(["linearize", "dc_motor", "--out", str(out)]) == 0
    lin = json.loads(out.read_text())
    np.testing.assert_allclose(lin["A"], [[-R / L, -K / L], [K / J, -b / J]], rtol=1e-12)
    np.testing.assert_allclose(lin["B"], [[1 / L], [0.0]], rtol=1e-12)
    fmu = tmp_path / "motor.fmu"
    assert main(["export", "dc_motor", "--out", str(fmu)]) == 0
    signals = np.array([(0.0, 1.0), (5.0, 1.0)], dtype=[("time", float), ("V", float)])
    res = fmpy.simulate_fmu(str(fmu), stop_time=5.0, output_interval=0.01, input=signals,
                            output=["w"])
    assert res["w"][-1] == pytest.approx(K / (b * R + K ** 2), rel=1e-4)
    assert main(["export", "dc_motor", "--rotor-dynamics", "--out", str(fmu)]) == 2
    assert "an option of the quadrotor model" in capsys.readouterr().err


PUBLISHED = json.loads((Path(__file__).parent / "analysis" / "published.json").read_text())


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)) or \
        (isinstance(a, float) and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12))


@pytest.mark.compile
@pytest.mark.parametrize("controller,variant", [("pid", "wind"), ("fuzzy", "wind"),
                                                ("lqr", "nominal"), ("fuzzy_i", "nominal")])
def test_the_quadrotor_loop_file_gives_the_published_comparison(controller, variant):
    """studies/loops/quadrotor.toml runs the 3D step of `toolbox study
    compare`: the figures the comparison published before its runs became
    loop runs (tests/analysis/published.json), a wind disturbance included."""
    loop = load_loop(QUAD_LOOP)
    names = [v["name"] for v in loop.variants]
    r = run_loop(loop, controller, None if variant == "nominal" else names.index(variant))
    pinned = PUBLISHED["compare"][f"{controller} xyz {variant}"]
    for axis in "xyz":
        for k, v in pinned["figures"][axis].items():
            if k != "step_info":
                assert _same(r.figures[axis][k], v), (axis, k)
    for k, v in r.common.items():
        assert _same(v, pinned["common"][k]), k
    assert set(r.common) == {"control_effort_N2s", "peak_tilt_rad", "time_in_saturation_s"}


@pytest.mark.slow
def test_the_quadrotor_loop_files_margins_are_the_published_ones_at_the_plant_input(tmp_path):
    """`toolbox study margins --loop studies/loops/quadrotor.toml`: the
    model's own controllers analysed at hover, broken at u1..u4; the gain,
    phase and delay margins `toolbox study margins` published
    (tests/analysis/published.json), and every closed loop stable."""
    assert main(["--quiet", "study", "margins", "--loop", str(QUAD_LOOP),
                 "--out", str(tmp_path / "m")]) == 0
    s = json.loads((tmp_path / "m" / "summary.json").read_text())["controllers"]
    assert set(s) == {"fuzzy", "fuzzy_i", "pid", "lqr"}
    for c, r in s.items():
        assert r["closed_loop_stable"]
        assert [m["input"] for m in r["loops"]] == ["u1", "u2", "u3", "u4"]
        published = {q["input"]: q for q in PUBLISHED["margins"][c]["loops"]}
        for m in r["loops"]:
            pinned = published[m["input"]]
            for k in ("gain_margin", "gain_margin_lower", "phase_margin_deg", "delay_margin_s",
                      "gain_crossover_rad_s"):
                assert _same(m[k], pinned[k]), (c, m["input"], k)


@pytest.mark.slow
def test_the_quadrotor_loop_file_goes_through_compare_and_montecarlo(tmp_path):
    """Every variant of the file, and random vehicles: a heavier vehicle
    needs more thrust, so the fuzzy cascade (no integral) sags in z and
    fails the 2 % band while PID and LQR settle."""
    text = QUAD_LOOP.read_text().replace("samples = 20", "samples = 3")
    loop = tmp_path / "q.toml"
    loop.write_text(text)
    assert main(["--quiet", "study", "montecarlo", "--loop", str(loop),
                 "--out", str(tmp_path / "mc")]) == 0
    mc = json.loads((tmp_path / "mc" / "summary.json").read_text())["controllers"]
    assert mc["pid"]["failure_rate"] == 0 and mc["lqr"]["failure_rate"] == 0
    assert mc["fuzzy"]["failure_rate"] > 0


@pytest.mark.slow
def test_a_quadrotor_monte_carlo_sample_is_the_plain_run_on_its_vehicle(tmp_path):
    """The model's own controllers in a loop file's Monte Carlo fly as one
    fused batch (only the vehicle's parameters change between samples): each
    sample's figures are those of the plain run, block by block, on the
    vehicle it drew."""
    import csv

    from toolbox.analysis.montecarlo import montecarlo_study

    s = montecarlo_study(QUAD_LOOP, tmp_path / "mc", samples=2, controllers=["pid"],
                         workers=1, progress=False)
    assert s.controllers["pid"].failure_rate == 0.0
    rows = list(csv.DictReader((tmp_path / "mc" / "flights.csv").open()))
    assert len(rows) == 2
    for row in rows:
        vehicle = {k: float(row[k]) for k in ("m", "Ixx", "Iyy")}
        r = run_loop(load_loop(QUAD_LOOP), "pid", {"name": "sample", "parameters": vehicle})
        for o in "xyz":
            for m in ("settling_to_target_s", "overshoot_of_target_percent", "iae"):
                assert float(row[f"{o}.{m}"]) == pytest.approx(r.figures[o][m], rel=1e-12)


def test_a_generic_kind_on_the_quadrotor_is_refused_with_its_own_kinds(tmp_path):
    """One set of kinds per plant (kinds_for): the quad-rotor takes its own."""
    from toolbox.config import ConfigError
    from toolbox.control.kinds import KINDS, kinds_for
    from toolbox.plants import MODELS

    assert list(kinds_for(MODELS["quadrotor"])) == ["fuzzy", "fuzzy_i", "pid", "lqr"]
    assert kinds_for(MODELS["dc_motor"]) is KINDS and kinds_for() is KINDS
    loop = tmp_path / "q.toml"
    loop.write_text(QUAD_LOOP.read_text().replace('kind = "fuzzy_i"', 'kind = "fis"'))
    with pytest.raises(ConfigError, match=r'controllers\.fuzzy_i\.kind: expected one of the '
                       r'quadrotor model\'s own controllers: "fuzzy", "fuzzy_i", "pid", "lqr" '
                       r'\(they drive its vector ports; the generic kinds control scalar '
                       r'outputs\); given "fis"'):
        load_loop(loop)


@pytest.mark.slow
def test_tuning_a_quadrotor_loop_files_own_controller_and_using_its_table(tmp_path):
    """`toolbox tune --loop` on the model's own PID: its design parameters
    (those studies/tune.toml bounds) searched on the file's runs and
    objective; the objective does not rise, the gain file holds the tuned
    values, and the table it writes, pasted into the loop file, gives the
    objective the tuner reported."""
    from toolbox.analysis.loop_studies import loop_cost
    from toolbox.control import controller_kind

    text = QUAD_LOOP.read_text()
    loop_file = tmp_path / "q.toml"
    loop_file.write_text(text[:text.index("[[variants]]")] + '[[variants]]\nname = "wind"\n')
    assert main(["--quiet", "tune", "--loop", str(loop_file), "--controller", "pid",
                 "--max-evaluations", "4", "--out", str(tmp_path / "t")]) == 0
    s = json.loads((tmp_path / "t" / "summary.json").read_text())
    assert s["evaluations"] == 4 and s["objective_after"] <= s["objective_before"]
    values = controller_kind("pid").design_values(s["gain_file"])
    for name, p in s["parameters"].items():
        assert p["lower"] <= p["after"] <= p["upper"]
        assert values[name] == pytest.approx(p["after"], rel=1e-12)
    tuned = (tmp_path / "t" / "pid_tuned.toml").read_text()
    start = text.index("[controllers.pid]")
    end = text.index("[controllers.lqr]")
    mine = tmp_path / "tuned.toml"
    mine.write_text(loop_file.read_text().replace(text[start:end], tuned + "\n"))
    loop = load_loop(mine)
    runs = [run_loop(loop, "pid", v) for v in (None, 0)]
    assert loop_cost(runs, loop.objective) == pytest.approx(s["objective_after"], rel=1e-9)


THREE_FILES = {
    "spring_mass.py": '''
from toolbox.core.casadi_model import ModelBuilder


def build():
    """A mass on a spring with a damper, pushed by a force F."""
    mb = ModelBuilder("spring_mass", "mass, spring, damper")
    x = mb.state("x", unit="m")
    v = mb.state("v", unit="m/s")
    F = mb.input("F", unit="N", default=0.0)
    m = mb.param("m", 1.0, unit="kg")
    k = mb.param("k", 1.0, unit="N/m")
    c = mb.param("c", 1.0, unit="N.s/m")
    mb.derivative(x, v)
    mb.derivative(v, (F - k * x - c * v) / m)
    mb.output("x", x, unit="m")
    mb.output("v", v, unit="m/s")
    return mb.build()
''',
    "bench.toml": '''
[model]
name = "bench"
[params.m]
value = 2.0
unit = "kg"
source = "weighed"
[params.k]
value = 50.0
unit = "N/m"
source = "measured"
[params.c]
value = 4.0
unit = "N.s/m"
source = "measured"
''',
    "loop.toml": '''
[plant]
model = "spring_mass:build"
parameter_file = "bench.toml"
inputs = ["F"]
outputs = ["x"]
step = 0.001
[controllers.p]
kind = "pid"
period = 0.01
kp = 150.0
kd = 10.0
[controllers.pi]
kind = "pid"
period = 0.01
kp = 150.0
ki = 300.0
kd = 10.0
[controllers.lqr]
kind = "lqr"
period = 0.01
measurements = ["x", "v"]
q_integral = 1000.0
r = 0.001
[step]
size = 0.1
duration = 10.0
[[variants]]
name = "stiff"
parameters = { k = 80.0 }
''',
}


def _three_files(tmp_path, monkeypatch, **edits):
    for name, text in THREE_FILES.items():
        for old, new in edits.get(name.replace(".", "_"), ()):
            text = text.replace(old, new)
        (tmp_path / name).write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path / "loop.toml"


@pytest.mark.slow
def test_a_new_plant_is_three_files_its_model_its_parameters_its_loop(tmp_path, monkeypatch):
    """A user's model, parameter file and loop file, nothing else: the
    proportional loop ends at the final-value theorem's kp/(k + kp) of the
    step (G(0) = 1/k with the file's k, and the variant's), PI and LQR at
    the step itself; the margins equal python-control's on the sampled plant."""
    loop = _three_files(tmp_path, monkeypatch)
    assert main(["--quiet", "study", "compare", "--loop", str(loop),
                 "--out", str(tmp_path / "cmp")]) == 0
    runs = json.loads((tmp_path / "cmp" / "summary.json").read_text())["runs"]
    fig = {(r["controller"], r["variant"]): r["figures"]["x"] for r in runs}
    for variant, k in (("nominal", 50.0), ("stiff", 80.0)):
        assert fig["p", variant]["final_value"] == pytest.approx(0.1 * 150 / (k + 150), rel=1e-4)
        assert fig["pi", variant]["final_value"] == pytest.approx(0.1, rel=1e-4)
        assert fig["lqr", variant]["final_value"] == pytest.approx(0.1, rel=1e-4)
    assert main(["--quiet", "study", "margins", "--loop", str(loop),
                 "--out", str(tmp_path / "m")]) == 0
    m = json.loads((tmp_path / "m" / "summary.json").read_text())["controllers"]
    plant = control.tf([1.0], [2.0, 4.0, 50.0])
    Pd = control.c2d(plant, 0.01, "zoh")
    h = 0.01
    # seen from the loop break, the sampled PD (derivative of the measurement,
    # backward Euler with the filter tf = h) is kp + kd/(2h) (z - 1)/(z - 1/2)
    C = 150.0 + control.tf([10.0 / (2 * h), -10.0 / (2 * h)], [1.0, -0.5], h)
    gm, pm, *_ = control.stability_margins(C * Pd, method="frd")
    assert m["p"]["phase_margin_deg"] == pytest.approx(pm, rel=1e-3)
    assert (m["p"]["gain_margin"] == pytest.approx(gm, rel=1e-3) if math.isfinite(gm)
            else not math.isfinite(m["p"]["gain_margin"]))


@pytest.mark.parametrize("edit,key,expected", [
    ({"bench_toml": [('unit = "N/m"', 'unit = "N"')]}, "plant.parameter_file",
     "the unit of model 'spring_mass''s parameter k [N/m]"),
    ({"bench_toml": [("[params.c]", "[params.zeta]")]}, "plant.parameter_file",
     "a parameter of model 'spring_mass'"),
    ({"loop_toml": [('"bench.toml"', '"missing.toml"')]}, "plant.parameter_file",
     "a parameter file that exists"),
])
def test_a_parameter_file_that_does_not_fit_the_model_is_one_line(tmp_path, monkeypatch, capsys,
                                                                  edit, key, expected):
    loop = _three_files(tmp_path, monkeypatch, **edit)
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert f"{loop}: {key}" in err and expected in err, err
    assert not (tmp_path / "o").exists()


def test_a_built_in_models_variant_by_name_equals_its_parameters(tmp_path):
    """builtin = "dc_motor" with the model's variant "heavy rotor" (J
    doubled) is the same loop as the CasADi motor with J = 0.02 given."""
    head = """[plant]
{plant}
inputs = ["V"]
outputs = ["w"]
step = 0.001
[controllers.pi]
kind = "pid"
period = 0.01
kp = 100.0
ki = 200.0
[step]
size = 1.0
duration = 3.0
[[variants]]
name = "heavy rotor"
{params}
"""
    a = tmp_path / "a.toml"
    a.write_text(head.format(plant='builtin = "dc_motor"', params=""))
    b = tmp_path / "b.toml"
    b.write_text(head.format(plant='model = "toolbox.plants.dc_motor:dc_motor"',
                             params="parameters = { J = 0.02 }"))
    ra, rb = run_loop(a, "pi", 0), run_loop(b, "pi", 0)
    np.testing.assert_array_equal(ra.y["w"], rb.y["w"])
    nominal = run_loop(b, "pi")
    assert not np.allclose(nominal.y["w"], rb.y["w"])


QUAD = """[plant]
builtin = "quadrotor"
inputs = ["F"]
outputs = {outputs}
step = 0.001
{plant}
[controllers.c]
{controller}
[step]
size = {size}
duration = 1.0
{tail}
"""


@pytest.mark.parametrize("controller,plant,tail,key,expected", [
    ('kind = "fuzzy"\nperiod = 0.01', "", "", "controllers.c.period",
     "is sampled at its gain file's period"),
    ('kind = "pid"\nkp = 1.0', "", "", "controllers.c.kp", "takes its design from its gain file"),
    ('kind = "fuzz"', "", "", "controllers.c.kind", '"fuzzy_i"'),
    ('kind = "fuzzy"', "[plant.limits]\nF = [0.0, 3.0]", "", "plant.limits",
     "limits its inputs itself"),
    ('kind = "fuzzy"', "", '[[variants]]\nname = "windy"', "variants[0].name",
     "one of the quadrotor model's variants: nominal, mass+30%"),
    ('kind = "fuzzy"', 'parameter_file = "os5"', "", "plant.parameter_file",
     "no vehicle file"),
    ('kind = "pid"', "", "", "plant.outputs", "take a reference for: x, y, z, psi"),
])
def test_a_quadrotor_loop_file_with_a_mistake_is_one_line(tmp_path, capsys, controller, plant,
                                                          tail, key, expected):
    """On the quad-rotor, pid, lqr and fuzzy name its own controllers."""
    wrong = key == "plant.outputs"
    loop = tmp_path / "q.toml"
    loop.write_text(QUAD.format(outputs='["phi"]' if wrong else '["x", "y", "z"]',
                                size="1.0" if wrong else "[1.0, 1.0, 1.0]",
                                plant=plant, controller=controller, tail=tail))
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f"{loop}: {key}" in err and expected in err, err


@pytest.mark.compile
@pytest.mark.slow
def test_the_objective_table_steers_the_tuner(tmp_path):
    """[objective] with no overshoot allowed and a heavy weight on it: the
    tuned PI of the motor overshoots less than the file's PI (1.5 % on the
    nominal motor) and the objective the tuner reports is the one its table
    gives when run again with those weights."""
    from toolbox.analysis.loop_studies import loop_cost, loop_tune

    text = (studies_dir() / "loops" / "dcmotor.toml").read_text()
    text += "\n[objective]\novershoot_limit = 0.0\novershoot_weight = 100.0\nmax_evaluations = 25\n"
    loop_file = tmp_path / "m.toml"
    loop_file.write_text(text)
    before = run_loop(loop_file, "pi").figures["w"]["overshoot_of_target_percent"]
    s = loop_tune(loop_file, "pi", tmp_path / "t")
    assert s["evaluations"] == 25 and s["objective"]["overshoot_weight"] == 100.0
    tuned = json.loads((tmp_path / "t" / "summary.json").read_text())["parameters"]
    loop = load_loop(loop_file)
    loop.controllers["pi"] = {**loop.controllers["pi"],
                              "kp": [tuned["kp[0]"]["after"]], "ki": [tuned["ki[0]"]["after"]]}
    runs = [run_loop(loop, "pi", v) for v in (None, 0, 1)]
    assert loop_cost(runs, loop.objective) == pytest.approx(s["objective_after"], rel=1e-9)
    after = runs[0].figures["w"]["overshoot_of_target_percent"]
    assert before > 1.0 and after < before / 2, (before, after)


TWO_MOTORS = '''
from toolbox.core.casadi_model import ModelBuilder


def build():
    """Two motors in one model, the second with a heavier rotor; each
    voltage also drives the other armature by the factor c (coupled)."""
    mb = ModelBuilder("two_motors", "two DC motors")
    i1, w1, i2, w2 = (mb.state(n) for n in ("i1", "w1", "i2", "w2"))
    V1, V2 = mb.input("V1", default=0.0), mb.input("V2", default=0.0)
    c = mb.param("c", COUPLING)
    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1
    mb.derivative(i1, (V1 + c * V2 - R * i1 - K * w1) / L)
    mb.derivative(w1, (K * i1 - b * w1) / J)
    mb.derivative(i2, (V2 + c * V1 - R * i2 - K * w2) / L)
    mb.derivative(w2, (K * i2 - b * w2) / (2 * J))
    mb.output("w1", w1)
    mb.output("w2", w2)
    return mb.build()
'''


@pytest.mark.parametrize("coupling", [0.0, 0.3])
def test_margins_of_a_two_input_loop_one_loop_at_a_time(tmp_path, monkeypatch, coupling):
    """Two PI loops broken one at a time, the other closed. Decoupled, each
    loop's margins are the single motor's (python-control on its ZOH
    model). Coupled, each loop's frequency response equals the scalar
    algebra of the 2 x 2 loop G = C P (negative feedback) on the unit circle,
    L_i = G_ii - G_io G_oi / (1 + G_oo), from python-control's SISO models."""
    module = f"two_motors_{int(coupling * 10)}"       # one module per coupling
    (tmp_path / f"{module}.py").write_text(TWO_MOTORS.replace("COUPLING", repr(coupling)))
    monkeypatch.syspath_prepend(str(tmp_path))
    loop = tmp_path / "two.toml"
    loop.write_text("""[plant]
model = "MODULE:build"
inputs = ["V1", "V2"]
outputs = ["w1", "w2"]
step = 0.001
[controllers.pi]
kind = "pid"
period = 0.01
kp = [100.0, 60.0]
ki = [200.0, 100.0]
[step]
size = [1.0, 1.0]
duration = 5.0
""".replace("MODULE", module))
    from toolbox.analysis.loop_studies import loop_margins

    m = loop_margins(loop, "pi")
    assert [q["input"] for q in m["loops"]] == ["V1", "V2"] and m["closed_loop_stable"]
    h = 0.01
    z = control.tf([1, 0], [1], h)
    # forward-Euler integral: C(z) = kp + ki h / (z - 1)
    pi = [kp + ki * h / (z - 1) for kp, ki in ((100.0, 200.0), (60.0, 100.0))]
    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1
    motors = [control.c2d(control.tf([K], [j * L, j * R + b * L, b * R + K ** 2]), h, "zoh")
              for j in (J, 2 * J)]
    if coupling == 0.0:
        for q, c, p in zip(m["loops"], pi, motors):
            gm, pm = control.stability_margins(c * p, method="frd")[:2]
            assert q["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
            assert q["gain_margin"] == pytest.approx(gm, rel=1e-6) if math.isfinite(gm) \
                else not math.isfinite(q["gain_margin"])
        return
    # w_k = P_k (V_k + c V_other): the 2 x 2 plant, entry by entry
    P = [[motors[0], coupling * motors[0]], [coupling * motors[1], motors[1]]]
    zs = np.exp(1j * np.logspace(-2, np.log10(np.pi / h) - 0.01, 200) * h)
    for i in (0, 1):
        o = 1 - i
        G = [[np.array([pi[r](zk) * P[r][c](zk) for zk in zs]) for c in (0, 1)]
             for r in (0, 1)]
        expected = G[i][i] - G[i][o] * G[o][i] / (1 + G[o][o])
        ours = np.array([complex(np.asarray(m["L_all"][i](zk)).ravel()[0]) for zk in zs])
        np.testing.assert_allclose(ours, expected, rtol=1e-8)
    assert m["loops"][0]["phase_margin_deg"] != pytest.approx(
        control.stability_margins(pi[0] * motors[0], method="frd")[1], rel=1e-3)  # coupled
