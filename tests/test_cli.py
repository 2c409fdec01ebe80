"""The toolbox command: fmu info and fmu simulate."""
import csv
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from toolbox.cli import main


@pytest.fixture(scope="module")
def lag_fmu(example_fmu):
    return example_fmu("lag")


@pytest.mark.slow
def test_fmu_info_lists_variables_and_default_experiment(lag_fmu, capsys):
    assert main(["fmu", "info", str(lag_fmu)]) == 0
    out = capsys.readouterr().out
    assert "FMI 2.0, co-simulation" in out
    assert "stop 10.0 s, step 0.01 s" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()
            if line.startswith("  ") and not line.startswith("  name")}
    assert rows["u"][:3] == ["u", "input", "Real"]
    assert rows["T"][:5] == ["T", "parameter", "Real", "s", "1.0"]
    assert rows["y"][1] == "output"


def test_fmu_simulate_writes_time_and_outputs(lag_fmu, tmp_path):
    out = tmp_path / "lag.csv"
    assert main(["fmu", "simulate", str(lag_fmu), "--stop", "2", "--step", "0.05",
                 "--start", "T=0.5", "u=2.0", "--out", str(out)]) == 0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time", "y"]
    data = np.array(rows[1:], dtype=float)
    assert data[-1, 0] == pytest.approx(2.0) and len(data) == 41
    np.testing.assert_allclose(data[:, 1], 2 * (1 - np.exp(-data[:, 0] / 0.5)), atol=1e-12)


