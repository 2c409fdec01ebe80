"""Planning scenarios as TOML files (``studies/scenarios/*.toml``).

::

    [scenario]                # name, description, source
    [planner]                 # spacing (m), margin (m), candidates
    start = [x, y, z]         # or starts = [[...], ...] for several runs
    goal = [x, y, z]
    [[obstacles]]             # type = "sphere" | "cylinder" | "capsule" | "box"
    [[moving]]                # p0 (m), velocity (m/s), radius (m)
    [dynamics]                # speed (m/s), uav_radius (m), horizon (s), accel (m/s2)

Every key is checked: an unknown key, a missing field or an impossible
value is a :class:`ScenarioError` naming the file, the key and what is
expected.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

import numpy as np

from toolbox.errors import ToolboxError
from toolbox.navigation.dynamic import MovingSphere
from toolbox.navigation.geometry import Box, Capsule, Cylinder, GeometryError, Sphere

__all__ = ["ScenarioError", "Scenario", "load_scenario"]


class ScenarioError(ToolboxError, ValueError):
    """A scenario file that cannot be used."""


_SHAPES = {"sphere": ("center", "radius"), "cylinder": ("base_center", "radius", "height"),
           "capsule": ("p0", "p1", "radius"), "box": ("lo", "hi")}
_TOP = {"scenario", "planner", "start", "starts", "goal", "obstacles", "moving", "dynamics",
        "mission"}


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
    candidates: tuple = ("over", "beside", "plane")
    speed: float | None = None
    uav_radius: float = 0.5
    horizon: float | None = None
    accel: float | None = None
    description: str = ""
    source: str = ""
    mission: dict = field(default_factory=dict)


def _err(path, key, what):
    return ScenarioError(f"scenario '{path}': {key}: {what}")


def _point(path, key, v):
    a = np.asarray(v, dtype=float) if isinstance(v, list) else None
    if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
        raise _err(path, key, f"expected three finite numbers in m, got {v!r}")
    return a


def _number(path, key, v, positive=True):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
            (positive and v <= 0) or v < 0:
        raise _err(path, key, f"expected a {'positive' if positive else 'non-negative'} "
                              f"number, got {v!r}")
    return float(v)


def _check_keys(path, where, table, allowed, required=()):
    if not isinstance(table, dict):
        raise _err(path, where, "expected a table")
    bad = set(table) - set(allowed)
    if bad:
        raise _err(path, f"{where}.{sorted(bad)[0]}" if where else sorted(bad)[0],
                   f"unknown key; allowed: {', '.join(sorted(allowed))}")
    for r in required:
        if r not in table:
            raise _err(path, f"{where}.{r}" if where else r, "missing")


def load_scenario(file) -> Scenario:
    """Read and check a scenario file (a path, or a packaged scenario's name
    such as ``fig4_11``)."""
    from toolbox.resources import scenario_path

    path = scenario_path(file)
    if not path.is_file():
        from toolbox.resources import studies_dir

        have = sorted(q.stem for q in (studies_dir() / "scenarios").glob("*.toml"))
        raise ScenarioError(f"no scenario file '{path}'; packaged scenarios (by name): "
                            f"{', '.join(have) or 'none'}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario '{path}' is not valid TOML: {exc}") from None
    _check_keys(path, "", data, _TOP, ("goal",))
    meta = data.get("scenario", {})
    _check_keys(path, "scenario", meta, {"name", "description", "source", "notes"})
    if "start" in data and "starts" in data:
        raise _err(path, "start", "give start or starts, not both")
    if "start" in data:
        starts = [_point(path, "start", data["start"])]
    elif "starts" in data:
        starts = [_point(path, f"starts[{i}]", s) for i, s in enumerate(data["starts"])]
        if not starts:
            raise _err(path, "starts", "expected at least one start")
    else:
        raise _err(path, "start", "missing (or give starts)")
    goal = _point(path, "goal", data["goal"])
    planner = data.get("planner", {})
    _check_keys(path, "planner", planner, {"spacing", "margin", "candidates"})
    spacing = _number(path, "planner.spacing", planner.get("spacing", 1.0))
    margin = _number(path, "planner.margin", planner.get("margin", 0.5), positive=False)
    cands = tuple(planner.get("candidates", ("over", "beside", "plane")))
    obstacles, shapes = [], []
    for i, ob in enumerate(data.get("obstacles", [])):
        where = f"obstacles[{i}]"
        if not isinstance(ob, dict) or "type" not in ob:
            raise _err(path, f"{where}.type", f"missing; one of {', '.join(_SHAPES)}")
        kind = ob["type"]
        if kind not in _SHAPES:
            raise _err(path, f"{where}.type", f"{kind!r} is not one of {', '.join(_SHAPES)}")
        fields_ = _SHAPES[kind]
        extra = {"name", "cover_margin", "cover"} if kind == "box" else {"name"}
        _check_keys(path, where, ob, {"type", *fields_, *extra}, fields_)
        vals = {}
        for f in fields_:
            if f in ("radius", "height"):
                vals[f] = _number(path, f"{where}.{f}", ob[f])
            else:
                vals[f] = tuple(_point(path, f"{where}.{f}", ob[f]))
        try:
            shape = {"sphere": Sphere, "cylinder": Cylinder, "capsule": Capsule,
                     "box": Box}[kind](**vals)
        except GeometryError as exc:
            raise _err(path, where, str(exc)) from None
        obstacles.append(shape)
        if kind != "box":
            shapes.append(shape)
            continue
        style = ob.get("cover", "auto")
        if style not in ("auto", "sphere+cylinder"):
            raise _err(path, f"{where}.cover", f"{style!r} is not 'auto' or 'sphere+cylinder'")
        cover = shape.covering(_number(path, f"{where}.cover_margin",
                                       ob.get("cover_margin", 0.0), positive=False), style)
        shapes.extend(cover if isinstance(cover, tuple) else [cover])
    moving = []
    for i, mv in enumerate(data.get("moving", [])):
        where = f"moving[{i}]"
        _check_keys(path, where, mv, {"p0", "velocity", "radius", "name"},
                    ("p0", "velocity", "radius"))
        moving.append(MovingSphere(tuple(_point(path, f"{where}.p0", mv["p0"])),
                                   tuple(_point(path, f"{where}.velocity", mv["velocity"])),
                                   _number(path, f"{where}.radius", mv["radius"])))
    dyn = data.get("dynamics", {})
    _check_keys(path, "dynamics", dyn, {"speed", "uav_radius", "horizon", "accel"})
    if moving and "speed" not in dyn:
        raise _err(path, "dynamics.speed", "missing: moving obstacles need the vehicle's speed")
    mission = data.get("mission", {})
    if not isinstance(mission, dict):
        raise _err(path, "mission", "expected a table")
    return Scenario(meta.get("name", path.stem), str(path), starts, goal, obstacles, shapes,
                    moving, spacing, margin, cands,
                    _number(path, "dynamics.speed", dyn["speed"]) if "speed" in dyn else None,
                    _number(path, "dynamics.uav_radius", dyn.get("uav_radius", 0.5)),
                    _number(path, "dynamics.horizon", dyn["horizon"]) if "horizon" in dyn
                    else None,
                    _number(path, "dynamics.accel", dyn["accel"]) if "accel" in dyn else None,
                    meta.get("description", ""), meta.get("source", ""), mission)
