"""Scripted step-response tests: what a design must meet, checked.

Two ways in:

- from pytest: :func:`step_response` runs one step (the quad-rotor loop with
  any controller and plant, or a plain FMU) and returns a
  :class:`StepResponse` with its metrics; :func:`assert_step` raises an
  ``AssertionError`` naming every violated requirement with its measured
  value;
- from a requirement file: ``toolbox test FILE.toml`` (:func:`load_spec`,
  :func:`run_spec`) runs every ``[[test]]`` in parallel, prints a table,
  writes JUnit XML for CI and, with ``--out``, the responses, plots and a
  ``summary.json``.

Requirements (all optional; a test passes when every one given holds)
----------------------------------------------------------------------
``overshoot_max_pct``
    Overshoot over the target, % of the step (python-control ``step_info``).
``rise_max_s``, ``settling_max_s``
    10-90 % rise time and 2 % settling time, s.
``steady_state_error_max``
    ``|target - final value|``, in the output's unit.
``iae_max``
    Integral of the absolute error ``|target - y|`` dt, unit times s.
``final_value_min``, ``final_value_max``
    The final value, in the output's unit (single-axis steps and FMUs).
``peak_tilt_max_rad``, ``saturation_max_s``
    Quad-rotor loops: the largest roll or pitch, rad; the time any rotor
    spends at its thrust limit, s.
``settling_spread_max_pct``
    ``xyz`` steps: (slowest - fastest) / fastest settling time of the
    three axes, % (the dissertation's axes arriving together).
``period_min_s``, ``period_max_s``
    Plain FMUs: the mean period of an oscillation over the second half of
    the run (:func:`oscillation_period`), s.

A plain-FMU test may also have a stimulus other than a step at t = 0
(``stimulus``, ``settle``, ``step_time``, no ``input`` for a free
response), array elements by FMI name, and a baseline: ``[test.baseline]``
with a recorded ``file`` (``toolbox test --accept`` writes it) or
``compare_to`` another model, within ``abs_tol``, ``rel_tol`` and
``time_tol`` (:func:`compare_traces`). :mod:`toolbox.pytest_plugin` lets
pytest collect the files.

On an ``xyz`` step the per-axis requirements hold for every axis; the
measured value reported is the worst axis's. The metrics are those of the
comparison studies (:func:`toolbox.analysis.metrics.step_metrics`).
"""
from __future__ import annotations

import math
import os
import re
import time as _time
import unicodedata
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from toolbox import config
from toolbox.errors import ConfigurationError, ToolboxError
from toolbox.report import json_safe

__all__ = ["REQUIREMENTS", "StepResponse", "Verdict", "TestSpec", "step_response",
           "assert_step", "check", "load_spec", "run_spec", "junit_xml", "table"]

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


# ------------------------------------------------------------------ results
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
        _applicable(key, resp.kind, resp.axis, where="check()")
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


def _applicable(key, kind, axis, *, where):
    scope = REQUIREMENTS[key][2]
    if kind == "loopfile" and key == "saturation_max_s":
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


# --------------------------------------------------------------- the runs
def step_response(*, controller: str | None = None, plant: str = "native", axis: str = "z",
                  size: float = 1.0, variant: str = "nominal", duration: float = 15.0,
                  fmu: str | None = None, input: str | None = None, output: str | None = None,
                  step: float | None = None, start: Mapping[str, Any] | None = None,
                  target: float | None = None, name: str = "step",
                  loop: str | None = None, step_time: float = 0.0, settle: float = 0.0,
                  stimulus: str = "step", table=None, model: str | None = None,
                  solver: Mapping[str, Any] | None = None) -> StepResponse:
    """Run one step and measure it.

    Either a quad-rotor loop (``controller``: ``fuzzy``, ``pid``, ``lqr`` or
    a controller FMU's path; ``plant``: ``native``, ``fmu`` or a plant FMU's
    path; ``axis`` x, y, z, yaw or xyz; ``size`` m, rad for yaw; ``variant``
    one of the comparison study's), or a plain FMU (``fmu``): ``input``
    driven from its start value by ``stimulus`` (``step`` of ``size`` at
    ``step_time`` s, ``ramp`` of slope ``size`` per s from ``step_time``, or
    ``table`` = ``(times, values)``), after ``settle`` s at the start value
    (not part of the response); no ``input``: the free response from the
    start values. ``output`` is measured (an array element by its FMI name,
    ``y[2]``); the initial value is the output just before the stimulus (with
    direct feedthrough the jump at the step counts in the response), the
    target ``target`` or the final value (a warning when the response has not
    settled in the last 10 % of the run). ``step`` is the communication
    step (s), ``start`` start values by name, ``duration`` s from the stimulus on;
    ``solver`` how the FMU runs (:class:`~toolbox.fmi.FmuBlock`'s
    ``interface``, ``solver``, ``substeps``, ``rtol``, ``atol``, ``max_step``).
    """
    if loop is not None:
        return _loopfile_step(name, loop, controller, variant)
    if sum(x is not None for x in (controller, fmu, model)) != 1:
        raise ConfigurationError("step_response: give one of controller= (a quad-rotor "
                                 "loop), fmu= (a plain FMU) or model= (a CasADi model, "
                                 "package.module:function)")
    if fmu is not None or model is not None:
        return _fmu_step(name, fmu, input, output, size, duration, step, start, target,
                         step_time=step_time, settle=settle, stimulus=stimulus, table=table,
                         model=model, solver=solver)
    return _loop_step(name, controller, plant, axis, size, variant, duration)


def _loopfile_step(name, loop, controller, variant):
    """A loop file's step (:mod:`toolbox.loops`) with one of its controllers,
    nominal or under one of its variants (by name)."""
    from toolbox.analysis.loop_studies import run_loop
    from toolbox.loops import load_loop

    lp = load_loop(loop)
    names = [v["name"] for v in lp.variants]
    if variant not in ("nominal", *names):
        raise ConfigurationError(f"{loop}: no variant '{variant}'; it has nominal"
                                 + "".join(f", {n}" for n in names))
    r = run_loop(lp, controller, None if variant == "nominal" else names.index(variant))
    sat = sum(r["saturation_s"].values()) if r["saturation_s"] else 0.0
    resp = StepResponse(name, "loopfile", r["time"], r["y"], dict(r["start"]),
                        dict(r["targets"]), r["figures"], saturation_s=sat)
    if any(m["diverged"] for m in r["figures"].values()):
        resp.status = "diverged"
    return resp


