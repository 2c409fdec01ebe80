"""One comparison for every plant (toolbox.analysis.compare): the
quad-rotor's cases and a loop file's controllers go through the same engine
and give the same rows; a run's outcome follows its figures."""
import json
import math

import pytest

from toolbox.analysis.compare import OUTCOMES, loop_compare_study, outcome, table
from toolbox.analysis.studies import Case, compare_study
from toolbox.resources import studies_dir


def _row(status="finished", settle=1.0, diverged=False, tilt=0.1, sat=0.0, at_limit=None):
    return {"controller": "c", "variant": "nominal", "status": status,
            "figures": {"y": {"diverged": diverged, "settling_to_target_s": settle,
                              "rise_to_target_s": 0.5, "overshoot_of_target_percent": 1.0,
                              "final_value": 1.0, "steady_state_error": 0.0, "iae": 0.1}},
            "saturation_s": at_limit or {},
            "common": {"peak_tilt_rad": tilt, "time_in_saturation_s": sat}}


def test_an_outcome_is_the_worst_that_became_of_the_run():
    assert outcome(_row()) == "settled"
    assert outcome(_row(sat=0.2)) == "saturated"              # a rotor at its limit
    assert outcome(_row(at_limit={"u": 0.1})) == "saturated"  # a loop file's limited input
    assert outcome(_row(settle=math.nan, sat=0.2)) == "not settled"
    assert outcome(_row(settle=math.nan, tilt=math.pi / 2 + 1e-3)) == "tumbled"
    assert outcome(_row(tilt=math.pi / 2)) == "settled"        # upright at exactly pi/2 is not past it
    assert outcome(_row(diverged=True, tilt=3.0)) == "diverged"
    assert outcome(_row(status="diverged: NaN in plant.pos")) == "diverged"
    assert OUTCOMES[0] == "settled" and OUTCOMES[-1] == "diverged"


def test_the_table_says_per_output_what_did_not_settle():
    r = _row()
    r["figures"]["z"] = dict(r["figures"]["y"], settling_to_target_s=math.nan)
    lines = table([r]).splitlines()
    assert len(lines) == 4 and "| step |" not in lines[0]
    assert "| c | nominal | y | settled |" in lines[2] and "| c | nominal | z | not settled |" in lines[3]
    two = table([dict(r, step="x 1"), dict(r, step="xyz 10")]).splitlines()
    assert "| controller | step | variant |" in two[0] and "| c | xyz 10 | nominal | y |" in two[4]


@pytest.mark.slow
def test_the_quadrotors_case_and_its_loop_file_give_the_same_row(tmp_path):
    """The comparison's 3D step in wind, as a case and as the run of
    studies/loops/quadrotor.toml, is one run of one engine: the same figures
    to the bit, the same outcome; the loop file's comparison draws the
    variants' chart too."""
    case = compare_study(tmp_path / "case", cases=[Case("pid", "xyz", 10.0, "wind")], workers=1,
                         progress=False)
    loop = loop_compare_study(studies_dir() / "loops" / "quadrotor.toml", tmp_path / "loop",
                              controllers=["pid"], workers=2, progress=False)
    mine = case.rows[0]
    theirs = next(r for r in loop.rows if r["variant"] == "wind")
    for k in ("figures", "common", "targets", "start", "status", "outcome"):
        assert json.dumps(mine[k]) == json.dumps(theirs[k]), k
    assert mine["label"] == "pid_xyz_10_wind" and theirs["label"] == "pid_wind"
    assert len(loop.rows) == 1 + 8 and (tmp_path / "loop" / "figures.png").is_file()
    assert sorted(sum(loop.outcomes.values(), [])) == sorted(r["label"] for r in loop.rows)
    saved = json.loads((tmp_path / "loop" / "summary.json").read_text())
    assert [(r["label"], r["outcome"]) for r in saved["runs"]] == [
        (r["label"], r["outcome"]) for r in loop.rows] and saved["controllers"] == {"pid": "pid"}


def test_a_comparison_of_no_runs_is_refused_before_any_output(tmp_path):
    from toolbox.analysis.compare import compare
    from toolbox.errors import ToolboxError

    with pytest.raises(ToolboxError, match="a comparison of no runs"):
        compare([], tmp_path / "c", title="nothing")
    assert not (tmp_path / "c").exists()
