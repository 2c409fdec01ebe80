"""Reports of a requirement file's run: the table, JUnit XML, ``summary.json``, the
markdown table and the figures, written as a whole."""
from __future__ import annotations

import math
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from toolbox.report import json_safe
from toolbox.testing.specs import passed
from toolbox.testing.verdicts import _LOWER, StepResponse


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