def _loop_step(name, controller, plant, axis, size, variant, duration):
    from toolbox.analysis.studies import Case, run_case

    r = run_case(Case(controller, axis, float(size), variant, stop=float(duration),
                      plant=plant))
    resp = r.responses
    t = np.asarray(resp["time"])
    pos, att = np.asarray(resp["pos"]), np.asarray(resp["att"])
    y, target = {}, {}
    for s in r.figures:
        y[s] = att[:, 2] if s == "yaw" else pos[:, "xyz".index(s)]
        target[s] = float(size) if s == "yaw" else _axis_target(axis, size, s)
    com = r.common
    return StepResponse(name, "loop", t, y, {s: 0.0 for s in y}, target, r.figures,
                        com.peak_tilt_rad, com.time_in_saturation_s, com.status,
                        "rad" if axis == "yaw" else "m", axis)


def _axis_target(axis, size, s):
    if axis == "xyz":
        return float(size) * {"x": 0.2, "y": 0.3, "z": 1.0}[s]
    return float(size)


def stimulus_function(kind: str, u0: float, size: float, at: float, table=None):
    """The input ``u(t)`` of a test: ``step`` (``u0``, then ``u0 + size``
    from ``at`` s on), ``ramp`` (``u0 + size (t - at)`` from ``at`` on: ``size``
    is the slope per s) or ``table`` (``(times, values)``, linear between the
    points, held outside them, times counted from ``at``)."""
    if kind == "step":
        return lambda t: u0 + size if t >= at - 1e-12 else u0
    if kind == "ramp":
        return lambda t: u0 + size * max(0.0, t - at)
    if kind == "table":
        times, values = (np.asarray(a, float) for a in table)
        return lambda t: float(np.interp(t - at, times, values))
    raise ConfigurationError(f"unknown stimulus '{kind}': use step, ramp or table")


def read_table(path) -> tuple[np.ndarray, np.ndarray]:
    """A stimulus table: a CSV with a header (FMPy's input format: ``time``
    then one column, the input's values), times increasing."""
    from toolbox.errors import ConfigurationError as Bad

    path = Path(path)
    lines = [ln for ln in _read_bounded(path, "stimulus table").splitlines() if ln.strip()]
    head = [c.strip().strip('"') for c in lines[0].split(",")] if lines else []
    if len(head) != 2 or head[0] != "time":
        raise Bad(f"stimulus table '{path}': the header must be 'time,NAME' (two columns)")
    try:
        rows = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], float)
    except ValueError:
        raise Bad(f"stimulus table '{path}': every row must be two numbers") from None
    if rows.ndim != 2 or rows.shape[0] < 1 or rows.shape[1] != 2 \
            or not np.all(np.isfinite(rows)) or np.any(np.diff(rows[:, 0]) < 0):
        raise Bad(f"stimulus table '{path}': give at least one row of finite numbers, the "
                  "times not decreasing")
    return rows[:, 0], rows[:, 1]


def _model_block(ref: str, start: dict):
    """A CasADi model (``package.module:function``) as the block ``fmu``,
    with ``start`` values of its parameters and states."""
    import importlib

    from toolbox.core.casadi_model import CasadiBlock, CasadiModel

    mod, _, fn = ref.partition(":")
    try:
        model = getattr(importlib.import_module(mod), fn)()
    except Exception as exc:
        raise ConfigurationError(f"model '{ref}': cannot be built ({type(exc).__name__}: "
                                 f"{exc}); give package.module:function returning a "
                                 "CasadiModel") from None
    if not isinstance(model, CasadiModel):
        raise ConfigurationError(f"model '{ref}' is no CasadiModel ({type(model).__name__})")
    params = {k: v for k, v in start.items() if k in model.param_names}
    states = {k: v for k, v in start.items() if k not in params}
    return CasadiBlock(model, "fmu", params=params, x0=states or None)


def _close(blk) -> None:
    close = getattr(blk, "close", None)       # FMU blocks remove their folders
    if close:
        close()


def _column(res, port: str, index):
    y = np.asarray(res[f"fmu.{port}"], float)
    return y if index is None else y[:, index]


