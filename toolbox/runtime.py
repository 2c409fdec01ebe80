"""What a command owns while it runs: its signals, its child processes and
its temporary and private folders. A leaf module (standard library only).

Interrupts
    :func:`handling_signals` (the ``toolbox`` command's main) makes SIGINT
    raise ``KeyboardInterrupt`` and SIGTERM ``SystemExit(143)``, and records
    that the signal came. Some libraries drop an exception raised inside
    them (CasADi's SWIG wrappers run Python helpers under a bare
    ``except:``; a ``KeyboardInterrupt`` there is taken as "this overload
    does not match"), so the toolbox calls :func:`checkpoint` at safe
    points (after each model, controller and loop build, compile, master
    chunk, Monte Carlo chunk, tuning evaluation, requirement test): it
    raises again what was recorded. :func:`interrupted` tells the command's
    last handler that whatever it caught was caused by a signal.
    :func:`held` blocks both signals around a step that must be whole (a
    fork, a rename pair).

    A watchdog thread hears every signal at once (Python's wake-up file
    descriptor, written by the C-level handler even while the main thread
    is inside a foreign call). When the main thread has not come back to
    Python within :data:`GRACE` seconds (an FMU call that hangs, inside
    the process), it says so in one line, naming :data:`doing` (the FMU the
    call was in), removes what the process owns (:func:`own`: staging
    folders; its ``toolbox-*-<pid>-*`` temporary folders) and ends the
    process with 130 or 143: every signal ends every command at once.

Child processes
    :func:`worker_context` gives pool workers that ignore SIGINT from birth
    (the signals are blocked across the fork and ignored before they are
    unblocked) and die with the toolbox, SIGKILL included
    (``PR_SET_PDEATHSIG``). :func:`run_compiler` runs gcc in a process
    group of its own under a small watcher that kills the whole group
    (gcc, cc1, as) when the toolbox dies, with its temporary files in a
    folder of the toolbox's.

Folders
    :func:`temp_dir` makes ``toolbox-KIND-<pid>-*`` folders (mode 0700) in
    the temporary directory; :func:`sweep_stale` removes those, and the
    ``.NAME.<pid>-*.partial`` staging folders of outputs, whose process is
    gone. :func:`private_dir` creates a folder 0700 and accepts an existing
    one only when it is a real folder owned by the user and not writable by
    others (a cache somebody else could plant a library in is never used).
"""
from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from multiprocessing.context import ForkContext, ForkProcess
from pathlib import Path

__all__ = ["handling_signals", "checkpoint", "interrupted", "held", "worker_context",
           "run_compiler", "temp_dir", "sweep_stale", "private_dir", "pid_alive", "say_once",
           "own", "disown", "doing", "GRACE", "deferred"]

ENDING = (signal.SIGINT, signal.SIGTERM)

_pending: int | None = None          # the signal that came, while handling_signals is on
_active = False

#: what runs now that might not come back (an FMU's call: "FMU 'x.fmu' (block
#: 'plant')"), set by the FMU block around its calls, for the watchdog's line
doing: str | None = None
#: s the main thread has to come back to Python after a signal before the
#: watchdog ends the process
GRACE = 0.3

#: a callable giving what the compiled loop runs now (an FMU), or None
probe = None

_ack = threading.Event()             # the main thread's handler ran
_owned: set = set()                  # folders to remove if the watchdog ends the process


def own(path) -> None:
    """``path`` (a folder) is removed if the watchdog ends the process."""
    _owned.add(str(path))


def disown(path) -> None:
    _owned.discard(str(path))


def _raise_for(signum: int):
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


_defer = False                       # inside deferred(): record, raise at its end


def _record_and_raise(signum, frame):
    global _pending
    _ack.set()
    if _pending is None:
        _pending = signum
    if not _defer:
        _raise_for(signum)


