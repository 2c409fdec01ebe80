"""The Mamdani module against scikit-fuzzy, against numeric integration, and
against exact values and symmetries of the dissertation's rule base."""
import numpy as np
import pytest

from toolbox.control.fuzzy import (
    TABLE_4_1,
    FuzzyError,
    MamdaniModule,
    RuleBase,
    Variable,
    seed_module,
    seed_terms,
    trapezoid,
    triangle,
)

RNG = np.random.default_rng(7)


@pytest.fixture(scope="module")
def module():
    return seed_module()


def _skfuzzy_simulation(n_in=6001, n_out=2001):
    pytest.importorskip("skfuzzy.control", reason="scikit-fuzzy is a test dependency: "
                        "`make install` installs it")
    from toolbox.control.fuzzy_reference import skfuzzy_seed_simulation

    return skfuzzy_seed_simulation(n_in, n_out)


@pytest.mark.slow
def test_agrees_with_scikit_fuzzy_on_a_grid_including_outside_points(module):
    sim = _skfuzzy_simulation()
    worst = 0.0
    for e in np.linspace(-1.3, 1.3, 9):
        for de in np.linspace(-1.3, 1.3, 9):
            sim.input["e"], sim.input["de"] = e, de
            sim.compute()
            worst = max(worst, abs(sim.output["u"] - module(e, de)))
    assert worst < 1e-5


def _sampled_centroid(module, e, de, h):
    u = np.linspace(-1, 1, int(round(2 / h)) + 1)
    mu = module.aggregate(e, de, u)
    return np.trapezoid(u * mu, u) / np.trapezoid(mu, u)


def test_numeric_integration_converges_to_it_with_the_square_of_the_step(module):
    pts = RNG.uniform(-1, 1, size=(20, 2))
    exact = module(pts[:, 0], pts[:, 1])
    errors = []
    for h in (0.02, 0.01, 0.005):
        approx = np.array([_sampled_centroid(module, e, de, h) for e, de in pts])
        errors.append(np.abs(approx - exact).mean())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.0)), (errors, ratios)


def test_exact_values(module):
    assert module(1 / 3, 0.0) == pytest.approx(1 / 3, abs=1e-15)     # PS alone, symmetric
    assert module(1.0, 0.0) == pytest.approx(8 / 9, abs=1e-15)       # PB half-triangle
    assert module(5.0, 0.0) == pytest.approx(8 / 9, abs=1e-15)       # beyond: counts as 1
    assert module(1 / 6, 0.0) == pytest.approx(1 / 6, abs=1e-15)     # ZO and PS at 1/2
    assert module(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)
    assert module(-1.0, 1.0) == pytest.approx(0.0, abs=1e-15)        # Table 4.1 corner: ZO


def test_odd_symmetry(module):
    e, de = RNG.uniform(-1.5, 1.5, (2, 500))
    np.testing.assert_allclose(module(-e, -de), -module(e, de), atol=1e-14)


def test_scalar_calls_take_the_compiled_path_with_the_same_result(module):
    pts = RNG.uniform(-1.3, 1.3, (200, 2))
    batch = module(pts[:, 0], pts[:, 1])
    scalar = np.array([module(a, b) for a, b in pts])
    np.testing.assert_allclose(scalar, batch, atol=1e-15)


def test_shapes_follow_the_inputs(module):
    assert isinstance(module(0.2, 0.1), float)
    assert module(np.zeros((3, 4)), 0.1).shape == (3, 4)
    assert module(np.zeros(5), np.zeros(5)).shape == (5,)


def test_the_general_exact_path_equals_the_closed_form(module):
    e, de = RNG.uniform(-1.2, 1.2, (2, 2000))
    w = module.strengths(e, de)
    np.testing.assert_allclose(module._general(w), module(e, de), atol=1e-13)


def test_casadi_expression_equals_the_numpy_module(module):
    import casadi as ca

    e, de = ca.SX.sym("e"), ca.SX.sym("de")
    f = ca.Function("fz", [e, de], [module.casadi(e, de)])
    pts = RNG.uniform(-1.3, 1.3, (300, 2))
    got = np.array(f.map(len(pts))(pts[:, 0], pts[:, 1])).ravel()
    np.testing.assert_allclose(got, module(pts[:, 0], pts[:, 1]), atol=1e-14)


def _fine(module, e, de, n=400001):
    u = np.linspace(-1, 1, n)
    return u, module.aggregate(e, de, u)


@pytest.mark.parametrize("e,de", [(0.3, -0.1), (0.8, 0.5), (-0.45, 0.2)])
def test_bisector_and_mean_of_maximum_against_a_fine_grid(e, de):
    u, mu = _fine(seed_module(), e, de)
    cum = np.concatenate([[0], np.cumsum(0.5 * (mu[1:] + mu[:-1]) * np.diff(u))])
    bis = np.interp(cum[-1] / 2, cum, u)
    assert seed_module(defuzz="bisector")(e, de) == pytest.approx(bis, abs=1e-5)
    top = mu >= mu.max() - 1e-12
    assert seed_module(defuzz="mom")(e, de) == pytest.approx(u[top].mean(), abs=1e-4)


