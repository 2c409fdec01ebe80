"""Wiring checks, ordering along feedthrough, loop detection, nesting."""
import numpy as np
import pytest

from toolbox.core import Block, Diagram, Master, Port, run_block
from toolbox.core.library import Constant, FirstOrderLag, Gain, Integrator, Source, Sum
from toolbox.errors import (
    AlgebraicLoopError,
    ConfigurationError,
    ParameterError,
    PortError,
    UnitError,
    WiringError,
)


def test_blocks_are_ordered_along_feedthrough_not_insertion():
    d = Diagram()
    d.add(Gain("g2"), Gain("g1"), Source("s", lambda t: 1.0))
    d.connect("g1.y", "g2.u")
    d.connect("s.y", "g1.u")
    assert list(d.build().blocks) == ["s", "g1", "g2"]


def test_algebraic_loop_names_blocks_and_ports():
    d = Diagram()
    d.add(Gain("a"), Gain("b"), Source("s", lambda t: 0.0), Sum("sum"))
    d.connect("s.y", "sum.u0")
    d.connect("sum.y", "a.u")
    d.connect("a.y", "b.u")
    d.connect("b.y", "sum.u1")
    with pytest.raises(AlgebraicLoopError) as info:
        d.build()
    msg = str(info.value)
    for name in ("a", "b", "sum"):
        assert f"'{name}" in msg or f" {name}" in msg
    assert set(info.value.cycle) >= {"a.y", "b.u", "b.y", "sum.u1", "sum.y", "a.u"}


def test_a_loop_through_a_block_without_feedthrough_is_fine():
    d = Diagram()
    d.add(Integrator("i"), Gain("k", -2.0))
    d.connect("i.y", "k.u")
    d.connect("k.y", "i.u")
    d.build()


def test_input_fed_twice_and_input_fed_by_nothing():
    d = Diagram()
    d.add(Constant("a", 1.0), Constant("b", 2.0), Gain("g"))
    d.connect("a.y", "g.u")
    with pytest.raises(WiringError, match="'g.u' is fed twice: by 'a.y' and by 'b.y'"):
        d.connect("b.y", "g.u")
    d2 = Diagram()
    d2.add(Gain("g"))
    with pytest.raises(WiringError, match="'g.u' is not connected and has no default"):
        d2.build()


class WithDefault(Block):
    inputs = (Port("u", (), "m", default=3.0),)
    outputs = (Port("y", (), "m"),)

    def _output(self, t, u):
        return {"y": u["u"]}


def test_input_with_a_declared_default_may_stay_unconnected():
    d = Diagram()
    d.add(WithDefault("w"))
    assert Master(d, 0.1).run(0.2)["w.y"].tolist() == [3.0, 3.0, 3.0]


def test_unknown_block_and_port_names_are_listed():
    d = Diagram()
    d.add(Constant("a", 1.0), Gain("g"))
    with pytest.raises(WiringError, match="no block 'x'.*blocks: a, g"):
        d.connect("x.y", "g.u")
    with pytest.raises(PortError, match="'g' has no input 'v'; its inputs are: u"):
        d.connect("a.y", "g.v")
    with pytest.raises(WiringError, match="not a port path"):
        d.connect("a", "g.u")
    with pytest.raises(WiringError, match="already has a block named 'a'"):
        d.add(Constant("a", 2.0))


def test_unit_mismatch_names_both_ports_and_both_units():
    d = Diagram()
    d.add(Constant("c", 1.0, unit="deg"), Gain("g", in_unit="rad"))
    d.connect("c.y", "g.u")
    with pytest.raises(UnitError, match=r"'c.y' is in \[deg\] but 'g.u' expects \[rad\]"):
        d.build()


@pytest.mark.parametrize("a,b,ok", [("m/s", "m.s-1", True), ("N", "kg.m/s2", True),
                                    ("m/s^2", "m.s-2", True), ("rad", "m", False),
                                    ("deg", "rad", False), ("", "N", True),
                                    ("km", "m", False), ("N.m", "J", True)])
def test_unit_compatibility(a, b, ok):
    d = Diagram()
    d.add(Constant("c", 1.0, unit=a), Gain("g", in_unit=b))
    d.connect("c.y", "g.u")
    if ok:
        d.build()
    else:
        with pytest.raises(UnitError):
            d.build()


