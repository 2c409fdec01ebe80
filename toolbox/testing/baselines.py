"""Baselines: a response compared with a recorded trace or another model, within
absolute, relative and time tolerances; recorded traces written and read back."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from toolbox.errors import ConfigurationError
from toolbox.testing.runs import _read_bounded, _resolve_example, step_response
from toolbox.testing.verdicts import StepResponse, Verdict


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
