"""Control-design studies: step responses of the fuzzy, PID and LQR
controllers on the same plant, and their comparison with robustness cases.

A study is a list of :class:`Case`; :func:`run_case` builds the diagram
(reference, noise, controller, plant, wind), runs it through the master
and returns the figures and the responses. Cases are independent, so
:func:`compare_study` runs them in parallel (:mod:`toolbox.analysis.sweep`)
and gives the same numbers on every rerun (fixed seeds).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox.analysis.metrics import step_metrics
from toolbox.analysis.sweep import run_parallel
from toolbox.control import CONTROLLERS, make_controller
from toolbox.core import Master
from toolbox.plants.models import Variant
from toolbox.files import atomic_write
from toolbox.errors import ToolboxError
from toolbox.report import output_folder, save, subplots, write_summary

__all__ = ["Case", "CaseFigures", "CaseResult", "CompareResult", "CONTROLLERS", "AXES",
           "Variant", "VARIANTS", "make_controller", "run_case", "step_study", "compare_cases", "compare_study", "tuned_gains"]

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
    """The diagram of a case, with its reference ``(ref, yaw)`` and the
    plant's nominal parameters."""
    from toolbox.plants import model_kind

    if case.variant not in VARIANTS:
        raise ToolboxError(f"unknown variant '{case.variant}': use one of {', '.join(VARIANTS)}")
    kind = model_kind("quadrotor")
    p = kind.nominal()
    ref, yaw = _reference(case)
    d = quad_loop(case.label, case.controller, ref, yaw, VARIANTS[case.variant], plant=case.plant,
                  step=case.step, seed=case.seed, gains=case.gains, design=case.design)
    return d, ref, yaw, p


def quad_loop(name: str, controller: str, ref, yaw: float, variant: Variant, *,
              plant: str = "native", step: float = 1e-3, seed: int = 1, gains: str = "",
              design=()):
    """The closed loop of a quad-rotor controller (a name of
    :data:`CONTROLLERS` or a controller FMU) on the plant ``plant`` under
    ``variant``, with the position reference ``ref`` (m) and the yaw
    reference ``yaw`` (rad)."""
    from toolbox.loops import model_loop
    from toolbox.plants import model_kind

    ctrl = make_controller(controller, gains=gains, design=design)
    targets = dict(zip("xyz", ref))
    if yaw != 0 or any(q.name == "yaw_ref" for q in ctrl.inputs):
        targets["psi"] = yaw
    d, _ = model_loop(model_kind("quadrotor"), ctrl, targets, variant, name=name, plant=plant,
                      step=step, seed=seed)
    return d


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


def run_case(case: Case) -> CaseResult:
    """Run one case; the figures per axis and the responses."""
    from toolbox.errors import SimulationError
    from toolbox.plants import model_kind

    d, ref, yaw, p = build_case(case)
    wall = time.perf_counter()
    status = "finished"
    try:
        res = Master(d, case.step).run(case.stop)
    except SimulationError as exc:       # diverged: keep what was recorded
        res, status = exc.result, f"diverged: {exc}"
    finally:
        for blk in d.blocks.values():    # FMU blocks remove their extracted folders
            if hasattr(blk, "close"):
                blk.close()
    wall = time.perf_counter() - wall
    t = res.time
    pos, att = res["plant.pos"], res["plant.att"]
    figures = {}
    moving = [k for k in range(3) if ref[k] != 0] if case.axis != "yaw" else []
    for k in moving:
        figures["xyz"[k]] = step_metrics(t, pos[:, k], 0.0, ref[k])
    if case.axis == "yaw":
        figures["yaw"] = step_metrics(t, att[:, 2], 0.0, yaw)
    F = res["plant.thrust"]
    common = CaseFigures(**model_kind("quadrotor").figures(res, p, case.step),
                         final_position_m=pos[-1].tolist(),
                         max_position_error_m=float(np.abs(pos - ref).max()),
                         status=status, wall_time_s=wall)
    every = max(1, int(round(0.01 / case.step)))      # responses at 100 Hz
    responses = {"time": t[::every].tolist(), "pos": pos[::every].tolist(),
                 "att": att[::every].tolist(), "F": F[::every].tolist()}
    return CaseResult(case, case.name, figures, common, responses)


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


