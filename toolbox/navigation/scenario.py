"""Planning scenarios as TOML files (``studies/scenarios/*.toml``).

::

    [scenario]                # name, description, source
    [planner]                 # spacing (m), margin (m), candidates, method, ground (m)
    start = [x, y, z]         # or starts = [[...], ...] for several runs
    goal = [x, y, z]
    [[obstacles]]             # type = "sphere" | "cylinder" | "capsule" | "box"
    [[moving]]                # p0 (m), velocity (m/s), radius (m)
    [dynamics]                # speed (m/s), uav_radius (m), horizon (s), accel (m/s2)

Every key is checked (:mod:`toolbox.config`): an unknown key, a missing
field or an impossible value is a :class:`toolbox.config.ConfigError`
naming the file, the key, what is expected and what was given.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from dataclasses import field as dataclass_field

import numpy as np

from toolbox import config
from toolbox.config import setting
from toolbox.errors import ToolboxError
from toolbox.navigation.dynamic import MovingSphere
from toolbox.navigation.geometry import Box, Capsule, Cylinder, GeometryError, Sphere
from toolbox.navigation.planner import CANDIDATES

__all__ = ["ScenarioError", "Scenario", "MissionSettings", "MODES", "METHODS", "SCHEMA",
           "load_scenario"]

#: how the sequencer flies the path
MODES = ("spheres", "stop", "cruise")
#: the planners: ours, and the dissertation's as written
METHODS = ("enhanced", "dissertation")


class ScenarioError(ToolboxError, ValueError):
    """A scenario that cannot be flown (a bad file is a
    :class:`toolbox.config.ConfigError`)."""


@dataclass(frozen=True)
class MissionSettings:
    """The ``[mission]`` table of a scenario (and the mission's options)."""

    radius: float = setting(3.0, "m", "acceptance-sphere radius", gt=0)
    #: "spheres" (acceptance spheres), "stop" (the stop-and-go baseline) or
    #: "cruise" (a target moving along the path at cruise_speed)
    mode: str = dataclass_field(default="spheres", metadata={"choices": MODES})
    stop_tolerance: float = setting(0.3, "m", "how close 'stop' mode comes to each waypoint",
                                    gt=0)
    stop_speed: float = setting(0.02, "m/s", "'stop' mode: slower than this counts as stopped",
                                gt=0)
    stop_dwell: float = setting(0.5, "s", "'stop' mode: how long the vehicle stays stopped "
                                "at each waypoint", gt=0, max=60.0)
    stop_time: float = setting(300.0, "s", "the longest the mission may take", gt=0,
                               max=36000.0)
    arrival_radius: float = setting(1.0, "m", "within this of the goal counts as arrived", gt=0)
    cruise_speed: float = setting(1.5, "m/s", "the speed flown in 'cruise' mode, and the one "
                                  "the sequencer predicts conflicts with", gt=0, max=50)
    start_index: int = setting(0, "", "which of the scenario's starts to fly from", min=0)


_POINT = config.Vector(3, "m")
_LENGTH = config.Number("m", gt=0)
_NAME = config.Text(default="")
_SHAPES = {
    "sphere": config.Table({"center": _POINT, "radius": _LENGTH, "name": _NAME}),
    "cylinder": config.Table({"base_center": _POINT, "radius": _LENGTH, "height": _LENGTH,
                              "name": _NAME}),
    "capsule": config.Table({"p0": _POINT, "p1": _POINT, "radius": _LENGTH, "name": _NAME}),
    "box": config.Table({"lo": _POINT, "hi": _POINT, "name": _NAME,
                         "cover_margin": config.Number("m", min=0, default=0.0),
                         "cover": config.Text(("auto", "sphere+cylinder"), default="auto")}),
}
_CLASSES = {"sphere": Sphere, "cylinder": Cylinder, "capsule": Capsule, "box": Box}

#: the schema of a scenario file
SCHEMA = config.Table({
    "scenario": config.Table({"name": _NAME, "description": _NAME, "source": _NAME,
                              "notes": _NAME}, default=dict),
    "planner": config.Table({
        "spacing": config.Number("m", gt=0, default=1.0, doc="waypoint spacing"),
        "margin": config.Number("m", min=0, default=0.5, doc="clearance kept from obstacles"),
        "candidates": config.ListOf(config.Text(CANDIDATES), min_len=1,
                                    default=lambda: list(CANDIDATES)),
        "method": config.Text(METHODS, default="enhanced",
                              doc="enhanced (toolbox.navigation.plan_static) or dissertation "
                                  "(Sec. 2.5.2 as written: plan_dissertation)"),
        "ground": config.Number("m", default=0.0,
                                doc="the ground's height: no detour goes below it (by the "
                                    "margin)")},
        default=dict),
    "start": config.Vector(3, "m", default=None),
    "starts": config.ListOf(_POINT, min_len=1, default=None),
    "goal": _POINT,
    "obstacles": config.ListOf(config.Tagged("type", _SHAPES), default=list),
    "moving": config.ListOf(config.Table({"p0": _POINT, "velocity": config.Vector(3, "m/s"),
                                          "radius": _LENGTH, "name": _NAME}), default=list),
    "dynamics": config.Table({
        "speed": config.Number("m/s", gt=0, default=None, doc="the vehicle's speed"),
        "uav_radius": config.Number("m", gt=0, default=0.5),
        "horizon": config.Number("s", gt=0, default=None),
        "accel": config.Number("m/s2", gt=0, default=None)}, default=dict),
    "mission": config.schema_of(MissionSettings, partial=True),
    "vehicle": config.Table({
        "loop": config.Text(nonempty=True, doc="a loop file of the built-in quad-rotor "
                            "(relative to the scenario): its vehicle and controllers"),
        "controller": config.Text(nonempty=True, default=None, doc="one of the loop file's "
                                  "controllers (default: its first)")}, default=None),
})


@dataclass
class Scenario:
    name: str
    path: str
    starts: list
    goal: np.ndarray
    obstacles: list
    shapes: list                 # what the planner sees (boxes covered)
    moving: list
    spacing: float = 1.0
    margin: float = 0.5
    candidates: tuple = CANDIDATES
    speed: float | None = None
    uav_radius: float = 0.5
    horizon: float | None = None
    accel: float | None = None
    description: str = ""
    source: str = ""
    mission: dict = field(default_factory=dict)   # the keys the file gives
    method: str = "enhanced"
    ground: float | None = 0.0    # m
    #: per shape the planner sees: (its obstacle's index, "name (type)", cover kind or None)
    owners: list = field(default_factory=list)
    #: ``[vehicle]``: the loop file flown (a path) and its controller (None: the first)
    vehicle: dict | None = None

    def depths(self, points) -> dict:
        """The path ``points`` against every body and every cover of a box
        (:func:`toolbox.navigation.clearance.penetrations`): clearance,
        depth and where, each named."""
        from toolbox.navigation.clearance import penetrations

        label = {i: lab for i, lab, _ in self.owners}
        covers = [(s, f"cover of {label[i]}") for s, (i, _, kind) in zip(self.shapes,
                                                                         self.owners)
                  if kind is not None]
        return penetrations(points, self.obstacles, [s for s, _ in covers],
                            [label.get(i, f"{i}") for i in range(len(self.obstacles))],
                            [n for _, n in covers])


def load_scenario(file) -> Scenario:
    """Read and check a scenario file (a path, or a packaged scenario's name
    such as ``fig4_11``)."""
    from toolbox.resources import scenario_path

    path = scenario_path(file)
    if not path.exists():
        from toolbox.resources import studies_dir

        have = sorted(q.stem for q in (studies_dir() / "scenarios").glob("*.toml"))
        raise ScenarioError(f"no scenario file '{path}'; packaged scenarios (by name): "
                            f"{', '.join(have) or 'none'}")
    data = config.load(path, SCHEMA, "scenario")
    if (data["start"] is None) == (data["starts"] is None):
        raise config.ConfigError(path, "start", given="both" if data["start"] else "neither",
                                 problem="give start = [x, y, z] or starts = [[x, y, z], ...], "
                                 "one of the two")
    starts = [np.array(data["start"])] if data["start"] is not None else \
        [np.array(s) for s in data["starts"]]
    obstacles, shapes, owners = [], [], []
    for i, ob in enumerate(data["obstacles"]):
        kind = ob["type"]
        label = (f"'{ob['name']}' ({kind})" if ob.get("name") else f"{i} ({kind})")
        vals = {k: v for k, v in ob.items() if k not in ("type", "name", "cover", "cover_margin")}
        try:
            shape = _CLASSES[kind](**vals)
        except GeometryError as exc:
            raise config.ConfigError(path, f"obstacles[{i}]", f"a {kind} that exists",
                                     str(exc)) from None
        obstacles.append(shape)
        if kind != "box":
            shapes.append(shape)
            owners.append((i, label, None))
            continue
        cover = shape.covering(ob["cover_margin"], ob["cover"])
        cover = cover if isinstance(cover, tuple) else (cover,)
        shapes.extend(cover)
        owners.extend((i, label, ob["cover"]) for _ in cover)
    moving = [MovingSphere(mv["p0"], mv["velocity"], mv["radius"]) for mv in data["moving"]]
    dyn, planner, meta = data["dynamics"], data["planner"], data["scenario"]
    trip = min(float(np.linalg.norm(np.array(data["goal"]) - s)) for s in starts)
    if trip > 0 and planner["spacing"] > trip:
        # a waypoint spacing longer than the trip makes the limit cycle overshoot
        # by the spacing (a 1e9 m step on a 100 m trip)
        raise config.ConfigError(path, "planner.spacing", f"a spacing of at most the trip's "
                                 f"length from start to goal, {trip:.4g} m [m]",
                                 config.show(planner["spacing"]))
    if moving and dyn["speed"] is None:
        raise config.ConfigError(path, "dynamics.speed", "the vehicle's speed in m/s: moving "
                                 "obstacles need it", "nothing (missing)")
    vehicle = data["vehicle"]
    if vehicle is not None:
        loop = (path.parent / vehicle["loop"]).resolve()
        if not loop.is_file():
            raise config.ConfigError(path, "vehicle.loop", "a loop file that exists (paths are "
                                     "relative to the scenario)", config.show(vehicle["loop"]))
        vehicle = {**vehicle, "loop": str(loop)}
    return Scenario(meta["name"] or path.stem, str(path), starts, np.array(data["goal"]),
                    obstacles, shapes, moving, planner["spacing"], planner["margin"],
                    tuple(planner["candidates"]), dyn["speed"], dyn["uav_radius"],
                    dyn["horizon"], dyn["accel"], meta["description"], meta["source"],
                    data["mission"], planner["method"], planner["ground"], owners, vehicle)
