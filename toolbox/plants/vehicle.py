"""Vehicle parameter files: ``models/quadrotor/<vehicle>.toml``.

Each parameter is a table with ``value``, ``unit``, ``doc`` and ``source``.
The loader checks every key against the parameters the model needs, every
unit against the expected one, and every value for finiteness and sign.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from toolbox.core.ports import units_compatible
from toolbox.errors import ToolboxError

__all__ = ["VehicleParam", "Vehicle", "load_vehicle", "models_dir", "QUADROTOR_PARAMS"]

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
    """A vehicle parameter file that cannot be used."""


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


def load_vehicle(vehicle: str | Path = "os4",
                 expected: dict[str, tuple[str, bool]] = QUADROTOR_PARAMS) -> Vehicle:
    """Load ``models/quadrotor/<vehicle>.toml`` (or a path to a TOML file)."""
    path = Path(vehicle)
    if path.suffix != ".toml":
        path = models_dir() / "quadrotor" / f"{vehicle}.toml"
    if not path.is_file():
        have = sorted(p.stem for p in (models_dir() / "quadrotor").glob("*.toml"))
        raise VehicleError(f"no vehicle file '{path}'; vehicles: {', '.join(have) or '(none)'}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"'{path}' is not valid TOML: {exc}") from None
    unknown_top = set(data) - {"vehicle", "params"}
    if unknown_top:
        raise VehicleError(f"'{path}': unknown table '{sorted(unknown_top)[0]}'; expected "
                           "[vehicle] and [params.<name>]")
    meta = data.get("vehicle", {})
    raw = data.get("params", {})
    unknown = set(raw) - set(expected)
    if unknown:
        raise VehicleError(f"'{path}': unknown parameter '{sorted(unknown)[0]}'; expected: "
                           f"{', '.join(expected)}")
    missing = [k for k in expected if k not in raw]
    if missing:
        raise VehicleError(f"'{path}': missing parameters {missing}; each needs value, unit "
                           "and source")
    params = {}
    for name, (unit, positive) in expected.items():
        entry = raw[name]
        if not isinstance(entry, dict):
            raise VehicleError(f"'{path}': params.{name} must be a table with value, unit, "
                               "doc and source")
        extra = set(entry) - {"value", "unit", "doc", "source"}
        if extra:
            raise VehicleError(f"'{path}': params.{name} has an unknown key "
                               f"'{sorted(extra)[0]}'; allowed: value, unit, doc, source")
        for key in ("value", "unit", "source"):
            if key not in entry:
                raise VehicleError(f"'{path}': params.{name} has no '{key}'")
        try:
            value = float(entry["value"])
        except (TypeError, ValueError):
            raise VehicleError(f"'{path}': params.{name}.value = {entry['value']!r} is not a "
                               "number") from None
        if not math.isfinite(value) or (positive and value <= 0) or value < 0:
            need = "positive" if positive else "non-negative"
            raise VehicleError(f"'{path}': params.{name}.value = {value!r} must be a finite, "
                               f"{need} number")
        if not units_compatible(entry["unit"], unit) or not entry["unit"].strip():
            raise VehicleError(f"'{path}': params.{name} is in [{entry['unit']}] but the model "
                               f"expects [{unit}]")
        params[name] = VehicleParam(name, value, entry["unit"], entry.get("doc", ""),
                                    entry["source"])
    return Vehicle(meta.get("name", path.stem), meta.get("description", ""),
                   meta.get("reference", ""), str(path), params)
