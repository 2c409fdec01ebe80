"""Linear analysis of the closed loop at hover: loops broken at the plant
input and at every measurement, with their gain, phase and delay margins.

:func:`hover_loop` linearises plant and controller at hover and closes the
loop in discrete time at the controller's sample period (the plant's
linearisation discretised with a zero-order hold, exact for a sampled
controller). The result, a :class:`HoverLoop`, gives

- :meth:`HoverLoop.closed`: the closed loop from the references to the
  measured signals, a python-control ``StateSpace`` with named signals;
- :meth:`HoverLoop.loop`: the loop transfer function ``L`` at a breaking
  point, with every other loop closed, in the negative-feedback convention
  of python-control (the loop closes as ``1 / (1 + L)``), so
  :func:`loop_margins` gives its margins. Breaking points are
  the plant inputs ``u1`` .. ``u4`` (thrust and the three torques of
  Eq. 3.10, through the controller's output ``u`` and the mixer) and the
  measurements at each level of the cascade: ``pos_x`` .. ``pos_z``,
  ``vel_x`` ..., ``att_roll``, ``att_pitch``, ``att_yaw``, ``rates_roll`` ...
  (only those the controller reads);
- :meth:`HoverLoop.margins`: gain margin (factor and dB), phase margin,
  delay margin (phase margin over the crossover frequency) and the
  crossover frequencies of one loop.

Jacobians: CasADi's exact Jacobians for the plant and the controllers. The
fuzzy modules' exact centroid has no gradient at the origin (it depends on
the direction: 4 along the diagonal, 1.5 along either axis), and one
measurement moves both inputs of a module at once (the error and its
rate), so neither CasADi's Jacobian nor finite differences of the fuzzy
controller is its small-signal model; the fuzzy controllers are analysed
with every module replaced by its slopes at the origin along each input
(``controller_model(..., small_signal=True)``, ``module_slope``), the
linearisation their design procedure matches. For any other model whose
CasADi Jacobian disagrees with central differences (not differentiable at
hover) the central differences are used, and ``jacobian`` says so.

The operating point of the controller is found by running it at hover
with a zero reference until its state stops changing (its started flags,
spans and filters settle); states that only hold a value there (the fuzzy
controller's last reference and spans, eigenvalue 1, feeding nothing back)
are reported in ``holds`` and left out of :meth:`HoverLoop.eigenvalues`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from toolbox.errors import ToolboxError
from toolbox.report import output_folder, save, subplots, write_summary

__all__ = ["HoverLoop", "hover_loop", "POINTS", "loop_margins", "margin_record", "controller_record", "hover_margins",
           "margins_study", "write_margins", "point_words", "bode_phase"]

_MEAS = ("pos", "vel", "att", "rates")
_AXES = {"pos": ("x", "y", "z"), "vel": ("x", "y", "z"), "att": ("roll", "pitch", "yaw"),
         "rates": ("roll", "pitch", "yaw")}
#: every breaking point: plant inputs, then the measurements per cascade level
POINTS = ("u1", "u2", "u3", "u4") + tuple(f"{g}_{a}" for g in _MEAS for a in _AXES[g])


@dataclass
class HoverLoop:
    """Plant and controller linearised at hover, discrete at period ``T``.

    Plant: ``x+ = Ad x + Bu u``, measurements ``m = Cm x`` (pos, vel, att,
    rates: 12 rows). Controller: ``z+ = Ac z + Bm m + Br r``,
    ``u = Cu z + Dm m + Dr r`` with ``r`` the references (ref, yaw_ref).
    """

    controller: str
    T: float
    Ad: np.ndarray
    Bu: np.ndarray
    Cm: np.ndarray
    Ac: np.ndarray
    Bm: np.ndarray
    Br: np.ndarray
    Cu: np.ndarray
    Dm: np.ndarray
    Dr: np.ndarray
    state_names: list
    holds: list = field(default_factory=list)
    jacobian: str = "casadi"
    used: tuple = ()            # the measurement channels the controller reads

    @property
    def points(self) -> tuple:
        return ("u1", "u2", "u3", "u4") + tuple(p for i, p in enumerate(POINTS[4:])
                                                if i in self.used)

    def _closed_matrices(self):
        A = np.block([[self.Ad + self.Bu @ self.Dm @ self.Cm, self.Bu @ self.Cu],
                      [self.Bm @ self.Cm, self.Ac]])
        B = np.vstack([self.Bu @ self.Dr, self.Br])
        return A, B

    def closed(self):
        """The closed loop, references (ref x, y, z, yaw_ref) to the
        measurements and the controller's ``u``, as a named discrete
        ``StateSpace``."""
        import control

        A, B = self._closed_matrices()
        nz = self.Ac.shape[0]
        C = np.vstack([np.hstack([self.Cm, np.zeros((12, nz))]),
                       np.hstack([self.Dm @ self.Cm, self.Cu])])
        D = np.vstack([np.zeros((12, 4)), self.Dr])
        outs = list(POINTS[4:]) + ["u1", "u2", "u3", "u4"]
        return control.ss(A, B, C, D, self.T, inputs=["ref_x", "ref_y", "ref_z", "yaw_ref"],
                          outputs=outs, states=self.state_names,
                          name=f"{self.controller}_closed_loop")

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the closed loop without the hold states."""
        A, _ = self._closed_matrices()
        n = self.Ad.shape[0]
        keep = [i for i in range(A.shape[0]) if i < n or (i - n) not in set(self.holds)]
        return np.linalg.eigvals(A[np.ix_(keep, keep)])

    def loop(self, point: str):
        """``L`` at ``point`` (one of :attr:`points`), every other loop closed:
        a discrete SISO ``StateSpace`` with the negative-feedback convention
        (the loop closes as ``1 / (1 + L)``)."""
        import control

        if point not in self.points:
            raise ToolboxError(f"unknown breaking point '{point}' for controller "
                               f"'{self.controller}': use one of {', '.join(self.points)}")
        nz = self.Ac.shape[0]
        if point.startswith("u"):
            j = int(point[1]) - 1
            keep = np.eye(4)
            keep[j, j] = 0.0                      # the controller's u_j no longer reaches the plant
            A = np.block([[self.Ad + self.Bu @ keep @ self.Dm @ self.Cm,
                           self.Bu @ keep @ self.Cu],
                          [self.Bm @ self.Cm, self.Ac]])
            B = np.vstack([self.Bu[:, [j]], np.zeros((nz, 1))])
            C = np.hstack([self.Dm[[j]] @ self.Cm, self.Cu[[j]]])
        else:
            k = POINTS.index(point) - 4           # the measurement channel
            Cm = self.Cm.copy()
            Cm[k] = 0.0                           # the controller no longer sees it
            A = np.block([[self.Ad + self.Bu @ self.Dm @ Cm, self.Bu @ self.Cu],
                          [self.Bm @ Cm, self.Ac]])
            B = np.vstack([self.Bu @ self.Dm[:, [k]], self.Bm[:, [k]]])
            C = np.hstack([self.Cm[[k]], np.zeros((1, nz))])
        # the loop's output returns to its input as w = y: L = -G in 1 / (1 + L)
        return control.ss(A, B, -C, np.zeros((1, 1)), self.T, inputs=[f"{point}_in"],
                          outputs=[point], states=self.state_names,
                          name=f"L_{self.controller}_{point}")

    def margins(self, point: str) -> dict:
        """The margins of the loop at ``point``, from its exact frequency
        response on the unit circle (:func:`loop_margins`)."""
        return loop_margins(self.loop(point))


