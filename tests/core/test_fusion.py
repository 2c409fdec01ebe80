"""Loop fusion: a diagram of CasADi blocks run as one compiled function gives
the block-by-block master's result to 1e-12 (the comparison study's cases,
multi-rate blocks, seeded noise, a divergence), is compiled once per
expression (the disk cache), and runs batches of parameter sets that
equal the single runs."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from toolbox.analysis.studies import CONTROLLERS, Case, build_case
from toolbox.core import Diagram, Master
from toolbox.core.fused_loop import FusedLoop
from toolbox.core.library import Constant, GaussianNoise, Source
from toolbox.errors import NonFiniteSignalError
from toolbox.plants import CasadiBlock, ModelBuilder, build_model


def _both(make, step, stop, **kw):
    """The same diagram run block by block and fused."""
    plain = Master(make(), step, fuse=False).run(stop, **kw)
    fused = Master(make(), step, fuse=True).run(stop, **kw)
    assert fused.meta.get("fused") and not plain.meta.get("fused")
    return plain, fused


def _assert_equal(a, b, tol=1e-12):
    assert a.signals.keys() == b.signals.keys()
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        assert a[k].shape == b[k].shape, k
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=tol, err_msg=k)


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("controller", list(CONTROLLERS))
@pytest.mark.parametrize("variant", ["nominal", "gust", "noise", "thrust-limit"])
def test_the_comparison_cases_fused_equal_the_master_to_1e_12(controller, variant):
    case = Case(controller, "xyz", 10.0, variant, stop=4.0)
    plain, fused = _both(lambda: build_case(case)[0], case.step, case.stop)
    _assert_equal(plain, fused)
    assert np.ptp(plain["plant.pos.z"]) > 0.5           # it moved


def _multirate():
    """A discrete counter at 3 steps, a continuous integrator of it, a
    discrete sampler at 2 steps of the integrator: every hold and order of
    the master's multi-rate rules."""
    mb = ModelBuilder("count", sample_period=0.03)
    z = mb.state("z", 1, start=1.0)
    u = mb.input("u", 1)
    mb.update(z, z + 1 + 0.5 * u)
    mb.output("y", 2 * z + u)
    count = mb.build()
    mb = ModelBuilder("integ")
    x = mb.state("x", 2, start=0.0)
    v = mb.input("v", 1)
    mb.derivative(x, ca.vertcat(v, -x[1] + v))
    mb.output("x", x)
    integ = mb.build()
    mb = ModelBuilder("hold", sample_period=0.02)
    s = mb.state("s", 1, start=0.0)
    w = mb.input("w", 2)
    mb.update(s, w[0] - w[1])
    mb.output("s", s)
    hold = mb.build()
    d = Diagram("rates")
    d.add(CasadiBlock(count, "count"), CasadiBlock(integ, "integ", substeps=3),
          CasadiBlock(hold, "hold"), Source("in", lambda t: 0.1 * t, symbolic=True),
          GaussianNoise("n", 0.1, seed=4, sample_period=0.03))
    d.connect("in.y", "n.u")
    d.connect("n.y", "count.u")
    d.connect("count.y", "integ.v")
    d.connect("integ.x", "hold.w")
    return d


@pytest.mark.compile
def test_multi_rate_holds_and_seeded_noise_match_the_master():
    plain, fused = _both(_multirate, 0.01, 1.2)
    _assert_equal(plain, fused, tol=1e-13)
    # the sampler holds its value between its samples, as the master does
    s = fused["hold.s"]
    assert np.all(s[1::2] == s[0:-1:2])


@pytest.mark.compile
def test_stop_when_ends_a_fused_run_where_the_master_ends_it():
    """``stop_when`` on the multi-rate diagram (super-step of 6 steps): the
    fused loop calls it at every step and stops at the same step as the
    master, 3 steps into a super-step, with the same rows, reason and
    block states (the state at that step, before its advance); a
    ``stop_when`` that stays False finishes as without it."""
    def when(t, v):      # first True at k = 51 (0.51 s), 3 steps into a super-step
        return t > 0.505 and v["integ.x"][0] > 0 and v["count.y"] > 0

    plain, fused = _both(_multirate, 0.01, 1.2, stop_when=when)
    assert plain.status == fused.status == "stopped" and plain.reason == fused.reason
    _assert_equal(plain, fused, tol=1e-13)
    assert len(fused) == 52 and (len(fused) - 1) % 6 == 3
    states = []
    for fuse in (False, True):
        d = _multirate()
        Master(d, 0.01, fuse=fuse).run(1.2, stop_when=when)
        states.append((d.blocks["count"].x.copy(), d.blocks["integ"].x.copy()))
    for a, b in zip(*states):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-13)
    plain, fused = _both(_multirate, 0.01, 1.2, stop_when=lambda t, v: False)
    assert fused.status == "finished" and len(fused) == 121
    _assert_equal(plain, fused, tol=1e-13)


