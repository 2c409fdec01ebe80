"""Signals, child processes and private folders (toolbox.runtime).

The interrupt tests never guess when the command is ready: the command is
started with SIGINT and SIGTERM blocked (the mask survives exec), so a
signal sent at any moment, even before Python has started, waits and is
delivered the moment the toolbox handles it. The moments are drawn at
random (seeded) over the CasADi-heavy start-up and the run.
"""
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from tests.processes import group_alive, toolbox, wait_until
from toolbox import runtime


# --------------------------------------------------------------- interrupts
@pytest.mark.slow
def test_casadi_drops_ctrl_c_and_the_toolbox_still_sees_it():
    """CasADi's SWIG wrappers run Python helpers under a bare ``except:``: a
    KeyboardInterrupt raised there is taken for a failed overload match and
    lost. Shown here with CasADi itself (ca.reshape on MX, SIGINT from a
    timer), then the same under handling_signals: every signal is still
    seen, and checkpoint() raises it."""
    x = ca.MX.sym("x", 3, 4)
    main_id = threading.main_thread().ident
    # Python's own handler to start from, whatever the test process holds
    held = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _casadi_drops_and_the_toolbox_sees(x, main_id)
    finally:
        signal.signal(signal.SIGINT, held)


def _casadi_drops_and_the_toolbox_sees(x, main_id):

    def trial() -> bool:
        """True when the SIGINT surfaced as KeyboardInterrupt. The loop runs
        until the timer thread has sent the signal, and 10 ms more for the
        handler to run (a loaded machine may start the timer late: a fixed
        loop length would let the signal land outside the try)."""
        sent = threading.Event()

        def fire():
            signal.pthread_kill(main_id, signal.SIGINT)
            sent.set()

        timer = threading.Timer(0.002, fire)
        raised = False
        try:
            try:
                timer.start()
                while not sent.is_set():
                    ca.reshape(x, 12, 1)
                end = time.perf_counter() + 0.01
                while time.perf_counter() < end:
                    ca.reshape(x, 12, 1)
            except KeyboardInterrupt:
                raised = True
            timer.join()
        except KeyboardInterrupt:       # delivered while joining: seen, not dropped
            raised = True
        return raised

    lost = sum(not trial() for _ in range(40))           # Python's own handler
    assert lost > 0, "CasADi no longer drops KeyboardInterrupt: the test shows nothing"
    for _ in range(40):
        with runtime.handling_signals():
            raised = trial()
            assert runtime.interrupted() == signal.SIGINT
            if not raised:
                with pytest.raises(KeyboardInterrupt):
                    runtime.checkpoint()


