"""The fixed-step co-simulation master.

The master integrates nothing: continuous blocks integrate themselves over
each macro step. At every communication point ``t_k = t0 + k h`` it

1. asks each block for its outputs, in the order of the built
   :class:`~toolbox.core.diagram.System`;
2. records every output;
3. advances each block from ``t_k`` to ``t_k + dt`` with its inputs held.

Coupling methods
----------------
``"gauss-seidel"`` (default)
    A block's inputs at ``t_k`` are its sources' outputs at ``t_k``: the
    outputs are evaluated along the feedthrough order, so direct feedthrough
    propagates within the step.
``"jacobi"``
    A block's inputs at ``t_k`` are its sources' outputs at ``t_{k-1}``:
    every connection lags exactly one step (as if all blocks ran in
    parallel). At ``t_0`` there is no earlier value, so the first step uses
    a Gauss-Seidel pass for consistent initial values.

Multi-rate
----------
A block with ``sample_period = m h`` (m a whole number) is evaluated and
advanced (by ``m h``) at the steps ``k`` that are multiples of ``m``; between
them its outputs hold their last value. Any other period is an error.

Stop time
---------
``stop_time - t0`` must be a whole number of steps (to within 1e-9 of a step);
otherwise the run is refused, so the last sample is always at ``stop_time``.

Early end
---------
A block may ask to end the run (:class:`~toolbox.errors.SimulationTerminated`,
an FMU's terminate request): the other blocks finish the step, the outputs at
its end are recorded when the asking block completed the step, and the run
ends with status ``"terminated"`` and the block's reason; it is not an error.

Errors
------
A block that raises, or produces NaN or inf on a float output, ends the run:
recorded signals are checked at every step (the error gives the exact time),
signals left out of ``record`` once every 512 steps;
the error names the block, the port and the time, and carries the
:class:`Result` up to the last good step as ``error.result``. All blocks are
stopped (FMU instances freed) whatever happens.
"""
from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from toolbox.core import schedule
from toolbox.core.diagram import Diagram, System
from toolbox.core.executors import CompiledSteps, PythonSteps, Run
from toolbox.core.result import Result
from toolbox.core.schedule import Advance, Evaluation, Schedule
from toolbox.errors import BlockError, ConfigurationError, PortError

__all__ = ["Master", "run_batch", "run_steps", "check_memory", "MAX_STEPS"]

#: a run longer than this is refused: it would not end in a session
MAX_STEPS = 10 ** 8

_CHUNK = 512  # steps between finiteness checks of the recorded signals


def run_steps(start: float, stop: float, step: float, substeps: int = 1, *,
              names=("stop time", "step", "substeps")) -> int:
    """The number of steps of a run from ``start`` to ``stop`` (s) at
    ``step`` (s), refusing a stop or step that is not a finite positive
    number, and a run of more than :data:`MAX_STEPS` steps (counting an
    integrator's ``substeps``), before anything runs. ``names`` label the
    three numbers in the errors (the options of a command line)."""
    from toolbox.errors import ToolboxError

    n_stop, n_step, n_sub = names
    for name, v in ((n_stop, stop), (n_step, step)):
        if not math.isfinite(v):
            raise ToolboxError(f"{name} {v!r} is not a finite number of seconds")
    if stop <= start:
        raise ToolboxError(f"{n_stop} {stop!r} must be after the start time {start!r} s")
    if step <= 0:
        raise ToolboxError(f"{n_step} {step!r} must be a positive number of seconds")
    n = (stop - start) / step
    if n > MAX_STEPS:
        raise ToolboxError(f"{n_stop} {stop:g} s with {n_step} {step:g} s is {n:.3g} steps, "
                           f"more than {MAX_STEPS:.0e}: shorten the run or take a larger step")
    if n * substeps > MAX_STEPS:
        raise ToolboxError(f"{n_sub} {substeps} with {n:.3g} steps is {n * substeps:.3g} "
                           f"integrator steps, more than {MAX_STEPS:.0e}: take fewer substeps "
                           "or a shorter run")
    return int(math.ceil(n - 1e-9))


