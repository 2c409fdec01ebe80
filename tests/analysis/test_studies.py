"""The comparison study: every controller on the same plant, reproducible,
and the Dask path giving the same numbers as the local pool."""
import json
from dataclasses import replace

import numpy as np
import pytest

from toolbox.analysis.studies import Case, compare_cases, compare_study, run_case
from toolbox.analysis.sweep import run_parallel
from toolbox.cli import main


def _figures(results):
    return [(r.case, r.figures, replace(r.common, wall_time_s=0.0)) for r in results]


SMALL = [Case("fuzzy", "x", 1.0, stop=4.0), Case("pid", "yaw", 0.5, stop=4.0),
         Case("lqr", "xyz", 10.0, "gust", stop=6.0), Case("pid", "xyz", 10.0, "noise", stop=4.0)]


@pytest.mark.compile
@pytest.mark.slow
def test_runs_are_reproducible_and_pool_equals_serial():
    serial = run_parallel(run_case, SMALL, workers=1, progress=False)
    pooled = run_parallel(run_case, SMALL, workers=2, progress=False)
    np.testing.assert_equal(_figures(serial), _figures(pooled))   # NaN equals NaN here


@pytest.mark.slow
def test_dask_path_gives_the_same_results_as_the_local_path():
    distributed = pytest.importorskip("distributed", reason="dask.distributed is a test "
                                      "dependency: `make install` installs it")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = run_parallel(run_case, SMALL[:2], client=client, progress=False)
        by_address = run_parallel(run_case, SMALL[2:3], scheduler=cluster.scheduler_address,
                                  progress=False)
    local = run_parallel(run_case, SMALL[:3], workers=1, progress=False)
    np.testing.assert_equal(_figures(remote + by_address), _figures(local))


@pytest.mark.slow
def test_compare_writes_every_output(tmp_path):
    """The quad-rotor's comparison writes what a loop file's does
    (toolbox.analysis.compare): a figure per step and variant, the chart
    of the variants, a CSV and a table row per run; its figures are
    run_case's, the same engine's."""
    cases = [c for c in compare_cases() if c.variant in ("nominal", "wind")]
    summary = compare_study(tmp_path, workers=2, progress=False, cases=cases)
    assert len(summary.runs) == len(cases) == 4 * 5 + 4 + 4      # fuzzy, fuzzy_i, pid, lqr
    for name in ("summary.json", "table.md", "figures.png", "steps_x_1.png", "steps_yaw_0_5.png",
                 "steps_xyz_10.png", "steps_xyz_10_wind.png"):
        assert (tmp_path / name).is_file(), name
    labels = [c.label for c in cases]
    assert len(set(labels)) == len(labels)
    assert sorted(p.stem for p in (tmp_path / "runs").glob("*.csv")) == sorted(
        label.replace(".", "_").replace("%", "_") for label in labels)
    data = json.loads((tmp_path / "summary.json").read_text())
    run = next(r for r in data["runs"] if r["label"] == "pid_x_1_nominal")
    assert run["controller"] == "pid" and run["step"] == "x 1" and run["variant"] == "nominal"
    assert set(run["figures"]["x"]) >= {"rise_to_target_s", "settling_to_target_s", "overshoot_of_target_percent",
                                        "steady_state_error", "iae", "itae"}
    assert set(run["common"]) >= {"control_effort_N2s", "peak_tilt_rad", "time_in_saturation_s"}
    assert "wall_time_s" not in run["common"]
    one = run_case(Case("pid", "x", 1.0))
    assert run["figures"]["x"]["iae"] == one.figures["x"]["iae"] and run["outcome"] == one.outcome
    assert run["common"]["peak_tilt_rad"] == one.common.peak_tilt_rad
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["wall_time_s"] > 0 and timing["runs"]["pid_x_1_nominal"] > 0
    table = (tmp_path / "table.md").read_text()
    assert "| fuzzy | xyz 10 | wind | x |" in table
    assert sum(line.startswith("| ") for line in table.splitlines()) == 1 + sum(
        len(r["figures"]) for r in data["runs"])