def _response(L, w):
    """``L(e^{j w T})`` of a discrete SISO ``StateSpace``, exactly (one solve per w)."""
    A, B, C, D = (np.asarray(m, float) for m in (L.A, L.B, L.C, L.D))
    n = A.shape[0]
    z = np.exp(1j * np.atleast_1d(w) * L.dt)
    out = np.empty(z.shape, complex)
    for i, zi in enumerate(z):
        out[i] = (C @ np.linalg.solve(zi * np.eye(n) - A, B))[0, 0] + D[0, 0]
    return out


def control_zeros(L):
    """The transmission zeros of ``L`` (none where python-control cannot say)."""
    import control

    try:
        return np.asarray(control.zeros(L), complex)
    except Exception:          # noqa: BLE001 (a loop without zeros, or a degenerate one)
        return np.zeros(0, complex)


def loop_margins(L, *, points: int = 3000) -> dict:
    """Every crossover of a discrete SISO loop ``L`` (negative-feedback
    convention) between a hundredth of its slowest pole's or zero's
    frequency (1e-4 rad/s at most) and the Nyquist frequency, found on a
    logarithmic grid and refined with Brent's method on the exact response.

    ``gain_margin``: the smallest factor above 1 that brings ``L`` onto -1
    (at a phase crossover, ``1 / |L|``; infinite if none);
    ``gain_margin_lower``: the largest factor below 1 that does (a loop that
    is stable only above a gain, as a double integrator under PI; 0 if
    none); ``phase_margin_deg``: at the gain crossover (``|L| = 1``) nearest
    to instability, ``(arg L mod 360) - 180`` (python-control's convention; a
    negative value at a low-frequency crossover of a conditionally stable
    loop is a margin against phase *lead*); ``delay_margin_s``: the
    smallest pure delay that destabilises the loop, ``(PM_i mod 360) / w_i``
    over the gain crossovers; ``modulus_margin``: ``min |1 + L|``, the
    distance of the Nyquist curve from -1. The lists of all crossovers
    are kept. The same quantities as python-control's
    ``stability_margins(..., returnall=True)``, which is not reliable on
    loops of fifty states (its polynomial method loses crossovers and
    warns)."""
    from scipy.optimize import brentq, minimize_scalar

    T = float(L.dt)
    w_end = math.pi / T
    # from below the slowest pole or zero (1e-4 rad/s at most) to the Nyquist frequency
    w_lo = 1e-4
    roots = np.concatenate([np.linalg.eigvals(np.asarray(L.A, float)) if L.nstates else [],
                            np.atleast_1d(control_zeros(L))])
    with np.errstate(all="ignore"):
        slow = np.abs(np.log(roots[np.abs(roots) > 0].astype(complex))) / T
    slow = slow[np.isfinite(slow) & (slow > 1e-12)]
    if slow.size:
        w_lo = min(w_lo, 0.01 * float(slow.min()))
    w = np.logspace(math.log10(w_lo), math.log10(w_end), points)
    w[-1] = w_end
    r = _response(L, w)

    def one(x):
        return complex(_response(L, x)[0])

    gain_x, phase_x = [], []
    mag = np.abs(r) - 1.0
    for i in np.nonzero(np.sign(mag[:-1]) * np.sign(mag[1:]) < 0)[0]:
        gain_x.append(brentq(lambda x: abs(one(x)) - 1.0, w[i], w[i + 1], xtol=1e-12))
    im = r.imag
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        x = brentq(lambda x: one(x).imag, w[i], w[i + 1], xtol=1e-12)
        if one(x).real < 0:
            phase_x.append(x)
    if r[-1].real < 0 and abs(r[-1].imag) <= 1e-9 * abs(r[-1]) and \
            (not phase_x or abs(phase_x[-1] - w_end) > 1e-9 * w_end):
        phase_x.append(w_end)                  # L is real at the Nyquist frequency
    gms = [1.0 / abs(one(x)) for x in phase_x]
    # python-control's convention: PM = (arg L mod 360) - 180, in [-180, 180)
    pms = [float(np.remainder(math.degrees(np.angle(one(x))), 360.0) - 180.0) for x in gain_x]
    upper = [g for g in gms if g > 1.0]
    lower = [g for g in gms if g < 1.0]
    gm = min(upper, default=math.inf)
    pm_i = int(np.argmin(np.abs(pms))) if pms else None
    # the lag a delay adds before L reaches -1 at crossover i: PM_i mod 360
    delays = [math.radians(p % 360.0) / x for p, x in zip(pms, gain_x)]
    k = int(np.argmin(np.abs(1.0 + r)))
    lo_w, hi_w = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    sm = minimize_scalar(lambda x: abs(1.0 + one(x)), bounds=(lo_w, hi_w), method="bounded",
                         options={"xatol": 1e-10 * hi_w})
    return {"gain_margin": gm,
            "gain_margin_dB": 20 * math.log10(gm) if gm < math.inf else math.inf,
            "gain_margin_lower": max(lower, default=0.0),
            "phase_margin_deg": pms[pm_i] if pms else math.inf,
            "delay_margin_s": min(delays, default=math.inf),
            "modulus_margin": float(min(sm.fun, abs(1.0 + r[k]))),
            "gain_crossover_rad_s": gain_x[pm_i] if pms else math.nan,
            "phase_crossover_rad_s": phase_x[gms.index(gm)] if upper else math.nan,
            "gain_crossovers_rad_s": gain_x, "phase_margins_deg": pms,
            "phase_crossovers_rad_s": phase_x, "gain_margins": gms}


