"""Control-design studies: step responses of the fuzzy, PID and LQR
controllers on the same plant, and their comparison with robustness cases.

A study is a list of :class:`Case`; a case is a loop of the quad-rotor
model (:func:`case_loop`, a :class:`toolbox.loops.Loop` built in memory),
and :func:`run_case` runs it through
:func:`toolbox.analysis.loop_studies.run_loop`, the engine of the loop files'
studies too, and returns the figures and the responses. Cases are independent, so
:func:`compare_study` runs them in parallel (:mod:`toolbox.analysis.sweep`)
and gives the same numbers on every rerun (fixed seeds).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox.analysis.sweep import run_parallel
from toolbox.control import CONTROLLERS, make_controller
from toolbox.errors import ToolboxError
from toolbox.files import atomic_write
from toolbox.plants.models import Variant
from toolbox.report import output_folder, save, subplots, write_summary

__all__ = ["Case", "CaseFigures", "CaseResult", "CompareResult", "CONTROLLERS", "AXES",
           "Variant", "VARIANTS", "OUTCOMES", "outcome", "make_controller", "run_case",
           "case_loop", "step_study", "compare_cases", "select_cases", "compare_study",
           "tuned_gains"]

AXES = ("x", "y", "z", "yaw", "xyz")


def _variants() -> dict:
    from toolbox.plants import model_kind

    return dict(model_kind("quadrotor").variants)


#: robustness variants of the comparison: plant changes, disturbances, noise
#: (the quad-rotor's, :data:`toolbox.plants.MODELS`)
VARIANTS = _variants()


@dataclass(frozen=True)
class Case:
    """One run: a controller, a step along an axis, a variant."""

    controller: str              # fuzzy, pid, lqr, or the path of a controller FMU
    axis: str = "xyz"
    size: float = 1.0            # m (rad for the yaw axis)
    variant: str = "nominal"
    stop: float = 15.0           # s
    step: float = 0.001          # s, the master step (the plant's rate)
    seed: int = 1
    plant: str = "native"        # native (CasADi), fmu (exported here), or an FMU's path
    gains: str = ""              # the controller's gain file (name or path); "" its default
    design: tuple = ()           # ((parameter, value), ...) put into the gains (tuning)

    @property
    def name(self) -> str:
        """The controller as tables show it: ``pid``, ``pid (tuned)``, ``pid [file]``."""
        c = Path(self.controller).stem if self.controller.endswith(".fmu") else self.controller
        if Path(self.gains).stem == f"{c}_tuned":
            return f"{c} (tuned)"
        return f"{c} [{Path(self.gains).stem}]" if self.gains else c

    @property
    def label(self) -> str:
        c = Path(self.controller).stem if self.controller.endswith(".fmu") else self.controller
        g = f"_{Path(self.gains).stem.removeprefix(c + '_')}" if self.gains else ""
        return f"{c}{g}_{self.axis}_{self.variant}"


def _reference(case: Case):
    if case.axis not in AXES:
        raise ToolboxError(f"unknown axis '{case.axis}': use one of {', '.join(AXES)}")
    ref = np.zeros(3)
    yaw = 0.0
    if case.axis in ("x", "y", "z"):
        ref["xyz".index(case.axis)] = case.size
    elif case.axis == "xyz":
        ref[:] = case.size * np.array([2.0, 3.0, 10.0]) / 10.0
    else:
        yaw = case.size
    return ref, yaw


def build_case(case: Case):
    """The diagram of a case (:func:`case_loop`), with its reference
    ``(ref, yaw)`` and the plant's nominal parameters."""
    from toolbox.loops import loop_diagram
    from toolbox.plants import model_kind

    loop = case_loop(case)
    d, *_ = loop_diagram(loop, next(iter(loop.controllers)), _variant(case))
    ref, yaw = _reference(case)
    return d, ref, yaw, model_kind("quadrotor").nominal()


def _variant(case: Case) -> dict:
    """The case's variant as a loop's variant table."""
    if case.variant not in VARIANTS:
        raise ToolboxError(f"unknown variant '{case.variant}': use one of {', '.join(VARIANTS)}")
    return {"name": case.variant, "parameters": {}, "variant": VARIANTS[case.variant]}


@dataclass(frozen=True)
class CaseFigures:
    """The figures of a run that are not per axis (units in the names)."""

    control_effort_N2s: float           # int sum_i (F_i - F_hover)^2 dt
    peak_tilt_rad: float                # largest |roll| or |pitch|
    time_in_saturation_s: float         # any rotor at its limit
    final_position_m: list
    max_position_error_m: float
    status: str                         # "finished" or "diverged: ..."
    wall_time_s: float = 0.0


