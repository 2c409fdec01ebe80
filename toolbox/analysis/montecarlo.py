"""The Monte Carlo robustness study of a loop file: every controller on many
random plants, one engine for every plant (an FMU, a CasADi model, a
built-in model under its own controllers).

A loop file's ``[montecarlo]`` table gives the flights::

    [montecarlo]
    samples = 1000
    seed = 1
    [montecarlo.parameters]           # drawn independently, in this order
    J = [0.008, 0.02]                 # a parameter, uniform between low and high
    mass = { dist = "normal", mean = 1.0, std = 0.1, low = 0.7, high = 1.3,
             scales = ["m"] }         # a factor on parameters' values, normal clipped
    [montecarlo.disturbance]          # a built-in model's disturbance input: a steady
    force = { low = 0.0, high = 1.0 }                # horizontal force, N
    direction = { low = 0.0, high = 6.283185307179586 }   # rad from +x
    [montecarlo.noise]                # a built-in model's measured outputs, seeded per flight
    pos = 0.02
    [montecarlo.failure]
    settle_band = 0.02                # not inside this band of the step by the end: failed
    overshoot_limit = 5.0             # %: counted beside the failures
    [montecarlo.failure.above]        # a figure of the flight above its limit: failed
    peak_tilt_rad = 1.2

``studies/montecarlo.toml`` is the quad-rotor's study in this form (mass and
inertia factors, wind, sensor noise, tumbling and saturation limits).

Each flight is :func:`~toolbox.analysis.loop_studies.run_loop`'s step
response on the drawn plant; where the samples change only the plant's
parameters, a disturbance value and noise seeds, a controller's flights are
one batch of the fused closed loop (one compiled call per chunk of flights,
:meth:`toolbox.core.fused_loop.FusedLoop.batch`), or run one after the other
on the same instances (an FMU plant); the chunks spread over local processes
or a Dask cluster (:func:`toolbox.analysis.sweep.run_parallel`).

A flight's figures: per controlled output ``OUTPUT.settling_to_target_s``,
``.overshoot_of_target_percent``, ``.iae``, ``.steady_state_error``; across
the outputs the slowest settling, the largest overshoot, the summed IAE and
the largest steady-state error under the same names without the output; a
built-in model's own figures (the quad-rotor's ``control_effort_N2s``,
``peak_tilt_rad``, ``time_in_saturation_s``); ``saturation_s.INPUT`` per
limited input. Per controller: the failure rate and the reasons counted
(``diverged``, ``not settled``, ``NAME above LIMIT``), the rate of overshoot
above the limit, the 5th, 50th and 95th percentiles of every figure over the
flights that did not fail, and the three worst flights (failed first, then
the largest IAE). Written: ``summary.json`` (the same for the same seed),
``timing.json``, ``flights.csv`` (every flight's draws and figures),
``table.md``, ``metrics.png`` (box plots, the controllers side by side) and
``worst.png`` (each controller's worst flight).
"""
from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from toolbox import config
from toolbox.analysis.loop_studies import LoopRun, _chosen, _plot, _response, _signals, _stop, run_loop
from toolbox.analysis.metrics import percentiles
from toolbox.errors import SimulationError
from toolbox.loops import Loop, load_loop, loop_diagram, loop_kind, own_controller
from toolbox.report import figure, output_folder, save, write_summary

__all__ = ["default_study", "draw", "flight_figures", "montecarlo_study", "MonteCarloResult",
           "ControllerFigures", "ACROSS", "PER_OUTPUT"]

#: the figures of each controlled output
PER_OUTPUT = ("settling_to_target_s", "overshoot_of_target_percent", "iae",
              "steady_state_error")
#: the figures across the controlled outputs: how each is summed up
ACROSS = {"settling_to_target_s": "the slowest output", "overshoot_of_target_percent":
          "the largest", "iae": "the sum", "steady_state_error": "the largest magnitude"}
#: flights per chunk at most (a chunk is one batch, built once)
BATCH = 100


def default_study() -> Path:
    """``studies/montecarlo.toml``: the quad-rotor's Monte Carlo as a loop file."""
    from toolbox.resources import studies_dir

    return studies_dir() / "montecarlo.toml"


# ---------------------------------------------------------------- the draws
def _sample(rng, d: dict, n: int) -> np.ndarray:
    if d["dist"] == "uniform":
        return rng.uniform(d["low"], d["high"], n)
    return np.clip(rng.normal(d["mean"], d["std"], n), d["low"], d["high"])