@contextlib.contextmanager
def deferred():
    """A signal that comes inside the block is recorded, not raised, and is
    raised when the block ends: for code that calls back into Python from a
    foreign library (CVode's right-hand side through ctypes), where an
    exception raised in a callback is printed and dropped. In a process
    without the toolbox's handlers (a library user's), Python's default
    SIGINT handler is held the same way."""
    global _defer
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _active:
        prev, _defer = _defer, True
        try:
            yield
        finally:
            _defer = prev
        checkpoint()
        return
    came: list = []
    old = signal.getsignal(signal.SIGINT)
    if old is not signal.default_int_handler:
        yield
        return
    signal.signal(signal.SIGINT, lambda signum, frame: came.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if came:
        raise KeyboardInterrupt


def _end_hung(signum: int) -> None:
    """The watchdog's end of a process whose main thread did not come back."""
    word = "interrupted" if signum == signal.SIGINT else "terminated"
    what = doing
    if what is None and probe is not None:
        with contextlib.suppress(Exception):
            what = probe()
    if what:
        line = (f"toolbox: {word}; {what} did not return from its call within {GRACE:g} s, and "
                "the process ends with it (an FMU that may hang runs safely with isolation: "
                "--isolate, isolate = true, and a timeout)")
    else:
        line = (f"toolbox: {word}; the toolbox was inside a call that did not return within "
                f"{GRACE:g} s, and the process ends with it")
    with contextlib.suppress(OSError):
        os.write(2, (line + "\n").encode("utf-8", "replace"))
    for p in list(_owned):
        shutil.rmtree(p, ignore_errors=True)
    pid = os.getpid()
    with contextlib.suppress(OSError):
        for d in Path(tempfile.gettempdir()).glob(f"toolbox-*-{pid}-*"):
            shutil.rmtree(d, ignore_errors=True)
    os._exit(128 + signum)


def _watch(fd: int) -> None:
    """The watchdog: one byte per signal on ``fd`` (the wake-up pipe)."""
    try:
        while True:
            try:
                data = os.read(fd, 64)
            except InterruptedError:
                continue
            except OSError:
                return
            if not data:                    # the command is over: the pipe closed
                return
            ending = [b for b in data if b in ENDING]
            if not ending:
                continue
            # the main thread's handler sets _ack as soon as it runs Python again
            # (before this thread gets the interpreter back after the wait)
            if _ack.wait(GRACE) or _ack.is_set():
                _ack.clear()
                continue
            if _active:
                _end_hung(ending[0])
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)


def interrupted() -> int | None:
    """The signal (SIGINT or SIGTERM) that came since :func:`handling_signals`
    began, or None."""
    return _pending


def checkpoint() -> None:
    """Raise again a signal that came and whose exception a library
    dropped: ``KeyboardInterrupt`` for SIGINT, ``SystemExit(143)`` for
    SIGTERM. Costs one global read when nothing came."""
    if _pending is not None:
        _raise_for(_pending)


@contextlib.contextmanager
def handling_signals():
    """SIGINT and SIGTERM raise (and are recorded) inside the block; the
    previous handlers come back after it. Only in the main thread (signal
    handlers cannot be set elsewhere): in another thread it does nothing."""
    global _pending, _active
    if threading.current_thread() is not threading.main_thread() or _active:
        yield
        return
    old = {s: signal.getsignal(s) for s in ENDING}
    _pending, _active = None, True
    _ack.clear()
    for s, h in old.items():
        if h is not signal.SIG_IGN:      # `cmd &` in a script ignores SIGINT: so do we
            signal.signal(s, _record_and_raise)
    r, w = os.pipe2(os.O_NONBLOCK | os.O_CLOEXEC)
    os.set_blocking(r, True)
    try:
        old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except (ValueError, OSError):       # not possible here: no watchdog
        old_fd = None
        os.close(r)
        os.close(w)
        r = w = None
    if r is not None:
        threading.Thread(target=_watch, args=(r,), name="toolbox-watchdog", daemon=True).start()
    # a signal that came while it was blocked (by a caller, or during the
    # start-up) is delivered now, to the handler
    try:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, ENDING)
    except (KeyboardInterrupt, SystemExit):
        pass                    # recorded: the block's first checkpoint raises it
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        _pending, _active = None, False     # the command is over: nothing to raise again
        if w is not None:
            signal.set_wakeup_fd(old_fd if old_fd is not None else -1)
            os.close(w)                     # the watchdog reads the end and stops


