"""What a user who brings FMUs sees: every standalone FMU (the features of the
Modelica Reference FMUs, in our own C and hand-written model descriptions),
FMI 2.0 and 3.0, through `toolbox fmu simulate`: co-simulation equal to
`fmpy.simulate_fmu`, model exchange with --solver euler equal to FMPy's
Euler solver at the same step (to 1e-9)."""
import fmpy
import numpy as np
import pytest

from tests.fmi.conftest import fmpy_rows_at
from toolbox.cli import main
from toolbox.fmi.examples import STANDALONE

# Robertson's kinetics are stiff: a fixed step is unstable there at any practical
# step, so its checks are CVode's (tests/fmi/test_cvode.py)
CASES = [(n, v, i) for n, (_, vs) in STANDALONE.items() for v in vs for i in ("cs", "me")
         if n != "roberts"]
STEP = {"stair": 0.1, "resource": 0.1, "feedthrough": 0.1}


@pytest.mark.parametrize("name,version,iface", CASES,
                         ids=[f"{n}-fmi{v}-{i}" for n, v, i in CASES])
def test_the_cli_equals_fmpy(standalone, tmp_path, name, version, iface, capsys):
    path = str(standalone[name, version])
    h = STEP.get(name, 0.01)
    out = tmp_path / "out.csv"
    args = ["fmu", "simulate", path, "--interface", iface, "--step", str(h), "--out", str(out)]
    assert main(args) == 0
    ours = np.genfromtxt(out, delimiter=",", names=True, deletechars="")
    kw = dict(fmi_type="ModelExchange", solver="Euler", step_size=h) if iface == "me" else \
        dict(fmi_type="CoSimulation")
    ref = fmpy.simulate_fmu(path, output_interval=h, **kw)
    rows = fmpy_rows_at(ref, ours["time"])
    compared = 0
    for col in ref.dtype.names[1:]:
        if ref[col].ndim > 1:
            mine = np.stack([ours[f"{col}[{k}]"] for k in range(ref[col].shape[1])], axis=1)
        elif col in ours.dtype.names:
            mine = ours[col]
        else:
            continue
        theirs = rows[col].astype(float)
        if name == "stair" and iface == "me":     # FMPy's last row is from before the event
            mine, theirs = mine[:-1], theirs[:-1]
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-9, err_msg=col)
        compared += 1
    assert compared >= 1
    if name == "stair":
        assert "the FMU ended the simulation at t = 9 s" in capsys.readouterr().err


@pytest.mark.parametrize("name,version", [(n, v) for n, (_, vs) in STANDALONE.items()
                                          for v in vs])
def test_the_standalone_fmus_are_valid_for_fmpy(standalone, name, version):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(standalone[name, version])) == []
