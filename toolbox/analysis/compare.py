"""Step studies and comparisons: one engine for every plant.

A comparison is a list of runs, each a loop (a loop file, or one built in
memory such as a quad-rotor case: :func:`toolbox.analysis.studies.case_loop`),
one of its controllers and a variant, flown by
:func:`toolbox.analysis.loop_studies.run_loop` in parallel. :func:`compare`
writes one set of outputs for all of them:

- ``summary.json``: every run's figures (:meth:`LoopRun.summary`) with its
  ``label``, ``step`` and ``outcome`` (:data:`OUTCOMES`), and the runs by
  outcome;
- ``table.md``: one row per run and controlled output (:func:`table`);
- ``runs/<label>.csv``: the outputs and commands of each run against time;
- ``steps[_<step>][_<variant>].png``: the runs of one step under one
  variant, and ``figures.png``: settling time and overshoot of each
  controller under every variant of the step that ran under several;
- ``timing.json``: the wall-clock times.

A figure that fails is named in ``figures_failed`` and costs no data.
:func:`loop_compare_study` compares a loop file's controllers under its
variants; :func:`toolbox.analysis.studies.compare_study` the quad-rotor's
cases, through the same :func:`compare`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from toolbox.analysis.loop_studies import LoopRun, _chosen, _csv, loop_figure, run_loop
from toolbox.analysis.sweep import run_parallel
from toolbox.errors import ToolboxError
from toolbox.loops import Loop, load_loop
from toolbox.report import output_folder, save, subplots, write_json

__all__ = ["OUTCOMES", "TUMBLE_RAD", "CompareItem", "Comparison", "outcome", "compare",
           "loop_compare_study", "loop_step_study", "write_step", "table", "colours", "file_stems"]

#: a vehicle whose roll or pitch passed this has tipped over (rad)
TUMBLE_RAD = math.pi / 2
#: what became of a run, best first (:func:`outcome`)
OUTCOMES = ("settled", "saturated", "not settled", "tumbled", "diverged")
#: overshoot bars are drawn up to this (%); a larger value is written on its bar
OVERSHOOT_CAP = 100.0


def outcome(run: dict) -> str:
    """What became of a run (its :meth:`LoopRun.summary`), worst first:
    ``diverged`` (the run stopped, or an output left the step's range),
    ``tumbled`` (a vehicle's roll or pitch beyond pi/2: the quad-rotor's
    ``peak_tilt_rad``), ``not settled`` (an output never entered its band
    for good), ``saturated`` (settled, with an input at its limit for a
    while) or ``settled``."""
    figures, common = run["figures"], run.get("common", {})
    if run["status"] != "finished" or any(m["diverged"] for m in figures.values()):
        return "diverged"
    if common.get("peak_tilt_rad", 0.0) > TUMBLE_RAD:
        return "tumbled"
    if any(math.isnan(m["settling_to_target_s"]) for m in figures.values()):
        return "not settled"
    at_limit = sum(run.get("saturation_s", {}).values()) + common.get("time_in_saturation_s", 0.0)
    return "saturated" if at_limit > 0 else "settled"


class CompareItem(NamedTuple):
    """One run of a comparison: a loop (a loop file's path or a
    :class:`~toolbox.loops.Loop`), one of its controllers, a variant (None:
    nominal; the index of one of the loop's; or a variant table), the step
    it makes (a label; "" where every run makes the loop's one step), the
    run's label (default ``controller[_step]_variant``) and the controller
    as tables show it (default its name in the loop: ``pid (tuned)`` tells
    the quad-rotor's tuned PID from its PID, both ``pid`` in their loops)."""

    loop: str | Loop
    controller: str
    variant: int | dict | None = None
    step: str = ""
    label: str = ""
    name: str = ""


@dataclass(frozen=True)
class Comparison:
    """A comparison (:func:`compare`): the runs in the order asked (without
    the master's results), their rows of ``summary.json`` (label, step,
    outcome, figures), the labels by outcome, the wall-clock time (s) and
    the figures that failed."""

    title: str
    variants: dict
    runs: list
    rows: list
    outcomes: dict
    wall_time_s: float
    figures_failed: list = field(default_factory=list)
    about: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """What ``summary.json`` holds."""
        return {**self.about, "title": self.title, "variants": self.variants, "runs": self.rows,
                "outcomes": self.outcomes, "figures_failed": self.figures_failed}

    def _repr_html_(self) -> str:
        """Jupyter shows a comparison as its table."""
        from toolbox.report_html import markdown_to_html

        return markdown_to_html(table(self.rows))


def _task(item: CompareItem) -> LoopRun:
    r = run_loop(item.loop, item.controller, item.variant)
    return replace(r, controller=item.name or r.controller, result=None)   # not sent back


def _label(item: CompareItem, run: LoopRun) -> str:
    return item.label or "_".join(p for p in (run.controller, item.step, run.variant) if p)


def compare(items, out, *, title: str, variants: dict | None = None, about: dict | None = None,
            workers: int | None = None, progress=True, scheduler: str | None = None) -> Comparison:
    """Fly every :class:`CompareItem` (in parallel: :func:`toolbox.analysis.sweep.run_parallel`)
    and write the comparison's outputs (the module's docstring) to ``out``;
    ``variants``: what each variant changes, by name; ``about``: what
    ``summary.json`` says first (the loop file, the controllers)."""
    items = [CompareItem(*i) for i in items]
    if not items:
        raise ToolboxError("a comparison of no runs: give at least one (loop, controller)")
    wall = time.perf_counter()
    runs = run_parallel(_task, items, workers=workers, progress=progress, scheduler=scheduler)
    wall = time.perf_counter() - wall
    labels = [_label(i, r) for i, r in zip(items, runs)]
    rows = []
    for i, r, label in zip(items, runs, labels):
        s = r.summary()
        rows.append({"label": label, "step": i.step, "outcome": outcome(s), **s})
    outcomes = {o: [row["label"] for row in rows if row["outcome"] == o] for o in OUTCOMES}
    names = dict.fromkeys(["nominal"] + [r.variant for r in runs])
    given = variants or {}
    result = Comparison(title, {v: given.get(v, "") for v in names}, runs, rows,
                        {o: v for o, v in outcomes.items() if v}, wall, [], dict(about or {}))
    with output_folder(out) as folder:
        (folder / "runs").mkdir()
        for r, stem in zip(runs, file_stems(labels)):
            _csv(folder / "runs" / f"{stem}.csv", r)
        (folder / "table.md").write_text(table(rows))
        write_json(folder / "timing.json", {"wall_time_s": wall,
                                            "runs": {row["label"]: r.wall_s for row, r in zip(rows, runs)}})
        failed = []
        for name, draw in _figures(folder, items, result):
            try:
                draw()
            except Exception as exc:      # a figure is not worth the runs: keep the data
                failed.append(f"{name}: {type(exc).__name__}: {exc}")
        result = replace(result, figures_failed=failed)
        write_json(folder / "summary.json", result.summary())
    return result


def _figures(folder: Path, items: list, result: Comparison):
    """``(file name, draw)`` of every figure of a comparison: one per step and
    variant, and the chart of the variants."""
    loops: dict = {}

    def loop_of(item):
        key = item.loop if isinstance(item.loop, str) else id(item.loop)
        if key not in loops:
            loops[key] = load_loop(item.loop) if isinstance(item.loop, str) else item.loop
        return loops[key]

    groups: dict = {}
    for item, run in zip(items, result.runs):
        groups.setdefault((item.step, run.variant), []).append((item, run))
    several = len({step for step, _ in groups}) > 1
    keys = list(groups)
    stems = file_stems(["_".join(["steps"] + ([step] if several and step else [])
                                 + ([v] if v != "nominal" else [])) for step, v in keys])
    for (step, variant), stem in zip(keys, stems):
        group = groups[step, variant]
        heading = f"{result.title}: " + (f"step {step}, " if several and step else "") + variant
        yield f"{stem}.png", (lambda group=group, stem=stem, heading=heading: save(
            loop_figure([r for _, r in group], heading, loop_of(group[0][0])),
            folder / f"{stem}.png"))
    by_step: dict = {}
    for step, variant in keys:
        by_step.setdefault(step, []).append(variant)
    step = max(by_step, key=lambda s: len(by_step[s]))
    if len(by_step[step]) > 1:
        rows = [row for row in result.rows if row["step"] == step]
        stop = max(float(r.time[-1]) for r in result.runs if len(r.time))
        yield "figures.png", lambda: _chart(folder / "figures.png", rows, stop,
                                            f"{result.title}" + (f", step {step}" if step else ""))


def loop_compare_study(loop_file, out, *, workers: int | None = None, progress=True,
                       scheduler: str | None = None, controllers=None) -> Comparison:
    """Every controller of the loop file under the nominal plant and every
    variant (:func:`compare`)."""
    loop = load_loop(loop_file)
    names = _chosen(loop, controllers)
    # a worker elsewhere (Dask) finds the file by its full path
    path = str(Path(loop_file).resolve())
    items = [CompareItem(path, c, v) for v in [None, *range(len(loop.variants))] for c in names]
    about = {"loop_file": str(loop_file),
             "controllers": {c: loop.controllers[c]["kind"] for c in names}}
    return compare(items, out, title=loop.title, about=about, workers=workers,
                   progress=progress, scheduler=scheduler,
                   variants={v["name"]: _what(v) for v in loop.variants})


def _what(v: dict) -> str:
    """What a loop file's variant changes, in words: the model's variant's
    own words where it names one, else its parameters."""
    if v.get("variant") is not None:
        return v["variant"].doc
    return ", ".join(f"{k} = {x:g}" for k, x in (v.get("parameters") or {}).items())


def write_step(out, run: LoopRun, loop: Loop, title: str, about: dict | None = None) -> dict:
    """A step study's outputs: ``summary.json`` (``about``, then the run's
    figures and outcome), ``response.csv``, ``step.png``, ``table.md`` and
    ``timing.json`` (the run's wall-clock time)."""
    s = run.summary()
    summary = {**(about or {}), **s, "outcome": outcome(s)}
    with output_folder(out) as folder:
        _csv(folder / "response.csv", run)
        save(loop_figure([run], title, loop), folder / "step.png")
        (folder / "table.md").write_text(table([summary]))
        write_json(folder / "timing.json", {"wall_time_s": run.wall_s})
        write_json(folder / "summary.json", summary)
    return summary


def loop_step_study(loop_file, out, controller: str | None = None) -> dict:
    """The step of the loop file with one controller (the first of the file
    by default): :func:`write_step`'s outputs."""
    loop = load_loop(loop_file)
    controller = controller or next(iter(loop.controllers))
    r = run_loop(loop, controller)
    return write_step(out, r, loop, f"{loop.title}: step of {', '.join(loop.outputs)}",
                      {"loop_file": str(loop_file)})


def file_stems(labels: list[str]) -> list[str]:
    """A file name stem per label (letters, digits, ``-`` and ``+`` kept, the
    rest ``_``: ``pid_xyz_10_mass+30%`` gives ``pid_xyz_10_mass+30_``),
    distinct even where two labels sanitise alike ("v 1", "v_1": ``v_1``,
    ``v_1_2``)."""
    out, used = [], set()
    for label in labels:
        base = "".join(ch if ch.isalnum() or ch in "-+" else "_" for ch in label)[:80] or "_"
        stem, n = base, 1
        while stem.lower() in used:            # case-insensitive file systems too
            n += 1
            stem = f"{base}_{n}"
        used.add(stem.lower())
        out.append(stem)
    return out


def _num(v, f: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, f)


def _status(r: dict, m: dict) -> str:
    """The status of one output of a run: the run's outcome, but ``not
    settled`` only for an output that did not settle, and a fuzzy
    controller's time at the edge of its universes."""
    run = r.get("outcome") or outcome(r)
    if run in ("diverged", "tumbled") or m["diverged"]:
        status = "diverged" if m["diverged"] else run
    elif math.isnan(m["settling_to_target_s"]):
        status = "not settled"
    else:
        status = "saturated" if run == "saturated" else "settled"
    at_edge = sum(r.get("universe_edge_s", {}).values())
    if at_edge > 0:              # a fuzzy controller outside the universe it was scaled to
        status += f", fuzzy inputs at their universe's edge {at_edge:.3g} s"
    return status


def table(runs: list[dict]) -> str:
    """One row per run (its :meth:`LoopRun.summary`, with ``step`` and
    ``outcome`` where a comparison gives them) and controlled output; a run
    that diverged or never settled says so instead of showing figures that
    would mislead. The figures against the target first, then
    python-control's ``step_info`` ones by its names (against the final
    value), then a built-in model's own figures. A ``step`` column where the
    runs make more than one step."""
    extra = list(dict.fromkeys(k for r in runs for k in r.get("common", {})))
    steps = len({r.get("step", "") for r in runs}) > 1
    head = ["controller"] + (["step"] if steps else []) + [
        "variant", "output", "status", "rise to target [s]", "settling to target [s]",
        "overshoot of target [%]", "final value", "steady-state error", "IAE", "Overshoot [%]",
        "SettlingTime [s]", *extra]
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        for o, m in r["figures"].items():
            info = m.get("step_info", {})
            cells = [r["controller"]] + ([r.get("step", "")] if steps else []) + [
                r["variant"], o, _status(r, m), _num(m["rise_to_target_s"], ".3f"),
                _num(m["settling_to_target_s"], ".3f"),
                _num(m["overshoot_of_target_percent"], ".2f"), _num(m.get("final_value"), ".5g"),
                _num(m["steady_state_error"], ".3g"), _num(m["iae"], ".4g"),
                _num(info.get("Overshoot"), ".2f"), _num(info.get("SettlingTime"), ".3f"),
                *(_num(r.get("common", {}).get(k), ".4g") for k in extra)]
            rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def _base(name: str) -> str:
    """The controller a table name is a variant of: ``pid (tuned)``, ``pid [file]``: ``pid``."""
    return name.split(" (")[0].split(" [")[0]


def colours(names) -> dict:
    """One colour per controller across a study's figures; a tuned or other
    gain file's variant of it (``pid (tuned)``, ``pid [file]``) a lighter shade."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgb

    names = list(dict.fromkeys(names))
    base = list(dict.fromkeys(_base(n) for n in names))
    cmap = colormaps["tab10"]
    out = {}
    for n in names:
        rgb = np.array(to_rgb(cmap(base.index(_base(n)) % 10)))
        out[n] = tuple(rgb if n == _base(n) else 0.55 * rgb + 0.45)
    return out


def _chart(path: Path, rows: list[dict], stop: float, title: str) -> None:
    """Settling time and overshoot of each controller under each variant
    (the worst output of each run): an unsettled run is a hatched bar to the
    top marked with its outcome, an overshoot beyond the cap a hatched bar
    at the cap with its value."""
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    names = list(dict.fromkeys(r["controller"] for r in rows))
    col = colours(names)
    fig, axes = subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(names)
    for i, c in enumerate(names):
        x = np.arange(len(variants)) + (i - (len(names) - 1) / 2) * width
        for j, v in enumerate(variants):
            r = next((r for r in rows if r["controller"] == c and r["variant"] == v), None)
            if r is None:
                continue
            ts = [f["settling_to_target_s"] for f in r["figures"].values()]
            os_ = [f["overshoot_of_target_percent"] for f in r["figures"].values()]
            label = c if j == 0 else None
            if any(math.isnan(t) for t in ts) or r["outcome"] in ("diverged", "tumbled"):
                axes[0].bar(x[j], stop, width, color=col[c], alpha=0.35, hatch="//",
                            edgecolor=col[c], label=label)
                axes[0].text(x[j], stop, r["outcome"], ha="center", va="bottom", fontsize=6,
                             rotation=90)
            else:
                axes[0].bar(x[j], max(ts), width, color=col[c], label=label)
            if any(math.isnan(o) for o in os_):
                axes[1].text(x[j], 0, "-", ha="center", va="bottom", fontsize=7)
                continue
            o = max(os_)
            if o > OVERSHOOT_CAP:
                axes[1].bar(x[j], OVERSHOOT_CAP, width, color=col[c], hatch="xx",
                            edgecolor="k", lw=0.3, label=label)
                axes[1].text(x[j], OVERSHOOT_CAP, f"{o:.0f}", ha="center", va="bottom",
                             fontsize=5, rotation=90)
            else:
                axes[1].bar(x[j], o, width, color=col[c], label=label)
    axes[0].axhline(stop, color="k", lw=0.6, ls=":")
    axes[0].set_ylim(0, stop * 1.35)
    axes[1].set_ylim(0, OVERSHOOT_CAP * 1.25)
    for ax, name in zip(axes, (f"settling time [s]; hatched: not settled by {stop:g} s",
                               f"overshoot [%]; hatched: beyond {OVERSHOOT_CAP:g} %, value "
                               "written")):
        ax.set_xticks(np.arange(len(variants)), variants, rotation=35, ha="right", fontsize=7)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"{title}: the worst output of each run, under each variant", fontsize=9)
    fig.tight_layout()
    save(fig, path)
