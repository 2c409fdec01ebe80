"""The toolbox command under a pseudo-terminal, for the progress tests: a
terminal of 40 rows and 120 columns (a bare pseudo-terminal has no size,
and tqdm then draws nothing), its output read as it comes."""
import fcntl
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import time


def _as_from_a_shell():
    """preexec_fn: the ending signals at their default actions, as a shell
    starts a command, whatever the test process holds (a signal this
    process ignores would be ignored by the command too)."""
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))


def under_terminal(args, cwd, *, counts: str, enough: int = 0,
                   timeout: float = 900.0) -> tuple[int, str, set]:
    """Run ``python -m toolbox.cli ARGS`` under a pseudo-terminal; return
    ``(status, output, counts)`` where ``counts`` are the distinct matches
    of the regular expression ``counts`` (its first group) in the output.
    With ``enough``, the command is interrupted (SIGINT) as soon as that
    many distinct counts have been read: a long command need not end."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "toolbox.cli", *args], stdin=slave,
                            stdout=slave, stderr=slave, cwd=cwd, close_fds=True,
                            start_new_session=True, preexec_fn=_as_from_a_shell)
    os.close(slave)
    data, seen, sent = b"", set(), False
    end = time.monotonic() + timeout
    try:
        while time.monotonic() < end:
            ready, _, _ = select.select([master], [], [], 1.0)
            if not ready:
                continue
            try:
                chunk = os.read(master, 4096)
            except OSError:            # the child closed its end
                break
            if not chunk:
                break
            data += chunk
            seen = set(re.findall(counts, data.decode("utf-8", "replace")))
            if enough and len(seen) >= enough and not sent:
                os.killpg(proc.pid, signal.SIGINT)
                sent = True
        else:
            os.killpg(proc.pid, signal.SIGKILL)
    finally:
        os.close(master)
    return proc.wait(timeout=60), data.decode("utf-8", "replace"), seen