def oscillation_period(t, y) -> float:
    """The mean period (s) of an oscillation over the second half of the run:
    the spacing of the upward crossings of its mid-range (linearly
    interpolated); NaN with fewer than two crossings."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    tt, yy = t[half], y[half]
    if len(yy) < 3 or yy.max() == yy.min():
        return math.nan
    mid = 0.5 * yy.max() + 0.5 * yy.min()           # no overflow near the largest floats
    k = np.flatnonzero((yy[:-1] < mid) & (yy[1:] >= mid))
    if len(k) < 2:
        return math.nan
    tc = tt[k] + (mid - yy[k]) * (tt[k + 1] - tt[k]) / (yy[k + 1] - yy[k])
    return float(np.mean(np.diff(tc)))


def _fmu_step(name, path, input, output, size, duration, step, start, target, *,
              step_time: float = 0.0, settle: float = 0.0, stimulus: str = "step",
              table=None, model: str | None = None, solver=None):
    from toolbox.analysis.metrics import step_metrics
    from toolbox.core import Diagram, Master
    from toolbox.core.library import Source
    from toolbox.fmi import FmuBlock

    start = dict(start or {})

    def block():
        if model is not None:                # a CasADi model under the same stimulus
            return _model_block(model, start)
        how = {k: v for k, v in (solver or {}).items() if v is not None}
        blk = FmuBlock(path, "fmu", vectors=False, **how)  # FMI 2 elements stay scalar ports
        params = {k: v for k, v in start.items() if k in blk.p}
        others = {k: v for k, v in start.items() if k not in blk.p}
        if others:
            blk.close()
            blk = FmuBlock(path, "fmu", start=others, vectors=False, **how)
        for k, v in params.items():
            blk.set_param(k, v)
        return blk

    def run(blk, u, stop):
        d = Diagram(re.sub(r"[.\[\]]", "_", name) or "test")   # a test's name may hold dots
        d.add(blk)
        if u is not None:
            port = {p.name: p for p in blk.inputs}[in_port]
            if in_idx is None:
                f = lambda t: port.coerce(u(t))                         # noqa: E731
            else:                  # one element of an array input; the others at their start
                rest = np.array(port.default if port.default is not None else
                                np.zeros(port.shape), float).reshape(port.shape)

                def f(t):
                    v = rest.copy()
                    v[in_idx] = u(t)
                    return v
            d.add(Source("u", f, shape=port.shape, unit=port.unit))
            d.connect("u.y", f"fmu.{in_port}")
        return Master(d, h).run(stop, record=[f"fmu.{out_port}"])

    def element(ports, name, what):
        """``(port, index or None)`` of ``name``: a scalar port, or an element
        ``base[i]`` of an array port (FMI 3)."""
        if name in ports and ports[name].shape == ():
            return name, None
        m = re.fullmatch(r"(.+)\[(\d+)\]", name)
        if m and m.group(1) in ports and len(ports[m.group(1)].shape) == 1 \
                and int(m.group(2)) < ports[m.group(1)].shape[0]:
            return m.group(1), int(m.group(2))
        raise ConfigurationError(f"FMU '{path}' has no scalar {what} '{name}'; {what}s: "
                                 + (", ".join(f"{k}" + (f"[0..{q.shape[0] - 1}]" if q.shape
                                                        else "") for k, q in ports.items())
                                    or "(none)"))

    blk = block()
    try:
        names = {p.name: p for p in blk.inputs}
        in_port, in_idx = element(names, input, "input") if input is not None else (None, None)
        outs = {p.name: p for p in blk.outputs}
        out_port, out_idx = element(outs, output, "output")
        if outs[out_port].kind == "bool":
            raise ConfigurationError(f"FMU '{path}': output '{output}' is boolean; give a "
                                     "numeric output")
        de = blk.model_description.defaultExperiment if model is None else None
        h = float(step if step is not None else (de.stepSize if de is not None and
                                                 de.stepSize is not None else duration / 500))
        at = settle + step_time              # the stimulus starts here (s from the start)
        u = None
        if input is not None:
            port = names[in_port]
            d0 = port.default if port.default is not None else 0.0
            u0 = float(np.ravel(d0)[in_idx] if in_idx is not None else d0)
            u = stimulus_function(stimulus, u0, size, at, table)
        res = run(blk, u, float(settle + step_time + duration))
    finally:
        _close(blk)
    t, y = res.time, _column(res, out_port, out_idx)
    before = t < at - 1e-9 * max(1.0, at)
    if input is None:
        y_before = float(y[0])               # a free response starts from the start values
    elif before.any():
        y_before = float(y[before][-1])      # the output just before the step
    else:                                    # stepped at the start: the output at u0, read
        probe = block()                      # from a second instance (feedthrough shows here)
        try:
            y_before = float(_column(run(probe, lambda t: u0, h), out_port, out_idx)[0])
        finally:
            _close(probe)
    keep = t >= settle - 1e-9 * max(1.0, settle)        # the settling run is not the response
    t, y = t[keep] - settle, y[keep]
    after = t >= step_time - 1e-9 * max(1.0, step_time)
    goal = float(target) if target is not None else float(y[-1])
    warnings = []
    if target is None:
        tail = t >= t[0] + 0.9 * (t[-1] - t[0])
        moves = float(np.ptp(y[tail])) if tail.any() else 0.0
        span = abs(goal - y_before)
        if span > 0 and moves > 0.02 * span:
            warnings.append(f"the target is the final value, but '{output}' still moves by "
                            f"{100 * moves / span:.3g} % of the step in the last 10 % of the "
                            "run: give target or a longer duration")
    resp = StepResponse(name, "fmu", t, {output: y}, {output: y_before}, {output: goal}, {},
                        status=res.status, unit=outs[out_port].unit)
    resp.warnings = warnings
    resp.step_time = float(step_time)
    resp.period_s = oscillation_period(t, y)
    if goal != y_before:
        resp.metrics[output] = step_metrics(t[after] - step_time, y[after], y_before, goal)
    elif input is not None:
        raise ConfigurationError(f"{name}: output '{output}' does not move from {y_before:g}: "
                                 "give target= (or a step the output answers)")
    return resp


# ------------------------------------------------------------- baselines
def compare_traces(t, y, t_base, y_base, *, abs_tol: float = 0.0, rel_tol: float = 0.0,
                   time_tol: float = 0.0) -> dict:
    """``y(t)`` against the baseline ``y_base(t_base)`` (linear between its
    points) in Simulink Test's sense: a point passes where ``|y - y_base| <=
    max(abs_tol, rel_tol |y_base|)``, the band widened by ``time_tol`` s
    either side (its upper edge the largest, its lower the smallest within
    the window). ``passed``, the first failing time, the largest excess over
    the band and where, and the band (``lower``, ``upper``) on ``t``."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    tb, yb = np.asarray(t_base, float), np.asarray(y_base, float)
    if not (np.all(np.isfinite(tb)) and np.all(np.isfinite(yb))):
        raise ConfigurationError("the baseline holds values that are not finite numbers (NaN "
                                 "or infinity): record it again (--accept)")
    if t[0] < tb[0] - 1e-9 or t[-1] > tb[-1] + 1e-9:
        raise ConfigurationError(f"the baseline covers {tb[0]:g} to {tb[-1]:g} s, the run "
                                 f"{t[0]:g} to {t[-1]:g} s: record it again (--accept)")
    ref = np.interp(t, tb, yb)
    tol = np.maximum(abs_tol, rel_tol * np.abs(ref))
    lower, upper = ref - tol, ref + tol
    if time_tol > 0:
        h = np.median(np.diff(t)) if len(t) > 1 else 1.0
        w = int(round(time_tol / h))
        lo, hi = lower.copy(), upper.copy()
        for k in range(1, w + 1):
            lo[k:] = np.minimum(lo[k:], lower[:-k])
            lo[:-k] = np.minimum(lo[:-k], lower[k:])
            hi[k:] = np.maximum(hi[k:], upper[:-k])
            hi[:-k] = np.maximum(hi[:-k], upper[k:])
        lower, upper = lo, hi
    excess = np.maximum(y - upper, lower - y)
    excess = np.where(np.isfinite(y), excess, np.inf)      # a NaN in the run never passes
    bad = np.flatnonzero(excess > 0)
    dev = np.where(np.isfinite(y), np.abs(y - ref), np.inf)
    worst = int(np.argmax(dev))
    return {"passed": not len(bad), "first_failure_s": float(t[bad[0]]) if len(bad) else None,
            "max_deviation": float(dev[worst]), "at_s": float(t[worst]),
            "max_excess": float(excess.max()), "lower": lower, "upper": upper}


