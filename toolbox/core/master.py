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
from collections.abc import Mapping
from typing import Any, Callable, Iterable

import numpy as np

from toolbox.core.diagram import Diagram, System
from toolbox.core.recorder import Recorder
from toolbox.core.result import Result
from toolbox.core.schedule import Advance, Evaluation, Schedule
from toolbox.errors import (BlockError, ConfigurationError, PortError,
                            SimulationTerminated, ToolboxError)
from toolbox.progress import progress_bar
from toolbox.runtime import checkpoint

__all__ = ["Master", "run_steps", "check_memory", "MAX_STEPS"]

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


class _Values(Mapping):
    """Read-only view of the current signal values, for ``stop_when``."""

    def __init__(self, index: dict[str, int], vals: list):
        self._index, self._vals = index, vals

    def __getitem__(self, key):
        try:
            return self._vals[self._index[key]]
        except KeyError:
            raise KeyError(f"no signal '{key}'; signals: {', '.join(self._index)}") from None

    def __iter__(self):
        return iter(self._index)

    def __len__(self):
        return len(self._index)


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
    """

    def __init__(self, diagram: Diagram | System, step: float, *,
                 method: str = "gauss-seidel", t0: float = 0.0, fuse: bool | None = None):
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise ConfigurationError(f"step {step!r} must be a positive number of seconds")
        if method not in ("gauss-seidel", "jacobi"):
            raise ConfigurationError(f"method {method!r} is not one of 'gauss-seidel', 'jacobi'")
        self.system = diagram.build() if isinstance(diagram, Diagram) else diagram
        missing = [n for n in self.system.exposed_in if self.system.exposed_defaults.get(n) is None]
        if missing:
            raise ConfigurationError(
                f"diagram '{self.system.name}' has exposed inputs without defaults "
                f"({', '.join(missing)}): the master has nothing to feed them; connect them "
                "inside the diagram or give them a default")
        self.step = float(step)
        self.method = method
        self.t0 = float(t0)
        import os

        env = os.environ.get("TOOLBOX_FUSE", "auto")
        self.fuse = {"0": False, "1": True}.get(env, "auto") if fuse is None else bool(fuse)
        self._fused = None
        self._runs = 0
        self._ratios = {}
        for q, blk in self.system.blocks.items():
            if blk.sample_period is None:
                self._ratios[q] = 1
                continue
            m = blk.sample_period / self.step
            if abs(m - round(m)) > 1e-9 * max(1.0, m) or round(m) < 1:
                raise ConfigurationError(
                    f"block '{q}' has sample_period {blk.sample_period:g} s, which is not a "
                    f"whole multiple of the master step {self.step:g} s: choose a step that "
                    "divides every sample period")
            self._ratios[q] = int(round(m))

    # ------------------------------------------------------------------ plan
    def _plan(self) -> Schedule:
        """The run's :class:`~toolbox.core.schedule.Schedule`: the signal
        slots, the evaluations and the advances (the fused group's segments
        and advance in place of its members)."""
        sys_ = self.system
        index: dict[str, int] = {}
        ports = {}
        for q, blk in sys_.blocks.items():
            for p in blk.outputs:
                index[f"{q}.{p.name}"] = len(index)
                ports[f"{q}.{p.name}"] = p
        # every slot starts at zero of its port's type, so that an early
        # ("free") evaluation of a block can read its not-yet-computed inputs
        vals: list[Any] = [p.coerce(np.zeros(p.shape)) for p in ports.values()]
        exposed = sys_.exposed_defaults_by_input()
        inputs = {}
        for q, blk in sys_.blocks.items():
            ins = []
            for p in blk.inputs:
                path = f"{q}.{p.name}"
                if path in sys_.wires:
                    ins.append((p.name, index[sys_.wires[path]]))
                else:  # a constant slot with the default value
                    vals.append(p.coerce(exposed[path]) if path in exposed else p.default)
                    ins.append((p.name, len(vals) - 1))
            inputs[q] = tuple(ins)
        evals = []
        slot_of = {q: b for b, q in enumerate(sys_.blocks)}
        for q, kind in sys_.events:
            blk = sys_.blocks[q]
            outs = tuple((p.name, index[f"{q}.{p.name}"]) for p in blk.outputs
                         if kind == "all" or not blk.depends_on(p.name))
            fn = blk._output if kind == "all" else blk._output_free
            evals.append(Evaluation(q, blk, self._ratios[q], inputs[q], outs, fn, slot_of[q]))
        # a block whose every input is final before its last evaluation can be
        # advanced with the very inputs that evaluation got (Gauss-Seidel; with
        # Jacobi they are the previous step's anyway)
        final = sys_.final_at_last_event()
        advances = [Advance(q, blk, self._ratios[q], inputs[q], q in final, slot_of[q])
                    for q, blk in sys_.blocks.items()]
        group = self._group_fusion()
        if group is not None:
            evals, advances = self._fused_plan(group, index, evals, advances)
        return Schedule(self.step, self.t0, index, ports, vals, evals, advances)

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
        does not fuse whole (:class:`toolbox.core.fusion.FusedGroup`)."""
        if not self.fuse or self.method != "gauss-seidel":
            return None
        from toolbox.core import fusion

        # asked once per run: under "auto" a group met for the first time runs
        # block by block this run and is compiled when the diagram runs again
        if getattr(self, "_group", None) in (None, fusion.NotYet) and \
                getattr(self, "_group_run", None) != self._runs:
            self._group_run = self._runs
            when = "auto" if self.fuse == "auto" else "always"
            self._group = fusion.group(self.system, self._ratios, self.step, when) or False
        return self._group if isinstance(self._group, fusion.FusedGroup) else None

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
            True ends the run with status ``"stopped"``.
        progress : bool or callable
            ``True``: a progress bar on stderr when it is a terminal; a
            callable: ``progress(steps_done, n_steps)`` once per chunk
            (:mod:`toolbox.progress`).
        """
        n_steps = (float(stop_time) - self.t0) / self.step
        if not math.isfinite(n_steps) or n_steps < 0 or \
                abs(n_steps - round(n_steps)) > 1e-9 * max(1.0, n_steps):
            raise ConfigurationError(
                f"stop_time {stop_time!r} s is not t0 + a whole number of steps of "
                f"{self.step:g} s: use {self.t0 + math.ceil(n_steps) * self.step:.10g} s or "
                "another step")
        n_steps = int(round(n_steps))
        self._runs += 1
        fused = self._fused_loop(n_steps, stop_when)
        if fused is not None:
            if record is not None:
                known = self.system.signals()
                for r in record:
                    if r not in known:
                        raise PortError(f"cannot record '{r}': no such output; outputs: "
                                        f"{', '.join(known)}")
            wall = _time.perf_counter()
            res = fused.run(n_steps, t0=self.t0, record=record, method=self.method,
                            progress=progress)
            res.meta["wall_time"] = _time.perf_counter() - wall
            res.meta["executor"] = "fused loop"
            return res
        schedule = self._plan()
        index, vals = schedule.index, schedule.values
        plan, advances = schedule.evaluations, schedule.advances
        group, R = self._inner_steps(n_steps)
        chunk = max(1, min(_CHUNK, n_steps + 1))
        if group is not None and chunk > R:      # a run of inner steps never crosses a chunk
            chunk -= chunk % R
        rec = Recorder(schedule, record, chunk, {"step": self.step, "method": self.method,
                                                 "t0": self.t0,
                                                 "blocks": list(self.system.blocks)})
        buf_items = rec.items

        bar = progress_bar(n_steps, progress, "step") if progress else None

        h, t0 = self.step, self.t0
        jacobi = self.method == "jacobi"
        j = 0               # row in the chunk
        k = 0
        status, reason = "finished", f"reached stop_time {t0 + n_steps * h:g} s"
        where = ("", "start")
        prev = None
        ending = None       # a SimulationTerminated raised by a block's advance
        values_view = _Values(index, vals)

        def chunk_done(steps: int) -> None:
            """A full chunk: checked and stored; the row index starts again."""
            nonlocal j
            bad = rec.flush(chunk, vals)
            j = 0
            if bad is not None:
                raise rec.error(bad)
            if bar is not None:
                bar.update(steps)
            checkpoint()          # a Ctrl-C a library dropped ends the run here

        def nonfinite_first(exc) -> None:
            """A non-finite value in the rows not yet checked is the error to
            report: it came first."""
            bad = rec.flush(j, vals) if j else None
            if bad is not None:
                raise rec.error(bad, exc) from exc

        wall = _time.perf_counter()
        rec.meta["executor"] = "python, fused group" if self._group_fusion() is not None \
            else "python"
        started = []
        last_u: list = [None] * (len(self.system.blocks) + 1)
        if group is not None:
            g_out = [(index[o], r0, r1, s) for o, r0, r1, s in group.inner_outputs]
            g_in = [index[i] for i in group.inner_inputs]
            rows_of = {i: (r0, r1) for i, r0, r1, _ in g_out}
            rec_group = [(b, *rows_of[i]) for i, b in buf_items if i in rows_of]
            rec_held = [(i, b) for i, b in buf_items if i not in rows_of]
        def advance(entries, t, src, fresh=False):
            """The advances of step k (``entries``: a tail of ``advances``);
            the first terminate request they raise, or None. ``fresh``: the
            inputs read from ``src`` for every block (after the compiled loop,
            which keeps no ``last_u``: a final input still holds the value
            its block's evaluation read, and with Jacobi ``src`` is the start
            of the step)."""
            nonlocal where
            first = None
            for q, blk, m, ins, final, b in entries:
                if k % m:
                    continue
                where = (q, "advance")
                try:
                    blk._advance(t, m * h, last_u[b] if (final or jacobi) and not fresh else
                                 {n: src[i] for n, i in ins})
                except SimulationTerminated as exc:
                    first = first or exc
            return first

        try:
            for q, blk, *_ in advances:
                where = (q, "start")
                blk._start(t0)
                started.append(blk)
            comp = self._compiled_loop(schedule, buf_items, stop_when)
            if comp is not None:
                rec.meta["executor"] = "compiled"
            done_in_c = False
            while comp is not None:
                # whole chunks of steps in C (toolbox.core.compiled); a status it
                # does not pass over comes back here, to the block, and the run
                # goes on in Python from there
                k_in = k
                k, n, event = comp.run(vals, k, j, min(chunk - j, n_steps - k + 1), n_steps)
                j += n
                finished = event is None and k_in + n - 1 == n_steps
                if j == chunk:
                    chunk_done(chunk if not finished else 0)
                if finished:
                    comp.hand_over(advances, k, "output", -1)
                    done_in_c = True
                    break
                if event is None:
                    continue
                q, phase, call, a = comp.where[event[0]]
                start = comp.start_values() if (jacobi and k > 0) else vals
                comp.hand_over(advances, k, phase, a)
                comp = None
                t = t0 + k * h
                where = (q, phase)
                blk = self.system.blocks.get(q)
                if blk is None:          # the fused group's generated code (memory only)
                    raise BlockError(f"the compiled function '{call}' of the fused group "
                                     f"'{q}' failed at t = {t:g} s", block=q, time=t)
                try:                     # the block says it as its Python loop would
                    blk._native_status(call, event[1], t, advances[a][2] * h if a >= 0 else h)
                except SimulationTerminated as exc:
                    ending = exc
                ending = advance(advances[a + 1:], t, start, fresh=True) or ending
                if ending is not None and not ending.completed:
                    status, reason = "terminated", str(ending)
                    done_in_c = True
                    break
                k += 1
            while not done_in_c:
                t = t0 + k * h
                if jacobi and k > 0:
                    prev = list(vals)
                src = prev if (jacobi and k > 0) else vals
                for q, blk, m, ins, outs, fn, b in plan:
                    if k % m:
                        continue
                    where = (q, "output")
                    u_now = {n: src[i] for n, i in ins}
                    last_u[b] = u_now
                    y = fn(t, u_now)
                    if k == 0:  # names, shapes and values checked once in full
                        y = blk._check_outputs(y, t) if len(outs) == len(blk.outputs) else y
                    for n, i in outs:
                        vals[i] = y[n]
                for i, b in buf_items:
                    b[j] = vals[i]
                j += 1
                if j == chunk:
                    chunk_done(chunk if k < n_steps else 0)
                if ending is not None:     # a block asked to end; its last step completed
                    status, reason = "terminated", str(ending)
                    break
                if stop_when is not None and stop_when(t, values_view):
                    status, reason = "stopped", f"stop_when returned True at t = {t:g} s"
                    break
                if k == n_steps:
                    break
                ending = advance(advances, t, src) or ending
                if ending is not None and not ending.completed:
                    status, reason = "terminated", str(ending)
                    break
                k += 1
                if group is not None and k % R:
                    # the R - 1 steps at which only the fused group is evaluated: one
                    # compiled call; the recorded rows written at once
                    where = (group.name, "output")
                    xs, ys = group.inner(t0, k, [vals[i] for i in g_in])
                    n_in = R - 1
                    for b, r0, r1 in rec_group:
                        b[j:j + n_in] = ys[r0:r1].T.reshape((n_in, *b.shape[1:]))
                    for i, b in rec_held:
                        b[j:j + n_in] = vals[i]
                    last = n_in - 1
                    if stop_when is not None:
                        for r in range(n_in):
                            for i, r0, r1, scalar in g_out:
                                vals[i] = float(ys[r0, r]) if scalar else ys[r0:r1, r]
                            if stop_when(t0 + (k + r) * h, values_view):
                                status = "stopped"
                                reason = f"stop_when returned True at t = {t0 + (k + r) * h:g} s"
                                last = r
                                break
                    for i, r0, r1, scalar in g_out:      # the values the next step reads
                        vals[i] = float(ys[r0, last]) if scalar else ys[r0:r1, last].copy()
                    j += last + 1
                    if j == chunk:
                        chunk_done(chunk)
                    if last < n_in - 1 or status == "stopped":
                        if last:         # the group's state where the run ends
                            group.x[:] = xs[:, last - 1]
                        break
                    group.x[:] = xs[:, -1]
                    k += n_in
            bad = rec.flush(j, vals)
            j = 0
            if bad is not None:
                raise rec.error(bad)
            if bar is not None and k > bar.done:      # the last, partial chunk
                bar.update(k - bar.done)
        except ToolboxError as exc:
            if exc.result is not None:  # already ours
                raise
            nonfinite_first(exc)
            t = t0 + k * h
            exc.block = exc.block or where[0]
            exc.time = t if exc.time is None else exc.time
            exc.result = rec.result("error", f"{type(exc).__name__} in block '{where[0]}' "
                                             f"({where[1]}) at t = {t:g} s: {exc}")
            raise
        except Exception as exc:        # a wrong output dict names the port (_block_error)
            nonfinite_first(exc)
            raise self._block_error(where, k, exc, rec.result) from exc
        finally:
            if bar is not None:
                bar.close()
            for blk in started:
                try:
                    blk._stop()
                except Exception:  # stopping must not hide the first error
                    pass
        res = rec.result(status, reason)
        res.meta["wall_time"] = _time.perf_counter() - wall
        return res

    def _fused_loop(self, n_steps: int, stop_when):
        """The fused loop of this diagram (:mod:`toolbox.core.fusion`) when it
        can run this one: every block fusable, Gauss-Seidel, no
        ``stop_when``, a whole number of super-steps."""
        if not self.fuse or stop_when is not None or self.method != "gauss-seidel":
            return None
        from toolbox.core import fusion

        if self._fused is None or self._fused is fusion.NotYet:
            when = "auto" if self.fuse == "auto" else "always"
            self._fused = fusion.fuse(self.system, self.step, self._ratios, when) or False
        if self._fused is False or self._fused is fusion.NotYet or n_steps % self._fused.M:
            return None
        return self._fused

    def _compiled_loop(self, schedule, buf_items, stop_when):
        """The compiled executor of a diagram of FMUs and a fused group
        (:mod:`toolbox.core.compiled`) for this run, or None: with ``fuse``
        False, a ``stop_when``, a block it does not take, or under "auto" the
        first time on this machine (the runtime is built when a diagram runs
        again)."""
        if not self.fuse or stop_when is not None:
            return None
        from toolbox.core import compiled, fusion

        group = self._group_fusion()
        if not compiled.eligible(self.system, group):
            return None
        try:
            loop = compiled.FmuLoop(schedule, self.method == "jacobi", group,
                                    "auto" if self.fuse == "auto" else "always")
        except fusion.NotYet:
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