def _settle(model, steps: int = 2000):
    """The controller's state at hover with a zero reference (run to rest)."""
    z = np.array(model.x_start(), float)
    u = np.zeros(model.nu)
    p = model.p_values()
    for _ in range(steps):
        nxt = np.array(model.f_fun(z, u, p), float).ravel()
        if np.abs(nxt - z).max() <= 1e-13:
            return nxt
        z = nxt
    raise ToolboxError(f"controller '{model.name}' does not come to rest at hover with a "
                       f"zero reference (state still moving by {np.abs(nxt - z).max():.2e} "
                       f"after {steps} steps): it has no operating point to linearise at")


def _jacobians(model, z0, u0):
    """Exact (CasADi) Jacobians where they agree with central differences,
    central differences where they do not (not differentiable at the point)."""
    from toolbox.analysis.linear import controller_jacobians

    ss = model.linearize(z0, u0)
    exact = [np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D)]
    fd = controller_jacobians(model, z0, u0)
    worst = max(float(np.abs(a - b).max()) if a.size else 0.0 for a, b in zip(exact, fd))
    scale = max(1.0, max(float(np.abs(b).max()) if b.size else 0.0 for b in fd))
    if worst <= 1e-5 * scale:
        return exact, "casadi"
    return list(fd), f"central differences (CasADi's Jacobian differs by {worst:.3g})"