def test_study_step_command(tmp_path, capsys):
    assert main(["study", "step", "--controller", "lqr", "--axis", "z", "--size", "0.5",
                 "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "summary.json").read_text())
    assert data["case"]["controller"] == "lqr" and data["controller"] == "lqr"
    assert data["figures"]["z"]["steady_state_error"] < 0.05
    assert data["targets"] == {"z": 0.5} and data["outcome"] in ("settled", "saturated")
    assert {"response.csv", "step.png", "table.md"} <= {p.name for p in tmp_path.iterdir()}
    assert main(["study", "step", "--controller", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == "toolbox: error: --controller 'nope' is not one of fuzzy, fuzzy_i, pid, lqr " \
                  "or a PATH.fmu (a loop file's controllers go with --loop FILE)\n"


def test_a_heavier_vehicle_under_the_fuzzy_cascade_is_reported_not_settled():
    """The fuzzy cascade has no integral action: 30 % more mass leaves a
    steady altitude error beyond the 2 % band of the 10 m climb, so the run
    is "not settled" (no settling time, never a bar of some length), while
    the LQR with its position integral settles."""
    fuzzy = run_case(Case("fuzzy", "xyz", 10.0, "mass+30%"))
    z = fuzzy.figures["z"]
    assert abs(z["steady_state_error"]) > 0.02 * 10.0 and np.isnan(z["settling_to_target_s"])
    assert fuzzy.outcome == "not settled"
    lqr = run_case(Case("lqr", "xyz", 10.0, "mass+30%"))
    assert lqr.outcome in ("settled", "saturated")


@pytest.mark.slow
def test_a_comparison_without_an_xyz_step_and_a_failing_plot_keep_their_data(
        tmp_path, capsys, monkeypatch):
    """`--axis x`: a figure per variant and the variants' chart; a plot that
    raises is named in summary.json and on stderr, and every CSV and the
    table are there."""
    import toolbox.analysis.compare as compare

    assert main(["--quiet", "study", "compare", "--axis", "x", "--size", "2",
                 "--controllers", "pid,lqr", "--variants", "nominal,wind",
                 "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("4 runs in") and "4 settled" in out
    assert {"steps.png", "steps_wind.png", "figures.png"} <= {p.name for p in (tmp_path / "a").iterdir()}
    table = (tmp_path / "a" / "table.md").read_text()
    assert "| pid | wind | x | settled |" in table

    def broken(*a, **k):
        raise RuntimeError("no ink")

    monkeypatch.setattr(compare, "loop_figure", broken)
    assert main(["--quiet", "study", "compare", "--axis", "z", "--controllers", "fuzzy",
                 "--variants", "nominal", "--out", str(tmp_path / "b")]) == 0
    assert "a figure failed and was left out (the data are written): steps.png: " \
           "RuntimeError: no ink" in capsys.readouterr().err
    s = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s["figures_failed"] == ["steps.png: RuntimeError: no ink"] and len(s["runs"]) == 1
    assert (tmp_path / "b" / "table.md").is_file() and \
        len(list((tmp_path / "b" / "runs").glob("*.csv"))) == 1


@pytest.mark.slow
def test_the_console_and_the_summary_name_every_run_that_did_not_settle(tmp_path, capsys):
    assert main(["--quiet", "study", "compare", "--axis", "xyz", "--controllers", "fuzzy,pid",
                 "--variants", "mass+30%,thrust-limit", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    s = json.loads((tmp_path / "summary.json").read_text())
    for outcome in ("not settled", "tumbled", "diverged"):
        for label in s["outcomes"].get(outcome, []):
            assert label in out
    assert "fuzzy_xyz_10_mass+30%" in s["outcomes"]["not settled"]
    statuses = {(r["controller"], r["variant"]): r["outcome"] for r in s["runs"]}
    assert statuses["fuzzy", "mass+30%"] == "not settled"
    # the PID's thrust hits its limit and the vehicle leaves the step's range
    assert statuses["pid", "thrust-limit"] in ("tumbled", "diverged")


def test_one_colour_per_controller_and_a_shade_for_its_tuned_gains():
    from toolbox.analysis.compare import colours

    col = colours(["pid", "pid", "lqr", "pid (tuned)", "pid [mine]"])
    assert set(col) == {"pid", "lqr", "pid (tuned)", "pid [mine]"} and col["pid"] != col["lqr"]
    for shade in ("pid (tuned)", "pid [mine]"):
        assert np.allclose(col[shade], 0.55 * np.array(col["pid"]) + 0.45)


@pytest.mark.slow
def test_a_study_files_compare_table_chooses_the_runs(tmp_path, capsys):
    """[compare] in a study file gives the controllers, step and variants;
    an option on the command line overrides its key; a bad key is one line."""
    study = tmp_path / "c.toml"
    study.write_text('[compare]\ncontrollers = ["pid", "lqr"]\naxis = "y"\nsize = 2.0\n'
                     'variants = ["nominal", "mass+30%"]\n')
    assert main(["--quiet", "study", "compare", "--study", str(study),
                 "--out", str(tmp_path / "a")]) == 0
    runs = json.loads((tmp_path / "a" / "summary.json").read_text())["runs"]
    assert sorted((r["controller"], r["variant"], r["step"]) for r in runs) == [
        ("lqr", "mass+30%", "y 2"), ("lqr", "nominal", "y 2"), ("pid", "mass+30%", "y 2"),
        ("pid", "nominal", "y 2")]
    assert main(["--quiet", "study", "compare", "--study", str(study), "--controllers", "pid",
                 "--out", str(tmp_path / "b")]) == 0
    assert len(json.loads((tmp_path / "b" / "summary.json").read_text())["runs"]) == 2
    study.write_text('[compare]\nvariants = ["breeze"]\n')
    capsys.readouterr()
    assert main(["study", "compare", "--study", str(study), "--out", str(tmp_path / "c")]) == 2
    assert f"{study}: compare.variants[0]" in capsys.readouterr().err
