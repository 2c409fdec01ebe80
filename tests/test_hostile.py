"""Hostile input on the surfaces CI pipelines trust (issue 35): never a
wrong pass, never a clobbered file, no hang, no traceback.

Each test is one case a probe found; it failed before its fix. The
expectations are the toolbox's own promises (README and docs/guide): a user's mistake is
one line and exit 2, a verdict holds only on finite numbers, an output is
whole or absent, a signal ends a command at once.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from toolbox import testing
from toolbox.cli import main
from toolbox.errors import FmuError

LAG_SPEC = """[[test]]
name = "{name}"
fmu = "example:lag"
input = "u"
output = "y"
duration = 2.0
{extra}
"""


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ------------------------------------------------------- a wrong pass
@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_a_baseline_of_non_finite_rows_never_passes(tmp_path, capsys, bad):
    spec = tmp_path / "s.toml"
    spec.write_text(LAG_SPEC.format(name="lag", extra='[test.baseline]\nfile = "b.csv"\n'
                                    "abs_tol = 1e-6"))
    assert main(["test", str(spec), "--accept"]) == 0
    rows = (tmp_path / "b.csv").read_text().splitlines()
    rows[5] = rows[5].split(",")[0] + f",{bad}"
    (tmp_path / "b.csv").write_text("\n".join(rows) + "\n")
    capsys.readouterr()
    assert main(["test", str(spec)]) == 1
    out = capsys.readouterr().out
    assert "line 6, column 'y'" in out and "is not a finite number" in out and "pass\n" not in out


def test_a_baseline_that_is_no_number_is_one_line(tmp_path, capsys):
    with pytest.raises(Exception) as info:
        testing.read_trace(_csv(tmp_path / "b.csv", "time,y\n0,1\n0.1,x\n"), "y")
    assert "line 3, column 'y': 'x' is not a finite number" in str(info.value)
    with pytest.raises(Exception, match="the time does not increase"):
        testing.read_trace(_csv(tmp_path / "c.csv", "time,y\n0,1\n0,2\n"), "y")


def _csv(path, text):
    path.write_text(text)
    return path


def test_a_run_that_gives_nan_leaves_the_band():
    t = np.linspace(0, 1, 11)
    y = np.ones(11)
    y[4] = math.nan
    c = testing.compare_traces(t, y, t, np.ones(11), abs_tol=1.0)
    assert not c["passed"] and c["first_failure_s"] == pytest.approx(0.4)
    assert c["max_deviation"] == math.inf


def test_a_requirement_measured_as_infinity_fails():
    resp = testing.StepResponse("r", "fmu", np.array([0.0, 1.0]),
                                {"y": np.array([0.0, math.inf])}, {"y": 0.0}, {"y": 1.0}, {})
    v, = testing.check(resp, {"final_value_min": 0.5})
    assert not v.passed


def test_a_test_name_with_dots_runs_and_control_characters_are_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(LAG_SPEC.format(name="lag.v1.2", extra=""))
    assert main(["test", str(spec), "--junit", str(tmp_path / "j.xml")]) == 0
    assert ET.parse(tmp_path / "j.xml").getroot().find(".//testcase").get("name") == "lag.v1.2"
    spec.write_text(LAG_SPEC.format(name="lag\\u001b[31m", extra=""))
    assert main(["test", str(spec)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "without control characters" in line and "\x1b" not in line and "\\u001b" in line


def test_junit_holds_control_characters_of_an_error_as_escapes():
    spec = testing.TestSpec("t", "fmu", {}, {}, None)
    xml = testing.junit_xml([{"spec": spec, "response": None, "verdicts": [],
                              "error": "FMU log: \x07bell\x00nul", "time_s": 0.0}], "s\x01")
    root = ET.fromstring(xml.split("\n", 1)[1])          # well-formed: it parses
    assert root.find(".//error").get("message") == "FMU log: \\x07bell\\x00nul"


# ------------------------------------------------------- files clobbered
@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "pipe"
    os.mkfifo(p)
    return p


def test_no_writer_replaces_a_fifo_or_a_device(tmp_path, capsys, fifo):
    from toolbox.files import atomic_write

    spec = tmp_path / "s.toml"
    spec.write_text(LAG_SPEC.format(name="lag", extra=""))
    assert main(["test", str(spec), "--junit", str(fifo)]) == 2
    assert "is a FIFO, not a regular file" in _one_line(capsys.readouterr().err)
    for target in (fifo, Path("/dev/null")):
        with pytest.raises(Exception, match="not a regular file"):
            atomic_write(target, "x")
    assert fifo.is_fifo()
    assert main(["fmu", "simulate", "example:lag", "--stop", "0.1", "--out", str(fifo)]) == 2
    capsys.readouterr()
    assert fifo.is_fifo() and sorted(p.name for p in tmp_path.iterdir()) == ["pipe", "s.toml"]


def test_a_write_through_a_link_keeps_the_link(tmp_path):
    from toolbox.files import atomic_write

    (tmp_path / "real.csv").write_text("old")
    (tmp_path / "link.csv").symlink_to(tmp_path / "real.csv")
    atomic_write(tmp_path / "link.csv", "new")
    assert (tmp_path / "link.csv").is_symlink() and (tmp_path / "real.csv").read_text() == "new"


@pytest.mark.parametrize("where", ["../victim.csv", "{abs}"])
def test_a_baseline_outside_the_spec_folder_needs_an_option(tmp_path, capsys, where):
    home = tmp_path / "spec"
    home.mkdir()
    victim = tmp_path / "victim.csv"
    victim.write_text("precious\n")
    spec = home / "s.toml"
    spec.write_text(LAG_SPEC.format(name="lag", extra='[test.baseline]\nfile = "'
                                    + where.format(abs=victim) + '"'))
    assert main(["test", str(spec), "--accept"]) == 2
    assert "under the requirement file's folder" in _one_line(capsys.readouterr().err)
    assert victim.read_text() == "precious\n"
    assert main(["test", str(spec), "--accept", "--baselines-anywhere"]) == 0
    assert victim.read_text().startswith("time,y\n")


def test_accept_over_several_baselines_is_all_or_nothing(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(LAG_SPEC.format(name="a", extra='[test.baseline]\nfile = "a.csv"') + "\n"
                    + LAG_SPEC.format(name="b", extra='[test.baseline]\nfile = "b.csv"'))
    (tmp_path / "a.csv").write_text("old a\n")
    (tmp_path / "b.csv").mkdir()                       # the second cannot be written
    assert main(["test", str(spec), "--accept"]) == 2
    capsys.readouterr()
    assert (tmp_path / "a.csv").read_text() == "old a\n"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# ------------------------------------------------ model-exchange statuses
CALLS = {1: "GetContinuousStates", 2: None, 3: "GetEventIndicators"}


@pytest.fixture(scope="module")
def me_faulty(example_fmu):
    return {v: example_fmu("me_faulty", v) for v in (2, 3)}


def _me_run(path, fail_call, solver, how):
    from toolbox.core import Diagram, Master
    from toolbox.fmi import FmuBlock

    blk = FmuBlock(path, "f", {"fail_time": 0.3, "fail_call": fail_call}, interface="me",
                   solver=solver, substeps=2, isolate=how == "isolated")
    d = Diagram("me")
    d.add(blk)
    try:
        return Master(d, 0.05, fuse=how == "compiled").run(1.0)
    finally:
        blk.close()


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("solver,how", [("euler", "python"), ("rk4", "python"),
                                        ("euler", "compiled"), ("rk4", "compiled"),
                                        ("rk4", "isolated"), ("cvode", "python")])
@pytest.mark.parametrize("fail_call", [1, 2, 3, 4])
def test_every_model_exchange_status_and_nan_indicator_stops_the_run(me_faulty, version, solver,
                                                                     how, fail_call):
    """x' = -x: without a fault the run ends at x(1) = e^-1 with its one
    event (x = 0.5); with one, the run stops at t = 0.3 s naming the call."""
    ok = _me_run(me_faulty[version], 0, solver, how)
    assert ok["f.x"][-1] == pytest.approx(math.exp(-1), rel=2e-2) and ok["f.events"][-1] >= 1
    with pytest.raises(FmuError) as info:
        _me_run(me_faulty[version], fail_call, solver, how)
    msg = str(info.value)
    der = "GetDerivatives" if version == 2 else "GetContinuousStateDerivatives"
    want = {1: "GetContinuousStates", 2: der, 3: "GetEventIndicators",
            4: "GetEventIndicators gave nan"}[fail_call]
    assert f"fmi{version}{want}" in msg, msg
    if fail_call != 4:
        assert "returned error" in msg and f"injected failure of call {fail_call}" in msg
    assert info.value.result is None or info.value.result.time[-1] <= 0.3 + 1e-9


# ------------------------------------------------------- fmu validate
@pytest.fixture(scope="module")
def lag_fmu(example_fmu):
    return example_fmu("lag")


def _rewrite(src, dst, change):
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, change(info.filename, zin.read(info)))
    return dst


@pytest.mark.compile
@pytest.mark.slow
def test_validate_loads_the_binary_and_finds_what_a_schema_cannot(tmp_path, capsys, lag_fmu):
    import dataclasses

    from toolbox.fmi.build import build_fmu
    from toolbox.fmi.examples import example_spec

    random_bin = _rewrite(lag_fmu, tmp_path / "random.fmu", lambda n, d: os.urandom(len(d))
                          if n.endswith(".so") else d)
    guid = _rewrite(lag_fmu, tmp_path / "guid.fmu", lambda n, d: d.replace(b'guid="{', b'guid="{0')
                    if n == "modelDescription.xml" else d)
    boom = build_fmu(dataclasses.replace(example_spec("lag"), extra_sources={
        "boom.c": "#include <signal.h>\n__attribute__((constructor)) static void boom(void) "
                  "{ raise(SIGSEGV); }\n"}), tmp_path / "boom.fmu")
    for path, says in ((random_bin, "invalid ELF header"), (guid, "wrong GUID"),
                       (boom, "killed by signal SIGSEGV")):
        assert main(["fmu", "validate", str(path)]) == 1
        out = capsys.readouterr().out
        assert says in out and "valid (" not in out, out
    assert main(["fmu", "validate", str(lag_fmu)]) == 0
    assert "valid (FMI 2.0" in capsys.readouterr().out


# ------------------------------------------------------- the pytest plugin
@pytest.mark.slow
def test_a_requirement_file_that_is_not_utf8_fails_collection(tmp_path):
    import subprocess
    import sys

    spec = tmp_path / "spec.toml"
    spec.write_bytes(LAG_SPEC.format(name="caf\xe9", extra="").encode("latin-1"))
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        str(spec)], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode != 0 and "not UTF-8 text" in p.stdout, p.stdout[-2000:]


# ------------------------------------------------- loop files and their outputs
MOTOR = """[plant]
model = "toolbox.plants.dc_motor:dc_motor"
inputs = ["V"]
outputs = ["w"]
step = 0.001
[controllers.pi]
kind = "pid"
period = 0.01
kp = 100.0
ki = 200.0
[step]
size = 1.0
duration = {duration}
{extra}
"""


def _loop(tmp_path, duration=0.5, extra=""):
    p = tmp_path / "loop.toml"
    p.write_text(MOTOR.format(duration=duration, extra=extra))
    return p


@pytest.mark.compile
@pytest.mark.slow
def test_variants_that_sanitise_alike_keep_their_own_files(tmp_path, capsys):
    import json

    extra = "".join(f'[[variants]]\nname = "{n}"\nparameters = {{ J = {j} }}\n'
                    for n, j in (("v 1", 0.02), ("v_1", 0.03), ("V 1", 0.04)))
    assert main(["study", "compare", "--loop", str(_loop(tmp_path, extra=extra)), "--workers",
                 "1", "--out", str(tmp_path / "c")]) == 0
    runs = sorted(p.name for p in (tmp_path / "c" / "runs").iterdir())
    assert len(runs) == 4 and len({r.lower() for r in runs}) == 4
    finals = {json.dumps(r["variant"]): r["figures"]["w"]["final_value"] for r in
              json.loads((tmp_path / "c" / "summary.json").read_text())["runs"]}
    assert len(set(finals.values())) == 4          # four plants, four runs
    capsys.readouterr()
    bad = extra + '[[variants]]\nname = "nominal"\nparameters = { J = 0.05 }\n'
    assert main(["study", "compare", "--loop", str(_loop(tmp_path, extra=bad)), "--out",
                 str(tmp_path / "d")]) == 2
    assert 'variants[3].name: expected a name other than "nominal"' in \
        _one_line(capsys.readouterr().err)


@pytest.mark.parametrize("duration,extra,says", [
    ("1e300", "", "step.duration: expected at most 1e+08 steps"),
    ("1e308", "", "step.duration: expected at most 1e+08 steps"),
    ("0.5", '[plant.parameters]\nJ = "x"', 'plant.parameters.J: expected a finite number'),
    ("0.5", '[[variants]]\nname = "a"\nparameters = { J = "x" }',
     "variants[0].parameters.J: expected a finite number"),
    ("0.005", "", "controllers.pi.period: expected a period no longer than the step's duration"),
])
def test_a_loop_file_that_cannot_run_is_one_line(tmp_path, capsys, duration, extra, says):
    assert main(["study", "step", "--loop", str(_loop(tmp_path, duration, extra)), "--out",
                 str(tmp_path / "s")]) == 2
    assert says in _one_line(capsys.readouterr().err)
    assert not (tmp_path / "s").exists()


def test_a_controller_name_that_is_no_identifier_names_file_and_key(tmp_path, capsys):
    p = _loop(tmp_path)
    p.write_text(p.read_text().replace("[controllers.pi]", '[controllers."my pi"]'))
    assert main(["study", "step", "--loop", str(p), "--out", str(tmp_path / "s")]) == 2
    assert f'{p}: controllers."my pi": expected a name of letters' in \
        _one_line(capsys.readouterr().err)


@pytest.mark.parametrize("args", [["study", "step", "--controller", "nope"],
                                  ["study", "margins", "--controllers", "pi,nope"]])
def test_an_unknown_controller_of_a_loop_file_is_one_line(tmp_path, capsys, args):
    loop = _loop(tmp_path)
    assert main([*args, "--loop", str(loop), "--out", str(tmp_path / "s")]) == 2
    assert "no controller 'nope'; the file has pi" in _one_line(capsys.readouterr().err)


def test_an_error_raised_in_a_worker_is_the_same_one_line(tmp_path, capsys):
    extra = '[[variants]]\nname = "a"\nparameters = { Q = 1.0 }\n'
    assert main(["study", "compare", "--loop", str(_loop(tmp_path, extra=extra)), "--workers",
                 "2", "--out", str(tmp_path / "c")]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "plant.parameters.Q: expected a parameter of model 'dc_motor'" in line


def _segfault(x):
    import faulthandler
    import signal

    if x == 1:
        faulthandler.disable()      # (pytest's, inherited by the worker: no dump in the log)
        os.kill(os.getpid(), signal.SIGSEGV)
    return x


def test_a_worker_that_crashes_is_one_error_not_the_pools_traceback():
    from toolbox.analysis.sweep import run_parallel
    from toolbox.errors import SimulationError

    with pytest.raises(SimulationError, match="killed by SIGSEGV"):
        run_parallel(_segfault, range(4), workers=2, progress=False)
    assert run_parallel(_segfault, [0, 2], workers=2, progress=False) == [0, 2]


def test_too_many_workers_is_one_line(tmp_path, capsys):
    assert main(["study", "compare", "--loop", str(_loop(tmp_path)), "--workers", "100000",
                 "--out", str(tmp_path / "c")]) == 2
    assert "--workers 100000: give a whole number from 1 to" in _one_line(capsys.readouterr().err)


def test_a_run_that_would_not_end_is_refused_before_it_starts():
    from toolbox.core import Diagram, Master
    from toolbox.core.library import Constant
    from toolbox.errors import ConfigurationError

    d = Diagram("d")
    d.add(Constant("c", 1.0))
    with pytest.raises(ConfigurationError, match="more than 1e\\+08: it would not end"):
        Master(d, 1e-3).run(1e9)
    with pytest.raises(ConfigurationError, match="is not a finite time"):
        Master(d, 1e-3).run(math.inf)


def test_a_stimulus_table_that_is_a_device_is_refused_at_once(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(LAG_SPEC.format(name="t", extra='stimulus = "table"\ntable = "/dev/zero"'))
    assert main(["test", str(spec)]) == 2
    assert "'/dev/zero' is a character device: give a regular file" in \
        _one_line(capsys.readouterr().err)
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    assert main(["test", str(link)]) == 2
    assert "is a character device" in _one_line(capsys.readouterr().err)


def test_an_output_folder_holding_the_current_folder_is_refused(tmp_path, capsys, monkeypatch):
    loop = _loop(tmp_path)
    assert main(["study", "step", "--loop", str(loop), "--out", str(tmp_path / "s")]) == 0
    before = sorted(p.name for p in (tmp_path / "s").iterdir())
    monkeypatch.chdir(tmp_path / "s")
    capsys.readouterr()
    for out in (".", ".."):
        assert main(["study", "step", "--loop", str(loop), "--out", out]) == 2
        assert "holds the current folder" in _one_line(capsys.readouterr().err)
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == before


# ------------------------------------------------------- messages
def test_the_report_is_titled_by_the_output_not_its_staging_folder(tmp_path):
    from toolbox.report import output_folder, write_json

    with output_folder(tmp_path / "plan_ok") as folder:
        write_json(folder / "summary.json", {"paths": []})
    head = (tmp_path / "plan_ok" / "index.html").read_text()
    assert "<h1>plan_ok</h1>" in head and ".partial" not in head


def test_a_full_disk_names_the_output_folder_not_the_standard_output(tmp_path):
    import errno

    from toolbox.report import output_folder

    with pytest.raises(OSError) as info:
        with output_folder(tmp_path / "out") as folder:
            (folder / "a.txt").write_text("x")
            # what write(2) raises on a full disk: an errno and no file name
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert info.value.filename == str(tmp_path / "out")
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []


def test_planner_errors_speak_of_points_and_of_the_scenarios_obstacles(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    body = ('start = [{s}]\ngoal = [90.0, 55.0, 70.0]\n[planner]\nmargin = 2.0\n[[obstacles]]\n'
            'type = "box"\nname = "building"\ncover = "sphere+cylinder"\n'
            'lo = [33.98, 26.53, 0.0]\nhi = [56.54, 58.8, 53.69]\n')
    for start, says in (("40.0, 30.0, 30.0", "the start (40, 30, 30) is inside obstacle "
                                              "'building' (box)"),
                        ("33.0, 25.0, 52.0", "the start (33, 25, 52) is outside obstacle "
                                              "'building' (box) but inside its cover")):
        sc.write_text(body.format(s=start))
        assert main(["plan", "--scenario", str(sc), "--out", str(tmp_path / "p")]) == 2
        line = _one_line(capsys.readouterr().err)
        assert says in line and "np.float64" not in line and "Capsule" not in line
    from toolbox.navigation.limit_cycle import PlanningError, plan_2d

    with pytest.raises(PlanningError, match=r"the start \(1, 2\) is inside obstacle 0 "
                                            r"\(centre \(1, 2\), radius 1 m"):
        plan_2d(np.array([1.0, 2.0]), np.array([9.0, 9.0]), [(np.array([1.0, 2.0]), 1.0)])


def test_the_mission_option_the_error_names_is_the_mission_option(tmp_path, capsys):
    assert main(["mission", "--scenario", "fig4_11", "--cruise-speed", "-1", "--out",
                 str(tmp_path / "m")]) == 2
    assert "--cruise-speed: expected a finite number > 0" in _one_line(capsys.readouterr().err)
    assert main(["mission", "--scenario", "fig4_11", "--speed", "-1", "--out",
                 str(tmp_path / "m")]) == 2          # the old spelling, the same option
    assert "--cruise-speed" in _one_line(capsys.readouterr().err)


def test_an_unsafe_compile_cache_is_said_not_replaced_silently(tmp_path):
    import subprocess
    import sys

    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)                    # writable by others: never used
    p = subprocess.run([sys.executable, "-c", "from toolbox.core.compile_cache import cache_dir; "
                        "print(cache_dir(write=True))"], capture_output=True, text=True,
                       env={**os.environ, "TOOLBOX_CACHE": str(cache)})
    assert p.returncode == 0 and str(cache) not in p.stdout
    assert f"TOOLBOX_CACHE={cache} is not used" in p.stderr


# ------------------------------------------------------- signals, hangs, crashes
@pytest.fixture(scope="module")
def crash_fmu(example_fmu):
    return example_fmu("crash")


def _until_said(p, line: str) -> list:
    seen = []
    while True:
        got = p.stderr.readline()
        if not got:
            out = p.stdout.read() if p.stdout else ""
            raise AssertionError(f"the process ended ({p.wait()}) before saying {line!r}: "
                                 f"{seen} {out[-1500:]}")
        seen.append(got)
        if got.strip() == line:
            return seen


def _own_folders(folder: Path, pid: int) -> list:
    """The toolbox folders process ``pid`` left in ``folder`` (the test's own
    temporary directory, :func:`own_tmpdir`)."""
    return list(Path(folder).glob(f"toolbox-*-{pid}-*"))


@pytest.mark.slow
@pytest.mark.parametrize("fuse", ["0", "1"], ids=["python loop", "compiled loop"])
def test_ctrl_c_in_a_slow_fmu_ends_at_the_next_step(tmp_path, crash_fmu, fuse, own_tmpdir):
    """20 ms per step: the compiled loop looks for the signal at every step
    (a chunk is 512 steps, 10 s), so Ctrl-C ends the run at once."""
    import signal
    import time

    from tests.processes import toolbox

    p = toolbox(["fmu", "simulate", str(crash_fmu), "--stop", "100", "--step", "0.1",
                 "--start", "mode=5", "--start", "crash_time=0", "--out",
                 str(tmp_path / "r.csv")], env={"TOOLBOX_FUSE": fuse})
    _until_said(p, "crash: slow")
    t0 = time.perf_counter()
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    took = time.perf_counter() - t0
    assert p.returncode == 130 and err == "toolbox: interrupted\n", err[-2000:]
    assert took < 5.0, took                  # not the 10 s of the chunk
    assert not (tmp_path / "r.csv").exists() and not _own_folders(own_tmpdir, p.pid)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_an_fmu_that_hangs_in_the_process_is_ended_by_the_watchdog(tmp_path, crash_fmu, sig,
                                                                    own_tmpdir):
    import signal

    from tests.processes import toolbox

    p = toolbox(["fmu", "simulate", str(crash_fmu), "--stop", "1", "--start", "mode=6",
                 "--out", str(tmp_path / "r.csv")])
    _until_said(p, "crash: hangs")
    os.killpg(p.pid, getattr(signal, sig))
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + getattr(signal, sig)
    line = _one_line(err)
    assert f"FMU '{crash_fmu}' (block 'fmu') did not return from its call" in line
    assert "--isolate" in line and not _own_folders(own_tmpdir, p.pid)


@pytest.mark.slow
def test_an_fmu_that_crashes_the_process_is_named(tmp_path, crash_fmu):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "toolbox.cli", "fmu", "simulate", str(crash_fmu),
                        "--stop", "1", "--start", "mode=1", "--out", str(tmp_path / "r.csv")],
                       capture_output=True, text=True, env={**os.environ, "TOOLBOX_FUSE": "1"})
    assert p.returncode == -11
    first = p.stderr.splitlines()[0]
    assert first == (f"toolbox: crashed (SIGSEGV) in FMU '{crash_fmu}' (block 'fmu'): an FMU "
                     "that may crash runs safely in a process of its own (--isolate, isolate "
                     "= true)")
    assert "Fatal Python error: Segmentation fault" in p.stderr      # faulthandler's traceback
    assert not (tmp_path / "r.csv").exists()


def _cpu(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text()
    f = f[f.rindex(")") + 2:].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.compile
@pytest.mark.slow
def test_ctrl_c_inside_cvode_is_one_line_and_keeps_the_previous_output(tmp_path):
    """CVode calls back into Python (FMPy's ctypes callbacks), where an
    exception used to be printed and dropped: now the interrupt stops CVode
    and ends the command with its one line; the output written before stays."""
    import signal

    from tests.processes import toolbox, wait_until
    from toolbox.fmi.examples import build_standalone

    fmu = build_standalone("vanderpol", tmp_path, 2)
    out = tmp_path / "r.csv"
    args = ["fmu", "simulate", str(fmu), "--interface", "me", "--solver", "cvode", "--out",
            str(out)]
    p = toolbox([*args, "--stop", "1"])
    assert p.wait(timeout=120) == 0
    before = out.read_bytes()
    p = toolbox([*args, "--stop", "100000", "--step", "0.001"])
    wait_until(lambda: _cpu(p.pid) > 3.0, 120, "the run inside CVode (its CPU time)")
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err == "toolbox: interrupted\n", err[-3000:]
    assert out.read_bytes() == before


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_pytest_on_a_requirement_file_ends_at_a_signal_and_leaves_nothing(tmp_path, crash_fmu,
                                                                           sig, own_tmpdir):
    """The pytest plugin running a slow FMU (20 ms per step) in the compiled
    loop: Ctrl-C ends the session at the next step; SIGTERM too (as an
    interrupt: the FMU closed, its extracted folder removed)."""
    import signal
    import subprocess
    import sys

    def sigint_default():           # (not born blocked: pytest would never unblock it)
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    spec = tmp_path / "slow.toml"
    spec.write_text(f'[[test]]\nname = "slow"\nfmu = "{crash_fmu}"\noutput = "y"\n'
                    'duration = 100.0\nstep = 0.1\nstart = { mode = 5, crash_time = 0.0 }\n')
    p = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider",
                          str(spec)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, preexec_fn=sigint_default, start_new_session=True,
                         env={**os.environ, "TOOLBOX_FUSE": "1"})
    _until_said(p, "crash: slow")
    import time

    t0 = time.perf_counter()
    os.killpg(p.pid, getattr(signal, sig))
    out, err = p.communicate(timeout=60)
    assert time.perf_counter() - t0 < 5.0            # not the 10 s of a chunk
    assert p.returncode == 2 and "KeyboardInterrupt" in out, (p.returncode, out[-2000:])
    assert not _own_folders(own_tmpdir, p.pid)


@pytest.mark.slow
def test_ctrl_c_of_a_parallel_test_run_leaves_no_folder_of_its_workers(tmp_path, crash_fmu,
                                                                       own_tmpdir):
    """Two slow FMU tests in two pool workers: Ctrl-C kills the workers (they
    cannot clean up); the parent removes what they had extracted."""
    import signal

    from tests.processes import _stats, toolbox

    spec = tmp_path / "slow.toml"
    spec.write_text("".join(
        f'[[test]]\nname = "slow{k}"\nfmu = "{crash_fmu}"\noutput = "y"\nduration = 100.0\n'
        'step = 0.1\nstart = { mode = 5, crash_time = 0.0 }\n' for k in (1, 2)))
    p = toolbox(["test", str(spec), "--workers", "2"])
    _until_said(p, "crash: slow")
    workers = [pid for pid, f in _stats() if int(f[1]) == p.pid]
    # a worker's FMU is extracted: it runs
    assert any(_own_folders(own_tmpdir, w) for w in workers)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.endswith("toolbox: interrupted\n"), err[-2000:]
    assert [w for w in workers if _own_folders(own_tmpdir, w)] == []
