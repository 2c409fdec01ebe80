"""Figures of a step response.

:func:`step_metrics` uses python-control's ``step_info`` on the recorded
response (normalised so that the step goes from 0 to 1), and adds the
steady-state error and the integral criteria IAE and ITAE of the
normalised error.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["step_metrics", "integral_errors"]


def integral_errors(t, e) -> tuple[float, float]:
    """IAE = int |e| dt and ITAE = int t |e| dt (trapezoid rule)."""
    t = np.asarray(t, float)
    a = np.abs(np.asarray(e, float))
    return float(np.trapezoid(a, t)), float(np.trapezoid(t * a, t))


def step_metrics(t, y, y0: float, target: float, *, settling: float = 0.02) -> dict:
    """Rise time (10-90 %), settling time (``settling`` band), overshoot (%),
    peak time, steady-state error and IAE/ITAE of a step from ``y0`` to
    ``target``, all in the units of ``t`` and ``y`` (times in s).

    The response is normalised, ``(y - y0) / (target - y0)``, and handed to
    ``control.step_info`` with a final value of 1. A response that never
    reaches 90 % has NaN rise and settling times (``reached`` is False);
    one that ends outside the band has a NaN settling time. A response that
    is not finite, or ends more than one step size beyond the start or the
    target (normalised final value outside [-1, 3]), has ``diverged`` True
    and NaN overshoot, rise and settling times: it is no step response, and
    no overshoot figure describes it.
    """
    import control

    t = np.asarray(t, float)
    span = float(target) - float(y0)
    if span == 0:
        raise ValueError("step_metrics: the step has zero size")
    yn = (np.asarray(y, float) - y0) / span
    iae, itae = integral_errors(t, 1.0 - yn)
    out = {"rise_time_s": math.nan, "settling_time_s": math.nan,
           "overshoot_percent": float(max(0.0, yn.max() - 1.0) * 100),
           "peak_time_s": float(t[int(np.argmax(yn))]),
           "steady_state_error": float(abs(target - y[-1])),
           "iae": iae * abs(span), "itae": itae * abs(span), "reached": bool(yn.max() >= 0.9)}
    out["diverged"] = bool(not np.all(np.isfinite(yn)) or not -1.0 <= yn[-1] <= 3.0)
    if out["diverged"]:
        out.update(overshoot_percent=math.nan, reached=False)
        return out
    if out["reached"] and np.all(np.isfinite(yn)):
        info = control.step_info(yn, T=t, yfinal=1.0, SettlingTimeThreshold=settling,
                                 RiseTimeLimits=(0.1, 0.9))
        out["rise_time_s"] = float(info["RiseTime"])
        out["overshoot_percent"] = float(info["Overshoot"])
        out["peak_time_s"] = float(info["PeakTime"])
        # a response that is still outside the band at the end has not settled
        inside = np.abs(yn[-1] - 1.0) <= settling
        out["settling_time_s"] = float(info["SettlingTime"]) if inside else math.nan
    return out
