"""Control-design studies: step responses of the fuzzy, PID and LQR
controllers on the same plant, and their comparison with robustness cases.

A study is a list of :class:`Case`; :func:`run_case` builds the diagram
(reference, noise, controller, plant, wind), runs it through the master
and returns the figures and the responses. Cases are independent, so
:func:`compare_study` runs them in parallel (:mod:`toolbox.analysis.sweep`)
and gives the same numbers on every rerun (fixed seeds).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from toolbox.analysis.metrics import step_metrics
from toolbox.analysis.sweep import run_parallel
from toolbox.core import Diagram, Master
from toolbox.core.library import Constant, GaussianNoise, Source
from toolbox.core.result import atomic_write
from toolbox.errors import ToolboxError
from toolbox.plotting import save, subplots

__all__ = ["Case", "CONTROLLERS", "AXES", "VARIANTS", "make_controller", "run_case",
           "step_study", "compare_cases", "compare_study", "tuned_gains"]

CONTROLLERS = ("fuzzy", "fuzzy_i", "pid", "lqr")
AXES = ("x", "y", "z", "yaw", "xyz")
#: robustness variants of the comparison: plant changes, disturbances, noise
VARIANTS = {
    "nominal": "the design plant",
    "mass+30%": "mass 1.3 times the design value",
    "mass-20%": "mass 0.8 times the design value",
    "inertia+30%": "Ixx, Iyy, Izz 1.3 times",
    "inertia-30%": "Ixx, Iyy, Izz 0.7 times",
    "wind": "constant 0.5 N force along +x and 0.3 N along +y (world frame)",
    "gust": "1-cos gust of 1.0 N peak along +x from t = 4 s to t = 6 s",
    "noise": "Gaussian sensor noise: 0.02 m, 0.05 m/s, 0.005 rad, 0.02 rad/s (seeded)",
    "thrust-limit": "rotor thrust limited to 1.5 times hover",
}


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


def make_controller(kind: str, name: str = "ctrl", *, jit: bool = False, gains: str = "",
                    design=()):
    """A controller block by name: ``fuzzy``, ``fuzzy_i`` (with integral
    action), ``pid`` or ``lqr``, or a
    controller FMU (a path ending in ``.fmu``) with the controllers' ports
    (:mod:`toolbox.control.common`: inputs ``ref``, ``pos``, ``vel``, ``att``
    and optionally ``yaw_ref`` and ``rates``; output ``F``), sampled at its
    default experiment's step size.

    ``gains`` names the gain file (``models/fuzzy/<gains>.toml`` for the
    fuzzy controllers, ``models/control/<gains>.toml`` for PID and LQR, or a
    path; default ``seed``, ``pid``, ``lqr``); ``design`` (a mapping or
    ``(name, value)`` pairs) overrides design parameters of that file: the
    PID targets, the LQR weights, the fuzzy modules' gains per group
    (``vel_xy.S_e``...) or design targets (``ti_vel``)."""
    from dataclasses import fields, replace

    design = dict(design)
    if str(kind).endswith(".fmu"):
        if gains or design:
            raise ToolboxError(f"controller FMU '{kind}' takes no gain file or design "
                               "parameters: set its parameters in the FMU")
        return _controller_fmu(kind, name)
    if kind in ("fuzzy", "fuzzy_i"):
        from toolbox.control.fuzzy_controller import FuzzyController, FuzzyIController
        cls = FuzzyController if kind == "fuzzy" else FuzzyIController
        return cls(name, gains or "seed", jit=jit, design=design)
    if kind in ("pid", "lqr"):
        from toolbox.control.lqr import LqrController, load_lqr_weights
        from toolbox.control.pid import PidController, load_pid_targets
        load, cls = ((load_pid_targets, PidController) if kind == "pid"
                     else (load_lqr_weights, LqrController))
        values = load(gains or kind)
        known = {f.name for f in fields(values)}
        bad = sorted(set(design) - known)
        if bad:
            raise ToolboxError(f"unknown {kind} design parameter '{bad[0]}': use one of "
                               f"{', '.join(sorted(known))}")
        values = replace(values, **{k: float(v) for k, v in design.items()})
        return cls(name, values, jit=jit)
    raise ToolboxError(f"unknown controller '{kind}': use one of {', '.join(CONTROLLERS)}")


def _controller_fmu(path: str, name: str):
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(path, name)
    de = blk.model_description.defaultExperiment
    period = float(de.stepSize) if de is not None and de.stepSize is not None else None
    blk.close()
    blk = FmuBlock(path, name, sample_period=period)
    ins, outs = {p.name for p in blk.inputs}, {p.name for p in blk.outputs}
    missing = sorted(({"ref", "pos", "vel", "att"} - ins) | ({"F"} - outs))
    if missing:
        blk.close()
        raise ToolboxError(f"controller FMU '{path}' lacks the port(s) {', '.join(missing)}: a "
                           "controller FMU needs inputs ref, pos, vel, att (3 each; yaw_ref and "
                           "rates optional) and output F (4 rotor thrusts, N)")
    return blk


def _plant_block(case: Case, model, variant_params: dict):
    """The plant of a case: the CasADi block, its exported FMU, or an FMU file."""
    from toolbox.plants import CasadiBlock

    if case.plant == "native":
        return CasadiBlock(model, "plant")
    from toolbox.fmi import FmuBlock

    if case.plant == "fmu":
        import tempfile

        from toolbox.fmi.export import export_fmu

        folder = Path(tempfile.mkdtemp(prefix="toolbox-plant-"))
        path = export_fmu(model, folder / "quadrotor.fmu", 2, substeps=10, step_size=case.step)
        blk = FmuBlock(path, "plant")
        import shutil
        shutil.rmtree(folder, ignore_errors=True)      # the block has its own copy
        return blk
    if not case.plant.endswith(".fmu"):
        raise ToolboxError(f"unknown plant '{case.plant}': use 'native', 'fmu' or the path of a "
                           "plant FMU")
    blk = FmuBlock(case.plant, "plant")
    missing = sorted(({"F"} - {p.name for p in blk.inputs}) |
                     ({"pos", "vel", "att", "rates"} - {p.name for p in blk.outputs}))
    lacking = sorted(set(variant_params) - set(blk.p))
    if missing or lacking:
        blk.close()
        raise ToolboxError(f"plant FMU '{case.plant}' lacks "
                           + (f"the port(s) {', '.join(missing)}" if missing else
                              f"the parameter(s) {', '.join(lacking)} of variant "
                              f"'{case.variant}'"))
    for k, v in variant_params.items():
        blk.set_param(k, v)
    return blk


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


def _plant_params(variant: str, p: dict) -> dict:
    if variant == "mass+30%":
        return {"m": 1.3 * p["m"]}
    if variant == "mass-20%":
        return {"m": 0.8 * p["m"]}
    if variant in ("inertia+30%", "inertia-30%"):
        f = 1.3 if variant == "inertia+30%" else 0.7
        return {k: f * p[k] for k in ("Ixx", "Iyy", "Izz")}
    if variant == "thrust-limit":
        return {"F_max": 1.5 * p["m"] * p["g"] / 4}
    return {}


def build_case(case: Case):
    """The diagram of a case, with its reference ``(ref, yaw)``."""
    from toolbox.plants import build_model
    from toolbox.plants.vehicle import load_vehicle

    if case.variant not in VARIANTS:
        raise ToolboxError(f"unknown variant '{case.variant}': use one of {', '.join(VARIANTS)}")
    p = load_vehicle("os4").values()
    ref, yaw = _reference(case)
    changes = _plant_params(case.variant, p)
    model = build_model(disturbance=True, params=changes)
    ctrl = make_controller(case.controller, gains=case.gains, design=case.design)
    plant = _plant_block(case, model, changes)
    d = Diagram(case.label)
    d.add(Constant("ref", ref, unit="m"), ctrl, plant)
    d.connect("ref.y", "ctrl.ref")
    if any(q.name == "yaw_ref" for q in ctrl.inputs):
        d.add(Constant("yaw_ref", float(yaw), unit="rad"))
        d.connect("yaw_ref.y", "ctrl.yaw_ref")
    elif yaw != 0:
        raise ToolboxError(f"controller '{case.controller}' has no yaw_ref input: it cannot "
                           "take a yaw step")
    d.connect("ctrl.F", "plant.F")
    std = {"pos": 0.02, "vel": 0.05, "att": 0.005, "rates": 0.02}
    for k, (sig, unit) in enumerate((("pos", "m"), ("vel", "m/s"), ("att", "rad"),
                                     ("rates", "rad/s"))):
        if not any(q.name == sig for q in ctrl.inputs):
            continue                                  # an FMU controller without rates
        if case.variant == "noise":
            d.add(GaussianNoise(f"noise_{sig}", std[sig], shape=(3,), unit=unit,
                                seed=case.seed * 10 + k, sample_period=ctrl.sample_period))
            d.connect(f"plant.{sig}", f"noise_{sig}.u")
            d.connect(f"noise_{sig}.y", f"ctrl.{sig}")
        else:
            d.connect(f"plant.{sig}", f"ctrl.{sig}")
    if case.variant == "wind":
        d.add(Constant("wind", np.array([0.5, 0.3, 0.0]), unit="N"))
    elif case.variant == "gust":
        def gust(t):
            a = 0.0 if not 4.0 <= t <= 6.0 else 0.5 * (1 - math.cos(math.pi * (t - 4.0)))
            return np.array([a, 0.0, 0.0])
        d.add(Source("wind", gust, shape=(3,), unit="N"))
    if case.variant in ("wind", "gust"):
        if not any(q.name == "F_ext" for q in plant.inputs):
            raise ToolboxError(f"plant '{case.plant}' has no input F_ext: it cannot take the "
                               f"'{case.variant}' variant")
        d.connect("wind.y", "plant.F_ext")
    return d, ref, yaw, p


def run_case(case: Case) -> dict:
    """Run one case; the figures per axis and the responses (time-first lists)."""
    from toolbox.errors import SimulationError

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
    hover = p["m"] * p["g"] / 4
    F = res["plant.thrust"]
    sat = np.any(np.abs(res["plant.saturation"]) > 1e-9, axis=1)
    common = {"control_effort_N2s": float(np.trapezoid(((F - hover) ** 2).sum(axis=1), t)),
              "peak_tilt_rad": float(np.abs(att[:, :2]).max()),
              "time_in_saturation_s": float(sat.sum() * case.step),
              "final_position_m": pos[-1].tolist(),
              "max_position_error_m": float(np.abs(pos - ref).max()),
              "status": status, "wall_time_s": wall}
    every = max(1, int(round(0.01 / case.step)))      # responses at 100 Hz
    responses = {"time": t[::every].tolist(), "pos": pos[::every].tolist(),
                 "att": att[::every].tolist(), "F": F[::every].tolist()}
    return {"case": asdict(case), "name": case.name, "figures": figures, "common": common,
            "responses": responses}


def _write_case_csv(out: Path, r: dict) -> None:
    resp = r["responses"]
    rows = ["time,x,y,z,phi,theta,psi,F1,F2,F3,F4"]
    for t, p, a, f in zip(resp["time"], resp["pos"], resp["att"], resp["F"]):
        rows.append(",".join(repr(float(v)) for v in [t, *p, *a, *f]))
    atomic_write(out / "responses" / f"{Case(**r['case']).label}.csv", "\n".join(rows) + "\n")


def _strip(r: dict) -> dict:
    return _json_safe({k: v for k, v in r.items() if k != "responses"})


def _json_safe(obj):
    """NaN and infinity become null (JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def step_study(controller: str, axis: str, size: float, out: Path, **kw) -> dict:
    """One step response: figures to ``summary.json``, a CSV and a plot."""
    case = Case(controller, axis, size, **kw)
    r = run_case(case)
    out = Path(out)
    (out / "summary.json").unlink(missing_ok=True)      # written last: none = unfinished
    _write_case_csv(out, r)
    _plot_overlay(out / f"step_{axis}.png", [r], axis)
    summary = _strip(r)
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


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
    from toolbox.plants.vehicle import models_dir

    out = {}
    for c in CONTROLLERS:
        if folder == "":
            sub = "fuzzy" if c.startswith("fuzzy") else "control"
            path, gains = models_dir() / sub / f"{c}_tuned.toml", f"{c}_tuned"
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
                  tuned: str | Path | None = None) -> dict:
    """Run the comparison, write ``summary.json``, ``table.md``, CSVs and plots
    (``tuned``: as :func:`compare_cases`)."""
    out = Path(out)
    cases = cases or compare_cases(tuned=tuned)
    wall = time.perf_counter()
    results = run_parallel(run_case, cases, scheduler=scheduler, workers=workers,
                           progress=progress)
    wall = time.perf_counter() - wall
    (out / "summary.json").unlink(missing_ok=True)      # written last: none = unfinished
    for r in results:
        _write_case_csv(out, r)
    summary = {"study": "fuzzy against PID and LQR on the quad-rotor (OS4)",
               "variants": VARIANTS, "wall_time_s": wall,
               "runs": [_strip(r) for r in results]}
    for axis in AXES:
        rs = [r for r in results if r["case"]["axis"] == axis
              and r["case"]["variant"] == "nominal"]
        if rs:
            _plot_overlay(out / f"step_{axis}.png", rs, axis)
    _plot_chart(out / "figures.png", results)
    atomic_write(out / "table.md", _table(results))
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


