"""The quad-rotor of the dissertation's chapter 3, as a CasADi model.

States (12, in this order): position ``x, y, z`` (m, world frame, z up),
Euler angles ``phi, theta, psi`` (rad, ZYX: yaw, then pitch, then roll),
their rates ``xdot, ydot, zdot`` (m/s) and ``phidot, thetadot, psidot``
(rad/s). Input: the four commanded rotor thrusts ``F`` (N). Outputs:
``pos``, ``vel``, ``att``, ``rates``, the applied thrusts ``thrust`` (N) and
``saturation`` = command - applied (N), so a saturated rotor is always
visible in the result.

Eq. 3.10 (with the ERRATA's yaw torque ``c u4``, ``c = d / b`` in m)::

    u1 = F1 + F2 + F3 + F4        u2 = F4 - F2
    u3 = F3 - F1                  u4 = F1 + F3 - F2 - F4

so rotor 1 is on +x, rotor 3 on -x, rotor 4 on +y and rotor 2 on -y; rotors
1 and 3 turn clockwise seen from above (their reaction torque is +z).

Eq. 3.9, with the ERRATA's drag on y (K_fy) and z (K_fz zdot), and the
rotational damping coefficients named K_rx, K_ry, K_rz (the text's K_l)::

    xddot = ((c_phi s_theta c_psi + s_phi s_psi) u1 - K_fx xdot) / m
    yddot = ((c_phi s_theta s_psi - s_phi c_psi) u1 - K_fy ydot) / m
    zddot = (c_phi c_theta u1 - K_fz zdot) / m - g
    phiddot   = l (u2 - K_rx phidot) / Ixx
    thetaddot = l (u3 - K_ry thetadot) / Iyy
    psiddot   = (c u4 - K_rz psidot) / Izz

Options:

- ``rotor_dynamics=True``: each applied thrust follows its (saturated)
  command as a first-order lag of time constant ``tau_m``; four more states
  ``F_rotor``.
- ``rigid_body=True``: the attitude follows Euler's equations for the body
  rates ``omega = W(eta) eta_dot`` with the gyroscopic terms
  ``omega x I omega`` and ``omega x (Jr Omega_r e_z)`` (rotor speeds
  ``Omega_i = sqrt(F_i / b)``), instead of taking Euler-angle rates as
  body rates. The translational equations are the same.
"""
from __future__ import annotations

from collections.abc import Mapping
from functools import partial

import casadi as ca
import numpy as np

from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder
from toolbox.plants.vehicle import load_vehicle

__all__ = ["build_model", "quadrotor_block", "hover", "STATE_NAMES", "mixer"]

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi",
               "xdot", "ydot", "zdot", "phidot", "thetadot", "psidot")

# u = M F (u1..u4 from F1..F4)
MIX = np.array([[1.0, 1.0, 1.0, 1.0],
                [0.0, -1.0, 0.0, 1.0],
                [-1.0, 0.0, 1.0, 0.0],
                [1.0, -1.0, 1.0, -1.0]])


def mixer(u) -> np.ndarray:
    """Rotor thrusts F1..F4 (N) from u1 (N), u2, u3 (N) and u4 (N) of Eq. 3.10."""
    return np.linalg.solve(MIX, np.asarray(u, dtype=float))


