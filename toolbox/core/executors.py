"""The master's executors: the loops that step one :class:`~toolbox.core.schedule.Schedule`.

A :class:`Run` holds what every executor shares: the schedule and its
slots, the :class:`~toolbox.core.recorder.Recorder` and the row of its
chunk, the step ``k``, where the run is (block and phase), the inputs each
block's last evaluation read, and how the run ends. It starts the blocks,
hands the run to its executors in turn, and makes the result or the error
(with the partial result), stopping every block whatever happens.

An executor is a callable ``executor(run) -> bool``: it steps the run from
``run.k`` and returns True when the run is over, False to hand it to the
next executor at ``run.k`` (the compiled loop does so at a status it does
not pass over, or at once when it cannot run the diagram). The Python loop
(:class:`PythonSteps`) always finishes the run.
"""
from __future__ import annotations

import time as _time
from collections.abc import Mapping

from toolbox.core.recorder import Recorder
from toolbox.errors import BlockError, SimulationTerminated, ToolboxError
from toolbox.progress import progress_bar
from toolbox.runtime import checkpoint

__all__ = ["Run", "PythonSteps", "CompiledSteps"]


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


class Run:
    """One run of ``n_steps`` steps of ``schedule`` (see the module docs).

    ``jacobi``: the coupling; ``record``, ``stop_when`` and ``progress`` as
    :meth:`toolbox.core.Master.run` takes them; ``chunk``: the recorder's
    rows; ``group``/``R``: the fused group evaluated alone at the steps
    between multiples of ``R`` (or None, 0); ``meta``: what the result's
    ``meta`` starts with; ``block_error(where, k, exc, partial)``: the
    error of a block's unexpected exception."""

    def __init__(self, schedule, n_steps: int, *, jacobi: bool, record, stop_when, progress,
                 chunk: int, group, R: int, meta: dict, blocks: Mapping, block_error):
        self.schedule, self.n_steps, self.jacobi = schedule, n_steps, jacobi
        self.vals = schedule.values
        self.stop_when, self.group, self.R = stop_when, group, R
        self.blocks, self._block_error = blocks, block_error
        self.chunk = chunk
        self.rec = Recorder(schedule, record, chunk, meta)
        self.bar = progress_bar(n_steps, progress, "step") if progress else None
        self.values_view = _Values(schedule.index, self.vals)
        self.k = 0                  # the step
        self.j = 0                  # the row in the chunk
        self.where = ("", "start")  # block and phase, for the errors
        self.status = "finished"
        self.reason = f"reached stop_time {schedule.t(n_steps):g} s"
        self.ending: SimulationTerminated | None = None   # a SimulationTerminated a block's advance raised
        self.last_u: list = [None] * (len(blocks) + 1)
        self.solvers = [e.block for e in schedule.evaluations if e.kind == "loop"]
        for solver in self.solvers:      # an algebraic loop's passes write this run's slots
            solver.bind(self)

    # ------------------------------------------------------------ shared
    def end(self, status: str, reason: str) -> bool:
        self.status, self.reason = status, reason
        return True

    def rows_written(self, n: int) -> None:
        """``n`` more rows of the chunk written; a full chunk is checked and
        stored, and its row index starts again."""
        self.j += n
        if self.j < self.chunk:
            return
        bad = self.rec.flush(self.chunk, self.vals)
        self.j = 0
        if bad is not None:
            raise self.rec.error(bad)
        if self.bar is not None:
            self.bar.update(min(self.chunk, self.n_steps - self.bar.done))
        checkpoint()              # a Ctrl-C a library dropped ends the run here

    def advance(self, entries, t: float, src: list, fresh: bool = False):
        """The advances of step k (``entries``: a tail of the schedule's);
        the first terminate request they raise, or None. ``fresh``: the
        inputs read from ``src`` for every block (after the compiled loop,
        which keeps no ``last_u``: a final input still holds the value its
        block's evaluation read, and with Jacobi ``src`` is the start of the
        step)."""
        first = None
        k, h, last_u = self.k, self.schedule.h, self.last_u
        reuse = not fresh
        for q, blk, m, ins, final, b in entries:
            if k % m:
                continue
            self.where = (q, "advance")
            try:
                blk._advance(t, m * h, last_u[b] if (final or self.jacobi) and reuse else
                             {n: src[i] for n, i in ins})
            except SimulationTerminated as exc:
                first = first or exc
        return first

    def _held_inputs(self) -> dict:
        """The inputs no wire feeds, block by block: name -> constant value."""
        vals = self.schedule.values
        constant = set((self.schedule.unwired or {}).values())
        return {q: {n: vals[i] for n, i in ins if i in constant}
                for q, blk, m, ins, *_ in self.schedule.advances}

    # --------------------------------------------------------------- run
    def execute(self, executors):
        """Start the blocks, step the run with ``executors`` in turn, and
        return the :class:`~toolbox.core.Result` (an error carries the
        partial one as ``error.result``)."""
        rec, started = self.rec, []
        wall = _time.perf_counter()
        try:
            held = self._held_inputs()
            for q, blk, *_ in self.schedule.advances:
                self.where = (q, "start")
                blk._inputs_held(held.get(q, {}))
                blk._start(self.schedule.t0)
                started.append(blk)
            for executor in executors:
                if executor(self):
                    break
            bad = rec.flush(self.j, self.vals)
            self.j = 0
            if bad is not None:
                raise rec.error(bad)
            if self.bar is not None and self.k > self.bar.done:      # the last, partial chunk
                self.bar.update(self.k - self.bar.done)
        except ToolboxError as exc:
            if exc.result is not None:  # already ours
                raise
            self._nonfinite_first(exc)
            t = self.schedule.t(self.k)
            exc.block = exc.block or self.where[0]
            exc.time = t if exc.time is None else exc.time
            exc.result = rec.result("error", f"{type(exc).__name__} in block "
                                             f"'{self.where[0]}' ({self.where[1]}) at "
                                             f"t = {t:g} s: {exc}")
            raise
        except Exception as exc:        # a wrong output dict names the port (_block_error)
            self._nonfinite_first(exc)
            raise self._block_error(self.where, self.k, exc, rec.result) from exc
        finally:
            if self.bar is not None:
                self.bar.close()
            for blk in started:
                try:
                    blk._stop()
                except Exception:  # stopping must not hide the first error
                    pass
        res = rec.result(self.status, self.reason)
        res.meta["wall_time"] = _time.perf_counter() - wall
        if self.solvers:
            res.meta["algebraic_iterations"] = {s.name: {"total": s.iterations,
                                                          "most_in_a_step": s.worst}
                                                for s in self.solvers}
        return res

    def _nonfinite_first(self, exc) -> None:
        """A non-finite value in the rows not yet checked is the error to
        report: it came first."""
        bad = self.rec.flush(self.j, self.vals) if self.j else None
        if bad is not None:
            raise self.rec.error(bad, exc) from exc