@dataclass(frozen=True)
class CaseResult:
    """One run of a :class:`Case`: the step figures per moving axis
    (:func:`toolbox.analysis.metrics.step_metrics`), the common figures and
    the responses at 100 Hz (time-first lists; not in ``summary.json``)."""

    case: Case
    name: str
    figures: dict
    common: CaseFigures
    responses: dict = field(default_factory=dict, metadata={"summary": False}, repr=False)
    outcome: str = ""            # settled, saturated, not settled, tumbled or diverged


#: a vehicle whose roll or pitch passed this has tipped over (rad)
TUMBLE_RAD = math.pi / 2
OUTCOMES = ("settled", "saturated", "not settled", "tumbled", "diverged")


def outcome(figures: dict, common: CaseFigures) -> str:
    """What became of a run, worst first: ``diverged`` (the run stopped or a
    response left the step's range), ``tumbled`` (roll or pitch beyond
    pi/2), ``not settled`` (an axis never entered its 2 % band for good),
    ``saturated`` (settled, with a rotor at its limit for a while) or
    ``settled``."""
    if common.status != "finished" or any(f.get("diverged") for f in figures.values()):
        return "diverged"
    if common.peak_tilt_rad > TUMBLE_RAD:
        return "tumbled"
    if any(math.isnan(f["settling_to_target_s"]) for f in figures.values()):
        return "not settled"
    return "saturated" if common.time_in_saturation_s > 0 else "settled"


def case_loop(case: Case):
    """The case as a loop of the quad-rotor model (:func:`toolbox.loops.model_case`):
    its controller, the step of the moving outputs (``psi`` for the yaw axis), its gains,
    design, plant and seed; run by :func:`toolbox.analysis.loop_studies.run_loop`, the one
    step engine of the loop files and of these studies."""
    from toolbox.loops import model_case
    from toolbox.plants import model_kind

    ref, yaw = _reference(case)
    steps = {"psi": yaw} if case.axis == "yaw" else \
        {o: float(v) for o, v in zip("xyz", ref) if v != 0}
    return model_case(model_kind("quadrotor"), case.controller, steps, duration=case.stop,
                      step=case.step, gains=case.gains, design=case.design, plant=case.plant,
                      seed=case.seed, name=case.label)


def run_case(case: Case) -> CaseResult:
    """Run one case; the figures per axis and the responses."""
    from toolbox.analysis.loop_studies import run_loop

    loop = case_loop(case)
    r = run_loop(loop, next(iter(loop.controllers)), _variant(case))
    res = r.result
    ref, _ = _reference(case)
    keep = ("final_value", "rest_drift")
    figures = {"yaw" if o == "psi" else o: {k: v for k, v in f.items() if k not in keep}
               for o, f in r.figures.items()}
    t, pos, att, F = res.time, res["plant.pos"], res["plant.att"], res["plant.thrust"]
    common = CaseFigures(**r.common, final_position_m=pos[-1].tolist(),
                         max_position_error_m=float(np.abs(pos - ref).max()),
                         status=r.status, wall_time_s=r.wall_s)
    every = max(1, int(round(0.01 / case.step)))      # responses at 100 Hz
    responses = {"time": t[::every].tolist(), "pos": pos[::every].tolist(),
                 "att": att[::every].tolist(), "F": F[::every].tolist()}
    return CaseResult(case, case.name, figures, common, responses, outcome(figures, common))


def _write_case_csv(out: Path, r: CaseResult) -> None:
    resp = r.responses
    rows = ["time,pos.x,pos.y,pos.z,att.roll,att.pitch,att.yaw,F.F1,F.F2,F.F3,F.F4"]
    for t, p, a, f in zip(resp["time"], resp["pos"], resp["att"], resp["F"]):
        rows.append(",".join(repr(float(v)) for v in [t, *p, *a, *f]))
    atomic_write(out / "responses" / f"{r.case.label}.csv", "\n".join(rows) + "\n")


def step_study(controller: str, axis: str, size: float, out: Path, **kw) -> CaseResult:
    """One step response: figures to ``summary.json``, a CSV and a plot."""
    r = run_case(Case(controller, axis, size, **kw))
    with output_folder(out) as folder:
        _write_case_csv(folder, r)
        _plot_overlay(folder / f"step_{axis}.png", [r], axis)
        write_summary(folder, r)
    return r