def _base_values(loop: Loop, names) -> dict:
    """The values the drawn factors scale: the file's, else the model's."""
    known = dict(loop.parameters)
    if any(p not in known for p in names):
        if loop.plant["builtin"] is not None:
            known = {**loop_kind(loop).nominal(loop.plant["parameter_file"] or ""), **known}
        elif loop.plant["model"] is not None:
            from toolbox.loops import plant_model

            model = plant_model(loop)
            known = {**dict(zip(model.param_names, model.p_values())), **known}
    for p in names:
        if p not in known:
            raise config.ConfigError(loop.path, "montecarlo.parameters", f"a value of {p} in "
                                     "[plant.parameters] (a drawn factor scales it)", "none")
    return known


def draw(loop: Loop, samples: int | None = None, seed: int | None = None) -> list[dict]:
    """The Monte Carlo's flights: per flight ``{"name", "parameters" (the
    plant's values), "drawn" (each drawn value by its name), "force" (the
    disturbance: [fx, fy, 0] N), "noise" (standard deviations), "seed" (the
    noise's)}``, the last three where the file has them; drawn from the
    file's seed in the file's order (the parameters, the disturbance's force
    and direction, then one noise seed per flight)."""
    mc = loop.montecarlo
    n = samples or mc["samples"]
    rng = np.random.default_rng(mc["seed"] if seed is None else seed)
    values = {name: _sample(rng, d, n) for name, d in mc["parameters"].items()}
    dist = mc["disturbance"]
    wind = {k: _sample(rng, dist[k], n) for k in ("force", "direction")} if dist else None
    noise_seed = rng.integers(0, 2 ** 31, n)
    base = _base_values(loop, [p for d in mc["parameters"].values() for p in d.get("scales", ())])
    flights = []
    for i in range(n):
        params, drawn = {}, {}
        for name, d in mc["parameters"].items():
            x = drawn[name] = float(values[name][i])
            if "scales" in d:
                params.update({p: _times(base[p], x) for p in d["scales"]})
            else:
                params[name] = x
        f: dict = {"name": f"sample {i}", "parameters": params, "drawn": drawn}
        if wind is not None:
            force, angle = float(wind["force"][i]), float(wind["direction"][i])
            drawn.update({"force": force, "direction": angle})
            f["force"] = [force * math.cos(angle), force * math.sin(angle), 0.0]
        if mc["noise"]:
            f["noise"], f["seed"] = dict(mc["noise"]), int(noise_seed[i])
        flights.append(f)
    return flights


def _times(value, factor: float):
    v = np.asarray(value, float) * factor
    return float(v) if v.ndim == 0 else v.tolist()


# ---------------------------------------------------------------- the flights
def flight_figures(loop: Loop, r: LoopRun) -> dict:
    """A flight's figures by name (the module's list), from its run."""
    figs: dict = {}
    for o in loop.outputs:
        for m in PER_OUTPUT:
            figs[f"{o}.{m}"] = float(r.figures[o][m])
    for m in ACROSS:
        v = np.array([figs[f"{o}.{m}"] for o in loop.outputs])
        figs[m] = math.nan if np.isnan(v).any() else float(
            v.sum() if m == "iae" else np.abs(v).max() if m == "steady_state_error" else v.max())
    figs.update({k: float(v) for k, v in r.common.items()})
    figs.update({f"saturation_s.{k}": float(v) for k, v in r.saturation_s.items()})
    return figs


_LOOPS: dict = {}        # per process: the loop files read, by path and content


def _chunk(item) -> list[dict]:
    """A worker's task ``(loop file, controller, flights, settle band)``:
    per flight ``{"figures", "diverged"}``. The loop is read once per process
    and content (it keeps its built batch: :func:`_on_one_loop`)."""
    path, controller, flights, band = item
    key = (path, hashlib.sha256(Path(path).read_bytes()).hexdigest())
    if key not in _LOOPS:
        _LOOPS.clear()
        _LOOPS[key] = load_loop(path)
    loop = _LOOPS[key]
    runs = _on_one_loop(loop, controller, flights, band)
    if runs is None:
        runs = [run_loop(loop, controller, f, settling=band) for f in flights]
    return [{"figures": flight_figures(loop, r), "diverged": r.status != "finished"
             or r.diverged} for r in runs]


