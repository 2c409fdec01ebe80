"""Child processes for the signal tests: started with SIGINT and SIGTERM
blocked (the mask survives exec, so a signal sent at any moment waits until
the toolbox handles it), their process groups read from /proc, and waits for
a state they reach (never a guessed delay)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ENDING = {signal.SIGINT, signal.SIGTERM}


def born_blocked():
    """preexec_fn: SIGINT at its default and both ending signals blocked."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_BLOCK, ENDING)


def toolbox(args, env=None, **kw):
    """``python -m toolbox.cli ARGS`` in a session of its own (its process
    group is its pid), born with the ending signals blocked."""
    return subprocess.Popen([sys.executable, "-m", "toolbox.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=born_blocked, start_new_session=True,
                            env={**os.environ, **(env or {})}, **kw)


def _stats():
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            yield int(d.name), stat[stat.rindex(")") + 2:].split()


def group_alive(pgid: int) -> list[int]:
    """Processes of a process group that still run (zombies left out)."""
    return [pid for pid, f in _stats() if int(f[2]) == pgid and f[0] != "Z"]


def children_cpu(pid: int) -> float:
    """CPU seconds the live children of ``pid`` have used."""
    tick = os.sysconf("SC_CLK_TCK")
    return sum((int(f[11]) + int(f[12])) / tick for _, f in _stats()
               if int(f[1]) == pid and f[0] != "Z")


def wait_until(reached, timeout: float, what: str):
    """Poll ``reached()`` until it is true (returned) or ``timeout`` s pass
    (an AssertionError naming ``what``)."""
    deadline = time.monotonic() + timeout
    while True:
        value = reached()
        if value:
            return value
        assert time.monotonic() < deadline, f"not reached within {timeout:g} s: {what}"
        time.sleep(0.02)
