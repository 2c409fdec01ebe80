"""A fuzzy system from a file as a loop controller (``kind = "fis"``), and
the controller-kind registry it is one entry of.

Expectations from outside the code under test: the closed loop against a
simulation written here (the fuzzy system by the engine's numpy evaluation,
the motor by its exact zero-order-hold discretisation); the Sugeno system's
margins against python-control on the incremental PI it equals at small
signals; the exported controller FMU in a plain FMPy loop against the
toolbox's run; the tuned file reproducing its objective.
"""
import shutil
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from toolbox import config
from toolbox.analysis.loop_studies import (
    loop_cost,
    loop_margins,
    loop_margins_study,
    loop_tune,
    run_loop,
)
from toolbox.cli import main
from toolbox.control.fuzzy import FuzzySystem
from toolbox.loops import load_loop

LOOPS = Path(__file__).resolve().parents[2] / "studies" / "loops"


@pytest.fixture
def loop_dir(tmp_path):
    for f in ("dcmotor_fis.toml", "motor_gauss.fis", "motor_sugeno.fis"):
        shutil.copy(LOOPS / f, tmp_path / f)
    return tmp_path


def _motor_exact(h):
    """The tutorial motor (R 1, L 0.5, K 0.01, J 0.01, b 0.1) discretised exactly."""
    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1
    A = np.array([[-R / L, -K / L], [K / J, -b / J]])        # states i, w
    B = np.array([[1 / L], [0.0]])
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * h)
    return M[:2, :2], M[:2, 2]


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("name", ["gauss", "sugeno"])
def test_the_fis_loop_equals_a_simulation_written_here(loop_dir, name):
    loop = load_loop(loop_dir / "dcmotor_fis.toml")
    c = loop.controllers[name]
    system = FuzzySystem.from_file(loop_dir / c["file"])
    r = run_loop(loop, name)
    h, dt = c["period"], loop.step
    Ad, Bd = _motor_exact(dt)
    x = np.zeros(2)
    ge, gd = c["input_gains"]
    G = c["output_gain"][0]
    u = 0.0
    e_prev = None
    ws = []
    steps = round(loop.duration / dt)
    for k in range(steps + 1):
        w = x[1]
        ws.append(w)
        if k % round(h / dt) == 0:                # the controller's sample
            e = 1.0 - w
            de = 0.0 if e_prev is None else (e - e_prev) / h
            F = float(system.evaluate([np.array(ge * e), np.array(gd * de)])["du"])
            u = min(max(u + h * G * F, -24.0), 24.0)
            e_prev = e
        x = Ad @ x + Bd * u
    np.testing.assert_allclose(r.y["w"], np.array(ws)[:len(r.y["w"])], atol=1e-9)
    assert r.figures["w"]["reached"] and abs(r.figures["w"]["final_value"] - 1) < 1e-3