def test_malformed_rule_tables_are_refused():
    e = Variable("e", (-1, 1), seed_terms(True))
    u = Variable("u", (-1, 1), seed_terms(False))
    with pytest.raises(FuzzyError, match="rule table has 6 rows but 'e' has 7 terms"):
        RuleBase.from_table(TABLE_4_1[:6], e, e, u)
    bad_row = [list(r) for r in TABLE_4_1]
    bad_row[2] = bad_row[2][:5]
    with pytest.raises(FuzzyError, match="row 2 \\(NS\\) has 5 entries"):
        RuleBase.from_table(bad_row, e, e, u)
    bad_term = [list(r) for r in TABLE_4_1]
    bad_term[0][0] = "XL"
    with pytest.raises(FuzzyError, match="'u' has no term 'XL'; its terms: NB, NM"):
        RuleBase.from_table(bad_term, e, e, u)
    with pytest.raises(FuzzyError, match="conflict"):
        RuleBase.from_list([("ZO", "ZO", "ZO"), ("ZO", "ZO", "PS")], e, e, u)


def test_nan_input_is_an_error(module):
    with pytest.raises(FuzzyError, match="input 'e' is NaN"):
        module(float("nan"), 0.0)
    with pytest.raises(FuzzyError, match="input 'de' is NaN"):
        module(np.zeros(3), np.array([0.0, np.nan, 0.0]))


def test_where_no_rule_fires_the_output_is_the_default():
    # input sets that leave (0.5, 1] uncovered
    e = Variable("e", (-1, 1), {"N": triangle(-1, -0.5, 0), "Z": triangle(-0.5, 0, 0.5)})
    u = Variable("u", (-1, 1), {"N": triangle(-1, -1, 0), "Z": trapezoid(-0.5, -0.1, 0.1, 0.5)})
    rb = RuleBase.from_list([("N", "N", "N"), ("Z", "Z", "Z"), ("N", "Z", "N")], e, e, u)
    mod = MamdaniModule(rb, default=0.25)
    assert mod(0.8, 0.0) == 0.25 and not mod.fired(0.8, 0.0)
    assert mod.fired(-0.2, 0.0)
    # the general path is exact for trapezoids too
    uu, mu = np.linspace(-1, 1, 200001), mod.aggregate(-0.3, -0.1, np.linspace(-1, 1, 200001))
    assert mod(-0.3, -0.1) == pytest.approx(np.trapezoid(uu * mu, uu) / np.trapezoid(mu, uu),
                                            abs=1e-8)


def _edge_points():
    """Random points, the sets' peaks and feet on a grid (every pair of
    active sets and every boundary between them), the universe's edges and
    saturated inputs beyond them."""
    grid = np.concatenate([np.arange(-3, 4) / 3, np.arange(-5, 6, 2) / 6, [-1.7, 1.7, -50, 50]])
    E, D = np.meshgrid(grid, grid)
    rnd = RNG.uniform(-1.4, 1.4, (2, 5000))
    return np.concatenate([E.ravel(), rnd[0]]), np.concatenate([D.ravel(), rnd[1]])


def test_the_active_set_form_equals_the_exact_centroid_of_all_rules(module):
    """The four firing rules and the three output sets they clip give the
    centroid of all 49 rules (the general path: breakpoints and trapezoid
    sums over the whole aggregate), numpy and CasADi, to 1e-12."""
    import casadi as ca

    assert module._band == (-3, 1, 1)               # Table 4.1: clamp(i + j - 3)
    e, de = _edge_points()
    oracle = module._general(module.strengths(e, de))
    np.testing.assert_allclose(module(e, de), oracle, rtol=0, atol=1e-12)
    es, ds = ca.SX.sym("e"), ca.SX.sym("de")
    active = ca.Function("a", [es, ds], [module.casadi(es, ds, form="active")])
    full = ca.Function("f", [es, ds], [module.casadi(es, ds, form="full")])
    got = np.array(active.map(len(e))(e, de)).ravel()
    np.testing.assert_allclose(got, oracle, rtol=0, atol=1e-12)
    # and it is the cheaper expression: the firing rules only
    assert active.n_instructions() < 0.6 * full.n_instructions()


@pytest.mark.parametrize("flip", ["rows", "columns", "both"])
def test_the_active_set_form_on_other_banded_tables(flip):
    """Table 4.1 mirrored (the output index clamp(c - i + j) and the like),
    with a rate universe twice as wide: still banded, still equal to the
    general exact path."""
    from toolbox.control.fuzzy import MF

    rows = [list(r) for r in TABLE_4_1]
    if flip in ("rows", "both"):
        rows = rows[::-1]
    if flip in ("columns", "both"):
        rows = [r[::-1] for r in rows]
    e = Variable("e", (-1, 1), seed_terms(True))
    de = Variable("de", (-2, 2), {k: MF(tuple(2 * x for x in mf.xs), mf.ys, mf.left, mf.right)
                                  for k, mf in seed_terms(True).items()})
    m = MamdaniModule(RuleBase.from_table(rows, e, de, Variable("u", (-1, 1),
                                                                seed_terms(False))))
    want = {"rows": (-1, 1), "columns": (1, -1), "both": (-1, -1)}[flip]
    assert m._band is not None and m._band[1:] == want
    E, D = _edge_points()
    D = 2 * D
    np.testing.assert_allclose(m(E, D), m._general(m.strengths(E, D)), rtol=0, atol=1e-12)


def test_a_table_that_is_not_banded_keeps_the_full_form():
    rows = [list(r) for r in TABLE_4_1]
    rows[3][3] = "PS"                                    # one rule changed
    e = Variable("e", (-1, 1), seed_terms(True))
    m = MamdaniModule(RuleBase.from_table(rows, e, e, Variable("u", (-1, 1),
                                                               seed_terms(False))))
    assert m._band is None
    with pytest.raises(FuzzyError, match="banded rule table"):
        import casadi as ca
        m.casadi(ca.SX.sym("e"), ca.SX.sym("de"), form="active")
    E, D = _edge_points()
    np.testing.assert_allclose(m(E, D), m._general(m.strengths(E, D)), rtol=0, atol=1e-13)
