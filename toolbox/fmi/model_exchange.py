"""Model exchange inside the block: the FMU's continuous states integrated
over each macro step (Euler, RK4 or SUNDIALS CVode through FMPy), with time,
state and step events and the standard's event iteration. A mixin of
:class:`~toolbox.fmi.block.FmuBlock`.
"""
from __future__ import annotations

import math

import numpy as np

from toolbox import runtime
from toolbox.errors import FmuError, SimulationTerminated

__all__ = ["ModelExchange"]


def _abs_tolerances(cv) -> None:
    """Give CVode the absolute tolerances now in ``cv.abstol``."""
    from fmpy.sundials.cvode import CVodeSVtolerances

    CVodeSVtolerances(cv.cvode_mem, cv.reltol, cv.abstol)


class ModelExchange:
    """The model-exchange integrator of an FMU block (``interface="me"``)."""

    def _event_iteration(self, t: float) -> bool:
        """Event mode until no more discrete updates; True if the FMU asks
        to terminate. Leaves the FMU in event mode."""
        ad = self._adapter
        for _ in range(1000):
            needed, terminate, changed, next_time = ad.update_discrete_states()
            if terminate:
                return True
            self._next_event = next_time
            if not needed:
                return False
        raise FmuError(f"FMU '{self.path}': the event iteration at t = {t:g} s did not settle "
                       "in 1000 updates", path=self.path, call="event iteration")

    def _me_call(self, fn, name: str, p, n: int, t: float) -> None:
        """One model-exchange get or set of ``n`` values at ``p``; a status
        above warning is the block's :class:`FmuError`, at the solver's ``t``."""
        s = fn(self._adapter.c, p, n)
        if s > 1:
            self._fail(f"fmi{self.fmi_version}{name}", s, t)

    def _states(self, t: float) -> None:
        self._me_call(self._get_x, "GetContinuousStates", self._px, self._nx, t)

    def _derivatives_now(self, t: float) -> None:
        self._me_call(self._get_dx, self._dx_name, self._pdx, self._nx, t)

    def _indicators(self, t: float) -> None:
        """The event indicators into ``_z``; a NaN or infinite one is an error
        (no sign change could be seen in it: events would be missed)."""
        self._me_call(self._get_z, "GetEventIndicators", self._pz, self._nz, t)
        if not np.all(np.isfinite(self._z)):
            self._indicators_bad(t)

    def _indicators_bad(self, t: float) -> None:
        k = int(np.flatnonzero(~np.isfinite(self._z))[0])
        self._state = "failed"
        raise FmuError(f"FMU '{self.path}' (block '{self.name}'): fmi{self.fmi_version}"
                       f"GetEventIndicators gave {self._z[k]} for event indicator {k} at "
                       f"t = {t:g} s: a state event cannot be located in it",
                       path=self.path, call=f"fmi{self.fmi_version}GetEventIndicators",
                       status="non-finite value")

    def _derivatives(self, t, x):
        self._adapter.set_time(t)
        self._x[:] = x
        self._me_call(self._set_x, "SetContinuousStates", self._px, self._nx, t)
        self._derivatives_now(t)
        return self._dx.copy()

    def _new_cvode(self, t0: float):
        """SUNDIALS CVode (BDF, dense Newton; the solver FMPy ships and uses by
        default for model exchange) on this FMU: variable step and implicit,
        for stiff models. Relative tolerance ``rtol``, else the default
        experiment's, else 1e-6; absolute ``atol``, else the states' nominals
        times the relative one; the longest step ``max_step`` (none by
        default)."""
        from fmpy.sundials import CVodeSolver

        ad, nx, nz = self._adapter, self._nx, self._nz
        de = self.model_description.defaultExperiment
        opt = self.cvode_options
        rtol = opt["rtol"] or (float(de.tolerance) if de is not None and de.tolerance else 1e-6)
        atol = opt["atol"]
        max_step = opt["max_step"] or math.inf
        nominals = getattr(ad.dll, f"fmi{self.fmi_version}GetNominalsOfContinuousStates")

        class _Held:                  # the inputs are held over the step: set before it
            @staticmethod
            def apply(t):
                return None

        def checked(fn, name):
            def call(p, n):
                s = fn(ad.c, p, n)
                if s > 1:
                    self._fail(f"fmi{self.fmi_version}{name}", s, self._t)
            return call

        def indicators(p, n):
            checked(self._get_z, "GetEventIndicators")(p, n)
            z = np.ctypeslib.as_array(p, (n,))
            if not np.all(np.isfinite(z)):
                self._z[:] = z
                self._indicators_bad(self._t)

        class Guarded(CVodeSolver):
            """FMPy's solver whose callbacks never raise into ctypes (which
            prints the exception and carries on): the first exception of a
            callback (an FMU error, Ctrl-C) is kept, CVode is told to stop
            (a negative return), and the step raises it."""

            failure = None

            def __init__(self, *args, **kw):
                super().__init__(*args, **kw)
                # SUNDIALS' default handler prints each error on stderr; FMPy's own
                # (kept) records it, and the toolbox says it once, in its error
                import ctypes as ct

                from fmpy.sundials.libraries import sundials_core
                from fmpy.sundials.sundials_context import SUNContext_PushErrHandler

                clear = sundials_core.SUNContext_ClearErrHandlers
                clear.argtypes, clear.restype = [ct.c_void_p], ct.c_int
                clear(self.sunctx)
                SUNContext_PushErrHandler(self.sunctx, self.ehfun_, None)

            def _guard(self, call, *args):
                try:
                    return call(*args)
                except BaseException as exc:        # noqa: B902 (re-raised by step)
                    if self.failure is None:
                        self.failure = exc
                    return -1

            def f(self, t, y, ydot, user_data):
                return self._guard(super().f, t, y, ydot, user_data)

            resets = 0          # re-initialisations (the first start included)

            def reset(self, time):
                self.resets += 1
                super().reset(time)
                if atol is not None:        # FMPy's reset takes the nominals again
                    self.npabstol[:] = atol
                    _abs_tolerances(self)

            def g(self, t, y, gout, user_data):
                return self._guard(super().g, t, y, gout, user_data)

        solver = Guarded(nx, nz, checked(self._get_x, "GetContinuousStates"),
                       checked(self._set_x, "SetContinuousStates"),
                       checked(self._get_dx, self._dx_name), indicators,
                       checked(nominals, "GetNominalsOfContinuousStates"),
                       ad.set_time, _Held, t0, relativeTolerance=rtol, maxNumSteps=100_000,
                       maxStep=max_step)
        if atol is not None:
            solver.npabstol[:] = atol
            _abs_tolerances(solver)
        return solver

    def _integrate_cvode(self, t: float, t_end: float) -> None:
        """CVode from t to t_end (one communication step, the inputs held):
        re-initialised when an input has changed since the last step (its
        history no longer holds) and after every event, carried on
        otherwise; state events located by its root finding, time events
        stepped to exactly, step events from completedIntegratorStep."""
        ad = self._adapter
        cv = self._cvode
        now = [g.view.copy() for g in self._in]
        last = getattr(self, "_cv_inputs", None)
        # the communication points are t0 + k h: where CVode stopped and where this
        # step starts agree to rounding, which is no reason to start again
        if last is None or any(not np.array_equal(a, b) for a, b in zip(now, last)) or \
                self._cv_time is None or not math.isclose(self._cv_time, t, rel_tol=1e-12,
                                                          abs_tol=1e-14):
            cv.reset(t)
        self._cv_inputs = now
        tc = t
        while tc < t_end and not math.isclose(tc, t_end, rel_tol=1e-12, abs_tol=1e-14):
            tn, time_event = self._stop_at(t_end)
            try:
                with runtime.deferred():         # a signal in a callback: raised after the step
                    state_event, _, t_ret = cv.step(tc, tn)
            except RuntimeError as exc:          # CVode gave up (too stiff, non-finite)
                if cv.failure is not None:       # a callback's error (or an interrupt)
                    failure, cv.failure = cv.failure, None
                    raise failure from None
                raise FmuError(f"FMU '{self.path}' (block '{self.name}'): CVode failed at "
                               f"t = {tc:g} s: {exc}", path=self.path, call="CVode") from None
            ad.set_time(t_ret)
            tc = t_ret
            if self._after_step(tc, t_end, (time_event and math.isclose(tc, tn)) or state_event):
                cv.reset(tc)
        self._cv_time = tc

    def _integrate(self, t: float, t_end: float, resume=None) -> None:
        """From ``t`` to ``t_end`` with the fixed-step solver (or CVode).
        ``resume``: ``(tc, i, what)`` where the compiled loop stopped, after
        a step to ``tc`` in substep ``i`` at an event (``what``: 1 a time or
        state event, 2 a step event, 4 a terminate request): handled here as
        after that step, and the rest of the advance integrated here."""
        if self.solver == "cvode":
            return self._integrate_cvode(t, t_end)
        ad, c = self._adapter, self._adapter.c
        nx, nz = self._nx, self._nz
        h = (t_end - t) / self.substeps
        tc, first = t, 1
        if resume is not None:
            tc, first, what = resume
            if what & 4:
                self._end(tc, t_end)
            if self._handle_event(tc, bool(what & 3), t_end) and nz and self.solver == "rk4":
                self._indicators(tc)
        for i in range(first, self.substeps + 1):
            target = t_end if i == self.substeps else t + i * h
            while tc < target and not math.isclose(tc, target):
                tn, time_event = self._stop_at(target)
                if nx:
                    if self.solver == "euler":      # FMPy's ForwardEuler, call for call
                        self._states(tc)
                        self._derivatives_now(tc)
                        self._x += (tn - tc) * self._dx
                    else:
                        self._states(tc)
                        self._derivatives_now(tc)
                        x0, dt, k1 = self._x.copy(), tn - tc, self._dx.copy()
                        k2 = self._derivatives(tc + dt / 2, x0 + dt / 2 * k1)
                        k3 = self._derivatives(tc + dt / 2, x0 + dt / 2 * k2)
                        k4 = self._derivatives(tn, x0 + dt * k3)
                        self._x[:] = x0 + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                    s = self._set_x(c, self._px, nx)
                    if s > 1:
                        self._fail(f"fmi{self.fmi_version}SetContinuousStates", s, tn)
                state_event = False
                if nz:
                    self._zp[:] = self._z
                    self._indicators(tn)
                    zp, z = self._zp, self._z
                    state_event = bool(np.any(((zp < 0) & (z >= 0)) | ((zp > 0) & (z <= 0))))
                ad.set_time(tn)
                tc = tn
                if self._after_step(tn, t_end, time_event or state_event) and nz and \
                        self.solver == "rk4":
                    self._indicators(tn)

    def _stop_at(self, target: float) -> tuple[float, bool]:
        """Where the next integration step ends: ``target``, or the next time
        event before it; and whether that is the time event."""
        ne = self._next_event
        tn = ne if ne is not None and target > ne and not math.isclose(target, ne) else target
        return tn, ne is not None and math.isclose(tn, ne)

    def _after_step(self, t: float, t_end: float, event: bool) -> bool:
        """The end of an integration step at ``t``: completedIntegratorStep
        (which may ask for a step event), and the event iteration when an
        event (time, state or step) is due. True when one was handled."""
        if self._needs_completed:
            step_event, terminate = self._adapter.completed_step()
            if terminate:
                self._end(t, t_end)
            event = event or step_event
        return self._handle_event(t, event, t_end)

    def _handle_event(self, t: float, event: bool, t_end: float) -> bool:
        """The event iteration at ``t`` (in the advance to ``t_end``) when
        ``event``; whether it ran."""
        ad = self._adapter
        if event:
            ad.enter_event_mode()
            if self._event_iteration(t):
                self._end(t, t_end)
            ad.enter_continuous_time_mode()
        return event

    def _end(self, t: float, t_end: float):
        self._state = "terminated_by_fmu"
        raise SimulationTerminated(
            f"FMU '{self.path}' (block '{self.name}') asked to end the simulation at "
            f"t = {t:g} s (in its event update)", time=t,
            completed=math.isclose(t, t_end, rel_tol=1e-9, abs_tol=1e-12))
