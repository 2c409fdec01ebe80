"""Loop files' runs and studies (:mod:`toolbox.loops`): any plant, the
controllers the file names, the step it asks for, under each of its
variants. :func:`run_loop` flies one step response, the one engine of every
study (the step studies and comparisons of :mod:`toolbox.analysis.compare`,
the Monte Carlo, the tuners, requirement runs); the margins and the tuning
of a loop file's controllers are here.

A run's ``figures`` are keyed by controlled output
(against the target: ``rise_to_target_s``, ``settling_to_target_s``,
``overshoot_of_target_percent``, ``steady_state_error``, ``iae``, ``itae``,
``peak_time_s``, ``reached``, ``diverged``, ``final_value``; and
``step_info``, python-control's figures by its names, against the final
value: :mod:`toolbox.analysis.metrics`), with ``saturation_s`` per limited
input (the time the command spent at a limit).
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from toolbox.analysis.margins import controller_record, hover_margins, margin_record, write_margins
from toolbox.analysis.metrics import step_metrics
from toolbox.analysis.objective import RunRecord, Weights, run_terms
from toolbox.errors import SimulationError
from toolbox.loops import Loop, known_controller, load_loop, loop_diagram, loop_kind, own_controller, port_units
from toolbox.report import figure, output_folder, save, write_json

__all__ = ["LoopRun", "run_loop", "loop_figure", "loop_margins", "loop_margins_study",
           "loop_tune"]


@dataclass(frozen=True)
class LoopRun:
    """One step response of a loop (:func:`run_loop`).

    ``figures``: the step figures per controlled output
    (:func:`toolbox.analysis.metrics.step_metrics`, with ``final_value``);
    ``saturation_s``: the time each limited input spent at a limit (s);
    ``universe_edge_s``: the time a fuzzy controller's inputs spent at the
    edge of their universes (s); ``common``: a built-in model's own figures
    (the quad-rotor's effort, peak tilt, time in saturation; the effort
    about the hover of the vehicle with the file's and a drawn variant's
    parameters, where a named model variant's scaling, as the comparison
    publishes it, is not applied); ``targets``,
    ``start``: the step's end and start per output; ``status``:
    ``"finished"`` or ``"diverged: ..."``; ``time``, ``y``, ``u``: the
    samples (s), the outputs and the commands by name; ``wall_s``: the
    wall-clock time of the run (s); ``result``: the master's
    :class:`~toolbox.core.Result` (None for a flight of a batch, or once
    sent back from a worker)."""

    loop: str
    controller: str
    kind: str
    variant: str
    figures: dict
    saturation_s: dict
    universe_edge_s: dict
    common: dict
    targets: dict
    start: dict
    status: str
    time: np.ndarray
    y: dict
    u: dict
    wall_s: float = 0.0
    result: object = field(default=None, repr=False, compare=False)

    @property
    def diverged(self) -> bool:
        """Whether any controlled output diverged (or the run stopped)."""
        return any(m["diverged"] for m in self.figures.values())

    def sampled(self, period: float) -> LoopRun:
        """The run with its samples every ``period`` s (a whole number of
        the run's steps; the figures stay those of every sample) and
        without the master's result: what a plot or a baseline at 100 Hz
        keeps."""
        h = float(self.time[1] - self.time[0]) if len(self.time) > 1 else period
        every = max(1, int(round(period / h)))
        return replace(self, time=self.time[::every], y={o: v[::every] for o, v in self.y.items()},
                       u={n: v[::every] for n, v in self.u.items()}, result=None)

    def summary(self) -> dict:
        """What ``summary.json`` holds of the run (no samples)."""
        return {k: getattr(self, k) for k in ("loop", "controller", "kind", "variant", "status",
                                              "figures", "saturation_s", "universe_edge_s",
                                              "common", "targets", "start")}


def run_loop(loop: Loop | str | Path, controller: str,
             variant: int | dict | None = None, *, settling: float = 0.02) -> LoopRun:
    """One step response of the loop with ``controller`` under the variant
    of index ``variant`` (None: nominal; or a variant table ``{"name",
    "parameters"}``, a Monte Carlo's flight:
    :func:`toolbox.analysis.montecarlo.draw`); ``settling``: the settling
    band, a fraction of the step. A run that a non-finite
    signal or a failing block stops is a diverged run (``status``), with
    what was recorded up to there; ``result`` holds the master's
    :class:`~toolbox.core.Result`."""
    from toolbox.core import Master

    loop = loop if isinstance(loop, Loop) else load_loop(loop)
    known_controller(loop, controller)
    v = variant if isinstance(variant, dict) else \
        loop.variants[variant] if variant is not None else None
    d, plant, targets, start = loop_diagram(loop, controller, v)
    outputs, commands, record = _signals(loop, controller, d, plant)
    wall = time.perf_counter()
    status = "finished"
    try:
        res = Master(d, loop.step, algebraic=loop.algebraic).run(_stop(loop), record=record)
    except SimulationError as exc:         # the loop blew up: a diverged run, not an error
        res, status = exc.result, f"diverged: {exc}"
        if res is None or len(res) < 2:
            raise
    finally:
        for blk in d.blocks.values():      # FMU blocks remove their extracted folders
            close = getattr(blk, "close", None)
            if close:
                close()
    return replace(_response(loop, controller, v, res, status, outputs, commands, record,
                             targets, start, wall, settling), result=res)


def _stop(loop: Loop) -> float:
    """The run's end (s): the duration, a whole number of plant steps."""
    return loop.step * max(1, round(loop.duration / loop.step))


def _signals(loop: Loop, controller: str, d, plant):
    """``(outputs, commands, record)``: where a run's controlled outputs and
    commands are (``name -> (port, element or None)``) and what it records."""
    if own_controller(loop, controller):  # a built-in model's controller: vector ports
        model = getattr(plant, "model", None) or loop_kind(loop).build(     # an FMU of it
            parameter_set=loop.plant["parameter_file"] or "")
        outputs = {n: (g.name, k) for g in model.outputs for k, n in enumerate(g.names)}
        commands = {n: (i, k) for i in loop.inputs for g in model.inputs if g.name == i
                    for k, n in enumerate(g.names)}
        # every output of the plant (the model's figures read them) and the commands
        record = [f"plant.{g.name}" for g in model.outputs] + [f"ctrl.{i}" for i in loop.inputs]
        return outputs, commands, record
    outputs = {o: (o, None) for o in loop.outputs}
    commands = {n: (f"u{k}", None) for k, n in enumerate(loop.inputs)}
    record = [f"plant.{o}" for o in loop.outputs] + [f"ctrl.u{k}" for k in range(len(loop.inputs))]
    # a fuzzy controller's inputs at the edge of their universes (kinds that say it)
    record += [f"ctrl.{p.name}" for p in d.blocks["ctrl"].outputs if p.name.startswith("edge")]
    return outputs, commands, record


def _response(loop: Loop, controller: str, v, res, status: str, outputs, commands, record,
              targets, start, wall: float, settling: float = 0.02) -> LoopRun:
    """What :func:`run_loop` says of a run's result ``res`` (``res.time``,
    ``res[signal]``): the step figures per output, the time at the input
    limits and at the fuzzy universes' edges, the signals."""
    own = own_controller(loop, controller)

    def column(prefix, where):
        port, k = where
        a = np.asarray(res[f"{prefix}.{port}"], float)
        return a if k is None else a[:, k]

    t = res.time
    y = {o: column("plant", outputs[o]) for o in loop.outputs}
    figures = {}
    after = t >= loop.step_start - 1e-12 * max(1.0, loop.step_start)   # from the step on
    for o in loop.outputs:
        m = step_metrics(t[after] - loop.step_start, y[o][after], start[o], targets[o],
                         settling=settling)
        if loop.step_start > 0:               # how far the loop moved while it rested
            m["rest_drift"] = float(np.max(np.abs(y[o][~after] - start[o]))) \
                if np.any(~after) else 0.0
        m["final_value"] = float(y[o][-1])
        if status != "finished":
            m.update(diverged=True, reached=False, overshoot_of_target_percent=math.nan,
                     rise_to_target_s=math.nan, settling_to_target_s=math.nan,
                     step_info={k: math.nan for k in m.get("step_info", {})})
        figures[o] = m
    u = {n: column("ctrl", where) for n, where in commands.items()}
    h = t[1] - t[0] if len(t) > 1 else loop.step
    saturation = {}
    for name in loop.inputs if not own else ():
        lo, hi = loop.limit(name)
        if math.isfinite(lo) or math.isfinite(hi):
            at = (u[name] <= lo + 1e-12 * max(1, abs(lo))) | \
                (u[name] >= hi - 1e-12 * max(1, abs(hi)))
            saturation[name] = float(at.sum() * h)
    edge = {}
    for name in (record or []):
        if name.startswith("ctrl.edge"):
            edge[f"input {name[len('ctrl.edge'):]}"] = float(
                np.asarray(res[name], float).sum() * h)
    common = {}
    if own and loop_kind(loop).figures is not None:     # about the vehicle flown (a draw's)
        if "_nominal" not in loop._ops:                  # its parameter file, read once
            loop._ops["_nominal"] = loop_kind(loop).nominal(loop.plant["parameter_file"] or "")
        common = loop_kind(loop).figures(res, {**loop._ops["_nominal"], **loop.parameters,
                                               **((v or {}).get("parameters") or {})}, loop.step)
    return LoopRun(loop.title, controller, loop.controllers[controller]["kind"],
                   v["name"] if v else "nominal", figures, saturation, edge, common, targets,
                   start, status, t, y, u, time.perf_counter() - wall)


def _csv(path: Path, r: LoopRun) -> None:
    cols = ["time"] + list(r.y) + list(r.u)
    data = np.column_stack([r.time, *r.y.values(), *r.u.values()])
    lines = [",".join(cols)] + [",".join(repr(float(v)) for v in row) for row in data]
    path.write_text("\n".join(lines) + "\n")


def _plot(path: Path, runs: list[LoopRun], title: str, loop: Loop | None = None) -> None:
    save(loop_figure(runs, title, loop), path)


def loop_figure(runs: list[LoopRun], title: str, loop: Loop | None = None):
    """The outputs and the commands of ``runs`` against time, each axis with
    its unit (the plant's ports), the targets dotted, the input limits dashed;
    curves that lie on each other stay apart by their line styles."""
    outputs = list(runs[0].y)
    inputs = list(runs[0].u)
    units = port_units(loop) if loop is not None else {}
    fig = figure(figsize=(8, 2.6 * (len(outputs) + len(inputs))))
    axes = [fig.add_subplot(len(outputs) + len(inputs), 1, k + 1)
            for k in range(len(outputs) + len(inputs))]
    styles = ("-", "--", "-.", ":")
    for k, r in enumerate(runs):
        label = r.controller + ("" if r.variant == "nominal" else f" ({r.variant})")
        style, width = styles[k % len(styles)], 1.6 - 0.25 * (k % len(styles))
        for ax, o in zip(axes, outputs):
            ax.plot(r.time, r.y[o], lw=width, ls=style, label=label)
        for ax, n in zip(axes[len(outputs):], inputs):
            ax.plot(r.time, r.u[n], lw=width * 0.8, ls=style, label=label)
    def unit(n):
        return f" [{units[n]}]" if units.get(n) else ""

    for ax, o in zip(axes, outputs):
        ax.axhline(runs[0].targets[o], color="k", lw=0.7, ls=":", label="target")
        ax.set_ylabel(o + unit(o))
        ax.grid(True, alpha=0.3)
    for ax, n in zip(axes[len(outputs):], inputs):
        if loop is not None:
            drawn = False
            for b in loop.limit(n):
                if math.isfinite(b):
                    ax.axhline(b, color="tab:red", lw=0.8, ls="--",
                               label=None if drawn else "limits")
                    drawn = True
        ax.set_ylabel(f"command {n}{unit(n)}")
        ax.grid(True, alpha=0.3)
        if loop is not None and any(math.isfinite(b) for b in loop.limit(n)):
            ax.legend(fontsize=7, loc="upper right")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def _chosen(loop: Loop, controllers) -> list:
    """The controllers a study runs: those named (each one the file has), or all."""
    names = list(controllers or loop.controllers)
    for c in names:
        known_controller(loop, c)
    return names


# ---------------------------------------------------------------- margins
def _generic(loop: Loop, controller: str, what: str, command: str) -> None:
    """Refuse a built-in model's own controller where the loop-file study
    knows only the generic kinds (:data:`toolbox.control.kinds.KINDS`),
    naming the command that has it."""
    if controller in loop.controllers and own_controller(loop, controller):
        from toolbox.control.kinds import KINDS
        from toolbox.errors import ToolboxError

        kind = loop.controllers[controller]["kind"]
        raise ToolboxError(f"{loop.path}: controller '{controller}' is the "
                           f"{loop.plant['builtin']} model's own '{kind}': use `{command} "
                           f"{kind}` for its {what} (loop-file {what} takes the kinds "
                           + ", ".join(KINDS) + ")")


def loop_margins(loop: Loop | str | Path, controller: str) -> dict:
    """Gain and phase margins of the sampled loop broken at the actuated
    input: the plant's linearisation discretised with a zero-order hold at
    the controller's period (exact at the samples), in series with the
    controller's own linearisation (a fuzzy controller by its small-signal
    model: the module replaced by its slopes at the origin), negative
    feedback. python-control's ``stability_margins`` on ``L(z)``; with several
    actuated inputs, one loop at a time (:func:`broken_at`: the others
    closed), ``loops`` holding each and the top-level figures the first's."""
    import casadi as ca
    import control

    from toolbox.loops import controller_model, measured, plant_linearization

    loop = loop if isinstance(loop, Loop) else load_loop(loop)
    known_controller(loop, controller)
    if own_controller(loop, controller):
        return _own_margins(loop, controller)
    c = loop.controllers[controller]
    h = c["period"]
    A, B, C, D, names, x0, u0, y0 = plant_linearization(
        loop, purpose="the margins (they need the plant's linearisation)")
    meas = measured(loop, controller)
    rows = [names.index(k) for k in meas]
    at_limit = []                 # the linearisation point on a limit: said, not halved
    for k, n in enumerate(loop.inputs):
        for side, bound in zip(("lower", "upper"), loop.limit(n)):
            if math.isfinite(bound) and abs(u0[k] - bound) <= 1e-12 * max(1.0, abs(bound)):
                at_limit.append(f"input {n} = {u0[k]:g} at the linearisation point sits on its "
                                f"{side} limit: these are the margins of the loop without the "
                                "limit (a small signal there saturates on one side); give an "
                                "[operating_point] inside the limits")
    Pd = control.c2d(control.ss(A, B, C[rows], D[rows]), h, "zoh")
    model = controller_model(loop, controller, y0=y0[rows] if len(y0) == len(names) else None,
                             small_signal=True)
    xs = [n for g in model.states for n in g.names]
    x_start = model.x_start()
    if "first" in xs:                       # the fuzzy controller's first-sample flag: after it
        x_start[xs.index("first")] = 0.0
    nr = len(loop.outputs)
    uin = np.zeros(model.nu)
    J = ca.Function("J", [model.x, model.u, model.p],
                    [ca.jacobian(model.f, model.x), ca.jacobian(model.f, model.u),
                     ca.jacobian(model.h, model.x), ca.jacobian(model.h, model.u)])
    Ac, Bc, Cc, Dc = (np.array(m, float) for m in J(x_start, uin, model.p_values()))
    # the controller's inputs are ref (nr) then the measurements: keep the latter; its
    # outputs the commands u0.. (not a fuzzy controller's universe edges)
    out_names = [n for g in model.outputs for n in g.names]
    cmd = [out_names.index(f"u{k}") for k in range(len(loop.inputs))]
    Cc, Dc = Cc[cmd], Dc[cmd]
    Ac, Bc, Cc = _used_states(Ac, Bc[:, nr:], Cc)
    Kc = control.ss(Ac, Bc, Cc, Dc[:, nr:], h)
    G = -Kc * Pd                            # u -> y -> u as a negative-feedback loop
    cl = control.feedback(Pd, -Kc)          # u = Kc y
    cl = np.linalg.eigvals(cl.A) if cl.nstates else np.zeros(0)
    loops = [margin_record(broken_at(G, i), name) for i, name in enumerate(loop.inputs)]
    from toolbox.control.kinds import KINDS

    ck = KINDS[c["kind"]]
    notes = ck.notes(loop, c, y0[rows] if len(y0) == len(names) else None) if ck.notes else []
    notes = at_limit + notes
    return controller_record(controller, c["kind"], loops, cl, ck.how, notes)


def _own_margins(loop: Loop, controller: str) -> dict:
    """The margins of a built-in model's own controller: the quad-rotor's
    hover analysis (:func:`toolbox.analysis.margins.hover_margins`, the only
    built-in model with controllers), its loops broken at the mixer's inputs
    u1..u4 (collective thrust, roll, pitch and yaw torque), every other loop
    closed: the plant-input rows of ``toolbox study margins``."""
    kind = loop_kind(loop)
    if kind.name != "quadrotor":
        _generic(loop, controller, "margins", "toolbox study margins --controller")
    c = loop.controllers[controller]
    vehicle = loop.plant["parameter_file"] or kind.default_set
    plant = None
    if loop.parameters:                   # the file's [plant.parameters]: linearised there
        model = kind.build(dict(loop.parameters), parameter_set=vehicle)
        plant = model.linearize(*kind.trim(model))
    r = hover_margins(c["kind"], vehicle, gains=c.get("gains", ""), plant=plant,
                      points=("u1", "u2", "u3", "u4"))
    return {**r, "controller": controller, "kind": c["kind"],
            "how": f"the {kind.name} model's hover analysis ({r['jacobian']}); the loops broken "
                   "at its mixer's inputs u1..u4 (toolbox study margins)"}


def broken_at(G, i: int):
    """The loop transfer at input ``i`` of the square MIMO loop ``G`` (input
    commands to the commands they cause, negative feedback: python-control's
    convention), the other loops closed: ``G_ii - G_io (I + G_oo)^-1 G_oi``,
    as a state-space system (the one-loop-at-a-time margins of MATLAB's
    ``loopmargin``)."""
    import control

    A, B, C, D = (np.asarray(m, float) for m in (G.A, G.B, G.C, G.D))
    n = D.shape[0]
    o = [k for k in range(n) if k != i]
    if not o:
        return G
    M = np.linalg.inv(np.eye(len(o)) + D[np.ix_(o, o)])
    Bi, Bo, Ci, Co = B[:, [i]], B[:, o], C[[i]], C[o]
    Doi, Dio, Dii = D[np.ix_(o, [i])], D[np.ix_([i], o)], D[np.ix_([i], [i])]
    return control.ss(A - Bo @ M @ Co, Bi - Bo @ M @ Doi, Ci - Dio @ M @ Co,
                      Dii - Dio @ M @ Doi, G.dt)


def _used_states(A, B, C):
    """The states that reach the output: a state that no output reads and
    no other state reads (a PID's integrator when ki = 0) is left out, so
    that its eigenvalue at 1 is not taken for an unstable loop."""
    keep = list(range(A.shape[0]))
    while True:
        drop = [j for j in keep if not np.any(C[:, j]) and
                not any(A[i, j] for i in keep if i != j)]
        if not drop:
            break
        keep = [j for j in keep if j not in drop]
    return A[np.ix_(keep, keep)], B[keep], C[:, keep]


def loop_margins_study(loop_file, out, controllers=None) -> dict:
    """Margins of every controller of the loop file (or ``controllers``),
    written by :func:`toolbox.analysis.margins.write_margins` as the
    quad-rotor's are: ``summary.json``, ``table.md`` and ``bode.png``."""
    loop = load_loop(loop_file)
    names = list(controllers or loop.controllers)
    for c in names:                       # all named before any is analysed
        known_controller(loop, c)
    return write_margins(out, loop.title, [loop_margins(loop, c) for c in names],
                         {"loop_file": str(loop_file)})


# ---------------------------------------------------------------- tuning
def _tunable(c: dict) -> list[tuple[str, int]]:
    """(key, element) of every positive gain of a controller table (the keys
    its kind lets a tuner move, :attr:`toolbox.control.kinds.LoopKind.tunable`)."""
    from toolbox.control.kinds import KINDS

    out = []
    for k in KINDS[c["kind"]].tunable:
        v = c.get(k)
        if v is None:
            continue
        for i, x in enumerate(v if isinstance(v, list) else [v]):
            if isinstance(x, (int, float)) and x > 0:
                out.append((k, i if isinstance(v, list) else -1))
    return out


#: the objective's weights when a loop file has no ``[objective]``
OBJECTIVE = {"itae_weight": 1.0, "overshoot_limit": 5.0, "overshoot_weight": 10.0,
             "settling_weight": 0.0, "saturation_weight": 0.0, "failure_penalty": 1000.0}


def loop_cost(runs: list[LoopRun], objective: dict | None = None) -> float:
    """The objective of :func:`loop_tune` over the runs (nominal and every
    variant): the one objective of both tuners
    (:func:`toolbox.analysis.objective.run_terms`) with the loop file's
    ``[objective]`` weights (defaults :data:`OBJECTIVE`): ``itae_weight``
    times the ITAE of the normalised error (s^2), ``overshoot_weight`` per
    percent of overshoot beyond ``overshoot_limit``, ``settling_weight`` per
    second of settling time (the run's length when it never settles),
    ``saturation_weight`` per second an input spent at its limit, and
    ``failure_penalty`` per output that diverged or never reached 90 %."""
    weights = Weights(**_weights(objective))
    J = 0.0
    for r in runs:
        duration = float(r.time[-1] - r.time[0])
        spans = {o: r.targets[o] - r.start[o] for o in r.figures}
        J += run_terms(RunRecord(r.figures, spans, r.status, duration, r.saturation_s),
                       weights)["cost"]
    return J


def _weights(objective: dict | None) -> dict:
    """A loop file's ``[objective]`` weights, :data:`OBJECTIVE` where it gives none."""
    return {**OBJECTIVE, **{k: v for k, v in (objective or {}).items() if k in OBJECTIVE}}


def _trial_cost(loop: Loop, controller: str, table: dict):
    """``(J, None)``: :func:`loop_cost` of the loop with ``controller``'s
    table replaced, over the nominal plant and every variant (the tuners'
    objective); 1e6 for a table that cannot be built (an LQR design that
    fails, a fuzzy term moved out of its order)."""
    trial = copy.copy(loop)
    trial.controllers = {**loop.controllers, controller: table}
    try:
        runs = [run_loop(trial, controller, v) for v in [None, *range(len(loop.variants))]]
    except Exception:
        return 1e6, None
    return loop_cost(runs, loop.objective), None


def loop_tune(loop_file, controller: str, out, *, max_evaluations: int | None = None,
              progress=None) -> dict:
    """Tune one controller of the loop file on :func:`loop_cost` over the
    nominal plant and every variant: Nelder-Mead (SciPy, through
    :func:`toolbox.analysis.search.minimise`, the search of ``toolbox tune``
    too) in the log of its positive gains, from the file's values, between
    1/100 and 100 times them. Writes ``summary.json``, ``history.csv`` and
    ``<controller>_tuned.toml`` (the controller's table, to paste into the
    loop file). A built-in model's own controller is tuned by its design
    parameters instead (:func:`_own_tune`). ``progress(text)`` is called
    once per evaluation."""
    from toolbox.analysis.search import minimise, reporter

    loop = load_loop(loop_file)
    known_controller(loop, controller)
    if max_evaluations is None:
        max_evaluations = loop.objective.get("max_evaluations", 60)
    if own_controller(loop, controller):
        return _own_tune(loop, loop_file, controller, out, int(max_evaluations), progress)
    base = loop.controllers[controller]
    keys = _tunable(base)
    from toolbox.control.kinds import KINDS

    kind = KINDS[base["kind"]]
    shifts = kind.shifts(loop, base) if kind.shifts else []
    if not keys and not shifts:
        from toolbox.errors import ToolboxError

        raise ToolboxError(f"{loop.path}: controller '{controller}' has no positive gain to tune")

    def get(c, k, i):
        return c[k][i] if i >= 0 else c[k]

    # the gains move in their logarithms (x), between 1/100 and 100 times the
    # file's; term parameters (shifts) by steps z of their variable's range,
    # within half of it
    ng = len(keys)
    x0 = np.concatenate([np.log([get(base, k, i) for k, i in keys]), np.zeros(len(shifts))])
    lo = np.concatenate([x0[:ng] - math.log(100), np.full(len(shifts), -0.5)])
    hi = np.concatenate([x0[:ng] + math.log(100), np.full(len(shifts), 0.5)])

    def values(x):
        return [float(v) for v in np.exp(x[:ng])] + \
            [p + scale * float(z) for (_, _, p, scale), z in zip(shifts, x[ng:])]

    def table_of(x):
        c = copy.deepcopy(base)
        v = values(x)
        for (k, i), g in zip(keys, v[:ng]):
            if i >= 0:
                c[k][i] = g
            else:
                c[k] = g
        if shifts:
            from toolbox.control.kinds.fis import load_system

            system = load_system(loop, base)
            terms = c.setdefault("terms", {})
            for (name, i, _, _), p in zip(shifts, v[ng:]):
                if name not in terms:
                    var, term = name.split(".", 1)
                    terms[name] = [float(q) for q in system.variable(var).terms[term].params()]
                terms[name][i] = p
        return c

    # the first simplex: initial_step in the log of every gain (a factor 1.35 by default),
    # a twentieth of its variable's range for every term parameter
    steps = [float(loop.objective.get("initial_step", 0.3))] * ng + [0.05] * len(shifts)
    names = [f"{k}[{i}]" if i >= 0 else k for k, i in keys] + \
        [f"terms.{n}[{i}]" for n, i, _, _ in shifts]
    found = minimise(lambda x: _trial_cost(loop, controller, table_of(x)), x0, lo, hi,
                     budget=int(max_evaluations), steps=steps,
                     report=reporter(controller, int(max_evaluations), progress,
                                     lambda x: dict(zip(names, values(x)))))
    J0, best_J, best_x = found.first.objective, found.best.objective, found.best.x
    tuned = table_of(best_x)
    summary = {"loop_file": str(loop_file), "controller": controller,
               "objective": _weights(loop.objective),
               "objective_before": J0, "objective_after": best_J,
               "evaluations": len(found.evaluations),
               "parameters": {n: {"before": a, "after": b}
                              for n, a, b in zip(names, values(x0), values(best_x))},
               "message": found.message}
    toml = [f"# {controller} tuned by toolbox tune --loop on {Path(loop_file).name}: objective "
            f"{J0:.6g} -> {best_J:.6g} in {len(found.evaluations)} evaluations",
            f"[controllers.{controller}]"]
    for k, v in tuned.items():
        toml.append(f"{k} = {_toml(v)}")
    with output_folder(out) as folder:
        (folder / "history.csv").write_text(found.history_csv(names, values))
        (folder / f"{controller}_tuned.toml").write_text("\n".join(toml) + "\n")
        write_json(folder / "summary.json", summary)
    return summary


def _own_tune(loop: Loop, loop_file, controller: str, out, budget: int, progress) -> dict:
    """A built-in model's own controller tuned on the loop file's runs (nominal
    and every variant) and ``[objective]``: the design parameters that
    ``studies/tune.toml`` names for its kind, searched in their logarithms
    within that file's bounds, from its gain file's values. Writes the tuned
    gain file ``<controller>_gains.toml``, ``<controller>_tuned.toml`` (the
    table naming it, to paste into the loop file), ``history.csv`` and
    ``summary.json``."""
    from toolbox.analysis.tuning import design_search, load_objective
    from toolbox.errors import ToolboxError

    c = loop.controllers[controller]
    model = loop_kind(loop)
    if c["kind"] not in model.controller_kinds():
        raise ToolboxError(f"{loop.path}: controller '{controller}' is an FMU: it has no "
                           "design parameters to tune")
    gains = c.get("gains") or model.controller_kinds()[c["kind"]].default_gains
    box = design_search(controller, c["kind"], gains, load_objective(), lambda d: _trial_cost(
        loop, controller, {**c, "design": tuple(sorted(d.items()))}), budget=budget,
        steps=float(loop.objective.get("initial_step", 0.3)), progress=progress)
    found = box.found
    out = Path(out)
    gain_file = out / f"{controller}_gains.toml"
    tuned = box.design(found.best.x)
    summary = {"loop_file": str(loop_file), "controller": controller, "kind": c["kind"],
               "objective": _weights(loop.objective),
               "objective_before": found.first.objective, "objective_after": found.best.objective,
               "evaluations": len(found.evaluations), "bounds_file": load_objective().path,
               "gain_file": str(gain_file.resolve()),
               "parameters": {n: {"before": box.start[n], "after": tuned[n], "lower": b_lo,
                                  "upper": b_hi} for n, b_lo, b_hi in box.bounds},
               "message": found.message}
    header = [f"# {controller} ({c['kind']}) tuned by toolbox tune --loop on "
              f"{Path(loop_file).name}"]
    table = [f"{header[0]}: objective {found.first.objective:.6g} -> "
             f"{found.best.objective:.6g} in {len(found.evaluations)} evaluations",
             f"[controllers.{controller}]", f"kind = {_toml(c['kind'])}",
             f"gains = {_toml(str(gain_file.resolve()))}"]
    with output_folder(out) as folder:
        box.write_gains(folder / gain_file.name, c["kind"], gains, header)
        (folder / "history.csv").write_text(found.history_csv(
            box.names, lambda x: box.design(x).values()))
        (folder / f"{controller}_tuned.toml").write_text("\n".join(table) + "\n")
        write_json(folder / "summary.json", summary)
    return summary


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml(str(k))} = {_toml(x)}" for k, x in v.items()) + " }"
    return repr(float(v)) if isinstance(v, float) else repr(v)
