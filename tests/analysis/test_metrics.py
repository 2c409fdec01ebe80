"""Step metrics on analytic responses against textbook values."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from toolbox.analysis.metrics import integral_errors, percentiles, step_metrics


def second_order(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta ** 2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2)
                                         * np.sin(wd * t))


@pytest.mark.parametrize("zeta,wn", [(0.3, 2.0), (0.6, 1.0), (0.8, 5.0)])
def test_second_order_response_has_the_textbook_figures(zeta, wn):
    t = np.linspace(0, 40 / (zeta * wn), 400_001)
    y = 3.0 + 2.0 * second_order(t, zeta, wn)          # a step from 3 to 5
    m = step_metrics(t, y, 3.0, 5.0)
    wd = wn * math.sqrt(1 - zeta ** 2)
    assert m["overshoot_of_target_percent"] == pytest.approx(
        100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    assert m["peak_time_s"] == pytest.approx(math.pi / wd, rel=1e-4)
    # rise time 10 % -> 90 %, from the analytic response by root finding
    t10 = brentq(lambda s: second_order(s, zeta, wn) - 0.1, 0, math.pi / wd)
    t90 = brentq(lambda s: second_order(s, zeta, wn) - 0.9, 0, math.pi / wd)
    assert m["rise_to_target_s"] == pytest.approx(t90 - t10, abs=2e-4)
    # 2 % settling: the last time the analytic response is outside the band
    fine = np.linspace(0, t[-1], 2_000_001)
    out = np.flatnonzero(np.abs(second_order(fine, zeta, wn) - 1) > 0.02)
    assert m["settling_to_target_s"] == pytest.approx(fine[out[-1]], abs=2e-3)


def test_integral_criteria_of_a_first_order_error():
    tau = 0.7
    t = np.linspace(0, 40 * tau, 200_001)
    iae, itae = integral_errors(t, np.exp(-t / tau))
    assert iae == pytest.approx(tau, rel=1e-6)          # int e^{-t/tau} = tau
    assert itae == pytest.approx(tau ** 2, rel=1e-6)    # int t e^{-t/tau} = tau^2


def test_a_response_that_never_arrives_has_no_settling_time():
    t = np.linspace(0, 10, 1001)
    m = step_metrics(t, 0.5 * (1 - np.exp(-t)), 0.0, 1.0)
    assert not m["reached"] and math.isnan(m["settling_to_target_s"])
    assert m["steady_state_error"] == pytest.approx(0.5, abs=1e-3)


def test_python_controls_figures_by_their_names_and_the_target_ones_by_theirs():
    """A response that ends short of its target (a P loop): python-control's
    step_info of the samples under its own names (against the final value),
    and the figures against the target apart; equal when the target is met."""
    import control

    t = np.linspace(0, 20, 20_001)
    final = 0.8
    y = 1.0 + 2.0 * final * second_order(t, 0.4, 2.0)      # from 1 towards 1 + 1.6, target 3
    m = step_metrics(t, y, 1.0, 3.0)
    info = control.step_info(y - 1.0, T=t)
    assert m["step_info"] == {k: float(info[k]) for k in m["step_info"]}
    os_final = 100 * math.exp(-0.4 * math.pi / math.sqrt(1 - 0.4 ** 2))   # of its own final value
    assert m["step_info"]["Overshoot"] == pytest.approx(os_final, rel=1e-3)
    # against the target: the peak 1.6 (1 + os) of a step of 2
    assert m["overshoot_of_target_percent"] == pytest.approx(
        max(0.0, 100 * (final * (1 + os_final / 100) - 1)), abs=1e-3)
    assert math.isnan(m["settling_to_target_s"]) and m["steady_state_error"] == \
        pytest.approx(2.0 * (1 - final), rel=1e-6)
    assert math.isfinite(m["step_info"]["SettlingTime"])   # it settles, at its final value
    exact = step_metrics(t, 1.0 + 2.0 * second_order(t, 0.4, 2.0), 1.0, 3.0)
    assert exact["step_info"]["Overshoot"] == pytest.approx(exact["overshoot_of_target_percent"],
                                                           rel=1e-6)
    assert exact["step_info"]["SettlingTime"] == pytest.approx(exact["settling_to_target_s"],
                                                              abs=1e-3)


def test_percentiles_of_the_finite_values():
    """On 0, 1, ..., 100 the q-th percentile is q; NaN and infinities (a
    diverged flight's figures) are left out; nothing finite gives None."""
    values = [*range(101), math.nan, math.inf, -math.inf]
    assert percentiles(values) == {"p5": 5.0, "p50": 50.0, "p95": 95.0}
    assert percentiles([math.nan, math.inf]) is None and percentiles([]) is None
