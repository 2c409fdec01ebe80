"""Linear analysis of a controller on a plant's linearisation.

:func:`closed_loop_eigenvalues` closes the loop of a discrete controller
model (any of :mod:`toolbox.control`) around a built-in plant (the
quad-rotor by default) linearised at its trim (hover) and discretised with
a zero-order hold at the controller's sample period, and returns the eigenvalues of the closed loop (stable when all lie
inside the unit circle). The controller's Jacobians are taken by central
differences, which stay right at the kinks of the fuzzy sets (an exact
derivative of ``|x|`` at 0 is 0 there, not the slope either side).
"""
from __future__ import annotations

import numpy as np

__all__ = ["controller_jacobians", "closed_loop_eigenvalues"]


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


def closed_loop_eigenvalues(controller_model, z0, vehicle: str = "", *, holds=(),
                            model: str = "quadrotor") -> np.ndarray:
    """Eigenvalues of controller + linearised plant at the plant's trim (the
    quad-rotor's: hover at the origin).

    The plant is the built-in ``model`` (:data:`toolbox.plants.MODELS`, with
    the parameter set ``vehicle``) linearised at its trim and discretised
    with a zero-order hold at the controller's sample period. Controller
    inputs named like plant outputs measure them; controller outputs named
    like plant inputs drive them; the other controller inputs (references)
    are held at 0. ``z0`` is the controller state at that operating point.
    ``holds`` lists controller states that only hold a value there (the
    fuzzy controller's last reference and spans: eigenvalue 1, feeding
    nothing back); they are left out.
    """
    import control

    from toolbox.plants import model_kind

    kind = model_kind(model)
    plant = kind.build(parameter_set=vehicle)
    x0, u0 = kind.trim(plant)
    T = controller_model.sample_period
    ss = plant.linearize(x0, u0)
    nx, nu = ss.A.shape[0], ss.B.shape[1]
    d = control.c2d(control.ss(ss.A, ss.B, np.eye(nx), np.zeros((nx, nu))), T, method="zoh")
    Ad, Bd = np.asarray(d.A), np.asarray(d.B)

    def rows(groups):
        out, k = {}, 0
        for g in groups:
            out[g.name] = slice(k, k + g.size)
            k += g.size
        return out

    plant_out, plant_in = rows(plant.outputs), rows(plant.inputs)
    ctrl_in, ctrl_out = rows(controller_model.inputs), rows(controller_model.outputs)
    M = np.zeros((controller_model.nu, nx))      # controller input = M x
    for name, sl in ctrl_in.items():
        if name in plant_out:
            if np.any(np.asarray(ss.D)[plant_out[name]]):
                raise ValueError(f"plant output '{name}' has direct feedthrough: the loop "
                                 "through it is algebraic")
            M[sl] = np.asarray(ss.C)[plant_out[name]]
    S = np.zeros((nu, controller_model.ny))      # plant input = S controller output
    for name, sl in ctrl_out.items():
        if name in plant_in:
            S[plant_in[name], sl] = np.eye(sl.stop - sl.start)
    if not S.any():
        raise ValueError(f"controller '{controller_model.name}' has no output named like an "
                         f"input of the plant ({', '.join(plant_in)})")
    uc0 = np.zeros(controller_model.nu)
    Ac, Bc, Cc, Dc = controller_jacobians(controller_model, np.asarray(z0, float), uc0)
    top = np.hstack([Ad + Bd @ S @ Dc @ M, Bd @ S @ Cc])
    bottom = np.hstack([Bc @ M, Ac])
    full = np.vstack([top, bottom])
    keep = [i for i in range(full.shape[0]) if i < nx or (i - nx) not in set(holds)]
    return np.linalg.eigvals(full[np.ix_(keep, keep)])
