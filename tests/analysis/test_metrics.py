"""Step metrics on analytic responses against textbook values."""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from toolbox.analysis.metrics import integral_errors, step_metrics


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
    assert m["overshoot_percent"] == pytest.approx(
        100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=1e-4)
    assert m["peak_time_s"] == pytest.approx(math.pi / wd, rel=1e-4)
    # rise time 10 % -> 90 %, from the analytic response by root finding
    t10 = brentq(lambda s: second_order(s, zeta, wn) - 0.1, 0, math.pi / wd)
    t90 = brentq(lambda s: second_order(s, zeta, wn) - 0.9, 0, math.pi / wd)
    assert m["rise_time_s"] == pytest.approx(t90 - t10, abs=2e-4)
    # 2 % settling: the last time the analytic response is outside the band
    fine = np.linspace(0, t[-1], 2_000_001)
    out = np.flatnonzero(np.abs(second_order(fine, zeta, wn) - 1) > 0.02)
    assert m["settling_time_s"] == pytest.approx(fine[out[-1]], abs=2e-3)


def test_integral_criteria_of_a_first_order_error():
    tau = 0.7
    t = np.linspace(0, 40 * tau, 200_001)
    iae, itae = integral_errors(t, np.exp(-t / tau))
    assert iae == pytest.approx(tau, rel=1e-6)          # int e^{-t/tau} = tau
    assert itae == pytest.approx(tau ** 2, rel=1e-6)    # int t e^{-t/tau} = tau^2


def test_a_response_that_never_arrives_has_no_settling_time():
    t = np.linspace(0, 10, 1001)
    m = step_metrics(t, 0.5 * (1 - np.exp(-t)), 0.0, 1.0)
    assert not m["reached"] and math.isnan(m["settling_time_s"])
    assert m["steady_state_error"] == pytest.approx(0.5, abs=1e-3)
