"""The quad-rotor exported as a native FMU: FMPy's validator, agreement with
the CasADi block over a 10 s flight, an independent importer (libcosim), a
plain C driver with no Python, and bad input."""
import math
import subprocess
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from toolbox.core import Diagram, Master
from toolbox.core.library import Source
from toolbox.errors import ConfigurationError, FmuError
from toolbox.fmi import FmuBlock
from toolbox.fmi.build import fmi_headers
from toolbox.fmi.export import export_fmu
from toolbox.plants import CasadiBlock, ModelBuilder, build_model

H = 1e-3


@pytest.fixture(scope="module")
def model():
    return build_model()


@pytest.fixture(scope="module")
def quad_fmus(model, tmp_path_factory):
    out = tmp_path_factory.mktemp("quad")
    return {v: export_fmu(model, out / f"quadrotor_fmi{v}.fmu", v) for v in (2, 3)}


def thrusts(t):
    """Time-varying thrust commands around hover (N): climbs, rolls, pitches, yaws."""
    hover = 0.65 * 9.81 / 4
    return hover + np.array([0.30 * math.sin(1.3 * t) + 0.05,
                             0.20 * math.sin(2.1 * t + 0.4),
                             0.25 * math.sin(1.7 * t + 1.0) + 0.05,
                             0.15 * math.sin(0.9 * t + 2.0)])


def flight(plant, stop=10.0):
    d = Diagram()
    d.add(Source("cmd", thrusts, shape=(4,), unit="N"), plant)
    d.connect("cmd.y", "plant.F")
    return Master(d, H).run(stop)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_validator_reports_no_problem(quad_fmus, version):
    assert validate_fmu(str(quad_fmus[version])) == []


def test_model_description(quad_fmus, model):
    md = read_model_description(str(quad_fmus[2]))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["F[2]"].causality == "input" and by_name["F[2]"].unit == "N"
    assert by_name["m"].causality == "parameter" and by_name["m"].variability == "tunable"
    assert float(by_name["m"].start) == 0.65 and by_name["Ixx"].unit == "kg.m2"
    assert by_name["state.z"].causality == "local"
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["pos[0]"] == [] and deps["rates[2]"] == []
    assert deps["thrust[1]"] == ["F[1]"] and deps["saturation[3]"] == ["F[3]"]
    assert len(md.initialUnknowns) == model.ny
    assert float(md.defaultExperiment.stepSize) == H
    with zipfile.ZipFile(quad_fmus[2]) as zf:
        assert "sources/model.c" in zf.namelist()


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_fmu_matches_the_casadi_block_over_a_10_s_flight(model, quad_fmus, version):
    native = flight(CasadiBlock(model, "plant"))
    fmu = flight(FmuBlock(quad_fmus[version], "plant"))
    assert abs(native["plant.pos"][-1, 2]) > 1.0           # it really flew
    assert np.abs(native["plant.att"]).max() > 0.1
    for sig in ("pos", "vel", "att", "rates", "thrust", "saturation"):
        np.testing.assert_allclose(fmu[f"plant.{sig}"], native[f"plant.{sig}"], rtol=0,
                                   atol=1e-9, err_msg=sig)


def test_tunable_parameters_reach_the_fmu(model, quad_fmus):
    heavy = build_model(params={"m": 0.8})
    native = flight(CasadiBlock(heavy, "plant"), stop=2.0)
    fmu = flight(FmuBlock(quad_fmus[2], "plant", {"m": 0.8}), stop=2.0)
    np.testing.assert_allclose(fmu["plant.pos"], native["plant.pos"], atol=1e-9)


