"""Operating points: where a loop rests before its step.

A loop file's ``[operating_point]`` says where the plant is in equilibrium
before the step, and every part of the loop starts there: the plant's
states, every controller's command (its bias), the LQR's design point and
the linearisation point of margins and tuning. Three ways to say it::

    [operating_point]
    inputs = { q = 1.2e-5 }     # the actuated inputs' values: the states follow (f(x, u) = 0)
    outputs = { h2 = 0.2 }      # or outputs to hold: the inputs and states that do (trim)
    trim = true                 # or hold the controlled outputs at their start values

:func:`trim_model` solves ``f(x, u) = 0`` with the held outputs ``h(x, u)
= y`` for the unknown states and inputs of a CasADi model (CasADi's
``rootfinder``, KINSOL with a line search, then Newton);
:func:`trim_fmu` does it on a model-exchange FMU by Newton's method on its
derivatives and outputs, the Jacobian from
:func:`toolbox.fmi.linearize.linearize_fmu`. An operating point no
equilibrium has, or one that sits on an input limit (where a small signal
saturates on one side), is a one-line error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from toolbox.errors import ToolboxError

__all__ = ["OperatingPoint", "trim_model", "trim_fmu"]


@dataclass(frozen=True)
class OperatingPoint:
    """An equilibrium of the plant: its states ``x`` (by ``state_names``),
    the actuated inputs ``u`` and every output ``y`` (by name), how it was
    found (``how``), and the largest residual of the equations there."""

    x: np.ndarray
    state_names: tuple
    u: dict
    y: dict
    how: str
    residual: float = 0.0
    all_inputs: dict = field(default_factory=dict)   # every plant input, actuated or not


class TrimError(ToolboxError):
    """No equilibrium where the operating point asks for one."""


def trim_model(model, params: dict, *, inputs: dict, outputs: dict, free: list,
               defaults: dict | None = None, guess: dict | None = None) -> OperatingPoint:
    """The equilibrium of the CasADi ``model`` with parameter values
    ``params``: the inputs ``inputs`` (by name) fixed, the outputs ``outputs``
    held, the inputs ``free`` and every state solved for (as many free
    inputs as held outputs). ``defaults``: the values of the other inputs;
    ``guess``: starting values of the free inputs (default 0)."""
    import casadi as ca

    in_names, out_names = model.input_names, model.output_names
    if len(free) != len(outputs):
        raise TrimError(f"an operating point holds as many outputs as it leaves inputs free: "
                        f"{len(outputs)} held ({', '.join(outputs) or 'none'}), {len(free)} "
                        f"free ({', '.join(free) or 'none'})")
    p = ca.DM(model.p_values(params))
    x = ca.SX.sym("x", model.nx)
    uf = ca.SX.sym("u", len(free))
    fixed = {**(defaults or {}), **inputs}
    u = ca.vertcat(*[uf[free.index(n)] if n in free else ca.SX(float(fixed.get(n, 0.0)))
                     for n in in_names]) if in_names else ca.SX(0, 1)
    f = model.f_fun(x, u, p)
    if model.discrete:                   # a fixed point of a sampled model
        f = f - x
    h = model.h_fun(x, u, p)
    held = [h[out_names.index(k)] - float(v) for k, v in outputs.items()]
    z = ca.vertcat(x, uf)
    g = ca.vertcat(f, *held)
    z0 = np.concatenate([np.asarray(model.x_start(), float).ravel(),
                         [float((guess or {}).get(n, 0.0)) for n in free]])
    residual = ca.Function("r", [z], [g])
    sol, how = None, ""
    for solver, opts in (("kinsol", {"strategy": "linesearch", "abstol": 1e-12,
                                     "disable_internal_warnings": True}),
                         ("newton", {"abstol": 1e-12, "max_iter": 200})):
        try:
            rf = ca.rootfinder("trim", solver, {"x": z, "g": g},
                               {**opts, "error_on_fail": True})
            cand = rf(x0=z0)["x"].full().ravel()
        except RuntimeError:
            continue
        if np.all(np.isfinite(cand)):
            sol, how = cand, solver
            break
    scale = max(1.0, float(np.max(np.abs(z0)))) if z0.size else 1.0
    res = (float(np.max(np.abs(residual(sol).full()))) if g.shape[0] else 0.0) \
        if sol is not None else math.inf
    if sol is None or not res <= 1e-8 * scale:
        said = [f"{k} = {v:g}" for k, v in {**outputs, **inputs}.items()]
        raise TrimError(f"model '{model.name}' has no equilibrium here (f(x, u) = 0"
                        + (f" with {', '.join(said)}" if said else "") + ", found neither by "
                        "KINSOL nor by Newton from the start values): give another operating "
                        "point, or none (the plant then starts at its start values)")
    xs, ufree = sol[:model.nx], sol[model.nx:]
    u_all = {n: float(ufree[free.index(n)]) if n in free else float(fixed.get(n, 0.0))
             for n in in_names}
    yv = model.h_fun(xs, [u_all[n] for n in in_names] if in_names else ca.DM(0, 1), p)
    y = dict(zip(out_names, yv.full().ravel().tolist()))
    return OperatingPoint(xs, tuple(model.state_names), {}, y, how, res, u_all)


def trim_fmu(path, start: dict, *, inputs: dict, outputs: dict, free: list,
             guess: dict | None = None, iterations: int = 40) -> OperatingPoint:
    """The equilibrium of the model-exchange FMU ``path`` (start values
    ``start``): Newton's method on its derivatives and the held outputs over
    the states and the free inputs, the Jacobian from
    :func:`~toolbox.fmi.linearize.linearize_fmu` at each iterate, the step
    halved until the residual falls."""
    from toolbox.fmi.linearize import linearize_fmu

    if len(free) != len(outputs):
        raise TrimError(f"an operating point holds as many outputs as it leaves inputs free: "
                        f"{len(outputs)} held, {len(free)} free")
    u = {**inputs, **{n: float((guess or {}).get(n, 0.0)) for n in free}}
    lin = linearize_fmu(path, start=start, inputs=u)
    x = np.asarray(lin.x0, float)
    xn, un, yn = (list(lin.ss.state_labels), list(lin.ss.input_labels),
                  list(lin.ss.output_labels))

    def resid(l):
        y = np.asarray(l.y0, float)
        return np.concatenate([np.asarray(l.dx0, float),
                               [y[yn.index(k)] - float(v) for k, v in outputs.items()]])

    r = resid(lin)
    for _ in range(iterations):
        scale = max(1.0, float(np.max(np.abs(np.r_[x, [u[n] for n in free]]))))
        if np.max(np.abs(r)) <= 1e-9 * scale:
            break
        A, B, C = (np.asarray(m, float) for m in (lin.ss.A, lin.ss.B, lin.ss.C))
        rows = [yn.index(k) for k in outputs]
        cols = [un.index(n) for n in free]
        J = np.block([[A, B[:, cols]], [C[rows], np.asarray(lin.ss.D, float)[rows][:, cols]]])
        try:
            step = np.linalg.lstsq(J, -r, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        t = 1.0
        while t > 1e-6:
            xt = x + t * step[:len(x)]
            ut = {**u, **{n: u[n] + t * step[len(x) + i] for i, n in enumerate(free)}}
            lt = linearize_fmu(path, start=start, inputs=ut, x=xt)
            rt = resid(lt)
            if np.max(np.abs(rt)) < np.max(np.abs(r)):
                x, u, lin, r = xt, ut, lt, rt
                break
            t /= 2
        else:
            break
    scale = max(1.0, float(np.max(np.abs(np.r_[x, [u[n] for n in free]]))))
    res = float(np.max(np.abs(r))) if r.size else 0.0
    if not res <= 1e-8 * scale:
        raise TrimError(f"FMU '{path}' has no equilibrium found here (Newton on its "
                        f"derivatives ends at a residual {res:.3g}): give another operating "
                        "point, or none")
    y = dict(zip(yn, np.asarray(lin.y0, float).ravel().tolist()))
    return OperatingPoint(x, tuple(xn), {}, y, "newton", res, dict(u))