@contextlib.contextmanager
def held():
    """SIGINT and SIGTERM blocked inside the block (delivered after it)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, ENDING)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


_said: set = set()


def say_once(message: str) -> None:
    """Print ``toolbox: MESSAGE`` on stderr once per process."""
    if message not in _said:
        _said.add(message)
        print(f"toolbox: {message}", file=sys.stderr)


# ------------------------------------------------------------- child processes
_PR_SET_PDEATHSIG = 1


def _die_with_parent(sig: int = signal.SIGKILL) -> None:
    """The kernel sends ``sig`` to this process when its parent (the thread
    that forked it) ends. Linux only; elsewhere nothing."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):
        pass


class _Worker(ForkProcess):
    """A forked pool worker: born with SIGINT and SIGTERM blocked, it ignores
    SIGINT (the parent handles Ctrl-C and stops it), takes SIGTERM's
    default action (no Python handler inherited, no traceback), and dies
    with its parent."""

    def start(self):
        with held():
            super().start()

    def run(self):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        _die_with_parent()
        if os.getppid() != self._parent_pid:       # the parent died before the line above
            os._exit(1)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, ENDING)
        super().run()


class _WorkerContext(ForkContext):
    Process = _Worker


def worker_context():
    """A multiprocessing context (fork) whose processes are :class:`_Worker`;
    the default context where fork is not available."""
    if "fork" not in multiprocessing.get_all_start_methods():   # pragma: no cover
        return multiprocessing.get_context()
    return _WorkerContext()


# The watcher: a process-group leader that runs the compiler and kills the
# whole group (itself, gcc, cc1, as) when the toolbox dies or asks it to.
_WATCH = """
import ctypes, os, signal, subprocess, sys
def stop(*_):
    os.killpg(0, signal.SIGKILL)
signal.signal(signal.SIGTERM, stop)
signal.signal(signal.SIGINT, signal.SIG_IGN)
try:
    ctypes.CDLL(None).prctl(1, signal.SIGTERM, 0, 0, 0)
except Exception:
    pass
if os.getppid() != int(sys.argv[1]):
    stop()
sys.exit(subprocess.call(sys.argv[2:]))
"""


#: compiler runs started by this process (the test suite's tiers read it)
compiler_runs = 0