def test_a_stop_when_of_whole_chunks_stops_where_the_master_stops():
    """A ``stop_when`` with ``columns`` (the fused loop's question of a
    chunk at once): asked only that by the fused loop, one step at a time
    by the master, and both end at the same step with the same rows."""
    class When:
        asked = {"one": 0, "columns": 0}

        def __call__(self, t, v):
            self.asked["one"] += 1
            return t > 0.505 and v["integ.x"][0] > 0 and v["count.y"] > 0

        def columns(self, t, v):
            self.asked["columns"] += 1
            hit = np.flatnonzero((t > 0.505) & (v["integ.x"][:, 0] > 0) & (v["count.y"] > 0))
            return int(hit[0]) if len(hit) else None

    plain = Master(_multirate(), 0.01, fuse=False).run(1.2, stop_when=When())
    assert When.asked["columns"] == 0 and When.asked["one"] == 52
    When.asked["one"] = 0
    fused = Master(_multirate(), 0.01, fuse=True).run(1.2, stop_when=When())
    assert fused.meta["executor"] == "fused loop" and When.asked["one"] == 0
    assert When.asked["columns"] >= 1
    assert plain.status == fused.status == "stopped" and plain.reason == fused.reason
    assert len(fused) == 52
    _assert_equal(plain, fused, tol=1e-13)


def test_the_noise_draws_are_the_blocks_own():
    n = GaussianNoise("n", [0.1, 0.2], shape=(2,), seed=7)
    n._start(0.0)
    seen = [n.n.copy()]
    for _ in range(4):
        n._advance(0.0, 0.01, {"u": np.zeros(2)})
        seen.append(n.n.copy())
    np.testing.assert_array_equal(n.draws(5), np.array(seen))


@pytest.mark.compile
def test_a_divergence_stops_where_the_master_stops():
    """A plant with no thrust falls, then an unstable mode blows up: the
    fused run raises the master's error at the same sample, with the same
    partial result."""
    def make():
        mb = ModelBuilder("blow")
        x = mb.state("x", 1, start=1.0)
        mb.derivative(x, 400 * x ** 2)
        mb.output("x", x)
        d = Diagram("blow")
        d.add(CasadiBlock(mb.build(), "b"))
        return d

    errors = []
    for fuse in (False, True):
        with pytest.raises(NonFiniteSignalError) as e:
            Master(make(), 1e-3, fuse=fuse).run(1.0)
        errors.append(e.value)
    a, b = errors
    assert (a.block, a.port, a.time) == (b.block, b.port, b.time) == ("b", "x", a.time)
    assert b.result.meta.get("fused")
    _assert_equal(a.result, b.result, tol=1e-9 * np.abs(a.result["b.x"]).max())


@pytest.mark.compile
@pytest.mark.slow
def test_a_loop_is_compiled_when_it_runs_again_and_then_once_per_machine(tmp_path,
                                                                          monkeypatch):
    """By default a loop run once runs block by block (the compiler would
    cost more than it saves); run again (in this process or another: a
    marker in the cache remembers), it is compiled, and every later run in
    any process loads it from the disk cache. fuse=True compiles at once."""
    import toolbox.core.compile_cache as cache

    monkeypatch.setenv("TOOLBOX_CACHE", str(tmp_path))
    monkeypatch.setattr(cache, "_SEEN", set())          # a fresh process
    case = Case("pid", "z", 1.0, stop=1.0)
    first = Master(build_case(case)[0], case.step).run(case.stop)
    assert not first.meta.get("fused") and not list(tmp_path.glob("fused_*.so"))
    monkeypatch.setattr(cache, "_SEEN", set())          # the next command: a new process
    second = Master(build_case(case)[0], case.step).run(case.stop)
    assert second.meta.get("fused")
    libs = sorted(tmp_path.glob("fused_*.so"))
    assert len(libs) == 1
    _assert_equal(first, second)
    stamp = libs[0].stat().st_mtime_ns
    monkeypatch.setattr(cache, "_SEEN", set())          # another process: loads it
    for size in (0.5, 2.0):                 # another reference: same expression, a parameter
        res = Master(build_case(Case("pid", "z", size, stop=1.0))[0], case.step).run(1.0)
        assert res.meta["fused"]
    assert sorted(tmp_path.glob("fused_*.so")) == libs and libs[0].stat().st_mtime_ns == stamp
    Master(build_case(Case("lqr", "z", 1.0, stop=1.0))[0], case.step, fuse=True).run(1.0)
    assert len(list(tmp_path.glob("fused_*.so"))) == 2      # another controller: another one