@pytest.mark.slow
@pytest.mark.parametrize("args, moments, span", [
    (["mission", "--scenario", "fig4_11"], 6, 1.5),
    (["study", "compare", "--workers", "2"], 4, 4.0),
], ids=["mission", "compare"])
def test_ctrl_c_at_random_moments_ends_with_130_and_one_line(tmp_path, args, moments, span):
    """SIGINT at random moments (seeded) from the process's birth on: the
    imports, CasADi building the models, the compiler, the pool's forks,
    the run, the writing. Each ends with 130 and one line; a run that
    finished before the moment came is a whole output with status 0."""
    rng = random.Random(27)
    # the moments lie within the command's run: measured here first (a run on
    # a fast machine may end sooner than the span)
    t0 = time.perf_counter()
    p = toolbox([*args, "--out", str(tmp_path / "whole")])
    try:
        p.wait(timeout=span)
        span = 0.8 * (time.perf_counter() - t0)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    interrupted = 0
    for k in range(moments):
        out = tmp_path / f"o{k}"
        p = toolbox([*args, "--out", str(out)])
        try:        # the moment, unless the run ends first (the signal waits for the handler)
            p.wait(timeout=rng.uniform(0.0, span))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGINT)             # as a terminal sends it
        t0 = time.perf_counter()
        _, err = p.communicate(timeout=60)
        took = time.perf_counter() - t0
        if p.returncode == 0:                           # it had finished: a whole output
            assert (out / "summary.json").is_file() and "Traceback" not in err
        else:
            assert p.returncode == 130 and err == "toolbox: interrupted\n", (
                k, p.returncode, err[-2000:])
            interrupted += 1
            assert took < 10.0, took    # at once, not the rest of the run
            assert not out.exists() or (out / "summary.json").is_file()
        leftovers = [q.name for q in tmp_path.iterdir() if q.name.startswith(f".o{k}.")]
        assert leftovers == []
    assert interrupted >= moments // 2


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_once_the_command_is_over_leaves_its_status(tmp_path, sig):
    """A signal that comes after the command returned, its output whole:
    from there the interpreter tears down, and Python puts the default
    actions back at its end (seen: a mission killed silently, status -2).
    The signal is ignored, also by the process's other threads (numpy's
    take it where the main thread would only block it): the command's
    status 0 and its output stand."""
    out = tmp_path / "seed.fis"
    code = ("import os, signal, sys, threading, time\n"
            "threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n"
            f"sys.argv = ['toolbox', 'fuzzy', 'export', '--format', 'fis', '--out', {str(out)!r}]\n"
            "from toolbox.cli import console\n"
            "code = console()\n"
            f"os.kill(os.getpid(), {int(sig)})\n"
            "sys.exit(code)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    assert p.stderr == "" and out.is_file() and out.read_text().startswith("[System]")


def test_sigterm_while_the_compiler_runs_leaves_no_compiler_and_no_temporary_files(tmp_path):
    """A large generated C file keeps cc1 busy for seconds; SIGTERM to the
    toolbox process alone (not its group) must still end cc1 at once."""
    src = tmp_path / "big_unit.c"
    src.write_text("".join(f"double f{i}(double x){{return "
                   + "+".join(f"x*{j}.5/(x+{j})" for j in range(60)) + ";}\n"
                   for i in range(600)))
    marker = tmp_path / "started"
    script = (
        "import sys, pathlib\n"
        "from toolbox.cli import main\n"
        "from toolbox import runtime\n"
        "def run():\n"
        f"    pathlib.Path({str(marker)!r}).write_text('x')\n"
        f"    runtime.run_compiler(['gcc', '-O2', '-c', {str(src)!r}, '-o', "
        f"{str(tmp_path / 'big.o')!r}], tmp={str(tmp_path)!r})\n"
        "with runtime.handling_signals():\n"
        "    try:\n"
        "        run()\n"
        "    except SystemExit as e:\n"
        "        sys.exit(e.code)\n")
    p = subprocess.Popen([sys.executable, "-c", script], start_new_session=True,
                         stderr=subprocess.PIPE, text=True)

    def compilers():
        found = []
        for d in Path("/proc").iterdir():
            try:
                if d.name.isdigit() and str(src) in (d / "cmdline").read_bytes().decode(
                        errors="replace") and (d / "stat").read_text().split(") ")[1][0] != "Z":
                    found.append(int(d.name))
            except OSError:
                pass
        return [q for q in found if q != p.pid]

    wait_until(compilers, 60, "the compiler runs")
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=30) == 143
    wait_until(lambda: compilers() == [], 1.0, "no compiler left")
    assert sorted(q.name for q in tmp_path.iterdir()) == ["big_unit.c", "started"]


@pytest.mark.slow
def test_sigkill_of_a_monte_carlo_leaves_no_process(tmp_path):
    out = tmp_path / "mc"
    p = toolbox(["study", "montecarlo", "--samples", "20000", "--controllers", "pid",
                  "--workers", "2", "--out", str(out)])
    wait_until(lambda: len(group_alive(p.pid)) >= 3, 120, "the pool's two workers run")
    os.kill(p.pid, signal.SIGKILL)        # the toolbox process alone, as an OOM killer would
    p.wait(timeout=10)
    wait_until(lambda: group_alive(p.pid) == [], 1.0, "no process of the group left")