def hover_loop(controller="fuzzy", vehicle: str = "os4", *, gains: str = "",
               design=(), plant=None, measurements=None) -> HoverLoop:
    """The loop of ``controller`` (a name as in :func:`make_controller`, or
    a discrete :class:`CasadiModel`) around the plant at hover.

    ``plant``: the plant's continuous linearisation at hover as a
    python-control ``StateSpace`` with the inputs F1..F4 (N), for example a
    plant FMU's from :func:`toolbox.fmi.linearize.linearize_fmu`; default
    the CasADi quad-rotor's. ``measurements``: the names of its 12 outputs
    the controller reads, in the order pos (3), vel (3), att (3), rates (3)
    (default: the CasADi plant's ``x, y, z, xdot, ..., psidot``)."""
    import control

    from toolbox.plants import model_kind

    quad = model_kind("quadrotor")
    kinds = quad.controller_kinds()
    small = isinstance(controller, str) and controller in kinds and \
        kinds[controller].small_signal is not None
    if small:
        kind = kinds[controller]
        model, name = kind.small_signal(gains or kind.default_gains, design, vehicle), controller
    elif isinstance(controller, str):
        from toolbox.control import make_controller

        blk = make_controller(controller, gains=gains, design=design)
        model, name = getattr(blk, "model", None), controller
        if model is None:
            if hasattr(blk, "close"):
                blk.close()
            raise ToolboxError(f"controller '{controller}' is not a CasADi model: hover_loop "
                               "analyses the toolbox's controllers (fuzzy, fuzzy_i, pid, lqr)")
    else:
        model, name = controller, controller.name
    if not model.discrete:
        raise ToolboxError(f"controller '{name}' is continuous: hover_loop needs a sampled "
                           "controller (sample_period set)")
    ins = [g.name for g in model.inputs]
    if ins[:2] != ["ref", "yaw_ref"] or not set(_MEAS[:3]) <= set(ins):
        raise ToolboxError(f"controller '{name}' needs the inputs ref, yaw_ref, pos, vel, att "
                           f"(and optionally rates); it has {', '.join(ins)}")
    outs = [g.name for g in model.outputs]
    if "u" not in outs:
        raise ToolboxError(f"controller '{name}' has no output 'u' (u1..u4 of Eq. 3.10)")
    T = model.sample_period
    casadi_plant = quad.build(parameter_set=vehicle)
    if plant is None:
        plant = casadi_plant.linearize(*quad.trim(casadi_plant))
    if measurements is None:
        measurements = casadi_plant.output_names[:12]
    if plant.ninputs != 4 or not plant.isctime():
        raise ToolboxError(f"plant '{plant.name}': hover_loop needs a continuous-time plant with "
                           f"the 4 inputs F1..F4; it has {plant.ninputs} inputs"
                           + ("" if plant.isctime() else " and is discrete"))
    names = list(plant.output_labels)
    missing = [m for m in measurements if m not in names]
    if missing or len(measurements) != 12:
        raise ToolboxError(f"plant '{plant.name}' lacks the output(s) {', '.join(missing)}"
                           if missing else "measurements: give the 12 names of pos, vel, att, "
                           "rates in order")
    d = control.c2d(control.ss(plant.A, plant.B, np.eye(plant.nstates),
                               np.zeros((plant.nstates, 4))), T, method="zoh")
    Ad, Bu = np.asarray(d.A), np.asarray(d.B) @ np.linalg.inv(quad.mixer)   # inputs u1..u4
    C = np.asarray(plant.C)
    if np.abs(np.asarray(plant.D)[[names.index(m) for m in measurements]]).max() > 0:
        raise ToolboxError(f"plant '{plant.name}': its measured outputs depend directly on "
                           "the thrusts (D != 0), which would make an algebraic loop with a "
                           "controller that has feedthrough")
    Cm = C[[names.index(m) for m in measurements]]
    z0 = _settle(model)
    (Ac, Bc, Cc, Dc), how = _jacobians(model, z0, np.zeros(model.nu))
    if small and how == "casadi":
        how = "casadi, every module replaced by its slopes at the origin (small signal)"
    # controller input columns: ref, yaw_ref, then the measurements present
    cols, k = {}, 0
    for g in model.inputs:
        cols[g.name] = list(range(k, k + g.size))
        k += g.size
    meas = [cols[g] if g in cols else None for g in _MEAS]
    nz = Ac.shape[0]

    def gather(M):
        out = np.zeros((M.shape[0], 12))       # 12 measurement channels
        for i, c in enumerate(meas):
            if c is not None:
                out[:, 3 * i:3 * i + 3] = M[:, c]
        return out

    ko, k = {}, 0
    for g in model.outputs:
        ko[g.name] = slice(k, k + g.size)
        k += g.size
    Cu, Du = Cc[ko["u"]], Dc[ko["u"]]
    Bm, Dm = gather(Bc), gather(Du)
    ref_cols = cols["ref"] + cols["yaw_ref"]
    used = tuple(i for i in range(12) if np.abs(Bm[:, i]).max(initial=0) > 0
                 or np.abs(Dm[:, i]).max(initial=0) > 0)
    holds = [i for i in range(nz)
             if abs(Ac[i, i] - 1) < 1e-9 and np.abs(np.delete(Ac[i], i)).max(initial=0) < 1e-9
             and np.abs(np.delete(Ac[:, i], i)).max(initial=0) < 1e-9
             and np.abs(Cu[:, i]).max() < 1e-9 and np.abs(Bm[i]).max() < 1e-9]
    znames = [f"{name}.{s}" for s in model.state_names]
    return HoverLoop(name, T, Ad, Bu, Cm, Ac, Bm, Bc[:, ref_cols], Cu, Dm, Du[:, ref_cols],
                     list(plant.state_labels) + znames, holds, how, used)


