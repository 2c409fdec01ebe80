"""A cascaded PID controller for the quad-rotor, designed on the CasADi
linearisation, discrete at its sample period.

Cascade (the same levels as the fuzzy controller):

- position, P: ``vel_ref = Kp_p (ref - pos)``, limited to ``v_max``;
- velocity, PI: a desired acceleration; z gives the thrust
  ``u1 = m (g + a_z) / (cos phi cos theta)``, x and y the desired pitch and
  roll through the yaw (small-angle inversion of Eq. 3.9), limited to
  ``tilt_max``;
- attitude, PID with the derivative on the measurement, filtered
  (``Kd s / (1 + Tf s)``), gives u2, u3, u4; then the mixer of Eq. 3.10.

Integrators use back-calculation anti-windup: the integrator is driven
back by ``(limited - unlimited) / Tt`` whenever an output limit bites.
Everything is discretised with backward Euler at ``sample_period``.

Design (:func:`design_pid`), on the decoupled axes of the hover
linearisation ``model.linearize(*hover(model))`` (python-control
``StateSpace``): each attitude axis is ``b / s^2`` with ``b`` read from the
B matrix (``d phiddot / d u2 = l / Ixx``); a PID with the triple pole
``-omega_att`` gives ``Kd = 3 w / b``, ``Kp = 3 w^2 / b``, ``Ki = w^3 / b``.
The velocity loops see ``d vdot / d a = 1`` (the attitude loop taken as
unity, a bandwidth ``omega_att / omega_v`` faster): a PI with the double
pole ``-omega_v`` gives ``Kp = 2 w``, ``Ki = w^2``. The position loop is a
P at ``omega_p``. :func:`pid_margins` reports the loop margins with
python-control.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from toolbox.config import setting, units_of
from toolbox.control.common import controller_io, finish_controller, load_section, wrap_angle
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder

__all__ = ["PidTargets", "PID_UNITS", "design_pid", "pid_margins", "pid_model", "PidController",
           "load_pid_targets"]


@dataclass(frozen=True)
class PidTargets:
    """Design choices, each with its unit."""

    omega_att: float = setting(10.0, "rad/s", "roll and pitch loops (triple pole)", gt=0)
    omega_yaw: float = setting(4.0, "rad/s", "yaw loop (triple pole)", gt=0)
    omega_v: float = setting(2.0, "rad/s", "velocity loops (double pole)", gt=0)
    omega_p: float = setting(0.5, "rad/s", "position loops", gt=0)
    v_max: float = setting(3.0, "m/s", "velocity reference limit", gt=0)
    a_max_z: float = setting(4.9, "m/s2", "vertical acceleration limit", gt=0)
    tilt_max: float = setting(0.3, "rad", "tilt limit", gt=0, lt=1.5707963267948966)
    torque_share: float = setting(0.35, "1", "fraction of the per-rotor headroom at hover for "
                                  "torques", gt=0, max=1)
    derivative_filter: float = setting(10.0, "1", "N of the derivative filter Tf = Td / N", gt=0)
    sample_period: float = setting(0.01, "s", "controller period", gt=0, max=1)


PID_UNITS = units_of(PidTargets)


def load_pid_targets(name: str | Path = "pid") -> PidTargets:
    """Targets from ``models/control/<name>.toml`` (section ``[pid]``)."""
    return load_section(name, "pid", PidTargets)


def _plant_gains(vehicle: str) -> dict:
    """Input gains of the decoupled axes, read off the hover linearisation."""
    from toolbox.plants import build_model, hover
    from toolbox.plants.quadrotor import MIX

    model = build_model(vehicle)
    ss = model.linearize(*hover(model))
    Bu = np.asarray(ss.B) @ np.linalg.inv(MIX)     # columns: u1, u2, u3, u4
    p = dict(zip(model.param_names, model.p_values()))
    return {"b_roll": Bu[9, 1], "b_pitch": Bu[10, 2], "b_yaw": Bu[11, 3],
            "b_z": Bu[8, 0], "g": p["g"], "m": p["m"], "F_max": p["F_max"]}


def design_pid(vehicle: str = "os4", targets: PidTargets = PidTargets()) -> dict:
    """PID gains by pole placement on the hover linearisation (module docs)."""
    b = _plant_gains(vehicle)
    t = targets
    gains = {}
    for axis, w, key in (("roll", t.omega_att, "b_roll"), ("pitch", t.omega_att, "b_pitch"),
                         ("yaw", t.omega_yaw, "b_yaw")):
        bb = b[key]
        gains[axis] = {"Kp": 3 * w * w / bb, "Ki": w ** 3 / bb, "Kd": 3 * w / bb}
    for axis in ("vx", "vy", "vz"):
        gains[axis] = {"Kp": 2 * t.omega_v, "Ki": t.omega_v ** 2, "Kd": 0.0}
    for axis in ("px", "py", "pz"):
        gains[axis] = {"Kp": t.omega_p, "Ki": 0.0, "Kd": 0.0}
    hover = b["m"] * b["g"] / 4
    headroom = min(hover, b["F_max"] - hover)
    gains["limits"] = {"v_max": t.v_max, "a_max_z": t.a_max_z,
                       "a_max_xy": b["g"] * math.tan(t.tilt_max),
                       "u2_max": 2 * t.torque_share * headroom,
                       "u4_max": 4 * t.torque_share * headroom}
    return gains


def pid_margins(vehicle: str = "os4", targets: PidTargets = PidTargets()) -> dict:
    """Gain and phase margins of the attitude and velocity loops (python-control),
    the loop broken at the plant input, continuous-time."""
    import control

    g = design_pid(vehicle, targets)
    b = _plant_gains(vehicle)
    s = control.tf("s")
    out = {}
    for axis, key in (("roll", "b_roll"), ("yaw", "b_yaw")):
        k = g[axis]
        Tf = k["Kd"] / k["Kp"] / targets.derivative_filter
        C = k["Kp"] + k["Ki"] / s + k["Kd"] * s / (1 + Tf * s)
        L = C * b[key] / s ** 2
        gm, pm, _, wc = control.margin(L)[:4]
        out[axis] = {"gain_margin": float(gm), "phase_margin_deg": float(pm),
                     "crossover_rad_s": float(wc)}
    k = g["vx"]
    att = (3 * targets.omega_att ** 2 * s + targets.omega_att ** 3) / \
        (s + targets.omega_att) ** 3           # closed attitude loop (PID zeros ignored)
    L = (k["Kp"] + k["Ki"] / s) * att / s
    gm, pm, _, wc = control.margin(L)[:4]
    out["velocity_xy"] = {"gain_margin": float(gm), "phase_margin_deg": float(pm),
                          "crossover_rad_s": float(wc)}
    return out


def pid_model(vehicle: str = "os4", targets: PidTargets = PidTargets()) -> CasadiModel:
    """The discrete cascaded PID as a CasADi model (states: integrators,
    derivative filters, previous attitude, a started flag)."""
    g = design_pid(vehicle, targets)
    lim = g["limits"]
    T = targets.sample_period
    mb = ModelBuilder("pid_controller", "cascaded PID (position, velocity, attitude)",
                      sample_period=T)
    z = mb.state("z", 13, doc="integrators (vx, vy, vz, roll, pitch, yaw), derivative "
                 "filters (3), previous attitude (3), started flag", start=0.0)
    io = controller_io(mb, vehicle)
    I_v, I_a, D_f, att_prev, started = z[0:3], z[3:6], z[6:9], z[9:12], z[12]

    def sat(x, m):
        return ca.fmin(ca.fmax(x, -m), m)

    # position P
    e_p = io.ref - io.pos
    v_raw = ca.vertcat(*[g[a]["Kp"] * e_p[k] for k, a in enumerate(("px", "py", "pz"))])
    v_ref = sat(v_raw, lim["v_max"])
    # velocity PI with back-calculation
    e_v = v_ref - io.vel
    a_raw, a_sat, I_v_next = [], [], []
    for k, axis in enumerate(("vx", "vy", "vz")):
        kk = g[axis]
        raw = kk["Kp"] * e_v[k] + I_v[k]
        limit = lim["a_max_z"] if axis == "vz" else lim["a_max_xy"]
        out = sat(raw, limit)
        Tt = math.sqrt(kk["Kp"] / kk["Ki"]) if kk["Ki"] > 0 else 1.0
        I_v_next.append(I_v[k] + T * (kk["Ki"] * e_v[k] + (out - raw) / Tt))
        a_raw.append(raw)
        a_sat.append(out)
    psi = io.att[2]
    theta_ref = (a_sat[0] * ca.cos(psi) + a_sat[1] * ca.sin(psi)) / io.grav
    phi_ref = (a_sat[0] * ca.sin(psi) - a_sat[1] * ca.cos(psi)) / io.grav
    u1 = io.mass * (io.grav + a_sat[2]) / (ca.cos(io.att[0]) * ca.cos(io.att[1]))
    att_ref = ca.vertcat(phi_ref, theta_ref, io.yaw_ref)
    e_a = att_ref - io.att
    e_a = ca.vertcat(e_a[0], e_a[1], wrap_angle(e_a[2]))
    # attitude PID, derivative on the measurement, filtered (backward Euler)
    u_att, I_a_next, D_next = [], [], []
    for k, (axis, mkey) in enumerate((("roll", "u2_max"), ("pitch", "u2_max"),
                                      ("yaw", "u4_max"))):
        kk = g[axis]
        Tf = kk["Kd"] / kk["Kp"] / targets.derivative_filter
        dy = wrap_angle(io.att[k] - att_prev[k]) if k == 2 else io.att[k] - att_prev[k]
        d = (Tf * D_f[k] - kk["Kd"] * started * dy) / (Tf + T)
        raw = kk["Kp"] * e_a[k] + I_a[k] + d
        out = sat(raw, lim[mkey])
        Tt = math.sqrt(kk["Kd"] / kk["Ki"])
        I_a_next.append(I_a[k] + T * (kk["Ki"] * e_a[k] + (out - raw) / Tt))
        D_next.append(d)
        u_att.append(out)
    u = ca.vertcat(u1, *u_att)
    mb.update(z, ca.vertcat(*I_v_next, *I_a_next, *D_next, io.att, 1.0))
    finish_controller(mb, u, v_ref, att_ref)
    return mb.build()


class PidController(CasadiBlock):
    """The cascaded PID as a block, with the ports of every controller."""

    def __init__(self, name: str = "ctrl", targets: PidTargets | str = "pid",
                 vehicle: str = "os4", *, jit: bool = False):
        self.targets = load_pid_targets(targets) if isinstance(targets, str) else targets
        self.gains = design_pid(vehicle, self.targets)
        super().__init__(pid_model(vehicle, self.targets), name, jit=jit)