def build_model(vehicle: str = "os4", *, rotor_dynamics: bool = False,
                rigid_body: bool = False, disturbance: bool = False,
                params: Mapping[str, float] | None = None) -> CasadiModel:
    """The quad-rotor model with the parameters of ``models/quadrotor/<vehicle>.toml``.

    ``params`` overrides default values by name (they stay tunable on the
    block and in exported FMUs). ``disturbance=True`` adds an input
    ``F_ext`` (3, N, world frame, default zero): a force such as wind.
    """
    veh = load_vehicle(vehicle)
    mb = ModelBuilder("quadrotor", f"quad-rotor of Min's dissertation, ch. 3 ({veh.name})")
    P = {}
    for name, vp in veh.params.items():
        value = (params or {}).get(name, vp.value)
        P[name] = mb.param(name, value, unit=vp.unit, doc=vp.doc, source=vp.source)
    unknown = set(params or {}) - set(veh.params)
    if unknown:
        from toolbox.errors import ToolboxError
        raise ToolboxError(f"build_model: no parameter '{sorted(unknown)[0]}'; parameters: "
                           f"{', '.join(veh.params)}")
    pos = mb.state("pos", 3, unit="m", doc="position, world frame (x east, y north, z up)",
                   names=("x", "y", "z"))
    att = mb.state("att", 3, unit="rad", doc="Euler angles roll, pitch, yaw (ZYX)",
                   names=("phi", "theta", "psi"))
    vel = mb.state("vel", 3, unit="m/s", doc="velocity, world frame",
                   names=("xdot", "ydot", "zdot"))
    rates = mb.state("rates", 3, unit="rad/s", doc="Euler-angle rates",
                     names=("phidot", "thetadot", "psidot"))
    F_cmd = mb.input("F", 4, unit="N", doc="commanded rotor thrusts F1..F4",
                     names=("F1", "F2", "F3", "F4"))
    F_ext = (mb.input("F_ext", 3, unit="N", doc="external force, world frame (wind)",
                      names=("Fx_ext", "Fy_ext", "Fz_ext"), default=np.zeros(3))
             if disturbance else ca.SX.zeros(3))
    F_sat = ca.fmin(ca.fmax(F_cmd, 0), P["F_max"])
    if rotor_dynamics:
        F_rot = mb.state("F_rotor", 4, unit="N", doc="rotor thrusts (first-order lag)",
                         names=("F1_rotor", "F2_rotor", "F3_rotor", "F4_rotor"))
        mb.derivative(F_rot, (F_sat - F_rot) / P["tau_m"])
        F = F_rot
    else:
        F = F_sat
    u1 = F[0] + F[1] + F[2] + F[3]
    u2 = F[3] - F[1]
    u3 = F[2] - F[0]
    u4 = F[0] + F[2] - F[1] - F[3]
    c = P["d"] / P["b"]
    phi, theta, psi = att[0], att[1], att[2]
    cph, sph, cth, sth, cps, sps = (ca.cos(phi), ca.sin(phi), ca.cos(theta), ca.sin(theta),
                                    ca.cos(psi), ca.sin(psi))
    m, g = P["m"], P["g"]
    acc = ca.vertcat(((cph * sth * cps + sph * sps) * u1 - P["K_fx"] * vel[0] + F_ext[0]) / m,
                     ((cph * sth * sps - sph * cps) * u1 - P["K_fy"] * vel[1] + F_ext[1]) / m,
                     (cph * cth * u1 - P["K_fz"] * vel[2] + F_ext[2]) / m - g)
    if not rigid_body:
        ang_acc = ca.vertcat(P["l"] * (u2 - P["K_rx"] * rates[0]) / P["Ixx"],
                             P["l"] * (u3 - P["K_ry"] * rates[1]) / P["Iyy"],
                             (c * u4 - P["K_rz"] * rates[2]) / P["Izz"])
    else:
        # omega = W(eta) eta_dot for ZYX Euler angles
        W = ca.vertcat(ca.horzcat(1, 0, -sth),
                       ca.horzcat(0, cph, sph * cth),
                       ca.horzcat(0, -sph, cph * cth))
        omega = W @ rates
        I = ca.diag(ca.vertcat(P["Ixx"], P["Iyy"], P["Izz"]))
        tau = ca.vertcat(P["l"] * (u2 - P["K_rx"] * omega[0]),
                         P["l"] * (u3 - P["K_ry"] * omega[1]),
                         c * u4 - P["K_rz"] * omega[2])
        speeds = ca.sqrt(F / P["b"] + 1e-12)
        omega_r = speeds[1] + speeds[3] - speeds[0] - speeds[2]
        h_r = ca.vertcat(0, 0, P["Jr"] * omega_r)
        omega_dot = ca.solve(I, tau - ca.cross(omega, I @ omega) - ca.cross(omega, h_r))
        # d/dt (W eta_dot) = W eta_ddot + (dW/dt) eta_dot
        Wdot_rates = ca.jtimes(W @ ca.SX(rates), att, rates)
        ang_acc = ca.solve(W, omega_dot - Wdot_rates)
    mb.derivative(pos, vel)
    mb.derivative(att, rates)
    mb.derivative(vel, acc)
    mb.derivative(rates, ang_acc)
    mb.output("pos", pos, unit="m", doc="position", names=("x", "y", "z"))
    mb.output("vel", vel, unit="m/s", doc="velocity", names=("xdot", "ydot", "zdot"))
    mb.output("att", att, unit="rad", doc="roll, pitch, yaw", names=("phi", "theta", "psi"))
    mb.output("rates", rates, unit="rad/s", doc="Euler-angle rates",
              names=("phidot", "thetadot", "psidot"))
    mb.output("thrust", F, unit="N", doc="applied rotor thrusts",
              names=("thrust1", "thrust2", "thrust3", "thrust4"))
    mb.output("saturation", F_cmd - F_sat, unit="N",
              doc="commanded minus applied-after-limits thrust (0 when within [0, F_max])",
              names=("sat1", "sat2", "sat3", "sat4"))
    model = mb.build()
    model.vehicle = veh
    return model


