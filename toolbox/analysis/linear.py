"""Linear analysis of a controller on the hover linearisation.

:func:`closed_loop_eigenvalues` closes the loop of a discrete controller
model (any of :mod:`toolbox.control`) around the quad-rotor linearised at
hover and discretised with a zero-order hold at the controller's sample
period, and returns the eigenvalues of the closed loop (stable when all lie
inside the unit circle). The controller's Jacobians are taken by central
differences, which stay right at the kinks of the fuzzy sets (an exact
derivative of ``|x|`` at 0 is 0 there, not the slope either side).
"""
from __future__ import annotations

import numpy as np

__all__ = ["controller_jacobians", "closed_loop_eigenvalues"]

_MEASURED = ("pos", "vel", "att", "rates")


def controller_jacobians(model, z0, u0, h: float = 1e-6):
    """``(Ac, Bc, Cc, Dc)`` of ``z+ = f(z, u)``, ``y = g(z, u)`` at ``(z0, u0)``."""
    p = model.p_values()

    def f(z, u):
        return np.array(model.f_fun(z, u, p), dtype=float).ravel()

    def g(z, u):
        return np.array(model.h_fun(z, u, p), dtype=float).ravel()

    def jac(fun, x0, other, first):
        cols = []
        for i in range(len(x0)):
            e = np.zeros(len(x0))
            e[i] = h
            if first:
                cols.append((fun(x0 + e, other) - fun(x0 - e, other)) / (2 * h))
            else:
                cols.append((fun(other, x0 + e) - fun(other, x0 - e)) / (2 * h))
        return np.array(cols).T

    return (jac(f, z0, u0, True), jac(f, u0, z0, False), jac(g, z0, u0, True),
            jac(g, u0, z0, False))


def closed_loop_eigenvalues(controller_model, z0, vehicle: str = "os4", *,
                            holds=()) -> np.ndarray:
    """Eigenvalues of controller + linearised plant, at hover at the origin.

    ``z0`` is the controller state at that operating point. ``holds`` lists
    controller states that only hold a value there (the fuzzy controller's
    last reference and spans: eigenvalue 1, feeding nothing back); they are
    left out.
    """
    import control

    from toolbox.plants import build_model, hover

    plant = build_model(vehicle)
    x0, u0 = hover(plant)
    T = controller_model.sample_period
    ss = plant.linearize(x0, u0)
    d = control.c2d(control.ss(ss.A, ss.B, np.eye(12), np.zeros((12, 4))), T, method="zoh")
    Ad, Bd = np.asarray(d.A), np.asarray(d.B)
    # controller inputs: ref (3), yaw_ref, then the measured pos, vel, att, rates
    names = [g.name for g in controller_model.inputs]
    uc0 = np.zeros(controller_model.nu)
    Ac, Bc, Cc, Dc = controller_jacobians(controller_model, np.asarray(z0, float), uc0)
    # measured signals are plant states: pos = x[0:3], att = x[3:6], vel = x[6:9], rates
    state_of = {"pos": slice(0, 3), "att": slice(3, 6), "vel": slice(6, 9),
                "rates": slice(9, 12)}
    M = np.zeros((controller_model.nu, 12))      # controller input = M x
    k = 0
    for g in controller_model.inputs:
        if g.name in state_of:
            M[k:k + g.size, state_of[g.name]] = np.eye(g.size)
        k += g.size
    out_F = slice(0, 4)                           # the controller's first output is F
    Cf, Df = Cc[out_F], Dc[out_F]
    top = np.hstack([Ad + Bd @ Df @ M, Bd @ Cf])
    bottom = np.hstack([Bc @ M, Ac])
    if names[:2] != ["ref", "yaw_ref"]:
        raise ValueError("the controller's first inputs must be ref and yaw_ref")
    full = np.vstack([top, bottom])
    keep = [i for i in range(full.shape[0]) if i < 12 or (i - 12) not in set(holds)]
    return np.linalg.eigvals(full[np.ix_(keep, keep)])
