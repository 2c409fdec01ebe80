"""FMUs the project did not write, run as FMPy runs them (issue 38).

PythonFMU builds FMUs in the tests from Python classes (a first-order
plant whose output declares no dependencies, and one of Integer, Boolean
and String variables); fmu-manipulation-toolbox makes a container of two
of our example FMUs; the ``crane-fmu`` wheel ships PythonFMU-made crane
FMUs. Each is compared with FMPy's ``simulate_fmu`` on the same FMU, and
the PythonFMU plant under P and PI with python-control's loop of its ZOH
discretisation.

PythonFMU runs every FMU's Python code in one interpreter per process:
two FMUs that bundle packages of one name (the crane FMUs do) cannot be
loaded into one process, by FMPy or by the toolbox; each crane FMU runs
here in a process of its own.
"""
from __future__ import annotations

import json
import subprocess
import sys

import control
import fmpy
import numpy as np
import pytest

from tests.fmi.other_tools import FIRST_ORDER, TYPES, build_pythonfmu, container, crane_fmus
from toolbox.analysis.loop_studies import run_loop
from toolbox.cli import main
from toolbox.errors import AlgebraicLoopError, ConfigurationError, FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.simulate import simulate_fmu
from toolbox.loops import load_loop

K, TAU, H = 2.0, 0.5, 0.01


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("pythonfmu")
    return {"first_order": build_pythonfmu(FIRST_ORDER, "FirstOrder", out),
            "types": build_pythonfmu(TYPES, "Types", out)}


