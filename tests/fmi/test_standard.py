"""FMUs driven as the FMI standard says: discrete inputs in event mode,
structural parameters in configuration mode, declared ranges, and inputs
that cannot be what the FMU declares.

The standalone FMUs are as strict as the Reference FMUs: a discrete input
set in continuous-time mode, or a structural parameter set outside
configuration mode, is an error of the FMU itself."""
import zipfile

import fmpy
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.core import Block, Port


def test_the_test_fmu_refuses_a_discrete_input_in_continuous_time(standalone, version):
    """The wrapper is strict: the FMU's own answer, not the toolbox's."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model

    path = standalone["feedthrough", version]
    md = read_model_description(path)
    folder = extract(path)
    cls = FMU2Model if version == 2 else FMU3Model
    fmu = cls(guid=md.guid, unzipDirectory=folder,
              modelIdentifier=md.modelExchange.modelIdentifier, instanceName="x")
    fmu.instantiate()
    if version == 2:
        fmu.setupExperiment(startTime=0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    if version == 2:
        fmu.newDiscreteStates()
    else:
        fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    vr = next(v.valueReference for v in md.modelVariables if v.name == "Int32_input")
    with pytest.raises(Exception, match="[Ee]rror|failed"):
        if version == 2:
            fmu.setInteger([vr], [3])
        else:
            fmu.setInt32([vr], [3])
    fmu.freeInstance()


def test_discrete_inputs_in_model_exchange_equal_fmpy(standalone, version, tmp_path):
    """Model exchange with discrete inputs from t = 0 on: set in event mode
    only, so the strict FMU runs, and the outputs equal FMPy's (Euler)."""
    path = standalone["feedthrough", version]
    csv = tmp_path / "in.csv"
    csv.write_text("time,Int32_input,Float64_input\n0,3,0\n0.4,3,1\n0.4,-2,1\n1,-2,2\n")
    out = tmp_path / "ours.csv"
    assert main(["fmu", "simulate", str(path), "--interface", "me", "--input", str(csv),
                 "--stop", "1", "--step", "0.1", "--out", str(out)]) == 0
    ours = np.genfromtxt(out, delimiter=",", names=True)
    signals = np.array([(0.0, 3, 0.0), (0.4, 3, 1.0), (0.4, -2, 1.0), (1.0, -2, 2.0)],
                       dtype=[("time", float), ("Int32_input", np.int32),
                              ("Float64_input", float)])
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="Euler", step_size=0.1,
                            output_interval=0.1, stop_time=1.0, input=signals,
                            output=["Int32_output", "Float64_output"])
    for t, i32, f64 in zip(ours["time"], ours["Int32_output"], ours["Float64_output"]):
        rows = ref[np.isclose(ref["time"], t, atol=1e-9)]
        assert len(rows), t
        assert i32 == rows["Int32_output"][-1]
        assert f64 == pytest.approx(rows["Float64_output"][-1], abs=1e-12)
    assert list(ours["Int32_output"][:4]) == [3, 3, 3, 3] and ours["Int32_output"][-1] == -2


def test_a_structural_parameter_is_set_in_configuration_mode(standalone, tmp_path):
    """FMI 3 StateSpace with n = 4 (the simulation guide's example; FMPy 0.3.32 sets
    it outside configuration mode and the strict FMU refuses): four lags
    x' = u - x with u = 1, so y = k x = 2 (1 - exp(-t)) in every element
    (the FMU's co-simulation integrates with Euler at 1 ms)."""
    path = standalone["statespace", 3]
    csv = tmp_path / "u.csv"
    csv.write_text("time,u[0],u[1],u[2],u[3]\n0,1,1,1,1\n1,1,1,1,1\n")
    out = tmp_path / "ss.csv"
    assert main(["fmu", "simulate", str(path), "--start", "n=4", "--input", str(csv),
                 "--stop", "1", "--step", "0.01", "--out", str(out)]) == 0
    rows = np.genfromtxt(out, delimiter=",", names=True)
    assert rows.dtype.names == ("time", "y0", "y1", "y2", "y3")
    for k in range(4):
        np.testing.assert_allclose(rows[f"y{k}"], 2 * (1 - np.exp(-rows["time"])), atol=2e-3)