def compare_cases(size: float = 1.0, tuned: str | Path | None = None) -> list[Case]:
    """Every controller on every axis (nominal), and on the 3D step under
    every robustness variant. With ``tuned`` (a folder of ``<controller>_tuned.toml``
    files as ``toolbox tune`` writes them, or ``""`` for the ones in ``models/``),
    the tuned controllers too, on the 3D step under every variant."""
    cases = [Case(c, a, size if a != "yaw" else 0.5) for c in CONTROLLERS for a in AXES]
    cases += [Case(c, "xyz", 10.0, v) for c in CONTROLLERS for v in VARIANTS]
    if tuned is not None:
        cases += [Case(c, "xyz", 10.0, v, gains=g) for c, g in tuned_gains(tuned).items()
                  for v in VARIANTS]
    return cases


def select_cases(*, controllers=None, axis: str | None = None, size: float | None = None,
                 variants=None, tuned: str | Path | None = None) -> list[Case]:
    """The comparison's cases narrowed down: ``controllers`` (names or
    controller FMUs; default all), one step (``axis``, ``size``: default the
    comparison's whole set) and ``variants`` (names; default all for an xyz
    step, nominal otherwise). With nothing given, :func:`compare_cases`."""
    if controllers is None and axis is None and size is None and variants is None:
        return compare_cases(tuned=tuned)
    names = list(controllers or CONTROLLERS)
    for c in names:
        if c not in CONTROLLERS and not str(c).endswith(".fmu"):
            raise ToolboxError(f"unknown controller '{c}': use {', '.join(CONTROLLERS)} or a "
                               "PATH.fmu")
    if axis is not None and axis not in AXES:
        raise ToolboxError(f"unknown axis '{axis}': use one of {', '.join(AXES)}")
    for v in variants or ():
        if v not in VARIANTS:
            raise ToolboxError(f"unknown variant '{v}': use one of {', '.join(VARIANTS)}")
    axes = [axis] if axis is not None else list(AXES)
    cases = []
    for a in axes:
        vs = list(variants) if variants else (list(VARIANTS) if a == "xyz" else ["nominal"])
        sz = size if size is not None else (10.0 if a == "xyz" else 0.5 if a == "yaw" else 1.0)
        cases += [Case(c, a, sz, v) for c in names for v in vs]
        if tuned is not None:
            cases += [Case(c, a, sz, v, gains=g) for c, g in tuned_gains(tuned).items()
                      if c in names for v in vs]
    return cases


def load_compare(path) -> dict:
    """The ``[compare]`` table of a study file (what :func:`select_cases`
    takes): ``controllers``, ``axis``, ``size`` (m, rad for yaw),
    ``variants``, ``tuned`` (a folder of tuned gain files, "" for models/)."""
    from toolbox import config

    schema = config.Table({"compare": config.Table({
        "controllers": config.ListOf(config.Text(nonempty=True), min_len=1, default=None),
        "axis": config.Text(AXES, default=None),
        "size": config.Number("m, rad for yaw", nonzero=True, default=None),
        "variants": config.ListOf(config.Text(tuple(VARIANTS)), min_len=1, default=None),
        "tuned": config.Text(default=None, doc="a folder of <controller>_tuned.toml, \"\" "
                             "for models/"),
    })}, )
    data = config.load(path, schema, "study")["compare"]
    if data["tuned"] not in (None, ""):
        data["tuned"] = str((Path(path).parent / data["tuned"]).resolve())
    return data


def tuned_gains(folder: str | Path = "") -> dict:
    """``{controller: gain file}`` of the tuned controllers: the files
    ``<controller>_tuned.toml`` in ``folder``, or by name in ``models/``
    (``folder=""``). A missing file is an error that says how to make it."""
    out = {}
    for c, kind in CONTROLLERS.items():
        if folder == "":
            path, gains = kind.gains_path(f"{c}_tuned"), f"{c}_tuned"
        else:
            path = Path(folder) / f"{c}_tuned.toml"
            gains = str(path)
        if not path.is_file():
            raise ToolboxError(f"no tuned gains for '{c}': '{path}' does not exist; make it with "
                               f"`toolbox tune --controller {c} --out DIR`")
        out[c] = gains
    return out


@dataclass(frozen=True)
class CompareResult:
    """The comparison: every run, and the variants it used."""

    study: str
    variants: dict
    runs: list
    wall_time_s: float = 0.0
    outcomes: dict = field(default_factory=dict)     # outcome -> [run labels]
    figures_failed: list = field(default_factory=list)


