"""Run many independent cases in parallel.

A local process pool by default (with a progress bar); on a Dask
distributed cluster when a scheduler address is given. The results come
back in the order of the cases, whatever order they finished in, so both
paths give the same list.
"""
from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from toolbox.errors import SimulationError
from toolbox.runtime import checkpoint, held, worker_context

__all__ = ["run_parallel", "local_pool", "stop_pool"]


def run_parallel(fn: Callable[[Any], Any], cases: Sequence[Any], *,
                 scheduler: str | None = None, workers: int | None = None,
                 progress: bool = True, client=None, pool=None,
                 units: Sequence[int] | None = None, unit: str = "run") -> list:
    """``[fn(case) for case in cases]``, computed in parallel.

    Parameters
    ----------
    scheduler : str, optional
        ``"tcp://HOST:PORT"`` of a Dask distributed scheduler.
    client : distributed.Client, optional
        An existing Dask client (used instead of ``scheduler``).
    workers : int, optional
        Local processes (default: the number of cores); 1 runs in this process.
    pool : concurrent.futures.Executor, optional
        A pool kept by the caller across calls (:func:`local_pool`): no
        process start-up per call; it is left running.
    units, unit : optional
        What the progress counts: each case's number of ``unit`` (a chunk of
        100 flights counts 100 "flight"), one "run" per case by default.
    """
    cases = list(cases)
    units = [int(u) for u in units] if units is not None else [1] * len(cases)
    if client is not None or scheduler is not None:
        return _dask(fn, cases, scheduler, client, progress, units, unit)
    n = check_workers(workers)
    bar = _bar(sum(units), progress, unit)
    try:
        if pool is None and n <= 1:
            out = []
            for c, u in zip(cases, units):
                out.append(fn(c))
                checkpoint()
                bar.update(u)
            return out
        results: list = [None] * len(cases)
        own = pool is None
        if own:                 # no more processes than cases
            pool = local_pool(min(n, max(1, len(cases))))
        procs: dict = {}        # the workers, kept to read how one died
        try:
            futures = {}
            for i, c in enumerate(cases):
                futures[pool.submit(fn, c)] = i
                procs.update(getattr(pool, "_processes", None) or {})
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                checkpoint()
                bar.update(units[futures[fut]])
        except BrokenProcessPool:
            # a worker died under a case (an FMU's code crashed it, or the kernel
            # killed it): one line saying so, not the pool's traceback
            procs.update(getattr(pool, "_processes", None) or {})
            stop_pool(pool)
            code = _crash_code(list(procs.values()))
            how = _death(code) if code is not None else "died"
            raise SimulationError(f"a worker process {how} during the parallel runs: code "
                                  "that a case ran crashed it (an FMU, most likely; isolate "
                                  "it, or run with --workers 1 to see which case); the runs "
                                  "were stopped") from None
        except BaseException:
            # Ctrl-C, or a case that failed: drop the queued runs and stop the
            # running ones now instead of waiting for every one of them
            stop_pool(pool)
            raise
        if own:
            pool.shutdown()
        return results
    finally:
        bar.close()


def _crash_code(procs) -> int | None:
    """The exit code of the worker that broke the pool, once the pool is
    stopped: its manager terminates the others (SIGTERM), :func:`stop_pool`
    kills what is left (SIGKILL), and both reap them in their own time, so
    wait up to 5 s for every code and prefer one they did not cause."""
    import signal
    import time

    deadline = time.monotonic() + 5.0
    while any(p.exitcode is None for p in procs) and time.monotonic() < deadline:
        for p in procs:
            p.join(timeout=0.05)
    codes = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
    own = [c for c in codes if c not in (-signal.SIGTERM, -signal.SIGKILL)]
    return (own or codes or [None])[0]


def _death(code: int) -> str:
    """How a process with exit code ``code`` ended, in words."""
    import signal

    if code < 0:
        try:
            sig = signal.Signals(-code)
            return f"was killed by {sig.name} ({signal.strsignal(sig)})"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with status {code}"


#: local worker processes per core at most (more only wait for a core and take memory)
WORKERS_PER_CORE = 8


def check_workers(workers: int | None) -> int:
    """The number of local worker processes: ``workers`` (default: one per
    core), refused when it is not a whole number from 1 to
    :data:`WORKERS_PER_CORE` per core (``--workers 100000`` would fork until
    the machine gives out)."""
    from toolbox.errors import ConfigurationError

    cores = os.cpu_count() or 1
    if workers is None:
        return cores
    most = WORKERS_PER_CORE * cores
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= most:
        raise ConfigurationError(f"--workers {workers}: give a whole number from 1 to {most} "
                                 f"({WORKERS_PER_CORE} per core; this machine has {cores})")
    return workers


def local_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool whose workers ignore Ctrl-C from birth (the parent
    handles it and stops them), print no traceback when stopped, and die
    with the parent, SIGKILL included (:func:`toolbox.runtime.worker_context`).
    The workers are started here, with SIGINT and SIGTERM held back across
    the forks."""
    pool = ProcessPoolExecutor(max_workers=check_workers(workers),
                               mp_context=worker_context())
    try:
        with held():                    # forks all workers (fork context) and the manager
            pool.submit(int)
    except BaseException:
        stop_pool(pool)
        raise
    checkpoint()
    return pool


def stop_pool(pool) -> None:
    """Stop a pool now: queued runs cancelled, workers killed. A worker
    killed while it wrote its result leaves half a message in the result
    pipe, which the pool's manager thread would wait for forever (and the
    interpreter waits for that thread at exit): this process's copy of the
    pipe's write end is closed, so the manager reads the end instead."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    writer = getattr(getattr(pool, "_result_queue", None), "_writer", None)
    with held():
        with contextlib.suppress(Exception):
            writer.close()
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.kill()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(1.0)
    thread = getattr(pool, "_executor_manager_thread", None)
    if thread is not None:
        thread.join(2.0)
    # what the killed workers had extracted (their FMUs' folders): theirs, now gone
    from toolbox.runtime import sweep_stale

    with contextlib.suppress(OSError):
        sweep_stale()


def _bar(total, progress, unit: str = "run"):
    from toolbox.progress import progress_bar

    return progress_bar(total, progress, unit)


def _dask(fn, cases, scheduler, client, progress, units, unit):
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        from toolbox.errors import ToolboxError
        raise ToolboxError("a Dask scheduler was named but dask.distributed is not installed: "
                           "pip install 'toolbox[dist]'") from None
    own = client is None
    if own:
        import re

        from toolbox.errors import ToolboxError
        addr = str(scheduler)
        m = re.fullmatch(r"([a-z]+)://(\S+)", addr)
        if m is None or (m.group(1) in ("tcp", "tls") and
                         not re.fullmatch(r"[^\s/]+:\d+", m.group(2))):
            raise ToolboxError(f"scheduler address {scheduler!r}: give it as tcp://HOST:PORT "
                               "(the address `dask scheduler` prints)")
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ToolboxError(f"no Dask scheduler answered at {scheduler} within 10 s "
                               f"({type(exc).__name__}): start one with `dask scheduler`, or "
                               "leave --scheduler out to run on local processes") from None
    try:
        futures = client.map(fn, cases, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list = [None] * len(cases)
        bar = _bar(sum(units), progress, unit)
        for fut in dask_completed(futures):
            results[index[fut.key]] = fut.result()
            bar.update(units[index[fut.key]])    # a safe point for a dropped Ctrl-C too
        bar.close()
        return results
    finally:
        if own:
            client.close()