class _Flight:
    """One flight of a fused batch as :func:`_response` reads a result."""

    def __init__(self, time, out: dict, b: int):
        self.time, self._out, self._b = time, out, b

    def __getitem__(self, name):
        return self._out[name][self._b]

    def __len__(self):
        return len(self.time)


def _noise_blocks(loop: Loop, d) -> list:
    """``(block, k)`` of the diagram's sensor noise (its seed: a flight's times 10 plus k)."""
    if loop.plant["builtin"] is None:
        return []
    return [(f"noise_{sig}", k) for k, sig in enumerate(loop_kind(loop).measured)
            if f"noise_{sig}" in d.blocks]


def _on_one_loop(loop: Loop, controller: str, flights: list, band: float) -> list | None:
    """The flights of one controller on one loop, built once: where every
    flight changes only the plant's parameters, the disturbance's value and
    the noise seeds (no operating point to solve again, the same start
    outputs, a controller kind whose model depends on the plant only through
    them: ``plant_free``, or a built-in model's own controller, designed on
    its gain file), a CasADi plant's flights are one fused batch (built once
    per loop: ``loop`` keeps it) and an FMU plant's run one after the other
    on the same instances (the compiled executor); the figures are
    :func:`run_loop`'s. None where a flight changes more, or the loop does
    not fuse: the flights are then built one by one."""
    from toolbox.control.kinds import KINDS

    if loop.operating_point is not None or not flights:
        return None
    if not own_controller(loop, controller) and \
            not KINDS[loop.controllers[controller]["kind"]].plant_free:
        return None
    built = loop._ops.get(("_batch", controller))
    if built is None:
        built = _build(loop, controller, flights, band)
        if not isinstance(built, _Batch):
            return built                   # None, or the flights flown by the master
        loop._ops[("_batch", controller)] = built
    return built.fly(flights, band) if built.same_start(loop, flights) else None


def _plant_values(loop: Loop, flight: dict) -> dict:
    """The plant's parameter values in ``flight``: the file's, then the draw's."""
    return {**loop.parameters, **flight["parameters"]}


def _start_alike(loop: Loop, plant, flights: list, first: dict) -> bool:
    """Whether every flight's plant starts where ``first`` says (its scalar outputs)."""
    from toolbox.loops import _start_outputs

    for f in flights:
        for k, v in _plant_values(loop, f).items():
            plant.set_param(k, v)
        if _start_outputs(plant) != first:
            return False
    return True


class _Batch:
    """A loop's fused closed loop for a batch of flights, and what reads them."""

    def __init__(self, loop, controller, fused, plant, signals, targets, start, noise):
        from toolbox.loops import _start_outputs

        self.loop, self.controller, self.fused, self.plant = loop, controller, fused, plant
        self.signals, self.targets, self.start, self.noise = signals, targets, start, noise
        self.first = _start_outputs(plant)

    def same_start(self, loop: Loop, flights: list) -> bool:
        """Whether every flight starts where the first one built did."""
        return _start_alike(loop, self.plant, flights, self.first)

    def fly(self, flights: list, band: float) -> list:
        loop, wall = self.loop, time.perf_counter()
        n = round(_stop(loop) / loop.step)
        seeds = [{blk: f["seed"] * 10 + k for blk, k in self.noise} if "seed" in f else {}
                 for f in flights]
        params = [{**{f"plant.{k}": v for k, v in _plant_values(loop, f).items()},
                   **({"wind": f["force"]} if f.get("force") is not None else {})}
                  for f in flights]
        t, out = self.fused.batch(n, seeds=seeds, params=params)
        outputs, commands, record = self.signals
        runs = []
        for b, f in enumerate(flights):
            if all(np.isfinite(out[r][b]).all() for r in out):
                runs.append(_response(loop, self.controller, f, _Flight(t, out, b), "finished",
                                      outputs, commands, record, self.targets, self.start,
                                      wall, band))
            else:                     # diverged: flown again, as run_loop says it
                runs.append(run_loop(loop, self.controller, f, settling=band))
        return runs


