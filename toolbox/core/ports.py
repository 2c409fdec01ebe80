"""Ports, parameters and units.

Ports are named, never numbered. A port has a shape (``()`` for a scalar), a
unit string and a value type (``"float"``, ``"int"`` or ``"bool"``).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toolbox.errors import ConfigurationError, PortError

__all__ = ["Port", "Param", "parse_unit", "units_compatible"]

_KINDS = ("float", "int", "bool")


@dataclass(frozen=True)
class Port:
    """A named input or output of a block.

    Parameters
    ----------
    name : str
        The port's name, unique among the block's inputs (or outputs).
    shape : tuple of int, optional
        ``()`` for a scalar, ``(3,)`` for a 3-vector, and so on.
    unit : str, optional
        SI unit, for example ``"m"``, ``"m/s"``, ``"rad"``, ``"N"``;
        ``""`` means unspecified and is compatible with any unit.
    doc : str, optional
        One line of description.
    kind : {"float", "int", "bool"}, optional
        The value type; FMU integer and boolean variables map to ``"int"`` and
        ``"bool"``.
    default : optional
        For an input: the value it takes when nothing is connected to it.
        ``None`` means it must be connected.
    labels : tuple of str, optional
        Names of the elements of a vector port, in order (``("x", "y",
        "z")`` for a position): a result then gives ``res["plant.pos.z"]``
        and CSV columns ``plant.pos.z``. Empty: the elements go by index
        (``pos[2]``).
    """

    name: str
    shape: tuple = ()
    unit: str = ""
    doc: str = ""
    kind: str = "float"
    default: Any = field(default=None, compare=False)
    labels: tuple = field(default=(), compare=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name or "." in self.name:
            raise ConfigurationError(
                f"port name {self.name!r} is not allowed: use a non-empty "
                "string without dots")
        shape = tuple(int(n) for n in np.atleast_1d(self.shape)) if self.shape != () else ()
        if any(n <= 0 for n in shape):
            raise ConfigurationError(f"port '{self.name}': shape {self.shape} has a "
                                     "non-positive dimension")
        object.__setattr__(self, "shape", shape)
        if self.kind not in _KINDS:
            raise ConfigurationError(f"port '{self.name}': kind {self.kind!r} is not "
                                     f"one of {_KINDS}")
        if self.default is not None:
            object.__setattr__(self, "default", self.coerce(self.default))
        labels = tuple(self.labels)
        if labels and (len(shape) != 1 or len(labels) != shape[0] or len(set(labels)) != len(labels)
                       or not all(isinstance(s, str) and s and "." not in s and "[" not in s
                                  for s in labels)):
            raise ConfigurationError(f"port '{self.name}': labels {labels!r} must be "
                                     f"{shape[0] if len(shape) == 1 else 'no'} distinct names "
                                     "without dots or brackets, one per element of a vector")
        object.__setattr__(self, "labels", labels)

    def element(self, label: str) -> int:
        """The index of the element named ``label`` (or written ``[i]`` / ``i``)."""
        if label in self.labels:
            return self.labels.index(label)
        text = label[1:-1] if label.startswith("[") and label.endswith("]") else label
        if text.isdigit() and len(self.shape) == 1 and int(text) < self.shape[0]:
            return int(text)
        known = ", ".join(self.labels) if self.labels else \
            f"[0] to [{self.shape[0] - 1}]" if len(self.shape) == 1 else "(none: not a vector)"
        raise PortError(f"port '{self.name}' has no element '{label}'; elements: {known}")

    @property
    def size(self) -> int:
        """Number of scalar elements."""
        return int(np.prod(self.shape)) if self.shape else 1

    @property
    def dtype(self):
        return {"float": np.float64, "int": np.int64, "bool": np.bool_}[self.kind]

    def coerce(self, value):
        """Return ``value`` as this port's type and shape (a Python scalar for a
        scalar port, a numpy array otherwise), or raise ``ValueError``."""
        if not self.shape:
            arr = np.asarray(value)
            if arr.size != 1:
                raise ValueError(f"expected a scalar, got shape {arr.shape}")
            v = arr.reshape(()).item()
            return {"float": float, "int": int, "bool": bool}[self.kind](v)
        arr = np.asarray(value, dtype=self.dtype)
        if arr.shape != self.shape:
            raise ValueError(f"expected shape {self.shape}, got {arr.shape}")
        return arr


@dataclass(frozen=True)
class Param:
    """A named parameter of a block, with its default value and unit."""

    name: str
    default: Any
    unit: str = ""
    doc: str = ""


# --------------------------------------------------------------------------
# Units: a small parser into SI base dimensions and a scale, enough to tell
# "m/s" from "m.s-1" (the same) and "deg" from "rad" (different scale).
# No conversion is ever applied: incompatible units are an error.
_BASE = {  # symbol: (scale, {dimension: exponent})
    "1": (1.0, {}),
    "m": (1.0, {"m": 1}), "km": (1e3, {"m": 1}), "cm": (1e-2, {"m": 1}),
    "mm": (1e-3, {"m": 1}),
    "s": (1.0, {"s": 1}), "ms": (1e-3, {"s": 1}), "min": (60.0, {"s": 1}),
    "h": (3600.0, {"s": 1}),
    "kg": (1.0, {"kg": 1}), "g": (1e-3, {"kg": 1}),
    "A": (1.0, {"A": 1}), "K": (1.0, {"K": 1}), "mol": (1.0, {"mol": 1}),
    "cd": (1.0, {"cd": 1}),
    # angles are kept as their own dimension, so that a rad/m slip is caught
    "rad": (1.0, {"rad": 1}), "deg": (math.pi / 180.0, {"rad": 1}),
    "Hz": (1.0, {"s": -1}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
    "Pa": (1.0, {"kg": 1, "m": -1, "s": -2}),
    "J": (1.0, {"kg": 1, "m": 2, "s": -2}),
    "W": (1.0, {"kg": 1, "m": 2, "s": -3}),
    "V": (1.0, {"kg": 1, "m": 2, "s": -3, "A": -1}),
    "rpm": (2 * math.pi / 60.0, {"rad": 1, "s": -1}),
}
_TOKEN = re.compile(r"^([A-Za-z]+|1)(?:\^?(-?\d+))?$")


def parse_unit(unit: str):
    """Parse a unit string into ``(scale, dims)``, or return None when it has a
    symbol this parser does not know (then units compare as plain strings).

    Accepts products with ``.``, ``*`` or a space, one ``/``, and exponents
    written ``s2``, ``s^2`` or ``s-2``; for example ``"N.m"``, ``"m/s^2"``,
    ``"kg.m2"``, ``"rad/s"``.
    """
    text = unit.strip()
    if text in ("", "1", "-"):
        return 1.0, {}
    num, _, den = text.partition("/")
    scale, dims = 1.0, {}
    for part, sign in ((num, 1), (den, -1)):
        for tok in re.split(r"[.* ]+", part.strip()):
            if not tok:
                continue
            m = _TOKEN.match(tok)
            if not m or m.group(1) not in _BASE:
                return None
            s, d = _BASE[m.group(1)]
            e = sign * int(m.group(2) or 1)
            scale *= s ** e
            for k, v in d.items():
                dims[k] = dims.get(k, 0) + v * e
    return scale, {k: v for k, v in dims.items() if v}


def units_compatible(a: str, b: str) -> bool:
    """True when a value in unit ``a`` may be passed unchanged to unit ``b``.

    An empty unit is unspecified and matches anything.
    """
    if not a.strip() or not b.strip():
        return True
    pa, pb = parse_unit(a), parse_unit(b)
    if pa is None or pb is None:
        return a.strip() == b.strip()
    return pa[1] == pb[1] and math.isclose(pa[0], pb[0], rel_tol=1e-12)
