"""Input files: the CSV format FMPy reads, interpolated as FMPy's Input does
(continuous linearly, discrete held, the value after a repeated time), and
bad files refused with the file, the row and the column."""
import fmpy
import numpy as np
import pytest

from toolbox.cli import main
from toolbox.core.table import InputTable, read_table
from toolbox.errors import ConfigurationError


def test_interpolation_matches_fmpy_input():
    from fmpy.simulation import Input

    t = np.array([0.0, 0.5, 1.0, 1.0, 2.0])
    v = np.array([0.0, 2.0, 1.0, 5.0, 3.0])
    tab = InputTable("i", t, {"u": v, "d": v}, discrete=["d"])
    for time in np.linspace(-0.5, 2.5, 61):
        ref_c = Input.interpolate(time, t, v.reshape(1, -1), after_event=True)[0][0]
        ref_d = Input.interpolate(time, t, v.reshape(1, -1), discrete=True,
                                  after_event=True)[0][0]
        assert tab.value("u", time) == pytest.approx(ref_c, abs=1e-12), time
        assert tab.value("d", time) == ref_d, time


def test_an_input_file_drives_an_fmu_as_in_fmpy(fmus, version, tmp_path):
    csv = tmp_path / "in.csv"
    csv.write_text("time,u\n0,0\n0.5,1\n1.5,1\n1.5,-1\n3,0.5\n")
    out = tmp_path / "out.csv"
    path = str(fmus["lag", version])
    assert main(["fmu", "simulate", path, "--input", str(csv), "--stop", "3", "--step", "0.01",
                 "--out", str(out)]) == 0
    ours = np.genfromtxt(out, delimiter=",", names=True)
    ref = fmpy.simulate_fmu(path, input=fmpy.util.read_csv(str(csv)), stop_time=3.0,
                            output_interval=0.01)
    np.testing.assert_allclose(ref["time"], ours["time"], atol=1e-12)
    np.testing.assert_allclose(ours["y"], ref["y"], rtol=0, atol=1e-9)


def test_a_discrete_input_is_held(fmus, tmp_path, capsys):
    csv = tmp_path / "in.csv"
    csv.write_text("time,enable\n0,true\n0.35,false\n0.65,true\n")
    assert main(["fmu", "simulate", str(fmus["counter", 2]), "--input", str(csv)]) == 0
    rows = np.genfromtxt(capsys.readouterr().out.splitlines(), delimiter=",", names=True)
    # enabled at 0.0-0.3 and 0.7-0.9 (steps start at t; 1.0 is the last sample)
    expect = np.cumsum([0] + [1 if (t < 0.35 or t >= 0.65) else 0 for t in rows["time"][:-1]])
    np.testing.assert_array_equal(rows["count"], expect)


@pytest.mark.parametrize("text,match", [
    ("", "is empty"),
    ("t,u\n0,1\n", "the first column must be 'time'"),
    ("time,u\n", "has a header but no rows"),
    ("time,u,u\n0,1,2\n", "a column name is repeated"),
    ("time,u\n0,1,2\n", r"row 2: 3 values for 2 columns"),
    ("time,u\n0,abc\n", r"row 2, column 'u': 'abc' is not a number"),
    ("time,u\n0,nan\n", r"row 2, column 'u': 'nan' is not finite"),
    ("time,u\n1,0\n0,1\n", r"row 3: time goes backwards"),
])
def test_bad_input_files(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ConfigurationError, match=match):
        read_table(p)


def test_an_unknown_column_names_the_inputs(fmus, tmp_path, capsys):
    p = tmp_path / "in.csv"
    p.write_text("time,v\n0,1\n")
    assert main(["fmu", "simulate", str(fmus["lag", 2]), "--input", str(p)]) == 2
    assert "column 'v' is not an input of the FMU; inputs: u" in capsys.readouterr().err


@pytest.mark.compile
@pytest.mark.slow
def test_input_derivatives_interpolate_a_ramp_inside_each_step(tmp_path):
    """The ramp_lag example interpolates its input with the derivative it is
    given (canInterpolateInputs): on a ramp u = a t sampled at the
    communication points, with derivatives it follows the exact ramp
    response k a (t - T (1 - exp(-t/T))) from the second step on; held (the
    default, FMPy's too, equal to FMPy's) it lags. (FMPy 0.3.32's own
    set_input_derivatives cannot be the peer here: it allocates nine
    derivatives whatever the inputs, simulation.py line 291, and fails on
    one.)"""
    import fmpy

    from toolbox.fmi.examples import build_example
    from toolbox.fmi.simulate import simulate_fmu

    path = build_example("ramp_lag", tmp_path, 2)
    h, a, T, k = 0.1, 2.0, 0.5, 1.5
    t = np.arange(0, 31) * h
    csv = tmp_path / "u.csv"
    csv.write_text("time,u\n" + "".join(f"{x:.10g},{a * x:.17g}\n" for x in t))
    table = np.genfromtxt(csv, delimiter=",", names=True)
    start = {"T": T, "k": k}
    ours = simulate_fmu(path, stop=3.0, step=h, input=csv, start=start, input_derivatives=True)
    held = simulate_fmu(path, stop=3.0, step=h, input=csv, start=start)
    plain = fmpy.simulate_fmu(str(path), stop_time=3.0, step_size=h, output_interval=h,
                              input=table, start_values=start)
    np.testing.assert_allclose(held["y"], plain["y"], rtol=1e-12, atol=1e-14)
    # the first step has no slope yet (0, as FMPy at the table's start): from the
    # second on, each step adds exactly what the ramp adds
    exact = k * a * (t - T * (1 - np.exp(-t / T)))
    first = exact[1] - ours["y"][1]
    np.testing.assert_allclose(ours["y"][1:], exact[1:] - first * np.exp(-(t[1:] - h) / T),
                               rtol=1e-10, atol=1e-12)
    assert abs(held["y"][-1] - exact[-1]) > 1000 * abs(ours["y"][-1] - exact[-1])


@pytest.mark.compile
@pytest.mark.slow
def test_input_derivatives_are_refused_where_the_fmu_cannot_take_them(tmp_path):
    from toolbox.errors import ConfigurationError
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.examples import build_example

    with pytest.raises(ConfigurationError, match="does not declare canInterpolateInputs"):
        FmuBlock(build_example("lag", tmp_path, 2), input_derivatives=True)
    with pytest.raises(ConfigurationError, match="FMI 2 co-simulation's"):
        FmuBlock(build_example("ramp_lag", tmp_path, 3), input_derivatives=True)