def read_trace(path, output: str) -> tuple[np.ndarray, np.ndarray]:
    """A recorded trace: a CSV with ``time`` and ``output`` columns (FMPy's
    and pandas' format, as :func:`write_trace` writes it)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigurationError(f"baseline '{path}' does not exist: record it with "
                                 "`toolbox test FILE --accept`")
    text = _read_bounded(path, "baseline")
    lines = [ln for ln in text.splitlines() if ln.strip()]
    head = [c.strip().strip('"') for c in lines[0].split(",")] if lines else []
    if "time" not in head or output not in head:
        raise ConfigurationError(f"baseline '{path}': no columns 'time' and '{output}' (it has "
                                 f"{', '.join(head) or 'none'}): record it again (--accept)")
    rows = []
    for k, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(head):
            raise ConfigurationError(f"baseline '{path}', line {k}: {len(cells)} values for "
                                     f"{len(head)} columns: record it again (--accept)")
        row = []
        for name, c in zip(head, cells):
            try:
                v = float(c)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ConfigurationError(f"baseline '{path}', line {k}, column '{name}': "
                                         f"{c.strip()!r} is not a finite number: record it "
                                         "again (--accept)")
            row.append(v)
        rows.append(row)
    if len(rows) < 2:
        raise ConfigurationError(f"baseline '{path}': {len(rows)} row(s); a trace needs two or "
                                 "more: record it again (--accept)")
    rows = np.array(rows, float)
    t = rows[:, head.index("time")]
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 3
        raise ConfigurationError(f"baseline '{path}', line {k}: the time does not increase: "
                                 "record it again (--accept)")
    return t, rows[:, head.index(output)]


#: a baseline or signal table larger than this is refused (bytes)
MAX_TRACE_BYTES = 256 * 1024 * 1024


def _read_bounded(path: Path, what: str) -> str:
    """The text of ``path``, a regular file of at most :data:`MAX_TRACE_BYTES`."""
    from toolbox.files import read_bounded

    try:
        return read_bounded(path, what, MAX_TRACE_BYTES).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigurationError(f"{what} '{path}' is not UTF-8 text ({exc.reason} at byte "
                                 f"{exc.start})") from None


def trace_text(t, signals: dict) -> str:
    """A trace as CSV text (``time`` then one column per signal)."""
    cols = ["time", *signals]
    data = np.column_stack([t, *signals.values()])
    return "\n".join([",".join(cols)] + [",".join(repr(float(v)) for v in row)
                                         for row in data]) + "\n"


def write_trace(path, t, signals: dict) -> Path:
    """A trace as a CSV (:func:`trace_text`), atomically."""
    from toolbox.files import atomic_write

    return atomic_write(path, trace_text(t, signals))


def check_baseline(resp: StepResponse, baseline: dict, args: dict) -> list[Verdict]:
    """The response against its baseline, one verdict per responding signal:
    the recorded file, or the other model (``compare_to``) run under the
    same stimulus."""
    if baseline.get("compare_to"):
        other = baseline["compare_to"]
        kw = {**args, "start": other["start"], "target": next(iter(resp.target.values()))}
        kw.pop("fmu", None)
        if "fmu" in other:
            kw["fmu"] = _resolve_example(other["fmu"])
        else:
            kw["model"] = other["model"]
        ref = step_response(**kw)
        what = Path(other.get("fmu", other.get("model"))).name
        traces = {out: (ref.time, ref.y[out]) for out in resp.y}
    else:
        what = Path(baseline["file"]).name
        traces = {out: read_trace(baseline["file"], out) for out in resp.y}
    tol = f"abs_tol {baseline['abs_tol']:g}, rel_tol {baseline['rel_tol']:g}, time_tol " \
        f"{baseline['time_tol']:g} s"
    verdicts, resp.baseline = [], {}
    for out, y in resp.y.items():
        tb, yb = traces[out]
        c = compare_traces(resp.time, y, tb, yb, abs_tol=baseline["abs_tol"],
                           rel_tol=baseline["rel_tol"], time_tol=baseline["time_tol"])
        resp.baseline[out] = {"lower": c["lower"], "upper": c["upper"], "of": what}
        if c["passed"]:
            detail = (f"{out} within the band of {what} ({tol}); largest deviation "
                      f"{c['max_deviation']:.3g} at {c['at_s']:g} s")
        else:
            detail = (f"{out} leaves the band of {what} first at t = "
                      f"{c['first_failure_s']:g} s; largest deviation {c['max_deviation']:.3g} "
                      f"at {c['at_s']:g} s ({tol})")
        verdicts.append(Verdict("baseline", 0.0, c["max_excess"], out, c["passed"], detail))
    return verdicts


def assert_matches(resp: StepResponse, baseline, *, abs_tol: float = 0.0,
                   rel_tol: float = 0.0, time_tol: float = 0.0) -> dict:
    """pytest's form of a baseline: ``resp`` against ``baseline`` (a
    recorded CSV's path, or another :class:`StepResponse` such as another
    model's under the same stimulus) within the tolerances of
    :func:`compare_traces`; an ``AssertionError`` names the first time out
    of the band and the largest deviation. Returns the comparison."""
    __tracebackhide__ = True
    out = {}
    for sig, y in resp.y.items():
        if isinstance(baseline, StepResponse):
            tb, yb, what = baseline.time, baseline.y[sig], f"response '{baseline.name}'"
        else:
            (tb, yb), what = read_trace(baseline, sig), Path(baseline).name
        c = out[sig] = compare_traces(resp.time, y, tb, yb, abs_tol=abs_tol, rel_tol=rel_tol,
                                      time_tol=time_tol)
        if not c["passed"]:
            raise AssertionError(f"'{resp.name}': {sig} leaves the band of {what} first at "
                                 f"t = {c['first_failure_s']:g} s; largest deviation "
                                 f"{c['max_deviation']:.3g} at {c['at_s']:g} s (abs_tol "
                                 f"{abs_tol:g}, rel_tol {rel_tol:g}, time_tol {time_tol:g} s)")
    return out if len(out) > 1 else next(iter(out.values()))


def accept_baselines(path, *, workers: int | None = None, pattern: str | None = None,
                     baselines_anywhere: bool = False) -> list:
    """Record (or refresh) the baseline files of a requirement file's tests:
    each test with ``[test.baseline] file`` is run and its trace written,
    all of them or none (staged, then put in place together). Returns
    ``(test name, file)`` pairs."""
    from toolbox.analysis.sweep import run_parallel
    from toolbox.files import stage_file, write_target
    from toolbox.runtime import held

    specs = [s for s in select(load_spec(path, baselines_anywhere=baselines_anywhere),
                               pattern, path)
             if s.baseline is not None and s.baseline.get("file")]
    if not specs:
        raise ConfigurationError(f"{path}: no test has a [test.baseline] file to record")
    results = run_parallel(_accept_one, specs, workers=workers, progress=False)
    for r in results:
        if r["error"]:
            raise ToolboxError(f"{path}: test '{r['spec'].name}': {r['error']}")
    targets = {}
    for r in results:
        f = r["spec"].baseline["file"]
        if f in targets:
            raise ToolboxError(f"{path}: tests '{targets[f][0]}' and '{r['spec'].name}' record "
                               f"the same baseline file '{f}': give each its own")
        targets[f] = (r["spec"].name, trace_text(r["response"].time, r["response"].y))
    staged = []
    try:
        for f, (_, text) in targets.items():
            staged.append((stage_file(f, text), write_target(f)))
        with held():                     # all of them in place, or none
            for tmp, f in staged:
                os.replace(tmp, f)
    except BaseException:
        for tmp, _ in staged:
            if tmp.exists():
                tmp.unlink()
        raise
    return [(name, Path(f)) for f, (name, _) in targets.items()]


def _accept_one(spec: TestSpec) -> dict:
    return _run_one(spec, accept=True)


# ------------------------------------------------------- requirement files
_LOOP_KEYS = {"name", "controller", "plant", "axis", "size", "variant", "duration", "require"}
_FMU_KEYS = {"name", "fmu", "input", "output", "size", "duration", "step", "start", "target",
             "require", "fmi", "step_time", "settle", "stimulus", "table", "compare_to",
             "compare_start", "baseline", "solver"}


@dataclass
class TestSpec:
    """One ``[[test]]`` of a requirement file."""

    __test__ = False            # not a pytest test class

    name: str
    kind: str                                  # "loop" or "fmu"
    args: dict = field(default_factory=dict)   # the keyword arguments of step_response
    require: dict = field(default_factory=dict)
    baseline: dict | None = None               # file, compare_to, tolerances


def spec_schema() -> dict:
    """The schemas of a requirement file's ``[[test]]`` tables: ``"loop"``
    (a quad-rotor loop: ``controller`` given) and ``"fmu"`` (a plain FMU:
    ``fmu`` given)."""
    from toolbox.analysis.studies import AXES, VARIANTS

    require = config.Table({k: config.Number(unit, default=config.OMIT,
                                             **({} if k.startswith("final_value") else
                                                {"min": 0}))
                            for k, (_, unit, _) in REQUIREMENTS.items()}, default=dict)
    common = {"name": config.Text(nonempty=True), "require": require}
    recorded = config.Table({
        "file": config.Text(nonempty=True, doc="a recorded trace (CSV)"),
        "abs_tol": config.Number(min=0, default=0.0),
        "rel_tol": config.Number(min=0, default=0.0),
        "time_tol": config.Number("s", min=0, default=0.0)}, default=config.OMIT)
    loop = config.Table({
        **common, "controller": config.Text(nonempty=True, doc="fuzzy, fuzzy_i, pid, lqr or "
                                            "PATH.fmu"),
        "plant": config.Text(nonempty=True, default="native"),
        "axis": config.Text(AXES, default="z"),
        "size": config.Number("m, rad for yaw", nonzero=True, min=-100, max=100, default=1.0),
        "variant": config.Text(tuple(VARIANTS), default="nominal"),
        "duration": config.Number("s", gt=0, max=600, default=15.0), "baseline": recorded})
    fmu = config.Table({
        **common, "fmu": config.Text(nonempty=True, doc="a path or example:NAME"),
        "input": config.Text(nonempty=True, default=None, doc="none: the free response"),
        "output": config.Text(nonempty=True),
        "size": config.Number(nonzero=True, default=1.0, doc="the step (a ramp: per s)"),
        "stimulus": config.Text(("step", "ramp", "table"), default="step"),
        "table": config.Text(nonempty=True, default=config.OMIT, doc="a CSV: time,NAME"),
        "step_time": config.Number("s", min=0, default=0.0),
        "settle": config.Number("s", min=0, default=0.0),
        "compare_to": config.Text(nonempty=True, default=config.OMIT, doc="another FMU "
                                  "(PATH.fmu, example:NAME) or a CasADi model "
                                  "(package.module:function) under the same stimulus"),
        "compare_start": config.Table(rest=config.Value(), default=config.OMIT),
        "baseline": config.Table({
            "file": config.Text(nonempty=True, default=None, doc="a recorded trace (CSV)"),
            "abs_tol": config.Number(min=0, default=0.0),
            "rel_tol": config.Number(min=0, default=0.0),
            "time_tol": config.Number("s", min=0, default=0.0)}, default=config.OMIT),
        "duration": config.Number("s", gt=0, default=15.0),
        "step": config.Number("s", gt=0, default=config.OMIT),
        "start": config.Table(rest=config.Value(), default=dict),
        "solver": config.Table(config.fmu_solver_fields(), default=config.OMIT),
        "target": config.Number(default=config.OMIT),
        "fmi": config.Number(integer=True, min=2, max=3, default=2)})
    loopfile = config.Table({
        **common, "loop": config.Text(nonempty=True, doc="a loop file, relative to this one"),
        "controller": config.Text(nonempty=True, doc="a controller of the loop file"),
        "variant": config.Text(nonempty=True, default="nominal"), "baseline": recorded})
    return {"loop": loop, "fmu": fmu, "loopfile": loopfile}


def load_spec(path, *, baselines_anywhere: bool = False) -> list[TestSpec]:
    """Read and check a requirement file (:mod:`toolbox.config`); every
    error names the file, the test and the key. A baseline ``file`` lies
    under the requirement file's folder (``--accept`` writes it) unless
    ``baselines_anywhere`` allows absolute paths and ``..``."""
    from toolbox.analysis.studies import CONTROLLERS

    p = Path(path)
    data = config.load(p, config.Table({"title": config.Text(default=""),
                                        "test": config.ListOf(config.Table(rest=config.Raw()),
                                                              min_len=1)}),
                       "requirement")
    schemas = spec_schema()
    out, seen = [], set()
    for i, t in enumerate(data["test"]):
        name = t.get("name")
        where = f"test '{name}'" if isinstance(name, str) and name.strip() else f"test[{i}]"
        kind = "fmu" if "fmu" in t else "loopfile" if "loop" in t else "loop"
        if kind == "loop" and "controller" not in t:
            raise config.ConfigError(p, where, problem="give 'controller' (a quad-rotor loop) or "
                                     "'fmu' (a plain FMU)")
        args = schemas[kind].check(t, str(p), where)
        if name in seen:
            raise config.ConfigError(p, f"{where}.name", "a name no other test has", "a "
                                     "name used twice")
        if any(unicodedata.category(ch) in ("Cc", "Cs") for ch in name):
            raise config.ConfigError(p, f"test[{i}].name", "a name without control characters "
                                     "(a report, a terminal and JUnit XML show it)",
                                     config.show(name))
        seen.add(name)
        req = args.pop("require")
        if kind == "loopfile":
            from toolbox.loops import load_loop

            f = (p.parent / args["loop"]).resolve()
            if not f.is_file():
                raise config.ConfigError(p, f"{where}.loop", "a loop file that exists (paths "
                                         "are relative to the requirement file)",
                                         config.show(args["loop"]))
            lp = load_loop(f)
            if args["controller"] not in lp.controllers:
                raise config.ConfigError(p, f"{where}.controller", "a controller of "
                                         f"{f.name}: one of " + ", ".join(lp.controllers),
                                         config.show(args["controller"]))
            args["loop"] = str(f)
        elif kind == "loop":
            args["controller"] = _choice_or_fmu(p, where, "controller", args["controller"],
                                                CONTROLLERS)
            args["plant"] = _choice_or_fmu(p, where, "plant", args["plant"], ("native", "fmu"))
        else:
            fmi = args.pop("fmi")
            args["fmu"] = _fmu_path(p, where, args["fmu"], fmi)
            if (args["stimulus"] == "table") != ("table" in args):
                raise config.ConfigError(p, f"{where}.table", "a table (a CSV of time and the "
                                         "input's values) exactly when stimulus = \"table\"",
                                         "a table without it" if "table" in args else "none")
            if "table" in args:
                f = (p.parent / args["table"]).resolve()
                try:
                    times, values = read_table(f)
                except ConfigurationError as exc:
                    raise config.ConfigError(p, f"{where}.table", given=config.show(
                        args["table"]), problem=str(exc)) from None
                args["table"] = (times.tolist(), values.tolist())
            baseline = _baseline(p, where, args, fmi, baselines_anywhere)
            if args["input"] is None and args["stimulus"] != "step":
                raise config.ConfigError(p, f"{where}.stimulus", "an input to drive (a free "
                                         "response has no stimulus)", config.show(
                                             args["stimulus"]))
            if "step" in args:
                n = args["duration"] / args["step"]
                if abs(n - round(n)) > 1e-9 * max(1.0, n):
                    raise config.ConfigError(p, f"{where}.duration", "a whole number of steps "
                                             f"of {args['step']:g} s", f"{args['duration']:g}")
        for key in req:
            try:
                _applicable(key, kind, args.get("axis", ""), where=where)
            except ConfigurationError as exc:
                raise config.ConfigError(p, f"{where}.require.{key}",
                                         problem=str(exc).split(": ", 1)[1]) from None
        if req.get("final_value_min", -math.inf) > req.get("final_value_max", math.inf):
            raise config.ConfigError(p, f"{where}.require", "final_value_min <= final_value_max",
                                     f"{req['final_value_min']:g} > {req['final_value_max']:g}")
        if kind != "fmu":
            baseline = _baseline(p, where, args, 2, baselines_anywhere)
        out.append(TestSpec(name, kind, args, req, baseline))
    return out


def _baseline(p, where, args, fmi: int, anywhere: bool = False) -> dict | None:
    """The baseline of a test (``[test.baseline]`` and ``compare_to``),
    checked; None when it has none."""
    b = args.pop("baseline", None)
    other = args.pop("compare_to", None)
    other_start = args.pop("compare_start", None)
    if other_start is not None and other is None:
        raise config.ConfigError(p, f"{where}.compare_start", "compare_to (the model these "
                                 "start values are for)", "none")
    if b is None and other is None:
        return None
    b = dict(b or {"file": None, "abs_tol": 0.0, "rel_tol": 0.0, "time_tol": 0.0})
    if (b["file"] is None) == (other is None):
        raise config.ConfigError(p, f"{where}.baseline", "either baseline.file (a recorded "
                                 "trace) or compare_to (another model), not both",
                                 "both" if other is not None else "neither")
    if b["file"] is not None:
        if not b["file"].endswith(".csv"):
            raise config.ConfigError(p, f"{where}.baseline.file", "a CSV file (PATH.csv, "
                                     "relative to the requirement file)", config.show(b["file"]))
        f = (p.parent / b["file"]).resolve()
        home = p.parent.resolve()
        if not anywhere and (Path(b["file"]).is_absolute() or not f.is_relative_to(home)):
            raise config.ConfigError(p, f"{where}.baseline.file", "a CSV file under the "
                                     f"requirement file's folder ({home}; `toolbox test "
                                     "--baselines-anywhere` allows absolute paths and '..')",
                                     config.show(b["file"]))
        b["file"] = str(f)
    if other is not None:
        if other.endswith(".fmu") or other.startswith("example:"):
            other = _fmu_path(p, where, other, fmi, key="compare_to")
            b["compare_to"] = {"fmu": other}
        elif ":" in other:
            b["compare_to"] = {"model": other}
        else:
            raise config.ConfigError(p, f"{where}.compare_to", "PATH.fmu, example:NAME or "
                                     "package.module:function (a CasADi model)",
                                     config.show(other))
        b["compare_to"]["start"] = dict(other_start if other_start is not None
                                        else args.get("start", {}))
    return b


def _choice_or_fmu(path, where, key, v, choices):
    if v.endswith(".fmu"):
        f = (Path(path).parent / v).resolve()
        if not f.is_file():
            raise config.ConfigError(path, f"{where}.{key}", "an FMU that exists (paths are "
                                     "relative to the requirement file)", config.show(v))
        return str(f)
    if v not in choices:
        raise config.ConfigError(path, f"{where}.{key}", "one of " + ", ".join(
            config.show(c) for c in choices) + " or PATH.fmu", config.show(v))
    return v


def _fmu_path(path, where, v, fmi, key: str = "fmu"):
    """A path relative to the file, or ``example:NAME`` (one of the
    toolbox's example FMUs, :data:`toolbox.fmi.examples.EXAMPLES` and
    ``STANDALONE``, built on first use)."""
    if v.startswith("example:"):
        from toolbox.fmi.examples import EXAMPLES, STANDALONE

        ex = v.split(":", 1)[1]
        if ex not in EXAMPLES and ex not in STANDALONE:
            raise config.ConfigError(path, f"{where}.{key}", "example:NAME with NAME one of "
                                     + ", ".join([*EXAMPLES, *STANDALONE]), config.show(v))
        if ex in STANDALONE and fmi not in STANDALONE[ex][1]:
            raise config.ConfigError(path, f"{where}.fmi", "an FMI version example "
                                     f"'{ex}' has: " + ", ".join(map(str, STANDALONE[ex][1])),
                                     str(fmi))
        return f"example:{ex}:{fmi}"
    f = (Path(path).parent / v).resolve()
    if not f.is_file():
        raise config.ConfigError(path, f"{where}.{key}", "an FMU that exists (paths are relative "
                                 "to the requirement file) or example:NAME", config.show(v))
    return str(f)


def _resolve_example(fmu: str) -> str:
    """``example:NAME:VERSION`` as a path (:func:`toolbox.fmi.examples.resolve_example`)."""
    from toolbox.fmi.examples import resolve_example

    return resolve_example(fmu)


def _run_one(spec: TestSpec, accept: bool = False) -> dict:
    """Run one test (in a worker process): the response and the verdicts
    (``accept``: a baseline file is being recorded, not checked)."""
    wall = _time.perf_counter()
    try:
        args = dict(spec.args)
        if "fmu" in args:
            args["fmu"] = _resolve_example(args["fmu"])
        resp = step_response(**args)
        verdicts = check(resp, spec.require)
        if spec.baseline is not None and not accept:
            verdicts += check_baseline(resp, spec.baseline, args)
        error = None if resp.status == "finished" else f"the run ended early: {resp.status}"
    except ToolboxError as exc:
        resp, verdicts, error = None, [], f"{type(exc).__name__}: {exc}"
    return {"spec": spec, "response": resp, "verdicts": verdicts, "error": error,
            "time_s": _time.perf_counter() - wall}


def select(specs: list[TestSpec], pattern: str | None, path="") -> list[TestSpec]:
    """The tests whose name contains ``pattern`` (case-insensitive; ``not
    X`` for the others, ``A or B`` for either); all of them for None. No
    match is an error listing the names."""
    if not pattern:
        return list(specs)

    def match(name: str, expr: str) -> bool:
        expr = expr.strip()
        if " or " in expr:
            return any(match(name, e) for e in expr.split(" or "))
        if " and " in expr:
            return all(match(name, e) for e in expr.split(" and "))
        if expr.startswith("not "):
            return not match(name, expr[4:])
        return expr.lower() in name.lower()

    chosen = [s for s in specs if match(s.name, pattern)]
    if not chosen:
        raise ConfigurationError(f"{path}: no test matches -k {pattern!r}; the tests are: "
                                 + "; ".join(s.name for s in specs))
    return chosen


def run_spec(path, *, workers: int | None = None, scheduler: str | None = None,
             progress: bool = False, pattern: str | None = None,
             baselines_anywhere: bool = False) -> list[dict]:
    """Run every test of a requirement file (those :func:`select` picks with
    ``pattern``), in parallel; one dict per test (``spec``, ``response``,
    ``verdicts``, ``error``, ``time_s``), in file order."""
    from toolbox.analysis.sweep import run_parallel

    specs = select(load_spec(path, baselines_anywhere=baselines_anywhere), pattern, path)
    return run_parallel(_run_one, specs, workers=workers, scheduler=scheduler,
                        progress=progress)


def passed(r: dict) -> bool:
    return r["error"] is None and all(v.passed for v in r["verdicts"])


# ----------------------------------------------------------------- reports
def table(results: list[dict]) -> str:
    """The terminal table: test, requirement, limit, measured, verdict."""
    rows = [("test", "requirement", "limit", "measured", "result")]
    for r in results:
        name = r["spec"].name
        if r["error"]:
            rows.append((name, "(run)", "", r["error"][:60], "ERROR"))
        for v in r["verdicts"]:
            rel = ">=" if v.requirement in _LOWER else "<="
            m = "not reached" if math.isnan(v.measured) else f"{v.measured:.4g}"
            limit = f"{rel} {v.limit:g}"
            if v.requirement == "baseline":      # the excess over the band, and the detail
                limit, m = "in band", v.detail.split("; ", 1)[-1][:70]
            rows.append((name, v.requirement + (f" ({v.where})" if v.where else ""),
                         limit, m, "pass" if v.passed else "FAIL"))
        if not r["verdicts"] and not r["error"]:
            rows.append((name, "(no requirement)", "", "", "pass"))
        for w in (r["response"].warnings if r["response"] is not None else ()):
            rows.append((name, "(warning)", "", w, "warn"))
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    errors = [f"  {r['spec'].name}: {r['error']}" for r in results if r["error"]
              and len(r["error"]) > 60]
    if errors:                             # the table cuts them: in full here
        lines += ["", "errors:", *errors]
    n_ok = sum(passed(r) for r in results)
    lines.append(f"\n{n_ok} passed, {len(results) - n_ok} failed")
    return "\n".join(lines) + "\n"


#: the characters XML 1.0 cannot hold (every C0 control but tab, newline, return; the
#: surrogates; U+FFFE, U+FFFF)
_XML_BAD = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")


def junit_xml(results: list[dict], suite: str) -> str:
    """JUnit XML: one testcase per test; a failure element per violated
    requirement with its measured value, an error element for a run that
    could not be measured."""
    import xml.etree.ElementTree as ET

    def x(text: str) -> str:
        """``text`` as XML 1.0 can hold it: a character it cannot (a control
        character from an FMU's log) as its escape."""
        return _XML_BAD.sub(lambda m: f"\\x{ord(m.group()):02x}", str(text))

    failures = sum(1 for r in results if not r["error"] and not passed(r))
    errors = sum(1 for r in results if r["error"])
    root = ET.Element("testsuites", tests=str(len(results)), failures=str(failures),
                      errors=str(errors))
    ts = ET.SubElement(root, "testsuite", name=x(suite), tests=str(len(results)),
                       failures=str(failures), errors=str(errors),
                       time=f"{sum(r['time_s'] for r in results):.3f}")
    for r in results:
        tc = ET.SubElement(ts, "testcase", classname=x(suite), name=x(r["spec"].name),
                           time=f"{r['time_s']:.3f}")
        if r["error"]:
            ET.SubElement(tc, "error", message=x(r["error"][:500]),
                          type="run").text = x(r["error"])
        for v in r["verdicts"]:
            if not v.passed:
                ET.SubElement(tc, "failure", message=x(v.describe()),
                              type="requirement").text = x(v.describe())
        props = ET.SubElement(tc, "properties")
        for v in r["verdicts"]:
            ET.SubElement(props, "property", name=v.requirement,
                          value="nan" if math.isnan(v.measured) else repr(v.measured))
            ET.SubElement(props, "property", name=f"{v.requirement}.limit", value=repr(v.limit))
        resp = r["response"]
        if resp is not None:               # every measured figure, by signal
            for sig, m in resp.metrics.items():
                for k, val in m.items():
                    if isinstance(val, float):
                        ET.SubElement(props, "property", name=x(f"{sig}.{k}"),
                                      value="nan" if math.isnan(val) else repr(val))
            for w in resp.warnings:
                ET.SubElement(props, "property", name="warning", value=x(w))
            if resp.warnings:
                ET.SubElement(tc, "system-out").text = x("\n".join(
                    f"warning: {w}" for w in resp.warnings))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, "unicode") + "\n"