def margin_record(L, name: str, where: str = "input") -> dict:
    """The margins of the SISO loop ``L`` broken at ``name`` (an actuated
    input, or a measurement: ``where``): every figure of
    :func:`loop_margins`, the one implementation of the quad-rotor's and the
    loop files' margins, with what the numbers alone do not say in
    ``words`` (a loop without integral action, a gain that never crosses 1),
    and ``L`` itself (not in ``summary.json``)."""
    m = loop_margins(L)
    A, B, C, D = (np.asarray(x, float) for x in (L.A, L.B, L.C, L.D))
    words = []
    integrating = L.nstates and np.min(np.abs(np.linalg.eigvals(A) - 1.0)) < 1e-9
    if not integrating:
        dc = float((C @ np.linalg.solve(np.eye(A.shape[0]) - A, B) + D)[0, 0]) if L.nstates \
            else float(D[0, 0])
        words.append(f"no integral action in the loop: its gain at zero frequency is "
                     f"{dc:.4g} ({20 * math.log10(abs(dc)) if dc else -math.inf:.1f} dB), so a "
                     f"step leaves a steady-state error of {1 / (1 + dc):.3g} of its size"
                     if 1 + dc != 0 else "no integral action in the loop")
    if not m["gain_crossovers_rad_s"]:
        above = np.abs(_response(L, np.array([math.pi / L.dt])))[0] > 1
        words.append("the loop gain never crosses 1 up to the Nyquist frequency "
                     f"({'above' if above else 'below'} 1 throughout): there is no gain "
                     "crossover, so no phase or delay margin")
    figures = {k: [float(x) for x in v] if isinstance(v, list) else float(v)
               for k, v in m.items()}
    return {"input": name, "where": where, **figures, "words": words, "L": L}


