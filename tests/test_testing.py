"""Scripted step-response tests: requirement files, the pytest API, JUnit.
Metrics are checked against a first-order lag whose figures are analytic;
pass and fail against responses whose outcome is known."""
import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from toolbox import testing
from toolbox.cli import main
from toolbox.fmi.examples import build_example

T = 0.5


@pytest.fixture(scope="module")
def lag(example_fmu):
    return str(example_fmu("lag"))


@pytest.fixture(scope="module")
def lag_response(lag):
    return testing.step_response(fmu=lag, input="u", output="y", size=1.0, duration=5.0,
                                 step=0.001, start={"T": T}, target=1.0, name="lag")


@pytest.mark.slow
def test_metrics_of_a_first_order_lag_are_analytic(lag_response):
    m = lag_response.metrics["y"]
    assert m["overshoot_of_target_percent"] == 0.0
    assert m["rise_to_target_s"] == pytest.approx(T * math.log(9), abs=2e-3)       # 10-90 %
    assert m["settling_to_target_s"] == pytest.approx(T * math.log(50), abs=2e-3)  # 2 % band
    assert m["iae"] == pytest.approx(T * (1 - math.exp(-5.0 / T)), rel=1e-4)
    assert m["steady_state_error"] == pytest.approx(math.exp(-5.0 / T), rel=1e-3)
    assert lag_response.measured("final_value_min")[0] == pytest.approx(1 - math.exp(-10.0),
                                                                          rel=1e-6)


@pytest.mark.parametrize("key,ok,bad", [
    ("overshoot_max_pct", 0.0, None),
    ("rise_max_s", 1.1, 1.09),
    ("settling_max_s", 1.96, 1.95),
    ("iae_max", 0.5001, 0.499),
    ("steady_state_error_max", 5e-5, 4e-5),
    ("final_value_min", 0.9999, 0.99999),
    ("final_value_max", 1.0, 0.999),
])
def test_each_requirement_passes_and_fails_where_the_analytic_value_says(lag_response, key,
                                                                          ok, bad):
    assert testing.check(lag_response, {key: ok})[0].passed
    if bad is not None:
        v = testing.check(lag_response, {key: bad})[0]
        assert not v.passed and key in v.describe()


def test_tilt_and_saturation_of_a_pure_climb_are_zero():
    """A z step keeps roll and pitch at zero by symmetry, far from the limits."""
    r = testing.step_response(controller="fuzzy", axis="z", size=1.0, duration=5.0)
    assert r.peak_tilt_rad < 1e-12 and r.saturation_s == 0.0
    assert testing.check(r, {"peak_tilt_max_rad": 1e-9, "saturation_max_s": 0.0})[0].passed


def test_the_settling_spread_is_that_of_the_axes():
    r = testing.step_response(controller="fuzzy", axis="xyz", size=10.0, duration=20.0)
    ts = [r.metrics[a]["settling_to_target_s"] for a in "xyz"]
    spread, _ = r.measured("settling_spread_max_pct")
    assert spread == pytest.approx((max(ts) - min(ts)) / min(ts) * 100)
    assert spread < 20 and r.metrics["x"]["overshoot_of_target_percent"] < 0.5   # Figs. 4.5-4.7


def test_assert_step_names_every_violated_requirement(lag_response):
    with pytest.raises(AssertionError) as info:
        testing.assert_step(lag_response, overshoot_max_pct=1.0, settling_max_s=1.0,
                            rise_max_s=0.5)
    msg = str(info.value)
    assert "misses 2 of 3" in msg
    assert "settling_max_s: settling time (2 %) (y) 1.95" in msg and "required <= 1 s" in msg
    assert "rise_max_s: rise time (10-90 %) (y) 1.09" in msg
    assert "overshoot" not in msg.split("\n", 1)[1]
    assert len(testing.assert_step(lag_response, overshoot_max_pct=0.0)) == 1
    with pytest.raises(TypeError, match="unknown requirement 'overshoot'"):
        testing.assert_step(lag_response, overshoot=1)


SPEC = """
[[test]]
name = "lag"
fmu = "example:lag"
input = "u"
output = "y"
duration = 5.0
step = 0.01
start = {{ T = 0.5 }}
target = 1.0
[test.require]
settling_max_s = {settling}
overshoot_max_pct = 0.0

[[test]]
name = "climb"
controller = "fuzzy"
axis = "z"
size = 1.0
duration = 8.0
[test.require]
peak_tilt_max_rad = 0.01
"""


