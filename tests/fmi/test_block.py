"""FmuBlock against analytic solutions and against FMPy's own simulate_fmu."""
import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from toolbox.core import Diagram, Master
from toolbox.core.library import Constant, Source
from toolbox.errors import AlgebraicLoopError, ParameterError
from toolbox.fmi import FmuBlock


@pytest.mark.slow
def test_ports_units_parameters_and_feedthrough_come_from_the_description(fmus, version):
    msd = FmuBlock(fmus["msd", version])
    assert [p.name for p in msd.inputs] == ["F"]
    assert {p.name: p.unit for p in msd.outputs} == {"x": "m", "v": "m/s"}
    assert msd.input("F").unit == "N"
    assert msd.p["k"] == 4.0 and msd.p["n_sub"] == 10
    assert msd.feedthrough == {"x": (), "v": ()}
    gain = FmuBlock(fmus["gain", version])
    assert gain.feedthrough == {"y": ("u",)}
    with pytest.raises(ParameterError, match="no parameter 'stiffness'"):
        msd.set_param("stiffness", 1.0)
    msd.close()
    gain.close()


def test_lag_fmu_matches_the_exponential_solution(fmus, version):
    d = Diagram()
    d.add(Constant("u", 2.0), FmuBlock(fmus["lag", version], "lag", {"T": 0.25, "k": 1.5}))
    d.connect("u.y", "lag.u")
    res = Master(d, 0.01).run(2.0)
    np.testing.assert_allclose(res["lag.y"], 3.0 * (1 - np.exp(-res.time / 0.25)), atol=1e-12)


def test_mass_spring_damper_matches_the_free_vibration_solution(fmus, version):
    m, c, k, x0 = 1.0, 0.4, 4.0, 1.0
    d = Diagram()
    d.add(Constant("F", 0.0), FmuBlock(fmus["msd", version], "msd", {"x0": x0}))
    d.connect("F.y", "msd.F")
    res = Master(d, 0.01).run(10.0)
    wn = math.sqrt(k / m)
    zeta = c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = res.time
    x = np.exp(-zeta * wn * t) * x0 * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    # RK4 with 1 ms sub-steps: global error of order (1e-3)^4
    np.testing.assert_allclose(res["msd.x"], x, atol=1e-10)


def test_same_fmu_gives_the_same_numbers_as_fmpy_simulate(fmus, version):
    path = fmus["msd", version]
    t = np.arange(0, 5.0 + 1e-9, 0.01)
    force = np.sin(2 * t)
    signal = np.array(list(zip(t, force)), dtype=[("time", float), ("F", float)])
    ref = simulate_fmu(str(path), stop_time=5.0, output_interval=0.01, input=signal,
                       output=["x", "v"])
    d = Diagram()
    d.add(Source("F", lambda tt: math.sin(2 * tt), unit="N"), FmuBlock(path, "msd"))
    d.connect("F.y", "msd.F")
    res = Master(d, 0.01).run(5.0)
    assert len(ref) == len(res)
    np.testing.assert_allclose(res["msd.x"], ref["x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["msd.v"], ref["v"], rtol=0, atol=1e-12)


def test_two_fmus_in_a_feedback_loop_follow_the_exact_recurrence(fmus, version):
    # lag (no feedthrough) -> gain k = -1 (feedthrough) -> lag: not algebraic.
    # With the input held over each step, y_{k+1} = y_k ((1 + kl) e^{-h/T} - kl).
    h, T, kl = 0.01, 0.3, 1.0
    d = Diagram()
    d.add(FmuBlock(fmus["lag", version], "lag", {"T": T, "k": kl, "y0": 1.0}),
          FmuBlock(fmus["gain", version], "fb", {"k": -1.0}))
    d.connect("lag.y", "fb.u")
    d.connect("fb.y", "lag.u")
    res = Master(d, h).run(1.0)
    n = np.arange(len(res))
    np.testing.assert_allclose(res["lag.y"], ((1 + kl) * math.exp(-h / T) - kl) ** n,
                               rtol=1e-12)
    np.testing.assert_allclose(res["fb.y"], -res["lag.y"], rtol=1e-15)


def test_two_feedthrough_fmus_in_a_loop_are_an_algebraic_loop(fmus, version):
    d = Diagram()
    d.add(FmuBlock(fmus["gain", version], "a"), FmuBlock(fmus["gain", version], "b"))
    d.connect("a.y", "b.u")
    d.connect("b.y", "a.u")
    with pytest.raises(AlgebraicLoopError, match="a.y -> b.u"):
        d.build()


def test_integer_and_boolean_ports(fmus, version):
    blk = FmuBlock(fmus["counter", version], "cnt", {"increment": 3})
    assert {p.name: p.kind for p in blk.outputs} == {"level": "float", "count": "int",
                                                     "parity": "bool"}
    assert blk.input("enable").kind == "bool"
    d = Diagram()
    d.add(Constant("en", True), blk)
    d.connect("en.y", "cnt.enable")
    res = Master(d, 0.1).run(1.0)
    k = np.arange(len(res))
    assert res["cnt.count"].dtype.kind == "i" and res["cnt.parity"].dtype == bool
    np.testing.assert_array_equal(res["cnt.count"], 3 * k)
    np.testing.assert_array_equal(res["cnt.parity"], (3 * k) % 2 == 1)
    d2 = Diagram()
    d2.add(Constant("en", False), FmuBlock(fmus["counter", version], "cnt"))
    d2.connect("en.y", "cnt.enable")
    assert Master(d2, 0.1).run(1.0)["cnt.count"].max() == 0


def test_rerun_resets_the_instance_without_extracting_again(fmus, version):
    blk = FmuBlock(fmus["lag", version], "lag", {"T": 0.5})
    folder = blk.extracted_to
    d = Diagram()
    d.add(Constant("u", 1.0), blk)
    d.connect("u.y", "lag.u")
    m = Master(d, 0.01)
    first = m.run(1.0)
    instance = blk._adapter
    blk.set_param("T", 0.25)        # a new value for the next run
    second = m.run(1.0)
    assert blk._adapter is instance and blk.extracted_to == folder
    np.testing.assert_allclose(first["lag.y"][-1], 1 - math.exp(-2), rtol=1e-12)
    np.testing.assert_allclose(second["lag.y"][-1], 1 - math.exp(-4), rtol=1e-12)
    blk.close()
    assert not folder.exists()


def test_fmu_block_works_in_the_one_block_harness(fmus, version):
    from toolbox.core import run_block

    res = run_block(FmuBlock(fmus["gain", version], "g", {"k": 2.5}),
                    {"u": np.linspace(0, 1, 11)}, dt=0.1)
    np.testing.assert_allclose(res["y"], 2.5 * np.linspace(0, 1, 11))