def _repr_html_(self) -> str:
    """Jupyter shows a comparison as its table."""
    from toolbox.report_html import markdown_to_html

    runs = self.runs if isinstance(self, CompareResult) else [self]
    return markdown_to_html(_table(runs))


CompareResult._repr_html_ = _repr_html_
CaseResult._repr_html_ = _repr_html_


def compare_study(out: Path, *, scheduler: str | None = None, workers: int | None = None,
                  progress: bool = True, cases: list[Case] | None = None,
                  tuned: str | Path | None = None) -> CompareResult:
    """Run the comparison and write ``summary.json``, ``table.md``, one CSV
    per run, then the plots (``tuned``: as :func:`compare_cases`; ``cases``:
    any list of :class:`Case`, e.g. from :func:`select_cases`). The data are
    written first; a plot that fails is named in ``figures_failed`` and
    costs no data."""
    cases = cases or compare_cases(tuned=tuned)
    wall = time.perf_counter()
    results = run_parallel(run_case, cases, scheduler=scheduler, workers=workers,
                           progress=progress)
    wall = time.perf_counter() - wall
    outcomes = {o: [r.case.label for r in results if r.outcome == o] for o in OUTCOMES}
    summary = CompareResult("fuzzy against PID and LQR on the quad-rotor (OS4)",
                            {k: v.doc for k, v in VARIANTS.items()}, results, wall,
                            {k: v for k, v in outcomes.items() if v})
    with output_folder(out) as folder:
        for r in results:
            _write_case_csv(folder, r)
        atomic_write(folder / "table.md", _table(results))
        write_summary(folder, summary)
        failed = []
        for name, draw in _plots(folder, results):
            try:
                draw()
            except Exception as exc:      # a figure is not worth the runs: keep the data
                failed.append(f"{name}: {type(exc).__name__}: {exc}")
        if failed:
            summary = CompareResult(summary.study, summary.variants, results, wall,
                                    summary.outcomes, failed)
            write_summary(folder, summary)
    return summary


def _plots(folder: Path, results):
    """``(file name, draw)`` of every figure the runs give."""
    groups = {}
    for r in results:
        if r.case.variant == "nominal":
            groups.setdefault((r.case.axis, r.case.size), []).append(r)
    sizes = {}
    for axis, size in groups:
        sizes.setdefault(axis, []).append(size)
    for (axis, size), rs in groups.items():
        name = f"step_{axis}.png" if len(sizes[axis]) == 1 else f"step_{axis}_{size:g}.png"
        yield name, (lambda rs=rs, name=name, axis=axis: _plot_overlay(folder / name, rs, axis))
    if any(r.case.axis == "xyz" for r in results):
        yield "figures.png", lambda: _plot_chart(folder / "figures.png", results)


def _num(v, spec: str) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def _table(results) -> str:
    head = ("| controller | step | size | variant | axis | status | rise s | settle s | "
            "overshoot % | IAE | effort N2s | peak tilt rad | sat s |")
    lines = ["# Fuzzy against PID and LQR", "",
             "Sizes in m (rad for yaw); an xyz step of size s goes to (0.2, 0.3, 1.0) s. "
             "Status: settled, saturated (settled, a rotor at its limit for a while), not "
             "settled (no 2 % settling by the end: '-'), tumbled (roll or pitch beyond pi/2), "
             "diverged (the figures describe no step response).", "",
             head, "|" + "---|" * 13]
    for r in results:
        c, com = r.case, r.common
        for ax, f in r.figures.items():
            lines.append(f"| {r.name} | {c.axis} | {c.size:g} | {c.variant} | {ax} | "
                         f"{r.outcome} | {_num(f['rise_to_target_s'], '.2f')} | "
                         f"{_num(f['settling_to_target_s'], '.2f')} | "
                         f"{_num(f['overshoot_of_target_percent'], '.1f')} | {f['iae']:.3f} | "
                         f"{com.control_effort_N2s:.3f} | {com.peak_tilt_rad:.3f} | "
                         f"{com.time_in_saturation_s:.2f} |")
    return "\n".join(lines) + "\n"


def colours(results) -> dict:
    """One colour per controller across a study's figures; a tuned or other
    gain file's variant a lighter shade of it."""
    from matplotlib import colormaps
    from matplotlib.colors import to_rgb

    base = list(dict.fromkeys(Path(r.case.controller).stem for r in results))
    cmap = colormaps["tab10"]
    out = {}
    for r in results:
        c = Path(r.case.controller).stem
        rgb = np.array(to_rgb(cmap(base.index(c) % 10)))
        out[r.name] = tuple(rgb if r.name == c else 0.55 * rgb + 0.45)
    return out


