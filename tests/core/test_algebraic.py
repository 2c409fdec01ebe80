"""Algebraic loops solved at every communication point (issue 38).

Expectations from outside the solver: the loop's analytic solution (a
linear loop y = r - k g(y) has y = r / (1 + k)), the contraction rule of
fixed-point iteration (it diverges where the loop gain exceeds one, and
Newton still converges), FMPy-independent analytic values through an FMU
with direct feedthrough."""
import math

import numpy as np
import pytest

from toolbox.core import Block, Diagram, Master, Port
from toolbox.core.library import Gain, Source, Sum
from toolbox.errors import AlgebraicLoopError, ConfigurationError
from toolbox.fmi import FmuBlock


def _loop(k, r=lambda t: math.sin(t) + 2.0):
    """y = r - k y through a Sum and a Gain, both direct feedthrough."""
    d = Diagram("loop")
    d.add(Source("r", r), Sum("s", "+-"), Gain("g", k))
    d.connect("r.y", "s.u0")
    d.connect("g.y", "s.u1")
    d.connect("s.y", "g.u")
    return d


@pytest.mark.parametrize("method", ["newton", "fixed-point"])
def test_a_loop_of_two_feedthrough_blocks_converges_to_its_solution_at_every_step(method):
    res = Master(_loop(0.5), 0.01, algebraic=method).run(2.0)
    want = (np.sin(res.time) + 2.0) / 1.5
    np.testing.assert_allclose(res["s.y"], want, rtol=1e-9)
    np.testing.assert_allclose(res["g.y"], 0.5 * want, rtol=1e-9)
    it = res.meta["algebraic_iterations"]["loop(s, g)"]
    assert it["most_in_a_step"] <= (3 if method == "newton" else 40)


def test_without_algebraic_the_loop_is_refused_and_the_message_says_how_to_solve_it():
    with pytest.raises(AlgebraicLoopError, match=r'algebraic loop through blocks s, g: .*'
                       r'Master\(\.\.\., algebraic="newton"\)'):
        Master(_loop(0.5), 0.01)


def test_a_loop_that_cannot_converge_fails_naming_its_blocks_and_residual():
    """Loop gain 2: fixed-point iteration diverges (|k| > 1), Newton does not."""
    with pytest.raises(AlgebraicLoopError) as e:
        Master(_loop(2.0), 0.01, algebraic={"method": "fixed-point",
                                            "max_iterations": 30}).run(1.0)
    text = str(e.value)
    assert "algebraic loop through blocks s, g at t = 0" in text
    assert "did not converge in 30 iterations (fixed-point, relaxation 1)" in text
    assert "largest residual" in text
    assert "'g.y'" in text or "'s.y'" in text
    assert e.value.result is not None          # the run up to there
    res = Master(_loop(2.0), 0.01, algebraic="newton").run(1.0)
    np.testing.assert_allclose(res["s.y"], (np.sin(res.time) + 2.0) / 3.0, rtol=1e-9)


def test_relaxation_makes_fixed_point_converge_where_it_diverges():
    """x = r - 2 x: the relaxed map x + w (r - 3 x) contracts for w < 2/3."""
    res = Master(_loop(2.0), 0.01, algebraic={"method": "fixed-point", "relaxation": 0.4,
                                              "max_iterations": 200}).run(0.5)
    np.testing.assert_allclose(res["s.y"], (np.sin(res.time) + 2.0) / 3.0, rtol=1e-8)


