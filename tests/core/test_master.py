"""The master against analytic results: continuous and discrete loops, the
one-step lag of Jacobi coupling, multi-rate sampling, stop conditions and
errors."""
import math

import numpy as np
import pytest

from toolbox.core import Block, Diagram, Master, Port
from toolbox.core.library import Constant, FirstOrderLag, Gain, Integrator, Source, Sum, UnitDelay
from toolbox.errors import BlockError, ConfigurationError, NonFiniteSignalError, PortError


def test_first_order_lag_matches_exponential_solution():
    d = Diagram()
    d.add(Constant("u", 2.0), FirstOrderLag("lag", T=0.3, k=1.5))
    d.connect("u.y", "lag.u")
    res = Master(d, 0.01).run(2.0)
    expected = 3.0 * (1.0 - np.exp(-res.time / 0.3))
    assert res.time[-1] == pytest.approx(2.0)
    assert len(res) == 201
    np.testing.assert_allclose(res["lag.y"], expected, atol=1e-12)


def test_discrete_integrator_loop_has_the_closed_form_of_its_recurrence():
    # y_{k+1} = y_k + h (1 - y_k)  =>  y_k = 1 - (1 - h)^k
    h = 0.05
    d = Diagram()
    d.add(Constant("ref", 1.0), Sum("err", "+-"), Integrator("int"))
    d.connect("ref.y", "err.u0")
    d.connect("int.y", "err.u1")
    d.connect("err.y", "int.u")
    res = Master(d, h).run(3.0)
    k = np.arange(len(res))
    np.testing.assert_allclose(res["int.y"], 1.0 - (1.0 - h) ** k, rtol=0, atol=1e-13)


def _chain():
    d = Diagram()
    d.add(Source("s", lambda t: t), Gain("g1", 1.0), Gain("g2", 1.0))
    d.connect("s.y", "g1.u")
    d.connect("g1.y", "g2.u")
    return d


def test_gauss_seidel_propagates_feedthrough_within_the_step():
    res = Master(_chain(), 0.1).run(1.0)
    np.testing.assert_allclose(res["g2.y"], res.time, atol=1e-15)


def test_jacobi_lags_every_connection_by_exactly_one_step():
    res = Master(_chain(), 0.1, method="jacobi").run(1.0)
    t = res.time
    k = np.arange(len(t))
    # g1 sees s one step late, g2 sees g1 one step late; t_0 comes from the
    # Gauss-Seidel initial pass
    np.testing.assert_allclose(res["g1.y"], t[np.maximum(k - 1, 0)], atol=1e-15)
    np.testing.assert_allclose(res["g2.y"], t[np.maximum(k - 2, 0)], atol=1e-15)


