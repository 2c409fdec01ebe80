"""Monte Carlo robustness study: thousands of flights per controller with
the plant's parameters, the wind and the sensor noise drawn at random.

The study file (``studies/montecarlo.toml``, a ``[montecarlo]`` table)
gives the number of flights, the seed, the step and the distributions
(uniform, or normal clipped to bounds) of the mass and inertia factors and
of a steady horizontal wind force; every flight also has seeded sensor
noise. Each controller's flights run as batches of the fused closed loop
(:meth:`toolbox.core.fused_loop.FusedLoop.batch`: controller at 100 Hz, plant
RK4 at 1 kHz, one compiled call per chunk of flights), the chunks spread
over local processes or a Dask cluster (:func:`toolbox.analysis.sweep.run_parallel`).

Per controller: the failure rate (not settled inside the band by the end,
tumbling past the tilt limit, or saturated longer than the limit; each
kind counted), the rate of overshoot above the limit, and the 5th, 50th
and 95th percentiles of settling time, overshoot, IAE, peak tilt and
control effort; ``summary.json`` (the same for the same seed),
``flights.csv`` (every flight's parameters and figures), ``metrics.png``
(box plots, the controllers side by side) and ``worst.png`` (the worst
flights' responses).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox import config
from toolbox.analysis.metrics import percentiles

__all__ = ["MonteCarloStudy", "load_study", "draw", "run_chunk", "montecarlo_study",
           "METRICS"]

#: the figures per flight: key -> (label, unit)
METRICS = {"settling_to_target_s": ("settling time (2 %, slowest axis)", "s"),
           "overshoot_of_target_percent": ("overshoot (largest axis)", "%"),
           "iae_m_s": ("IAE (sum over the axes)", "m s"),
           "peak_tilt_rad": ("peak tilt", "rad"),
           "effort_N2s": ("control effort", "N2 s")}
#: flights per batch (one compiled call per chunk of super-steps for all of them)
BATCH = 100
_LOOPS: dict = {}            # per process: the fused loop of each controller and study


def _dist():
    return config.Table({"dist": config.Text(("uniform", "normal")),
                         "low": config.Number(), "high": config.Number(),
                         "mean": config.Number(default=config.OMIT),
                         "std": config.Number(min=0, default=config.OMIT)})


PARAMETERS = ("mass", "inertia", "wind_force", "wind_direction")


def study_schema() -> config.Table:
    return config.Table({"montecarlo": config.Table({
        "samples": config.Number(integer=True, min=1, max=1_000_000, default=1000),
        "seed": config.Number(integer=True, min=0, default=1),
        "stop": config.Number("s", gt=0, max=600, default=15.0),
        "axis": config.Text(("x", "y", "z", "xyz"), default="xyz"),
        "size": config.Number("m", nonzero=True, min=-100, max=100, default=10.0),
        "parameters": config.Table({k: _dist() for k in PARAMETERS}),
        "noise": config.Table({k: config.Number(u, min=0) for k, u in
                               (("pos", "m"), ("vel", "m/s"), ("att", "rad"),
                                ("rates", "rad/s"))}),
        "failure": config.Table({
            "settle_band": config.Number(gt=0, lt=1, default=0.02),
            "max_tilt": config.Number("rad", gt=0, default=1.2),
            "max_saturation": config.Number("s", min=0, default=1.0),
            "overshoot_limit": config.Number("%", min=0, default=5.0)})})})


@dataclass(frozen=True)
class MonteCarloStudy:
    """A study file, checked."""

    samples: int
    seed: int
    stop: float
    axis: str
    size: float
    parameters: dict
    noise: dict
    failure: dict
    path: str = ""
    step: float = 0.01           # s: the controller's period; the plant's RK4 at 1 kHz


def default_study() -> Path:
    from toolbox.resources import studies_dir

    return studies_dir() / "montecarlo.toml"


def load_study(path=None) -> MonteCarloStudy:
    """The study file (default ``studies/montecarlo.toml``), checked."""
    path = Path(path) if path is not None else default_study()
    data = config.load(path, study_schema(), "Monte Carlo study")["montecarlo"]
    for name, d in data["parameters"].items():
        where = f"montecarlo.parameters.{name}"
        if not d["low"] <= d["high"]:
            raise config.ConfigError(path, where, "low <= high",
                                     f"low {d['low']:g}, high {d['high']:g}")
        if d["dist"] == "normal" and not {"mean", "std"} <= set(d):
            raise config.ConfigError(path, where, "mean and std for a normal distribution",
                                     "no " + " and no ".join(k for k in ("mean", "std")
                                                             if k not in d))
        if name in ("mass", "inertia") and d["low"] <= 0:
            raise config.ConfigError(path, f"{where}.low", "a factor > 0", f"{d['low']:g}")
    return MonteCarloStudy(path=str(path), **data)


def draw(study: MonteCarloStudy, n: int | None = None, seed: int | None = None) -> dict:
    """``{parameter: array (n,)}``, independent draws (the study's seed), and
    ``noise_seed`` per flight."""
    n = study.samples if n is None else n
    rng = np.random.default_rng(study.seed if seed is None else seed)
    out = {}
    for name in PARAMETERS:
        d = study.parameters[name]
        if d["dist"] == "uniform":
            out[name] = rng.uniform(d["low"], d["high"], n)
        else:
            out[name] = np.clip(rng.normal(d["mean"], d["std"], n), d["low"], d["high"])
    out["noise_seed"] = rng.integers(0, 2 ** 31, n)
    return out


# ------------------------------------------------------------ one chunk
def _diagram(controller: str, study: MonteCarloStudy):
    from toolbox.analysis.studies import Case, build_case
    from toolbox.core.library import Constant

    case = Case(controller, study.axis, study.size, "noise", stop=study.stop, step=study.step)
    d, ref, _, p = build_case(case)
    for sig, std in study.noise.items():
        if f"noise_{sig}" in d.blocks:
            d.blocks[f"noise_{sig}"].std[:] = std
    d.add(Constant("wind", np.zeros(3), unit="N"))
    d.connect("wind.y", "plant.F_ext")
    return d, ref, p


def _flight_params(draws: dict, i: int, p: dict, noise_blocks) -> tuple[dict, dict]:
    a, f = draws["wind_direction"][i], draws["wind_force"][i]
    params = {"plant.m": p["m"] * draws["mass"][i],
              **{f"plant.{k}": p[k] * draws["inertia"][i] for k in ("Ixx", "Iyy", "Izz")},
              "wind": [f * math.cos(a), f * math.sin(a), 0.0]}
    base = int(draws["noise_seed"][i])
    seeds = {q: base * 10 + k for k, q in enumerate(noise_blocks)}
    return params, seeds


def run_chunk(task) -> list[dict]:
    """The figures of flights ``indices`` of one controller (a worker's
    task: ``(controller, study, draws, indices, keep)``); with ``keep`` the
    responses too."""
    from toolbox.analysis.metrics import step_metrics
    from toolbox.core.fused_loop import FusedLoop

    controller, study, draws, indices, keep = task
    key = (controller, study.stop, study.step, study.axis, study.size,
           tuple(sorted(study.noise.items())))
    if key not in _LOOPS:                # built once per process (the compiled code is cached)
        d, ref, p = _diagram(controller, study)
        loop = FusedLoop.of(d, study.step, record=("plant.pos", "plant.att", "plant.thrust",
                                                   "plant.saturation"))
        _LOOPS[key] = (loop, ref, p, [q for q in loop.system.blocks if q.startswith("noise_")])
    loop, ref, p, noise = _LOOPS[key]
    flights = [_flight_params(draws, i, p, noise) for i in indices]
    n = round(study.stop / study.step)
    t, out = loop.batch(n, params=[f[0] for f in flights], seeds=[f[1] for f in flights],
                        threads=1)
    pos, att, F = out["plant.pos"], out["plant.att"], out["plant.thrust"]
    sat = out["plant.saturation"]
    fail = study.failure
    moving = [k for k in range(3) if ref[k] != 0]
    rows = []
    for b, i in enumerate(indices):
        hover = flights[b][0]["plant.m"] * p["g"] / 4
        finite = bool(np.isfinite(pos[b]).all() and np.isfinite(att[b]).all())
        tilt = float(np.nanmax(np.abs(att[b, :, :2]))) if finite else math.inf
        figs = [step_metrics(t, pos[b, :, k], 0.0, ref[k], settling=fail["settle_band"])
                for k in moving] if finite else []
        settled = finite and all(math.isfinite(f["settling_to_target_s"]) for f in figs)
        sat_s = float(np.any(np.abs(sat[b]) > 1e-9, axis=1).sum() * study.step) if finite \
            else math.inf
        reasons = [r for r, bad in (("diverged", not finite), ("not settled", not settled),
                                    ("tumbling", tilt > fail["max_tilt"]),
                                    ("saturated", sat_s > fail["max_saturation"])) if bad]
        row = {"flight": int(i), "mass_factor": float(draws["mass"][i]),
               "inertia_factor": float(draws["inertia"][i]),
               "wind_force_N": float(draws["wind_force"][i]),
               "wind_direction_rad": float(draws["wind_direction"][i]),
               "noise_seed": int(draws["noise_seed"][i]),
               "settling_to_target_s": max(f["settling_to_target_s"] for f in figs) if settled else math.nan,
               "overshoot_of_target_percent": max(f["overshoot_of_target_percent"] for f in figs) if finite
               else math.nan,
               "iae_m_s": sum(f["iae"] for f in figs) if finite else math.nan,
               "peak_tilt_rad": tilt,
               "effort_N2s": float(np.trapezoid(((F[b] - hover) ** 2).sum(axis=1), t))
               if finite else math.nan,
               "saturation_s": sat_s, "failed": bool(reasons), "reasons": reasons}
        if keep:
            row["response"] = {"time": t.tolist(), "pos": pos[b].tolist()}
        rows.append(row)
    return rows


# ---------------------------------------------------------------- study
@dataclass
class ControllerFigures:
    """One controller's flights, summed up."""

    flights: int
    failure_rate: float
    failures: dict                      # reason -> count
    overshoot_above_limit_rate: float
    percentiles: dict                   # metric -> {"p5", "p50", "p95"} over the good flights
    worst: list = field(default_factory=list)     # flight numbers, worst first


@dataclass
class MonteCarloResult:
    study: str
    samples: int
    seed: int
    stop_s: float
    step_s: float
    distributions: dict
    noise: dict
    failure_limits: dict
    controllers: dict                   # name -> ControllerFigures
    wall_time_s: float = 0.0


def _figures(rows: list[dict], study: MonteCarloStudy) -> ControllerFigures:
    good = [r for r in rows if not r["failed"]]
    reasons: dict = {}
    for r in rows:
        for why in r["reasons"]:
            reasons[why] = reasons.get(why, 0) + 1
    pct = {}
    for m in METRICS:
        pct[m] = percentiles([r[m] for r in good]) or dict.fromkeys(("p5", "p50", "p95"))
    worst = sorted(rows, key=lambda r: (not r["failed"], -np.nan_to_num(r["iae_m_s"],
                                                                          nan=np.inf)))
    return ControllerFigures(
        flights=len(rows), failure_rate=sum(r["failed"] for r in rows) / len(rows),
        failures=dict(sorted(reasons.items())),
        overshoot_above_limit_rate=sum(np.nan_to_num(r["overshoot_of_target_percent"], nan=np.inf)
                                       > study.failure["overshoot_limit"] for r in rows)
        / len(rows),
        percentiles=pct, worst=[r["flight"] for r in worst[:3]])


def montecarlo_study(out, *, controllers=("fuzzy", "fuzzy_i", "pid", "lqr"),
                     study: MonteCarloStudy | str | Path | None = None,
                     samples: int | None = None, seed: int | None = None,
                     scheduler: str | None = None, workers: int | None = None,
                     progress: bool = True) -> MonteCarloResult:
    """Run the study (``samples`` and ``seed`` override the file's) and write
    its outputs to ``out`` (as a whole: :func:`toolbox.report.output_folder`)."""
    from dataclasses import replace

    from toolbox.analysis.sweep import run_parallel
    from toolbox.control import controller_kind
    from toolbox.report import output_folder, write_summary

    if not isinstance(study, MonteCarloStudy):
        study = load_study(study)
    if samples is not None:
        study = replace(study, samples=int(config.check(
            samples, config.Number(integer=True, min=1, max=1_000_000), "--samples")))
    if seed is not None:
        study = replace(study, seed=int(config.check(seed, config.Number(integer=True, min=0),
                                                     "--seed")))
    for c in controllers:
        controller_kind(c)
    draws = draw(study)
    wall = time.perf_counter()
    for c in controllers:       # compiled here once (cached): the workers load them
        run_chunk((c, study, draws, [0], False))
    chunks = [(c, study, draws, list(range(a, min(a + BATCH, study.samples))), False)
              for c in controllers for a in range(0, study.samples, BATCH)]
    results = run_parallel(run_chunk, chunks, scheduler=scheduler, workers=workers,
                           progress=progress, units=[len(ch[3]) for ch in chunks],
                           unit="flight")
    rows = {c: [] for c in controllers}
    for (c, *_), r in zip(chunks, results):
        rows[c].extend(r)
    figures = {c: _figures(rows[c], study) for c in controllers}
    worst = {c: run_chunk((c, study, draws, figures[c].worst, True)) for c in controllers}
    wall = time.perf_counter() - wall
    result = MonteCarloResult(Path(study.path).name, study.samples, study.seed, study.stop,
                              study.step, study.parameters, study.noise, study.failure,
                              figures, wall)
    with output_folder(out) as folder:
        _write_flights(folder / "flights.csv", rows)
        _plot_metrics(folder / "metrics.png", rows, study)
        _plot_worst(folder / "worst.png", worst, study)
        write_summary(folder, result)
    return result


def _write_flights(path, rows) -> None:
    from toolbox.files import atomic_write

    cols = ["controller", "flight", "mass_factor", "inertia_factor", "wind_force_N",
            "wind_direction_rad", "noise_seed", *METRICS, "saturation_s", "failed", "reasons"]
    lines = [",".join(cols)]
    for c, rs in rows.items():
        for r in rs:
            vals = [c] + [repr(r[k]) if isinstance(r[k], float) else str(r[k])
                          for k in cols[1:-1]] + [";".join(r["reasons"])]
            lines.append(",".join(vals))
    atomic_write(path, "\n".join(lines) + "\n")


def _plot_metrics(path, rows, study) -> None:
    from toolbox.report import save, subplots

    names = list(rows)
    fig, axes = subplots(1, len(METRICS), figsize=(3.0 * len(METRICS), 3.6))
    for ax, (m, (label, unit)) in zip(axes, METRICS.items()):
        data = []
        for c in names:
            v = np.array([r[m] for r in rows[c] if not r["failed"]], float)
            data.append(v[np.isfinite(v)] if len(v) else np.zeros(0))
        ax.boxplot([d if len(d) else [np.nan] for d in data], whis=(5, 95), showfliers=False)
        for k, c in enumerate(names, start=1):
            bad = np.array([r[m] for r in rows[c] if r["failed"]], float)
            shown = bad[np.isfinite(bad)]
            if len(shown):                       # failed flights, where the figure exists
                ax.plot(np.full(len(shown), k), shown, "x", color="tab:red", ms=4,
                        label="failed flights" if k == 1 else None)
            n_bad = int(sum(r["failed"] for r in rows[c]))
            if n_bad:
                note = f"all {n_bad}\nfailed" if n_bad == len(rows[c]) else f"{n_bad} failed"
                ax.text(k, 0.98, note, transform=ax.get_xaxis_transform(), ha="center",
                        va="top", fontsize=6, color="tab:red")
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize=7)
        ax.set_title(f"{label} [{unit}]", fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    rates = ", ".join(f"{c} {100 * sum(r['failed'] for r in rows[c]) / len(rows[c]):.1f} %"
                      for c in names)
    fig.suptitle(f"{study.samples} flights per controller (boxes: the good flights, whiskers "
                 f"5-95 %; x: failed flights); failure rates: {rates}", fontsize=9)
    fig.tight_layout()
    save(fig, path)


def _plot_worst(path, worst, study) -> None:
    from toolbox.report import save, subplots

    fig, axes = subplots(1, len(worst), figsize=(3.6 * len(worst), 3.2), squeeze=False)
    for ax, (c, rs) in zip(axes[0], worst.items()):
        for r in rs:
            t = np.array(r["response"]["time"])
            d = np.linalg.norm(np.array(r["response"]["pos"]), axis=1)
            ax.plot(t, d, label=f"#{r['flight']}" + (" (failed)" if r["failed"] else ""))
        ax.set_title(f"{c}: worst flights", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("distance from start [m]")
    fig.tight_layout()
    save(fig, path)