@pytest.mark.parametrize("args, match", [
    (["statespace", 3, "n=99"], r"start value 99 for 'n' is outside its declared range \[1, 8\]"),
    (["bouncing_ball", 2, "e=5"], r"5 for 'e' is outside its declared range \[0.5, 1\]"),
    (["bouncing_ball", 3, "e=0.1"], r"0.1 for 'e' is outside its declared range \[0.5, 1\]"),
    (["feedthrough", 2, "String_input=a\0b"], "holds a NUL character"),
])
def test_start_values_outside_the_declared_range_are_one_line_errors(standalone, capsys, args,
                                                                     match):
    name, version, start = args
    assert main(["fmu", "simulate", str(standalone[name, version]), "--start", start,
                 "--stop", "0.1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    import re

    assert re.search(match, err), err


def test_a_csv_integer_that_is_not_whole_is_refused(standalone, tmp_path, capsys):
    csv = tmp_path / "in.csv"
    csv.write_text("time,Int32_input\n0,1\n1,2.5\n")
    assert main(["fmu", "simulate", str(standalone["feedthrough", 3]), "--input", str(csv),
                 "--stop", "1"]) == 2
    err = capsys.readouterr().err
    assert "input 'Int32_input' is of type Int32 and takes whole numbers; the column holds 2.5" \
        in err


def test_an_fmu_with_only_scheduled_execution_says_clocks_are_not_supported(tmp_path, capsys):
    p = tmp_path / "Clocks.fmu"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("modelDescription.xml", """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Clocks" instantiationToken="{x}">
  <ScheduledExecution modelIdentifier="Clocks"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Clock name="inClock1" valueReference="1001" causality="input" intervalVariability="triggered"/>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
""")
    assert main(["fmu", "simulate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "offers neither co-simulation nor model exchange (only scheduled execution, with " \
           "clocks): clocks and scheduled execution are not supported" in err
    assert "choose interface" not in err


def _twice(src, p, member, data):
    with zipfile.ZipFile(src) as a, zipfile.ZipFile(p, "w") as b:
        for info in a.infolist():
            b.writestr(info, a.read(info))
        with pytest.warns(UserWarning, match="Duplicate name"):
            b.writestr(member, data(a))


def test_an_fmu_naming_a_member_twice_with_different_bytes_is_refused(standalone, tmp_path,
                                                                      capsys):
    p = tmp_path / "twice.fmu"
    _twice(standalone["vanderpol", 2], p, "modelDescription.xml",
           lambda a: a.read("modelDescription.xml").replace(b"<ModelVariables>",
                                                            b"<ModelVariables> "))
    assert main(["fmu", "info", str(p)]) == 2
    assert "holds the member 'modelDescription.xml' twice, with different contents" in \
        capsys.readouterr().err


def test_an_fmu_zipping_a_member_twice_as_it_is_runs_as_the_original(standalone, tmp_path):
    """The Reference FMUs' own build zips Roberts.fmu with one member twice,
    byte for byte the same: FMPy runs it, and so does the toolbox, with the
    original's values."""
    import fmpy

    src = standalone["vanderpol", 2]
    p = tmp_path / "twice.fmu"
    binary = next(n for n in zipfile.ZipFile(src).namelist() if n.endswith(".so"))
    _twice(src, p, binary, lambda a: a.read(binary))
    _twice(src, tmp_path / "md.fmu", "modelDescription.xml",
           lambda a: a.read("modelDescription.xml"))
    from toolbox.fmi.simulate import simulate_fmu

    ref = fmpy.simulate_fmu(str(p), stop_time=1.0, step_size=0.01, output_interval=0.01)
    for q in (p, tmp_path / "md.fmu"):
        ours = simulate_fmu(str(q), stop=1.0, step=0.01)
        same = simulate_fmu(str(src), stop=1.0, step=0.01)
        for name in ours.signals:
            np.testing.assert_array_equal(ours[name], same[name])
        np.testing.assert_allclose(ours["x0"], ref["x0"], rtol=1e-12, atol=1e-14)


def test_substeps_are_bounded_like_steps(standalone, capsys):
    assert main(["fmu", "simulate", str(standalone["vanderpol", 2]), "--interface", "me",
                 "--substeps", "1000000000"]) == 2
    assert "substeps 1000000000 is more than 1,000,000" in capsys.readouterr().err
    assert main(["fmu", "simulate", str(standalone["vanderpol", 2]), "--interface", "me",
                 "--substeps", "100000", "--stop", "20000", "--step", "0.01"]) == 2
    assert "integrator steps, more than 1e+08" in capsys.readouterr().err


def test_stop_zero_blames_the_stop_time(standalone, capsys):
    assert main(["fmu", "simulate", str(standalone["vanderpol", 2]), "--stop", "0"]) == 2
    assert "--stop 0.0 must be after the start time 0.0 s" in capsys.readouterr().err


@pytest.mark.slow
def test_block_set_up_is_linear_in_the_number_of_ports():
    """100,000 outputs (a quadratic duplicate check took minutes); a
    duplicate among them is still found."""
    class Many(Block):
        outputs = tuple(Port(f"y{i}") for i in range(100_000))

    assert len(Many("m").outputs) == 100_000

    class Twice(Block):
        outputs = (*(Port(f"y{i}") for i in range(1000)), Port("y7"))

    with pytest.raises(Exception, match=r"declares the output \['y7'\] more than once"):
        Twice("t")


def test_a_stiff_model_exchange_fmu_runs_with_cvode(standalone, tmp_path, capsys):
    """The DC motor FMU with a 0.1 ms electrical time constant (L = 1e-4 H)
    at a 1 ms step: Euler diverges (a NaN, named, at 0.32 s); CVode follows
    the motor's transfer function (python-control, exact) and FMPy's own
    CVode run."""
    import control

    path = standalone["dc_motor", 2]
    csv = tmp_path / "v.csv"
    csv.write_text("time,V\n0,10\n1,10\n")
    args = ["fmu", "simulate", str(path), "--interface", "me", "--start", "L=0.0001",
            "--input", str(csv), "--stop", "1", "--step", "0.001"]
    assert main([*args, "--solver", "euler", "--out", str(tmp_path / "e.csv")]) == 2
    assert "non-finite value" in capsys.readouterr().err
    assert main([*args, "--solver", "cvode", "--out", str(tmp_path / "c.csv")]) == 0
    rows = np.genfromtxt(tmp_path / "c.csv", delimiter=",", names=True)
    R, L, K, J, b = 1.0, 1e-4, 0.01, 0.01, 0.1
    G = control.tf([K], [J * L, J * R + b * L, b * R + K ** 2])
    _, w = control.step_response(10 * G, rows["time"])
    np.testing.assert_allclose(rows["w"], w, atol=1e-4)
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", stop_time=1.0,
                            output_interval=0.001, start_values={"L": 1e-4},
                            input=np.array([(0.0, 10.0), (1.0, 10.0)],
                                           dtype=[("time", float), ("V", float)]))
    np.testing.assert_allclose(rows["w"][-1], ref["w"][-1], rtol=1e-4)


def test_cvode_finds_the_state_events_fmpy_finds(standalone, version):
    """The bouncing ball with CVode (root finding on its event indicator):
    the heights at every communication point equal FMPy's CVode run (the
    row after each event) to the solvers' tolerance."""
    from tests.fmi.conftest import fmpy_rows_at, run_fmu

    path = standalone["bouncing_ball", version]
    ours = run_fmu(path, 0.01, 3.0, interface="me", solver="cvode")
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", stop_time=3.0,
                            output_interval=0.01, relative_tolerance=1e-6)
    np.testing.assert_allclose(ours["fmu.h"], fmpy_rows_at(ref, ours.time)["h"], atol=1e-3)
    assert (np.diff(np.sign(ours["fmu.v"])) > 0).sum() >= 5     # it bounced, many times


def test_simulate_takes_fmpys_words_and_writes_what_fmpy_reads(standalone, tmp_path, capsys):
    """--stop-time, --output-interval and --output-variables as FMPy names
    them: the CSV loads with fmpy.util.read_csv and equals FMPy's own
    co-simulation run at those points; --version answers."""
    from fmpy.util import read_csv

    path = standalone["dc_motor", 2]
    csv = tmp_path / "v.csv"
    csv.write_text("time,V\n0,10\n1,10\n")
    out = tmp_path / "r.csv"
    assert main(["fmu", "simulate", str(path), "--stop-time", "1", "--step", "0.001",
                 "--output-interval", "0.05", "--output-variables", "w", "--input", str(csv),
                 "--out", str(out)]) == 0
    ours = read_csv(str(out))
    assert ours.dtype.names == ("time", "w") and len(ours) == 21
    ref = fmpy.simulate_fmu(path, stop_time=1.0, step_size=0.001, output_interval=0.05,
                            output=["w"], input=np.array([(0.0, 10.0), (1.0, 10.0)],
                                                         dtype=[("time", float), ("V", float)]))
    np.testing.assert_allclose(ours["time"], ref["time"], atol=1e-12)
    np.testing.assert_allclose(ours["w"], ref["w"], rtol=1e-9, atol=1e-12)
    capsys.readouterr()
    assert main(["--version"]) == 0
    from toolbox import __version__

    assert capsys.readouterr().out == f"toolbox {__version__}\n"


@pytest.mark.slow
def test_fmu_validate_names_every_problem(standalone, tmp_path, capsys):
    good = standalone["dc_motor", 2]
    assert main(["fmu", "validate", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: valid (FMI 2.0, cs and me; 11 variables)\n"
    bad = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(good) as a, zipfile.ZipFile(bad, "w") as b:
        for info in a.infolist():
            if not info.filename.startswith("binaries/"):
                b.writestr(info, a.read(info))
    assert main(["fmu", "validate", str(bad)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and all("has no binary for this platform" in ln for ln in lines)
    assert lines[0].startswith(f"{bad}: co-simulation:") and "model exchange:" in lines[1]


def test_a_result_saved_as_mat_reads_back_in_scipy(standalone, tmp_path):
    from scipy.io import loadmat

    path = standalone["vanderpol", 2]
    assert main(["fmu", "simulate", str(path), "--stop", "2", "--out", str(tmp_path / "r.csv")]) == 0
    assert main(["fmu", "simulate", str(path), "--stop", "2", "--out", str(tmp_path / "r.mat")]) == 0
    rows = np.genfromtxt(tmp_path / "r.csv", delimiter=",", names=True)
    m = loadmat(tmp_path / "r.mat")
    np.testing.assert_array_equal(m["time"].ravel(), rows["time"])
    np.testing.assert_array_equal(m["x0"].ravel(), rows["x0"])
    assert [str(n[0]) for n in m["names"].ravel()][:2] == ["x0", "x1"]