def test_fmu_simulate_uses_the_default_experiment(lag_fmu, capsys):
    assert main(["fmu", "simulate", str(lag_fmu), "--start", "u=1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 1 + 1001
    t, y = map(float, lines[-1].split(","))
    assert t == pytest.approx(10.0) and y == pytest.approx(1 - math.exp(-10), rel=1e-12)


def test_cli_errors_are_one_clear_line(lag_fmu, tmp_path, capsys):
    assert main(["fmu", "simulate", str(lag_fmu), "--start", "tau=1"]) == 2
    err = capsys.readouterr().err
    assert "no parameter or input of that name" in err and "Traceback" not in err
    (tmp_path / "x.fmu").write_text("not a zip")
    assert main(["fmu", "info", str(tmp_path / "x.fmu")]) == 2
    assert "is not a zip archive" in capsys.readouterr().err
    assert main(["fmu", "simulate", str(lag_fmu), "--stop", "1.003", "--step", "0.01"]) == 2
    assert "whole number of steps" in capsys.readouterr().err


def test_linearize_prints_named_matrices_and_writes_json(tmp_path, capsys):
    import json

    from toolbox.plants import build_model, hover

    out = tmp_path / "lin.json"
    assert main(["linearize", "quadrotor", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "A (12 x 12)" in text and "B (12 x 4)" in text and "thetadot" in text
    doc = json.loads(out.read_text())
    assert set(doc) >= {"A", "B", "C", "D", "states", "inputs", "outputs", "parameters"}
    m = build_model()
    ss = m.linearize(*hover(m))
    np.testing.assert_allclose(np.array(doc["A"]), ss.A)
    np.testing.assert_allclose(np.array(doc["B"]), ss.B)
    assert doc["states"][4] == "theta" and doc["inputs"] == ["F1", "F2", "F3", "F4"]
    assert doc["parameters"]["m"] == {"value": 0.65, "unit": "kg"}


@pytest.mark.compile
@pytest.mark.slow
def test_export_writes_a_valid_fmu(tmp_path, capsys):
    from fmpy.validation import validate_fmu

    out = tmp_path / "q.fmu"
    assert main(["export", "quadrotor", "--fmi", "3", "--out", str(out)]) == 0
    assert "FMI 3.0 model exchange and co-simulation, 12 states" in capsys.readouterr().out
    assert validate_fmu(str(out)) == []
    assert main(["export", "quadrotor", "--vehicle", "nosuch", "--out", str(out)]) == 2
    assert "no vehicle file" in capsys.readouterr().err


@pytest.mark.parametrize("args,match", [
    (["--stop", "nan"], "--stop nan is not a finite number of seconds"),
    (["--stop", "inf"], "--stop inf is not a finite number"),
    (["--stop", "1e300"], "steps, more than 1e+08: shorten the run or take a larger step"),
    (["--step", "0"], "--step 0.0 must be a positive number"),
    (["--stop", "-1"], "--stop -1.0 must be after the start time"),
])
def test_fmu_simulate_refuses_impossible_runs(lag_fmu, capsys, args, match):
    assert main(["fmu", "simulate", str(lag_fmu), *args]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_outputs_that_cannot_be_written_are_one_line(lag_fmu, tmp_path, capsys):
    (tmp_path / "d.csv").mkdir()
    assert main(["fmu", "simulate", str(lag_fmu), "--out", str(tmp_path / "d.csv")]) == 2
    assert f"Is a directory, not a file: '{tmp_path / 'd.csv'}'" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["fmu", "simulate", str(lag_fmu), "--out", str(blocker / "r.csv")]) == 2
    assert f"'{blocker / 'r.csv'}'" in capsys.readouterr().err


def test_ctrl_c_stops_a_sweep_at_once(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) once the
    pool's workers run (a known point: the group holds the two workers) in
    `study compare` cancels the queued runs: exit 130 in about a second, one
    line, no traceback from the workers."""
    from tests.processes import group_alive, toolbox, wait_until

    p = toolbox(["study", "compare", "--out", str(tmp_path / "cmp"), "--workers", "2"])
    wait_until(lambda: len(group_alive(p.pid)) >= 3, 120, "the pool's two workers run")
    t0 = time.perf_counter()
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130 and "Traceback" not in err, err[-2000:]
    assert err.strip().splitlines()[-1] == "toolbox: interrupted"
    assert time.perf_counter() - t0 < 5.0  # not the remaining runs (about 60 s)


@pytest.mark.slow
def test_study_margins_prints_the_smallest_margins_and_writes_the_table(tmp_path, capsys):
    from toolbox.analysis.margins import hover_loop

    assert main(["study", "margins", "--controllers", "pid,lqr", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    hl = hover_loop("pid")
    gm = min(hl.margins(p)["gain_margin"] for p in hl.points)
    assert f"pid: smallest gain margin {gm:.2f}" in out
    assert (tmp_path / "table.md").is_file() and (tmp_path / "bode.png").is_file()
    assert main(["study", "margins", "--controllers", "pid,nope", "--out",
                 str(tmp_path / "x")]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("args, message", [
    (["study", "step", "--size", "nan"], "--size nan: give a non-zero step"),
    (["study", "step", "--size", "inf"], "--size inf: give a non-zero step"),
    (["study", "step", "--size", "1e6"], "at most 1000 m"),
    (["study", "step", "--axis", "yaw", "--size", "7"], "at most 3.14159 rad"),
    (["study", "compare", "--scheduler", "notaurl"], "give it as tcp://HOST:PORT"),
])
def test_study_arguments_that_cannot_run_are_one_line(tmp_path, capsys, args, message):
    assert main([*args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_missions_and_plans_that_cannot_be_are_refused_before_anything_is_written(tmp_path,
                                                                                  capsys):
    same = tmp_path / "same.toml"
    same.write_text('start = [10.0, 10.0, 10.0]\ngoal = [10.0, 10.0, 10.0]\n')
    assert main(["mission", "--scenario", str(same), "--out", str(tmp_path / "m")]) == 2
    assert "nothing to fly" in capsys.readouterr().err
    cap = tmp_path / "cap.toml"
    cap.write_text('start = [0.0, 0.0, 10.0]\ngoal = [50.0, 0.0, 10.0]\n[[obstacles]]\n'
                   'type = "capsule"\np0 = [25.0, 0.0, 10.0]\np1 = [25.0, 0.0, 10.0]\n'
                   'radius = 3.0\n')
    assert main(["plan", "--scenario", str(cap), "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "capsule ends p0 = p1 = (25.0, 0.0, 10.0)" in err and "Traceback" not in err
    assert not (tmp_path / "m").exists() and not (tmp_path / "p").exists()


@pytest.mark.slow
def test_a_mission_too_short_to_fly_prints_dashes_not_a_traceback(tmp_path, capsys):
    short = tmp_path / "short.toml"
    short.write_text('start = [0.0, 0.0, 10.0]\ngoal = [50.0, 0.0, 10.0]\n[mission]\n'
                     'stop_time = 0.05\n')
    assert main(["mission", "--scenario", str(short), "--out", str(tmp_path / "m")]) == 1
    captured = capsys.readouterr()
    assert "reached False, arrival - s" in captured.out and "speed variation -" in captured.out
    # a flight that does not arrive is not a success (exit 1), and says so
    assert "did not reach the goal in 0.1 s" in captured.err and "Traceback" not in captured.err


def test_ctrl_c_ends_a_mission_at_once_with_one_line(tmp_path):
    """SIGINT sent the moment the process exists (held back by the signal
    mask it is born with until the toolbox handles it, so the moment is
    known): exit 130 with one line, and nothing written (the output folder
    is put in place only at the end). The random moments of the whole run are
    in tests/test_runtime.py."""
    from tests.processes import toolbox

    out = tmp_path / "m"
    p = toolbox(["mission", "--scenario", "fig4_11", "--out", str(out)])
    os.killpg(p.pid, signal.SIGINT)                  # as a terminal: the compiler too
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err == "toolbox: interrupted\n", err[-2000:]
    assert not out.exists()


@pytest.mark.slow
def test_a_closed_pipe_ends_the_printout_quietly(lag_fmu):
    import subprocess
    import sys

    p = subprocess.run(f"{sys.executable} -m toolbox.cli fmu simulate {lag_fmu} --stop 50 "
                       "--step 0.001 | head -2", shell=True, capture_output=True, text=True)
    assert len(p.stdout.splitlines()) == 2 and p.stderr == "", p.stderr


def _commands(parser, path=()):
    import argparse

    yield path, parser
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _commands(sp, (*path, name))


def test_every_option_of_every_command_explains_itself(capsys):
    """A walk over every command: each option and argument has help text,
    each command an example, and --help prints them (defaults included)."""
    import argparse

    from toolbox.cli import EXAMPLES, _parser

    missing, commands = [], list(_commands(_parser()))
    assert len(commands) > 20
    for path, p in commands:
        for a in p._actions:
            if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) \
                    and not a.help:
                missing.append(f"{' '.join(path)} {'/'.join(a.option_strings) or a.dest}")
        if " ".join(path) not in EXAMPLES:
            missing.append(f"{' '.join(path) or 'toolbox'}: no example")
    assert missing == []
    assert main(["study", "compare", "--help"]) == 0
    out = capsys.readouterr().out
    assert "(default: studies/out/compare)" in out and "examples:\n  toolbox study compare" in out


def test_every_example_parses_as_written():
    """The examples under --help name real commands and options (parsed by
    the command line's own parser; nothing runs)."""
    import shlex

    from toolbox.cli import EXAMPLES, _parser

    ap = _parser()
    for path, text in EXAMPLES.items():
        for line in text.splitlines():
            argv = shlex.split(line)
            assert argv[0] == "toolbox", line
            args = ap.parse_args(argv[1:])
            assert callable(args.func), line
            if path:
                assert argv[1:1 + len(path.split())] == path.split() or path in ("fmu", "study",
                                                                                  "fuzzy", "ssp")


def test_example_names_are_accepted_wherever_an_fmu_path_is(capsys):
    """`example:NAME[:VERSION]` opens one of the toolbox's example FMUs in
    the block, the command line and step_response; a wrong name is one line
    listing the examples."""
    from toolbox.fmi import FmuBlock
    from toolbox.testing import step_response

    blk = FmuBlock("example:gain", "g", {"k": 3.0})
    try:
        assert [p.name for p in blk.inputs] == ["u"]
    finally:
        blk.close()
    assert main(["fmu", "info", "example:statespace:3"]) == 0
    assert "FMI 3.0" in capsys.readouterr().out
    r = step_response(fmu="example:gain", input="u", output="y", size=2.0, duration=0.1,
                      step=0.01, start={"k": 1.5})
    assert r.target["y"] == 3.0
    assert main(["fmu", "simulate", "example:nosuch"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no example FMU 'nosuch': the examples are lag" in err
    assert main(["fmu", "info", "example:statespace:2"]) == 2
    assert "exists for FMI 3" in capsys.readouterr().err


@pytest.mark.compile
def test_example_fmus_are_rebuilt_when_their_sources_change(monkeypatch):
    """The built examples are kept per digest of their sources: the same
    sources give the same file; changed sources (a new digest) a new build,
    never a stale one; our stand-ins carry their own names, not the
    Reference FMUs'."""
    from fmpy import read_model_description

    import toolbox.fmi.examples as ex

    a = Path(ex.resolve_example("example:vanderpol:2"))
    assert Path(ex.resolve_example("example:vanderpol:2")) == a
    assert a.parent.name == ex._sources_digest()
    assert read_model_description(str(a)).modelName == "TbVanDerPol"
    monkeypatch.setattr(ex, "_sources_digest", lambda: "0" * 12)
    b = Path(ex.resolve_example("example:vanderpol:2"))
    assert b != a and b.parent.name == "0" * 12 and b.is_file()


@pytest.mark.slow
def test_monte_carlo_counts_its_flights_on_a_terminal(tmp_path):
    """``toolbox study montecarlo`` under a pseudo-terminal draws its progress
    in flights (done / total, rate, time left): two different counts of the
    1,000 flights are read from what it writes, before the summary."""
    from tests.terminal import under_terminal

    status, text, counts = under_terminal(["study", "montecarlo", "--samples", "500",
                                           "--controllers", "pid,lqr", "--out",
                                           str(tmp_path / "mc")], tmp_path,
                                          counts=r"(\d+)/1000 \[")
    assert status == 0, text[-2000:]
    assert len(counts) >= 2, text[-2000:]
    assert "flight/s" in text or "s/flight" in text
    assert "500 flights per controller" in text


COUNT = r"(\d+)/{total} \["
BAR = r"\d+/{total} \[\d\d:\d\d<\d\d:\d\d, +[\d.]+(?:s/{unit}|{unit}/s)\]"
LINE = r"(\d+)/{total} .*\[\d+ s, [\d.]+ (?:s/{unit}|{unit}/s), at most \d+ s left\]"
LOOPS = Path(__file__).resolve().parents[1] / "studies" / "loops"
SPECS = Path(__file__).resolve().parents[1] / "studies" / "specs"


def _bar(total, unit):
    return COUNT.format(total=total), BAR.format(total=total, unit=unit)


def _line(total, unit):
    return LINE.format(total=total, unit=unit), LINE.format(total=total, unit=unit)


@pytest.mark.slow
@pytest.mark.parametrize("args, counts, enough", [
    (["study", "compare", "--out", "out"], _bar(56, "run"), 0),
    (["tune", "--controller", "pid", "--max-evaluations", "3", "--out", "out"],
     _line(3, "evaluation"), 0),
    (["tune", "--loop", str(LOOPS / "dcmotor.toml"), "--controller", "pi",
      "--max-evaluations", "3", "--out", "out"], _line(3, "evaluation"), 0),
    (["test", str(SPECS / "fmu_lag.toml"), "--out", "out"], _bar(2, "run"), 0),
    (["mission", "--scenario", "fig4_11", "--plant", "fmu", "--out", "out"],
     _bar(40000, "step"), 0),
    (["plan", "--scenario", "fig2_13", "--out", "out"], _bar(4, "stage"), 0),
    (["demo", "--out", "out"], _bar(14, "part"), 3),
], ids=["compare", "tune", "tune loop", "test", "mission", "plan", "demo"])
def test_every_long_command_draws_its_progress_on_a_terminal(tmp_path, args, counts, enough):
    """Under a pseudo-terminal each long command draws done / total, and two
    different counts of it are read, with its rate and the time left (the
    demo is interrupted once three counts are read: it need not end)."""
    import re

    from tests.terminal import under_terminal

    count, full = counts
    status, text, seen = under_terminal(args, tmp_path, counts=count, enough=enough)
    assert len(seen) >= 2, text[-3000:]
    assert re.search(full, text), text[-3000:]           # the rate and the time left
    assert status == (130 if enough else 0), text[-3000:]
