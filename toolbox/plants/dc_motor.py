"""A DC motor: the toolbox's second plant, and the example of "your own
plant" (docs/guide/own-plant.md).

Armature and shaft::

    L di/dt = V - R i - K w          (A, V, rad/s)
    J dw/dt = K i - b w

with the classic tutorial values R = 1 Ohm, L = 0.5 H, K = 0.01 N m/A (and
V s/rad), J = 0.01 kg m^2, b = 0.1 N m s (University of Michigan, Control
Tutorials for MATLAB and Simulink, "DC Motor Speed: System Modeling").
The speed transfer function is G(s) = K / ((J s + b)(L s + R) + K^2), with
the static gain G(0) = K / (b R + K^2) = 0.0999 rad/s per volt.
"""
from __future__ import annotations

import numpy as np

from toolbox.core.casadi_model import CasadiModel, ModelBuilder

__all__ = ["dc_motor", "DC_MOTOR", "MOTOR_PARAMS"]

#: the parameters and their units (positive, all of them)
MOTOR_PARAMS = {"R": ("Ohm", True), "L": ("H", True), "K": ("N.m/A", True),
                "J": ("kg.m2", True), "b": ("N.m.s", True)}

#: the tutorial's values, SI units (``models/dc_motor/tutorial.toml`` holds
#: them with their source; a test checks the two agree)
DC_MOTOR = {"R": 1.0, "L": 0.5, "K": 0.01, "J": 0.01, "b": 0.1}


def parameters(name: str = "tutorial") -> dict:
    """The values of the parameter file ``models/dc_motor/<name>.toml`` (or a path)."""
    from toolbox.plants.vehicle import load_vehicle

    return load_vehicle(name, MOTOR_PARAMS, folder="dc_motor").params


def dc_motor(parameter_set: str = "tutorial", **values: float) -> CasadiModel:
    """The motor as a CasADi model: states ``i`` (A), ``w`` (rad/s); input
    ``V`` (V); outputs ``w``, ``i``; parameters ``R``, ``L``, ``K``, ``J``,
    ``b`` from the parameter file ``parameter_set`` (``models/dc_motor/``),
    overridden by ``values``."""
    unknown = set(values) - set(MOTOR_PARAMS)
    if unknown:
        from toolbox.errors import ConfigurationError

        raise ConfigurationError(f"dc_motor: unknown parameter(s) {sorted(unknown)}; the "
                                 f"parameters are {', '.join(MOTOR_PARAMS)}")
    file = parameters(parameter_set)
    mb = ModelBuilder("dc_motor", "DC motor: armature circuit and shaft (speed control)")
    i = mb.state("i", unit="A", doc="armature current")
    w = mb.state("w", unit="rad/s", doc="shaft speed")
    V = mb.input("V", unit="V", doc="armature voltage", default=0.0)
    P = {k: mb.param(k, values.get(k, q.value), unit=MOTOR_PARAMS[k][0], doc=q.doc,
                     source=q.source) for k, q in file.items()}
    R, L, K, J, b = (P[k] for k in ("R", "L", "K", "J", "b"))
    mb.derivative(i, (V - R * i - K * w) / L)
    mb.derivative(w, (K * i - b * w) / J)
    mb.output("w", w, unit="rad/s", doc="shaft speed")
    mb.output("i", i, unit="A", doc="armature current")
    return mb.build()


def _build(parameters=None, parameter_set: str = "", **options) -> CasadiModel:
    if options:
        raise TypeError(f"dc_motor takes no options {sorted(options)}")
    return dc_motor(parameter_set or "tutorial", **dict(parameters or {}))


def model_kind():
    """The motor's entry of :data:`toolbox.plants.models.MODELS`."""
    from toolbox.plants.models import ModelKind, Variant

    return ModelKind(
        "dc_motor", "DC motor, voltage in, speed out (the speed-control tutorial)", _build,
        "dc_motor", "tutorial", lambda name: {k: q.value for k, q in parameters(name).items()},
        inputs=("V",), measured=("w", "i"), references={"w": ("ref", None)},
        trim=lambda model: (model.x_start(), np.zeros(model.nu)),
        variants={v.name: v for v in (
            Variant("heavy rotor", "rotor inertia J doubled", scale=(("J", 2.0),)),
            Variant("weak magnet", "motor constant K 0.8 times", scale=(("K", 0.8),)))})
