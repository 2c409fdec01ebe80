"""``kind = "pid"``: per controlled output ``u = kp e + ki sum(e) h + D``.

The derivative is ``kd s / (tf s + 1)`` by backward Euler (``tf`` default
the period) of the measurement (``derivative = "measurement"``, the
default: no kick at a step) or of the error; anti-windup by clamping (the
integral is held while the command sits at a ``[plant.limits]`` bound it
pushes further into); ``kp`` alone is a proportional controller. Output k
drives input k. At an operating point the command is its input there plus
this (the bias).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from toolbox import config
from toolbox.control.kinds import LoopKind, register_kind
from toolbox.control.kinds.common import bias, clip, commands, measurements, numbers, tunable, tunable_limits

_GAIN = "a number or a list (one per output)"
FIELDS = {"kp": config.Raw(_GAIN, default=config.OMIT),
          "ki": config.Raw(_GAIN, default=config.OMIT),
          "kd": config.Raw(_GAIN, default=config.OMIT),
          "tf": config.Number("s", min=0, default=config.OMIT,
                              doc="derivative filter time constant"),
          "derivative": config.Text(("measurement", "error"), default="measurement")}


def check(loop, key, c) -> None:
    if "kp" not in c:
        raise config.ConfigError(loop.path, f"{key}.kp", "a number or a list (the proportional "
                                 "gain; ki and kd are optional)", "nothing (missing)")
    for k in ("kp", "ki", "kd"):
        if k in c:
            c[k] = numbers(c[k], len(loop.outputs), loop.path, f"{key}.{k}",
                           "one per controlled output")


def build(loop, name, c, y0, parameters, small_signal=False, export=False):
    from toolbox.core.casadi_model import ModelBuilder

    n = len(loop.outputs)
    y0 = np.zeros(n) if y0 is None else np.asarray(y0, float)
    mb = ModelBuilder(name, f"PID ({c['derivative']} derivative) of {loop.title}",
                      sample_period=c["period"])
    outs = loop.outputs
    kp = tunable(mb, export, "kp", c["kp"], outs, doc="proportional gain")
    ki = tunable(mb, export, "ki", c.get("ki", [0.0] * n), outs, doc="integral gain")
    kd = tunable(mb, export, "kd", c.get("kd", [0.0] * n), outs, doc="derivative gain")
    h = tunable(mb, export, "period", c["period"], unit="s", doc="sample period")
    tf = tunable(mb, export, "tf", float(c.get("tf", c["period"])), unit="s",
                 doc="derivative filter time constant")
    rest = tunable(mb, export, "rest", bias(loop, parameters), loop.inputs,
                   doc="the command at the operating point")
    lo, hi, bounds = tunable_limits(mb, export, loop)
    I = mb.state("I", n, doc="integral of the error")
    D = mb.state("D", n, doc="filtered derivative term")
    prev = mb.state("prev", n, doc="the last sample of what is differentiated",
                    start=y0 if c["derivative"] == "measurement" else 0.0)
    ref = mb.input("ref", n, doc="reference of the controlled outputs")
    y = measurements(mb, n)
    e = ref - y
    x = -y if c["derivative"] == "measurement" else e
    xprev = -prev if c["derivative"] == "measurement" else prev
    D_now = (tf / (tf + h)) * D + (kd / (tf + h)) * (x - xprev)
    raw = rest + kp * e + ki * I + D_now
    u = clip(raw, lo, hi, not small_signal, bounds)
    # clamping: no integration while the command is held at a limit the
    # integral pushes further into
    push = ki * e
    blo, bhi = bounds if bounds is not None else (lo, hi)
    hold = ca.vertcat(*[ca.logic_or(ca.logic_and(raw[k] > bhi[k], push[k] > 0),
                                    ca.logic_and(raw[k] < blo[k], push[k] < 0))
                        for k in range(n)])
    mb.update(I, I + h * e * (1 - hold))
    mb.update(D, D_now)
    mb.update(prev, y if c["derivative"] == "measurement" else e)
    commands(mb, u)
    return mb.build()


KIND = register_kind(LoopKind("pid", __doc__.split("\n\n")[0], FIELDS, check, build,
                              tunable=("kp", "ki", "kd"), plant_free=True,
                              anti_windup="clamping: the integral is held while the command "
                              "sits at a `[plant.limits]` bound it pushes further into"))
