"""The tuners' one search (:func:`toolbox.analysis.search.minimise`): a
quadratic bowl's analytic minimum inside and outside the bounds, the first
simplex as documented, the budget kept, against SciPy's own Nelder-Mead."""
import numpy as np
import pytest
from scipy.optimize import minimize

from toolbox.analysis.search import minimise

CENTRE = np.array([0.7, -1.2])


def _bowl(x):
    return float(np.sum((np.asarray(x) - CENTRE) ** 2 * [1.0, 4.0])), None


@pytest.mark.parametrize("method", ["Nelder-Mead", "Powell"])
def test_the_minimum_of_a_bowl_inside_the_bounds(method):
    found = minimise(_bowl, [0.0, 0.0], [-3, -3], [3, 3], budget=400, method=method,
                     steps=0.5 if method == "Nelder-Mead" else None, xatol=1e-8, fatol=1e-12)
    np.testing.assert_allclose(found.best.x, CENTRE, atol=1e-4)
    assert found.best.objective == min(e.objective for e in found.evaluations)
    assert [e.number for e in found.evaluations] == list(range(1, len(found.evaluations) + 1))


def test_a_minimum_beyond_a_bound_is_found_on_the_bound():
    """The bowl's centre at x0 = 0.7 lies beyond the upper bound 0.5: the
    constrained minimum is (0.5, -1.2), and no evaluated point leaves the box."""
    found = minimise(_bowl, [0.0, 0.0], [-3, -3], [0.5, 3], budget=400, steps=0.5,
                     xatol=1e-8, fatol=1e-12)
    np.testing.assert_allclose(found.best.x, [0.5, -1.2], atol=1e-4)
    xs = np.array([e.x for e in found.evaluations])
    assert xs[:, 0].max() <= 0.5 and xs.min() >= -3


def test_the_first_simplex_steps_back_where_forward_leaves_the_bounds():
    found = minimise(_bowl, [0.0, 2.8], [-3, -3], [3, 3], budget=3, steps=[0.5, 0.5])
    first = [e.x.tolist() for e in found.evaluations]
    assert first == [[0.0, 2.8], [0.5, 2.8], [0.0, 2.3]]


def test_the_budget_is_kept_and_the_path_is_scipys():
    """With SciPy's own first simplex, the evaluations are the ones SciPy's
    Nelder-Mead makes on the same function, up to the budget."""
    seen = []

    def f(x):
        seen.append(np.array(x))
        return _bowl(x)[0]

    minimize(f, [0.3, 0.4], method="Nelder-Mead", bounds=[(-3, 3), (-3, 3)],
             options={"maxfev": 25, "xatol": 1e-3, "fatol": 1e-4})
    found = minimise(_bowl, [0.3, 0.4], [-3, -3], [3, 3], budget=25)
    assert len(found.evaluations) == 25
    np.testing.assert_array_equal(np.array([e.x for e in found.evaluations]),
                                  np.array(seen[:25]))