def check_memory(steps: int, values: int) -> None:
    """Refuse a run whose recorded result (``values`` numbers per step,
    8 bytes each) would not fit in half the memory available now."""
    import os

    from toolbox.errors import ToolboxError

    need = (steps + 1) * (values + 1) * 8.0
    try:
        free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):      # not on this system
        return
    if need > 0.5 * free:
        raise ToolboxError(f"the run records {steps + 1:.3g} samples of {values} values, "
                           f"{need / 1e9:.3g} GB, more than half the memory available "
                           f"({free / 1e9:.3g} GB): shorten the run or take a larger step")


class Master:
    """Runs a diagram with a fixed communication step.

    Parameters
    ----------
    diagram : Diagram or System
        What to run; a Diagram is built (checked) here.
    step : float
        The communication step h, in s.
    method : {"gauss-seidel", "jacobi"}
        How outputs reach inputs within a step (see the module notes).
    t0 : float
        Start time in s.
    fuse : bool or None
        Run the CasADi blocks as compiled loops (:mod:`toolbox.core.fusion`):
        True always, False never; None (the default, or ``TOOLBOX_FUSE=1`` /
        ``0`` to force) when the compiled code is cached on this machine or
        the same loop ran before on it (a loop run once does not wait for the
        compiler; the second run compiles it). Results are the same either
        way.
    algebraic : None, str, dict or toolbox.core.algebraic.Settings
        None (the default) refuses an algebraic loop (a cycle of
        direct-feedthrough connections) with an error that names it;
        ``"newton"`` or ``"fixed-point"``, or a dict of ``method``,
        ``tolerance``, ``max_iterations`` and ``relaxation``, solves each such
        loop at every step (:mod:`toolbox.core.algebraic`; Gauss-Seidel
        only). ``result.meta["algebraic_iterations"]`` counts the iterations.
    """

    def __init__(self, diagram: Diagram | System, step: float, *,
                 method: str = "gauss-seidel", t0: float = 0.0, fuse: bool | None = None,
                 algebraic=None):
        if method not in ("gauss-seidel", "jacobi"):
            raise ConfigurationError(f"method {method!r} is not one of 'gauss-seidel', 'jacobi'")
        from toolbox.core import algebraic as alg

        self.algebraic = alg.settings(algebraic)
        if self.algebraic is not None and method != "gauss-seidel":
            raise ConfigurationError("algebraic loops are solved with method 'gauss-seidel' "
                                     "only: under 'jacobi' every connection lags a step, so no "
                                     "loop is algebraic")
        self.system, self._ratios = schedule.runnable(diagram, step, self.algebraic is not None)
        self.step = float(step)
        self.method = method
        self.t0 = float(t0)
        import os

        env = os.environ.get("TOOLBOX_FUSE", "auto")
        self.fuse = {"0": False, "1": True}.get(env, "auto") if fuse is None else bool(fuse)
        self._fused: Any = None   # the fused loop, False when it does not fuse, or NotYet
        self._runs = 0

    # ------------------------------------------------------------------ plan
    def _plan(self) -> Schedule:
        """The run's :class:`~toolbox.core.schedule.Schedule`: the signal
        slots, the evaluations and the advances (the fused group's segments
        and advance in place of its members)."""
        sch = schedule.build(self.system, self._ratios, self.step, self.t0, self.algebraic)
        group = self._group_fusion()
        if group is not None:
            sch.evaluations, sch.advances = self._fused_plan(group, sch.index, sch.evaluations,
                                                             sch.advances)
        return sch

    def _inner_steps(self, n_steps: int):
        """``(group, R)`` when the fused group alone is evaluated at the steps
        between multiples of ``R`` (every other block's period a multiple of
        ``R`` > 1, the group's 1, ``n_steps`` a multiple of ``R``); else
        ``(None, 0)``."""
        group = self._group_fusion()
        if group is None or group.ratio != 1:
            return None, 0
        others = [self._ratios[q] for q in self.system.blocks if q not in set(group.members)]
        R = math.gcd(*others) if others else 0
        if R < 2 or n_steps % R:
            return None, 0
        if getattr(group, "R", None) != R:
            group.build_inner(R)
        return group, R

    def _group_fusion(self):
        """The fused group of this diagram's CasADi blocks when the diagram
        does not fuse whole (:class:`toolbox.core.fused_group.FusedGroup`)."""
        if not self.fuse or self.method != "gauss-seidel" or self.system.loops:
            return None
        from toolbox.core import fused_group
        from toolbox.core.compile_cache import NotYet

        # asked once per run: under "auto" a group met for the first time runs
        # block by block this run and is compiled when the diagram runs again
        if getattr(self, "_group", None) in (None, NotYet) and \
                getattr(self, "_group_run", None) != self._runs:
            self._group_run = self._runs
            when = "auto" if self.fuse == "auto" else "always"
            self._group = fused_group.group(self.system, self._ratios, self.step, when) or False
        return self._group if isinstance(self._group, fused_group.FusedGroup) else None

    def _fused_plan(self, group, index, evals, advances):
        """The plans with the group's blocks replaced by its segments (one
        compiled call for each run of consecutive group events) and its one
        advance."""
        members = set(group.members)
        b_group = len(self.system.blocks)          # its own slot for last_u
        out, k = [], 0
        for entry in evals:
            if entry[0] not in members:
                out.append(entry)
                continue
            if out and out[-1][0] == group.name:   # the same run of group events
                continue
            ins, outs = group.specs[k]
            out.append(Evaluation(group.name, group, group.ratio,
                                  tuple((i, index[i]) for i in ins),
                                  tuple((o, index[o]) for o in outs), group.segment(k), b_group))
            k += 1
        adv = [a for a in advances if a[0] not in members]
        adv.append(Advance(group.name, group, group.ratio,
                           tuple((i, index[i]) for i in group.advance_inputs), False, b_group))
        return out, adv

    # ------------------------------------------------------------------- run
    def run(self, stop_time: float, *, record: Iterable[str] | None = None,
            stop_when: Callable[[float, Mapping[str, Any]], bool] | None = None,
            progress=False) -> Result:
        """Run from ``t0`` to ``stop_time`` (s) and return the :class:`Result`.

        Parameters
        ----------
        stop_time : float
            ``t0`` plus a whole number of steps.
        record : iterable of str, optional
            Signal paths (``"plant.pos"``) to keep; all outputs by default.
        stop_when : callable, optional
            ``stop_when(t, values) -> bool``, called after the outputs at each
            communication point; ``values["plant.pos"]`` is the current value.
            True ends the run with status ``"stopped"``. The fused loop asks
            ``stop_when.columns(times, values)`` instead, where the callable
            has it: the same question of many steps at once (``times`` of
            shape ``(n,)``, ``values[name]`` of shape ``(n, *port shape)``),
            answered with the first step's index at which it is True, or None.
        progress : bool or callable
            ``True``: a progress bar on stderr when it is a terminal; a
            callable: ``progress(steps_done, n_steps)`` once per chunk
            (:mod:`toolbox.progress`).

        Which executor steps the run (:mod:`toolbox.core.executors`): the
        fused loop when the whole diagram fuses, else the compiled loop when
        it takes the diagram's blocks, else (or from where the compiled loop
        hands the run back) the Python loop; ``Result.meta["executor"]``
        says which.
        """
        n_steps = self._n_steps(stop_time)
        self._guard(n_steps, record)
        self._runs += 1
        fused = self._fused_loop(n_steps, stop_when)
        if fused is not None:
            return self._run_fused(fused, n_steps, record, progress, stop_when)
        schedule = self._plan()
        group, R = self._inner_steps(n_steps)
        chunk = max(1, min(_CHUNK, n_steps + 1))
        if group is not None and chunk > R:      # a run of inner steps never crosses a chunk
            chunk -= chunk % R
        run = Run(schedule, n_steps, jacobi=self.method == "jacobi", record=record,
                  stop_when=stop_when, progress=progress, chunk=chunk, group=group, R=R,
                  meta={"step": self.step, "method": self.method, "t0": self.t0,
                        "blocks": list(self.system.blocks)},
                  blocks=self.system.blocks, block_error=self._block_error)
        label = "python" if self._group_fusion() is None else "python, fused group"
        executors: list[PythonSteps | CompiledSteps] = [PythonSteps(label)]
        if self.fuse and stop_when is None:
            executors.insert(0, CompiledSteps(self._compiled_loop))
        return run.execute(executors)

    def _guard(self, n_steps: int, record) -> None:
        """Refuse, before anything runs, a run of more than :data:`MAX_STEPS`
        steps or one whose record would not fit in memory (every run, not
        only ``fmu simulate``'s: a loop or requirement file can ask for
        ``duration = 1e300``)."""
        if n_steps > MAX_STEPS:
            raise ConfigurationError(
                f"a run of {n_steps:.3g} steps ({n_steps * self.step:g} s at {self.step:g} s) "
                f"is more than {MAX_STEPS:.0e}: it would not end; shorten it or take a "
                "larger step")
        known = self.system.signals()
        names = known if record is None else [r for r in record if r in known]
        check_memory(n_steps, sum(max(1, known[n].size) for n in names))

    def _n_steps(self, stop_time: float) -> int:
        """The whole number of steps to ``stop_time`` (s), or the error."""
        try:
            n_steps = (float(stop_time) - self.t0) / self.step
        except (OverflowError, TypeError, ValueError):
            n_steps = math.nan
        if not math.isfinite(n_steps) or n_steps < 0:
            raise ConfigurationError(f"stop_time {stop_time!r} s is not a finite time after "
                                     f"the start t0 = {self.t0:g} s")
        if abs(n_steps - round(n_steps)) > 1e-9 * max(1.0, n_steps):
            raise ConfigurationError(
                f"stop_time {stop_time!r} s is not t0 + a whole number of steps of "
                f"{self.step:g} s: use {self.t0 + math.ceil(n_steps) * self.step:.10g} s or "
                "another step")
        return int(round(n_steps))

    def _run_fused(self, fused, n_steps: int, record, progress, stop_when) -> Result:
        """The run as the fused loop of the whole diagram."""
        if record is not None:
            known = self.system.signals()
            for r in record:
                if r not in known:
                    raise PortError(f"cannot record '{r}': no such output; outputs: "
                                    f"{', '.join(known)}")
        wall = _time.perf_counter()
        res = fused.run(n_steps, t0=self.t0, record=record, method=self.method,
                        progress=progress, stop_when=stop_when)
        res.meta["wall_time"] = _time.perf_counter() - wall
        res.meta["executor"] = "fused loop"
        return res

    def fuses(self, n_steps: int) -> bool:
        """Whether a run of ``n_steps`` can be one fused loop
        (:mod:`toolbox.core.fusion`): every block fusable, Gauss-Seidel, no
        algebraic loop, a whole number of super-steps."""
        from toolbox.core import fusion  # casadi, loaded only when a run may fuse

        return self.method == "gauss-seidel" and not self.system.loops and \
            n_steps % schedule.superstep(self._ratios) == 0 and fusion.can_fuse(self.system)

    def _fused_loop(self, n_steps: int, stop_when):
        """The fused loop of this diagram (:mod:`toolbox.core.fused_loop`) when it
        can run this one: every block fusable, Gauss-Seidel, a whole number
        of super-steps (with ``stop_when``, once its stopping functions are
        compiled: under "auto" from the second such run on the machine)."""
        if not self.fuse or not self.fuses(n_steps):
            return None
        from toolbox.core import fused_loop
        from toolbox.core.compile_cache import NotYet

        states = stop_when is not None
        if self._fused is None or self._fused is NotYet:
            when = "auto" if self.fuse == "auto" else "always"
            self._fused = fused_loop.fuse(self.system, self.step, self._ratios, when,
                                          states) or False
        if self._fused is False or self._fused is NotYet:
            return None
        try:
            self._fused.prepare(states)
        except NotYet:
            return None
        return self._fused

    def _compiled_loop(self, schedule, buf_items):
        """The compiled executor of a diagram of FMUs and a fused group
        (:mod:`toolbox.core.compiled`) for this run, or None: a block it does
        not take, or under "auto" the first time on this machine (the runtime
        is built when a diagram runs again). Made after the blocks started."""
        from toolbox.core import compiled
        from toolbox.core.compile_cache import NotYet

        group = self._group_fusion()
        if not compiled.eligible(self.system, group) or any(
                e.kind == "loop" and e.block.directional for e in schedule.evaluations):
            return None              # a loop on the blocks' own derivatives: Python's
        try:
            loop = compiled.FmuLoop(schedule, self.method == "jacobi", group,
                                    "auto" if self.fuse == "auto" else "always")
        except NotYet:
            return None
        loop.record_into(buf_items)
        return loop

    def _block_error(self, where, k, exc, partial):
        q, phase = where
        t = self.t0 + k * self.step
        blk = self.system.blocks.get(q)
        detail = f"{type(exc).__name__}: {exc}"
        if isinstance(exc, KeyError) and blk is not None and phase == "output":
            detail = (f"its _output did not return output {exc}; it must return every "
                      f"output: {', '.join(p.name for p in blk.outputs)}")
        elif isinstance(exc, (ValueError, TypeError)) and "broadcast" in str(exc):
            detail = f"an output has the wrong shape ({exc})"
        msg = f"block '{q}' failed in {phase} at t = {t:g} s: {detail}"
        err = BlockError(msg, block=q, time=t)
        err.result = partial("error", msg)
        return err


