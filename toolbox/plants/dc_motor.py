"""A DC motor: the toolbox's second plant, and the example of "your own
plant" (README).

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

from toolbox.core.casadi_model import CasadiModel, ModelBuilder

__all__ = ["dc_motor", "DC_MOTOR"]

#: the tutorial's values, SI units
DC_MOTOR = {"R": 1.0, "L": 0.5, "K": 0.01, "J": 0.01, "b": 0.1}


def dc_motor(**values: float) -> CasadiModel:
    """The motor as a CasADi model: states ``i`` (A), ``w`` (rad/s); input
    ``V`` (V); outputs ``w``, ``i``; parameters ``R``, ``L``, ``K``, ``J``,
    ``b`` (defaults :data:`DC_MOTOR`, overridden by ``values``)."""
    unknown = set(values) - set(DC_MOTOR)
    if unknown:
        from toolbox.errors import ConfigurationError

        raise ConfigurationError(f"dc_motor: unknown parameter(s) {sorted(unknown)}; the "
                                 f"parameters are {', '.join(DC_MOTOR)}")
    p = {**DC_MOTOR, **values}
    mb = ModelBuilder("dc_motor", "DC motor: armature circuit and shaft (speed control)")
    i = mb.state("i", unit="A", doc="armature current")
    w = mb.state("w", unit="rad/s", doc="shaft speed")
    V = mb.input("V", unit="V", doc="armature voltage", default=0.0)
    src = "Control Tutorials for MATLAB and Simulink, DC Motor Speed: System Modeling"
    R = mb.param("R", p["R"], unit="Ohm", doc="armature resistance", source=src)
    L = mb.param("L", p["L"], unit="H", doc="armature inductance", source=src)
    K = mb.param("K", p["K"], unit="N.m/A", doc="motor constant (torque and back-emf)",
                 source=src)
    J = mb.param("J", p["J"], unit="kg.m2", doc="rotor inertia", source=src)
    b = mb.param("b", p["b"], unit="N.m.s", doc="viscous friction", source=src)
    mb.derivative(i, (V - R * i - K * w) / L)
    mb.derivative(w, (K * i - b * w) / J)
    mb.output("w", w, unit="rad/s", doc="shaft speed")
    mb.output("i", i, unit="A", doc="armature current")
    return mb.build()