def test_libcosim_runs_the_fmu_with_the_same_results(model, quad_fmus):
    libcosim = pytest.importorskip(
        "libcosimpy", reason="libcosimpy (the Open Simulation Platform's libcosim, an "
        "independent FMI 2.0 importer) is not installed; `make install` installs it from PyPI")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    del libcosim
    log_output_level(CosimLogLevel.ERROR)
    n = 2000
    ex = CosimExecution.from_step_size(int(round(H * 1e9)))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=str(quad_fmus[2]), instance_name="quad"))
    vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
    man = CosimManipulator.create_override()
    obs = CosimObserver.create_last_value()
    ex.add_manipulator(man)
    ex.add_observer(obs)
    outs = [vr[f"{g}[{i}]"] for g in ("pos", "vel", "att", "rates") for i in range(3)]
    ins = [vr[f"F[{i}]"] for i in range(4)]
    rows = []
    for k in range(n):
        man.slave_real_values(idx, ins, list(thrusts(k * H)))   # u(t_k), then t_k -> t_k+1
        assert ex.step(1)
        rows.append(obs.last_real_values(idx, outs))
    cosim = np.array(rows)
    native = flight(CasadiBlock(model, "plant"), stop=n * H)
    ref = np.hstack([native[f"plant.{g}"][1:] for g in ("pos", "vel", "att", "rates")])
    np.testing.assert_allclose(cosim, ref, rtol=0, atol=1e-9)