def summary(results: list[dict], path) -> dict:
    """The figures of a run as a JSON-able dict (no wall-clock times)."""
    tests = []
    for r in results:
        s, resp = r["spec"], r["response"]
        tests.append({"name": s.name, "kind": s.kind, "passed": passed(r), "error": r["error"],
                      "setup": {k: v for k, v in s.args.items() if k != "name"},
                      "requirements": [asdict(v) for v in r["verdicts"]],
                      "metrics": resp.metrics if resp is not None else None,
                      "warnings": resp.warnings if resp is not None else [],
                      "period_s": resp.period_s if resp is not None else None,
                      "peak_tilt_rad": resp.peak_tilt_rad if resp is not None else None,
                      "time_in_saturation_s": resp.saturation_s if resp is not None else None})
    return json_safe({"file": str(path), "passed": sum(t["passed"] for t in tests),
                  "failed": sum(not t["passed"] for t in tests), "tests": tests})


def table_md(results: list[dict]) -> str:
    """The verdicts as a Markdown table (the report page's): each test's
    requirement, limit, measured value and verdict."""
    rows = ["| test | requirement | limit | measured | verdict |", "|---|---|---|---|---|"]

    def cell(text) -> str:
        return str(text).replace("|", "/").replace("\n", " ")

    for r in results:
        name = cell(r["spec"].name)
        if r["error"]:
            rows.append(f"| {name} | (run) | | {cell(r['error'][:200])} | ERROR |")
        for v in r["verdicts"]:
            rel = ">=" if v.requirement in _LOWER else "<="
            limit = "in band" if v.requirement == "baseline" else f"{rel} {v.limit:g}"
            measured = cell(v.detail) if v.requirement == "baseline" else (
                "not reached" if math.isnan(v.measured) else f"{v.measured:.4g}")
            where = f" ({cell(v.where)})" if v.where else ""
            rows.append(f"| {name} | {v.requirement}{where} | {limit} | {measured} | "
                        f"{'pass' if v.passed else 'FAIL'} |")
        if not r["verdicts"] and not r["error"]:
            rows.append(f"| {name} | (no requirement) | | | pass |")
    n_ok = sum(passed(r) for r in results)
    return "\n".join([f"# {n_ok} passed, {len(results) - n_ok} failed", ""] + rows) + "\n"