def test_multirate_block_samples_and_holds():
    d = Diagram()
    d.add(Source("fast", lambda t: math.sin(t)),
          Source("slow", lambda t: math.sin(t), sample_period=0.05))
    res = Master(d, 0.01).run(1.0)
    k = np.arange(len(res))
    held = np.sin(0.01 * (5 * (k // 5)))
    np.testing.assert_allclose(res["slow.y"], held, atol=1e-15)
    np.testing.assert_allclose(res["fast.y"], np.sin(res.time), atol=1e-15)


class Counter(Block):
    """Counts its own advances; checks the dt it is given."""
    outputs = (Port("n", (), ""), Port("dt", (), "s"))

    def _start(self, t0):
        self.n, self.last_dt = 0, 0.0

    def _output(self, t, u):
        return {"n": float(self.n), "dt": self.last_dt}

    def _advance(self, t, dt, u):
        self.n += 1
        self.last_dt = dt


def test_sampled_block_is_advanced_by_its_own_period():
    d = Diagram()
    d.add(Counter("c", sample_period=0.004))
    res = Master(d, 0.001).run(0.02)
    assert res["c.n"][-1] == 5.0
    assert res["c.dt"][-1] == pytest.approx(0.004)


def test_sample_period_that_is_not_a_multiple_of_the_step_is_refused():
    d = Diagram()
    d.add(Source("s", lambda t: t, sample_period=0.015))
    with pytest.raises(ConfigurationError, match="'s'.*0.015.*whole multiple"):
        Master(d, 0.01)


def test_stop_time_must_be_a_whole_number_of_steps():
    d = Diagram()
    d.add(Constant("c", 1.0))
    with pytest.raises(ConfigurationError, match="whole number of steps"):
        Master(d, 0.1).run(1.05)
    assert len(Master(d, 0.1).run(1.0 + 1e-13)) == 11   # rounding noise is accepted


def test_stop_when_ends_the_run_with_status_stopped():
    d = Diagram()
    d.add(Source("s", lambda t: t))
    res = Master(d, 0.1).run(10.0, stop_when=lambda t, v: v["s.y"] >= 0.5 - 1e-12)
    assert res.status == "stopped"
    assert res.time[-1] == pytest.approx(0.5)
    assert "0.5" in res.reason


def test_nan_output_stops_the_run_naming_block_port_and_time():
    d = Diagram()
    d.add(Source("bad", lambda t: float("nan") if t >= 0.5 - 1e-12 else t), Gain("g", 2.0))
    d.connect("bad.y", "g.u")
    with pytest.raises(NonFiniteSignalError) as info:
        Master(d, 0.01).run(2.0)
    err = info.value
    assert err.block == "bad" and err.port == "y"
    assert err.time == pytest.approx(0.5)
    assert "'bad'" in str(err) and "'y'" in str(err) and "t = 0.5 s" in str(err)
    # the result holds every good step and nothing after
    assert err.result.status == "error"
    assert err.result.time[-1] == pytest.approx(0.49)
    assert np.all(np.isfinite(err.result["g.y"]))


def test_a_block_that_raises_stops_the_run_and_keeps_the_partial_result():
    def f(t):
        if t > 0.3 - 1e-12:
            raise RuntimeError("sensor unplugged")
        return t

    d = Diagram()
    d.add(Source("sensor", f))
    with pytest.raises(BlockError, match=r"'sensor'.*t = 0.3 s.*sensor unplugged") as info:
        Master(d, 0.1).run(1.0)
    assert info.value.block == "sensor"
    np.testing.assert_allclose(info.value.result.time, [0.0, 0.1, 0.2])


class Forgetful(Block):
    outputs = (Port("a"), Port("b"))

    def _output(self, t, u):
        return {"a": 1.0}


def test_a_block_that_forgets_an_output_is_named():
    d = Diagram()
    d.add(Forgetful("f"))
    with pytest.raises(PortError, match="'f' did not produce output 'b'"):
        Master(d, 0.1).run(1.0)


class Stateful(Block):
    outputs = (Port("y"),)
    stops = 0

    def _start(self, t0):
        self.x = 0.0

    def _output(self, t, u):
        if t > 0.25:
            raise ValueError("boom")
        return {"y": self.x}

    def _stop(self):
        type(self).stops += 1


def test_blocks_are_stopped_after_an_error():
    d = Diagram()
    d.add(Stateful("s"))
    with pytest.raises(BlockError):
        Master(d, 0.1).run(1.0)
    assert Stateful.stops == 1


def test_rerun_gives_the_same_result():
    d = Diagram()
    d.add(Constant("u", 1.0), FirstOrderLag("lag", T=0.5))
    d.connect("u.y", "lag.u")
    m = Master(d, 0.01)
    a, b = m.run(1.0), m.run(1.0)
    np.testing.assert_array_equal(a["lag.y"], b["lag.y"])


def test_unit_delay_breaks_a_loop_and_delays_by_one_step():
    d = Diagram()
    d.add(Source("s", lambda t: t), Sum("sum", "++"), UnitDelay("z"))
    d.connect("s.y", "sum.u0")
    d.connect("z.y", "sum.u1")
    d.connect("sum.y", "z.u")
    res = Master(d, 1.0).run(5.0)
    # y_k = t_k + y_{k-1}: cumulative sum of 0, 1, 2, ...
    np.testing.assert_allclose(res["sum.y"], np.cumsum(res.time))


@pytest.mark.compile
def test_record_selects_signals_and_unknown_names_are_refused():
    d = Diagram()
    d.add(Constant("a", 1.0), Constant("b", np.ones(3)))
    res = Master(d, 0.5).run(1.0, record=["b.y"])
    assert list(res.signals) == ["b.y"] and res["b.y"].shape == (3, 3)
    with pytest.raises(PortError, match="cannot record 'c.y'"):
        Master(d, 0.5).run(1.0, record=["c.y"])


def test_nan_on_an_unrecorded_output_is_still_caught():
    d = Diagram()
    d.add(Source("bad", lambda t: float("nan") if t >= 2.0 - 1e-12 else t), Gain("g", 2.0),
          Constant("c", 1.0))
    d.connect("bad.y", "g.u")
    with pytest.raises(NonFiniteSignalError, match="'bad'.*not recorded") as info:
        Master(d, 0.01).run(20.0, record=["c.y"])
    assert info.value.time >= 2.0 and info.value.time <= 2.0 + 512 * 0.01
