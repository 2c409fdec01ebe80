"""The one objective of both tuners (toolbox.analysis.objective): each term
by hand on runs whose figures are given, as studies/tune.toml and a loop
file's [objective] document them."""
import math

import pytest

from toolbox.analysis.objective import RunRecord, Weights, run_terms


def _fig(itae, overshoot=0.0, settling=1.0, reached=True, diverged=False):
    return {"itae": itae, "overshoot_of_target_percent": overshoot,
            "settling_to_target_s": settling, "reached": reached, "diverged": diverged}


def test_the_terms_of_a_loop_file_by_hand():
    """ITAE over |step|, overshoot beyond 5 % at 10 per percent, settling
    (an unsettled output counts the run's length), time at the limits, and
    1000 per failed output whose other terms are left out."""
    run = RunRecord({"a": _fig(0.6, overshoot=7.0, settling=2.0),
                     "b": _fig(0.9, overshoot=1.0, settling=math.nan),
                     "c": _fig(math.nan, overshoot=math.nan, reached=False, diverged=True)},
                    spans={"a": 2.0, "b": -3.0, "c": 1.0}, duration=10.0,
                    saturation_s={"u": 0.25, "v": 0.5})
    w = Weights(itae_weight=2.0, overshoot_limit=5.0, overshoot_weight=10.0,
                settling_weight=0.1, saturation_weight=4.0, failure_penalty=1000.0)
    t = run_terms(run, w)
    assert t["itae_s2"] == pytest.approx(0.6 / 2 + 0.9 / 3)
    assert t["settling_s"] == pytest.approx(2.0 + 10.0)
    assert t["overshoot_beyond_limit_percent"] == pytest.approx(2.0)
    assert t["failed_outputs"] == ["c"] and t["failed"]
    assert t["cost"] == pytest.approx(2.0 * 0.6 + 0.1 * 12.0 + 10.0 * 2.0 + 4.0 * 0.75 + 1000.0)


def test_the_limits_and_the_failure_cost_of_tune_toml_by_hand():
    """A maximum exceeded costs penalty_weight (value / limit - 1), on the
    worst output and on the model's own figures; a failed run costs
    failure_cost whatever its terms."""
    common = {"control_effort_N2s": 3.0, "peak_tilt_rad": 0.6, "time_in_saturation_s": 0.1}
    w = Weights(itae_weight=1.0, effort_weight=0.5, penalty_weight=50.0, failure_cost=1000.0,
                limits=(("overshoot_of_target_percent", 5.0), ("peak_tilt_rad", 0.4),
                        ("time_in_saturation_s", 0.5)))
    run = RunRecord({"x": _fig(1.0, overshoot=8.0), "z": _fig(2.0, overshoot=2.0)},
                    {"x": 2.0, "z": 10.0}, duration=15.0, common=common)
    t = run_terms(run, w)
    penalty = (8.0 / 5.0 - 1.0) + (0.6 / 0.4 - 1.0)
    assert t["penalty"] == pytest.approx(penalty)
    assert t["cost"] == pytest.approx(1.0 / 2 + 2.0 / 10 + 0.5 * 3.0 + 50.0 * penalty)
    assert not t["failed"]
    stopped = RunRecord(run.figures, run.spans, "diverged: a NaN", 15.0, common=common)
    never = RunRecord({"x": _fig(1.0, reached=False)}, {"x": 2.0}, duration=15.0,
                      common=common)
    assert run_terms(stopped, w)["cost"] == run_terms(never, w)["cost"] == 1000.0