def test_the_sugeno_margins_equal_python_controls_on_its_small_signal_pi(loop_dir):
    """Its slopes are 1 at the origin: u_k = u_(k-1) + h G (ge e + gd de)."""
    import control

    loop = load_loop(loop_dir / "dcmotor_fis.toml")
    m = loop_margins(loop, "sugeno")
    c = loop.controllers["sugeno"]
    h, (ge, gd), G = c["period"], c["input_gains"], c["output_gain"][0]
    z = control.TransferFunction.z
    C = h * G * (ge + gd * (1 - 1 / z) / h) / (1 - 1 / z)
    C = control.TransferFunction(C.num, C.den, h)
    P = control.c2d(control.tf([0.01], [0.005, 0.06, 0.1001]), h, "zoh")
    gm, pm, _, _, wgc, _ = control.stability_margins(C * P)
    assert m["gain_margin"] == pytest.approx(gm, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert m["gain_crossover_rad_s"] == pytest.approx(wgc, rel=1e-6)
    assert m["closed_loop_stable"] and m["notes"] == [] and "Jacobian" in m["how"]


@pytest.mark.slow
def test_a_kink_or_a_flat_system_at_the_operating_point_is_said(loop_dir):
    """A dead zone at 0 (every slope 0) and a kink (one-sided slopes differ)."""
    (loop_dir / "dead.fll").write_text("""Engine: dead
InputVariable: e
  range: -1 1
  term: n Ramp -0.2 -1
  term: p Ramp 0.2 1
OutputVariable: u
  range: -1 1
  aggregation: Maximum
  defuzzifier: WeightedAverage TakagiSugeno
  default: 0
  term: n Constant -1
  term: p Constant 1
RuleBlock: r
  activation: General
  rule: if e is n then u is n
  rule: if e is p then u is p
""")
    (loop_dir / "kink.fll").write_text("""Engine: kink
InputVariable: e
  range: -1 1
  term: n Ramp 0 -1
  term: p Ramp 0 1
  term: z Triangle -1 0 1
OutputVariable: u
  range: -1 1
  aggregation: Maximum
  defuzzifier: WeightedAverage TakagiSugeno
  default: 0
  term: n Constant -1
  term: p Constant 0.5
  term: z Constant 0
RuleBlock: r
  activation: General
  rule: if e is n then u is n
  rule: if e is p then u is p
  rule: if e is z then u is z
""")
    text = (loop_dir / "dcmotor_fis.toml").read_text()
    text += ('\n[controllers.dead]\nkind = "fis"\nperiod = 0.01\nfile = "dead.fll"\n'
             'output_gain = 20.0\n\n[controllers.kink]\nkind = "fis"\nperiod = 0.01\n'
             'file = "kink.fll"\noutput_gain = 20.0\n')
    (loop_dir / "more.toml").write_text(text)
    loop = load_loop(loop_dir / "more.toml")
    dead = loop_margins(loop, "dead")
    assert any("every slope" in n for n in dead["notes"])
    kink = loop_margins(loop, "kink")
    # by hand: u = e left of 0 (n and z fire), u = e / 2 right of it (p and z)
    note, = [n for n in kink["notes"] if "not defined at the operating point" in n]
    left, right = (float(note.split(f"{side} [")[1].split("]")[0]) for side in ("left", "right"))
    assert "'e'" in note and left == pytest.approx(1.0, rel=1e-6) and \
        right == pytest.approx(0.5, rel=1e-6)
    s = loop_margins_study(loop_dir / "more.toml", loop_dir / "m", ["dead", "kink", "pi"])
    table = (loop_dir / "m" / "table.md").read_text()
    assert f"- kink: note: {note}" in table and "- dead: note: every slope" in table
    assert s["controllers"]["pi"]["notes"] == []


@pytest.mark.compile
@pytest.mark.slow
def test_the_exported_fis_controller_runs_in_fmpy_to_the_toolboxs_commands(loop_dir):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    loop = load_loop(loop_dir / "dcmotor_fis.toml")
    for name in ("gauss", "sugeno"):
        path = loop_dir / f"{name}.fmu"
        assert main(["export", "controller", "--loop", str(loop_dir / "dcmotor_fis.toml"),
                     "--controller", name, "--out", str(path)]) == 0
        r = run_loop(loop, name)
        t, w, u = r.time, r.y["w"], r.u["V"]
        md = read_model_description(str(path))
        assert "read its outputs, then call doStep" in md.description
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        h = loop.controllers[name]["period"]
        every = round(h / loop.step)
        got, want = [], []
        for k in range(0, len(t) - 1, every):
            # the loop's own names on the ports: the reference, the measurement, the command
            fmu.setReal([vr["w_ref"], vr["w"]], [1.0, float(w[k])])
            got.append(fmu.getReal([vr["V"]])[0])
            want.append(float(u[k]))
            fmu.doStep(t[k], h)
        fmu.terminate()
        fmu.freeInstance()
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)