def hover_margins(controller: str, vehicle: str = "os4", *, gains: str = "", design=(),
                  plant=None, points=None) -> dict:
    """The margins of a quad-rotor controller at hover (:func:`hover_loop`):
    one :func:`margin_record` per breaking point (``points``, default every
    one the controller has: the plant inputs u1..u4, then the measurements
    it reads), every other loop closed; the record a loop file's controller
    gets too (:func:`toolbox.analysis.loop_studies.loop_margins`: the first
    loop's figures at the top), with the closed loop's spectral radius, the
    sample period, the Jacobians used and the hold states."""
    hl = hover_loop(controller, vehicle, gains=gains, design=design, plant=plant)
    loops = [margin_record(hl.loop(p), p, "input" if p in POINT_WORDS else "measurement")
             for p in (points or hl.points)]
    return controller_record(
        controller, controller, loops, hl.eigenvalues(),
        f"the quad-rotor's hover analysis ({hl.jacobian} Jacobians), discrete at {hl.T:g} s; "
        "each loop broken with every other loop closed", sample_period_s=hl.T,
        jacobian=hl.jacobian, hold_states=[hl.state_names[hl.Ad.shape[0] + i] for i in hl.holds])


def controller_record(controller: str, kind: str, loops: list, eigenvalues, how: str,
                      notes=(), **extra) -> dict:
    """One controller's margins, the record of every margins study: the
    first loop's figures at the top (a single-input loop's margins read
    straight), ``loops`` (each :func:`margin_record` without its ``L``),
    whether the closed loop (its ``eigenvalues``, discrete) is stable and its
    spectral radius, ``how`` it was analysed, ``notes``, ``extra`` figures,
    and ``L_all``, the loops' transfers (not in ``summary.json``)."""
    eig = np.abs(np.asarray(eigenvalues, complex))
    return {"controller": controller, "kind": kind,
            **{k: v for k, v in loops[0].items() if k != "L"},
            "loops": [{k: v for k, v in m.items() if k != "L"} for m in loops],
            "closed_loop_stable": bool(np.all(eig < 1)),
            "closed_loop_spectral_radius": float(eig.max()) if eig.size else 0.0,
            "how": how, "notes": list(notes), **extra, "L_all": [m["L"] for m in loops]}


#: the measurements whose loops the quad-rotor's margins draw (bode_measurements.png)
DRAWN_MEASUREMENTS = ("pos_x", "pos_z", "vel_x", "vel_z", "att_roll", "att_yaw")


def margins_study(out, controllers=("fuzzy", "fuzzy_i", "pid", "lqr"), *,
                  gains: dict | None = None) -> dict:
    """Margins of every loop of every quad-rotor controller at hover
    (:func:`hover_margins`), written as a loop file's margins are
    (:func:`write_margins`): ``summary.json``, ``table.md``, ``bode.png``
    (the plant inputs u1..u4) and ``bode_measurements.png``."""
    results = [hover_margins(c, gains=(gains or {}).get(c, "")) for c in controllers]
    return write_margins(out, "quad-rotor (OS4) at hover", results,
                         measured=DRAWN_MEASUREMENTS)


