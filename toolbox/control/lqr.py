"""LQR with integral action on position, designed with python-control on the
CasADi linearisation at hover, discrete at its sample period.

Design (:func:`design_lqr`): the hover linearisation ``(A, B)`` (12 states,
the 4 rotor thrusts) is augmented with the integral of the position error,
``d/dt xi = ref - pos``; the augmented system is discretised (zero-order
hold, ``sample_period``) and ``control.dlqr`` gives ``K``. The weights
follow Bryson's rule, ``Q_ii = 1 / x_i,max^2`` and ``R_jj = 1 / u_j,max^2``,
scaled by the sample period so that the cost approximates the continuous
one; the maxima live in ``models/control/lqr.toml``.

Control law, at each sample::

    F = F_hover - K [x - x_ref; xi]

with the position and velocity errors rotated into the yaw frame (the
design is made at yaw 0), the position error limited to
``position_error_limit`` (so a large step does not ask for a large tilt;
a reference governor), and the integral clamped to ``integral_limit``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox.config import setting, units_of
from toolbox.control.common import controller_io, finish_controller, load_section, wrap_angle
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder
from toolbox.plants.quadrotor import MIX

__all__ = ["LqrWeights", "LQR_UNITS", "load_lqr_weights", "augmented_hover_model", "design_lqr",
           "lqr_model", "LqrController"]


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's-rule maxima, each with its unit, and the law's limits."""

    pos_max: float = setting(1.0, "m", "largest acceptable position error", gt=0)
    att_max: float = setting(0.3, "rad", "roll and pitch", gt=0)
    yaw_max: float = setting(0.3, "rad", "yaw", gt=0)
    vel_max: float = setting(1.0, "m/s", "velocity", gt=0)
    rates_max: float = setting(3.0, "rad/s", "angular rates", gt=0)
    integral_max: float = setting(2.0, "m s", "integral of the position error", gt=0)
    thrust_max: float = setting(1.0, "N", "per-rotor deviation from hover", gt=0)
    position_error_limit: float = setting(1.5, "m", "the error the law sees is limited to this",
                                          gt=0)
    integral_limit: float = setting(2.0, "m s", "anti-windup clamp of the integral", gt=0)
    sample_period: float = setting(0.01, "s", "controller period", gt=0, max=1)


LQR_UNITS = units_of(LqrWeights)


def load_lqr_weights(name: str | Path = "lqr") -> LqrWeights:
    """Weights from ``models/control/<name>.toml`` (section ``[lqr]``)."""
    return load_section(name, "lqr", LqrWeights)


def augmented_hover_model(vehicle: str = "os4"):
    """``(A, B, u_hover)`` of the hover linearisation augmented with the
    position-error integral (15 states: the 12 of the plant, then xi)."""
    from toolbox.plants import build_model, hover

    model = build_model(vehicle)
    x0, u0 = hover(model)
    ss = model.linearize(x0, u0)
    A = np.zeros((15, 15))
    B = np.zeros((15, 4))
    A[:12, :12] = ss.A
    B[:12] = ss.B
    A[12:15, 0:3] = -np.eye(3)        # d xi / dt = ref - pos
    return A, B, u0


def bryson(w: LqrWeights):
    q = np.array([w.pos_max] * 3 + [w.att_max, w.att_max, w.yaw_max] + [w.vel_max] * 3
                 + [w.rates_max] * 3 + [w.integral_max] * 3)
    return np.diag(1.0 / q ** 2), np.diag(np.full(4, 1.0 / w.thrust_max ** 2))


def design_lqr(vehicle: str = "os4", weights: LqrWeights = LqrWeights()):
    """``(K, Ad, Bd, Q, R, u_hover)``: the discrete LQR gain by ``control.dlqr``."""
    import control

    A, B, u0 = augmented_hover_model(vehicle)
    T = weights.sample_period
    sysd = control.c2d(control.ss(A, B, np.eye(15), np.zeros((15, 4))), T, method="zoh")
    Q, R = bryson(weights)
    K, _, _ = control.dlqr(sysd.A, sysd.B, Q * T, R * T)
    return np.asarray(K), np.asarray(sysd.A), np.asarray(sysd.B), Q * T, R * T, u0


def lqr_model(vehicle: str = "os4", weights: LqrWeights = LqrWeights()) -> CasadiModel:
    """The discrete LQR law as a CasADi model (state: the integral xi)."""
    K, _, _, _, _, u0 = design_lqr(vehicle, weights)
    T = weights.sample_period
    mb = ModelBuilder("lqr_controller", "LQR with integral action (Bryson weights)",
                      sample_period=T)
    xi = mb.state("xi", 3, unit="m.s", doc="integral of the position error (yaw frame)",
                  start=0.0)
    io = controller_io(mb, vehicle)
    psi = io.att[2]
    c, s = ca.cos(psi), ca.sin(psi)

    def to_yaw_frame(v):
        return ca.vertcat(c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])

    lim = weights.position_error_limit
    e_pos = ca.fmin(ca.fmax(to_yaw_frame(io.pos - io.ref), -lim), lim)
    e_vel = to_yaw_frame(io.vel)
    e_att = ca.vertcat(io.att[0], io.att[1], wrap_angle(io.att[2] - io.yaw_ref))
    dx = ca.vertcat(e_pos, e_att, e_vel, io.rates, xi)
    F = ca.DM(u0) - ca.DM(K) @ dx
    xi_next = ca.fmin(ca.fmax(xi - T * e_pos, -weights.integral_limit), weights.integral_limit)
    mb.update(xi, xi_next)
    u = ca.DM(MIX) @ F
    att_ref = ca.vertcat(0, 0, io.yaw_ref)
    # the LQR regulates to rest at the reference: its velocity reference is zero
    finish_controller(mb, u, ca.SX.zeros(3), att_ref)
    return mb.build()


class LqrController(CasadiBlock):
    """The LQR as a block, with the ports of every controller."""

    def __init__(self, name: str = "ctrl", weights: LqrWeights | str = "lqr",
                 vehicle: str = "os4", *, jit: bool = False):
        self.weights = load_lqr_weights(weights) if isinstance(weights, str) else weights
        self.K = design_lqr(vehicle, self.weights)[0]
        super().__init__(lqr_model(vehicle, self.weights), name, jit=jit)
