"""Figures of a step response, under names that say what they measure.

:func:`step_metrics` gives two families:

- **python-control's** ``step_info`` of the response (its deviation from
  its start, ``y - y0``; the steady-state value its last sample), under
  python-control's own names in ``step_info`` (``RiseTime``,
  ``SettlingTime``, ``Overshoot``, ...): overshoot and settling against the
  *final value*, whatever the target.
- **Against the target**: ``rise_to_target_s`` (10 % to 90 % of the step
  to the target), ``settling_to_target_s`` (the last time outside 2 % of
  the step around the target; NaN if it ends outside),
  ``overshoot_of_target_percent``, ``steady_state_error``, and the integral
  criteria IAE and ITAE of the error to the target.

The two agree when the steady-state error is zero; on a P loop they do not
(python-control's overshoot of its final value is larger than the one of
the target, and it settles where the target is never reached).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["step_metrics", "integral_errors", "percentiles", "STEP_INFO"]

#: the keys of python-control's ``step_info`` kept in ``step_metrics(...)["step_info"]``
STEP_INFO = ("RiseTime", "SettlingTime", "SettlingMin", "SettlingMax", "Overshoot",
             "Undershoot", "Peak", "PeakTime", "SteadyStateValue")


def percentiles(values) -> dict | None:
    """The 5th, 50th and 95th percentiles of the finite ``values`` (NumPy's
    linear interpolation) as ``{"p5", "p50", "p95"}``; None if none is
    finite. The summary of every Monte Carlo's figures."""
    v = np.asarray(values, float).ravel()
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    return {f"p{q}": float(np.percentile(v, q)) for q in (5, 50, 95)}


def integral_errors(t, e) -> tuple[float, float]:
    """IAE = ``int |e| dt`` and ITAE = ``int t |e| dt`` (trapezoid rule)."""
    t = np.asarray(t, float)
    a = np.abs(np.asarray(e, float))
    return float(np.trapezoid(a, t)), float(np.trapezoid(t * a, t))


def _step_info(t, yd, settling: float) -> dict:
    """python-control's ``step_info`` of the deviation ``yd`` (NaN where it
    has none to give: a flat or non-finite response)."""
    import warnings

    import control

    nan = {k: math.nan for k in STEP_INFO}
    if not np.all(np.isfinite(yd)) or yd[-1] == 0:
        return nan
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        info = control.step_info(yd, T=t, SettlingTimeThreshold=settling,
                                 RiseTimeLimits=(0.1, 0.9))
    return {k: float(info[k]) for k in STEP_INFO}


def step_metrics(t, y, y0: float, target: float, *, settling: float = 0.02) -> dict:
    """The figures of a step from ``y0`` to ``target`` (module docs), in the
    units of ``t`` and ``y`` (times in s).

    Against the target (the response normalised, ``(y - y0) / (target -
    y0)``, handed to ``control.step_info`` with a final value of 1): a
    response that never reaches 90 % has NaN rise and settling times
    (``reached`` False); one that ends outside the band has a NaN settling
    time. A response that is not finite, or ends more than one step size
    beyond the start or the target (normalised final value outside [-1,
    3]), has ``diverged`` True and NaN figures: it is no step response.
    ``step_info``: python-control's figures of ``y - y0`` (its final value
    the last sample), by python-control's names.
    """
    import control

    t = np.asarray(t, float)
    y = np.asarray(y, float)
    span = float(target) - float(y0)
    if span == 0:
        raise ValueError("step_metrics: the step has zero size")
    with np.errstate(all="ignore"):
        yn = (y - y0) / span
        iae, itae = integral_errors(t, 1.0 - yn)
    out = {"rise_to_target_s": math.nan, "settling_to_target_s": math.nan,
           "overshoot_of_target_percent": float(max(0.0, yn.max() - 1.0) * 100),
           "peak_time_s": float(t[int(np.argmax(yn))]),
           "steady_state_error": float(abs(target - y[-1])),
           "iae": iae * abs(span), "itae": itae * abs(span), "reached": bool(yn.max() >= 0.9)}
    out["diverged"] = bool(not np.all(np.isfinite(yn)) or not -1.0 <= yn[-1] <= 3.0)
    if out["diverged"]:
        out.update(overshoot_of_target_percent=math.nan, reached=False,
                   step_info={k: math.nan for k in STEP_INFO})
        return out
    if out["reached"]:
        info = control.step_info(yn, T=t, yfinal=1.0, SettlingTimeThreshold=settling,
                                 RiseTimeLimits=(0.1, 0.9))
        out["rise_to_target_s"] = float(info["RiseTime"])
        out["overshoot_of_target_percent"] = float(info["Overshoot"])
        out["peak_time_s"] = float(info["PeakTime"])
        # a response that is still outside the band at the end has not settled
        inside = np.abs(yn[-1] - 1.0) <= settling
        out["settling_to_target_s"] = float(info["SettlingTime"]) if inside else math.nan
    out["step_info"] = _step_info(t, y - y0, settling)
    return out
