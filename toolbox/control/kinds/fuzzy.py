"""``kind = "fuzzy"``: the dissertation's module per controlled output.

``u = g F(s_e e, s_de de)`` (PD) or, with ``integral = true``, ``u_k =
u_(k-1) + h g F(s_e e, s_de de)`` (PI, the velocity form: its output limit
is its anti-windup), F the module of Table 4.1 (Mamdani max-min, centroid).
The scalings come from the small-signal matching the quad-rotor's design
uses: with the module's slope sigma at the origin, a PI of gains ``kp``,
``ki`` is ``s_e = 1 / e_max``, ``g = ki e_max / sigma``, ``s_de = kp / (g
sigma)`` (a PD: ``g = kp e_max / sigma``, ``s_de = kd / (g sigma)``),
``e_max`` the error at which the module saturates; or ``s_e``, ``s_de``,
``g`` given directly. Its small-signal model replaces the module by its
slopes at the origin.

The default ``e_max`` keeps both inputs inside their universes through the
study's own step, so that the controller differs from the PI (PD) it
matches by its rules, not by saturation: the first sample of the step has
``e = size`` and ``de = size / period``, so ``e_max = size max(1, (kp / ki)
/ period)`` for a PI (``(kd / kp) / period`` for a PD). A run reports the
time each scaled input spends at the edge of its universe (``|s e| >= 1``).
"""
from __future__ import annotations

import casadi as ca

from toolbox import config
from toolbox.control.kinds import LoopKind, register_kind
from toolbox.control.kinds.common import bias, clip, commands, measurements, numbers, tunable, tunable_limits

_GAIN = "a number or a list (one per output)"
FIELDS = {"kp": config.Raw(_GAIN, default=config.OMIT),
          "ki": config.Raw(_GAIN, default=config.OMIT),
          "kd": config.Raw(_GAIN, default=config.OMIT),
          "integral": config.Flag(default=False),
          "e_max": config.Number("", gt=0, default=config.OMIT,
                                 doc="error at which the module saturates"),
          "s_e": config.Number("", gt=0, default=config.OMIT),
          "s_de": config.Number("", gt=0, default=config.OMIT),
          "g": config.Number("", gt=0, default=config.OMIT)}


def check(loop, key, c) -> None:
    for k in ("kp", "ki", "kd"):
        if k in c:
            c[k] = numbers(c[k], len(loop.outputs), loop.path, f"{key}.{k}",
                           "one per controlled output")
    explicit = [k for k in ("s_e", "s_de", "g") if k in c]
    if explicit and len(explicit) != 3:
        raise config.ConfigError(loop.path, key, given=", ".join(explicit), problem=(
            "give all of s_e, s_de and g, or none of them (then kp with ki or kd)"))
    if not explicit:
        need = ("kp", "ki") if c["integral"] else ("kp", "kd")
        for k in need:
            if k not in c:
                raise config.ConfigError(loop.path, f"{key}.{k}", f"a number (a fuzzy "
                                         f"{'PI' if c['integral'] else 'PD'} matches "
                                         f"the small-signal gains {' and '.join(need)})",
                                         "nothing (missing)")


def default_e_max(loop, c) -> list:
    """The error at which each module saturates, by the rule of the module
    docs: neither input leaves its universe at the step's first sample."""
    h = c["period"]
    out = []
    for k, size in enumerate(loop.size):
        ratio = (c["kp"][k] / c["ki"][k] if c["integral"] and c["ki"][k] else
                 c["kd"][k] / c["kp"][k] if not c["integral"] and c["kp"][k] else 0.0)
        out.append(abs(size) * max(1.0, abs(ratio) / h))
    return out


def edges(mb, scaled: list) -> None:
    """Outputs ``edge0``.. of a fuzzy controller: 1 where a scaled input sits
    at the edge of its universe (or beyond), 0 inside; a run reports the
    time of each."""
    for k, v in enumerate(scaled):
        mb.output(f"edge{k}", ca.if_else(ca.fabs(v) >= 1.0, 1.0, 0.0),
                  doc="1 at the edge of the universe")


def build(loop, name, c, y0, parameters, small_signal=False, export=False):
    from toolbox.control.fuzzy import seed_module
    from toolbox.control.fuzzy_controller import module_slope
    from toolbox.core.casadi_model import ModelBuilder

    n, h = len(loop.outputs), c["period"]
    sigma = module_slope(0)
    if "s_e" in c:
        s_e, s_de, g = ([c["s_e"]] * n, [c["s_de"]] * n, [c["g"]] * n)
    else:
        e_max = [c["e_max"]] * n if "e_max" in c else default_e_max(loop, c)
        s_e = [1.0 / em for em in e_max]
        if c["integral"]:
            g = [ki * em / sigma for ki, em in zip(c["ki"], e_max)]
            s_de = [kp / (gk * sigma) for kp, gk in zip(c["kp"], g)]
        else:
            g = [kp * em / sigma for kp, em in zip(c["kp"], e_max)]
            s_de = [kd / (gk * sigma) for kd, gk in zip(c["kd"], g)]
    module = seed_module()
    mb = ModelBuilder(name, f"fuzzy {'PI' if c['integral'] else 'PD'} of {loop.title}",
                      sample_period=h)
    outs = loop.outputs          # an exported controller's scalings are its parameters
    s_e = tunable(mb, export, "s_e", s_e, outs, doc="error scaling into the universe")
    s_de = tunable(mb, export, "s_de", s_de, outs, doc="error-rate scaling")
    g = tunable(mb, export, "g", g, outs, doc="output gain")
    lo, hi, bounds = tunable_limits(mb, export, loop)
    u_rest = bias(loop, parameters)
    rest = tunable(mb, export, "rest", u_rest, loop.inputs,
                   doc="the command at the operating point")
    prev = mb.state("prev_e", n, doc="the last error")
    v = mb.state("v", n, start=u_rest, doc="the last command (PI)") if c["integral"] else None
    first = mb.state("first", 1, start=1.0, doc="1 at the first sample (no rate yet)")
    ref = mb.input("ref", n)
    y = measurements(mb, n)
    e = ref - y
    hp = tunable(mb, export, "period", h, unit="s", doc="sample period")
    de = (1 - first) * (e - prev) / hp
    if small_signal:        # the module by its slopes at the origin (its linearisation)
        F = ca.vertcat(*[g[k] * sigma * (s_e[k] * e[k] + s_de[k] * de[k]) for k in range(n)])
    else:
        F = ca.vertcat(*[g[k] * module.casadi(s_e[k] * e[k], s_de[k] * de[k])
                         for k in range(n)])
    active = not small_signal
    u = clip(v + hp * F, lo, hi, active, bounds) if c["integral"] else \
        clip(rest + F, lo, hi, active, bounds)
    mb.update(prev, e)
    if v is not None:
        mb.update(v, u)
    mb.update(first, ca.SX(0.0))
    commands(mb, u)
    edges(mb, [x for k in range(n) for x in (s_e[k] * e[k], s_de[k] * de[k])])
    return mb.build()


KIND = register_kind(LoopKind(
    "fuzzy", __doc__.split("\n\n")[0], FIELDS, check, build,
    tunable=("kp", "ki", "kd", "s_e", "s_de", "g"),
    how="small-signal model (the fuzzy module by its slopes at the origin)",
    plant_free=True, anti_windup="PD: none needed; PI (`integral = true`): the velocity form, "
    "whose output limit is its anti-windup"))
