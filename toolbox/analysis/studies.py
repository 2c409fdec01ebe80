"""The quad-rotor's step studies and comparison: the fuzzy, PID and LQR
controllers on the same plant, with robustness cases.

A study is a list of :class:`Case` (a controller, a step along an axis, a
variant): the short form of a loop of the quad-rotor model
(:func:`case_loop`, a :class:`toolbox.loops.Loop` built in memory).
:func:`run_case` flies it through
:func:`toolbox.analysis.loop_studies.run_loop`, the engine of the loop
files' studies, and :func:`compare_study` compares cases through
:func:`toolbox.analysis.compare.compare`, the loop files' comparison: the
same outputs, in parallel (:mod:`toolbox.analysis.sweep`), the same numbers
on every rerun (fixed seeds).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox.analysis.compare import OUTCOMES, TUMBLE_RAD, CompareItem, Comparison, compare, outcome, table, write_step
from toolbox.analysis.loop_studies import LoopRun, run_loop
from toolbox.control import CONTROLLERS, make_controller
from toolbox.errors import ToolboxError
from toolbox.plants.models import Variant

__all__ = ["Case", "CaseFigures", "CaseResult", "CONTROLLERS", "AXES", "Variant", "VARIANTS",
           "OUTCOMES", "TUMBLE_RAD", "outcome", "make_controller", "run_case", "case_run",
           "case_item", "case_loop", "step_label", "step_study", "compare_cases", "select_cases",
           "compare_study", "tuned_gains"]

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
        """The case in file names and a comparison's outcomes: controller,
        gains, axis, size, variant (``pid_tuned_xyz_10_wind``)."""
        c = Path(self.controller).stem if self.controller.endswith(".fmu") else self.controller
        g = f"_{Path(self.gains).stem.removeprefix(c + '_')}" if self.gains else ""
        return f"{c}{g}_{self.axis}_{self.size:g}_{self.variant}"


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

    def _repr_html_(self) -> str:
        """Jupyter shows a case's run as its row of a comparison's table."""
        from toolbox.report_html import markdown_to_html

        common = {k: v for k, v in vars(self.common).items()
                  if k in ("control_effort_N2s", "peak_tilt_rad", "time_in_saturation_s")}
        return markdown_to_html(table([{"controller": self.name, "variant": self.case.variant,
                                        "status": self.common.status, "figures": self.figures,
                                        "common": common, "outcome": self.outcome}]))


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
                      seed=case.seed, name=case.label.replace(".", "_"))


def case_item(case: Case) -> CompareItem:
    """The case as a run of a comparison (:func:`toolbox.analysis.compare.compare`)."""
    loop = case_loop(case)
    return CompareItem(loop, next(iter(loop.controllers)), _variant(case), step_label(case),
                       case.label, case.name)


def step_label(case: Case) -> str:
    """The step of a case as tables show it: ``x 1``, ``yaw 0.5``, ``xyz 10``
    (m, rad for yaw; an xyz step of size s goes to (0.2, 0.3, 1.0) s)."""
    return f"{case.axis} {case.size:g}"


def case_run(case: Case) -> LoopRun:
    """Fly one case: :func:`toolbox.analysis.loop_studies.run_loop` of its loop."""
    item = case_item(case)
    return run_loop(item.loop, item.controller, item.variant)


def run_case(case: Case) -> CaseResult:
    """Run one case; the figures per axis and the responses."""
    r = case_run(case)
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
    return CaseResult(case, case.name, figures, common, responses, outcome(r.summary()))


def step_study(controller: str, axis: str, size: float, out: Path, **kw) -> dict:
    """One step response of the quad-rotor, written as a loop file's step
    study is (:func:`toolbox.analysis.compare.write_step`): ``summary.json``
    (the case, the figures per output, the outcome), ``response.csv``,
    ``step.png``, ``table.md``."""
    case = Case(controller, axis, size, **kw)
    r = case_run(case)
    return write_step(out, r, case_loop(case), f"{case.name}: step {step_label(case)}, "
                      f"{case.variant}", {"case": vars(case)})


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


def compare_study(out: Path, *, scheduler: str | None = None, workers: int | None = None,
                  progress: bool = True, cases: list[Case] | None = None,
                  tuned: str | Path | None = None) -> Comparison:
    """Run the comparison through :func:`toolbox.analysis.compare.compare`
    and write its outputs (``tuned``: as :func:`compare_cases`; ``cases``: any
    list of :class:`Case`, e.g. from :func:`select_cases`); a run's label is
    its case's (:attr:`Case.label`), its step :func:`step_label`."""
    cases = cases or compare_cases(tuned=tuned)
    return compare([case_item(c) for c in cases], out,
                   title="fuzzy against PID and LQR on the quad-rotor (OS4)",
                   variants={k: v.doc for k, v in VARIANTS.items()},
                   about={"cases": [vars(c) for c in cases]}, workers=workers,
                   progress=progress, scheduler=scheduler)