def _key(d, step):
    import toolbox.core.fused_loop as fused_loop
    import toolbox.core.fusion as fusion
    from toolbox.core import schedule

    system, ratios = schedule.runnable(d, step)
    lay = fusion._layout(system, ratios)
    return fusion.content_key(system, lay, step, schedule.superstep(ratios), False,
                              (fused_loop.__file__,))


@pytest.mark.compile
@pytest.mark.slow
def test_a_loop_built_before_is_loaded_by_its_content_without_building_its_graph(
        tmp_path, monkeypatch):
    """A new fused loop of the same diagram (as the next command makes it)
    loads the library its content names without building the graph again,
    and runs bit for bit as the first; a library gone from the cache is
    built again."""
    import toolbox.core.fused_loop as fused_loop

    monkeypatch.setenv("TOOLBOX_CACHE", str(tmp_path))
    first = Master(_multirate(), 0.01, fuse=True).run(1.2)
    notes = list(tmp_path.glob("content_*.json"))
    assert len(notes) == 1
    real = fused_loop._superstep
    monkeypatch.setattr(fused_loop, "_superstep", lambda *a, **k: pytest.fail("built again"))
    second = Master(_multirate(), 0.01, fuse=True).run(1.2)
    assert second.meta["fused"]
    _assert_equal(first, second, tol=0.0)
    for lib in tmp_path.glob("fused_*.so"):
        lib.unlink()
    monkeypatch.setattr(fused_loop, "_superstep", real)
    third = Master(_multirate(), 0.01, fuse=True).run(1.2)
    _assert_equal(first, third, tol=0.0)
    assert len(list(tmp_path.glob("fused_*.so"))) == 1


def test_the_content_key_changes_with_what_the_graph_computes():
    """Another integrator, expression, wiring, input default or step: another
    key; the same diagram built again: the same key."""
    base = _key(_multirate(), 0.01)
    assert _key(_multirate(), 0.01) == base
    d = _multirate()
    d.blocks["integ"].substeps = 4
    assert _key(d, 0.01) != base
    d = _multirate()
    d.blocks["in"].f = lambda t: 0.2 * t
    assert _key(d, 0.01) != base
    assert _key(_multirate(), 0.005) != base
    d = _multirate()                 # the sampler reads the integrator's state the other way
    mb = ModelBuilder("hold", sample_period=0.02)
    s_ = mb.state("s", 1, start=0.0)
    w = mb.input("w", 2)
    mb.update(s_, w[1] - w[0])
    mb.output("s", s_)
    d.blocks["hold"] = CasadiBlock(mb.build(), "hold")
    assert _key(d, 0.01) != base
    def lag(default):                # an input no wire feeds: its default is in the graph
        mb = ModelBuilder("lag")
        x = mb.state("x", 1, start=0.0)
        u = mb.input("u", 1, default=default)
        mb.derivative(x, u - x)
        mb.output("y", x)
        d = Diagram("lag")
        d.add(CasadiBlock(mb.build(), "lag"), Constant("c", 1.0))
        return d

    one = _key(lag(0.5), 0.01)
    assert _key(lag(0.7), 0.01) != one
    d = lag(0.5)
    d.connect("c.y", "lag.u")
    assert _key(d, 0.01) != one


def test_parameters_set_between_runs_count():
    d, *_ = build_case(Case("pid", "z", 1.0, stop=2.0))
    m = Master(d, 1e-3, fuse=True)
    first = m.run(2.0)
    d.blocks["plant"].set_param("m", 0.9)
    heavy = m.run(2.0)
    ref = Master(d, 1e-3, fuse=False).run(2.0)
    _assert_equal(ref, heavy)
    assert heavy["plant.pos.z"][-1] < first["plant.pos.z"][-1]


