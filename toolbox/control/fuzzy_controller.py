"""The nine-module fuzzy controller of chapter 4, as a block.

Three position modules give desired velocities; the z velocity module gives
the thrust command around hover; the x and y velocity modules give desired
accelerations, turned into desired pitch and roll through the yaw; three
attitude modules give u2, u3 and u4; the mixer of Eq. 3.10 turns u1..u4
into the rotor thrusts F1..F4. Every module is the dissertation's module
(:func:`toolbox.control.fuzzy.seed_module`) between an input scaling and an
output gain::

    output = G * fuzzy(S_e * e, S_de * de)

with ``de`` the error rate of Eq. 4.1 divided by the sample time (ERRATA),
so that the scaling factors do not depend on the sample rate, then passed
through a first-order low-pass of time constant ``rate_filter`` (backward
Euler): the cascade differences references that are themselves outputs of
the level above, and unfiltered differences of noisy measurements made the
loop unstable under realistic sensor noise. At the first sample the rate
is zero.

Position modules work in units of the current step ("synchronised"): each
axis' error is divided by that axis' span (the distance to the reference
when the reference last changed, at least ``span_min``) and the output is
multiplied by it. In the linear region this is the same proportional gain
for every axis, so the small-signal behaviour is unchanged; for large steps
the three axes follow the same normalised trajectory, so they arrive
together and the path is the straight line between the two positions (the
behaviour of Figs. 4.5 to 4.10).

The gains come from :func:`design_gains`, a documented procedure (below),
and are stored in ``models/fuzzy/<name>.toml``.

Design procedure (:func:`design_gains`)
---------------------------------------
1. Linear targets on the plant linearised at hover (decoupled axes):
   attitude loops critically damped at ``omega_att``; velocity loops with
   proportional gain ``k_v`` and, for x and y, a derivative gain that makes
   the velocity-attitude cascade critically damped (attitude loop taken as a
   lag of ``2 / omega_att``); position loops with gain ``k_p`` and a
   derivative gain for damping ``zeta_pos`` of the position-velocity
   cascade.
2. Output gains from the physical range: the module's largest output, 8/9,
   maps to the acceleration limit (``a_max_z``, ``tilt_max``) or to the
   torque share of the thrust headroom left at hover.
3. Input scalings matching the small-signal slope ``sigma`` of the module
   (d u / d e_n at 0, measured on the module itself):
   ``S_e = k_p / (G sigma)``, ``S_de = k_d / (G sigma)``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca

from toolbox import config
from toolbox.config import setting
from toolbox.control.common import controller_io, finish_controller, wrap_angle
from toolbox.control.fuzzy import seed_module
from toolbox.core.casadi_model import CasadiBlock, CasadiModel, ModelBuilder
from toolbox.errors import ToolboxError
from toolbox.plants.vehicle import load_vehicle, models_dir

__all__ = ["DesignTargets", "design_gains", "load_gains", "write_gains", "module_slope",
           "apply_design", "controller_model", "FuzzyController", "FuzzyIController",
           "MODULES", "GROUPS"]

#: module name -> (error, unit of e, unit of the output)
MODULES = {
    "pos_x": ("x position", "m", "m/s"), "pos_y": ("y position", "m", "m/s"),
    "pos_z": ("z position", "m", "m/s"),
    "vel_x": ("x velocity", "m/s", "m/s2"), "vel_y": ("y velocity", "m/s", "m/s2"),
    "vel_z": ("z velocity", "m/s", "m/s2"),
    "att_roll": ("roll", "rad", "N"), "att_pitch": ("pitch", "rad", "N"),
    "att_yaw": ("yaw", "rad", "N"),
}


#: groups of modules that share their gains (the tuning parameters are per group)
GROUPS = {"pos": ("pos_x", "pos_y", "pos_z"), "vel_xy": ("vel_x", "vel_y"),
          "vel_z": ("vel_z",), "att_rp": ("att_roll", "att_pitch"), "att_yaw": ("att_yaw",)}


@dataclass(frozen=True)
class DesignTargets:
    """The choices of the design procedure, each with its unit."""

    omega_att: float = setting(10.0, "rad/s", "roll and pitch loops, critically damped", gt=0)
    omega_yaw: float = setting(4.0, "rad/s", "yaw loop, critically damped", gt=0)
    k_v: float = setting(2.0, "1/s", "velocity loops", gt=0)
    k_p: float = setting(0.5, "1/s", "position loops (small-signal)", gt=0)
    zeta_pos: float = setting(1.2, "1", "damping of the position-velocity cascade", gt=0)
    a_max_z: float = setting(4.9, "m/s2", "largest vertical acceleration command", gt=0)
    tilt_max: float = setting(0.3, "rad", "largest tilt the x, y velocity modules ask for",
                              gt=0, lt=1.5707963267948966)
    torque_share: float = setting(0.35, "1", "fraction of the per-rotor headroom at hover for "
                                  "torques", gt=0, max=1)
    span_min: float = setting(0.5, "m", "smallest span of the synchronised position modules",
                              gt=0)
    rate_filter: float = setting(0.03, "s", "time constant of the low-pass on every error rate",
                                 min=0)
    sample_period: float = setting(0.01, "s", "the controller's period", gt=0, max=1)
    ti_vel: float = setting(1.0, "s", "integral time of the velocity loops (fuzzy_i only)", gt=0)


def module_slope(axis: int = 0) -> float:
    """Small-signal slope of the seed module at 0 along one input:
    ``d u / d e_n`` (``axis=0``) or ``d u / d de_n`` (``axis=1``), by central
    differences (the module is odd, so both one-sided slopes are equal; its
    gradient is not defined at 0, where it depends on the direction)."""
    m = seed_module()
    h = 1e-7
    if axis == 0:
        return (m(h, 0.0) - m(-h, 0.0)) / (2 * h)
    return (m(0.0, h) - m(0.0, -h)) / (2 * h)


def design_gains(vehicle: str = "os4", targets: DesignTargets = DesignTargets()) -> dict:
    """Scaling factors and output gains of the nine modules (the procedure in
    the module docstring). Returns ``{module: {"S_e", "S_de", "G"}}``."""
    p = load_vehicle(vehicle).values()
    sigma = module_slope()
    umax = 8.0 / 9.0                       # the seed module's largest output
    t = targets
    g, m, l = p["g"], p["m"], p["l"]
    c = p["d"] / p["b"]
    hover = m * g / 4
    headroom = min(hover, p["F_max"] - hover)
    gains = {}

    def module(k_p, k_d, G):
        return {"S_e": k_p / (G * sigma), "S_de": k_d / (G * sigma), "G": G}

    # attitude: phi'' = (l / Ixx) u2 - (l K_rx / Ixx) phi'; PD for omega, zeta = 1
    tau2 = 2 * t.torque_share * headroom          # u2 = F4 - F2
    for name, I, K in (("att_roll", p["Ixx"], p["K_rx"]), ("att_pitch", p["Iyy"], p["K_ry"])):
        kp = t.omega_att ** 2 * I / l
        kd = max(0.0, 2 * t.omega_att * I / l - K)
        gains[name] = module(kp, kd, tau2 / umax)
    tau4 = 4 * t.torque_share * headroom          # u4 = F1 + F3 - F2 - F4, torque c u4
    kp = t.omega_yaw ** 2 * p["Izz"] / c
    kd = max(0.0, 2 * t.omega_yaw * p["Izz"] / c - p["K_rz"] / c)
    gains["att_yaw"] = module(kp, kd, tau4 / umax)
    # velocity: z directly through thrust; x, y through the attitude loop (lag 2/omega)
    lag = 2.0 / t.omega_att
    kdv = max(0.0, 2.0 * math.sqrt(t.k_v * lag) - 1.0)
    a_xy = g * math.tan(t.tilt_max)
    gains["vel_x"] = module(t.k_v, kdv, a_xy / umax)
    gains["vel_y"] = module(t.k_v, kdv, a_xy / umax)
    gains["vel_z"] = module(t.k_v, 0.0, t.a_max_z / umax)
    # position (in units of the span): v = span G fz(e / span, S_de de / span)
    kdp = max(0.0, 2.0 * t.zeta_pos * math.sqrt(t.k_p / t.k_v) - 1.0)
    for name in ("pos_x", "pos_y", "pos_z"):
        G = t.k_p / sigma                     # 1/s: the slope is G sigma = k_p
        gains[name] = {"S_e": 1.0, "S_de": kdp, "G": G}
    return gains


def write_gains(path: str | Path, vehicle: str = "os4",
                targets: DesignTargets = DesignTargets(), gains: Mapping | None = None,
                header: list[str] | None = None) -> Path:
    """Write gains, with the targets that produced them, as TOML: the
    designed ones (``gains=None``) or given ones (a tuned set, described by
    the comment lines ``header``)."""
    from toolbox.files import atomic_write

    if gains is None:
        gains = design_gains(vehicle, targets)
        header = ["# Gains of the nine-module fuzzy controller (chapter 4).",
                  "# Generated by toolbox.control.fuzzy_controller.design_gains from the",
                  "# [design] targets below; regenerate with",
                  "#   python -c 'from toolbox.control.fuzzy_controller import write_gains; "
                  "write_gains(\"models/fuzzy/seed.toml\")'"]
    lines = list(header or ["# Gains of the nine-module fuzzy controller (chapter 4)."])
    lines += ["# Module: output = G * fuzzy(S_e * e, S_de * de), de in units of e per second.",
              "# Position modules: e and de in units of the span (see the module docs).",
              "", "[design]", f'vehicle = "{vehicle}"']
    units = config.units_of(DesignTargets)
    for k, v in asdict(targets).items():
        lines.append(f"{k} = {v!r}  # {units[k]}")
    for name, gm in gains.items():
        what, eu, ou = MODULES[name]
        if name.startswith("pos"):
            eu, ou = "span", "span/s"
        lines += ["", f"[modules.{name}]  # {what}: e in {eu}, output in {ou}",
                  f"S_e = {float(gm['S_e'])!r}  # 1/({eu})",
                  f"S_de = {float(gm['S_de'])!r}  # s/({eu})",
                  f"G = {float(gm['G'])!r}  # {ou}"]
    return atomic_write(path, "\n".join(lines) + "\n")


def apply_design(gains: Mapping, targets: DesignTargets, design: Mapping) -> tuple:
    """``(gains, targets)`` with the values of ``design`` put in: a key
    ``group.q`` (``q`` one of ``S_e``, ``S_de``, ``G``; groups in
    :data:`GROUPS`) sets that value in every module of the group, any other
    key a design target (``ti_vel``...)."""
    from dataclasses import replace

    gains = {k: dict(v) for k, v in gains.items()}
    fields = set(DesignTargets.__dataclass_fields__)
    plain = {}
    for key, value in design.items():
        group, _, q = key.partition(".")
        if q:
            if group not in GROUPS or q not in ("S_e", "S_de", "G"):
                raise ToolboxError(f"unknown fuzzy design parameter '{key}': use "
                                   f"GROUP.S_e, GROUP.S_de or GROUP.G with GROUP one of "
                                   f"{', '.join(GROUPS)}, or a design target")
            value = config.check(value, config.Number(min=0), "fuzzy design parameters", key)
            for m in GROUPS[group]:
                gains[m][q] = value
        elif key in fields:
            plain[key] = config.check(value, config.schema_of(DesignTargets).fields[key],
                                      "fuzzy design parameters", key)
        else:
            raise ToolboxError(f"unknown fuzzy design parameter '{key}': use GROUP.S_e, "
                               f"GROUP.S_de or GROUP.G, or one of {', '.join(sorted(fields))}")
    return gains, replace(targets, **plain)


def gains_schema() -> config.Table:
    """The schema of a fuzzy gain file: ``[design]`` (the targets and the
    vehicle) and ``[modules.<name>]`` with S_e, S_de and G for each of the
    nine modules."""
    module = config.Table({q: config.Number(doc=d, min=0) for q, d in
                           (("S_e", "1/(unit of e)"), ("S_de", "s/(unit of e)"),
                            ("G", "unit of the output"))})
    return config.Table({
        "design": config.schema_of(DesignTargets, extra={"vehicle": config.Text(default="os4")}),
        "modules": config.Table({m: module for m in MODULES})})


def load_gains(name: str | Path = "seed") -> tuple[dict, DesignTargets]:
    """Gains and design targets from ``models/fuzzy/<name>.toml`` (or a path)."""
    path = Path(name)
    if path.suffix != ".toml":
        path = models_dir() / "fuzzy" / f"{name}.toml"
    if not path.is_file():
        have = sorted(p.stem for p in (models_dir() / "fuzzy").glob("*.toml"))
        raise ToolboxError(f"no fuzzy gain file '{path}'; gain files (by name): "
                           f"{', '.join(have) or '(none)'}")
    data = config.load(path, gains_schema(), "fuzzy gain")
    return data["modules"], config.build(DesignTargets, data["design"])


# ---------------------------------------------------------------- the cascade
_N_STATE = 9 + 1 + 3 + 3 + 9      # previous errors, started flag, last ref, spans, rates


def controller_model(gains: Mapping | None = None, targets: DesignTargets | None = None,
                     vehicle: str = "os4", *, integral: bool = False,
                     small_signal: bool = False) -> CasadiModel:
    """The controller as a discrete-time :class:`CasadiModel` (sampled at
    ``targets.sample_period``), so that the same expressions run in the block
    and in its exported FMU.

    States ``z`` (25): the previous errors of the nine modules, a started
    flag, the last reference, the spans of the position modules and the
    filtered error rates.

    ``integral=True`` (the controller ``fuzzy_i``) adds integral action to
    the three velocity loops: ``a = G fuzzy(...) + K_i int(e_v) dt`` with
    ``K_i = k_v / ti_vel`` (a PI velocity loop, integral time ``ti_vel``),
    the integral clamped so that its share stays within the module's output
    range (anti-windup) and frozen while the velocity module is at its
    limit. At steady state the velocity error, hence the reference velocity,
    hence the position error is zero whatever constant force (a mass change,
    wind) the loop has to hold. Three more states: the integrals.

    ``small_signal=True`` replaces every module by its slopes at the origin,
    ``fuzzy(a, b) -> sigma_e a + sigma_de b`` (:func:`module_slope`): the
    controller's small-signal linearisation, which is what the design
    procedure matches and what the loop analysis at hover uses (the exact
    module has no gradient at 0).
    """
    if gains is None or targets is None:
        gains, targets = load_gains("seed")
    mod = seed_module()
    T = targets.sample_period
    mb = ModelBuilder("fuzzy_controller", "nine-module fuzzy controller (Min, ch. 4)",
                      sample_period=T)
    z = mb.state("z", _N_STATE, unit="", doc="controller memory", start=0.0)
    if integral:
        zi = mb.state("z_int", 3, unit="m", doc="integrals of the velocity errors", start=0.0)
    io = controller_io(mb, vehicle)
    ref, yaw_ref, pos, vel, att = io.ref, io.yaw_ref, io.pos, io.vel, io.att
    mass, grav = io.mass, io.grav
    prev, started, last_ref, span, rates_f = z[0:9], z[9], z[10:13], z[13:16], z[16:25]
    alpha = targets.rate_filter / (targets.rate_filter + T)
    rate_next = [None] * 9

    slopes = (module_slope(0), module_slope(1)) if small_signal else None

    def fz(name, e, de):
        gm = gains[name]
        if slopes:
            return gm["G"] * (slopes[0] * gm["S_e"] * e + slopes[1] * gm["S_de"] * de)
        return gm["G"] * mod.casadi(gm["S_e"] * e, gm["S_de"] * de)

    def rate(e, k):        # Eq. 4.1 divided by the sample time, low-passed
        raw = started * (e - prev[k]) / T
        rate_next[k] = alpha * rates_f[k] + (1 - alpha) * raw
        return rate_next[k]

    # spans: refreshed whenever the reference moves
    moved = ca.fmax(ca.fmax(ca.fabs(ref[0] - last_ref[0]), ca.fabs(ref[1] - last_ref[1])),
                    ca.fabs(ref[2] - last_ref[2])) > 1e-9
    fresh = ca.fmax(ca.fabs(ref - pos), targets.span_min)
    span_now = ca.if_else(ca.logic_or(moved, started < 0.5), fresh, span)
    e_p = ref - pos
    v_ref = ca.vertcat(*[span_now[k] * fz(name, e_p[k] / span_now[k],
                                          rate(e_p[k], k) / span_now[k])
                         for k, name in enumerate(("pos_x", "pos_y", "pos_z"))])
    e_v = v_ref - vel
    a = [fz(n, e_v[k], rate(e_v[k], 3 + k)) for k, n in enumerate(("vel_x", "vel_y", "vel_z"))]
    if integral:
        k_i = targets.k_v / targets.ti_vel
        umax = 8.0 / 9.0
        nxt = []
        for k, n in enumerate(("vel_x", "vel_y", "vel_z")):
            lim = gains[n]["G"] * umax                 # the module's output range
            at_limit = ca.fabs(a[k]) >= lim * (1 - 1e-9)
            grow = ca.if_else(at_limit, 0.0, T * e_v[k])
            nxt.append(ca.fmin(ca.fmax(zi[k] + grow, -lim / k_i), lim / k_i))
            a[k] = a[k] + k_i * zi[k]
        mb.update(zi, ca.vertcat(*nxt))
    phi, theta, psi = att[0], att[1], att[2]
    cps, sps = ca.cos(psi), ca.sin(psi)
    # small-angle inversion of Eq. 3.9: xddot = g (theta c_psi + phi s_psi), ...
    theta_ref = (a[0] * cps + a[1] * sps) / grav
    phi_ref = (a[0] * sps - a[1] * cps) / grav
    u1 = mass * (grav + a[2]) / (ca.cos(phi) * ca.cos(theta))
    att_ref = ca.vertcat(phi_ref, theta_ref, yaw_ref)
    e_a = att_ref - att
    e_a = ca.vertcat(e_a[0], e_a[1], wrap_angle(e_a[2]))
    u = ca.vertcat(u1, fz("att_roll", e_a[0], rate(e_a[0], 6)),
                   fz("att_pitch", e_a[1], rate(e_a[1], 7)),
                   fz("att_yaw", e_a[2], rate(e_a[2], 8)))
    mb.update(z, ca.vertcat(e_p, e_v, e_a, 1.0, ref, span_now, *rate_next))
    finish_controller(mb, u, v_ref, att_ref)
    return mb.build()


class FuzzyController(CasadiBlock):
    """The nine-module fuzzy controller, sampled at the period its gains were
    designed for (100 Hz by default).

    Its ports are those of every controller (:mod:`toolbox.control.common`);
    it does not use ``rates``.
    """

    integral = False

    def __init__(self, name: str = "ctrl", gains: str | Path = "seed", vehicle: str = "os4",
                 *, jit: bool = False, design: Mapping | None = None):
        self.gains, self.targets = load_gains(gains)
        if design:
            self.gains, self.targets = apply_design(self.gains, self.targets, design)
        super().__init__(controller_model(self.gains, self.targets, vehicle,
                                          integral=self.integral), name, jit=jit)


class FuzzyIController(FuzzyController):
    """The nine-module fuzzy controller with integral action in its velocity
    loops (``controller_model(..., integral=True)``), named ``fuzzy_i``."""

    integral = True
