"""FMI 3 arrays sized by a structural parameter, and FMUs that end the
simulation themselves, against FMPy and the analytic solution."""
import math

import fmpy
import numpy as np
import pytest

from tests.fmi.conftest import fmpy_rows_at, run_fmu
from toolbox.cli import main
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant
from toolbox.fmi import FmuBlock


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 3, 5])
def test_array_ports_take_their_size_from_the_structural_parameter(standalone, n):
    blk = FmuBlock(standalone["statespace", 3], "ss", start={"n": n}, params={"k": 3.0})
    assert blk.input("u").shape == (n,) and blk.output_port("y").shape == (n,)
    u = np.arange(1.0, n + 1)
    d = Diagram()
    d.add(blk, Constant("u", u))
    d.connect("u.y", "ss.u")
    res = Master(d, 0.01).run(1.0)
    assert res["ss.y"].shape == (101, n)
    # CS is the FMU's internal Euler at 1 ms: y = k u (1 - exp(-t)) to O(h)
    np.testing.assert_allclose(res["ss.y"][-1], 3.0 * u * (1 - math.exp(-1.0)), rtol=2e-3)
    assert res.to_csv(header=False).splitlines()[0].startswith(
        "time," + ",".join(f"ss.y[{i}]" for i in range(n)))
    blk.close()


def test_arrays_and_a_csv_input_equal_fmpy_in_both_interfaces(standalone, tmp_path):
    """Continuous inputs interpolated, a step (a repeated time) at t = 1 s on
    the grid, the array output y[3]; FMPy reads the same file."""
    path = str(standalone["statespace", 3])
    csv = tmp_path / "u.csv"
    csv.write_text("time,u[0],u[1],u[2]\n0,1,0,-1\n1,1,0.5,-1\n1,2,0.5,-1\n2,0,0.5,1\n")
    from toolbox.core.table import read_table

    t, cols = read_table(csv)
    signal = np.array([(ti, np.array([cols[f"u[{i}]"][k] for i in range(3)]))
                       for k, ti in enumerate(t)], dtype=[("time", float), ("u", float, (3,))])
    for iface in ("cs", "me"):
        assert main(["fmu", "simulate", path, "--interface", iface, "--input", str(csv), "--stop", "2",
                     "--step", "0.01", "--out", str(tmp_path / f"{iface}.csv")]) == 0
        ours = np.genfromtxt(tmp_path / f"{iface}.csv", delimiter=",", names=True)
        kw = dict(fmi_type="ModelExchange", solver="Euler", step_size=0.01) \
            if iface == "me" else dict(fmi_type="CoSimulation")
        ref = fmpy.simulate_fmu(path, input=signal, stop_time=2.0,
                                output_interval=0.01, **kw)
        rows = fmpy_rows_at(ref, ours["time"])
        for i in range(3):
            np.testing.assert_allclose(ours[f"y{i}"], rows["y"][:, i], rtol=0, atol=1e-9)


def test_a_terminate_request_ends_the_run_and_keeps_the_result(standalone, version):
    path = str(standalone["stair", version])
    res = run_fmu(path, 0.1, 10.0)
    assert res.status == "terminated" and "asked to end the simulation at t = 9 s" in res.reason
    assert res.time[-1] == pytest.approx(9.0) and res["fmu.counter"][-1] == 10
    ref = fmpy.simulate_fmu(path, output_interval=0.1, stop_time=10.0)
    assert ref["time"][-1] == pytest.approx(9.0)
    rows = fmpy_rows_at(ref, res.time)
    np.testing.assert_array_equal(res["fmu.counter"], rows["counter"])
    # the counter is the floor of time plus one, stepping exactly on the second
    np.testing.assert_array_equal(res["fmu.counter"][:-1],
                                  np.floor(res.time[:-1] + 1e-9).astype(int) + 1)


def test_a_terminate_request_in_model_exchange(standalone, version):
    path = str(standalone["stair", version])
    res = run_fmu(path, 0.1, 10.0, interface="me")
    assert res.status == "terminated" and res.time[-1] == pytest.approx(9.0)
    ref = fmpy.simulate_fmu(path, fmi_type="ModelExchange", solver="Euler", step_size=0.1,
                            output_interval=0.1, stop_time=10.0)
    rows = fmpy_rows_at(ref, res.time)
    # equal up to the terminating event; there FMPy keeps the values from before
    # the event and the toolbox those after it, as in co-simulation
    np.testing.assert_array_equal(res["fmu.counter"][:-1], rows["counter"][:-1])
    assert res["fmu.counter"][-1] == 10 and rows["counter"][-1] == 9


def test_the_cli_says_why_the_fmu_stopped_and_exits_0(standalone, version, tmp_path, capsys):
    out = tmp_path / "stair.csv"
    assert main(["fmu", "simulate", str(standalone["stair", version]), "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the FMU ended the simulation at t = 9 s" in err[0]
    assert out.read_text().splitlines()[-1] == "9.0,10.0"