# ----------------------------------------------------------------- executors
class PythonSteps:
    """The Python loop: every evaluation and advance of the schedule from
    step ``run.k`` to the end (the fused group's inner steps, when it has
    them, as one compiled call per run of them). ``label`` names it in the
    result's ``meta["executor"]`` when it ran the whole run."""

    def __init__(self, label: str = "python"):
        self.label = label

    def __call__(self, run: Run) -> bool:
        run.rec.meta.setdefault("executor", self.label)
        return _python_steps(run)


def _python_steps(run: Run) -> bool:
    sch, vals, rec = run.schedule, run.vals, run.rec
    plan, advances = sch.evaluations, sch.advances
    h, t0, n_steps, jacobi = sch.h, sch.t0, run.n_steps, run.jacobi
    buf_items, last_u, stop_when, view = rec.items, run.last_u, run.stop_when, run.values_view
    group, R = run.group, run.R
    prev: list = []
    if group is not None:
        g_out = [(sch.index[o], r0, r1, s) for o, r0, r1, s in group.inner_outputs]
        g_in = [sch.index[i] for i in group.inner_inputs]
        rows_of = {i: (r0, r1) for i, r0, r1, _ in g_out}
        rec_group = [(b, *rows_of[i]) for i, b in buf_items if i in rows_of]
        rec_held = [(i, b) for i, b in buf_items if i not in rows_of]
    while True:
        k = run.k
        t = t0 + k * h
        if jacobi and k > 0:
            prev = list(vals)
        src = prev if (jacobi and k > 0) else vals
        for q, blk, m, ins, outs, fn, b, _ in plan:
            if k % m:
                continue
            run.where = (q, "output")
            u_now = {n: src[i] for n, i in ins}
            last_u[b] = u_now
            y = fn(t, u_now)
            if k == 0:  # names, shapes and values checked once in full
                y = blk._check_outputs(y, t) if len(outs) == len(blk.outputs) else y
            for n, i in outs:
                vals[i] = y[n]
        j = run.j
        for i, b in buf_items:
            b[j] = vals[i]
        run.rows_written(1)
        if run.ending is not None:     # a block asked to end; its last step completed
            return run.end("terminated", str(run.ending))
        if stop_when is not None and stop_when(t, view):
            return run.end("stopped", f"stop_when returned True at t = {t:g} s")
        if k == n_steps:
            return True
        run.ending = run.advance(advances, t, src) or run.ending
        if run.ending is not None and not run.ending.completed:
            return run.end("terminated", str(run.ending))
        run.k = k = k + 1
        if group is None or not k % R:
            continue
        # the R - 1 steps at which only the fused group is evaluated: one
        # compiled call; the recorded rows written at once
        run.where = (group.name, "output")
        xs, ys = group.inner(t0, k, [vals[i] for i in g_in])
        n_in, j = R - 1, run.j
        for b, r0, r1 in rec_group:
            b[j:j + n_in] = ys[r0:r1].T.reshape((n_in, *b.shape[1:]))
        for i, b in rec_held:
            b[j:j + n_in] = vals[i]
        last = n_in - 1
        stopped = None
        if stop_when is not None:
            for r in range(n_in):
                for i, r0, r1, scalar in g_out:
                    vals[i] = float(ys[r0, r]) if scalar else ys[r0:r1, r]
                if stop_when(t0 + (k + r) * h, view):
                    stopped = f"stop_when returned True at t = {t0 + (k + r) * h:g} s"
                    last = r
                    break
        for i, r0, r1, scalar in g_out:      # the values the next step reads
            vals[i] = float(ys[r0, last]) if scalar else ys[r0:r1, last].copy()
        run.rows_written(last + 1)
        if stopped is not None:
            if last:         # the group's state where the run ends
                group.x[:] = xs[:, last - 1]
            run.k = k + last
            return run.end("stopped", stopped)
        group.x[:] = xs[:, -1]
        run.k = k + n_in