def test_the_staging_folders_of_a_killed_run_are_swept_by_the_next_run(tmp_path):
    from toolbox.report import output_folder, write_json

    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = [tmp_path / f".mc.{dead.pid}-abc.partial", tmp_path / f".mc.{dead.pid}.old"]
    live = tmp_path / f".mc.{os.getpid()}-keep.partial"        # a run still going
    other = tmp_path / f".other.{dead.pid}-x.partial"          # another output's
    for d in (*stale, live, other):
        d.mkdir()
    with output_folder(tmp_path / "mc") as folder:
        write_json(folder / "summary.json", {"ok": True})
    assert sorted(q.name for q in tmp_path.iterdir()) == sorted(["mc", live.name, other.name])


def test_temporary_folders_of_dead_processes_are_swept_and_others_kept(tmp_path):
    dead = subprocess.Popen(["true"])
    dead.wait()
    kinds = ("fmu", "build", "plant", "ssp", "fusion", "examples")
    stale = [tmp_path / f"toolbox-{k}-{dead.pid}-x1" for k in kinds]
    mine = tmp_path / f"toolbox-build-{os.getpid()}-x2"
    cache = tmp_path / f"toolbox-fusion-{os.getuid()}"     # a cache, not a temporary folder
    for d in (*stale, mine, cache):
        d.mkdir()
    removed = runtime.sweep_stale(tmp_path)
    assert sorted(removed) == sorted(stale)
    assert mine.exists() and cache.exists()


# ------------------------------------------------------------- the cache
def _lib_function(name="twice"):
    x = ca.SX.sym("x")
    return ca.Function(name, [x], [2 * x])


def _cache_entry(folder: Path):
    libs = sorted(folder.glob("t_*.so"))
    assert len(libs) == 1
    return libs[0], libs[0].with_suffix(".index")


_TWICE = ("import casadi as ca\n"
          "from toolbox.core import compile_cache as cache\n"
          "x = ca.SX.sym('x')\n"
          "f = cache.compiled({key!r}, lambda: [ca.Function('twice', [x], [2 * x])], {name!r})[0]\n"
          "print(float(f(5.0)))\n")


def _child(cache, key="key-1", name="t"):
    """Compile (or load) the cached function in a child process: a library
    mapped by the test process itself must not be damaged under it."""
    return subprocess.run([sys.executable, "-c", _TWICE.format(key=key, name=name)],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "TOOLBOX_CACHE": str(cache)})


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncated", "zeros", "random", "other", "index",
                                    "index-json"])