@pytest.mark.slow
def test_a_batch_equals_its_single_runs():
    """Masses, wind forces and noise seeds varied across a batch: each
    flight equals its own fused run (which equals the master's)."""
    case = Case("lqr", "xyz", 10.0, "noise", stop=3.0)

    def make(mass=None, seed_shift=0):
        d, *_ = build_case(case)
        if mass is not None:
            d.blocks["plant"].set_param("m", mass)
        for _q, blk in d.blocks.items():
            if isinstance(blk, GaussianNoise):
                blk.seed += seed_shift
        return d

    d = make()
    loop = FusedLoop.of(d, case.step)
    masses, shifts = [0.55, 0.65, 0.8], [0, 5, 9]
    seeds = [{q: b.seed + s for q, b in d.blocks.items() if isinstance(b, GaussianNoise)}
             for s in shifts]
    n = round(case.stop / case.step)
    t, out = loop.batch(n, params=[{"plant.m": m} for m in masses], seeds=seeds, threads=2)
    assert out["plant.pos"].shape == (3, n + 1, 3) and len(t) == n + 1
    for b, (m, s) in enumerate(zip(masses, shifts)):
        single = Master(make(m, s), case.step, fuse=False).run(case.stop)
        np.testing.assert_allclose(out["plant.pos"][b], single["plant.pos"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(out["ctrl.F"][b], single["ctrl.F"], rtol=0, atol=1e-12)
    assert not np.allclose(out["plant.pos"][0], out["plant.pos"][2])


@pytest.mark.compile
def test_diagrams_that_cannot_fuse_run_block_by_block():
    d = Diagram("py")
    d.add(Source("s", lambda t: t), Constant("c", 1.0))        # a plain Python function
    assert not Master(d, 0.1).run(1.0).meta.get("fused")
    d2 = Diagram("const")
    d2.add(CasadiBlock(build_model(), "plant"), Constant("F", np.full(4, 1.6), unit="N"))
    d2.connect("F.y", "plant.F")
    assert Master(d2, 0.01, fuse=True).run(0.1).meta.get("fused")
    assert not Master(d2, 0.01, fuse=False).run(0.1).meta.get("fused")


@pytest.mark.compile
@pytest.mark.slow
def test_a_mission_fuses_its_controller_and_plant_and_flies_the_same(monkeypatch):
    """The waypoint sequencer and the traffic stay Python blocks; the
    controller and the plant run as a fused group (segments and one
    advance): the same flight to 1e-12."""
    from toolbox.navigation.mission import build_mission, mission_settings
    from toolbox.navigation.scenario import load_scenario

    sc = load_scenario("fig4_18")
    cfg = mission_settings(sc)
    runs = {}
    for fuse in (False, True):
        d, _, T = build_mission(sc, cfg, jit=False)
        m = Master(d, T, fuse=fuse)
        runs[fuse] = m.run(40.0)
        if fuse:
            assert m._group and set(m._group.members) == {"ctrl", "plant"}
            assert len(m._group.segments) == 2        # plant outputs; controller, plant inputs
    _assert_equal(runs[False], runs[True])
    assert runs[True]["seq.holding"].any()            # it waited for the crossing traffic
    # a stop between the sequencer's samples (inside a run of inner steps): the
    # same end, the same last sample, the same final state of the plant
    ends = {}
    for fuse in (False, True):
        d, _, T = build_mission(sc, cfg, jit=False)
        res = Master(d, T, fuse=fuse).run(40.0, stop_when=lambda t, v: t >= 23.37 - 1e-9)
        ends[fuse] = (res, d.blocks["plant"].x.copy())
    _assert_equal(ends[False][0], ends[True][0])
    assert ends[True][0].time[-1] == pytest.approx(23.37)
    np.testing.assert_allclose(ends[True][1], ends[False][1], rtol=0, atol=1e-12)


def test_a_super_steps_instructions_grow_by_the_same_count_per_rk4_substep():
    """The arithmetic of a fused step (the benchmarks' floor): the DC motor
    under a constant voltage costs the same number of instructions more for
    every RK4 sub-step added."""
    from toolbox.plants.dc_motor import dc_motor

    def count(n):
        d = Diagram("m")
        d.add(Constant("V", 1.0, unit="V"), CasadiBlock(dc_motor(), "plant", substeps=n))
        d.connect("V.y", "plant.V")
        return FusedLoop.of(d, 0.001).instructions()

    n5, n10, n15 = count(5), count(10), count(15)
    assert n10 - n5 == n15 - n10 > 0