def _table(results) -> str:
    head = ("| controller | step | size | variant | axis | rise s | settle s | overshoot % | "
            "IAE | effort N2s | peak tilt rad | sat s |")
    lines = ["# Fuzzy against PID and LQR", "",
             "Sizes in m (rad for yaw); an xyz step of size s goes to (0.2, 0.3, 1.0) s.", "",
             head, "|" + "---|" * 12]
    for r in results:
        c, com = r["case"], r["common"]
        for ax, f in r["figures"].items():
            lines.append(f"| {r['name']} | {c['axis']} | {c['size']:g} | {c['variant']} | {ax} | "
                         f"{f['rise_time_s']:.2f} | {f['settling_time_s']:.2f} | "
                         f"{f['overshoot_percent']:.1f} | {f['iae']:.3f} | "
                         f"{com['control_effort_N2s']:.3f} | {com['peak_tilt_rad']:.3f} | "
                         f"{com['time_in_saturation_s']:.2f} |")
    return "\n".join(lines) + "\n"


def _plot_overlay(path: Path, results, axis: str) -> None:
    fig, ax = subplots(figsize=(7, 3.5))
    for r in results:
        t = np.array(r["responses"]["time"])
        if axis == "yaw":
            y = np.array(r["responses"]["att"])[:, 2]
        elif axis == "xyz":
            y = np.linalg.norm(np.array(r["responses"]["pos"]), axis=1)
        else:
            y = np.array(r["responses"]["pos"])[:, "xyz".index(axis)]
        ax.plot(t, y, label=r["name"], ls="--" if "(" in r["name"] else "-")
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
    present = {r["case"]["variant"] for r in results if r["case"]["axis"] == "xyz"}
    variants = [v for v in VARIANTS if v in present]
    names = list(dict.fromkeys(r["name"] for r in results if r["case"]["axis"] == "xyz"))
    fig, axes = subplots(1, 2, figsize=(11, 3.8))
    width = 0.8 / len(names)
    for i, c in enumerate(names):
        ts, os_ = [], []
        for v in variants:
            r = next((r for r in results if r["name"] == c
                      and r["case"]["axis"] == "xyz" and r["case"]["variant"] == v), None)
            if r is None:
                ts.append(np.nan)
                os_.append(np.nan)
                continue
            ts.append(max(f["settling_time_s"] for f in r["figures"].values()))
            os_.append(min(200.0, max(f["overshoot_percent"] for f in r["figures"].values())))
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