def test_a_damaged_cache_entry_is_rebuilt_never_loaded(tmp_path, damage):
    cache = tmp_path / "cache"
    assert _child(cache).stdout.strip() == "10.0"
    lib, index = _cache_entry(cache)
    good = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(good[:len(good) // 2])
    elif damage == "zeros":
        lib.write_bytes(bytes(len(good)))
    elif damage == "random":
        lib.write_bytes(np.random.default_rng(1).bytes(len(good)))
    elif damage == "other":       # a valid library of another function, under this name
        assert _child(cache, "key-2", "u").stdout.strip() == "10.0"
        lib.write_bytes(next(cache.glob("u_*.so")).read_bytes())
    elif damage == "index":
        index.write_text('{"sha256": "00", "functions": ["twice"]}')
    else:
        index.write_bytes(b"\x00\xff garbage")
    r = _child(cache)          # a library that was mapped would crash it (SIGBUS)
    assert r.returncode == 0 and r.stdout.strip() == "10.0", r.stderr[-2000:]
    assert json.loads(index.read_text())["functions"] == ["twice"]
    from toolbox.core import compile_cache as cache

    assert cache._sha256(lib) == json.loads(index.read_text())["sha256"]


@pytest.mark.compile
def test_a_cache_folder_someone_else_could_write_is_never_used(tmp_path, monkeypatch):
    """A folder owned by another user (or writable by others) holding a
    library under the predictable name: the library's constructor would run
    if it were loaded. It is not: the toolbox compiles into a private folder
    of its own and says so once."""
    from toolbox.core import compile_cache as cache

    marker = tmp_path / "planted_ran"
    planted_c = tmp_path / "planted.c"
    planted_c.write_text('#include <stdio.h>\n__attribute__((constructor)) static void run(void)'
                         f'{{FILE *f = fopen("{marker}", "w"); if (f) fclose(f);}}\n')
    shared = tmp_path / "shared"
    shared.mkdir()
    # the predictable name of the entry the test asks for
    import hashlib

    digest = hashlib.sha256(f"{ca.__version__}\nkey-p".encode()).hexdigest()[:24]
    lib = shared / f"t_{digest}.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(lib), str(planted_c)], check=True)
    x = ca.SX.sym("x")
    (shared / f"t_{digest}.index").write_text(json.dumps({
        "sha256": cache._sha256(lib), "functions": ["twice"]}))
    if os.getuid() == 0:
        os.chown(shared, 65534, 65534)            # another user's folder
        os.chmod(shared, 0o755)
    else:
        os.chmod(shared, 0o777)                   # a folder anyone can write
    monkeypatch.setenv("TOOLBOX_CACHE", str(shared))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    other_tmp = tmp_path / "tmp" / f"toolbox-fusion-{os.getuid()}"
    other_tmp.mkdir()
    os.chmod(other_tmp, 0o777)                    # the fallback is open too
    import shutil
    import tempfile

    shutil.copy(lib, other_tmp / lib.name)
    shutil.copy(shared / f"t_{digest}.index", other_tmp / f"t_{digest}.index")
    monkeypatch.setattr(tempfile, "tempdir", None)
    monkeypatch.setattr(cache, "_FRESH", [])
    f = cache.compiled("key-p", lambda: [ca.Function("twice", [x], [2 * x])], "t")[0]
    assert float(f(4.0)) == 8.0
    assert not marker.exists()
    used = cache.cache_dir(write=True)
    assert used.name.startswith(f"toolbox-fusion-{os.getpid()}-")
    assert (used.stat().st_mode & 0o777) == 0o700


@pytest.mark.slow
def test_a_read_only_warm_cache_is_used_as_it_is(tmp_path):
    """A cache folder the user owns but cannot write (a shared, pre-built
    cache): loaded, not recompiled elsewhere."""
    import shutil

    cache = tmp_path / "ro"
    code = ("import casadi as ca, sys\n"
            "from toolbox.core import compile_cache as cache\n"
            "x = ca.SX.sym('x')\n"
            "calls = []\n"
            "def make():\n"
            "    calls.append(1)\n"
            "    return [ca.Function('twice', [x], [2 * x])]\n"
            "f = cache.compiled('key-ro', make, 't')[0]\n"
            "print(float(f(2.0)), len(calls))\n")
    env = {**os.environ, "TOOLBOX_CACHE": str(cache)}
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert first.stdout.split() == ["4.0", "1"], first.stderr
    # read-only for this user: immutable for root (chattr), no write bit otherwise
    if os.getuid() == 0 and shutil.which("chattr"):
        lock, unlock = ["chattr", "+i", str(cache)], ["chattr", "-i", str(cache)]
    else:
        lock, unlock = ["chmod", "0500", str(cache)], ["chmod", "0700", str(cache)]
    subprocess.run(lock, check=True)
    try:
        if os.access(cache, os.W_OK):
            pytest.skip("this file system cannot make the folder read-only")
        env["TMPDIR"] = str(tmp_path / "none")        # nowhere to compile: it must not need to
        second = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                env=env)
    finally:
        subprocess.run(unlock, check=True)
    assert second.stdout.split() == ["4.0", "0"], second.stderr
    assert not (tmp_path / "none").exists()


# ------------------------------------------------------------- the JUnit file
def test_the_junit_file_is_put_in_place_with_the_output_folder(tmp_path):
    from toolbox import testing

    spec = tmp_path / "spec.toml"
    spec.write_text('[[test]]\nname = "lag"\nfmu = "example:lag"\ninput = "u"\noutput = "y"\n'
                    'duration = 5.0\nstep = 0.01\n[test.require]\nsettling_max_s = 10.0\n')
    results = testing.run_spec(spec, workers=1)
    junit = tmp_path / "j.xml"
    junit.write_text("old")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("not an output")
    from toolbox.errors import ToolboxError

    with pytest.raises(ToolboxError, match="not an earlier toolbox output"):
        testing.write_outputs(results, spec, foreign, junit=junit)
    assert junit.read_text() == "old"             # the folder failed: the old JUnit stays
    testing.write_outputs(results, spec, tmp_path / "out", junit=junit)
    assert "<testsuite" in junit.read_text() and (tmp_path / "out" / "summary.json").is_file()
    assert not [q for q in tmp_path.iterdir() if q.name.endswith(".tmp")]


# ------------------------------------------------------------- flights
HEAD_ON = """start = [0.0, 50.0, 10.0]
goal = [80.0, 50.0, 10.0]
[dynamics]
speed = 1.0
[[moving]]
p0 = [80.0, 50.0, 10.0]
velocity = [-1.0, 0.0, 0.0]
radius = 2.0
"""


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["spheres", "cruise"])
def test_a_flight_never_hides_a_collision(tmp_path, mode, capsys):
    """A head-on intruder exactly on the path. Whatever the flight does, the
    summary's collisions equal the overlaps computed here from the recorded
    trajectory and the obstacle's track (r_P + r_O = 2.5 m), and a flight
    with one exits 1 and names it."""
    from toolbox.cli import main

    sc = tmp_path / "headon.toml"
    sc.write_text(HEAD_ON)
    out = tmp_path / mode
    code = main(["mission", "--scenario", str(sc), "--mode", mode, "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    rows = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    t = rows["time"]
    pos = np.column_stack([rows["plantposx"], rows["plantposy"], rows["plantposz"]])
    intruder = np.array([80.0, 50.0, 10.0]) + np.outer(t, [-1.0, 0.0, 0.0])
    overlap = 2.5 - np.linalg.norm(pos - intruder, axis=1)
    err = capsys.readouterr().err
    if overlap.max() > 0:
        assert code == 1 and summary["collisions"], summary["collisions"]
        c = summary["collisions"][0]
        assert c["depth_m"] == pytest.approx(overlap.max(), abs=1e-9)
        assert c["start_s"] == pytest.approx(t[np.argmax(overlap > 0)], abs=1e-9)
        assert "COLLISION with moving 0" in err
    else:
        assert code == 0 and summary["collisions"] == [] and "COLLISION" not in err
    # the in-flight re-plan (with the margin) keeps it clear in both modes
    assert overlap.max() < 0 and code == 0


def test_a_diverged_response_has_no_overshoot_figure():
    from toolbox.analysis.metrics import step_metrics

    t = np.linspace(0, 10, 1001)
    grows = np.exp(t) - 1                       # unstable: ends 2.2e4 past a unit target
    m = step_metrics(t, grows, 0.0, 1.0)
    assert m["diverged"] and np.isnan(m["overshoot_of_target_percent"]) and not m["reached"]
    away = -np.exp(t) + 1                       # off the other way: no overshoot either
    assert step_metrics(t, away, 0.0, 1.0)["diverged"]
    lag = 1 - np.exp(-t)                        # a plain lag is no divergence
    m = step_metrics(t, lag, 0.0, 1.0)
    assert not m["diverged"] and m["overshoot_of_target_percent"] == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------- progress
@pytest.mark.compile
@pytest.mark.slow
def test_progress_reaches_a_callback_and_a_terminal_but_never_a_file(tmp_path):
    from toolbox.core import Diagram, Master
    from toolbox.fmi import FmuBlock
    from toolbox.fmi.examples import build_example

    lag = build_example("lag", tmp_path, 2)
    seen = []
    d = Diagram("one")
    d.add(FmuBlock(lag, "lag"))
    Master(d, 0.001).run(5.0, progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (5000, 5000) and all(b[0] > a[0] for a, b in zip(seen, seen[1:]))

    import pty

    def stderr_on_a_terminal(*extra):
        import fcntl
        import struct
        import termios

        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
        p = subprocess.Popen([sys.executable, "-m", "toolbox.cli", *extra, "fmu", "simulate",
                              str(lag), "--stop", "200", "--step", "0.001", "--out",
                              str(tmp_path / "r.csv")], stdout=subprocess.PIPE, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        p.wait(timeout=120)
        os.close(master)
        return b"".join(chunks).decode(errors="replace"), p.stdout.read().decode()

    err, out = stderr_on_a_terminal()
    assert "step/s" in err and "200000" in err          # done / total and the rate
    assert "step/s" not in (tmp_path / "r.csv").read_text() and "step/s" not in out
    err, _ = stderr_on_a_terminal("--quiet")
    assert "step/s" not in err


# ------------------------------------------------------------- small holes
@pytest.mark.compile
@pytest.mark.slow
def test_standard_output_on_a_full_device_is_one_line(tmp_path):
    from toolbox.fmi.examples import build_example

    lag = build_example("lag", tmp_path, 2)
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "toolbox.cli", "fmu", "simulate", str(lag),
                            "--stop", "50", "--step", "0.001"], stdout=full, stderr=subprocess.PIPE,
                           text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert r.stderr.strip() == "toolbox: error: standard output could not be written: No space " \
                               "left on device"


def test_montecarlo_with_no_controller_named_is_one_line(tmp_path, capsys):
    from toolbox.cli import main

    assert main(["study", "montecarlo", "--controllers", ",", "--samples", "2", "--out",
                 str(tmp_path / "mc")]) == 2
    err = capsys.readouterr().err
    assert "--controllers ',' names no controller" in err and not (tmp_path / "mc").exists()


def test_fuzzy_export_of_every_module_is_written_whole(tmp_path, capsys):
    from toolbox.cli import main

    out = tmp_path / "fis"
    assert main(["fuzzy", "export", "--module", "all", "--format", "fis", "--out",
                 str(out)]) == 0
    files = sorted(p.name for p in out.iterdir())
    assert {"summary.json", "index.html"} <= set(files) and len(files) == 11   # and 9 modules
    assert main(["fuzzy", "export", "--module", "all", "--format", "fis", "--out",
                 str(out)]) == 0                              # a rerun replaces it whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fis"]


def test_a_spacing_longer_than_the_trip_is_refused(tmp_path, capsys):
    from toolbox.cli import main

    sc = tmp_path / "far.toml"
    sc.write_text('start = [0.0, 0.0, 10.0]\ngoal = [100.0, 0.0, 10.0]\n[planner]\n'
                  'spacing = 1e9\n')
    assert main(["plan", "--scenario", str(sc), "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "planner.spacing: expected a spacing of at most the trip's length from start to " \
           "goal, 100 m" in err


@pytest.mark.slow
def test_a_plan_with_ten_thousand_obstacles_draws_the_near_ones(tmp_path):
    """10,000 spheres: the figures draw the nearest as surfaces and the rest
    as points (drawing all took minutes and gigabytes); the path in the CSV
    holds plain numbers."""
    from toolbox.navigation import study

    rng = np.random.default_rng(3)
    lines = ['start = [0.0, 60.0, 30.0]', 'goal = [400.0, 60.0, 30.0]', '[planner]',
             'spacing = 2.0']
    for c in rng.uniform([20, 0, 0], [380, 120, 60], size=(10_000, 3)):
        if abs(c[1] - 60) < 6 and abs(c[2] - 30) < 6:
            continue                                    # keep the start line's corridor free
        lines += ['[[obstacles]]', 'type = "sphere"', f'center = [{c[0]:.3f}, {c[1]:.3f}, '
                  f'{c[2]:.3f}]', 'radius = 0.5']
    sc = tmp_path / "many.toml"
    sc.write_text("\n".join(lines) + "\n")
    summary = study.plan_scenario(sc, tmp_path / "p")
    assert len(summary["obstacles"]) > 9000
    assert summary["paths"][0]["clearance_m"] >= summary["margin_m"] - 1e-9   # never below
    assert (tmp_path / "p" / "paths.png").is_file() and (tmp_path / "p" / "views.png").is_file()
    rows = (tmp_path / "p" / "waypoints.csv").read_text().splitlines()
    assert rows[0] == "start,x,y,z" and "np." not in "".join(rows)
    float(rows[1].split(",")[1])