class Cube(Block):
    """y = u^3 / 10 + 1: a nonlinear feedthrough."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def _output(self, t, u):
        return {"y": u["u"] ** 3 / 10 + 1.0}


def test_a_nonlinear_loop_converges_by_newton_to_the_root():
    """y = u^3 / 10 + 1 with u = -y: y^3 / 10 + y - 1 = 0."""
    d = Diagram("cube")
    d.add(Cube("c"), Gain("n", -1.0))
    d.connect("c.y", "n.u")
    d.connect("n.y", "c.u")
    res = Master(d, 0.1, algebraic="newton").run(0.3)
    root = [r.real for r in np.roots([0.1, 0, 1, -1]) if abs(r.imag) < 1e-12][0]
    np.testing.assert_allclose(res["c.y"], root, rtol=1e-10)


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_an_fmu_with_feedthrough_iterates_inside_the_loop(tmp_path, version):
    """Our gain FMU (y = k u, declared) in y = r - k y: set and get at one
    time as often as the iteration needs."""
    from toolbox.fmi.examples import build_example

    blk = FmuBlock(build_example("gain", tmp_path, version), "g", params={"k": 0.25})
    try:
        d = Diagram("fmu_loop")
        d.add(Source("r", lambda t: 1.0 + t), Sum("s", "+-"), blk)
        d.connect("r.y", "s.u0")
        d.connect("g.y", "s.u1")
        d.connect("s.y", "g.u")
        res = Master(d, 0.1, algebraic="newton").run(1.0)
    finally:
        blk.close()
    np.testing.assert_allclose(res["s.y"], (1.0 + res.time) / 1.25, rtol=1e-9)


def test_the_settings_are_checked():
    with pytest.raises(ConfigurationError, match="not one of 'newton', 'fixed-point'"):
        Master(_loop(0.5), 0.01, algebraic="kinsol")
    with pytest.raises(ConfigurationError, match="relaxation 1.5: give a number in"):
        Master(_loop(0.5), 0.01, algebraic={"method": "fixed-point", "relaxation": 1.5})
    with pytest.raises(ConfigurationError, match="gauss-seidel' only"):
        Master(_loop(0.5), 0.01, method="jacobi", algebraic="newton")
    with pytest.raises(ConfigurationError, match="setting 'tol' is unknown"):
        Master(_loop(0.5), 0.01, algebraic={"tol": 1e-3})


def test_a_loop_across_sample_periods_is_refused():
    d = _loop(0.5)
    d.blocks["g"].sample_period = 0.02
    with pytest.raises(ConfigurationError, match="mixes sample periods"):
        Master(d, 0.01, algebraic="newton").run(0.1)


def _fmu_loop(tmp_path, blocks, wires, r_to, algebraic, stop):
    """The diagram of FMU ``blocks`` (name -> (example, params)) with
    ``wires`` and r = 1.2 into ``r_to``, run by the Python loop and by the
    compiled executor: the two results, or the two errors' messages."""
    from toolbox.fmi.examples import build_example

    paths = {e: build_example(e, tmp_path, 2) for e, _ in blocks.values()}
    out = []
    for fuse in (False, True):
        made = [FmuBlock(paths[e], q, params=p) for q, (e, p) in blocks.items()]
        try:
            d = Diagram("fmu_loop")
            d.add(*made)
            d.expose_input("r", r_to, default=1.2)
            for a, b in wires:
                d.connect(a, b)
            try:
                out.append(Master(d, 0.01, algebraic=algebraic, fuse=fuse).run(stop))
            except AlgebraicLoopError as exc:
                out.append(str(exc))
        finally:
            for blk in made:
                blk.close()
    return out


def _bitwise(py, c):
    assert py.meta["executor"] == "python" and c.meta["executor"] == "compiled"
    for name in py.signals:
        np.testing.assert_array_equal(c[name], py[name], err_msg=name)
    assert c.meta["algebraic_iterations"] == py.meta["algebraic_iterations"]


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("method", ["newton", "fixed-point"])
def test_the_compiled_executor_iterates_a_loop_of_fmus_bitwise_as_the_python_loop(tmp_path,
                                                                                 method):
    """A summing junction and a gain, both FMUs with direct feedthrough,
    in a loop (e = r - k e), a lag FMU after it: the C loop takes the
    iteration with the Python loop's iterates to the bit (and its iteration
    count); the values are the loop's analytic solution e = r / (1 + k)."""
    py, c = _fmu_loop(tmp_path, {"s": ("sum2", {}), "g": ("gain", {"k": 0.5}),
                                 "c": ("lag", {})},
                      [("g.y", "s.u2"), ("s.y", "g.u"), ("s.y", "c.u")], "s.u1",
                      {"method": method, "jacobian": "differences"}, 1.0)
    _bitwise(py, c)
    np.testing.assert_allclose(py["s.y"], 1.2 / 1.5, rtol=1e-9)
    np.testing.assert_allclose(py["c.y"][-1], 1.2 / 1.5 * (1 - np.exp(-1.0)), rtol=1e-3)