def _build(loop: Loop, controller: str, flights: list, band: float):
    """The loop's :class:`_Batch` where it fuses (a CasADi plant); else the
    flights flown one after the other by the master on one set of blocks
    (an FMU plant), or None where they do not start alike."""
    from toolbox.core import Master
    from toolbox.core.fused_loop import FusedLoop
    from toolbox.loops import _start_outputs

    d, plant, targets, start = loop_diagram(loop, controller, flights[0])
    kept = False
    try:
        signals = _signals(loop, controller, d, plant)
        outputs, commands, record = signals
        m = Master(d, loop.step, algebraic=loop.algebraic)
        n = round(_stop(loop) / loop.step)
        noise = _noise_blocks(loop, d)
        if loop.plant["fmu"] is None and m.fuses(n):
            batch = _Batch(loop, controller, FusedLoop.of(d, loop.step, record=record),
                           plant, signals, targets, start, noise)
            kept = True                # its blocks live on in the batch: not closed
            return batch
        if not _start_alike(loop, plant, flights, _start_outputs(plant)):
            return None
        wall = time.perf_counter()
        runs = []
        for f in flights:
            for k, v in _plant_values(loop, f).items():
                plant.set_param(k, v)
            if f.get("force") is not None:
                d.blocks["wind"].value = np.asarray(f["force"], float)
            for blk, k in noise:
                d.blocks[blk].seed = f["seed"] * 10 + k
            try:
                res = m.run(_stop(loop), record=record)
            except SimulationError:       # diverged: flown again as run_loop reports it
                runs.append(run_loop(loop, controller, f, settling=band))
                continue
            runs.append(_response(loop, controller, f, res, "finished", outputs, commands,
                                  record, targets, start, wall, band))
        return runs
    finally:
        for blk in d.blocks.values() if not kept else ():
            close = getattr(blk, "close", None)
            if close:
                close()


# ---------------------------------------------------------------- the study
@dataclass(frozen=True)
class ControllerFigures:
    """One controller's flights, summed up: the failure rate and the failures
    by reason, the flights that failed, the rate of overshoot above the
    limit, the percentiles (``{"p5", "p50", "p95"}``) of every figure over
    the good flights, and the three worst flights (failed first, then the
    largest IAE)."""

    flights: int
    failure_rate: float
    failures: dict
    failed_samples: list
    overshoot_above_limit_rate: float
    percentiles: dict
    worst: list


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo study: what it drew and each controller's figures;
    ``summary.json`` holds it, ``timing.json`` the wall-clock time."""

    loop_file: str
    title: str
    samples: int
    seed: int
    parameters: dict                  # name -> distribution, as the file gives it
    disturbance: dict | None
    noise: dict
    failure: dict
    controllers: dict                 # name -> ControllerFigures
    wall_time_s: float = 0.0


def _reasons(row: dict, loop: Loop, failure: dict) -> list[str]:
    figs = row["figures"]
    out = ["diverged"] if row["diverged"] else []
    if any(math.isnan(figs[f"{o}.settling_to_target_s"]) for o in loop.outputs):
        out.append("not settled")
    out += [f"{name} above {limit:g}" for name, limit in failure["above"].items()
            if not figs[name] <= limit]
    return out


def _summed_up(rows: list[dict], failure: dict) -> ControllerFigures:
    """One controller's flights: failures, percentiles over the good ones, the worst."""
    good = [r for r in rows if not r["reasons"]]
    counted: dict = {}
    for r in rows:
        for why in r["reasons"]:
            counted[why] = counted.get(why, 0) + 1
    names = list(rows[0]["figures"])
    worst = sorted(range(len(rows)), key=lambda i: (not rows[i]["reasons"], -np.nan_to_num(
        rows[i]["figures"]["iae"], nan=np.inf)))
    over = [np.nan_to_num(r["figures"]["overshoot_of_target_percent"], nan=np.inf)
            > failure["overshoot_limit"] for r in rows]
    return ControllerFigures(
        len(rows), sum(bool(r["reasons"]) for r in rows) / len(rows),
        dict(sorted(counted.items())), [i for i, r in enumerate(rows) if r["reasons"]],
        float(sum(over) / len(rows)),
        {m: percentiles([r["figures"][m] for r in good]) or dict.fromkeys(("p5", "p50", "p95"))
         for m in names}, worst[:3])


def _check_limits(loop: Loop, rows: list[dict]) -> None:
    """Refuse a failure limit on a figure the flights do not have."""
    for name in loop.montecarlo["failure"]["above"]:
        if name not in rows[0]["figures"]:
            raise config.ConfigError(loop.path, f"montecarlo.failure.above.{name}",
                                     "a figure of a flight: " + ", ".join(rows[0]["figures"]),
                                     config.show(name))


