"""Parameter files: ``models/<model>/<name>.toml`` (the quad-rotor's
vehicles ``models/quadrotor/<vehicle>.toml``, the DC motor's
``models/dc_motor/<name>.toml``) or a user's own.

A header table (``[vehicle]`` or ``[model]``: name, description, reference)
and one table per parameter with ``value``, ``unit``, ``doc`` and
``source``. The loader checks every key against the parameters the model
needs, every unit against the expected one, and every value for finiteness
and sign; a file read without expectations (a user's model, checked against
the model when it is built) takes any parameter with a finite value.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from toolbox import config
from toolbox.core.ports import units_compatible
from toolbox.errors import ToolboxError

__all__ = ["VehicleParam", "Vehicle", "load_vehicle", "load_parameters", "models_dir",
           "QUADROTOR_PARAMS"]

# name: (unit, must be positive)
QUADROTOR_PARAMS: dict[str, tuple[str, bool]] = {
    "m": ("kg", True), "l": ("m", True), "Ixx": ("kg.m2", True), "Iyy": ("kg.m2", True),
    "Izz": ("kg.m2", True), "b": ("N.s2", True), "d": ("N.m.s2", True),
    "Jr": ("kg.m2", False), "g": ("m/s2", True), "F_max": ("N", True),
    "K_fx": ("N.s/m", False), "K_fy": ("N.s/m", False), "K_fz": ("N.s/m", False),
    "K_rx": ("N.s", False), "K_ry": ("N.s", False), "K_rz": ("N.m.s", False),
    "tau_m": ("s", True),
}


class VehicleError(ToolboxError):
    """A vehicle that does not exist (a bad file is a
    :class:`toolbox.config.ConfigError`)."""


@dataclass(frozen=True)
class VehicleParam:
    name: str
    value: float
    unit: str
    doc: str
    source: str


@dataclass(frozen=True)
class Vehicle:
    name: str
    description: str
    reference: str
    path: str
    params: dict[str, VehicleParam]

    def values(self) -> dict[str, float]:
        return {k: p.value for k, p in self.params.items()}


def models_dir() -> Path:
    """``models/`` (:func:`toolbox.resources.models_dir`)."""
    from toolbox.resources import models_dir as folder

    return folder()


def _param_schema(unit: str, positive: bool):
    return config.Table({"value": config.Number(unit, **({"gt": 0} if positive else {"min": 0})),
                         "unit": config.Text(nonempty=True), "doc": config.Text(default=""),
                         "source": config.Text()})


_HEADER = config.Table({"name": config.Text(default=""), "description": config.Text(default=""),
                       "reference": config.Text(default="")}, default=dict)


def vehicle_schema(expected: dict[str, tuple[str, bool]] | None = QUADROTOR_PARAMS
                   ) -> config.Table:
    """The schema of a parameter file: ``[vehicle]`` or ``[model]`` (name,
    description, reference) and one ``[params.<name>]`` table per parameter
    (``expected=None``: any parameters, values finite)."""
    params = (config.Table({k: _param_schema(*v) for k, v in expected.items()})
              if expected is not None else config.Table(rest=config.Table({
                  "value": config.Number(""), "unit": config.Text(nonempty=True),
                  "doc": config.Text(default=""), "source": config.Text()})))
    return config.Table({"vehicle": _HEADER, "model": _HEADER, "params": params})


def load_vehicle(vehicle: str | Path = "os4",
                 expected: dict[str, tuple[str, bool]] | None = QUADROTOR_PARAMS,
                 folder: str = "quadrotor") -> Vehicle:
    """Load ``models/<folder>/<vehicle>.toml`` (or a path to a TOML file)."""
    path = Path(vehicle)
    if path.suffix != ".toml":
        path = models_dir() / folder / f"{vehicle}.toml"
    if not path.is_file():
        have = sorted(p.stem for p in (models_dir() / folder).glob("*.toml"))
        what = "vehicle" if folder == "quadrotor" else "parameter"
        raise VehicleError(f"no {what} file '{path}'; {what}s: {', '.join(have) or '(none)'}")
    data = config.load(path, vehicle_schema(expected), "parameter file")
    params = {}
    for name, entry in data["params"].items():
        unit = expected[name][0] if expected is not None else entry["unit"]
        if not units_compatible(entry["unit"], unit):
            raise config.ConfigError(path, f"params.{name}.unit", f"the model's unit [{unit}] "
                                     "(or one it converts)", f"[{entry['unit']}]")
        params[name] = VehicleParam(name, entry["value"], entry["unit"], entry["doc"],
                                    entry["source"])
    meta = data["vehicle"] if any(data["vehicle"].values()) else data["model"]
    return Vehicle(meta["name"] or path.stem, meta["description"], meta["reference"], str(path),
                   params)


def load_parameters(path: str | Path) -> dict[str, VehicleParam]:
    """The parameters of a parameter file of any model (units as written;
    the model checks them against its own when the values are applied)."""
    return load_vehicle(path, expected=None).params