@pytest.mark.slow
def test_a_passing_and_a_failing_file_with_junit(tmp_path, capsys):
    good, bad = tmp_path / "good.toml", tmp_path / "bad.toml"
    good.write_text(SPEC.format(settling=2.0))
    bad.write_text(SPEC.format(settling=1.5))
    assert main(["test", str(good), "--junit", str(tmp_path / "good.xml"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "2 passed, 0 failed" in out and "settling_max_s (y)" in out
    assert main(["test", str(bad), "--junit", str(tmp_path / "bad.xml"),
                 "--out", str(tmp_path / "out")]) == 1
    assert "1 passed, 1 failed" in capsys.readouterr().out
    g = ET.parse(tmp_path / "good.xml").getroot()
    assert g.get("tests") == "2" and g.get("failures") == "0"
    b = ET.parse(tmp_path / "bad.xml").getroot()
    cases = {tc.get("name"): tc for tc in b.iter("testcase")}
    assert set(cases) == {"lag", "climb"} and b.get("failures") == "1"
    (fail,) = cases["lag"].findall("failure")
    assert fail.get("message").startswith("settling_max_s: settling time (2 %) (y) 1.9")
    assert "required <= 1.5 s" in fail.get("message")
    assert not cases["climb"].findall("failure")
    props = {p.get("name"): float(p.get("value")) for p in cases["lag"].iter("property")}
    assert props["settling_max_s"] == pytest.approx(T * math.log(50), abs=0.011)
    # the output folder: summary, a CSV and a plot per test
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["passed"] == 1 and s["failed"] == 1
    assert len(list((tmp_path / "out" / "responses").glob("*.csv"))) == 2
    assert len(list((tmp_path / "out" / "plots").glob("*.png"))) == 2
    first = (tmp_path / "out" / "summary.json").read_bytes()
    assert main(["test", str(bad), "--out", str(tmp_path / "out")]) == 1
    assert (tmp_path / "out" / "summary.json").read_bytes() == first      # reruns identical


BAD = [
    ("[[test]]\nname = 'a'\ncontroller = 'fuzzy'\ncolour = 1\n",
     "test 'a'.colour: unknown key; the keys here are: name, require, controller"),
    ("[[test]]\nname = 'a'\ncontroller = 'fuzy'\n",
     "test 'a'.controller: expected one of \"fuzzy\", \"fuzzy_i\", \"pid\", \"lqr\" or PATH.fmu; "
     "given \"fuzy\""),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\naxis = 'w'\n",
     "test 'a'.axis: expected one of \"x\", \"y\", \"z\", \"yaw\", \"xyz\"; given \"w\""),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\nsize = true\n",
     "test 'a'.size: expected a finite number >= -100 and <= 100 and not 0 [m, rad for yaw]; "
     "given true"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\nduration = -1\n",
     "test 'a'.duration: expected a finite number > 0 and <= 600 [s]; given -1"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\n[test.require]\nsettle = 1\n",
     "test 'a'.require.settle: unknown key; the keys here are: overshoot_max_pct"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\n[test.require]\nrise_max_s = -1\n",
     "test 'a'.require.rise_max_s: expected a finite number >= 0 [s]; given -1"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\naxis = 'x'\n[test.require]\n"
     "settling_spread_max_pct = 5\n", "applies to xyz steps only"),
    ("[[test]]\nname = 'a'\nfmu = 'example:lag'\ninput = 'u'\noutput = 'y'\n[test.require]\n"
     "peak_tilt_max_rad = 1\n", "applies to quad-rotor loops only"),
    ("[[test]]\nname = 'a'\nfmu = 'nope.fmu'\ninput = 'u'\noutput = 'y'\n",
     "test 'a'.fmu: expected an FMU that exists"),
    ("[[test]]\nname = 'a'\nfmu = 'example:lag'\ninput = 'u'\noutput = 'y'\nstep = 0.3\n"
     "duration = 1.0\n", "test 'a'.duration: expected a whole number of steps of 0.3 s; given 1"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\n[[test]]\nname = 'a'\ncontroller = 'lqr'\n",
     "test 'a'.name: expected a name no other test has"),
    ("title = 'x'\n", "test: expected a list of at least 1 tables; given nothing (missing)"),
    ("[[test]]\ncontroller = 'pid'\n", "test[0].name: expected a non-empty string; given nothing"),
    ("[[test]\n", "spec.toml, line 1: not valid TOML"),
    ("tests = 1\n", "tests: unknown key; the keys here are: title, test"),
    ("[[test]]\nname = 'a'\ncontroller = 'pid'\n[test.require]\nfinal_value_min = 2\n"
     "final_value_max = 1\n", "test 'a'.require: expected final_value_min <= final_value_max; "
     "given 2 > 1"),
    ("[[test]]\nname = 'a'\nfmu = 'example:lag'\ninput = 'u'\noutput = 'y'\nfmi = 2.0\n",
     "test 'a'.fmi: expected a whole number >= 2 and <= 3; given 2.0"),
]


@pytest.mark.parametrize("text,match", BAD, ids=[m for _, m in BAD])
def test_a_bad_file_is_exit_2_naming_file_test_and_key(tmp_path, capsys, text, match):
    f = tmp_path / "spec.toml"
    f.write_text(text)
    assert main(["test", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"toolbox: error: {f}") and match in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_a_file_that_is_not_utf8(tmp_path, capsys):
    f = tmp_path / "spec.toml"
    f.write_bytes(b"[[test]]\nname = '\xff'\n")
    assert main(["test", str(f)]) == 2
    assert f"{f}, line 2: not UTF-8 text (byte 0xff)" in capsys.readouterr().err


@pytest.mark.compile
@pytest.mark.slow
def test_the_exported_fuzzy_controller_fmu_flies_as_the_native_block(tmp_path):
    from toolbox.control.fuzzy_controller import FuzzyController
    from toolbox.fmi.export import export_fmu

    path = export_fmu(FuzzyController("ctrl").model, tmp_path / "fuzzy.fmu", 2)
    native = testing.step_response(controller="fuzzy", axis="xyz", size=10.0, duration=12.0)
    fmu = testing.step_response(controller=str(path), axis="xyz", size=10.0, duration=12.0)
    for a in "xyz":
        for k, v in native.metrics[a].items():
            if isinstance(v, float) and math.isfinite(v):
                assert fmu.metrics[a][k] == pytest.approx(v, abs=1e-9), (a, k)
        np.testing.assert_allclose(fmu.y[a], native.y[a], rtol=0, atol=1e-9)
    assert fmu.peak_tilt_rad == pytest.approx(native.peak_tilt_rad, abs=1e-9)
    spec = tmp_path / "fmu.toml"
    spec.write_text("[[test]]\nname = 'fuzzy FMU'\ncontroller = 'fuzzy.fmu'\naxis = 'z'\n"
                    "size = 1.0\nduration = 8.0\n[test.require]\novershoot_max_pct = 0.5\n")
    assert main(["test", str(spec)]) == 0


@pytest.mark.compile
@pytest.mark.slow
def test_the_exported_plant_fmu_in_the_loop_gives_the_native_figures():
    a = testing.step_response(controller="pid", axis="z", size=1.0, duration=5.0)
    b = testing.step_response(controller="pid", plant="fmu", axis="z", size=1.0, duration=5.0)
    np.testing.assert_allclose(b.y["z"], a.y["z"], rtol=0, atol=1e-9)


def test_a_controller_fmu_without_the_ports_is_refused(lag, tmp_path):
    with pytest.raises(Exception, match="lacks the port"):
        testing.step_response(controller=lag, axis="z")


# every spec file of studies/specs also runs as pytest items (the plugin:
# testpaths); here one goes through `toolbox test` and its JUnit file
@pytest.mark.parametrize("spec", ["fmu_lag"])
def test_the_example_requirement_files_pass(tmp_path, spec, capsys):
    from pathlib import Path

    path = Path(__file__).parents[1] / "studies" / "specs" / f"{spec}.toml"
    junit = tmp_path / f"{spec}.xml"
    assert main(["test", str(path), "--junit", str(junit)]) == 0, capsys.readouterr().out
    root = ET.parse(junit).getroot()
    cases = list(root.iter("testcase"))
    assert len(cases) == len(testing.load_spec(path)) >= 2
    assert root.get("failures") == "0" and root.get("errors") == "0"
    assert all(not tc.findall("failure") for tc in cases)


def test_a_dask_scheduler_gives_the_same_table(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    spec = tmp_path / "lag.toml"
    spec.write_text(SPEC.format(settling=2.0).split("[[test]]\nname = \"climb\"")[0])
    assert main(["test", str(spec), "--workers", "1"]) == 0
    local = capsys.readouterr().out
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        assert main(["test", str(spec), "--scheduler", cluster.scheduler_address]) == 0
    assert capsys.readouterr().out == local


def _lag_spec(lag, name, require, *, duration=5.0, target=None):
    """A [[test]] of the lag FMU (T = 0.5 s, 10 ms steps) with ``require``."""
    lines = ["[[test]]", f'name = "{name}"', f'fmu = "{lag}"', 'input = "u"', 'output = "y"',
             f"duration = {duration}", "step = 0.01", f"start = {{ T = {T} }}"]
    if target is not None:
        lines.append(f"target = {target}")
    lines.append("[test.require]")
    lines += [f"{k} = {v}" for k, v in require.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------ beyond a step at 0
@pytest.mark.compile
@pytest.mark.slow
def test_a_feedthrough_step_starts_from_the_output_before_the_step(tmp_path):
    """y = k u: the initial value is k u0 (the output at the input's start
    value), not the already-stepped first sample; the jump is the response."""
    gain = str(build_example("gain", tmp_path, 2))
    r = testing.step_response(fmu=gain, input="u", output="y", size=2.0, duration=1.0,
                              step=0.01, start={"k": 3.0})
    assert r.initial["y"] == 0.0 and r.y["y"][0] == 6.0 and r.target["y"] == 6.0
    m = r.metrics["y"]
    assert m["rise_to_target_s"] == 0.0 and m["overshoot_of_target_percent"] == 0.0 and m["iae"] == 0.0


def test_a_delayed_step_after_settling_has_the_lags_analytic_figures(lag):
    """2 s at rest, the step 1.5 s into the response: rise T ln 9 and IAE T
    counted from the step, to the 1 ms sample."""
    r = testing.step_response(fmu=lag, input="u", output="y", settle=2.0, step_time=1.5,
                              duration=5.0, step=0.001, start={"T": T}, target=1.0)
    assert r.time[0] == 0.0 and r.time[-1] == pytest.approx(6.5)
    assert np.all(r.y["y"][r.time < 1.5 - 1e-9] == 0.0)
    m = r.metrics["y"]
    assert m["rise_to_target_s"] == pytest.approx(T * math.log(9), abs=1e-3)
    assert m["iae"] == pytest.approx(T, rel=1e-3)


@pytest.mark.compile
@pytest.mark.slow
def test_the_van_der_pol_free_response_has_its_limit_cycle_period(tmp_path):
    """No input: the oscillator from its start values; mu = 1 has the
    period 6.6633 s (the limit cycle's, known to 1e-4)."""
    vdp = str(build_example("vdp", tmp_path, 2))
    r = testing.step_response(fmu=vdp, output="x0", duration=40.0, step=0.01)
    assert r.period_s == pytest.approx(6.6633, abs=1e-3)
    assert r.initial["x0"] == 2.0


def test_an_unsettled_response_with_the_default_target_warns(lag, tmp_path, capsys):
    """The default target (the final value) of a lag stopped after 2 T moves
    by e^-1.6 of the step in its last 10 %: a warning in the response, the
    table and the JUnit file; none once the lag has settled."""
    short = testing.step_response(fmu=lag, input="u", output="y", duration=1.0, step=0.01,
                                  start={"T": T})
    assert len(short.warnings) == 1 and "still moves" in short.warnings[0]
    long = testing.step_response(fmu=lag, input="u", output="y", duration=10.0, step=0.01,
                                 start={"T": T})
    assert long.warnings == []
    spec = tmp_path / "s.toml"
    spec.write_text(_lag_spec(lag, "short lag", {"overshoot_max_pct": 1.0}, duration=1.0))
    assert main(["test", str(spec), "--junit", str(tmp_path / "j.xml")]) == 0
    assert "(warning)" in capsys.readouterr().out
    tc = next(ET.parse(tmp_path / "j.xml").getroot().iter("testcase"))
    props = {p.get("name"): p.get("value") for p in tc.iter("property")}
    assert "still moves" in props["warning"] and props["overshoot_max_pct.limit"] == "1.0"
    assert float(props["y.rise_to_target_s"]) > 0 and "still moves" in tc.find("system-out").text


@pytest.mark.parametrize("edit,key,expected", [
    ('stimulus = "table"', "test 'x'.table", "exactly when stimulus"),
    ('stimulus = "table"\ntable = "t.csv"', "test 'x'.table", "the header must be 'time,NAME'"),
    ('stimulus = "ramp"\ninput = "REMOVE"', "test 'x'.stimulus", "a free response"),
    ('fmi = 2\nfmu = "example:statespace"', "test 'x'.fmi", "an FMI version example"),
])
def test_a_bad_stimulus_is_one_line(tmp_path, capsys, lag, edit, key, expected):
    (tmp_path / "t.csv").write_text("t,u\n0,1\n")
    text = f"""[[test]]
name = "x"
fmu = "{lag}"
input = "u"
output = "y"
{edit}
"""
    if "REMOVE" in edit:
        text = text.replace('input = "u"\n', "").replace('input = "REMOVE"\n', "")
    if "statespace" in edit:
        text = text.replace(f'fmu = "{lag}"\n', "")
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    assert main(["test", str(spec)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{spec}: {key}" in err and expected in err, err


@pytest.mark.compile
@pytest.mark.slow
def test_an_element_the_fmu_lacks_is_named_with_the_ports(tmp_path):
    from toolbox.errors import ConfigurationError
    from toolbox.fmi.examples import build_standalone

    ss = str(build_standalone("statespace", tmp_path, 3))
    with pytest.raises(ConfigurationError, match=r"no scalar input 'u\[7\]'; inputs: u\[0\.\."):
        testing.step_response(fmu=ss, input="u[7]", output="y[0]", duration=1.0, step=0.01)


def test_k_selects_tests_by_name(tmp_path, capsys, lag):
    from pathlib import Path

    path = Path(__file__).parents[1] / "studies" / "specs" / "fmu_lag.toml"
    assert main(["test", str(path), "-k", "FMI 3", "--junit", str(tmp_path / "j.xml")]) == 0
    names = [tc.get("name") for tc in ET.parse(tmp_path / "j.xml").getroot().iter("testcase")]
    assert names == ["lag step, FMI 3"]
    assert main(["test", str(path), "-k", "not fmi 3 and lag"]) == 0
    assert "lag step meets its time constant" in capsys.readouterr().out
    assert main(["test", str(path), "-k", "nothing"]) == 2
    assert "no test matches -k 'nothing'" in capsys.readouterr().err


@pytest.mark.slow
def test_pytest_collects_a_requirement_file(tmp_path, lag):
    """`pytest FILE.toml`: one item per [[test]]; a failure names the
    requirement, the measured value and the limit, with no toolbox frames;
    pytest's own --junitxml carries the limits; a malformed file fails at
    collection with its one-line error."""
    import subprocess
    import sys

    spec = tmp_path / "lag_spec.toml"
    spec.write_text(_lag_spec(lag, "quick enough", {"rise_max_s": 1.2}, target=1.0) + "\n"
                    + _lag_spec(lag, "too quick", {"rise_max_s": 0.5}, target=1.0))
    junit = tmp_path / "j.xml"
    run = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(spec),
                          f"--junitxml={junit}", "-q", "--rootdir", str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "1 failed, 1 passed" in run.stdout
    assert "rise_max_s: rise time (10-90 %) (y) 1.1 s, required <= 0.5 s" in run.stdout
    assert "toolbox/" not in run.stdout.split("short test summary")[0].replace(str(spec), "")
    cases = {tc.get("name"): tc for tc in ET.parse(junit).getroot().iter("testcase")}
    assert set(cases) == {"quick enough", "too quick"} and cases["too quick"].find("failure") \
        is not None
    props = {p.get("name"): p.get("value") for p in cases["quick enough"].iter("property")}
    assert props["rise_max_s.limit"] == "1.2" and float(props["rise_max_s"]) == \
        pytest.approx(T * math.log(9), abs=0.01)
    spec.write_text(spec.read_text().replace("rise_max_s = 0.5", "rise_max_s = -1"))
    run = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(spec),
                          "-q", "--rootdir", str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 2 and "require.rise_max_s" in run.stdout, run.stdout


# ------------------------------------------------------------------ baselines
BASELINE = """[[test]]
name = "motor"
fmu = "example:dc_motor"
input = "V"
output = "w"
duration = 2.0
step = 0.01
{extra}
[test.baseline]
{baseline}
abs_tol = 1e-6
rel_tol = 1e-4
"""


def test_a_baseline_accepted_then_checked_passes_and_a_changed_parameter_fails(tmp_path,
                                                                              capsys):
    """`--accept` records the trace; checked again it passes with deviation
    0; with the rotor inertia 1 % larger it fails, first at the first
    sample where the two traces part by more than the tolerance (found here
    from the traces themselves)."""
    spec = tmp_path / "b.toml"
    spec.write_text(BASELINE.format(extra="", baseline='file = "base/motor.csv"'))
    assert main(["test", str(spec)]) == 1                     # no baseline yet
    assert "record it with `toolbox test FILE --accept`" in capsys.readouterr().out
    assert main(["test", str(spec), "--accept"]) == 0
    t, yb = testing.read_trace(tmp_path / "base" / "motor.csv", "w")
    assert len(t) == 201 and yb[-1] > 0.09
    assert main(["test", str(spec)]) == 0
    assert "largest deviation 0 at" in capsys.readouterr().out
    spec.write_text(BASELINE.format(extra="start = { J = 0.0101 }",
                                    baseline='file = "base/motor.csv"'))
    assert main(["test", str(spec), "--junit", str(tmp_path / "j.xml")]) == 1
    r = testing.step_response(fmu=testing.runs._resolve_example("example:dc_motor:2"), input="V",
                              output="w", duration=2.0, step=0.01, start={"J": 0.0101})
    off = np.abs(r.y["w"] - yb) > np.maximum(1e-6, 1e-4 * np.abs(yb))
    first = t[np.flatnonzero(off)[0]]
    failure = next(ET.parse(tmp_path / "j.xml").getroot().iter("failure")).get("message")
    assert f"leaves the band of motor.csv first at t = {first:g} s" in failure


def test_the_time_tolerance_widens_the_band_by_its_samples():
    """A unit step one sample late: outside a zero-width band at the step,
    inside once the band is widened by one sample (Simulink Test's time
    tolerance), still outside with half a sample."""
    t = np.arange(0, 1.0001, 0.01)
    base = (t >= 0.5).astype(float)
    late = (t >= 0.51).astype(float)
    strict = testing.compare_traces(t, late, t, base, abs_tol=1e-3)
    assert not strict["passed"] and strict["first_failure_s"] == pytest.approx(0.5)
    assert testing.compare_traces(t, late, t, base, abs_tol=1e-3, time_tol=0.01)["passed"]
    assert not testing.compare_traces(t, late, t, base, abs_tol=1e-3, time_tol=0.004)["passed"]


def test_an_equivalence_test_passes_for_the_same_model_and_fails_for_a_changed_one(tmp_path,
                                                                                   capsys):
    """compare_to: our C motor FMU against the CasADi motor under the same
    step (equal to 1e-6); with the CasADi motor's inertia changed 1 % through
    compare_start, it fails."""
    spec = tmp_path / "e.toml"
    other = 'compare_to = "toolbox.plants.dc_motor:dc_motor"'
    spec.write_text(BASELINE.format(extra=other, baseline=""))
    assert main(["test", str(spec)]) == 0
    spec.write_text(BASELINE.format(extra=other + "\ncompare_start = { J = 0.0101 }",
                                    baseline=""))
    assert main(["test", str(spec)]) == 1
    assert "FAIL" in capsys.readouterr().out


@pytest.mark.parametrize("extra,baseline,key,expected", [
    ('compare_to = "toolbox.plants.dc_motor:dc_motor"', 'file = "m.csv"', "baseline",
     "not both"),
    ('compare_start = { J = 1.0 }', "", "compare_start", "compare_to"),
    ("", 'file = "m.txt"', "baseline.file", "a CSV file"),
    ('compare_to = "nothing"', "", "compare_to", "package.module:function"),
])
def test_a_bad_baseline_is_one_line(tmp_path, capsys, extra, baseline, key, expected):
    spec = tmp_path / "b.toml"
    spec.write_text(BASELINE.format(extra=extra, baseline=baseline))
    assert main(["test", str(spec)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{spec}: test 'motor'.{key}" in err \
        and expected in err, err


@pytest.mark.compile
@pytest.mark.slow
def test_the_exported_plant_behaves_as_the_casadi_block_and_not_as_a_heavier_one(tmp_path):
    """The quad-rotor exported as an FMU against the CasADi model under the
    same thrust step on rotor 1 (ports by element, F[0] and pos[2]): equal
    within 1e-9 m; against a model 30 % heavier the assertion names where
    they part."""
    import fmpy  # noqa: F401  (the FMU runs through FMPy)

    fmu = tmp_path / "quad.fmu"
    assert main(["export", "quadrotor", "--out", str(fmu)]) == 0
    kw = dict(input="F[0]", output="pos[2]", size=1.0, duration=1.0, step=0.001, target=-1.0)
    ours = testing.step_response(fmu=str(fmu), **kw, name="fmu")
    same = testing.step_response(model="toolbox.plants.quadrotor:build_model", **kw)
    heavy = testing.step_response(model="toolbox.plants.quadrotor:build_model", **kw,
                                  start={"m": 0.65 * 1.3})
    c = testing.assert_matches(ours, same, abs_tol=1e-9)
    assert c["max_deviation"] < 1e-9
    # falling under gravity with a little thrust: z = (F/m - g) t^2 / 2 at the start
    assert ours.y["pos[2]"][100] == pytest.approx((1.0 / 0.65 - 9.81) * 0.1 ** 2 / 2, rel=1e-3)
    with pytest.raises(AssertionError, match=r"'fmu': pos\[2\] leaves the band of response "
                                             r"'step' first at t = 0\.\d+ s"):
        testing.assert_matches(ours, heavy, abs_tol=1e-9)


def test_a_loop_file_test_takes_a_baseline_of_its_outputs(tmp_path, capsys):
    """The DC motor's PI loop recorded, then checked: it passes nominal; the
    heavier rotor of the loop file's variant leaves the band."""
    from pathlib import Path

    loop = Path(__file__).parents[1] / "studies" / "loops" / "dcmotor.toml"
    spec = tmp_path / "l.toml"
    text = f"""[[test]]
name = "pi"
loop = "{loop}"
controller = "pi"
variant = "VARIANT"
[test.baseline]
file = "pi.csv"
abs_tol = 1e-6
"""
    spec.write_text(text.replace("VARIANT", "nominal"))
    assert main(["test", str(spec), "--accept"]) == 0
    assert testing.read_trace(tmp_path / "pi.csv", "w")[1][-1] == pytest.approx(1.0, rel=1e-3)
    assert main(["test", str(spec)]) == 0
    spec.write_text(text.replace("VARIANT", "heavy rotor"))
    assert main(["test", str(spec)]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "largest deviation" in out


def _embedded(loop_text: str) -> str:
    """A loop file's tables as ``[test.loop]`` of the last ``[[test]]``."""
    out = ["[test.loop]"]
    for line in loop_text.splitlines():
        if line.startswith("[["):
            line = "[[test.loop." + line[2:]
        elif line.startswith("["):
            line = "[test.loop." + line[1:]
        out.append(line)
    return "\n".join(out) + "\n"


def test_a_test_may_embed_its_loop_and_measures_what_the_file_gives(tmp_path):
    """The DC motor's loop file embedded as [test.loop] (its model found as
    the file names it) measures what the same test naming the file does, in
    every variant; an error in the embedded tables names the test's key."""
    from pathlib import Path

    loop = Path(__file__).parents[1] / "studies" / "loops" / "dcmotor.toml"
    head = ('[[test]]\nname = "pi {v}"\ncontroller = "pi"\nvariant = "{v}"\n'
            "[test.require]\novershoot_max_pct = 50.0\nsettling_max_s = 4.0\n")
    named = tmp_path / "named.toml"
    inline = tmp_path / "inline.toml"
    variants = ("nominal", "heavy rotor")
    named.write_text("".join(head.format(v=v).replace("[test.require]", f'loop = "{loop}"\n'
                                                      "[test.require]") for v in variants))
    inline.write_text("".join(head.format(v=v) + _embedded(loop.read_text()) for v in variants))
    a, b = (testing.run_spec(f, workers=1) for f in (named, inline))
    assert len(a) == len(b) == 2
    for x, y in zip(a, b):
        assert x["error"] is None and y["error"] is None
        assert [(v.requirement, v.measured, v.passed) for v in x["verdicts"]] == \
            [(v.requirement, v.measured, v.passed) for v in y["verdicts"]]
    assert a[1]["verdicts"][1].measured != a[0]["verdicts"][1].measured   # the heavier rotor
    inline.write_text(head.format(v="nominal") + _embedded(loop.read_text()).replace(
        'inputs = ["V"]', 'inputs = ["volts"]'))
    from toolbox.config import ConfigError

    with pytest.raises(ConfigError, match=r"inline\.toml: test 'pi nominal'\.loop\.plant\."
                                          r"limits\.V: expected an actuated input: one of volts"):
        testing.load_spec(inline)


@pytest.mark.slow
def test_a_quadrotor_loop_file_test_measures_the_models_own_figures(tmp_path):
    """A requirement test that names studies/loops/quadrotor.toml and one of
    the model's own controllers measures its peak tilt and time in
    saturation as a quad-rotor test does: PID in the file's wind variant
    tilts 0.347 rad (the comparison's published figure), so a 0.3 rad limit
    fails and 0.4 rad passes; a generic controller's loop file still refuses
    the tilt requirement."""
    from pathlib import Path

    from toolbox.errors import ToolboxError

    studies = Path(__file__).parents[1] / "studies" / "loops"
    pinned = json.loads((Path(__file__).parent / "analysis" / "published.json").read_text())
    tilt = pinned["compare"]["pid xyz wind"]["common"]["peak_tilt_rad"]
    spec = tmp_path / "q.toml"

    def loop_test(loop, controller, variant, **require):
        lines = ["[[test]]", f'name = "{controller} {variant}"', f'loop = "{loop}"',
                 f'controller = "{controller}"', f'variant = "{variant}"', "[test.require]"]
        spec.write_text("\n".join(lines + [f"{k} = {v}" for k, v in require.items()]) + "\n")

    results = {}
    for limit in (0.3, 0.4):
        loop_test(studies / "quadrotor.toml", "pid", "wind", peak_tilt_max_rad=limit,
                  saturation_max_s=0.0)
        (results[limit],) = testing.run_spec(spec, workers=1)
    tilt_0_3 = next(v for v in results[0.3]["verdicts"] if v.requirement == "peak_tilt_max_rad")
    assert tilt_0_3.measured == pytest.approx(tilt, rel=1e-9) and not tilt_0_3.passed
    assert results[0.4]["error"] is None and all(v.passed for v in results[0.4]["verdicts"])
    loop_test(studies / "dcmotor.toml", "pi", "nominal", peak_tilt_max_rad=1.0)
    with pytest.raises(ToolboxError, match="applies to quad-rotor loops only"):
        testing.load_spec(spec)


STIFF = """
[[test]]
name = "stiff motor"
fmu = "example:dc_motor"
input = "V"
output = "w"
duration = 2.0
step = 0.001
start = {{ L = 1e-4 }}
{solver}
[test.require]
final_value_min = {lo}
final_value_max = {hi}
"""


def test_a_requirement_file_sets_the_fmus_solver_and_its_tolerance(tmp_path, capsys):
    """The DC motor with a 0.1 ms electrical time constant at a 1 ms step:
    under [test.solver] CVode (rtol 1e-9) it ends at the tutorial's gain
    K / (b R + K^2) per volt; with Euler (the default) it diverges."""
    gain = 0.01 / (0.1 * 1.0 + 0.01 ** 2)
    lo, hi = gain * (1 - 1e-3), gain * (1 + 1e-3)
    good = tmp_path / "cvode.toml"
    good.write_text(STIFF.format(solver='[test.solver]\ninterface = "me"\nsolver = "cvode"\n'
                                 'rtol = 1e-9', lo=lo, hi=hi))
    assert main(["test", str(good)]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    bad = tmp_path / "euler.toml"
    bad.write_text(STIFF.format(solver='[test.solver]\ninterface = "me"', lo=lo, hi=hi))
    assert main(["test", str(bad)]) != 0
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(STIFF.format(solver='[test.solver]\nrtol = 1e-9', lo=lo, hi=hi))
    assert main(["test", str(wrong)]) != 0
    out = capsys.readouterr()
    assert "rtol sets the CVode solver: give solver='cvode'" in out.out + out.err
