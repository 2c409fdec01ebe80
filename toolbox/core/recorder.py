"""The master's record of a run, shared by its executors.

A :class:`Recorder` holds one chunk of rows for the recorded signals (the
Python loop and the compiled executor write the same buffers), checks every
row of every recorded float signal for NaN or inf when the chunk is full
(and the signals left out of ``record`` once per chunk: their value then),
moves the good rows out, and makes the run's :class:`~toolbox.core.Result`
or, at a non-finite value, its error with the partial result.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from toolbox.core.result import nonfinite_error, run_result
from toolbox.errors import PortError

__all__ = ["Recorder"]


class Recorder:
    """Chunk buffers of ``chunk`` rows for ``record`` (signal paths; every
    output by default) of a :class:`~toolbox.core.schedule.Schedule`;
    ``meta`` goes into the result (``executor`` may be set later)."""

    def __init__(self, schedule, record: Iterable[str] | None, chunk: int, meta: dict):
        index, ports = schedule.index, schedule.ports
        recorded = list(index) if record is None else list(record)
        for r in recorded:
            if r not in index:
                raise PortError(f"cannot record '{r}': no such output; outputs: "
                                f"{', '.join(index)}")
        self.recorded, self.ports, self.chunk, self.meta = recorded, ports, chunk, meta
        self.h, self.t0 = schedule.h, schedule.t0
        self.rec_idx = [index[r] for r in recorded]
        rec_set = set(recorded)
        self.unrecorded_float = [i for r, i in index.items()
                                 if r not in rec_set and ports[r].kind == "float"]
        watch = sorted(set(self.rec_idx))
        self.paths = {i: p for p, i in index.items()}
        self.bufs = {i: np.zeros((chunk, *ports[self.paths[i]].shape),
                                 dtype=ports[self.paths[i]].dtype) for i in watch}
        self.items = list(self.bufs.items())          # (slot, buffer): what a step writes
        self.stored: dict[int, list[np.ndarray]] = {i: [] for i in self.rec_idx}
        self.float_watch = [i for i in watch if ports[self.paths[i]].kind == "float"]
        self.done = 0                                 # rows moved out

    def flush(self, rows: int, vals: list):
        """Check rows [0, rows) of the chunk and move the good ones out;
        ``(first bad row of the run, slot)`` (``(row, slot, "unrecorded")``
        for a signal not recorded, found in ``vals``) or None."""
        if rows == 0:
            return None
        bad = None
        for i in self.float_watch:
            ok = np.isfinite(self.bufs[i][:rows].reshape(rows, -1)).all(axis=1)
            if not ok.all():
                r = int(np.argmin(ok))
                if bad is None or r < bad[0]:
                    bad = (r, i)
        keep = rows if bad is None else bad[0]
        for i in self.rec_idx:
            self.stored[i].append(self.bufs[i][:keep].copy())
        first = self.done
        self.done += keep
        if bad is None:
            for i in self.unrecorded_float:
                if not np.all(np.isfinite(vals[i])):
                    return (first + rows - 1, i, "unrecorded")
        return None if bad is None else (first + bad[0], bad[1])

    def result(self, status: str, reason: str):
        """The run's result: every row moved out so far."""
        n, ports = self.done, self.ports
        sig = {r: (np.concatenate(self.stored[i]) if self.stored[i] else
                   np.zeros((0, *ports[r].shape), ports[r].dtype))
               for r, i in zip(self.recorded, self.rec_idx)}
        return run_result(self.t0 + np.arange(n) * self.h, sig, status, reason, ports,
                          self.meta)

    def error(self, bad, cause=None):
        """The error of the non-finite value ``bad`` (from :meth:`flush`)."""
        return nonfinite_error(self.paths[bad[1]], self.t0 + bad[0] * self.h, self.result,
                               None if len(bad) == 2 else self.chunk, cause)