class CompiledSteps:
    """The compiled executor (:mod:`toolbox.core.compiled`): whole chunks of
    steps in C. ``make(schedule, rec_items)`` builds its
    :class:`~toolbox.core.compiled.FmuLoop` once the blocks have started, or
    returns None when it cannot run this diagram (the run goes to the next
    executor from its first step). A status the C loop does not pass over
    comes back here: the block reports it as its Python loop would and the
    rest of that step's advances run in Python; the C loop then goes on from
    the next step (after a model-exchange event the block handled), or the
    run goes on in Python (a terminate request)."""

    def __init__(self, make):
        self.make = make

    def __call__(self, run: Run) -> bool:
        sch, vals = run.schedule, run.vals
        comp = self.make(sch, run.rec.items)
        if comp is None:
            return False
        run.rec.meta["executor"] = "compiled"
        advances, n_steps = sch.advances, run.n_steps
        while True:
            k_in = run.k
            k, n, event = comp.run(vals, k_in, run.j, min(run.chunk - run.j, n_steps - k_in + 1),
                                   n_steps)
            comp.loop_counts()
            run.k = k
            run.rows_written(n)
            if event is None and k_in + n - 1 == n_steps:
                comp.hand_over(advances, k, "output", -1)
                return True
            if event is None:
                continue
            if event[0] in comp.solvers:     # an algebraic loop that did not converge
                run.where = (comp.where[event[0]][0], "output")
                raise comp.loop_error(event[0], event[1], sch.t(k))
            q, phase, call, a = comp.where[event[0]]
            start = comp.start_values() if (run.jacobi and k > 0) else vals
            comp.hand_over(advances, k, phase, a)
            t = sch.t(k)
            run.where = (q, phase)
            blk = run.blocks.get(q)
            if blk is None:          # the fused group's generated code (memory only)
                raise BlockError(f"the compiled function '{call}' of the fused group "
                                 f"'{q}' failed at t = {t:g} s", block=q, time=t)
            dt = advances[a][2] * sch.h if a >= 0 else sch.h
            detail = event[2]
            try:                     # the block says it as its Python loop would
                if detail is None:
                    blk._native_status(call, event[1], t, dt)
                else:                # a model-exchange advance: its event, or the failed call
                    blk._native_status(detail["call"] or call, event[1], t, dt, detail)
            except SimulationTerminated as exc:
                run.ending = exc
            run.ending = run.advance(advances[a + 1:], t, start, fresh=True) or run.ending
            if run.ending is not None and not run.ending.completed:
                return run.end("terminated", str(run.ending))
            run.k = k + 1
            if run.ending is not None:   # the next row is the last: the Python loop's rule
                return False
