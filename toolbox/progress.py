"""Progress of long runs, on the terminal or to a callback.

Every long operation of the toolbox (a master run, a sweep of cases, a Monte
Carlo, a tuning, a requirement file, a plan) takes ``progress=``:

- ``False`` or ``None``: nothing;
- ``True``: a bar on stderr (done / total, rate, time left; ``tqdm``), drawn
  only when stderr is a terminal, so nothing of it reaches a log file or a
  pipe;
- a callable ``progress(done, total)``: called as the work goes on (``done``
  and ``total`` in the unit of the operation: steps, runs, flights).

The ``toolbox`` command passes ``True`` unless ``--quiet`` is given.
"""
from __future__ import annotations

import sys
from collections.abc import Callable

from toolbox.runtime import checkpoint

__all__ = ["Progress", "pace", "progress_bar"]

Progress = bool | None | Callable[[int, int], None]


class _Bar:
    """``update(n)`` and ``close()`` over a tqdm bar, a callback or nothing;
    each update is also a safe point for a Ctrl-C a library dropped."""

    def __init__(self, total: int, progress: Progress, unit: str, desc: str | None):
        self.total, self.done = int(total), 0
        self._call = progress if callable(progress) else None
        self._tqdm = None
        if progress is True and _terminal():
            from tqdm import tqdm

            self._tqdm = tqdm(total=self.total, unit=unit, desc=desc, leave=False,
                              mininterval=0.1, file=sys.stderr)

    def update(self, n: int = 1) -> None:
        self.done += n
        if self._tqdm is not None:
            self._tqdm.update(n)
        if self._call is not None:
            self._call(self.done, self.total)
        checkpoint()

    def close(self) -> None:
        if self._tqdm is not None:
            self._tqdm.close()
            self._tqdm = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress_bar(total: int, progress: Progress = True, unit: str = "step",
                 desc: str | None = None) -> _Bar:
    """A progress reporter for ``total`` units of work (see the module)."""
    return _Bar(total, progress, unit, desc)


def pace(done: int, total: int, elapsed: float, unit: str) -> str:
    """What a line of a run that logs one line per unit (a tuner's
    evaluations) says of its pace: ``"[12 s, 1.3 s/evaluation, at most 14 s
    left]"``: the time so far (s), the rate, and the time the rest of
    ``total`` would take at that rate (at most: a tuner may stop sooner)."""
    if done <= 0 or elapsed <= 0:
        return f"[{elapsed:.0f} s]"
    per = elapsed / done
    rate = f"{per:.2g} s/{unit}" if per >= 1 else f"{1 / per:.2g} {unit}/s"
    return f"[{elapsed:.0f} s, {rate}, at most {per * max(0, total - done):.0f} s left]"
