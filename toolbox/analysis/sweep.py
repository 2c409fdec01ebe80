"""Run many independent cases in parallel.

A local process pool by default (with a progress bar); on a Dask
distributed cluster when a scheduler address is given. The results come
back in the order of the cases, whatever order they finished in, so both
paths give the same list.
"""
from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Callable, Sequence

__all__ = ["run_parallel", "local_pool"]


def run_parallel(fn: Callable[[Any], Any], cases: Sequence[Any], *,
                 scheduler: str | None = None, workers: int | None = None,
                 progress: bool = True, client=None, pool=None) -> list:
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
    """
    cases = list(cases)
    if client is not None or scheduler is not None:
        return _dask(fn, cases, scheduler, client, progress)
    n = workers or os.cpu_count() or 1
    bar = _bar(len(cases), progress)
    try:
        if pool is None and n <= 1:
            out = []
            for c in cases:
                out.append(fn(c))
                bar.update(1)
            return out
        results: list = [None] * len(cases)
        own = pool is None
        if own:
            pool = local_pool(n)
        try:
            futures = {pool.submit(fn, c): i for i, c in enumerate(cases)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
        except BaseException:
            # Ctrl-C, or a case that failed: drop the queued runs and stop the
            # running ones now instead of waiting for every one of them
            procs = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
            raise
        if own:
            pool.shutdown()
        return results
    finally:
        bar.close()


def local_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool whose workers leave Ctrl-C to the parent."""
    return ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                               initializer=_quiet_worker)


def _quiet_worker():
    """Workers leave Ctrl-C to the parent, which stops them with SIGTERM (its
    default action: a forked worker may have inherited a Python handler)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _bar(total, progress):
    from tqdm import tqdm

    return tqdm(total=total, unit="run", disable=not progress, leave=False)


def _dask(fn, cases, scheduler, client, progress):
    try:
        from distributed import Client, as_completed as dask_completed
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
        bar = _bar(len(cases), progress)
        for fut in dask_completed(futures):
            results[index[fut.key]] = fut.result()
            bar.update(1)
        bar.close()
        return results
    finally:
        if own:
            client.close()