def test_shape_mismatch_is_a_wiring_error():
    d = Diagram()
    d.add(Constant("c", np.zeros(3)), Gain("g", shape=(2,)))
    d.connect("c.y", "g.u")
    with pytest.raises(WiringError, match=r"'c.y' has shape \(3,\) but 'g.u' expects \(2,\)"):
        d.build()


def test_unknown_parameter_is_an_error_listing_the_known_ones():
    with pytest.raises(ParameterError, match="'lag' has no parameter 'tau'.*T \\[s\\], k"):
        FirstOrderLag("lag").set_param("tau", 1.0)


def _inner():
    inner = Diagram("inner")
    inner.add(Gain("k", 2.0), FirstOrderLag("lag", T=0.2))
    inner.connect("k.y", "lag.u")
    inner.expose_input("u", "k.u")
    inner.expose_output("y", "lag.y")
    return inner


def test_nested_diagram_equals_its_flat_equivalent():
    outer = Diagram("outer")
    outer.add(Source("s", lambda t: np.sin(3 * t)), _inner(), Gain("out", 1.0))
    outer.connect("s.y", "inner.u")
    outer.connect("inner.y", "out.u")
    nested = Master(outer, 0.01).run(1.0)

    flat = Diagram()
    flat.add(Source("s", lambda t: np.sin(3 * t)), Gain("k", 2.0), FirstOrderLag("lag", T=0.2),
             Gain("out", 1.0))
    flat.connect("s.y", "k.u")
    flat.connect("k.y", "lag.u")
    flat.connect("lag.y", "out.u")
    ref = Master(flat, 0.01).run(1.0)
    np.testing.assert_array_equal(nested["inner.lag.y"], ref["lag.y"])
    np.testing.assert_array_equal(nested["out.y"], ref["out.y"])


def test_nested_diagram_feedthrough_comes_from_its_blocks():
    inner = _inner()
    assert inner.feedthrough == {"y": set()}      # the lag has no feedthrough
    outer = Diagram()
    outer.add(inner, Gain("fb", -1.0))
    outer.connect("inner.y", "fb.u")
    outer.connect("fb.y", "inner.u")              # a loop, but not algebraic
    outer.build()


def test_a_diagram_runs_as_a_block_in_the_harness():
    u = np.sin(np.arange(100) * 0.01 * 3)
    res = run_block(_inner(), {"u": u}, dt=0.01)
    ref = run_block(FirstOrderLag("lag", T=0.2), {"u": 2 * u}, dt=0.01)
    np.testing.assert_allclose(res["y"], ref["y"], atol=1e-15)


def test_block_checks_its_inputs_in_the_public_api():
    g = Gain("g", shape=(2,))
    g.start()
    with pytest.raises(PortError, match="'g': input 'u': expected shape"):
        g.output(0.0, {"u": [1.0, 2.0, 3.0]})
    with pytest.raises(PortError, match="no input 'v'"):
        g.output(0.0, {"v": [1.0, 2.0]})
    with pytest.raises(ConfigurationError, match="dt"):
        g.advance(0.0, 0.0, {"u": [1.0, 2.0]})


class PartialPlant(Block):
    """x' = u; outputs x (no feedthrough) and echo = u (feedthrough)."""
    inputs = (Port("u"),)
    outputs = (Port("x"), Port("echo"))
    feedthrough = {"x": (), "echo": ("u",)}

    def _start(self, t0):
        self.x = 1.0

    def _output(self, t, u):
        return {"x": self.x, "echo": u["u"]}

    def _advance(self, t, dt, u):
        self.x += dt * u["u"]


def test_partial_feedthrough_in_a_loop_is_not_an_algebraic_loop():
    # plant.x -> ctrl (feedthrough) -> plant.u; plant.echo follows plant.u
    d = Diagram()
    d.add(PartialPlant("plant"), Gain("ctrl", -2.0))
    d.connect("plant.x", "ctrl.u")
    d.connect("ctrl.y", "plant.u")
    res = Master(d, 0.1).run(1.0)
    k = np.arange(len(res))
    np.testing.assert_allclose(res["plant.x"], (1 - 0.2) ** k, rtol=1e-12)
    # the echo is this step's control, not last step's
    np.testing.assert_allclose(res["plant.echo"], -2.0 * res["plant.x"], rtol=1e-12)
    assert d.build().events == [("plant", "free"), ("ctrl", "all"), ("plant", "all")]
