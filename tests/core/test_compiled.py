"""The compiled executor of FMU diagrams (toolbox.core.compiled) against the
master's Python loop: the same FMUs, the same calls, bitwise the same
results, the same errors and partial results."""
import numpy as np
import pytest

from toolbox.core import Diagram, Master
from toolbox.errors import FmuError, NonFiniteSignalError
from toolbox.fmi import FmuBlock
from toolbox.fmi.examples import EXAMPLES

H = 0.01


@pytest.fixture(scope="module")
def fmus(example_fmu):
    return {(n, v): example_fmu(n, v) for n in EXAMPLES for v in (2, 3)}


def chain(fmus, v, multirate=False):
    """Van der Pol -> lag -> gain (direct feedthrough) -> mass-spring-damper;
    with ``multirate`` the lag at twice the step and the msd at three times."""
    d = Diagram(f"chain{v}")
    d.add(FmuBlock(fmus["vdp", v], "vdp", {"mu": 1.5}),
          FmuBlock(fmus["lag", v], "lag", {"T": 0.3, "k": 2.0},
                   sample_period=2 * H if multirate else None),
          FmuBlock(fmus["gain", v], "g", {"k": -0.7}),
          FmuBlock(fmus["msd", v], "msd", {"m": 1.0, "c": 0.4, "k": 4.0},
                   sample_period=3 * H if multirate else None))
    d.connect("vdp.x0", "lag.u")
    d.connect("lag.y", "g.u")
    d.connect("g.y", "msd.F")
    return d


def _same(a, b):
    assert list(a.signals) == list(b.signals)
    np.testing.assert_array_equal(a.time, b.time)
    for s in a.signals:
        assert np.array_equal(a[s], b[s]), s            # bitwise: max |difference| = 0


