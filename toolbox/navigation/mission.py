"""The navigation mission of chapter 4: plan, track, control, fly.

One diagram: the waypoint sequencer (acceptance spheres, or stop-and-go),
the controller (fuzzy by default; PID or LQR by name), the plant (the CasADi
block, or its exported FMU) and the moving obstacles as a block. The path
is planned once, before the run, by :func:`toolbox.navigation.plan_path`
(head-on encounters shape it; crossing traffic is waited for during the
flight by the sequencer). The master steps at the controller's 100 Hz and
the plant integrates 10 RK4 steps of 1 ms in each.

:func:`run_mission` returns (and writes) ``summary.json`` with ``reached``,
``arrival_time_s``, ``path_length_flown_m``, the tracking error RMS and max
against the planned path, how close it came to each waypoint
(``waypoint_miss_median_m``, ``waypoint_miss_max_m``: the acceptance
spheres pass them less closely, Fig. 4.16), ``min_separation_m`` to every obstacle and moving
obstacle, the speed variation (std / mean of the speed while flying),
``speed_cruise_m_s`` and ``speed_ripple`` (mean, and std / mean, over the
middle half of the flight, waits left out), ``wait_intervals``, ``waits``
(start, end, duration, where, and the predicted collision that started it:
``predicted_collision_m``, the obstacle's centre, and ``predicted_vehicle_m``)
and the planner's ``planned_waits``, and
``real_time_factor``; CSVs, a 3D plot, and the position and velocity plots
of the dissertation (with moving obstacles, Figs. 4.19-4.21 in
``mission_traffic.png``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from toolbox import config
from toolbox.core import Master
from toolbox.errors import ToolboxError
from toolbox.files import atomic_write
from toolbox.navigation.clearance import body_distances
from toolbox.navigation.dynamic import plan_path
from toolbox.navigation.scenario import MissionSettings, ScenarioError, load_scenario
from toolbox.navigation.tracking import MovingObstacles, WaypointSequencer
from toolbox.report import figure, output_folder, save, subplots, write_summary

__all__ = ["build_mission", "run_mission", "mission_settings", "vehicle", "Vehicle",
           "MissionResult", "RECORD"]

#: the signals a mission records (the others are checked for NaN per chunk)
RECORD = ["plant.pos", "plant.vel", "seq.ref", "seq.holding", "plant.saturation"]

def mission_settings(sc, overrides=None) -> MissionSettings:
    """The mission's settings: the defaults, then the scenario's
    ``[mission]`` table, then ``overrides`` (keyword arguments or options;
    None leaves a setting alone), each checked by the same schema."""
    from dataclasses import asdict

    schema = config.schema_of(MissionSettings, partial=True)
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    for k, v in given.items():
        if k not in schema.fields:
            raise ToolboxError(f"unknown mission setting '{k}': use one of "
                               f"{', '.join(schema.fields)}")
        given[k] = config.check(v, schema.fields[k], f"--{k.replace('_', '-')}")
    cfg = MissionSettings(**{**asdict(MissionSettings()), **sc.mission, **given})
    if cfg.start_index >= len(sc.starts):
        raise config.ConfigError(sc.path, "mission.start_index", f"one of the {len(sc.starts)} "
                                 f"starts (0 to {len(sc.starts) - 1})", str(cfg.start_index))
    start = sc.starts[cfg.start_index]
    if np.linalg.norm(sc.goal - start) < cfg.arrival_radius:
        raise ScenarioError(f"scenario '{sc.path}': the start {tuple(map(float, start))} is "
                            f"within the arrival radius ({cfg.arrival_radius} m) of the goal: "
                            "there is nothing to fly")
    return cfg


@dataclass(frozen=True)
class Vehicle:
    """What a mission flies: the controller's block and name, the vehicle's
    model, the loop file they come from (None: by name) and the parameter
    values it changes."""

    block: object
    model: object
    controller: str
    loop: str | None = None
    parameters: dict = field(default_factory=dict)


def vehicle(sc, controller: str | None = None, loop=None, *, jit: bool = True) -> Vehicle:
    """The controller and the vehicle a mission flies. A loop file
    (``loop``, else the scenario's ``[vehicle] loop``) of the built-in
    quad-rotor gives both: its parameter set and ``[plant.parameters]``,
    and its controller ``controller`` (default: the file's first, or the
    scenario's ``[vehicle] controller``), gains included. Without one,
    ``controller`` names a kind of :data:`toolbox.control.CONTROLLERS` (or a
    controller FMU; default ``fuzzy``) on the design vehicle."""
    from toolbox.control import make_controller
    from toolbox.plants import model_kind

    kind = model_kind("quadrotor")
    if loop is None and sc.vehicle is not None:
        loop, controller = sc.vehicle["loop"], controller or sc.vehicle["controller"]
    if loop is None:
        name = controller or "fuzzy"
        return Vehicle(make_controller(name, jit=jit), kind.build(), name)
    from toolbox.loops import Loop, known_controller, load_loop, own_block

    lp = loop if isinstance(loop, Loop) else load_loop(loop)
    if lp.plant["builtin"] != kind.name:
        raise ToolboxError(f"{lp.path}: a mission flies the built-in quad-rotor: give a loop "
                           "file with builtin = \"quadrotor\" (this one's plant is "
                           f"{lp.plant['fmu'] or lp.plant['model'] or lp.plant['builtin']})")
    name = controller or next(iter(lp.controllers))
    known_controller(lp, name)
    changes = dict(lp.parameters)
    model = kind.build(changes, parameter_set=lp.plant["parameter_file"] or "")
    return Vehicle(own_block(kind, lp.controllers[name], jit=jit), model, name, lp.path,
                   changes)


def build_mission(sc, cfg, *, controller: str | None = None, loop=None,
                  plant: str = "native", jit: bool = True, method: str | None = None,
                  flown: Vehicle | None = None):
    """The mission diagram and the planned path; ``method`` (``enhanced``
    or ``dissertation``, the scenario's ``[planner] method`` by default)
    plans it (:func:`toolbox.navigation.study.plan_start`); ``controller``
    and ``loop``: the controller and the vehicle (:func:`vehicle`), or
    ``flown``, the vehicle built."""
    from toolbox.core import closed_loop
    from toolbox.navigation.study import plan_start
    from toolbox.plants import make_plant, model_kind

    v = flown if flown is not None else vehicle(sc, controller, loop, jit=jit)
    ctrl = v.block
    start = sc.starts[cfg.start_index]
    if (method or sc.method) == "enhanced":
        path = plan_path(start, sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                         moving=sc.moving, speed=sc.speed or cfg.cruise_speed,
                         uav_radius=sc.uav_radius, horizon=sc.horizon,
                         candidates=sc.candidates, accel=sc.accel, ground=sc.ground)
    else:
        path = plan_start(sc, start, method)
    T = ctrl.sample_period
    kind = model_kind("quadrotor")
    plant_block = make_plant(plant, v.model, substeps=10, step=T, jit=jit,
                             x0=dict(zip("xyz", map(float, start))),
                             params=v.parameters if str(plant).endswith(".fmu") else None)
    seq = WaypointSequencer("seq", path.waypoints, radius=cfg.radius, mode=cfg.mode,
                            stop_tolerance=cfg.stop_tolerance, stop_speed=cfg.stop_speed,
                            dwell=cfg.stop_dwell, moving=sc.moving,
                            speed=cfg.cruise_speed, uav_radius=sc.uav_radius,
                            margin=sc.margin, sample_period=5 * T,
                            horizon=sc.horizon if sc.horizon is not None else 15.0,
                            replan={"goal": sc.goal, "obstacles": sc.shapes,
                                    "spacing": sc.spacing, "margin": sc.margin,
                                    "candidates": sc.candidates, "ground": sc.ground})
    d = closed_loop(f"mission_{sc.name}", plant_block, ctrl,
                    measure={s: s for s in kind.measured}, actuate={i: i for i in kind.inputs},
                    inputs={"ctrl.ref": (seq, "ref")})
    d.connect("plant.pos", "seq.pos")
    if cfg.mode == "stop":
        d.connect("plant.vel", "seq.vel")
    if sc.moving:
        d.add(MovingObstacles("traffic", sc.moving, sample_period=seq.sample_period))
        d.connect("traffic.pos", "seq.obstacles_pos")
        d.connect("traffic.vel", "seq.obstacles_vel")
    return d, path, T


def _moving_on(res, speed) -> dict:
    """How often the target moved on, and the speed (m/s) at those samples."""
    ref = np.asarray(res["seq.ref"], float)
    k = np.flatnonzero(np.any(np.diff(ref, axis=0) != 0, axis=1))
    return {"target_moves": int(len(k)),
            "speed_when_moving_on_max_m_s": float(speed[k].max()) if len(k) else None}


def _polyline_distances(P, pts):
    """Distance from each row of P to the polyline ``pts`` (vectorised)."""
    a, b = pts[:-1], pts[1:]
    d = b - a
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
    t = np.clip(np.einsum("kij,ij->ki", P[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    return np.linalg.norm(P[:, None, :] - foot, axis=2).min(axis=1)


def _intervals(t, flag):
    out, on = [], None
    for ti, f in zip(t, flag):
        if f and on is None:
            on = ti
        elif not f and on is not None:
            out.append((float(on), float(ti)))
            on = None
    if on is not None:
        out.append((float(on), float(t[-1])))
    return out


@dataclass
class MissionResult:
    """What :func:`run_mission` measured (units in the names); ``summary.json``
    holds these, ``timing.json`` the wall-clock ones."""

    scenario: str
    controller: str
    plant: str
    mode: str
    planner_method: str
    cruise_speed_m_s: float
    acceptance_radius_m: float
    start_m: list
    goal_m: list
    reached: bool
    final_distance_m: float
    arrival_time_s: float | None
    path_length_planned_m: float
    path_length_flown_m: float
    tracking_error_rms_m: float
    tracking_error_max_m: float
    waypoint_miss_median_m: float   # how close the flight came to each waypoint it
    waypoint_miss_max_m: float      # passed (not the goal: the arrival radius)
    min_separation_m: dict
    speed_mean_m_s: float
    speed_variation: float | None
    speed_cruise_m_s: float | None
    speed_ripple: float | None
    wait_intervals_s: list
    waits: list
    planned_waits: list
    planner_choice: dict
    replans_in_flight_s: list
    planner_conflicts: list
    max_saturation_N: float
    collisions: list          # [{obstacle, start_s, end_s, depth_m}]: none on a clear flight
    simulated_s: float
    status: str
    wall_s: float = 0.0
    real_time_factor: float | None = None
    #: every time the target moved on to the next waypoint: how many, and the
    #: vehicle's largest speed at those moments (stop mode: below stop_speed)
    target_moves: int = 0
    #: the loop file whose vehicle and controller flew (None: the controller by name)
    loop_file: str | None = None
    speed_when_moving_on_max_m_s: float | None = None


def run_mission(scenario, *, controller: str | None = None, loop=None, plant: str = "native",
                out: Path | None = None, progress: bool = False, jit: bool = True,
                method: str | None = None, **overrides) -> MissionResult:
    """Fly a scenario's mission; see the module docs for the figures.
    ``controller`` and ``loop``: what flies (:func:`vehicle`: a loop file's
    vehicle and controller, or a controller by name, ``fuzzy`` by default);
    ``jit`` compiles the CasADi blocks to machine code (module docs);
    ``method`` names the planner (:func:`build_mission`)."""
    sc = load_scenario(scenario)
    cfg = mission_settings(sc, overrides)
    craft = vehicle(sc, controller, loop, jit=jit)
    d, path, T = build_mission(sc, cfg, plant=plant, jit=jit, method=method, flown=craft)
    goal = sc.goal
    arrival_r = cfg.arrival_radius
    stop = T * math.ceil(cfg.stop_time / T - 1e-9)
    wall = time.perf_counter()
    res = Master(d, T).run(stop, stop_when=_Arrived(goal, arrival_r, T), progress=progress,
                           record=RECORD)
    wall = time.perf_counter() - wall
    t, pos, vel = res.time, res["plant.pos"], res["plant.vel"]
    dist_goal = np.linalg.norm(pos - goal, axis=1)
    inside = np.flatnonzero(dist_goal < arrival_r)
    arrival = float(t[inside[0]]) if len(inside) else None
    upto = inside[0] + 1 if len(inside) else len(t)
    flown = float(np.linalg.norm(np.diff(pos[:upto], axis=0), axis=1).sum())
    wp = path.waypoints
    track = _polyline_distances(pos[:upto:5], wp)
    # how close the flight came to each waypoint it passed (those before the
    # one nearest to where it ended), in blocks: bounded memory
    last = min(int(np.argmin(np.linalg.norm(wp - pos[upto - 1], axis=1))), len(wp) - 1)
    miss = np.concatenate([_polyline_distances(wp[i:min(i + 8, last)], pos[:upto])
                           for i in range(1, last, 8)]) if last > 1 else np.zeros(1)
    speed = np.linalg.norm(vel, axis=1)
    holding = res["seq.holding"].astype(bool)
    moving_mask = (~holding[:upto]) & (t[:upto] > 1.0)
    sp = speed[:upto][moving_mask]
    sep_static = {f"obstacle {k} ({type(s).__name__})": float(body_distances(s, pos[::5]).min())
                  for k, s in enumerate(sc.shapes)}
    sep_moving = {}
    for j, ob in enumerate(sc.moving):
        centres = np.array([ob.at(ti) for ti in t])
        sep_moving[f"moving {j}"] = float((np.linalg.norm(pos - centres, axis=1)
                                           - ob.radius - sc.uav_radius).min())
    # the cruise: the middle half of the flight, waits left out (no start, no arrival)
    t_end = arrival if arrival is not None else float(t[-1])
    mid = (t >= 0.25 * t_end) & (t <= 0.75 * t_end) & ~holding
    sm = speed[mid]
    waits = []
    onsets = d.blocks["seq"].holds
    for a, b in _intervals(t, holding):
        m = (t >= a) & (t <= b)
        w = {"start_s": a, "end_s": b, "duration_s": b - a,
             "position_m": pos[m].mean(axis=0).tolist()}
        if onsets:           # the prediction that started it (the hold's first sample)
            _, c = min(onsets, key=lambda h: abs(h[0] - a))
            w["predicted_collision_m"] = [float(v) for v in c.obstacle_point]
            w["predicted_vehicle_m"] = [float(v) for v in c.point]
        waits.append(w)
    summary = MissionResult(
        scenario=sc.name, controller=craft.controller, plant=plant, mode=cfg.mode,
        planner_method=method or sc.method,
        cruise_speed_m_s=cfg.cruise_speed, acceptance_radius_m=cfg.radius,
        start_m=wp[0].tolist(), goal_m=goal.tolist(),
        reached=bool(dist_goal[-1] < arrival_r),
        final_distance_m=float(dist_goal[-1]),
        arrival_time_s=arrival,
        path_length_planned_m=path.length,
        path_length_flown_m=flown,
        tracking_error_rms_m=float(np.sqrt(np.mean(track ** 2))),
        tracking_error_max_m=float(track.max()),
        waypoint_miss_median_m=float(np.median(miss)), waypoint_miss_max_m=float(miss.max()),
        min_separation_m={**sep_static, **sep_moving},
        speed_mean_m_s=float(sp.mean()) if len(sp) else 0.0,
        speed_variation=float(sp.std() / sp.mean()) if len(sp) and sp.mean() > 0 else None,
        speed_cruise_m_s=float(sm.mean()) if len(sm) else None,
        speed_ripple=float(sm.std() / sm.mean()) if len(sm) and sm.mean() > 0 else None,
        wait_intervals_s=_intervals(t, holding),
        waits=waits,
        planned_waits=[{"start_s": a, "end_s": b, "position_m": list(q)}
                       for a, b, q in path.waits],
        planner_choice={str(k): v for k, v in path.choice.items()},
        replans_in_flight_s=[t_ for t_, _ in d.blocks["seq"].replans],
        planner_conflicts=[{k: (float(v) if isinstance(v, (float, np.floating)) else v)
                            for k, v in c.items()} for c in path.conflicts],
        max_saturation_N=float(np.abs(res["plant.saturation"]).max()),
        collisions=collisions(t, pos, sc),
        simulated_s=float(t[-1]), status=res.status, wall_s=wall,
        real_time_factor=float(t[-1] / wall) if wall > 0 else None,
        loop_file=craft.loop, **_moving_on(res, speed))
    if out is not None:
        with output_folder(out) as folder:
            _write(folder, sc, path, res, summary)
    return summary


class _Arrived:
    """The mission's end: within a quarter of the arrival radius of the goal
    and nearly still (speed below 0.1 m/s), looked at every 10th step (the
    steps ``k`` with ``k % 10 == 9``: 0.1 s at 0.01 s); one step at a time
    for the master, a chunk at a time for the fused loop (``columns``)."""

    def __init__(self, goal: np.ndarray, radius: float, step: float):
        self.goal, self.r2, self.step = np.asarray(goal, float), (0.25 * radius) ** 2, step

    def _hits(self, t, pos, vel):
        p = pos - self.goal
        return ((np.rint(np.asarray(t) / self.step).astype(np.int64) % 10 == 9)
                & ((p * p).sum(axis=-1) < self.r2) & ((vel * vel).sum(axis=-1) < 0.01))

    def __call__(self, t: float, v) -> bool:
        return bool(self._hits(t, v["plant.pos"], v["plant.vel"]))

    def columns(self, t: np.ndarray, v) -> int | None:
        hit = np.flatnonzero(self._hits(t, v["plant.pos"], v["plant.vel"]))
        return int(hit[0]) if len(hit) else None


def collisions(t: np.ndarray, pos: np.ndarray, sc) -> list[dict]:
    """Every interval in which the vehicle (a sphere of ``sc.uav_radius``)
    overlapped an obstacle, checked at every recorded step: the obstacle,
    start and end (s), the deepest overlap (m) and where and when it was
    (``at_m``, ``at_s``). The static obstacles are the bodies themselves
    (boxes, not their covers); moving ones are spheres along their tracks."""
    found = []
    bodies = [(f"obstacle {k} ({type(b).__name__})", body_distances(b, pos))
              for k, b in enumerate(sc.obstacles)]
    for j, ob in enumerate(sc.moving):
        centres = np.asarray(ob.p0, float) + np.outer(t, np.asarray(ob.velocity, float))
        bodies.append((f"moving {j}", np.linalg.norm(pos - centres, axis=1) - ob.radius))
    for name, dist in bodies:
        depth = sc.uav_radius - dist
        for a, b in _intervals(t, depth > 0):
            m = np.flatnonzero((t >= a) & (t <= b))
            k = m[int(np.argmax(depth[m]))]
            found.append({"obstacle": name, "start_s": a, "end_s": b,
                          "depth_m": float(depth[k]), "at_s": float(t[k]),
                          "at_m": [float(v) for v in pos[k]]})
    return sorted(found, key=lambda c: c["start_s"])


def _write(out: Path, sc, path, res, summary: MissionResult):
    res.save(out / "trajectory.csv")
    rows = ["x,y,z"] + [",".join(repr(float(v)) for v in w) for w in path.waypoints]
    atomic_write(out / "waypoints.csv", "\n".join(rows) + "\n")
    t, pos, vel = res.time, res["plant.pos"], res["plant.vel"]
    fig = figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    extent = []
    for shape in sc.shapes:          # a capsule's surface holds its end caps
        X, Y, Z = shape.surface()
        ax.plot_surface(X, Y, Z, alpha=0.2, color="tab:gray", linewidth=0)
        extent.append(np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1))
    w = path.waypoints
    ax.plot(w[:, 0], w[:, 1], w[:, 2], ">", ms=3, label="waypoints")
    ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], "-", lw=1.2, label="flown")
    for ob in sc.moving:
        tr = np.array([ob.at(ti) for ti in t[::20]])
        ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], "r--", lw=1, label="moving obstacle")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.scatter(*summary.start_m, marker="o", s=25, color="k", label="start")
    ax.scatter(*summary.goal_m, marker="*", s=70, color="k", label="goal")
    ax.legend(fontsize=7)
    ax.set_title(f"{sc.name}: {summary.controller}, {_mode_words(summary.mode)}, from "
                 f"({', '.join(f'{v:g}' for v in summary.start_m)}); "
                 + (f"arrives {summary.arrival_time_s:.1f} s" if summary.arrival_time_s
                    is not None else "does not arrive"), fontsize=9)
    from toolbox.navigation.study import equal_axes

    equal_axes(ax, np.vstack([w, pos, *extent]))
    save(fig, out / "mission_3d.png")
    fig, axes = subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for k, a in enumerate("xyz"):
        axes[0].plot(t, pos[:, k], label=a)
        axes[1].plot(t, vel[:, k], label=a)
    for a0, a1 in summary.wait_intervals_s:
        for ax in axes:
            ax.axvspan(a0, a1, color="tab:orange", alpha=0.15)
    axes[0].set_ylabel("position [m]")
    axes[1].set_ylabel("velocity [m/s]")
    axes[1].set_xlabel("t [s]")
    # one velocity scale for every mode (the stop-and-go and sphere flights
    # compare at a glance): the cruise speed, or the fastest flown if faster
    vmax = 1.1 * max(summary.cruise_speed_m_s, float(np.abs(vel).max()))
    axes[1].set_ylim(-vmax, vmax)
    axes[0].set_title(f"{sc.name}, {_mode_words(summary.mode)}: "
                      + (f"{len(summary.waits)} wait(s) shaded" if summary.waits
                         else "no wait"), fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    save(fig, out / "mission_time.png")
    if sc.moving:
        _plot_traffic(out / "mission_traffic.png", sc, t, pos, vel, summary)
    write_summary(out, summary)


def _mode_words(mode: str) -> str:
    return {"spheres": "acceptance spheres", "stop": "stop-and-go",
            "cruise": "cruise"}.get(mode, mode)


def _plot_traffic(path, sc, t, pos, vel, summary):
    """Figs. 4.19 to 4.21: the obstacle's velocity, the vehicle's, and both
    positions over time, the waits shaded."""

    ob = sc.moving[0]
    opos = np.array(ob.p0)[None] + t[:, None] * np.array(ob.velocity)[None]
    fig, axes = subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, a in enumerate("xyz"):
        axes[0].plot(t, np.full_like(t, ob.velocity[k]), label=f"obstacle v{a}")
        axes[1].plot(t, vel[:, k], label=f"vehicle v{a}")
        line, = axes[2].plot(t, pos[:, k], label=f"vehicle {a}")
        axes[2].plot(t, opos[:, k], "--", color=line.get_color(), label=f"obstacle {a}")
    for w in summary.waits:
        for ax in axes:
            ax.axvspan(w["start_s"], w["end_s"], color="tab:orange", alpha=0.15)
    axes[0].set_ylabel("obstacle velocity [m/s]")
    axes[1].set_ylabel("vehicle velocity [m/s]")
    axes[2].set_ylabel("position [m]")
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("Figs. 4.19-4.21: the obstacle at constant velocity, "
                      + ("the vehicle waits (shaded)" if summary.waits else
                         "the vehicle does not wait (this flight passes without one)"),
                      fontsize=9)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    save(fig, path)


def reference_model(reference=(2.0, 3.0, 10.0)):
    """A source with no state: the position reference ``ref`` (m) from its
    parameters ``ref_x``, ``ref_y``, ``ref_z`` (a system's reference as a
    component any SSP tool runs)."""
    import casadi as ca

    from toolbox.core.casadi_model import ModelBuilder

    mb = ModelBuilder("reference", "the position reference, from its parameters")
    ps = [mb.param(f"ref_{a}", float(v), unit="m", doc=f"reference {a}")
          for a, v in zip("xyz", reference)]
    mb.output("ref", ca.vertcat(*ps), unit="m", doc="position reference", names=("x", "y", "z"))
    return mb.build()


def export_ssp(out, *, stop_time: float = 20.0, reference=(2.0, 3.0, 10.0)):
    """The mission's closed loop as an SSP archive (``out``, .ssp): the
    quad-rotor plant, the fuzzy controller and the reference, each exported
    as an FMI 2.0 co-simulation FMU and wired element by element. The
    reference is a component whose parameters ``ref_x``, ``ref_y``,
    ``ref_z`` (m, defaults ``reference``) it outputs, so every SSP tool flies
    it (FMPy's ``simulate_ssp`` sets the system's own inputs to 0 unless it is
    handed them); the position ``x``, ``y``, ``z`` are the system's outputs."""
    import shutil

    from toolbox.control.fuzzy_controller import FuzzyController
    from toolbox.core import closed_loop
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.export import export_fmu
    from toolbox.fmi.ssp import to_ssp
    from toolbox.plants import model_kind
    from toolbox.runtime import temp_dir

    kind = model_kind("quadrotor")
    tmp = temp_dir("ssp")
    blocks = []
    try:
        plant = export_fmu(kind.build(), Path(tmp) / "plant.fmu", 2)
        ctrl_model = FuzzyController("ctrl").model
        ctrl = export_fmu(ctrl_model, Path(tmp) / "ctrl.fmu", 2)
        ref = export_fmu(reference_model(reference), Path(tmp) / "reference.fmu", 2,
                         step_size=ctrl_model.sample_period)
        p = FmuBlock(plant, "plant", vectors=False)
        c = FmuBlock(ctrl, "ctrl", vectors=False, sample_period=ctrl_model.sample_period)
        r = FmuBlock(ref, "reference", vectors=False, sample_period=ctrl_model.sample_period)
        blocks = [p, c, r]
        d = closed_loop("quadrotor_fuzzy", p, c,    # the FMUs' ports are their elements
                        measure={f"{s}[{i}]": f"{s}[{i}]" for s in kind.measured
                                 for i in range(3)},
                        actuate={f"F[{i}]": f"F[{i}]" for i in range(4)},
                        inputs={f"ctrl.ref[{i}]": (r, f"ref[{i}]") for i in range(3)})
        for i, axis in enumerate("xyz"):
            d.expose_output(axis, f"plant.pos[{i}]")
        return to_ssp(d, out, stop_time=stop_time)
    finally:
        for b in blocks:
            b.close()
        shutil.rmtree(tmp, ignore_errors=True)