@pytest.mark.compile
@pytest.mark.slow
def test_monte_carlo_and_tuning_take_a_fis_controller(loop_dir):
    import csv

    path = loop_dir / "dcmotor_fis.toml"
    from toolbox.analysis.montecarlo import montecarlo_study

    s = montecarlo_study(path, loop_dir / "mc", samples=3, controllers=["sugeno"],
                         workers=1, progress=False)
    assert s.controllers["sugeno"].failure_rate == 0.0
    # a sample is the plain run on its drawn plant
    row = next(csv.DictReader((loop_dir / "mc" / "flights.csv").open()))
    plant = {k: float(row[k]) for k in ("J", "K", "b")}
    r = run_loop(load_loop(path), "sugeno", {"name": "sample 0", "parameters": plant})
    assert float(row["w.settling_to_target_s"]) == pytest.approx(r.figures["w"]["settling_to_target_s"],
                                                           abs=1e-12)
    t = loop_tune(path, "sugeno", loop_dir / "tune", max_evaluations=12)
    assert t["objective_after"] <= t["objective_before"]
    assert set(t["parameters"]) == {"input_gains[0]", "input_gains[1]", "output_gain[0]"}
    tuned = (loop_dir / "tune" / "sugeno_tuned.toml").read_text()
    assert 'kind = "fis"' in tuned and "derivative" not in tuned and "integral" not in tuned
    text = path.read_text()
    start = text.index("[controllers.sugeno]")
    end = text.index("[step]")
    (loop_dir / "tuned.toml").write_text(text[:start] + tuned.split("\n", 1)[1] + "\n"
                                         + text[end:])
    loop = load_loop(loop_dir / "tuned.toml")
    runs = [run_loop(loop, "sugeno", v) for v in [None, *range(len(loop.variants))]]
    assert loop_cost(runs, loop.objective) == pytest.approx(t["objective_after"], rel=1e-9)


@pytest.mark.parametrize("edit,key,expected", [
    (('file = "motor_sugeno.fis"', 'file = "nope.fis"'), "controllers.sugeno.file",
     "a fuzzy system file that exists"),
    (('inputs = ["error", "rate"]\ninput_gains = [1.0, 0.5]',
      'inputs = ["error"]'), "controllers.sugeno.inputs", "2 signals, one per input"),
    (('inputs = ["error", "rate"]\ninput_gains = [1.0, 0.5]',
      'inputs = ["error", "speed"]\ninput_gains = [1.0, 0.5]'),
     "controllers.sugeno", None),
    (('inputs = ["error", "rate"]\ninput_gains = [1.0, 0.5]',
      'inputs = ["error", "rate-1"]\ninput_gains = [1.0, 0.5]'), "controllers.sugeno.inputs",
     "is not a signal"),
    (('structure = "pi"', 'structure = "pi"\nki = 1.0'),
     "controllers.sugeno.ki", "no ki"),
    (('structure = "pi"', 'structure = "pd+i"'),
     "controllers.sugeno.ki", r"the integral gain of the pd\+i structure"),
    (('structure = "pi"', 'structure = "pid"'),
     "controllers.sugeno.structure", "one of"),
    (('input_gains = [1.0, 0.5]', 'input_gains = [1.0, 0.5, 2.0]'),
     "controllers.sugeno.input_gains", "a number or a list of 2"),
    (('file = "motor_sugeno.fis"', 'file = "motor_sugeno.fis"\nkp = 1.0'),
     "controllers.sugeno.kp", "unknown key; the keys here are: period, file"),
])
def test_a_fis_controller_table_with_a_mistake_is_one_line(loop_dir, capsys, edit, key,
                                                           expected):
    text = (loop_dir / "dcmotor_fis.toml").read_text()
    assert edit[0] in text[text.index("[controllers.sugeno]"):]
    at = text.index("[controllers.sugeno]")
    head, tail = text[:at], text[at:]
    (loop_dir / "bad.toml").write_text(head + tail.replace(*edit, 1))
    if expected is None:                  # a plant output that does not exist: at the run
        assert main(["study", "step", "--loop", str(loop_dir / "bad.toml"), "--controller",
                     "sugeno", "--out", str(loop_dir / "o")]) == 2
        err = capsys.readouterr().err
        assert "speed" in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
        return
    with pytest.raises(config.ConfigError, match=expected) as info:
        load_loop(loop_dir / "bad.toml")
    assert f"{loop_dir / 'bad.toml'}: {key}" in str(info.value)