@pytest.mark.slow
@pytest.mark.parametrize("v", [2, 3])
@pytest.mark.parametrize("method", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("multirate", [False, True])
def test_the_compiled_loop_equals_the_python_loop_bitwise(fmus, v, method, multirate):
    d = chain(fmus, v, multirate)
    py = Master(d, H, method=method, fuse=False).run(6.0)
    c = Master(d, H, method=method, fuse=True).run(6.0)
    assert py.meta["executor"] == "python" and c.meta["executor"] == "compiled"
    _same(py, c)
    # and the signals are what the chain computes: the gain's output is -0.7
    # times the lag's, at every step (Gauss-Seidel: read in the step; Jacobi:
    # the step before)
    if method == "gauss-seidel":
        np.testing.assert_allclose(c["g.y"], -0.7 * c["lag.y"], rtol=1e-15, atol=0)
    else:
        np.testing.assert_allclose(c["g.y"][1:], -0.7 * c["lag.y"][:-1], rtol=1e-15, atol=0)


@pytest.mark.parametrize("v", [2, 3])
@pytest.mark.parametrize("status", [3, 2])
def test_an_fmu_error_stops_both_loops_alike(fmus, v, status):
    """A doStep failing at 0.5 s (error, or a discard that is not a
    terminate request) inside a chain: the same error, naming the block,
    the call and the time, and the same partial result."""
    out = {}
    for fuse in (False, True):
        d = Diagram("faulty")
        d.add(FmuBlock(fmus["faulty", v], "f", {"fail_time": 0.5, "fail_status": status}),
              FmuBlock(fmus["lag", v], "lag", {"T": 0.2}))
        d.connect("f.y", "lag.u")
        m = Master(d, 0.1, fuse=fuse)
        with pytest.raises(FmuError) as info:
            m.run(1.0)
        out[fuse] = info.value
    a, b = out[False], out[True]
    assert (a.block, a.call, a.status, a.time) == (b.block, b.call, b.status, b.time)
    assert a.block == "f" and a.time == pytest.approx(0.5)
    assert str(a) == str(b)
    _same(a.result, b.result)
    np.testing.assert_allclose(b.result.time, np.arange(6) * 0.1)


@pytest.mark.parametrize("v", [2, 3])
def test_a_non_finite_value_stops_both_loops_alike(fmus, v):
    """y = t times 1e308 overflows once t passes 1.797 s: the run stops at
    1.8 s on both loops, with the rows before it."""
    out = {}
    for fuse in (False, True):
        d = Diagram("overflow")
        d.add(FmuBlock(fmus["faulty", v], "f", {"fail_time": 100.0}),
              FmuBlock(fmus["gain", v], "g", {"k": 1e308}))
        d.connect("f.y", "g.u")
        with pytest.raises(NonFiniteSignalError) as info:
            Master(d, 0.1, fuse=fuse).run(3.0)
        out[fuse] = info.value
    a, b = out[False], out[True]
    assert str(a) == str(b) and a.port == b.port == "y" and a.block == "g"
    assert a.time == pytest.approx(1.8)
    _same(a.result, b.result)
    assert len(b.result) == 18 and np.isfinite(b.result["g.y"]).all()


@pytest.mark.parametrize("v", [2, 3])
def test_integer_and_boolean_ports_ride_in_the_loop_exactly(fmus, v):
    """The counter (an integer output, a boolean input and output): the same
    values, of the same types, as the Python loop."""
    d = Diagram("counter")
    d.add(FmuBlock(fmus["counter", v], "c"))
    py = Master(d, 0.1, fuse=False).run(2.0)
    c = Master(d, 0.1, fuse=True).run(2.0)
    assert c.meta["executor"] == "compiled"
    _same(py, c)
    assert all(c[s].dtype == py[s].dtype for s in c.signals)
    assert c["c.count"].dtype.kind == "i" and c["c.count"][-1] > c["c.count"][0]


def test_stop_when_runs_in_python_with_the_same_result(fmus):
    d = chain(fmus, 2)
    stop = Master(d, H, fuse=True).run(6.0, stop_when=lambda t, v: v["lag.y"] > 1.0)
    ref = Master(d, H, fuse=False).run(6.0, stop_when=lambda t, v: v["lag.y"] > 1.0)
    assert stop.meta["executor"] == "python" and stop.status == "stopped"
    _same(stop, ref)


@pytest.mark.compile
@pytest.mark.slow
def test_a_plant_fmu_with_a_compiled_controller_runs_in_c_bitwise(monkeypatch):
    """The exported quad-rotor FMU (vector ports) under the nine-module fuzzy
    controller and its reference (the fused group): the C loop calls the
    FMU and the group's generated functions, and equals both the master's
    Python loop with the group and the block-by-block run, bitwise; and it
    flies the step (every axis within 1 % of the target at 15 s)."""
    from toolbox.control import make_controller
    from toolbox.core import closed_loop
    from toolbox.core.library import Constant
    from toolbox.plants import make_plant, model_kind

    kind = model_kind("quadrotor")
    target = np.array([2.0, 3.0, 10.0])
    d = closed_loop("fmu_fuzzy", make_plant("fmu", kind.build(), substeps=10, step=0.01),
                    make_controller("fuzzy"), measure={s: s for s in kind.measured},
                    actuate={i: i for i in kind.inputs},
                    inputs={"ctrl.ref": Constant("ref", target, unit="m")})
    blocks = Master(d, 0.01, fuse=False).run(15.0)
    m = Master(d, 0.01, fuse=True)
    c = m.run(15.0)
    assert c.meta["executor"] == "compiled" and m._group_fusion() is not None
    with monkeypatch.context() as mp:
        mp.setattr(Master, "_compiled_loop", lambda self, *a, **k: None)
        group = Master(d, 0.01, fuse=True).run(15.0)
    assert group.meta["executor"] == "python, fused group"
    _same(group, c)
    _same(blocks, c)
    np.testing.assert_allclose(c["plant.pos"][-1], target, rtol=0.01)


@pytest.mark.slow
def test_a_batch_on_threads_equals_the_runs_one_by_one(fmus):
    """``run_batch``: eight parameter sets over two threads (an FMU instance
    each): every result equals the same run alone, bitwise, and the runs did
    not share a state (each lag's gain shows in its own output)."""
    from toolbox.core.master import run_batch

    settings = [{"lag.k": 0.5 + 0.25 * i, "msd.c": 0.2 + 0.1 * i} for i in range(8)]
    res = run_batch(lambda: chain(fmus, 3), settings, 3.0, H, threads=2)
    for s, r in zip(settings, res):
        d = chain(fmus, 3)
        for path, value in s.items():
            q, name = path.split(".")
            d.blocks[q].set_param(name, value)
        alone = Master(d, H, fuse=False).run(3.0)
        assert r.meta["executor"] == "compiled"
        _same(alone, r)
    # the lag's steady response scales with its gain: distinct runs
    assert len({float(r["lag.y"][-1]) for r in res}) == len(settings)


@pytest.mark.compile
def test_a_loop_file_with_an_fmu_plant_runs_compiled(fmus, tmp_path, monkeypatch):
    """An engineer's loop file: the lag FMU (10 ms) under a PI controller at
    50 ms and its constant reference. The reference joins the controller's
    group (a constant holds between samples), so the diagram runs in C:
    bitwise the Python loop with the group, within 1e-12 of the blocks run
    one by one, and the PI settles on the target (the lag's gain is 1)."""
    import shutil

    from toolbox.loops import load_loop, loop_diagram

    shutil.copy(fmus["lag", 2], tmp_path / "lag.fmu")
    (tmp_path / "loop.toml").write_text(
        '[plant]\nfmu = "lag.fmu"\ninputs = ["u"]\noutputs = ["y"]\nstep = 0.01\n'
        '[plant.parameters]\nT = 0.4\nk = 1.0\n'
        '[controllers.pi]\nkind = "pid"\nperiod = 0.05\nkp = 1.5\nki = 3.0\n'
        '[step]\nsize = 1.5\nduration = 10.0\n')
    loop = load_loop(tmp_path / "loop.toml")
    runs = {}
    for label, fuse, off in (("blocks", False, False), ("group", True, True),
                             ("compiled", True, False)):
        d, plant, targets, _ = loop_diagram(loop, "pi")
        with monkeypatch.context() as mp:
            if off:
                mp.setattr(Master, "_compiled_loop", lambda self, *a, **k: None)
            runs[label] = Master(d, 0.01, fuse=fuse).run(10.0)
        plant.close()
    assert runs["compiled"].meta["executor"] == "compiled"
    assert runs["group"].meta["executor"] == "python, fused group"
    _same(runs["group"], runs["compiled"])
    for s in runs["blocks"].signals:
        np.testing.assert_allclose(runs["compiled"][s], runs["blocks"][s], rtol=0, atol=1e-12)
    assert runs["compiled"]["plant.y"][-1] == pytest.approx(targets["y"], abs=1e-3)


# ------------------------------------------------------------ model exchange
@pytest.fixture(scope="module")
def motor_me(tmp_path_factory):
    """The DC motor (a CasADi model) exported with model exchange: no event
    indicators, no completedIntegratorStep, so the C loop integrates it."""
    from toolbox.fmi.export import export_fmu
    from toolbox.plants import MODELS

    out = tmp_path_factory.mktemp("me")
    model = MODELS["dc_motor"].build()
    return {v: export_fmu(model, out / f"motor{v}.fmu", v, model_exchange=True)
            for v in (2, 3)}


def me_chain(fmus, motor_me, v, solver, multirate=False):
    """A ramp (the faulty FMU's y = t, co-simulation) -> 2 V/s (a gain,
    feedthrough) -> the motor (model exchange, the master's solver) -> a
    gain; with ``multirate`` the motor at twice the step."""
    d = Diagram(f"me{v}")
    d.add(FmuBlock(fmus["faulty", v], "f", {"fail_time": 100.0}),
          FmuBlock(fmus["gain", v], "volts", {"k": 2.0}),
          FmuBlock(motor_me[v], "motor", interface="me", solver=solver, substeps=4,
                   sample_period=2 * H if multirate else None),
          FmuBlock(fmus["gain", v], "g", {"k": 3.0}))
    d.connect("f.y", "volts.u")
    d.connect("volts.y", "motor.V")
    d.connect("motor.w", "g.u")
    return d


@pytest.mark.slow
@pytest.mark.parametrize("v", [2, 3])
@pytest.mark.parametrize("solver", ["euler", "rk4"])
@pytest.mark.parametrize("method,multirate", [("gauss-seidel", False), ("jacobi", False),
                                              ("gauss-seidel", True)])
def test_a_model_exchange_fmu_runs_in_the_compiled_loop_bitwise(fmus, motor_me, v, solver,
                                                               method, multirate):
    d = me_chain(fmus, motor_me, v, solver, multirate)
    py = Master(d, H, method=method, fuse=False).run(3.0)
    c = Master(d, H, method=method, fuse=True).run(3.0)
    assert py.meta["executor"] == "python" and c.meta["executor"] == "compiled"
    _same(py, c)
    assert c["motor.w"][-1] > 0.1                 # the ramp spun the motor up


def test_the_compiled_model_exchange_loop_meets_the_exact_discrete_solution(fmus, motor_me):
    """The motor's transfer function K / ((J s + b)(L s + R) + K^2) (the
    tutorial's), discretised by python-control with the input held over each
    step (the master's zero-order hold of the ramp 2 t_k V): RK4 with 4
    substeps of 2.5 ms meets it to 1e-9 rad/s."""
    import control as ct

    R, L, K, J, b = 1.0, 0.5, 0.01, 0.01, 0.1        # models/dc_motor/tutorial.toml
    plant = ct.tf([K], np.polymul([J, b], [L, R]) + np.array([0, 0, K * K]))
    c = Master(me_chain(fmus, motor_me, 2, "rk4"), H, fuse=True).run(3.0)
    assert c.meta["executor"] == "compiled"
    np.testing.assert_allclose(c["volts.y"], 2.0 * c.time, rtol=0, atol=1e-12)  # the ramp
    ref = ct.forced_response(ct.c2d(ct.ss(plant), H, "zoh"), c.time, c["volts.y"])
    np.testing.assert_allclose(c["motor.w"], ref.outputs, rtol=0, atol=1e-9)


@pytest.mark.parametrize("v", [2, 3])
def test_a_non_finite_state_of_a_model_exchange_fmu_stops_both_loops_alike(fmus, motor_me, v):
    """With no inductance (L = 0) the current's derivative is 0/0 at once:
    both loops stop at the first row after the first step, on the motor's
    output, with the same message and the same one-row partial result."""
    out = {}
    for fuse in (False, True):
        d = me_chain(fmus, motor_me, v, "rk4")
        d.blocks["motor"].set_param("L", 0.0)
        with pytest.raises(NonFiniteSignalError) as info:
            Master(d, H, fuse=fuse).run(1.0)
        out[fuse] = info.value
    a, b = out[False], out[True]
    assert str(a) == str(b) and a.block == "motor" and a.time == pytest.approx(H)
    _same(a.result, b.result)
    assert len(b.result) == 1


@pytest.fixture(scope="module")
def standalone(example_fmu):
    return {(n, v): example_fmu(n, v) for n in ("bouncing_ball", "vanderpol", "stair")
            for v in (2, 3)}


@pytest.mark.slow
@pytest.mark.parametrize("v", [2, 3])
@pytest.mark.parametrize("solver", ["euler", "rk4"])
@pytest.mark.parametrize("name,h,stop", [("bouncing_ball", 0.01, 3.0), ("vanderpol", 0.01, 10.0),
                                         ("stair", 0.1, 10.0)])
def test_model_exchange_events_are_met_in_the_compiled_loop_bitwise(standalone, v, solver,
                                                                     name, h, stop):
    """The bouncing ball (state events at the impacts, a time event every
    0.137 s off the grid), Van der Pol (step events from
    completedIntegratorStep) and the stair (time events): the C loop stops
    at each event, the block handles it in Python and the C loop goes on;
    the result equals the Python loop bitwise, with the events there (the
    ball bounced, the stair climbed)."""
    d = Diagram(name)
    d.add(FmuBlock(standalone[name, v], "fmu", interface="me", solver=solver, substeps=3))
    py = Master(d, h, fuse=False).run(stop)
    c = Master(d, h, fuse=True).run(stop)
    assert c.meta["executor"] == "compiled"
    _same(py, c)
    if name == "bouncing_ball":
        w = c["fmu.v"]
        assert np.sum((w[:-1] < 0) & (w[1:] > 0)) >= 3
        assert c["fmu.ticks"][-1] == int(stop / 0.137)
    elif name == "stair":
        assert c["fmu.counter"][-1] > c["fmu.counter"][0]
    else:
        assert np.array_equal(c["fmu.positive"], c["fmu.x0"] > 0)


def test_cvode_stays_in_python(standalone):
    """CVode is variable-step: the diagram stays on the Python loop, with
    the result it has without fusion."""
    d = Diagram("vdp")
    d.add(FmuBlock(standalone["vanderpol", 2], "vdp", interface="me", solver="cvode"))
    a = Master(d, H, fuse=True).run(1.0)
    b = Master(d, H, fuse=False).run(1.0)
    assert a.meta["executor"] == "python"
    _same(a, b)


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("controller", ["fuzzy", "fuzzy_i", "pid", "lqr"])
@pytest.mark.parametrize("variant", ["nominal", "gust", "noise", "thrust-limit"])
def test_the_comparison_cases_on_the_plant_fmu_run_compiled_bitwise(controller, variant,
                                                                    monkeypatch):
    """The comparison study's cases with the exported quad-rotor FMU as the
    plant: the compiled loop (where the case has no Python block: the noise
    of the noisy variants is one) equals the master's Python loop with the
    same fused group, bitwise, and the vehicle climbs the step."""
    from toolbox.analysis.studies import Case, build_case

    case = Case(controller, "xyz", 1.0, variant, stop=3.0, plant="fmu")
    c = Master(build_case(case)[0], case.step, fuse=True).run(case.stop)
    with monkeypatch.context() as mp:
        mp.setattr(Master, "_compiled_loop", lambda self, *a, **k: None)
        py = Master(build_case(case)[0], case.step, fuse=True).run(case.stop)
    assert py.meta["executor"].startswith("python")
    assert (c.meta["executor"] == "compiled") == (variant in ("nominal", "thrust-limit"))
    _same(py, c)
    assert c["plant.pos"][-1, 2] > 0.5