def write_outputs(results: list[dict], spec_path, out, junit=None) -> Path:
    """``summary.json``, one CSV and one plot per test, written as a whole
    (:func:`toolbox.report.output_folder`); with ``junit`` (a path), the
    JUnit XML put in place together with the folder."""
    from toolbox.report import output_folder, write_json

    out = Path(out)
    companions = {junit: junit_xml(results, Path(spec_path).stem)} if junit else None
    with output_folder(out, companions) as folder:
        (folder / "responses").mkdir()
        (folder / "plots").mkdir()
        for k, r in enumerate(results):
            resp = r["response"]
            if resp is None:
                continue
            stem = f"{k:02d}_" + "".join(c if c.isalnum() else "_" for c in r["spec"].name)[:60]
            cols = ["time"] + list(resp.y)
            data = np.column_stack([resp.time] + [resp.y[s] for s in resp.y])
            lines = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in data]
            (folder / "responses" / f"{stem}.csv").write_text("\n".join(lines) + "\n")
            _plot(resp, r["spec"].require, folder / "plots" / f"{stem}.png")
        (folder / "table.md").write_text(table_md(results))
        write_json(folder / "summary.json", summary(results, spec_path))
    return out


def _plot(resp: StepResponse, require: dict, path: Path) -> None:
    """The response's figure (:func:`response_figure`) written to ``path``."""
    from toolbox.report import save

    save(response_figure(resp, require), path)


