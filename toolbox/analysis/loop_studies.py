"""Step and comparison studies on a loop file (:mod:`toolbox.loops`): any
plant, the controllers the file names, the step it asks for, under each of
its variants.

``summary.json`` of a step study has ``figures`` keyed by controlled output
(``rise_time_s``, ``settling_time_s``, ``overshoot_percent``,
``steady_state_error``, ``iae``, ``itae``, ``peak_time_s``, ``reached``,
``diverged``, ``final_value``) and ``saturation_s`` per limited input (the
time the command spent at a limit).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from toolbox.analysis.metrics import step_metrics
from toolbox.loops import Loop, closed_loop, load_loop
from toolbox.report import figure, output_folder, save, write_json

__all__ = ["run_loop", "loop_step_study", "loop_compare_study", "loop_montecarlo_study", "draw"]


def run_loop(loop: Loop | str | Path, controller: str, variant: int | dict | None = None) -> dict:
    """One step response of the loop with ``controller`` under the variant
    of index ``variant`` (None: nominal; or a variant table ``{"name",
    "parameters"}``, as a Monte Carlo draws them)."""
    from toolbox.core import Master

    loop = loop if isinstance(loop, Loop) else load_loop(loop)
    v = variant if isinstance(variant, dict) else \
        loop.variants[variant] if variant is not None else None
    d, plant, targets, start = closed_loop(loop, controller, v["parameters"] if v else None)
    stop = loop.step * max(1, round(loop.duration / loop.step))
    record = [f"plant.{o}" for o in loop.outputs] + [f"ctrl.u{k}" for k in range(len(loop.inputs))]
    wall = time.perf_counter()
    try:
        res = Master(d, loop.step).run(stop, record=record)
    finally:
        close = getattr(plant, "close", None)
        if close:
            close()
    t = res.time
    figures = {}
    for o in loop.outputs:
        y = np.asarray(res[f"plant.{o}"], float)
        m = step_metrics(t, y, start[o], targets[o])
        m["final_value"] = float(y[-1])
        figures[o] = m
    u = np.column_stack([np.asarray(res[f"ctrl.u{k}"], float) for k in range(len(loop.inputs))])
    h = t[1] - t[0] if len(t) > 1 else loop.step
    saturation = {}
    for k, name in enumerate(loop.inputs):
        lo, hi = loop.limit(name)
        if math.isfinite(lo) or math.isfinite(hi):
            at = (u[:, k] <= lo + 1e-12 * max(1, abs(lo))) | (u[:, k] >= hi - 1e-12 * max(1, abs(hi)))
            saturation[name] = float(at.sum() * h)
    return {"loop": loop.title, "controller": controller,
            "kind": loop.controllers[controller]["kind"],
            "variant": v["name"] if v else "nominal", "figures": figures,
            "saturation_s": saturation, "targets": targets, "start": start,
            "time": t, "y": {o: np.asarray(res[f"plant.{o}"], float) for o in loop.outputs},
            "u": {n: u[:, k] for k, n in enumerate(loop.inputs)},
            "wall_s": time.perf_counter() - wall}


def _public(r: dict) -> dict:
    return {k: r[k] for k in ("loop", "controller", "kind", "variant", "figures",
                              "saturation_s", "targets", "start")}


def _csv(path: Path, r: dict) -> None:
    cols = ["time"] + list(r["y"]) + list(r["u"])
    data = np.column_stack([r["time"], *r["y"].values(), *r["u"].values()])
    lines = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def _plot(path: Path, runs: list[dict], title: str) -> None:
    outputs = list(runs[0]["y"])
    inputs = list(runs[0]["u"])
    fig = figure(figsize=(8, 2.6 * (len(outputs) + len(inputs))))
    axes = [fig.add_subplot(len(outputs) + len(inputs), 1, k + 1)
            for k in range(len(outputs) + len(inputs))]
    for r in runs:
        label = r["controller"] + ("" if r["variant"] == "nominal" else f" ({r['variant']})")
        for ax, o in zip(axes, outputs):
            ax.plot(r["time"], r["y"][o], lw=1.1, label=label)
        for ax, n in zip(axes[len(outputs):], inputs):
            ax.plot(r["time"], r["u"][n], lw=0.9, label=label)
    for ax, o in zip(axes, outputs):
        ax.axhline(runs[0]["targets"][o], color="k", lw=0.7, ls=":", label="target")
        ax.set_ylabel(o)
        ax.grid(True, alpha=0.3)
    for ax, n in zip(axes[len(outputs):], inputs):
        ax.set_ylabel(f"command {n}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    save(fig, path)


def loop_step_study(loop_file, out, controller: str | None = None) -> dict:
    """The step of the loop file with one controller (the first of the file
    by default): ``summary.json``, ``response.csv``, ``step.png``."""
    loop = load_loop(loop_file)
    controller = controller or next(iter(loop.controllers))
    r = run_loop(loop, controller)
    summary = {"loop_file": str(loop_file), **_public(r)}
    with output_folder(out) as folder:
        _csv(folder / "response.csv", r)
        _plot(folder / "step.png", [r], f"{loop.title}: step of {', '.join(loop.outputs)}")
        write_json(folder / "summary.json", summary)
    return summary


def _task(item):
    path, controller, variant = item
    r = run_loop(path, controller, variant)
    return r


def loop_compare_study(loop_file, out, *, workers: int | None = None, progress=True,
                       scheduler: str | None = None) -> dict:
    """Every controller of the loop file under the nominal plant and every
    variant: ``summary.json`` (every run's figures), ``table.md``, one CSV
    per run, ``steps.png`` (nominal) and one figure per variant."""
    from toolbox.analysis.sweep import run_parallel

    loop = load_loop(loop_file)
    variants = [None] + list(range(len(loop.variants)))
    items = [(str(loop_file), c, v) for v in variants for c in loop.controllers]
    wall = time.perf_counter()
    runs = run_parallel(_task, items, workers=workers, progress=progress, scheduler=scheduler)
    wall = time.perf_counter() - wall
    summary = {"loop_file": str(loop_file), "title": loop.title,
               "controllers": {c: loop.controllers[c]["kind"] for c in loop.controllers},
               "variants": ["nominal"] + [v["name"] for v in loop.variants],
               "runs": [_public(r) for r in runs]}
    with output_folder(out) as folder:
        (folder / "runs").mkdir()
        for r in runs:
            stem = "".join(ch if ch.isalnum() else "_" for ch in f"{r['controller']}_{r['variant']}")
            _csv(folder / "runs" / f"{stem}.csv", r)
        for vname in summary["variants"]:
            group = [r for r in runs if r["variant"] == vname]
            stem = "steps" if vname == "nominal" else \
                "steps_" + "".join(ch if ch.isalnum() else "_" for ch in vname)
            _plot(folder / f"{stem}.png", group, f"{loop.title}: {vname}")
        (folder / "table.md").write_text(table(runs))
        write_json(folder / "summary.json", summary)
        write_json(folder / "timing.json", {"wall_time_s": wall})
    return summary


def table(runs: list[dict]) -> str:
    """One row per run and controlled output; a run that diverged or never
    settled says so instead of showing figures that would mislead."""
    def num(v, f):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, f)

    rows = ["| controller | variant | output | status | rise [s] | settling [s] | "
            "overshoot [%] | final value | steady-state error | IAE |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        for o, m in r["figures"].items():
            status = "diverged" if m["diverged"] else "not settled" if math.isnan(
                m["settling_time_s"]) else "settled"
            rows.append(f"| {r['controller']} | {r['variant']} | {o} | {status} | "
                        f"{num(m['rise_time_s'], '.3f')} | {num(m['settling_time_s'], '.3f')} | "
                        f"{num(m['overshoot_percent'], '.2f')} | {num(m['final_value'], '.5g')} | "
                        f"{num(m['steady_state_error'], '.3g')} | {num(m['iae'], '.4g')} |")
    return "\n".join(rows) + "\n"


# ---------------------------------------------------------------- Monte Carlo
#: metrics summarised by percentiles
MC_METRICS = ("settling_time_s", "overshoot_percent", "iae", "steady_state_error")


def draw(loop: Loop, samples: int | None = None, seed: int | None = None) -> list[dict]:
    """The Monte Carlo's plants: ``samples`` parameter sets, each parameter of
    ``[montecarlo.parameters]`` uniform between its bounds (seeded), on top of
    the file's ``[plant.parameters]``."""
    mc = loop.montecarlo
    n = samples or mc.get("samples", 100)
    rng = np.random.default_rng(seed if seed is not None else mc.get("seed", 1))
    names = sorted(mc.get("parameters", {}))
    values = {k: rng.uniform(*mc["parameters"][k], size=n) for k in names}
    return [{"name": f"sample {i}", "parameters": {k: float(values[k][i]) for k in names}}
            for i in range(n)]


def _mc_chunk(item):
    path, controller, plants = item
    loop = load_loop(path)
    out = []
    for v in plants:
        r = run_loop(loop, controller, v)
        out.append({"parameters": v["parameters"], "figures": r["figures"],
                    "saturation_s": r["saturation_s"]})
    return out


def loop_montecarlo_study(loop_file, out, *, samples: int | None = None,
                          seed: int | None = None, controllers=None, workers: int | None = None,
                          scheduler: str | None = None, progress=True) -> dict:
    """Every controller of the loop file (or ``controllers``) on ``samples``
    random plants (:func:`draw`), block by block over worker processes (an
    FMU plant included): per controller the failure rate (a response that
    diverged or did not settle in the 2 % band by the end), and the 5th,
    50th and 95th percentiles of settling time, overshoot, IAE and
    steady-state error per output; ``summary.json``, ``samples.csv``."""
    from toolbox.analysis.sweep import run_parallel

    loop = load_loop(loop_file)
    if not loop.montecarlo.get("parameters"):
        from toolbox import config

        raise config.ConfigError(loop.path, "montecarlo.parameters", "parameters to draw: "
                                 "NAME = [low, high]", "none")
    controllers = list(controllers or loop.controllers)
    for c in controllers:
        if c not in loop.controllers:
            from toolbox.errors import ToolboxError

            raise ToolboxError(f"{loop.path}: no controller '{c}'; the file has "
                               + ", ".join(loop.controllers))
    plants = draw(loop, samples, seed)
    size = 25
    items = [(str(loop_file), c, plants[a:a + size]) for c in controllers
             for a in range(0, len(plants), size)]
    wall = time.perf_counter()
    results = run_parallel(_mc_chunk, items, workers=workers, scheduler=scheduler,
                           progress=progress)
    wall = time.perf_counter() - wall
    rows = {c: [] for c in controllers}
    for (_, c, _), r in zip(items, results):
        rows[c].extend(r)
    figures = {}
    for c, rs in rows.items():
        failed = [i for i, r in enumerate(rs) if any(
            m["diverged"] or math.isnan(m["settling_time_s"]) for m in r["figures"].values())]
        per = {}
        for o in loop.outputs:
            per[o] = {}
            for m in MC_METRICS:
                vals = np.array([r["figures"][o][m] for r in rs], float)
                vals = vals[np.isfinite(vals)]
                per[o][m] = ({"p5": float(np.percentile(vals, 5)),
                              "p50": float(np.percentile(vals, 50)),
                              "p95": float(np.percentile(vals, 95))} if len(vals) else None)
        figures[c] = {"failure_rate": len(failed) / len(rs), "failed_samples": failed,
                      "percentiles": per}
    summary = {"loop_file": str(loop_file), "title": loop.title, "samples": len(plants),
               "seed": seed if seed is not None else loop.montecarlo.get("seed", 1),
               "parameters": {k: list(v) for k, v in loop.montecarlo["parameters"].items()},
               "controllers": figures}
    names = sorted(loop.montecarlo["parameters"])
    cols = ["controller", "sample", *names] + [f"{o}.{m}" for o in loop.outputs
                                               for m in MC_METRICS]
    lines = [",".join(cols)]
    for c, rs in rows.items():
        for i, r in enumerate(rs):
            lines.append(",".join([c, str(i), *(repr(r["parameters"][k]) for k in names),
                                   *(repr(float(r["figures"][o][m])) for o in loop.outputs
                                     for m in MC_METRICS)]))
    with output_folder(out) as folder:
        (folder / "samples.csv").write_text("\n".join(lines) + "\n")
        write_json(folder / "summary.json", summary)
        write_json(folder / "timing.json", {"wall_time_s": wall})
    return summary
