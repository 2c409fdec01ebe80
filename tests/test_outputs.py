"""Output folders are written as a whole: an interrupted command leaves the
previous complete output (or nothing new), a rerun writes the same
summary.json byte for byte, and a folder that is not an earlier output is
never replaced."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.navigation.mission import run_mission
from toolbox.navigation.study import plan_scenario

FILES = {"summary.json", "timing.json", "trajectory.csv", "trajectory.csv.json", "index.html",
         "waypoints.csv", "mission_3d.png",
         "mission_time.png"}


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.mark.slow
def test_sigterm_at_any_point_leaves_the_old_output_or_the_new_one(tmp_path):
    out = tmp_path / "m"
    cmd = [sys.executable, "-m", "toolbox.cli", "mission", "--scenario", "fig4_11", "--out",
           str(out)]
    # a 4 s flight does not arrive (exit 1) but writes its whole output
    assert subprocess.run(cmd + ["--stop-time", "4"], capture_output=True).returncode == 1
    old = _snapshot(out)
    assert set(old) == FILES
    outcomes = set()
    # the stop-and-go flight is the longest (it stops at every waypoint: about
    # 820 s flown, a few seconds of work here after the imports): the delays fall
    # in the imports, the planning, the flight, the plots, and after the end
    for delay in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.5, 60.0):
        p = subprocess.Popen(cmd + ["--mode", "stop", "--stop-time", "1500"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            p.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=30)
        assert "Traceback" not in err, err
        # 143: our handler unwound the run; -15: killed before Python installed it
        assert p.returncode in (0, 128 + signal.SIGTERM, -signal.SIGTERM), (p.returncode, err)
        now = _snapshot(out)
        if now == old:
            outcomes.add("old")
        else:       # the new run, whole: every file, its own summary
            assert set(now) == FILES
            assert json.loads(now["summary.json"])["mode"] == "stop"
            outcomes.add("new")
            old = now
        assert sorted(q.name for q in tmp_path.iterdir()) == ["m"]     # no partial folder
    assert outcomes == {"old", "new"}, outcomes     # interrupted, then one to its end


@pytest.mark.slow
def test_reruns_write_the_same_summary_byte_for_byte(tmp_path):
    for k in (1, 2):
        run_mission("fig4_18", out=tmp_path / f"m{k}", stop_time=8.0, jit=False)
        plan_scenario("fig2_11", tmp_path / f"p{k}")
        assert main(["study", "step", "--controller", "pid", "--axis", "z", "--out",
                     str(tmp_path / f"s{k}")]) == 0
    for name in ("m", "p", "s"):
        first = (tmp_path / f"{name}1" / "summary.json").read_bytes()
        assert first == (tmp_path / f"{name}2" / "summary.json").read_bytes(), name
        assert b"wall" not in first and b"real_time_factor" not in first
        assert (tmp_path / f"{name}1" / "timing.json").is_file()
    # the same in place: the second run replaces the first whole
    before = (tmp_path / "m1" / "summary.json").read_bytes()
    run_mission("fig4_18", out=tmp_path / "m1", stop_time=8.0, jit=False)
    assert (tmp_path / "m1" / "summary.json").read_bytes() == before


@pytest.mark.slow
def test_a_folder_that_is_not_an_output_is_never_replaced(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my own file")
    assert main(["plan", "--scenario", "fig2_11", "--out", str(mine)]) == 2
    err = capsys.readouterr().err
    assert err == f"toolbox: error: output folder '{mine}' holds files that are not an " \
                  "earlier toolbox output (it has no summary.json), and the output replaces " \
                  "the folder whole: give a new or empty folder\n"
    assert [p.name for p in mine.iterdir()] == ["notes.txt"]
    (tmp_path / "f").write_text("x")
    assert main(["plan", "--scenario", "fig2_11", "--out", str(tmp_path / "f")]) == 2
    assert "is a file" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["plan", "--scenario", "fig2_11", "--out", str(empty)]) == 0
    assert (empty / "summary.json").is_file()


def test_outputs_have_the_modes_of_ordinary_files(tmp_path):
    mask = os.umask(0o022)
    try:
        plan_scenario("fig2_11", tmp_path / "p")
    finally:
        os.umask(mask)
    assert (tmp_path / "p").stat().st_mode & 0o777 == 0o755
    for f in (tmp_path / "p").iterdir():
        assert f.stat().st_mode & 0o777 == 0o644, f


@pytest.mark.slow
def test_a_run_too_large_for_the_memory_is_refused(standalone_statespace, capsys, monkeypatch):
    """The recorded result must fit in half the memory available; the machine
    here has plenty, so a small one is what sysconf reports."""
    real = os.sysconf
    monkeypatch.setattr(os, "sysconf", lambda name: 1000 if name == "SC_AVPHYS_PAGES"
                        else real(name))
    t0 = time.perf_counter()
    assert main(["fmu", "simulate", str(standalone_statespace), "--stop", "1000",
                 "--step", "0.001", "--start", "n=8"]) == 2
    err = capsys.readouterr().err
    assert "the run records 1e+06 samples of 8 values, 0.072 GB, more than half the memory " \
           "available (0.0041 GB): shorten the run or take a larger step" in err, err
    assert time.perf_counter() - t0 < 10


@pytest.fixture
def standalone_statespace(tmp_path):
    from toolbox.fmi.examples import build_standalone

    return build_standalone("statespace", tmp_path, 3)


@pytest.mark.slow
def test_every_csv_a_study_writes_is_numeric_and_matches_its_run(tmp_path):
    """Plan, comparison and requirement outputs: every CSV loads with
    numpy.loadtxt after its one header line, and a value of each matches the
    run that wrote it (the start of the path, the last time of a response)."""
    from toolbox.cli import main
    from toolbox.navigation.scenario import load_scenario

    assert main(["--quiet", "plan", "--scenario", "fig2_11", "--out", str(tmp_path / "p")]) == 0
    assert main(["--quiet", "study", "compare", "--axis", "z", "--controllers", "pid",
                 "--variants", "nominal", "--out", str(tmp_path / "c")]) == 0
    spec = tmp_path / "s.toml"
    spec.write_text('[[test]]\nname = "lag"\nfmu = "example:lag"\ninput = "u"\noutput = "y"\n'
                    'duration = 2.0\nstep = 0.01\n[test.require]\novershoot_max_pct = 1.0\n')
    assert main(["--quiet", "test", str(spec), "--out", str(tmp_path / "t")]) == 0
    files = sorted(tmp_path.rglob("*.csv"))
    assert len(files) >= 3
    for f in files:
        data = np.loadtxt(f, delimiter=",", skiprows=1, ndmin=2)
        assert data.size and np.all(np.isfinite(data)), f
    wp = np.loadtxt(tmp_path / "p" / "waypoints.csv", delimiter=",", skiprows=1, ndmin=2)
    np.testing.assert_allclose(wp[0, -3:], load_scenario("fig2_11").starts[0], atol=1e-9)
    resp = np.loadtxt(next((tmp_path / "c" / "runs").glob("*.csv")), delimiter=",",
                      skiprows=1)
    assert resp[-1, 0] == pytest.approx(15.0, abs=1e-9)      # the case's stop
    lag = np.loadtxt(next((tmp_path / "t" / "responses").glob("*.csv")), delimiter=",",
                     skiprows=1)
    assert lag[-1, 0] == pytest.approx(2.0) and lag[-1, 1] == pytest.approx(1 - np.exp(-2.0),
                                                                           rel=1e-3)