@pytest.mark.compile
def test_a_controller_kind_registered_elsewhere_is_a_kind_of_every_loop_file(loop_dir):
    """A bang-bang controller, registered here: loop files, the step study and
    the tuner take it with nothing else changed."""
    import casadi as ca

    from toolbox.control.kinds import KINDS, LoopKind, register_kind
    from toolbox.control.kinds.common import clip, commands, limits, measurements

    def build(loop, name, c, y0, parameters, small_signal=False):
        from toolbox.core.casadi_model import ModelBuilder

        mb = ModelBuilder(name, "bang-bang", sample_period=c["period"])
        ref = mb.input("ref", 1)
        y = measurements(mb, 1)
        lo, hi = limits(loop)
        u = clip(ca.vertcat(c["level"] * ca.sign(ref - y) * ca.fmin(1, ca.fabs(ref - y) /
                                                                   c["band"])), lo, hi)
        commands(mb, u)
        return mb.build()

    register_kind(LoopKind("bangbang", "bang-bang with a band",
                           {"level": config.Number("V", gt=0), "band": config.Number("", gt=0)},
                           lambda loop, key, c: None, build, tunable=("level", "band")))
    try:
        text = (loop_dir / "dcmotor_fis.toml").read_text()
        text += '\n[controllers.bb]\nkind = "bangbang"\nperiod = 0.01\nlevel = 12.0\nband = 0.2\n'
        (loop_dir / "bb.toml").write_text(text)
        r = run_loop(loop_dir / "bb.toml", "bb")
        # inside its band it is a proportional controller, kp = 60 V s/rad: the
        # speed settles where kp G(0) / (1 + kp G(0)) says, G(0) = K / (b R + K^2)
        g0 = 0.01 / (0.1 * 1.0 + 0.01 ** 2)
        assert r.figures["w"]["final_value"] == pytest.approx(60 * g0 / (1 + 60 * g0),
                                                                 rel=1e-3)
        t = loop_tune(loop_dir / "bb.toml", "bb", loop_dir / "t", max_evaluations=4)
        assert set(t["parameters"]) == {"level", "band"}
    finally:
        KINDS.pop("bangbang")


def test_a_requirement_file_tests_a_fis_controller(loop_dir, capsys):
    """``toolbox test`` takes the Sugeno controller of a loop file: its trace
    recorded reaches the reference (the integral of the PI structure leaves
    no steady error), and the weaker magnet's variant leaves the band."""
    from toolbox import testing

    spec = loop_dir / "spec.toml"
    text = f"""[[test]]
name = "sugeno"
loop = "{loop_dir / 'dcmotor_fis.toml'}"
controller = "sugeno"
variant = "VARIANT"
[test.baseline]
file = "sugeno.csv"
abs_tol = 1e-6
"""
    spec.write_text(text.replace("VARIANT", "nominal"))
    assert main(["test", str(spec), "--accept"]) == 0
    assert testing.read_trace(loop_dir / "sugeno.csv", "w")[1][-1] == pytest.approx(1.0,
                                                                                  abs=1e-3)
    assert main(["test", str(spec)]) == 0
    spec.write_text(text.replace("VARIANT", "weak magnet"))
    assert main(["test", str(spec)]) == 1
    assert "FAIL" in capsys.readouterr().out