def run_compiler(cmd: list[str], *, tmp: str | os.PathLike | None = None,
                 cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess:
    """Run a compiler command and return its result (text output captured).

    It runs in a process group of its own under a watcher: Ctrl-C or any
    exception here kills the group at once, and so does the death of this
    process (SIGKILL included). ``tmp`` becomes the compiler's ``TMPDIR``
    (its ``cc*.s`` and ``cc*.o``), so nothing lands in the system's
    temporary directory; a compiler killed here cannot remove its own, so
    they are removed once its whole group is gone."""
    global compiler_runs
    compiler_runs += 1
    env = dict(os.environ)
    before, folder = None, Path(tmp) if tmp is not None else None
    if folder is not None:
        env["TMPDIR"] = str(folder)
        with contextlib.suppress(OSError):
            before = set(os.listdir(folder))
    proc = subprocess.Popen([sys.executable, "-I", "-S", "-c", _WATCH, str(os.getpid()), *cmd],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=cwd,
                            process_group=0)
    try:
        out, err = proc.communicate()
    except BaseException:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        if folder is not None and before is not None:
            _remove_compiler_temps(proc.pid, folder, before)
        raise
    checkpoint()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _group_runs(group: int) -> bool:
    """Whether a process of process group ``group`` is alive and not a zombie."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if len(fields) > 2 and fields[2] == str(group) and fields[0] not in "ZX":
            return True
    return False


def _remove_compiler_temps(group: int, tmp: Path, before: set) -> None:
    """Once no process of the killed compiler's group runs (cc1 and as die
    a moment after the signal; a zombie writes nothing), remove the ``cc*``
    files it made in ``tmp`` that were not there before it ran."""
    deadline = time.monotonic() + 0.3
    while _group_runs(group) and time.monotonic() < deadline:
        time.sleep(0.005)
    with contextlib.suppress(OSError):
        for name in set(os.listdir(tmp)) - before:
            if name.startswith("cc"):
                with contextlib.suppress(OSError):
                    (tmp / name).unlink()


# ------------------------------------------------------------------- folders
def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def temp_dir(kind: str, parent: str | os.PathLike | None = None) -> Path:
    """A new folder ``toolbox-KIND-<pid>-XXXX`` (mode 0700) in ``parent`` or
    the temporary directory; :func:`sweep_stale` removes it once this
    process is gone."""
    return Path(tempfile.mkdtemp(prefix=f"toolbox-{kind}-{os.getpid()}-", dir=parent))


def _tmp_pid(name: str) -> int | None:          # toolbox-KIND-<pid>-XXXX
    parts = name.split("-")
    return int(parts[2]) if len(parts) >= 4 and parts[2].isdigit() else None


def _stage_pid(prefix: str):                      # .NAME.<pid>-XXXX.partial, .NAME.<pid>.old
    def pid(name: str) -> int | None:
        head = name[len(prefix):].split("-", 1)[0].split(".", 1)[0]
        return int(head) if head.isdigit() else None
    return pid


def _sweep(root: Path, pattern: str, owner) -> list[Path]:
    removed: list[Path] = []
    uid = os.getuid()
    try:
        candidates = list(root.glob(pattern))
    except OSError:
        return removed
    for d in candidates:
        pid = owner(d.name)
        try:
            if pid is None or pid == os.getpid() or d.lstat().st_uid != uid or pid_alive(pid):
                continue
        except OSError:
            continue
        if d.is_dir() and not d.is_symlink():
            shutil.rmtree(d, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                d.unlink()
        removed.append(d)
    return removed


def sweep_stale(tmp: str | os.PathLike | None = None, outputs: str | os.PathLike | None = None,
                name: str | None = None) -> list[Path]:
    """Remove what processes that are gone left behind: ``toolbox-KIND-<pid>-*``
    folders in ``tmp`` (the temporary directory by default) and, when
    ``outputs`` and ``name`` are given, the staging folders
    ``.NAME.<pid>-*.partial`` and ``.NAME.<pid>.old`` of the output ``NAME``
    in the folder ``outputs``. Only the user's own, only of processes that
    no longer run. Returns what was removed."""
    removed = _sweep(Path(tmp or tempfile.gettempdir()), "toolbox-*-*-*", _tmp_pid)
    if outputs is not None and name is not None:
        for suffix in (".partial", ".old"):
            removed += _sweep(Path(outputs), f".{name}.*{suffix}", _stage_pid(f".{name}."))
    return removed


def private_dir(path: str | os.PathLike, *, create: bool = True) -> Path | None:
    """``path`` as a private folder: created with mode 0700 when missing (its
    parents with the umask's modes), accepted when it is a real folder (not
    a link), owned by this user and writable by nobody else. None when it
    cannot be created or is not safe to use."""
    p = Path(path)
    if create:
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.mkdir(mode=0o700)
        except FileExistsError:
            pass
        except OSError:
            return None
    try:
        st = p.lstat()
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o022:
        return None
    return p