def response_figure(resp: StepResponse, require: dict | None = None):
    """The response with the requirement bounds drawn: target, overshoot
    line, settling band, rise and settling limits, a baseline's band."""
    from matplotlib.figure import Figure

    require = require or {}

    fig = Figure(figsize=(7, 3.6))
    ax = fig.add_subplot()
    for s, b in (resp.baseline or {}).items():
        lower, upper = np.asarray(b["lower"], float), np.asarray(b["upper"], float)
        mid = 0.5 * (lower + upper)
        # the band at least a visible width (a tolerance of 1e-9 is a line otherwise)
        span = max(float(np.ptp(resp.y[s])), 1e-12)
        half = np.maximum(0.5 * (upper - lower), 0.004 * span)
        ax.fill_between(resp.time, mid - half, mid + half, color="0.55", alpha=0.4, lw=0,
                        label=f"baseline band of {s} ({b['of']})")
        ax.plot(resp.time, mid, color="0.3", lw=0.8, ls="--", label=f"baseline of {s}")
        out = np.flatnonzero((resp.y[s] > upper) | (resp.y[s] < lower) |
                             ~np.isfinite(resp.y[s]))
        if out.size:                        # the first time out of the band, marked
            k = int(out[0])
            ax.plot([resp.time[k]], [resp.y[s][k] if np.isfinite(resp.y[s][k]) else mid[k]],
                    "x", color="red", ms=9, mew=2,
                    label=f"first out of the band, t = {resp.time[k]:g} s")
    for s, y in resp.y.items():
        y0, goal = resp.initial[s], resp.target[s]
        line, = ax.plot(resp.time, y, label=s)
        c = line.get_color()
        ax.axhline(goal, color=c, lw=0.8, ls=":")
        band = 0.02 * abs(goal - y0)
        ax.axhspan(goal - band, goal + band, color=c, alpha=0.12)
        if "overshoot_max_pct" in require:
            ax.axhline(goal + np.sign(goal - y0) * require["overshoot_max_pct"] / 100 *
                       abs(goal - y0), color=c, lw=0.8, ls="--")
        m = resp.metrics.get(s, {})
        for key, style in (("settling_to_target_s", "-."), ("rise_to_target_s", ":")):
            if key in m and not math.isnan(m[key]):       # counted from the step
                ax.axvline(resp.step_time + m[key], color=c, lw=0.7, ls=style)
    for key, color in (("settling_max_s", "red"), ("rise_max_s", "orange")):
        if key in require:
            ax.axvline(resp.step_time + require[key], color=color, lw=1.2,
                       label=f"{key} {require[key]:g} s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"response [{resp.unit}]" if resp.unit else "response")
    ax.set_title(f"{resp.name}\n2 % band; dashed: overshoot limit; dash-dot: settling; "
                 "dotted: rise", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
