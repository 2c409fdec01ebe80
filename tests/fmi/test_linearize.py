"""Linearising model-exchange FMUs: the FMU's directional derivatives and
central differences with get/setFMUstate, both against the analytic
Jacobians of the models behind our standalone FMUs (FMI 2.0 and 3.0), and
a hover loop whose plant comes in as a StateSpace."""
import numpy as np
import pytest

from toolbox.analysis.margins import hover_loop
from toolbox.errors import FmuError, ToolboxError
from toolbox.fmi.linearize import linearize_fmu
from toolbox.plants import build_model, hover


@pytest.fixture(scope="module")
def fmus(example_fmu):
    return {(n, v): example_fmu(n, v) for n, v in
            (("vanderpol", 2), ("vanderpol", 3), ("statespace", 3), ("bouncing_ball", 2),
             ("bouncing_ball", 3))}


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("method, tol", [("directional", 1e-15), ("differences", 1e-8)])
def test_van_der_pol_jacobian_is_the_analytic_one(fmus, version, method, tol):
    mu, x0, x1 = 1.5, 0.7, -0.4
    r = linearize_fmu(fmus["vanderpol", version], start={"mu": mu}, x=[x0, x1], method=method)
    A = [[0.0, 1.0], [-2 * mu * x0 * x1 - 1, mu * (1 - x0 ** 2)]]
    np.testing.assert_allclose(r.ss.A, A, atol=tol)
    np.testing.assert_allclose(r.ss.C, np.eye(2), atol=tol)        # outputs x0, x1
    assert r.ss.state_labels == ["x0", "x1"] and r.ss.output_labels == ["x0", "x1"]
    np.testing.assert_allclose(r.dx0, [x1, mu * (1 - x0 ** 2) * x1 - x0], atol=1e-15)
    expected = (f"fmi{version}GetDirectionalDerivative" if method == "directional" else
                "central differences, the FMU restored")
    assert r.method.startswith(expected)


@pytest.mark.parametrize("method", ["auto", "differences"])
def test_fmi3_array_states_and_inputs(fmus, method):
    # x' = u - x, y = k x, n = 4 lags: A = -I, B = I, C = k I, D = 0
    u = [1.0, 2.0, 3.0, 4.0]
    r = linearize_fmu(fmus["statespace", 3], start={"n": 4, "k": 3.0}, inputs={"u": u},
                      method=method)
    np.testing.assert_allclose(r.ss.A, -np.eye(4), atol=1e-9)
    np.testing.assert_allclose(r.ss.B, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(r.ss.C, 3 * np.eye(4), atol=1e-8)
    np.testing.assert_allclose(r.ss.D, 0, atol=1e-9)
    assert r.ss.input_labels == [f"u[{i}]" for i in range(4)]
    assert r.ss.state_labels == [f"x[{i}]" for i in range(4)]
    np.testing.assert_allclose(r.dx0, u)                      # x = 0 after initialisation
    assert r.method.startswith("fmi3GetDirectional" if method == "auto" else "central")


@pytest.mark.parametrize("version", [2, 3])
def test_without_directional_derivatives_differences_are_used(fmus, version):
    r = linearize_fmu(fmus["bouncing_ball", version])
    np.testing.assert_allclose(r.ss.A, [[0.0, 1.0], [0.0, 0.0]], atol=1e-9)   # h' = v, v' = -g
    assert "restored with" in r.method
    with pytest.raises(FmuError, match="does not provide directional derivatives"):
        linearize_fmu(fmus["bouncing_ball", version], method="directional")


def test_get_and_set_fmu_state_of_the_standalone_wrapper_through_fmpy(fmus):
    """The snapshot the differences restore with, exercised through FMPy's
    own bindings on the same binary: states moved after getFMUstate come
    back with setFMUstate."""
    import ctypes

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    path = str(fmus["vanderpol", 2])
    md = read_model_description(path)
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="snap")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    state = fmu.getFMUstate()
    fmu.setContinuousStates((ctypes.c_double * 2)(0.25, -0.5), 2)
    moved = fmu.getReal([1, 3])
    fmu.setFMUstate(state)
    back = fmu.getReal([1, 3])
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()
    assert moved == [0.25, -0.5] and back == [2.0, 0.0]       # the start values


@pytest.mark.compile
@pytest.mark.slow
def test_a_cs_only_or_unknown_input_is_a_clear_error(fmus, tmp_path):
    from toolbox.fmi.export import export_fmu

    cs = export_fmu(build_model(), tmp_path / "q.fmu", 2)
    with pytest.raises(FmuError, match="model-exchange interface"):
        linearize_fmu(cs)
    with pytest.raises(FmuError, match="has no input 'w'"):
        linearize_fmu(fmus["statespace", 3], inputs={"w": 1.0})


@pytest.mark.slow
def test_hover_loop_takes_the_plant_as_a_statespace():
    m = build_model()
    ss = m.linearize(*hover(m))
    own = hover_loop("pid")
    given = hover_loop("pid", plant=ss)
    assert given.margins("u1") == own.margins("u1")
    # the same plant with its outputs renamed, named by the caller
    renamed = ss.copy()
    renamed.set_outputs([f"out{i}" for i in range(ss.noutputs)])
    alt = hover_loop("pid", plant=renamed, measurements=[f"out{i}" for i in range(12)])
    assert alt.margins("att_roll") == own.margins("att_roll")
    with pytest.raises(ToolboxError, match="lacks the output"):
        hover_loop("pid", plant=renamed)