def write_margins(out, title: str, results: list, about: dict | None = None,
                  measured=()) -> dict:
    """The margins study's outputs, for loop files and the quad-rotor alike:
    ``summary.json`` (``about``, the title, each controller's record without
    its loops' ``L``), ``table.md`` (a row per controller and loop, what
    the figures mean, the words and notes), ``bode.png`` (a panel per
    actuated input, every controller on it) and, for the ``measured``
    points any controller has, ``bode_measurements.png``."""
    summary = {**(about or {}), "title": title,
               "controllers": {r["controller"]: {k: v for k, v in r.items() if k != "L_all"}
                               for r in results}}
    inputs = list(dict.fromkeys(m["input"] for r in results for m in r["loops"]
                                if m["where"] == "input"))
    seen = {m["input"] for r in results for m in r["loops"]}
    with output_folder(out) as folder:
        (folder / "table.md").write_text(_margins_table(title, results))
        _bode(folder / "bode.png", results, inputs, title)
        if any(p in seen for p in measured):
            _bode(folder / "bode_measurements.png", results, [p for p in measured if p in seen],
                  title)
        write_summary(folder, summary)
    return summary


def _fmt(v, spec):
    return "inf" if v == math.inf else ("-inf" if v == -math.inf else format(v, spec))


def _margins_table(title: str, results: list) -> str:
    lines = [f"# Loop margins: {title}", "",
             "Each loop broken at one point with every other loop closed; discrete at the "
             "controller's period. GM: gain margin, the factor above 1 that brings the loop to "
             "instability; GM low: the factor below 1 that does (a loop stable only above a "
             "gain; 0: none); PM: phase margin; DM: delay margin (the smallest pure delay "
             "that destabilises). A negative PM is read at a low-frequency gain crossover of "
             "a conditionally stable loop (python-control's convention, PM = arg L + 180 in "
             "[-180, 180)): the loop tolerates that much phase lead there; its delay margin "
             "still bounds the lag.", "",
             "| controller | kind | loop | GM | GM dB | GM low | PM deg | DM ms | w_gc rad/s | "
             "w_pc rad/s | closed loop |", "|" + "---|" * 11]
    for r in results:
        for m in r["loops"]:
            lines.append(f"| {r['controller']} | {r['kind']} | {m['input']} | "
                         f"{_fmt(m['gain_margin'], '.3g')} | {_fmt(m['gain_margin_dB'], '.1f')} | "
                         f"{_fmt(m['gain_margin_lower'], '.3g')} | "
                         f"{_fmt(m['phase_margin_deg'], '.1f')} | "
                         f"{_fmt(1e3 * m['delay_margin_s'], '.3g')} | "
                         f"{_fmt(m['gain_crossover_rad_s'], '.3g')} | "
                         f"{_fmt(m['phase_crossover_rad_s'], '.3g')} | "
                         f"{'stable' if r['closed_loop_stable'] else 'UNSTABLE'} |")
    lines.append("")
    lines += [f"- {r['controller']}: {r['how']}" for r in results]
    lines += [f"- {r['controller']}{' at ' + m['input'] if len(r['loops']) > 1 else ''}: {w}"
              for r in results for m in r["loops"] for w in m["words"]]
    lines += [f"- {r['controller']}: note: {n}" for r in results for n in r["notes"]]
    return "\n".join(lines) + "\n"


#: what each breaking point is, in words (panel titles)
POINT_WORDS = {"u1": "the collective thrust u1", "u2": "the roll torque u2",
               "u3": "the pitch torque u3", "u4": "the yaw torque u4"}
_SIGNAL_WORDS = {"pos": "position", "vel": "velocity", "att": "attitude", "rates": "rate"}


def point_words(p: str) -> str:
    """``u2`` -> "the roll torque u2", ``vel_x`` -> "the x velocity
    measurement", a loop file's input ``V`` -> "the input V"."""
    if p in POINT_WORDS:
        return POINT_WORDS[p]
    g, _, a = p.partition("_")
    if g not in _SIGNAL_WORDS:
        return f"the input {p}"
    return f"the {a} {_SIGNAL_WORDS[g]} measurement"


