"""What the quad-rotor controllers share: their ports and the mixer.

Every controller (fuzzy, PID, LQR) is a discrete-time CasADi model with the
same inputs and outputs, so a study swaps one for another by name:

inputs
    ``ref`` (3, m), ``yaw_ref`` (rad, default 0), ``pos`` (3, m),
    ``vel`` (3, m/s), ``att`` (3, rad: roll, pitch, yaw) and ``rates``
    (3, rad/s, default 0; the fuzzy controller does not use it).
outputs
    ``F`` (4, N: rotor thrust commands), ``vel_ref`` (3, m/s),
    ``att_ref`` (3, rad) and ``u`` (4: u1..u4 of Eq. 3.10, N).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from toolbox.core.casadi_model import ModelBuilder
from toolbox.plants.quadrotor import MIX
from toolbox.plants.vehicle import load_vehicle

__all__ = ["ControllerIO", "controller_io", "finish_controller", "wrap_angle",
           "load_section", "write_section"]


@dataclass
class ControllerIO:
    ref: ca.SX
    yaw_ref: ca.SX
    pos: ca.SX
    vel: ca.SX
    att: ca.SX
    rates: ca.SX
    mass: ca.SX
    grav: ca.SX
    vehicle: dict


def controller_io(mb: ModelBuilder, vehicle: str = "os4") -> ControllerIO:
    """Declare the common inputs and the parameters ``m`` and ``g``."""
    veh = load_vehicle(vehicle).values()
    return ControllerIO(
        ref=mb.input("ref", 3, unit="m", doc="reference position"),
        yaw_ref=mb.input("yaw_ref", 1, unit="rad", doc="reference yaw", default=0.0),
        pos=mb.input("pos", 3, unit="m", doc="measured position"),
        vel=mb.input("vel", 3, unit="m/s", doc="measured velocity"),
        att=mb.input("att", 3, unit="rad", doc="measured roll, pitch, yaw"),
        rates=mb.input("rates", 3, unit="rad/s", doc="measured Euler-angle rates",
                       default=np.zeros(3)),
        mass=mb.param("m", veh["m"], unit="kg", doc="vehicle mass"),
        grav=mb.param("g", veh["g"], unit="m/s2", doc="gravity"),
        vehicle=veh)


def wrap_angle(a):
    """An angle difference the short way round, in (-pi, pi]."""
    return ca.atan2(ca.sin(a), ca.cos(a))


def finish_controller(mb: ModelBuilder, u, vel_ref, att_ref) -> None:
    """Mixer (Eq. 3.10 inverted) and the common outputs."""
    F = ca.solve(ca.DM(MIX), u)
    mb.output("F", F, unit="N", doc="rotor thrust commands F1..F4")
    mb.output("vel_ref", vel_ref, unit="m/s", doc="desired velocity")
    mb.output("att_ref", att_ref, unit="rad", doc="desired roll, pitch, yaw")
    mb.output("u", u, unit="N", doc="u1..u4 of Eq. 3.10")


def load_section(name, section: str, cls):
    """The dataclass ``cls`` (fields made with :func:`toolbox.config.setting`)
    from ``[section]`` of ``models/control/<name>.toml`` (or a path): every
    value checked for type, sign and bounds, unknown keys refused, a key
    left out takes its default."""
    from pathlib import Path

    from toolbox import config
    from toolbox.errors import ToolboxError
    from toolbox.plants.vehicle import models_dir

    path = Path(name)
    if path.suffix != ".toml":
        path = models_dir() / "control" / f"{name}.toml"
    if not path.is_file():
        have = sorted(p.stem for p in (models_dir() / "control").glob("*.toml"))
        raise ToolboxError(f"no controller file '{path}'; controller files (by name): "
                           f"{', '.join(have) or '(none)'}")
    data = config.load(path, config.Table({section: config.schema_of(cls)}), "controller")
    return config.build(cls, data[section])


def write_section(path, section: str, values, units: dict, header: list[str]):
    """Write the dataclass ``values`` as ``[section]`` of a TOML file that
    :func:`load_section` reads back, one ``key = value  # unit`` per field,
    after the comment lines ``header``."""
    from dataclasses import asdict

    from toolbox.files import atomic_write

    lines = [*header, f"[{section}]"]
    lines += [f"{k} = {float(v)!r}  # {units[k]}" for k, v in asdict(values).items()]
    return atomic_write(path, "\n".join(lines) + "\n")