@pytest.mark.compile
@pytest.mark.slow
def test_the_compiled_executor_stops_at_a_loop_that_does_not_converge(tmp_path):
    errors = _fmu_loop(tmp_path, {"s": ("sum2", {}), "g": ("gain", {"k": 3.0})},
                       [("g.y", "s.u2"), ("s.y", "g.u")], "s.u1",
                       {"method": "fixed-point", "max_iterations": 20}, 1.0)
    assert errors[0] == errors[1]
    assert "algebraic loop through blocks s, g at t = 0 s: did not converge in 20" in errors[0]


@pytest.mark.compile
@pytest.mark.slow
def test_two_tear_signals_iterate_bitwise_in_c_and_python(tmp_path):
    """Blocks added as s1, s2, g1, g2 on the cycle s1 -> g1 -> s2 -> g2 ->
    s1: s1 reads g2.y and s2 reads g1.y before they are written, two tear
    values, Newton's 2 x 2 elimination in both executors; a = s1.y solves
    a = r - k2 k1 a."""
    py, c = _fmu_loop(tmp_path, {"s1": ("sum2", {}), "s2": ("sum2", {}),
                                 "g1": ("gain", {"k": 0.7}), "g2": ("gain", {"k": 1.9})},
                      [("s1.y", "g1.u"), ("g1.y", "s2.u1"), ("s2.y", "g2.u"),
                       ("g2.y", "s1.u2")], "s1.u1",
                      {"method": "newton", "jacobian": "differences"}, 0.1)
    _bitwise(py, c)
    np.testing.assert_allclose(py["s1.y"], 1.2 / (1 + 0.7 * 1.9), rtol=1e-9)


@pytest.mark.compile
@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_newton_on_the_fmus_directional_derivatives_solves_a_linear_loop_in_one_update(
        tmp_path, version):
    """The summing junction and the gain provide directional derivatives:
    chained along the pass they are the loop's exact Jacobian, so Newton
    needs one update (two passes a step; forward differences, rounding in
    their Jacobian, may need a third); the answer is e = r / (1 + k)."""
    from toolbox.fmi.examples import build_example

    runs = {}
    for jac in ("directional", "differences"):
        s = FmuBlock(build_example("sum2", tmp_path, version), "s")
        g = FmuBlock(build_example("gain", tmp_path, version), "g", params={"k": 0.5})
        try:
            d = Diagram("dd")
            d.add(s, g)
            d.expose_input("r", "s.u1", default=1.2)
            d.connect("g.y", "s.u2")
            d.connect("s.y", "g.u")
            runs[jac] = Master(d, 0.01, algebraic={"method": "newton", "jacobian": jac},
                               fuse=False).run(0.5)
        finally:
            s.close()
            g.close()
    dd = runs["directional"]
    np.testing.assert_allclose(dd["s.y"], 1.2 / 1.5, rtol=1e-14)
    assert dd.meta["algebraic_iterations"]["loop(s, g)"]["most_in_a_step"] == 2
    np.testing.assert_allclose(runs["differences"]["s.y"], 1.2 / 1.5, rtol=1e-9)


def test_directional_is_refused_for_a_block_without_derivatives():
    with pytest.raises(ConfigurationError, match="block 's' of the loop through s, g gives no "
                       "derivatives"):
        Master(_loop(0.5), 0.01, algebraic={"jacobian": "directional"}).run(0.1)