@pytest.mark.compile
def test_terms_in_the_table_equal_the_same_terms_written_in_the_file(loop_dir):
    """``terms`` replaces a term's parameters (fuzzylite's order: a Gaussian's
    mean, then sigma): the loop equals the one whose FIS file says the same
    in MATLAB's order (gaussmf [sigma mean])."""
    text = (loop_dir / "dcmotor_fis.toml").read_text()
    (loop_dir / "a.toml").write_text(text.replace(
        'file = "motor_gauss.fis"', 'file = "motor_gauss.fis"\nterms = { "e.Z" = [0.1, 0.35] }'))
    fis = (loop_dir / "motor_gauss.fis").read_text()
    old = "[Input1]\nName='e'\nRange=[-1 1]\nNumMFs=3\nMF1='N':'gaussmf',[0.6 -1]\n" \
          "MF2='Z':'gaussmf',[0.6 0]"
    assert old in fis
    (loop_dir / "edited.fis").write_text(fis.replace(old, old.replace("[0.6 0]", "[0.35 0.1]")))
    (loop_dir / "b.toml").write_text(text.replace('file = "motor_gauss.fis"',
                                                  'file = "edited.fis"'))
    a, b = run_loop(loop_dir / "a.toml", "gauss"), run_loop(loop_dir / "b.toml", "gauss")
    c = run_loop(loop_dir / "dcmotor_fis.toml", "gauss")
    np.testing.assert_array_equal(a.y["w"], b.y["w"])
    assert np.max(np.abs(a.y["w"] - c.y["w"])) > 1e-3        # and it is another loop


@pytest.mark.compile
@pytest.mark.slow
def test_tuning_moves_the_terms_on_request(loop_dir):
    path = loop_dir / "dcmotor_fis.toml"
    text = path.read_text()
    path.write_text(text.replace('file = "motor_gauss.fis"',
                                 'file = "motor_gauss.fis"\ntune_terms = ["e.Z", "du"]'))
    t = loop_tune(path, "gauss", loop_dir / "tune", max_evaluations=15)
    moved = [n for n in t["parameters"] if n.startswith("terms.")]
    # e.Z: mean, sigma; du's three triangles: three corners each
    assert moved == ["terms.e.Z[0]", "terms.e.Z[1]"] + [f"terms.du.{k}[{i}]"
                                                         for k in "NZP" for i in range(3)]
    assert t["parameters"]["terms.e.Z[1]"]["before"] == 0.6
    assert t["objective_after"] < t["objective_before"]
    tuned = (loop_dir / "tune" / "gauss_tuned.toml").read_text()
    assert 'terms = { "e.Z" = [' in tuned and 'tune_terms = ["e.Z", "du"]' in tuned
    start, end = text.index("[controllers.gauss]"), text.index("[controllers.sugeno]")
    (loop_dir / "tuned.toml").write_text(text[:start] + tuned.split("\n", 1)[1] + "\n"
                                         + text[end:])
    loop = load_loop(loop_dir / "tuned.toml")
    runs = [run_loop(loop, "gauss", v) for v in [None, *range(len(loop.variants))]]
    assert loop_cost(runs, loop.objective) == pytest.approx(t["objective_after"], rel=1e-9)


@pytest.mark.parametrize("extra,key,expected", [
    ('terms = { "x.Z" = [0.0, 0.5] }', "controllers.gauss.terms", "has no variable 'x'"),
    ('terms = { "e.Q" = [0.0, 0.5] }', "controllers.gauss.terms", "the terms of 'e' are N, Z, P"),
    ('terms = { "e.Z" = [0.0] }', 'controllers.gauss.terms."e.Z"', "the 2 parameters of its "
     "Gaussian"),
    ('terms = { "du.Z" = [0.5, 0.0, 1.0] }', "controllers.gauss.terms", "left <= top <= right"),
    ('tune_terms = ["e.Q"]', "controllers.gauss.tune_terms", "the terms of 'e' are"),
    ('tune_terms = ["speed"]', "controllers.gauss.tune_terms", "no variable 'speed'"),
])
def test_a_mistake_in_the_terms_is_one_line(loop_dir, extra, key, expected):
    text = (loop_dir / "dcmotor_fis.toml").read_text()
    (loop_dir / "bad.toml").write_text(text.replace('file = "motor_gauss.fis"',
                                                    f'file = "motor_gauss.fis"\n{extra}'))
    with pytest.raises(config.ConfigError, match=expected) as info:
        load_loop(loop_dir / "bad.toml")
    assert f"{loop_dir / 'bad.toml'}: {key}" in str(info.value)