def _plot_overlay(path: Path, results, axis: str) -> None:
    col = colours(results)
    fig, ax = subplots(figsize=(8, 3.8))
    size = results[0].case.size
    ref, yaw = _reference(Case("x", axis, size))
    target = yaw if axis == "yaw" else float(np.linalg.norm(ref))
    ax.axhline(target, color="k", lw=0.8, ls=":", label="target")
    ax.axhspan(target * 0.98, target * 1.02, color="k", alpha=0.08, lw=0, label="2 % band")
    for r in results:
        t = np.array(r.responses["time"])
        if axis == "yaw":
            y = np.array(r.responses["att"])[:, 2]
        elif axis == "xyz":
            y = np.linalg.norm(np.array(r.responses["pos"]), axis=1)
        else:
            y = np.array(r.responses["pos"])[:, "xyz".index(axis)]
        label = r.name + ("" if r.outcome in ("settled", "saturated") else f" ({r.outcome})")
        ax.plot(t, y, label=label, color=col[r.name], ls="--" if "(" in r.name else "-")
    lo, hi = ax.get_ylim()
    span = abs(target)
    ax.set_ylim(max(lo, -1.5 * span), min(hi, 2.5 * span))     # a tumble leaves the frame
    ax.set_xlabel("t [s]")
    what = {"yaw": "yaw [rad]", "xyz": "distance from the start [m]"}.get(axis, f"{axis} [m]")
    ax.set_ylabel(what)
    goal = f"{size:g} rad" if axis == "yaw" else (
        f"({', '.join(f'{v:g}' for v in ref)}) m" if axis == "xyz" else f"{size:g} m")
    ax.set_title(f"step in {axis} to {goal}, nominal plant", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    save(fig, path)


def _finish(fig, ax, path) -> None:
    """Grid, legend, layout; the figure written (atomically) and closed."""
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


#: overshoot bars are drawn up to this (%); a larger value is written on its bar
OVERSHOOT_CAP = 100.0


def _plot_chart(path: Path, results) -> None:
    """Settling time and overshoot of the 3D steps under each variant: an
    unsettled run is a hatched bar to the top marked "not settled", an
    overshoot beyond the cap a hatched bar at the cap with its value."""
    xyz = [r for r in results if r.case.axis == "xyz"]
    by_size = {}
    for r in xyz:
        by_size.setdefault(r.case.size, set()).add(r.case.variant)
    size = max(by_size, key=lambda k: (len(by_size[k]), k))   # the step the variants ran
    xyz = [r for r in xyz if r.case.size == size]
    variants = [v for v in VARIANTS if any(r.case.variant == v for r in xyz)]
    names = list(dict.fromkeys(r.name for r in xyz))
    col = colours(xyz)
    stop = max(r.case.stop for r in xyz)
    fig, axes = subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(names)
    for i, c in enumerate(names):
        x = np.arange(len(variants)) + (i - (len(names) - 1) / 2) * width
        for j, v in enumerate(variants):
            r = next((r for r in xyz if r.name == c and r.case.variant == v), None)
            if r is None:
                continue
            ts = [f["settling_to_target_s"] for f in r.figures.values()]
            os_ = [f["overshoot_of_target_percent"] for f in r.figures.values()]
            label = c if j == 0 else None
            if any(math.isnan(t) for t in ts) or r.outcome in ("diverged", "tumbled"):
                axes[0].bar(x[j], stop, width, color=col[c], alpha=0.35, hatch="//",
                            edgecolor=col[c], label=label)
                axes[0].text(x[j], stop, "not settled" if r.outcome == "not settled" else
                             r.outcome, ha="center", va="bottom", fontsize=6, rotation=90)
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
    for ax, name in zip(axes, (f"settling time (2 %) [s]; hatched: not settled by {stop:g} s",
                               f"overshoot [%]; hatched: beyond {OVERSHOOT_CAP:g} %, value "
                               "written")):
        ax.set_xticks(np.arange(len(variants)), variants, rotation=35, ha="right", fontsize=7)
        ax.set_ylabel(name, fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    step = ", ".join(f"{v:g}" for v in _reference(Case("x", "xyz", size))[0])
    fig.suptitle(f"3D step to ({step}) m: the worst axis of each run, under the robustness "
                 "variants", fontsize=9)
    fig.tight_layout()
    save(fig, path)