def montecarlo_study(loop_file, out, *, samples: int | None = None, seed: int | None = None,
                     controllers=None, workers: int | None = None,
                     scheduler: str | None = None, progress=True) -> MonteCarloResult:
    """Every controller of the loop file (or ``controllers``) on the file's
    random plants (:func:`draw`; ``samples`` and ``seed`` override its),
    written to ``out`` as a whole (:func:`toolbox.report.output_folder`)."""
    from toolbox.analysis.sweep import run_parallel

    loop = load_loop(loop_file)
    mc = loop.montecarlo
    if not (mc["parameters"] or mc["disturbance"] or mc["noise"]):
        raise config.ConfigError(loop.path, "montecarlo.parameters", "something to draw: "
                                 "NAME = [low, high], [montecarlo.disturbance] or "
                                 "[montecarlo.noise]", "none")
    if samples is not None:
        samples = int(config.check(samples, config.Number(integer=True, min=1,
                                                          max=1_000_000), "--samples"))
    if seed is not None:
        seed = int(config.check(seed, config.Number(integer=True, min=0), "--seed"))
    controllers = _chosen(loop, controllers)
    flights = draw(loop, samples, seed)
    band = mc["failure"]["settle_band"]
    path = str(Path(loop_file).resolve())
    wall = time.perf_counter()
    first = {c: _chunk((path, c, flights[:1], band)) for c in controllers}   # compiled here once
    _check_limits(loop, first[controllers[0]])
    # about two chunks per worker, at most BATCH flights each
    size = max(1, min(BATCH, math.ceil(len(flights) / (2 * (workers or os.cpu_count() or 1)))))
    items = [(path, c, flights[a:a + size], band) for c in controllers
             for a in range(0, len(flights), size)]
    results = run_parallel(_chunk, items, workers=workers, scheduler=scheduler,
                           progress=progress, units=[len(it[2]) for it in items],
                           unit="flight")
    wall = time.perf_counter() - wall
    rows: dict = {c: [] for c in controllers}
    for (_, c, _, _), r in zip(items, results):
        rows[c].extend(r)
    for rs in rows.values():
        for r in rs:
            r["reasons"] = _reasons(r, loop, mc["failure"])
    result = MonteCarloResult(
        str(loop_file), loop.title, len(flights), mc["seed"] if seed is None else seed,
        mc["parameters"], mc["disturbance"], mc["noise"], mc["failure"],
        {c: _summed_up(rs, mc["failure"]) for c, rs in rows.items()}, wall)
    with output_folder(out) as folder:
        (folder / "flights.csv").write_text(_flights_csv(flights, rows))
        (folder / "table.md").write_text(_table(loop, result))
        _plot_metrics(folder / "metrics.png", loop, rows)
        worst = [run_loop(loop, c, {**flights[w], "name": f"worst flight {w}"}, settling=band)
                 for c, f in result.controllers.items() for w in f.worst[:1]]
        _plot(folder / "worst.png", worst, f"{loop.title}: the worst flight per controller",
              loop)
        write_summary(folder, result)
    return result


# ---------------------------------------------------------------- the outputs
def _flights_csv(flights: list[dict], rows: dict) -> str:
    drawn = list(flights[0]["drawn"])
    seeds = ["noise_seed"] if "seed" in flights[0] else []
    figs = list(next(iter(rows.values()))[0]["figures"])
    lines = [",".join(["controller", "flight", *drawn, *seeds, *figs, "failed", "reasons"])]
    for c, rs in rows.items():
        for i, r in enumerate(rs):
            f = flights[i]
            lines.append(",".join([c, str(i), *(repr(f["drawn"][k]) for k in drawn),
                                   *([str(f["seed"])] if seeds else []),
                                   *(repr(r["figures"][k]) for k in figs),
                                   str(bool(r["reasons"])), ";".join(r["reasons"])]))
    return "\n".join(lines) + "\n"