def compare_study(out: Path, *, scheduler: str | None = None, workers: int | None = None,
                  progress: bool = True, cases: list[Case] | None = None,
                  tuned: str | Path | None = None) -> CompareResult:
    """Run the comparison, write ``summary.json``, ``table.md``, CSVs and plots
    (``tuned``: as :func:`compare_cases`)."""
    cases = cases or compare_cases(tuned=tuned)
    wall = time.perf_counter()
    results = run_parallel(run_case, cases, scheduler=scheduler, workers=workers,
                           progress=progress)
    wall = time.perf_counter() - wall
    summary = CompareResult("fuzzy against PID and LQR on the quad-rotor (OS4)",
                            {k: v.doc for k, v in VARIANTS.items()}, results, wall)
    with output_folder(out) as folder:
        for r in results:
            _write_case_csv(folder, r)
        for axis in AXES:
            rs = [r for r in results if r.case.axis == axis and r.case.variant == "nominal"]
            if rs:
                _plot_overlay(folder / f"step_{axis}.png", rs, axis)
        _plot_chart(folder / "figures.png", results)
        atomic_write(folder / "table.md", _table(results))
        write_summary(folder, summary)
    return summary


def _table(results) -> str:
    head = ("| controller | step | size | variant | axis | rise s | settle s | overshoot % | "
            "IAE | effort N2s | peak tilt rad | sat s |")
    lines = ["# Fuzzy against PID and LQR", "",
             "Sizes in m (rad for yaw); an xyz step of size s goes to (0.2, 0.3, 1.0) s.", "",
             head, "|" + "---|" * 12]
    for r in results:
        c, com = r.case, r.common
        for ax, f in r.figures.items():
            lines.append(f"| {r.name} | {c.axis} | {c.size:g} | {c.variant} | {ax} | "
                         f"{f['rise_time_s']:.2f} | {f['settling_time_s']:.2f} | "
                         f"{f['overshoot_percent']:.1f} | {f['iae']:.3f} | "
                         f"{com.control_effort_N2s:.3f} | {com.peak_tilt_rad:.3f} | "
                         f"{com.time_in_saturation_s:.2f} |")
    return "\n".join(lines) + "\n"


def _plot_overlay(path: Path, results, axis: str) -> None:
    fig, ax = subplots(figsize=(7, 3.5))
    for r in results:
        t = np.array(r.responses["time"])
        if axis == "yaw":
            y = np.array(r.responses["att"])[:, 2]
        elif axis == "xyz":
            y = np.linalg.norm(np.array(r.responses["pos"]), axis=1)
        else:
            y = np.array(r.responses["pos"])[:, "xyz".index(axis)]
        ax.plot(t, y, label=r.name, ls="--" if "(" in r.name else "-")
    ax.set_xlabel("t [s]")
    ax.set_ylabel({"yaw": "yaw [rad]", "xyz": "distance from start [m]"}.get(axis, f"{axis} [m]"))
    ax.set_title(f"step in {axis}", fontsize=9)
    _finish(fig, ax, path)


def _finish(fig, ax, path) -> None:
    """Grid, legend, layout; the figure written (atomically) and closed."""

    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save(fig, path)


def _plot_chart(path: Path, results) -> None:
    present = {r.case.variant for r in results if r.case.axis == "xyz"}
    variants = [v for v in VARIANTS if v in present]
    names = list(dict.fromkeys(r.name for r in results if r.case.axis == "xyz"))
    fig, axes = subplots(1, 2, figsize=(11, 3.8))
    width = 0.8 / len(names)
    for i, c in enumerate(names):
        ts, os_ = [], []
        for v in variants:
            r = next((r for r in results if r.name == c
                      and r.case.axis == "xyz" and r.case.variant == v), None)
            if r is None:
                ts.append(np.nan)
                os_.append(np.nan)
                continue
            ts.append(max(f["settling_time_s"] for f in r.figures.values()))
            os_.append(min(200.0, max(f["overshoot_percent"] for f in r.figures.values())))
        x = np.arange(len(variants)) + (i - (len(names) - 1) / 2) * width
        axes[0].bar(x, ts, width, label=c)
        axes[1].bar(x, os_, width, label=c)
    for ax, name in zip(axes, ("settling time (2 %) [s]", "overshoot [%]")):
        ax.set_xticks(np.arange(len(variants)), variants, rotation=35, ha="right", fontsize=7)
        ax.set_ylabel(name)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("3D step (2, 3, 10) m under the robustness variants", fontsize=9)
    fig.tight_layout()
    save(fig, path)
