"""The runs of a step-response test: a loop (a loop file, or the quad-rotor with any
controller and plant) or a plain FMU, with its stimulus, as a :class:`StepResponse`."""
from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from toolbox.errors import ConfigurationError
from toolbox.testing.verdicts import StepResponse


def step_response(*, controller: str | None = None, plant: str = "native", axis: str = "z",
                  size: float = 1.0, variant: str = "nominal", duration: float = 15.0,
                  fmu: str | None = None, input: str | None = None, output: str | None = None,
                  step: float | None = None, start: Mapping[str, Any] | None = None,
                  target: float | None = None, name: str = "step",
                  loop: str | Mapping | None = None, step_time: float = 0.0,
                  settle: float = 0.0,
                  stimulus: str = "step", table=None, model: str | None = None,
                  solver: Mapping[str, Any] | None = None) -> StepResponse:
    """Run one step and measure it.

    Either a loop file's step (``loop``: its path, or ``{"table", "path",
    "key"}``, its tables embedded in the file ``path`` as ``key``;
    ``controller`` one of its controllers, ``variant`` one of its variants),
    a quad-rotor loop (``controller``: ``fuzzy``, ``pid``, ``lqr`` or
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
    from toolbox.loops import embedded_loop, load_loop

    lp = embedded_loop(loop["table"], loop["path"], loop["key"]) if isinstance(loop, dict) \
        else load_loop(loop)
    loop = lp.path if not isinstance(loop, dict) else f"{loop['path']}: {loop['key']}"
    names = [v["name"] for v in lp.variants]
    if variant not in ("nominal", *names):
        raise ConfigurationError(f"{loop}: no variant '{variant}'; it has nominal"
                                 + "".join(f", {n}" for n in names))
    return _run_step(name, "loopfile", lp, controller,
                     None if variant == "nominal" else names.index(variant))


def _loop_step(name, controller, plant, axis, size, variant, duration):
    """The quad-rotor's short form (controller, plant, axis, size, variant):
    its case's loop (:func:`toolbox.analysis.studies.case_item`), run as a
    loop file's step is; the responses at 100 Hz, as its baselines were
    recorded, the yaw step's output named ``yaw``."""
    from toolbox.analysis.studies import Case, case_item

    item = case_item(Case(controller, axis, float(size), variant, stop=float(duration),
                          plant=plant))
    return _run_step(name, "loop", item.loop, item.controller, item.variant, period=0.01,
                     rename={"psi": "yaw"}, unit="rad" if axis == "yaw" else "m", axis=axis)


def _run_step(name, kind, lp, controller, variant, *, period: float | None = None, rename=None,
              unit: str = "", axis: str = ""):
    """The :class:`StepResponse` of one run of a loop
    (:func:`toolbox.analysis.loop_studies.run_loop`): its samples every
    ``period`` s (None: all), the outputs renamed by ``rename``; a built-in model's own
    figures where it has them (the quad-rotor's tilt and rotor saturation),
    else the time at the input limits."""
    from toolbox.analysis.loop_studies import run_loop

    r = run_loop(lp, controller, variant)
    r = r.sampled(period) if period else r
    rename = rename or {}

    def named(d):
        return {rename.get(k, k): v for k, v in d.items()}

    sat = r.common.get("time_in_saturation_s", sum(r.saturation_s.values()))
    resp = StepResponse(name, kind, r.time, named(r.y),
                        named(r.start), named(r.targets), named(r.figures),
                        peak_tilt_rad=r.common.get("peak_tilt_rad"), saturation_s=sat,
                        status=r.status, unit=unit, axis=axis)
    if r.diverged and r.status == "finished":     # an output left the step's range
        resp.status = "diverged"
    return resp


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


MAX_TRACE_BYTES = 256 * 1024 * 1024


def _read_bounded(path: Path, what: str) -> str:
    """The text of ``path``, a regular file of at most :data:`MAX_TRACE_BYTES`."""
    from toolbox.files import read_bounded

    try:
        return read_bounded(path, what, MAX_TRACE_BYTES).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigurationError(f"{what} '{path}' is not UTF-8 text ({exc.reason} at byte "
                                 f"{exc.start})") from None


def _resolve_example(fmu: str) -> str:
    """``example:NAME:VERSION`` as a path (:func:`toolbox.fmi.examples.resolve_example`)."""
    from toolbox.fmi.examples import resolve_example

    return resolve_example(fmu)