def _table(loop: Loop, result: MonteCarloResult) -> str:
    """The study's page: what is drawn, the failures, the percentiles."""
    def num(v, f=".4g"):
        return "-" if v is None else format(v, f)

    lines = [f"# {loop.title}: {result.samples} flights per controller (seed "
             f"{result.seed})", "", "| drawn | distribution | low | high |", "|---|---|---|---|"]
    drawn = dict(result.parameters)
    drawn.update({f"disturbance {k}": d for k, d in (result.disturbance or {}).items()})
    for k, d in drawn.items():
        law = "uniform" if d["dist"] == "uniform" else f"normal ({d['mean']:.4g}, {d['std']:.4g})"
        scales = f", a factor on {', '.join(d['scales'])}" if "scales" in d else ""
        lines.append(f"| {k} | {law}{scales} | {d['low']:.4g} | {d['high']:.4g} |")
    if result.noise:
        lines += ["", "Sensor noise (standard deviations): " + ", ".join(
            f"{k} {v:g}" for k, v in result.noise.items())]
    lines += ["", "| controller | failed [%] | reasons | overshoot above "
              f"{result.failure['overshoot_limit']:g} % [%] | worst flights |",
              "|---|---|---|---|---|"]
    for c, f in result.controllers.items():
        reasons = ", ".join(f"{k} {v}" for k, v in f.failures.items()) or "-"
        lines.append(f"| {c} | {100 * f.failure_rate:.1f} | {reasons} | "
                     f"{100 * f.overshoot_above_limit_rate:.1f} | "
                     f"{', '.join(map(str, f.worst))} |")
    lines += ["", "Percentiles over the flights that did not fail:", "",
              "| controller | figure | 5 % | median | 95 % |", "|---|---|---|---|---|"]
    for c, f in result.controllers.items():
        for m, q in f.percentiles.items():
            lines.append(f"| {c} | {m} | {num(q['p5'])} | {num(q['p50'])} | {num(q['p95'])} |")
    return "\n".join(lines) + "\n"


def _unit(loop: Loop, figure: str) -> str:
    """A figure's unit: by its name's ending, or the controlled outputs'
    (an output's unit for its IAE, in unit s, and its error)."""
    from toolbox.loops import port_units

    if figure.startswith("saturation_s."):
        return "s"
    for end, unit in (("_s", "s"), ("_percent", "%"), ("_rad", "rad"), ("_N2s", "N2 s")):
        if figure.endswith(end):
            return unit
    output, _, what = figure.rpartition(".")
    units = port_units(loop)
    found = {units.get(o, "") for o in ([output] if output else loop.outputs)}
    u = found.pop() if len(found) == 1 else ""
    u = u or "output unit"
    if what != "iae":
        return u
    return u[:-2] if u.endswith("/s") else f"{u} s"         # the integral over time


def _plot_metrics(path: Path, loop: Loop, rows: dict) -> None:
    """Box plots of the figures across the outputs and the model's own, the
    controllers side by side (whiskers 5-95 %; failed flights marked)."""
    names = list(rows)
    figs = list(rows[names[0]][0]["figures"])
    shown = [m for m in figs if m in ACROSS or "." not in m]
    fig = figure(figsize=(3.0 * len(shown), 3.6))
    axes = fig.subplots(1, len(shown), squeeze=False)[0]
    for ax, m in zip(axes, shown):
        data = []
        for c in names:
            v = np.array([r["figures"][m] for r in rows[c] if not r["reasons"]], float)
            data.append(v[np.isfinite(v)])
        ax.boxplot([d if len(d) else [np.nan] for d in data], whis=(5, 95), showfliers=False)
        for k, c in enumerate(names, start=1):
            bad = np.array([r["figures"][m] for r in rows[c] if r["reasons"]], float)
            bad = bad[np.isfinite(bad)]
            if len(bad):
                ax.plot(np.full(len(bad), k), bad, "x", color="tab:red", ms=4)
            n_bad = sum(bool(r["reasons"]) for r in rows[c])
            if n_bad:
                note = f"all {n_bad}\nfailed" if n_bad == len(rows[c]) else f"{n_bad} failed"
                ax.text(k, 0.98, note, transform=ax.get_xaxis_transform(), ha="center",
                        va="top", fontsize=6, color="tab:red")
        ax.set_xticks(range(1, len(names) + 1), names, rotation=30, fontsize=7)
        ax.set_title(f"{m} [{_unit(loop, m)}]" + (f" ({ACROSS[m]})" if m in ACROSS and
                                                   len(loop.outputs) > 1 else ""), fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
    rates = ", ".join(f"{c} {100 * sum(bool(r['reasons']) for r in rows[c]) / len(rows[c]):.1f} %"
                      for c in names)
    fig.suptitle(f"{loop.title}: {len(rows[names[0]])} flights per controller (boxes: the "
                 f"good flights, whiskers 5-95 %; x: failed); failed: {rates}", fontsize=9)
    fig.tight_layout()
    save(fig, path)
