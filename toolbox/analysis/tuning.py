"""Tuning every controller on one objective (``toolbox tune``).

The comparison study compares controllers designed by three different
rules; this module gives them the same objective instead, read from a TOML
file (``studies/tune.toml`` by default): over a set of runs (steps under
robustness variants, :class:`toolbox.analysis.studies.Case`), a weighted sum
of the ITAE of the normalised error and the control effort, plus penalties
for overshoot, peak tilt and time in saturation beyond their limits. Each
controller's design parameters (PID bandwidths, LQR weights, the fuzzy
modules' scalings per group, ``ti_vel``) are searched between bounds in the
log of their values.

Why derivative-free (SciPy's Nelder-Mead): the objective is a simulation of
the non-linear loop with saturations, limits, the fuzzy controller's span
logic (a switch on the reference) and clamped integrators, scored by
settling-type penalties that switch on and off; its gradient exists almost
everywhere but jumps, and a gradient method needs a differentiated 15 s
simulation of every run (15,000 RK4 steps through CasADi's adjoint) to get
it. A few dozen simulations per controller of a derivative-free simplex,
run in parallel across the objective's runs, cost less and cannot be misled
by a kink. Every evaluation is printed (the optimiser's progress) and kept
in ``summary.json`` and ``progress.png``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from toolbox import config
from toolbox.analysis.loop_studies import LoopRun
from toolbox.analysis.objective import LIMITED, RunRecord, Weights, run_terms
from toolbox.analysis.search import Search, minimise, reporter
from toolbox.analysis.studies import AXES, CONTROLLERS, VARIANTS, Case, case_run
from toolbox.control import controller_kind
from toolbox.errors import ToolboxError
from toolbox.files import atomic_write
from toolbox.report import output_folder, save, subplots, write_summary

__all__ = ["Objective", "load_objective", "default_objective", "start_values", "design_box",
           "DesignSearch", "design_search", "run_cost",
           "margin_cost", "plant_margins", "evaluate", "tune"]


def default_objective() -> Path:
    """``studies/tune.toml`` (:func:`toolbox.resources.studies_dir`)."""
    from toolbox.resources import studies_dir

    return studies_dir() / "tune.toml"


@dataclass(frozen=True)
class Objective:
    """The objective of :func:`tune` (the keys of ``studies/tune.toml``)."""

    runs: tuple                 # ((axis, size, variant), ...)
    stop: float = 15.0          # s
    itae_weight: float = 1.0    # 1/s2
    effort_weight: float = 1.0  # 1/(N2 s)
    penalty_weight: float = 50.0
    failure_cost: float = 1000.0
    limits: tuple = (("overshoot_of_target_percent", 5.0), ("peak_tilt_rad", 0.4),
                     ("time_in_saturation_s", 0.5))
    parameters: tuple = ()      # ((controller, ((name, lower, upper), ...)), ...)
    method: str = "Nelder-Mead"
    max_evaluations: int = 60
    initial_step: float = 0.3
    path: str = ""

    def weights(self) -> Weights:
        """The weights of the one objective (:mod:`toolbox.analysis.objective`)."""
        return Weights(itae_weight=self.itae_weight, effort_weight=self.effort_weight,
                       penalty_weight=self.penalty_weight, failure_cost=self.failure_cost,
                       limits=tuple((k, v) for k, v in self.limits if k in LIMITED))

    def bounds(self, controller: str) -> tuple:
        for c, b in self.parameters:
            if c == controller:
                return b
        raise ToolboxError(f"objective '{self.path}' has no [parameters.{controller}] table: "
                           "add one with the parameters to tune and their bounds")


#: lower limits, on the loops broken at the plant inputs u1..u4 at hover
_MARGINS = ("min_gain_margin", "min_phase_margin_deg")


_LIMIT_UNITS = {"overshoot_of_target_percent": "%", "peak_tilt_rad": "rad", "time_in_saturation_s": "s",
                "min_gain_margin": "1", "min_phase_margin_deg": "deg"}


def objective_schema() -> config.Table:
    """The schema of an objective file (``studies/tune.toml``)."""
    weight = dict(min=0, default=config.OMIT)
    run = config.Table({"axis": config.Text(AXES, default="xyz"),
                        "size": config.Number("m (rad for yaw)", gt=0, default=1.0),
                        "variant": config.Text(tuple(VARIANTS), default="nominal")})
    bound = config.Vector(2, item=config.Number(gt=0))
    return config.Table({
        "objective": config.Table({
            "stop": config.Number("s", gt=0, max=600, default=config.OMIT),
            "itae_weight": config.Number("1/s2", **weight),
            "effort_weight": config.Number("1/(N2 s)", **weight),
            "penalty_weight": config.Number(**weight),
            "failure_cost": config.Number(**weight),
            "run": config.ListOf(run, min_len=1)}),
        "limits": config.Table({k: config.Number(u, gt=0, default=config.OMIT)
                                for k, u in _LIMIT_UNITS.items()}, default=dict),
        "optimiser": config.Table({
            "method": config.Text(("Nelder-Mead", "Powell"), default=config.OMIT),
            "max_evaluations": config.Number(integer=True, min=1, default=config.OMIT),
            "initial_step": config.Number(gt=0, default=config.OMIT)}, default=dict),
        "parameters": config.Table({c: config.Table(rest=bound, default=config.OMIT)
                                    for c in CONTROLLERS}, default=dict)})


def load_objective(path: str | Path | None = None) -> Objective:
    """The objective in a TOML file (default :func:`default_objective`);
    every key checked (:mod:`toolbox.config`), unknown keys refused."""
    path = Path(path) if path is not None else default_objective()
    data = config.load(path, objective_schema(), "objective")
    kw = {k: v for k, v in data["objective"].items() if k != "run"}
    kw["runs"] = tuple((r["axis"], r["size"], r["variant"]) for r in data["objective"]["run"])
    kw["limits"] = tuple(data["limits"].items())
    kw.update(data["optimiser"])
    params = []
    for c, table in data["parameters"].items():
        if not table:
            raise config.ConfigError(path, f"parameters.{c}", "a table of NAME = [lower, upper]",
                                     "an empty table")
        for name, (lo, hi) in table.items():
            if not lo < hi:
                raise config.ConfigError(path, f"parameters.{c}.{name}", "[lower, upper] with "
                                         "lower < upper", config.show([lo, hi]))
        params.append((c, tuple((name, lo, hi) for name, (lo, hi) in table.items())))
    kw["parameters"] = tuple(params)
    return Objective(path=str(path), **kw)


def start_values(controller: str, names, gains: str = "") -> dict:
    """The current values of the design parameters ``names`` in the
    controller's gain file (the start of the search); unknown names are
    errors naming the known ones."""
    kind = controller_kind(controller)
    values = kind.design_values(gains or kind.default_gains)
    bad = [n for n in names if n not in values]
    if bad:
        raise ToolboxError(f"unknown {controller} design parameter '{bad[0]}': use one of "
                           f"{', '.join(values)}")
    return {n: float(values[n]) for n in names}


def design_box(controller: str, objective: Objective, gains: str = ""):
    """``(bounds, start, x0, lo, hi)``: the design parameters the objective
    bounds for ``controller`` (``(name, lower, upper)``), their values in the
    gain file (the start; one outside its bounds is an error), and the start
    and the bounds in the logarithms the search moves in."""
    bounds = objective.bounds(controller)
    start = start_values(controller, [b[0] for b in bounds], gains)
    for name, lo, hi in bounds:
        if not lo <= start[name] <= hi:
            raise ToolboxError(f"the start of '{name}' ({start[name]:g}, from the gain file) "
                               f"is outside its bounds [{lo:g}, {hi:g}] in '{objective.path}': "
                               "widen them")
    return (bounds, start, np.log([start[b[0]] for b in bounds]), np.log([b[1] for b in bounds]),
            np.log([b[2] for b in bounds]))


@dataclass(frozen=True)
class DesignSearch:
    """A search of a model controller's design parameters
    (:func:`design_search`): the search, the bounds ``(name, lower, upper)``
    and the start values."""

    found: Search
    bounds: list
    start: dict

    @property
    def names(self) -> list:
        return [b[0] for b in self.bounds]

    def design(self, x) -> dict:
        """The design parameters at the point ``x`` (their logarithms)."""
        return {n: float(math.exp(v)) for n, v in zip(self.names, x)}

    def write_gains(self, path, kind: str, gains: str, header: list) -> Path:
        """The gain file of the best design: ``gains`` (default the kind's)
        with the tuned parameters, ``header`` and the tuned values as its
        first comments."""
        k = controller_kind(kind)
        best = self.design(self.found.best.x)
        header = [*header, f"# J from {self.found.first.objective:.6g} to "
                  f"{self.found.best.objective:.6g} in {len(self.found.evaluations)} "
                  "evaluations. Tuned: " + ", ".join(f"{n} = {v:.6g}" for n, v in best.items())]
        return k.write_gains(path, gains or k.default_gains, best, header)


def design_search(controller: str, kind: str, gains: str, objective: Objective, cost, *,
                  budget: int, steps, method: str = "Nelder-Mead", progress=None) -> DesignSearch:
    """Search the design parameters of the model controller ``kind`` (named
    ``controller`` in the progress lines) that ``objective`` bounds, in their
    logarithms within its bounds, from the gain file's values
    (:func:`design_box`), minimising ``cost(design) -> (J, detail)`` with
    :func:`toolbox.analysis.search.minimise`: the one driver of
    ``toolbox tune`` and of ``toolbox tune --loop`` on a model's own
    controller. ``progress(text)`` after each evaluation: its number, J,
    the best, the design and the time left."""
    bounds, start, x0, lo, hi = design_box(kind, objective, gains)
    box = DesignSearch(Search(), bounds, start)
    found = minimise(lambda x: cost(box.design(x)), x0, lo, hi, budget=budget, method=method,
                     steps=steps, report=reporter(controller, budget, progress, box.design))
    return replace(box, found=found)


def run_cost(run: LoopRun, objective: Objective) -> dict:
    """The terms of the objective for one run of the objective's length
    (a quad-rotor case's :class:`~toolbox.analysis.loop_studies.LoopRun`:
    :func:`toolbox.analysis.studies.case_run`, or a comparison's run), by
    :func:`toolbox.analysis.objective.run_terms`, the loop files' too; each
    output's span is its step, target less start."""
    spans = {o: abs(run.targets[o] - run.start[o]) for o in run.figures}
    record = RunRecord(run.figures, spans, run.status, objective.stop,
                       common=dict(run.common))
    terms = run_terms(record, objective.weights())
    return {k: terms[k] for k in ("itae_s2", "effort_N2s", "penalty", *LIMITED, "failed",
                                  "cost")}


def margin_cost(margins: dict, objective: Objective) -> dict:
    """The margin terms of the objective: ``margins`` as :func:`plant_margins`
    gives them; a lower limit ``lim`` not met by ``value`` costs
    ``penalty_weight * (lim - value) / lim``; an unstable loop costs
    ``failure_cost``."""
    limits = dict(objective.limits)
    gm = min(m["gain_margin"] for m in margins["loops"].values())
    pm = min(abs(m["phase_margin_deg"]) for m in margins["loops"].values())
    penalty = 0.0
    if "min_gain_margin" in limits:
        penalty += max(0.0, (limits["min_gain_margin"] - gm) / limits["min_gain_margin"])
    if "min_phase_margin_deg" in limits:
        lim = limits["min_phase_margin_deg"]
        penalty += max(0.0, (lim - pm) / lim)
    stable = margins["spectral_radius"] < 1.0
    cost = objective.penalty_weight * penalty if stable else objective.failure_cost
    return {"smallest_gain_margin": gm, "smallest_phase_margin_deg": pm, "stable": stable,
            "penalty": penalty, "cost": cost}


def plant_margins(task) -> dict:
    """Margins of the loops broken at u1..u4 of ``(controller, gains, design)``
    at hover, and the closed loop's spectral radius."""
    from toolbox.analysis.margins import hover_loop

    controller, gains, design = task
    hl = hover_loop(controller, gains=gains, design=design)
    return {"spectral_radius": float(np.abs(hl.eigenvalues()).max()),
            "loops": {p: {k: v for k, v in hl.margins(p).items() if not isinstance(v, list)}
                      for p in ("u1", "u2", "u3", "u4")}}


def _task(item):
    if isinstance(item, Case):       # the figures, and the samples at 100 Hz for the plots
        return case_run(item).sampled(0.01)
    return plant_margins(item)


def evaluate(controller: str, design: dict, objective: Objective, *, gains: str = "",
             pool=None, workers: int | None = None, keep: bool = False):
    """``(J, runs)``: the objective for one set of design parameters; ``runs``
    holds each run's terms (and, with ``keep``, its result with responses),
    then, when the objective limits the margins, the margin terms."""
    from toolbox.analysis.sweep import run_parallel

    design = tuple(sorted(dict(design).items()))
    items = [Case(controller, axis, size, variant, stop=objective.stop, gains=gains,
                  design=design) for axis, size, variant in objective.runs]
    if any(k in _MARGINS for k, _ in objective.limits):
        items.append((controller, gains, design))
    results = run_parallel(_task, items, pool=pool, workers=workers, progress=False)
    runs = []
    for item, r in zip(items, results):
        if not isinstance(item, Case):
            runs.append({"axis": "hover", "variant": "margins at u1..u4",
                         **margin_cost(r, objective)})
            continue
        terms = {"axis": item.axis, "variant": item.variant, **run_cost(r, objective)}
        if keep:
            terms["result"] = r
        runs.append(terms)
    return float(sum(t["cost"] for t in runs)), runs


def tune(controller: str, out: str | Path, objective: Objective | str | Path | None = None,
         *, gains: str = "", workers: int | None = None, max_evaluations: int | None = None,
         progress=None) -> dict:
    """Tune ``controller`` on ``objective``; write ``<controller>_tuned.toml``
    (the gain file the controller loads), ``summary.json`` (with
    ``objective_before`` and ``objective_after``), ``history.csv``,
    ``progress.png`` and ``steps.png`` to ``out``; return the summary.

    ``progress(text)`` is called once per evaluation (default: nothing).
    """
    from toolbox.analysis.sweep import local_pool

    if controller not in CONTROLLERS:
        raise ToolboxError(f"unknown controller '{controller}': use one of "
                           f"{', '.join(CONTROLLERS)}")
    if not isinstance(objective, Objective):
        objective = load_objective(objective)
    budget = int(max_evaluations or objective.max_evaluations)
    wall = time.perf_counter()
    pool = local_pool(workers)
    try:
        box = design_search(controller, controller, gains, objective, lambda d: evaluate(
            controller, d, objective, gains=gains, pool=pool, keep=True), budget=budget,
            steps=objective.initial_step if objective.method == "Nelder-Mead" else None,
            method=objective.method, progress=progress)
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
    found, bounds, start, names, design_of = box.found, box.bounds, box.start, box.names, box.design

    def public(runs):
        return [{k: v for k, v in r.items() if k != "result"} for r in runs]

    history = [{"evaluation": ev.number, "objective": ev.objective, "design": design_of(ev.x),
                "runs": public(ev.detail)} for ev in found.evaluations]
    best = {"J": found.best.objective, "design": design_of(found.best.x),
            "runs": found.best.detail, "first": found.first.detail}
    wall = time.perf_counter() - wall
    before, after = history[0]["objective"], best["J"]
    out = Path(out)
    gain_file = out / f"{controller}_tuned.toml"
    summary = {"controller": controller, "objective_file": objective.path,
               "objective_before": before, "objective_after": after,
               "improvement_percent": 100.0 * (before - after) / before if before else 0.0,
               "evaluations": len(history), "method": objective.method,
               "wall_time_s": wall, "gain_file": str(gain_file),
               "parameters": {nm: {"before": start[nm], "after": best["design"][nm],
                                   "lower": b_lo, "upper": b_hi}
                              for nm, b_lo, b_hi in bounds},
               "runs_before": history[0]["runs"],
               "runs_after": public(best["runs"]),
               "history": history}
    header = [f"# {controller}, tuned by `toolbox tune --controller {controller}` on the "
              f"objective '{Path(objective.path).name}' ({objective.method}).",
              "# Load it by name from models/ (copy it there) or by path."]
    with output_folder(out) as folder:
        box.write_gains(folder / gain_file.name, controller, gains, header)
        atomic_write(folder / "history.csv", found.history_csv(
            names, lambda x: design_of(x).values()))
        _plot_progress(folder / "progress.png", controller, history)
        _plot_steps(folder / "steps.png", controller, [r for r in best["first"] if "result" in r],
                    [r for r in best["runs"] if "result" in r])
        write_summary(folder, summary)
    return summary


def _finish(fig, ax, path) -> None:
    """Grid, legend, layout; the figure written (atomically) and closed."""
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def _plot_progress(path, controller, history):
    J = np.array([h["objective"] for h in history])
    fig, ax = subplots(figsize=(6, 3.2))
    k = np.arange(1, len(J) + 1)
    ax.plot(k, J, ".", color="0.6", label="evaluation")
    ax.plot(k, np.minimum.accumulate(J), "-", label="best so far")
    ax.set_xlabel("evaluation")
    ax.set_ylabel("objective J")
    ax.set_yscale("log")
    ax.set_title(f"tuning {controller}", fontsize=9)
    _finish(fig, ax, path)


def _plot_steps(path, controller, first, best):

    fig, axes = subplots(1, len(first), figsize=(3.2 * len(first), 3.0), squeeze=False)
    for ax, r0, r1 in zip(axes[0], first, best):
        for r, style, what in ((r0, "--", "before"), (r1, "-", "after")):
            run = r["result"]
            moved = [run.y[o] - run.start[o] for o in run.y]
            ax.plot(run.time, np.linalg.norm(moved, axis=0), style, label=what)
        ax.set_title(f"{r0['axis']} {r0['variant']}", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("distance from start [m]")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"{controller}: before and after tuning", fontsize=9)
    fig.tight_layout()
    save(fig, path)