def run_batch(build, settings, stop: float, step: float, *, threads: int = 2,
              record=None, method: str = "gauss-seidel") -> list:
    """Many runs of one diagram with different parameters, on ``threads``
    threads: ``build()`` makes the diagram (its FMUs instantiated once per
    thread: one instance each, from its own extracted copy), ``settings`` is
    a list of ``{"block.parameter": value}``, one per run. Each run is a
    :meth:`Master.run` to ``stop`` (s) at ``step`` (s), on the compiled
    executor where the diagram allows (it releases the GIL for a chunk of
    steps, so the threads run side by side). Returns the results in the
    order of ``settings``; a run that fails returns its error (with its
    partial ``result``) in its place."""
    from concurrent.futures import ThreadPoolExecutor

    from toolbox.errors import ToolboxError

    settings = list(settings)
    out: list = [None] * len(settings)
    shares = [list(range(i, len(settings), max(1, threads))) for i in range(max(1, threads))]

    def work(share):
        if not share:
            return
        d = build()
        system = d.build() if hasattr(d, "build") else d
        m = Master(system, step, method=method, fuse=True)
        try:
            for i in share:
                for path, value in settings[i].items():
                    q, name = path.split(".", 1)
                    system.blocks[q].set_param(name, value)
                try:
                    out[i] = m.run(stop, record=record)
                except ToolboxError as exc:
                    out[i] = exc
        finally:
            for blk in system.blocks.values():
                close = getattr(blk, "close", None)
                if close is not None:
                    close()

    with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
        list(pool.map(work, shares))
    return out
