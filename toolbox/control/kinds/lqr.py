"""``kind = "lqr"``: LQR with integral action on the controlled outputs.

Designed with python-control (``dlqr``) on the ZOH discretisation at
``period`` of the plant's linearisation at its start (the CasADi Jacobian;
for an FMU, :func:`toolbox.fmi.linearize.linearize_fmu`, model exchange
only), at the operating point when the file gives one. The state is read
from ``measurements`` (default: the controlled outputs), which must
determine it. Weights ``q`` (per state), ``q_integral`` (per output), ``r``
(per input); a weight not given comes from Bryson's rule on the study's
own scales (:func:`bryson`): the step size on the controlled outputs, the
room the input limits leave from the operating point on the inputs, and on
the integral of the error the step size times a tenth of the step's
duration (so the integral action works within the run: the DC motor's
default LQR settles its 5 s step in 2.3 s). The integral is
frozen while a command is saturated.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from toolbox import config
from toolbox.control.kinds import LoopKind, register_kind
from toolbox.control.kinds.common import clip, commands, measurements, numbers, tunable, tunable_limits

__all__ = ["lqr_gains"]

FIELDS = {"q": config.Raw("a number or a list (one per plant state)", default=config.OMIT),
          "q_integral": config.Raw("a number or a list (one per output)", default=config.OMIT),
          "r": config.Raw("a number or a list (one per input)", default=config.OMIT),
          "measurements": config.ListOf(config.Text(nonempty=True), min_len=1,
                                        default=config.OMIT)}


def check(loop, key, c) -> None:
    pass                               # the weights' counts need the plant: checked at design


def measured(loop, c) -> list:
    return list(c.get("measurements", loop.outputs))


def bryson(loop, Cc, u0) -> tuple:
    """The default weights ``(Q_state, q_integral, r)``: Bryson's rule (the
    inverse squares of the largest acceptable excursions) with the step
    size on the controlled outputs (``Q = Cc' diag(1 / size^2) Cc``), a
    tenth of the step's duration times the size on the integrals, and on
    each input the smaller distance from its operating value to a finite
    limit (the larger of its value's size and 1 without limits)."""
    size = np.abs(np.asarray(loop.size, float))
    Q = Cc.T @ np.diag(1.0 / size ** 2) @ Cc
    T = max(loop.duration - getattr(loop, "step_start", 0.0), 1e-12) / 10
    qi = 1.0 / (size * T) ** 2
    r = []
    for k, n in enumerate(loop.inputs):
        lo, hi = loop.limit(n)
        room = [abs(b - u0[k]) for b in (lo, hi) if math.isfinite(b) and abs(b - u0[k]) > 0]
        umax = min(room) if room else max(abs(u0[k]), 1.0)
        r.append(1.0 / umax ** 2)
    return Q, qi, np.array(r)


def lqr_gains(loop, name: str, parameters: dict | None = None) -> dict:
    """The LQR design: the plant's linearisation, its ZOH discretisation at
    the period with the integrators of the controlled outputs, and
    python-control's ``dlqr`` gain ``K = [Kx, Kz]``."""
    import control

    c = loop.controllers[name]
    h = c["period"]
    A, B, C, D, names, x0, u0, y0 = loop.linearization(parameters)
    nx, nu = A.shape[0], B.shape[1]
    key = f"controllers.{name}"
    meas = measured(loop, c)
    for k in (*loop.outputs, *meas):
        if k not in names:
            raise config.ConfigError(loop.path, f"{key}.measurements", "outputs of the plant: "
                                     + ", ".join(names), config.show(k))
    Cc = C[[names.index(k) for k in loop.outputs]]
    Cm = C[[names.index(k) for k in meas]]
    if np.linalg.matrix_rank(Cm) < nx:
        raise config.ConfigError(loop.path, f"{key}.measurements", f"outputs that determine "
                                 f"the plant's {nx} states (an LQR feeds back the state; C of "
                                 "the measurements has a lower rank): add outputs",
                                 config.show(meas))
    sysd = control.c2d(control.ss(A, B, Cc, np.zeros((len(Cc), nu))), h, "zoh")
    Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
    nz = len(loop.outputs)
    Aa = np.block([[Ad, np.zeros((nx, nz))], [-h * Cc, np.eye(nz)]])
    Ba = np.vstack([Bd, np.zeros((nz, nu))])
    Qb, qib, rb = bryson(loop, Cc, np.asarray(u0, float))
    Qx = np.diag(numbers(c["q"], nx, loop.path, f"{key}.q", "one per plant state",
                         nonnegative=True)) if "q" in c else Qb
    qi = numbers(c["q_integral"], nz, loop.path, f"{key}.q_integral", "one per output",
                 positive=True) if "q_integral" in c else list(qib)
    r = numbers(c["r"], nu, loop.path, f"{key}.r", "one per input", True) if "r" in c \
        else list(rb)
    Q = np.block([[Qx, np.zeros((nx, nz))], [np.zeros((nz, nx)), np.diag(qi)]])
    K, _, _ = control.dlqr(Aa, Ba, Q, np.diag(r))
    K = np.asarray(K)
    return {"K": K, "Kx": K[:, :nx], "Kz": K[:, nx:], "x0": x0, "u0": u0, "Q": Q,
            "R": np.diag(r),
            "y0": y0[[names.index(k) for k in meas]],
            "estimate": np.linalg.pinv(Cm), "closed_loop_poles":
            np.linalg.eigvals(Aa - Ba @ K)}


def build(loop, name, c, y0, parameters, small_signal=False, export=False):
    from toolbox.core.casadi_model import ModelBuilder

    d = lqr_gains(loop, name, parameters)
    nz = len(loop.outputs)
    meas = measured(loop, c)
    mb = ModelBuilder(name, f"LQR with integral action of {loop.title}",
                      sample_period=c["period"])
    nu, nx = d["Kx"].shape
    # an exported controller's gains are its parameters (the design: K at this period)
    # column-major, as ca.reshape fills: entry (i, j) named Kx_i_j
    Kx = ca.reshape(tunable(mb, export, "Kx", d["Kx"].ravel(order="F"),
                            [f"{m % nu}_{m // nu}" for m in range(nu * nx)],
                            doc="state feedback gain"), nu, nx)
    Kz = ca.reshape(tunable(mb, export, "Kz", d["Kz"].ravel(order="F"),
                            [f"{m % nu}_{m // nu}" for m in range(nu * nz)],
                            doc="integral feedback gain"), nu, nz)
    h = tunable(mb, export, "period", c["period"], unit="s", doc="sample period")
    rest = tunable(mb, export, "rest", d["u0"], loop.inputs,
                   doc="the command at the operating point")
    lo, hi, bounds = tunable_limits(mb, export, loop)
    z = mb.state("z", nz, doc="integral of the error of the controlled outputs")
    ref = mb.input("ref", nz)
    y = measurements(mb, len(meas))
    x_hat = ca.DM(d["x0"]) + ca.DM(d["estimate"]) @ (y - ca.DM(d["y0"]))
    yc = ca.vertcat(*[y[meas.index(k)] for k in loop.outputs])
    raw = rest - ca.mtimes(Kx, x_hat - ca.DM(d["x0"])) - ca.mtimes(Kz, z)
    u = clip(raw, lo, hi, not small_signal, bounds)
    saturated = ca.SX(0)
    for k in range(raw.shape[0]):
        if math.isfinite(lo[k]) or math.isfinite(hi[k]):
            saturated = ca.logic_or(saturated, ca.fabs(raw[k] - u[k]) > 0)
    mb.update(z, z + h * (ref - yc) * (1 - saturated))    # frozen while saturated
    commands(mb, u)
    return mb.build()


KIND = register_kind(LoopKind("lqr", __doc__.split("\n\n")[0], FIELDS, check, build,
                              tunable=("q", "q_integral", "r"), measured=measured, square=False,
                              anti_windup="the integral of the error is frozen while a "
                              "command is saturated"))