def hover(model: CasadiModel, position=(0.0, 0.0, 0.0), yaw: float = 0.0):
    """The hover trim at ``position`` (m) and ``yaw`` (rad): ``(x0, u0)``."""
    fixed = {"x": position[0], "y": position[1], "z": position[2], "psi": yaw,
             "xdot": 0.0, "ydot": 0.0, "zdot": 0.0,
             "phidot": 0.0, "thetadot": 0.0, "psidot": 0.0}
    p = dict(zip(model.param_names, model.p_values()))
    guess = {"F": np.full(4, p["m"] * p["g"] / 4)}
    u_fixed = {"F_ext": np.zeros(3)} if "F_ext" in [g.name for g in model.inputs] else None
    return model.trim(x_fixed=fixed, u_fixed=u_fixed, u_guess=guess)


def quadrotor_block(name: str = "plant", vehicle: str = "os4", *, substeps: int = 10,
                    x0=None, rotor_dynamics: bool = False, rigid_body: bool = False,
                    disturbance: bool = False,
                    params: Mapping[str, float] | None = None) -> CasadiBlock:
    """The quad-rotor as a :class:`CasadiBlock`."""
    model = build_model(vehicle, rotor_dynamics=rotor_dynamics, rigid_body=rigid_body,
                        disturbance=disturbance, params=params)
    return CasadiBlock(model, name, substeps=substeps, x0=x0)


# ------------------------------------------------------------ the registry entry
def _wind(t):
    return np.array([0.5, 0.3, 0.0])


def _gust(t):
    a = ca.if_else(ca.logic_and(t >= 4.0, t <= 6.0), 0.5 * (1 - ca.cos(ca.pi * (t - 4.0))), 0.0)
    return ca.vertcat(a, 0.0, 0.0)


def _thrust_limit(factor: float, p) -> dict:
    """The rotors' thrust limit at ``factor`` times hover (a module function,
    so that a variant pickles: a comparison sends it to its workers)."""
    return {"F_max": factor * p["m"] * p["g"] / 4}


def _variants() -> dict:
    """The robustness variants of the comparison: plant changes,
    disturbances, noise."""
    from toolbox.plants.models import Variant

    return {v.name: v for v in (
        Variant("nominal", "the design plant"),
        Variant("mass+30%", "mass 1.3 times the design value", scale=(("m", 1.3),)),
        Variant("mass-20%", "mass 0.8 times the design value", scale=(("m", 0.8),)),
        Variant("inertia+30%", "Ixx, Iyy, Izz 1.3 times",
                scale=(("Ixx", 1.3), ("Iyy", 1.3), ("Izz", 1.3))),
        Variant("inertia-30%", "Ixx, Iyy, Izz 0.7 times",
                scale=(("Ixx", 0.7), ("Iyy", 0.7), ("Izz", 0.7))),
        Variant("wind", "constant 0.5 N force along +x and 0.3 N along +y (world frame)",
                force=_wind),
        Variant("gust", "1-cos gust of 1.0 N peak along +x from t = 4 s to t = 6 s",
                force=_gust),
        Variant("noise", "Gaussian sensor noise: 0.02 m, 0.05 m/s, 0.005 rad, 0.02 rad/s "
                "(seeded)", noise=(("pos", 0.02), ("vel", 0.05), ("att", 0.005),
                                   ("rates", 0.02))),
        Variant("thrust-limit", "rotor thrust limited to 1.5 times hover",
                derived=partial(_thrust_limit, 1.5)),
    )}


def run_figures(res, p, step: float, prefix: str = "plant") -> dict:
    """Figures of a flight beyond the step metrics: the control effort
    ``int sum_i (F_i - F_hover)^2 dt`` (N^2 s), the peak tilt (largest
    |roll| or |pitch|, rad) and the time any rotor spent at its limit (s)."""
    t, att = res.time, res[f"{prefix}.att"]
    hover_f = p["m"] * p["g"] / 4
    F = res[f"{prefix}.thrust"]
    sat = np.any(np.abs(res[f"{prefix}.saturation"]) > 1e-9, axis=1)
    return {"control_effort_N2s": float(np.trapezoid(((F - hover_f) ** 2).sum(axis=1), t)),
            "peak_tilt_rad": float(np.abs(att[:, :2]).max()),
            "time_in_saturation_s": float(sat.sum() * step)}


def _build(parameters=None, parameter_set: str = "", **options) -> CasadiModel:
    return build_model(parameter_set or "os4", params=parameters, **options)


def model_kind():
    """The quad-rotor's entry of :data:`toolbox.plants.models.MODELS`."""
    from toolbox.plants.models import ModelKind

    return ModelKind(
        "quadrotor", "the quad-rotor of chapter 3 (thrusts F1..F4 in; pos, vel, att, rates out)",
        _build, "quadrotor", "os4", lambda name: load_vehicle(name).values(),
        inputs=("F",), measured=("pos", "vel", "att", "rates"),
        references={"x": ("ref", 0), "y": ("ref", 1), "z": ("ref", 2),
                    "psi": ("yaw_ref", None)},
        trim=hover, mixer=MIX, disturbance="F_ext", variants=_variants(),
        controllers="toolbox.control:CONTROLLERS", figures=run_figures)