# ------------------------------------------------------------- PythonFMU
def test_a_pythonfmu_plant_with_a_csv_input_equals_fmpy(built, tmp_path):
    csv = tmp_path / "u.csv"
    t = np.arange(0, 201) * H
    csv.write_text("time,u\n" + "".join(f"{a:.10g},{np.sin(3 * a):.17g}\n" for a in t))
    ref = fmpy.simulate_fmu(str(built["first_order"]), stop_time=2.0, step_size=H,
                            output_interval=H, input=np.genfromtxt(csv, delimiter=",",
                                                                   names=True),
                            start_values={"K": 3.0})
    ours = simulate_fmu(built["first_order"], stop=2.0, step=H, input=csv, start={"K": 3.0})
    np.testing.assert_allclose(ours.time, ref["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours["y"], ref["y"], rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(ours["y"])) > 0.5          # the input moved it


def test_integer_boolean_and_string_variables_equal_fmpy(built, capsys):
    """A String parameter from start= and from --start (digits stay text),
    Integer and Boolean inputs held; the String output's last value."""
    start = {"greeting": "007", "gain": 2.0, "n": 3, "on": True}
    ref = fmpy.simulate_fmu(str(built["types"]), stop_time=0.05, step_size=H,
                            output_interval=H, start_values=start, output=["y", "count"])
    ours = simulate_fmu(built["types"], stop=0.05, step=H, start=start)
    np.testing.assert_array_equal(ours["count"], ref["count"])
    np.testing.assert_array_equal(ours["y"], ref["y"])
    assert ours.meta["final_values"]["message"] == f"007 {int(ref['count'][-1])}"
    assert main(["fmu", "simulate", str(built["types"]), "--stop", "0.05", "--step", "0.01",
                 "--start", "greeting=007", "n=3", "on=true"]) == 0
    assert "message = '007 15'" in capsys.readouterr().err


@pytest.mark.slow
def test_fmu_validate_applies_fmpys_rules_to_a_pythonfmu(built, tmp_path, capsys):
    """Integer, Boolean and String variables left continuous (PythonFMU's
    default) are what FMPy refuses: validate says so, as FMPy's own
    validator does. PythonFMU also leaves out ModelStructure/InitialUnknowns,
    which both report for every PythonFMU; beyond FMPy's list the toolbox
    finds nothing (the binary loads, instantiates and initialises in a
    worker)."""
    bad = build_pythonfmu(TYPES.replace("Fmi2Variability.discrete",
                                        "Fmi2Variability.continuous").replace(
                                            "class Types", "class Loose"), "Loose", tmp_path)
    from fmpy.validation import validate_fmu

    for path in (bad, built["types"]):
        theirs = validate_fmu(str(path))
        assert main(["fmu", "validate", str(path)]) == (1 if theirs else 0)
        lines = capsys.readouterr().out.strip().splitlines()
        assert lines == [f"{path}: model description: {p}" for p in theirs]
    assert any('"n"' in p and "continuous" in p for p in validate_fmu(str(bad)))
    assert not any("continuous" in p for p in validate_fmu(str(built["types"])))


# --------------------------------------------- the PythonFMU plant in a loop
LOOP = """
title = "a PythonFMU first-order plant"

[plant]
fmu = "{fmu}"
inputs = ["u"]
outputs = ["y"]
step = 0.01
{extra}

[controllers.p]
kind = "pid"
period = 0.01
kp = 2.0

[controllers.pi]
kind = "pid"
period = 0.01
kp = 1.0
ki = 4.0

[step]
size = 1.0
duration = 4.0
"""


def _loop(tmp_path, fmu, extra):
    f = tmp_path / "loop.toml"
    f.write_text(LOOP.format(fmu=fmu, extra=extra))
    return load_loop(f)


def test_a_pythonfmu_plant_is_refused_in_a_loop_with_a_message_that_points_at_its_description(
        built, tmp_path):
    with pytest.raises(AlgebraicLoopError) as e:
        run_loop(_loop(tmp_path, built["first_order"], ""), "p")
    text = str(e.value)
    assert "modelDescription.xml of FMU" in text
    assert "declares no dependencies for output 'y'" in text
    assert "feedthrough = false" in text and 'algebraic = "newton"' in text


def _zoh_loop(kp, ki):
    """python-control's loop: the plant's ZOH discretisation under the loop
    file's PI u_k = kp e_k + ki h sum_{j<k} e_j, closed with unit feedback."""
    Pd = control.c2d(control.tf([K], [TAU, 1.0]), H, "zoh")
    C = kp + (control.tf([ki * H], [1, -1], H) if ki else 0)
    return control.feedback(C * Pd, 1)


@pytest.mark.parametrize("extra", ["feedthrough = false",
                                   '[solver]\nalgebraic = "newton"'],
                         ids=["stated", "solved"])
@pytest.mark.parametrize("name,kp,ki", [("p", 2.0, 0.0), ("pi", 1.0, 4.0)])
def test_the_pythonfmu_plant_under_p_and_pi_equals_python_controls_zoh_loop(
        built, tmp_path, extra, name, kp, ki):
    """With its feedthrough stated, or its loop solved at every step (the
    output does not really depend on the input: Newton sees a zero
    Jacobian), the loop is python-control's sampled loop: the response at
    every sample, its final value and python-control's step figures."""
    r = run_loop(_loop(tmp_path, built["first_order"], extra), name)
    ts = r.time
    _, yd = control.step_response(_zoh_loop(kp, ki), ts)
    np.testing.assert_allclose(r.y["y"], yd, rtol=1e-10, atol=1e-12)
    fig = r.figures["y"]
    final = kp * K / (1 + kp * K) if not ki else 1.0
    assert fig["final_value"] == pytest.approx(final, rel=1e-3)
    info = control.step_info(yd, ts)
    for k in ("RiseTime", "Overshoot", "SettlingTime", "Peak"):
        assert fig["step_info"][k] == pytest.approx(info[k], rel=1e-6, abs=1e-9), k
    assert info["Overshoot"] > 1.0 if ki else info["Overshoot"] < 1e-9


@pytest.mark.compile
@pytest.mark.slow
def test_a_stated_feedthrough_cannot_contradict_a_declared_one(tmp_path):
    """Our gain FMU declares y = k u (dependencies="u"): stating it free is
    refused, naming the description."""
    from toolbox.fmi.examples import build_example

    gain = build_example("gain", tmp_path, 2)
    with pytest.raises(ConfigurationError, match="declares its dependencies in "
                       "modelDescription.xml"):
        FmuBlock(gain, feedthrough=False)
    with pytest.raises(KeyError, match="not an output of FMU"):
        FmuBlock(gain, feedthrough={"z": []})


# ---------------------------------------------------------- a container
def test_a_container_of_two_fmus_equals_fmpy(fmus, tmp_path):
    """fmu-manipulation-toolbox's container of our gain and lag (FMI 2 CS):
    its output declares no dependencies; the input set once before
    initialisation, as FMPy sets a start value."""
    path = container({"gain": fmus["gain", 2], "lag": fmus["lag", 2]},
                     ["FMU;gain.fmu;;;", "FMU;lag.fmu;;;", "LINK;gain.fmu;y;lag.fmu;u",
                      "INPUT;;u;gain.fmu;u", "OUTPUT;lag.fmu;y;;y"], H, tmp_path)
    ref = fmpy.simulate_fmu(str(path), stop_time=1.0, step_size=H, output_interval=H,
                            start_values={"u": 1.5})
    ours = simulate_fmu(path, stop=1.0, step=H, start={"u": 1.5})
    np.testing.assert_allclose(ours["y"], ref["y"], rtol=1e-12, atol=1e-14)
    assert ours["y"][-1] == pytest.approx(1.5 * (1 - np.exp(-1.0)), rel=1e-6)


# ------------------------------------------------------------ crane FMUs
CRANE = """
import json, re, sys
import fmpy, numpy as np
from toolbox.fmi.simulate import simulate_fmu
path, isolate = sys.argv[1], sys.argv[2] == "1"
ref = fmpy.simulate_fmu(path, stop_time=1.0, step_size=0.01, output_interval=0.01)
ours = simulate_fmu(path, stop=1.0, step=0.01, isolate=isolate)
def column(name):
    m = re.match(r"(.*)\\[(\\d+)\\]$", name)
    base = (m.group(1) if m else name).replace(".", "_")
    a = np.asarray(ours[base], float)
    return a[:, int(m.group(2))] if m else a
worst = max(float(np.max(np.abs(column(n) - ref[n]))) for n in ref.dtype.names[1:])
print(json.dumps({"worst": worst, "n": len(ref.dtype.names) - 1,
                  "rows": [len(ref), len(ours)],
                  "scale": max(float(np.max(np.abs(ref[n]))) for n in ref.dtype.names[1:])}))
"""


@pytest.mark.slow
@pytest.mark.parametrize("name", ["DrivingForce", "MobileCrane"])
@pytest.mark.parametrize("isolate", [False, True], ids=["in-process", "isolated"])
def test_the_crane_fmus_run_and_equal_fmpy(tmp_path, name, isolate):
    """FMPy and the toolbox in one fresh process per FMU (see the module
    notes); in process and in a worker."""
    out = subprocess.run([sys.executable, "-c", CRANE, str(crane_fmus()[name]),
                          "1" if isolate else "0"], capture_output=True, text=True,
                         errors="replace", cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["rows"][0] == got["rows"][1] == 101
    assert got["worst"] <= 1e-12 * max(1.0, got["scale"])


FATAL = """
import sys
from toolbox.fmi import FmuBlock
b = FmuBlock(sys.argv[1])
b.start(0.0)
u = {p.name: p.default for p in b.inputs}
u["wire_boom[1]"] = 45.0
try:
    b.advance(0.0, 0.01, u)
except Exception as exc:
    print(type(exc).__name__, exc)
b.close()
print("closed")
"""


@pytest.mark.slow
def test_an_fmus_fatal_status_carries_its_log_and_no_call_follows(tmp_path):
    """Every input of the crane set at once is what the crane refuses (its
    Python model asserts): the error carries the FMU's own words, and after
    the fatal status the block closes without calling the instance again.
    In process, the library then stays loaded to the end, and PythonFMU
    0.7.0's own teardown at exit (its namespace-scope interpreter state,
    reset once more by its unload hook) may corrupt the heap there, as it
    does under FMPy; so the exit is not asserted here, but in a worker."""
    out = subprocess.run([sys.executable, "-c", FATAL, str(crane_fmus()["MobileCrane"])],
                         capture_output=True, text=True, errors="replace", cwd=tmp_path,
                         timeout=300)
    assert "FmuError" in out.stdout and "fmi2SetReal returned fatal" in out.stdout, out
    assert "Attempt to directly set the angle of a wire" in out.stdout
    assert out.stdout.strip().endswith("closed"), out


@pytest.mark.slow
def test_an_isolated_fmus_fatal_status_leaves_the_process_to_end_cleanly(tmp_path):
    """The same fatal status in a worker (isolate=True): the same error in
    the user's process, which ends with status 0 and nothing on stderr,
    three runs out of three (the worker ends without the teardown at exit)."""
    code = FATAL.replace("FmuBlock(sys.argv[1])", "FmuBlock(sys.argv[1], isolate=True)")
    for _ in range(3):
        out = subprocess.run([sys.executable, "-c", code, str(crane_fmus()["MobileCrane"])],
                             capture_output=True, text=True, errors="replace", cwd=tmp_path,
                             timeout=300)
        assert out.returncode == 0 and out.stderr == "", out.stderr[-2000:]
        assert "FmuError" in out.stdout and "fmi2SetReal returned fatal" in out.stdout
        assert "Attempt to directly set the angle of a wire" in out.stdout
        assert out.stdout.strip().endswith("closed")


AFTER = ("from toolbox.core.compiled import _library\n"
         "_library('always')       # the crash line's runtime, built if need be\n"
         + FATAL + "del b\nimport gc, os\ngc.collect()\nsys.stdout.flush()\nos.abort()\n")


@pytest.mark.slow
def test_a_crash_after_an_fmus_fatal_status_is_not_blamed_on_that_fmu(tmp_path):
    """The crash line names the FMU only while it runs: after the crane's
    fatal status (an error out of its call) the block is freed, and a crash
    of the process's own is said as such, not with the freed block's name
    (or the garbage its freed memory then holds)."""
    out = subprocess.run([sys.executable, "-c", AFTER, str(crane_fmus()["MobileCrane"])],
                         capture_output=True, cwd=tmp_path, timeout=300)
    text = out.stdout.decode()
    assert out.returncode == -6 and text.startswith("FmuError") and text.endswith("closed\n"), out
    first = out.stderr.decode("utf-8", "replace").splitlines()[0]
    assert first == "toolbox: crashed (SIGABRT) in the toolbox's own process", first


@pytest.mark.slow
def test_fmu_log_switches_categories_on_and_an_unknown_one_is_refused(built, tmp_path,
                                                                       capsys):
    """PythonFMU declares logStatusWarning ... logAll: a declared one is
    switched on; an unknown one is refused with the declared ones listed;
    with "all" the crane's fatal message is printed as it comes."""
    path = built["first_order"]
    with pytest.raises(FmuError, match="declares no log category 'nonsense'; it declares: "
                       "logStatusWarning, logStatusDiscard"):
        FmuBlock(path, log_categories=["nonsense"])
    assert main(["fmu", "simulate", str(path), "--stop", "0.02", "--step", "0.01",
                 "--fmu-log", "logStatusError,logAll"]) == 0
    capsys.readouterr()
    out = subprocess.run([sys.executable, "-c", FATAL.replace("FmuBlock(sys.argv[1])",
                                                              "FmuBlock(sys.argv[1], "
                                                              "log_categories='all')"),
                          str(crane_fmus()["MobileCrane"])], capture_output=True, text=True,
                         errors="replace", cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "FMU 'MobileCrane' [fatal] Fatal py exception" in out.stderr


def test_cvode_tolerances_are_refused_without_cvode(standalone):
    path = standalone["vanderpol", 2]
    with pytest.raises(ConfigurationError, match="solver='cvode'"):
        FmuBlock(path, interface="me", rtol=1e-8)
    with pytest.raises(ConfigurationError, match="rtol -1 must be a positive number"):
        FmuBlock(path, interface="me", solver="cvode", rtol=-1)


def test_a_vector_input_given_as_one_csv_column_is_named(standalone, tmp_path):
    path = standalone["statespace", 3]
    blk = FmuBlock(path)
    vec = next(p for p in blk.inputs if p.shape != ())
    blk.close()
    csv = tmp_path / "u.csv"
    csv.write_text(f"time,{vec.name}\n0,1\n1,1\n")
    with pytest.raises(Exception, match=rf"input '{vec.name}' is a vector of {vec.size} "
                       rf"elements; give it as the columns {vec.name}\[0\] to "
                       rf"{vec.name}\[{vec.size - 1}\]"):
        simulate_fmu(path, stop=1.0, step=0.1, input=csv)


def test_margins_of_a_cosimulation_plant_say_margins_not_lqr(built, tmp_path):
    from toolbox.analysis.loop_studies import loop_margins

    with pytest.raises(Exception) as e:
        loop_margins(_loop(tmp_path, built["first_order"], "feedthrough = false"), "pi")
    assert "for the margins" in str(e.value) and "LQR" not in str(e.value)



def test_fmpy_recording_gives_fmpys_values_for_a_feedthrough_output(fmus, tmp_path):
    """Our gain FMU (y = k u, declared): FMPy records y at t_k+1 before the
    input of t_k+1 is set, the toolbox after; --recording fmpy gives FMPy's."""
    path = fmus["gain", 2]
    csv = tmp_path / "u.csv"
    t = np.arange(0, 101) * H
    csv.write_text("time,u\n" + "".join(f"{a:.10g},{a * a:.17g}\n" for a in t))
    ref = fmpy.simulate_fmu(str(path), stop_time=1.0, step_size=H, output_interval=H,
                            input=np.genfromtxt(csv, delimiter=",", names=True),
                            start_values={"k": 2.0})
    ours = simulate_fmu(path, stop=1.0, step=H, input=csv, start={"k": 2.0})
    like = simulate_fmu(path, stop=1.0, step=H, input=csv, start={"k": 2.0},
                        recording="fmpy")
    np.testing.assert_allclose(like["y"], ref["y"], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(ours["y"], 2.0 * t * t, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(ref["y"][1:], 2.0 * t[:-1] ** 2, rtol=1e-13, atol=1e-15)
