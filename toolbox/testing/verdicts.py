"""Requirements and verdicts: what a step response must meet, and whether it does."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from toolbox.errors import ConfigurationError

#: requirement -> (what is measured, unit, applies to: "any", "loop", "single", "xyz")
REQUIREMENTS = {
    "overshoot_max_pct": ("overshoot", "%", "any"),
    "rise_max_s": ("rise time (10-90 %)", "s", "any"),
    "settling_max_s": ("settling time (2 %)", "s", "any"),
    "steady_state_error_max": ("steady-state error", "", "any"),
    "iae_max": ("IAE", "", "any"),
    "final_value_min": ("final value", "", "single"),
    "final_value_max": ("final value", "", "single"),
    "peak_tilt_max_rad": ("peak tilt", "rad", "loop"),
    "saturation_max_s": ("time in saturation", "s", "loop"),
    "settling_spread_max_pct": ("settling spread of the axes", "%", "xyz"),
    "period_min_s": ("oscillation period", "s", "fmu"),
    "period_max_s": ("oscillation period", "s", "fmu"),
}
#: requirements that are lower bounds
_LOWER = ("final_value_min", "period_min_s")
_METRIC = {"overshoot_max_pct": "overshoot_of_target_percent", "rise_max_s": "rise_to_target_s",
           "settling_max_s": "settling_to_target_s", "steady_state_error_max": "steady_state_error",
           "iae_max": "iae"}



@dataclass
class StepResponse:
    """One step response and its metrics.

    Attributes
    ----------
    name : str
    kind : {"loop", "fmu"}
    time : ndarray (N,), s
    y : dict of str to ndarray (N,)
        The responding signals: ``"x"``, ``"y"``, ``"z"`` or ``"yaw"`` for a
        loop (the moving axes), the output's name for a plain FMU.
    initial, target : dict of str to float
    metrics : dict of str to dict
        :func:`~toolbox.analysis.metrics.step_metrics` per signal.
    peak_tilt_rad, saturation_s : float or None
        Loops only.
    status : str
        ``"finished"``, or why the run ended early (a diverged loop).
    unit : str
    """

    name: str
    kind: str
    time: np.ndarray
    y: dict
    initial: dict
    target: dict
    metrics: dict
    peak_tilt_rad: float | None = None
    saturation_s: float | None = None
    status: str = "finished"
    unit: str = ""
    axis: str = ""
    warnings: list = field(default_factory=list)
    period_s: float | None = None
    baseline: dict | None = None      # the band a baseline check drew: time, lower, upper
    step_time: float = 0.0            # s: when the stimulus started, in the response's time

    def _repr_png_(self):
        """Jupyter shows a response as its plot."""
        from toolbox.report import png_bytes
        from toolbox.testing.reports import response_figure  # figures import this module

        return png_bytes(response_figure(self))

    def measured(self, key: str) -> tuple[float, str]:
        """The measured value of requirement ``key`` and where (the worst
        signal's name); NaN when it cannot be measured (never reached)."""
        if key in ("period_min_s", "period_max_s"):
            (s, _), = self.y.items()
            return (math.nan if self.period_s is None else float(self.period_s)), s
        if key in _METRIC:
            if not self.metrics:             # a free response that ends where it started
                return math.nan, ""
            vals = {s: m[_METRIC[key]] for s, m in self.metrics.items()}
            worst = max(vals, key=lambda s: (math.inf if math.isnan(vals[s]) else vals[s]))
            return float(vals[worst]), worst
        if key in ("final_value_min", "final_value_max"):
            (s, y), = self.y.items()
            return float(y[-1]), s
        if key == "peak_tilt_max_rad":
            return float(self.peak_tilt_rad), ""
        if key == "saturation_max_s":
            return float(self.saturation_s), ""
        if key == "settling_spread_max_pct":
            ts = [m["settling_to_target_s"] for m in self.metrics.values()]
            if any(math.isnan(t) for t in ts):
                return math.nan, ""
            return float((max(ts) - min(ts)) / min(ts) * 100), ""
        raise KeyError(key)


@dataclass
class Verdict:
    """One requirement checked."""

    requirement: str
    limit: float
    measured: float
    where: str
    passed: bool
    detail: str = ""             # a baseline's verdict says itself what happened

    def describe(self) -> str:
        if self.requirement == "baseline":
            return f"baseline: {self.detail}"
        what, unit, _ = REQUIREMENTS[self.requirement]
        rel = ">=" if self.requirement in _LOWER else "<="
        at = f" ({self.where})" if self.where else ""
        u = "" if not unit else unit if unit == "%" else f" {unit}"
        m = "not reached" if math.isnan(self.measured) else f"{self.measured:.6g}{u}"
        return f"{self.requirement}: {what}{at} {m}, required {rel} {self.limit:g}{u}"


def check(resp: StepResponse, requirements: Mapping[str, float]) -> list[Verdict]:
    """Each requirement against the response (a measured value that is NaN
    or infinite is a failure: nothing was measured to hold)."""
    out = []
    for key, limit in requirements.items():
        _applicable(key, resp.kind, resp.axis, where="check()",
                    model_figures=resp.peak_tilt_rad is not None)
        value, where = resp.measured(key)
        ok = (value >= limit) if key in _LOWER else (value <= limit)
        out.append(Verdict(key, float(limit), value, where, bool(ok and math.isfinite(value))))
    return out


def assert_step(resp: StepResponse, **requirements: float) -> list[Verdict]:
    """Raise an ``AssertionError`` naming every violated requirement with its
    measured value; return the verdicts when all hold."""
    __tracebackhide__ = True               # pytest shows the caller's line, not ours
    for key in requirements:
        if key not in REQUIREMENTS:
            raise TypeError(f"assert_step: unknown requirement '{key}'; requirements: "
                            f"{', '.join(REQUIREMENTS)}")
    verdicts = check(resp, requirements)
    bad = [v for v in verdicts if not v.passed]
    if resp.status != "finished" or bad:
        lines = [f"step response '{resp.name}' misses {len(bad)} of {len(verdicts)} "
                 "requirement(s):"] + [f"  {v.describe()}" for v in bad]
        if resp.status != "finished":
            lines.append(f"  the run ended early: {resp.status}")
        raise AssertionError("\n".join(lines))
    return verdicts


def _applicable(key, kind, axis, *, where, model_figures: bool = False):
    """Refuse a requirement the test cannot measure. ``model_figures``: a loop
    file's test of a built-in model's own controller, whose run has the
    model's figures (the quad-rotor's peak tilt and time in saturation)."""
    scope = REQUIREMENTS[key][2]
    if kind == "loopfile" and (key == "saturation_max_s" or scope == "loop" and model_figures):
        return
    if scope == "loop" and kind != "loop":
        raise ConfigurationError(f"{where}: '{key}' applies to quad-rotor loops only")
    if scope == "fmu" and kind != "fmu":
        raise ConfigurationError(f"{where}: '{key}' applies to plain FMUs only")
    if scope == "xyz" and axis != "xyz":
        raise ConfigurationError(f"{where}: '{key}' applies to xyz steps only")
    if scope == "single" and axis == "xyz":
        raise ConfigurationError(f"{where}: '{key}' applies to single-axis steps and FMUs; "
                                 "use steady_state_error_max on an xyz step")