DRIVER = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }
int main(int argc, char **argv) {
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 1; }
    fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)dlsym(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)dlsym(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)dlsym(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_ =
        (fmi2ExitInitializationModeTYPE *)dlsym(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *setr = (fmi2SetRealTYPE *)dlsym(lib, "fmi2SetReal");
    fmi2GetRealTYPE *getr = (fmi2GetRealTYPE *)dlsym(lib, "fmi2GetReal");
    fmi2DoStepTYPE *step = (fmi2DoStepTYPE *)dlsym(lib, "fmi2DoStep");
    fmi2FreeInstanceTYPE *freei = (fmi2FreeInstanceTYPE *)dlsym(lib, "fmi2FreeInstance");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("q", fmi2CoSimulation, argv[2], "", &cb, 0, 0);
    if (!c) return 2;
    setup(c, 0, 0.0, 0.0, 0, 0.0);
    enter(c);
    exit_(c);
    fmi2ValueReference in[4] = {IN0, IN0 + 1, IN0 + 2, IN0 + 3}, out[1] = {OUTZ};
    fmi2Real F[4] = {3.0, 3.0, 3.0, 3.0}, z;
    for (int k = 0; k < 1000; k++) {
        setr(c, in, 4, F);
        if (step(c, k * 1e-3, 1e-3, fmi2True) != fmi2OK) return 3;
    }
    getr(c, out, 1, &z);
    printf("%.17g\n", z);
    freei(c);
    return 0;
}
"""


def test_the_fmu_runs_from_plain_c_without_python(model, quad_fmus, tmp_path):
    path = quad_fmus[2]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with zipfile.ZipFile(path) as zf:
        zf.extract("binaries/linux64/quadrotor.so", tmp_path)
    src = tmp_path / "driver.c"
    src.write_text(DRIVER)
    exe = tmp_path / "driver"
    subprocess.run(["gcc", "-O1", f"-I{fmi_headers()}", f"-DIN0={vr['F[0]']}",
                    f"-DOUTZ={vr['pos[2]']}", str(src), "-o", str(exe), "-ldl"], check=True)
    out = subprocess.run([str(exe), str(tmp_path / "binaries/linux64/quadrotor.so"), md.guid],
                         capture_output=True, text=True, check=True, env={})
    z_c = float(out.stdout)
    d = Diagram()
    from toolbox.core.library import Constant
    d.add(Constant("F", np.full(4, 3.0), unit="N"), CasadiBlock(model, "plant"))
    d.connect("F.y", "plant.F")
    z_py = Master(d, H).run(1.0)["plant.pos"][-1, 2]
    assert z_c == pytest.approx(z_py, abs=1e-12) and z_c > 0.5


def test_export_errors(tmp_path):
    mb = ModelBuilder("m")
    mb.state("x")
    with pytest.raises(ConfigurationError, match="the name 'x' is used twice"):
        mb.input("x")
    with pytest.raises(ConfigurationError, match="must be an identifier"):
        mb.param("", 1.0)
    with pytest.raises(ConfigurationError, match="is not finite"):
        mb.param("k", float("inf"))
    m = build_model()
    with pytest.raises(FmuError, match="no C compiler 'no-cc-here'.*install gcc"):
        export_fmu(m, tmp_path / "q.fmu", cc="no-cc-here")
    assert not (tmp_path / "q.fmu").exists()


def test_start_values_of_states_reach_the_fmu(model, quad_fmus):
    from toolbox.core.library import Constant

    hover = np.full(4, 0.65 * 9.81 / 4)
    blk = FmuBlock(quad_fmus[2], "plant", start={"state.z": 10.0, "state.psi": 0.5})
    d = Diagram()
    d.add(Constant("F", hover, unit="N"), blk)
    d.connect("F.y", "plant.F")
    res = Master(d, H).run(1.0)
    np.testing.assert_allclose(res["plant.pos"][:, 2], 10.0, atol=1e-12)
    np.testing.assert_allclose(res["plant.att"][:, 2], 0.5, atol=1e-12)
    with pytest.raises(FmuError, match=r"'pos\[0\]' \(output, initial calculated\) cannot be given"):
        FmuBlock(quad_fmus[2], "plant", start={"pos[0]": 1.0})
    with pytest.raises(FmuError, match="start= names 'nothing'"):
        FmuBlock(quad_fmus[2], "plant", start={"nothing": 1.0})


@pytest.mark.compile
@pytest.mark.slow
def test_an_exported_controller_driven_by_another_master_as_its_description_says(tmp_path):
    """`toolbox export controller` and the exported plant, run in a plain
    FMPy loop: setting the controller's inputs, reading its outputs, then
    stepping (what the FMU's description asks) gives the toolbox master's
    closed loop; reading the outputs only after doStep (a master that
    ignores the feedthrough) delays the commands by one period, and the
    response changes."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from toolbox.cli import main
    from toolbox.core import Diagram, Master
    from toolbox.core.library import Constant
    from toolbox.fmi import FmuBlock

    ctrl, plant = tmp_path / "pid.fmu", tmp_path / "plant.fmu"
    assert main(["export", "controller", "--controller", "pid", "--out", str(ctrl)]) == 0
    assert main(["export", "quadrotor", "--out", str(plant)]) == 0
    md = read_model_description(str(ctrl))
    assert "read its outputs, then call doStep" in md.description
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False   # its period only
    assert float(md.defaultExperiment.stepSize) == 0.01 and md.generationDateAndTime
    h, n, ref = 0.01, 300, (0.0, 0.0, 1.0)

    def slave(path, name):
        md = read_model_description(str(path))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu, {v.name: v.valueReference for v in md.modelVariables}, md

    def fly(order):
        c, cv, cmd = slave(ctrl, "c")
        p, pv, _ = slave(plant, "p")
        ins = [v.name for v in cmd.modelVariables if v.causality == "input"]
        F = [f"F[{i}]" for i in range(4)]
        z = []
        for k in range(n):
            y = dict(zip(pv, p.getReal(list(pv.values()))))
            z.append(y["pos[2]"])
            values = [ref[int(name[4])] if name.startswith("ref[") else
                      0.0 if name == "yaw_ref" else y[name] for name in ins]
            c.setReal([cv[name] for name in ins], values)
            if order == "as described":
                u = c.getReal([cv[f] for f in F])
                c.doStep(k * h, h)
            else:                                   # outputs read after the step
                c.doStep(k * h, h)
                u = c.getReal([cv[f] for f in F])
            p.setReal([pv[f] for f in F], u)
            p.doStep(k * h, h)
        for f in (c, p):
            f.terminate()
            f.freeInstance()
        return np.array(z)

    d = Diagram("loop")
    c_blk = FmuBlock(ctrl, "ctrl", sample_period=h)
    p_blk = FmuBlock(plant, "plant")
    d.add(Constant("ref", np.array(ref)), Constant("yaw", 0.0), c_blk, p_blk)
    d.connect("ref.y", "ctrl.ref")
    d.connect("yaw.y", "ctrl.yaw_ref")
    for s in ("pos", "vel", "att", "rates"):
        if any(q.name == s for q in c_blk.inputs):
            d.connect(f"plant.{s}", f"ctrl.{s}")
    d.connect("ctrl.F", "plant.F")
    try:
        ours = Master(d, h).run((n - 1) * h)["plant.pos"][:, 2]
    finally:
        c_blk.close()
        p_blk.close()
    right, late = fly("as described"), fly("late")
    np.testing.assert_allclose(right, ours, atol=1e-9)
    assert np.abs(late - ours).max() > 1e-4           # 1e5 times the agreement above


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_a_model_exchange_export_runs_in_fmpys_cvode_and_linearises_exactly(tmp_path, capsys,
                                                                           version):
    """`toolbox export MODEL --model-exchange`: FMPy validates the FMU and
    integrates it with CVode to the motor's exact step response (python-
    control); the toolbox's CVode block gives the same; linearize_fmu on the
    exported quad-rotor at hover, through the FMU's directional derivatives,
    equals the CasADi Jacobian (and central differences agree); a sampled
    controller has no derivatives to export (one line)."""
    import control
    import fmpy
    from fmpy.validation import validate_fmu

    from toolbox.cli import main
    from toolbox.fmi.linearize import linearize_fmu
    from toolbox.plants import model_kind

    motor = tmp_path / "motor.fmu"
    assert main(["export", "dc_motor", "--fmi", str(version), "--out", str(motor)]) == 0
    assert "model exchange and co-simulation" in capsys.readouterr().out   # by default
    assert main(["export", "dc_motor", "--co-simulation-only", "--fmi", str(version),
                 "--out", str(tmp_path / "cs.fmu")]) == 0
    assert fmpy.read_model_description(str(tmp_path / "cs.fmu")).modelExchange is None
    assert validate_fmu(str(motor)) == []
    sig = np.array([(0.0, 1.0), (3.0, 1.0)], dtype=[("time", float), ("V", float)])
    ref = fmpy.simulate_fmu(str(motor), fmi_type="ModelExchange", solver="CVode",
                            relative_tolerance=1e-8, stop_time=3.0, output_interval=0.01,
                            input=sig, output=["w"])
    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1
    _, w = control.step_response(control.tf([K], [J * L, J * R + b * L, b * R + K ** 2]),
                                 ref["time"])
    np.testing.assert_allclose(ref["w"], w, atol=1e-7)
    from toolbox.core import Diagram, Master
    from toolbox.core.library import Constant
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(motor, "fmu", interface="me", solver="cvode")
    d = Diagram("motor")
    d.add(Constant("V", 1.0), blk)
    d.connect("V.y", "fmu.V")
    try:
        ours = Master(d, 0.01).run(3.0)
    finally:
        blk.close()
    np.testing.assert_allclose(ours["fmu.w"], w, atol=1e-5)

    quad = model_kind("quadrotor")
    model = quad.build()
    plant = tmp_path / "quad.fmu"
    export_fmu(model, plant, version, model_exchange=True)
    x0, u0 = quad.trim(model)
    lin = linearize_fmu(str(plant), start={f"state.{n}": float(v)
                                           for n, v in zip(model.state_names, x0)},
                        inputs={"F": np.asarray(u0, float)})
    ss = model.linearize(x0, u0)
    assert lin.method == f"fmi{version}GetDirectionalDerivative"   # the FMU's own, exact
    for k in "ABCD":
        np.testing.assert_allclose(np.asarray(getattr(lin.ss, k)), getattr(ss, k), atol=1e-12)
    diff = linearize_fmu(str(plant), start={f"state.{n}": float(v)
                                            for n, v in zip(model.state_names, x0)},
                         inputs={"F": np.asarray(u0, float)}, method="differences")
    np.testing.assert_allclose(np.asarray(diff.ss.A), ss.A, atol=1e-8)
    assert main(["export", "controller", "--controller", "pid", "--model-exchange",
                 "--out", str(tmp_path / "c.fmu")]) == 2
    assert "is sampled (every 0.01 s): it has no derivatives" in capsys.readouterr().err