def bode_phase(resp, w, wgc: float | None = None) -> np.ndarray:
    """The unwrapped phase (deg), shifted by whole turns so that it lies in
    [-360, 0) at the gain crossover ``wgc`` (where the phase margin is
    read: PM = phase + 180, python-control's convention), or at the lowest
    frequency when the loop has no crossover: every controller's curve on
    the same branch."""
    ph = np.degrees(np.unwrap(np.angle(resp)))
    ref = float(np.interp(math.log(wgc), np.log(w), ph)) if wgc and math.isfinite(wgc) \
        else float(ph[0])
    return ph - 360.0 * math.floor(ref / 360.0) - 360.0


def _bode(path, results: list, points: list, title: str):
    """|L| and arg L of every controller at each breaking point (a panel
    each), with the gain margin (at the phase crossover: a bar from |L| up
    to 0 dB) and the phase margin (at the gain crossover: a bar from -180
    deg to arg L) marked as python-control's Bode plots mark them; a loop
    without gain (a dead zone) is named and not drawn."""
    from matplotlib import colormaps

    fig, axes = subplots(2, len(points), figsize=(max(6.0, 3.4 * len(points)), 5.6),
                         sharex=True, squeeze=False)
    cmap = colormaps["tab10"]
    colour = {r["controller"]: cmap(i % 10) for i, r in enumerate(results)}
    for j, p in enumerate(points):
        for r in results:
            at = [k for k, m in enumerate(r["loops"]) if m["input"] == p]
            if not at:
                continue
            L, m = r["L_all"][at[0]], r["loops"][at[0]]
            w_lo = min([1e-2] + [0.1 * x for x in m["gain_crossovers_rad_s"] if x > 0])
            w = np.logspace(np.log10(w_lo), np.log10(math.pi / L.dt) - 1e-3, 400)
            resp = _response(L, w)
            col, c = colour[r["controller"]], r["controller"]
            if not np.any(np.abs(resp) > 0):
                axes[0][j].plot([], [], color=col, label=f"{c} (no loop gain: not drawn)")
                continue
            mag = 20 * np.log10(np.abs(resp) + 1e-300)
            ph = bode_phase(resp, w, m["gain_crossover_rad_s"])
            gm, pm = m["gain_margin"], m["phase_margin_deg"]
            label = (f"{c}: GM {_fmt(20 * math.log10(gm), '.1f') if math.isfinite(gm) else 'inf'}"
                     f" dB, PM {_fmt(pm, '.0f')} deg")
            axes[0][j].semilogx(w, mag, color=col, label=label)
            axes[1][j].semilogx(w, ph, color=col)
            wgc, wpc = m["gain_crossover_rad_s"], m["phase_crossover_rad_s"]
            if math.isfinite(wgc) and w[0] <= wgc <= w[-1]:
                p_gc = float(np.interp(math.log(wgc), np.log(w), ph))
                axes[1][j].vlines(wgc, min(-180.0, p_gc), max(-180.0, p_gc), color=col, lw=2.0)
                axes[0][j].axvline(wgc, color=col, lw=0.6, ls=":")
            if math.isfinite(wpc) and w[0] <= wpc <= w[-1]:
                m_pc = float(np.interp(math.log(wpc), np.log(w), mag))
                axes[0][j].vlines(wpc, min(0.0, m_pc), max(0.0, m_pc), color=col, lw=2.0)
                axes[1][j].axvline(wpc, color=col, lw=0.6, ls=":")
        axes[0][j].set_title(f"loop broken at {point_words(p)}", fontsize=8)
        axes[0][j].axhline(0, color="k", lw=0.6)
        axes[1][j].axhline(-180, color="k", lw=0.6)
        axes[1][j].set_xlabel("frequency [rad/s]")
        axes[0][j].legend(fontsize=6, loc="lower left")
        for a in axes[:, j]:
            a.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("|L| [dB]")
    axes[1][0].set_ylabel("arg L [deg]")
    fig.suptitle(f"{title}: Bode plots of the loops; bars mark the gain margin (at the phase "
                 "crossover) and the phase margin (at the gain crossover)", fontsize=9)
    fig.tight_layout()
    save(fig, path)
