"""`toolbox tune`: the objective against its definition, the optimiser
improving it, the written gain file reproducing the tuned objective when
loaded back, and bad objective files refused with the file and the key."""
import json
from dataclasses import replace

import pytest

from toolbox.analysis.metrics import integral_errors
from toolbox.analysis.studies import Case, case_run, compare_cases
from toolbox.analysis.tuning import evaluate, load_objective, run_cost, start_values, tune
from toolbox.cli import main
from toolbox.control import make_controller
from toolbox.control.fuzzy_controller import GROUPS, apply_design, load_gains
from toolbox.control.pid import load_pid_targets
from toolbox.errors import ToolboxError

SMALL = """
[objective]
stop = 6.0
itae_weight = 1.0
effort_weight = 0.5
penalty_weight = 10.0
failure_cost = 500.0
[[objective.run]]
axis = "z"
size = 1.0
variant = "nominal"
[limits]
overshoot_of_target_percent = 5.0
[optimiser]
max_evaluations = 7
initial_step = 0.4
[parameters.pid]
omega_v = [0.5, 5.0]
omega_p = [0.2, 2.0]
[parameters.fuzzy]
"pos.G" = [0.1, 1.5]
"vel_z.S_e" = [0.06, 1.0]
"""


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    return load_objective(path)


def test_the_objective_is_the_weighted_sum_the_file_describes(small):
    r = case_run(Case("pid", "z", 1.0, stop=6.0))
    terms = run_cost(r, small)
    t, z = r.time[::10], r.y["z"][::10]
    _, itae = integral_errors(t, 1.0 - z)                    # a 100 Hz copy of the response
    assert terms["itae_s2"] == pytest.approx(itae, rel=2e-3)
    over = max(0.0, z.max() - 1.0) * 100
    expected = itae + 0.5 * r.common["control_effort_N2s"] + 10.0 * max(0.0, over / 5 - 1)
    assert terms["cost"] == pytest.approx(expected, rel=2e-3)


@pytest.mark.compile
@pytest.mark.slow
def test_tune_improves_the_objective_and_the_gain_file_reproduces_it(small, tmp_path):
    lines = []
    s = tune("pid", tmp_path / "out", small, workers=1, progress=lines.append)
    assert s["evaluations"] == 7 and len(lines) == 7
    assert s["objective_after"] < s["objective_before"]
    start = load_pid_targets("pid")
    assert s["parameters"]["omega_p"]["before"] == start.omega_p
    # the first evaluation is the design-rule controller
    J0, _ = evaluate("pid", {}, small, workers=1)
    assert J0 == pytest.approx(s["objective_before"], rel=1e-12)
    # the written file, loaded as any gain file, flies the tuned objective
    path = tmp_path / "out" / "pid_tuned.toml"
    J1, _ = evaluate("pid", {}, small, gains=str(path), workers=1)
    assert J1 == pytest.approx(s["objective_after"], rel=1e-9)
    tuned = load_pid_targets(path)
    assert tuned.omega_p == pytest.approx(s["parameters"]["omega_p"]["after"])
    assert tuned.omega_att == start.omega_att                  # not a tuned parameter
    saved = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert saved["objective_after"] == s["objective_after"]
    assert min(h["objective"] for h in saved["history"]) == s["objective_after"]
    for f in ("progress.png", "steps.png", "history.csv"):
        assert (tmp_path / "out" / f).stat().st_size > 100


def test_fuzzy_design_parameters_set_every_module_of_their_group():
    gains, targets = load_gains("seed")
    g2, t2 = apply_design(gains, targets, {"vel_xy.S_e": 0.5, "ti_vel": 2.0})
    assert g2["vel_x"]["S_e"] == g2["vel_y"]["S_e"] == 0.5
    assert g2["vel_z"] == gains["vel_z"] and t2.ti_vel == 2.0 and targets.ti_vel == 1.0
    assert start_values("fuzzy", ["vel_xy.S_e", "k_v"]) == {
        "vel_xy.S_e": gains["vel_x"]["S_e"], "k_v": targets.k_v}
    assert set(GROUPS["pos"]) == {"pos_x", "pos_y", "pos_z"}
    ctrl = make_controller("fuzzy", design={"vel_xy.S_e": 0.5})
    assert ctrl.gains["vel_y"]["S_e"] == 0.5
    pid = make_controller("pid", design={"omega_p": 1.0})
    assert pid.targets == replace(load_pid_targets("pid"), omega_p=1.0)
    with pytest.raises(ToolboxError, match="pid design parameters: omega_q: unknown key; the keys "
                                           "here are: omega_att"):
        make_controller("pid", design={"omega_q": 1.0})
    with pytest.raises(ToolboxError, match=r"pid design parameters: omega_p: expected a finite "
                                           r"number > 0 \[rad/s\] \(position loops\); given true"):
        make_controller("pid", design={"omega_p": True})
    with pytest.raises(ToolboxError, match="unknown fuzzy design parameter 'vel.S_e'"):
        make_controller("fuzzy", design={"vel.S_e": 1.0})
    for bad in (True, -1.0, float("nan")):
        with pytest.raises(ToolboxError, match="fuzzy design parameters: vel_xy.S_e: expected a "
                                               "finite number >= 0"):
            make_controller("fuzzy", design={"vel_xy.S_e": bad})
    with pytest.raises(ToolboxError, match=r"fuzzy design parameters: ti_vel: expected a finite "
                                           r"number > 0 \[s\]"):
        make_controller("fuzzy", design={"ti_vel": 0})


@pytest.mark.parametrize("edit, message", [
    (("stop = 6.0", "stop = true"), r"objective.stop: expected a finite number > 0 and <= 600 "
                                    r"\[s\]; given true"),
    (("stop = 6.0", "stopp = 6.0"), "objective.stopp: unknown key; the keys here are: stop, "),
    (('variant = "nominal"', 'variant = "storm"'),
     r'objective.run\[0\].variant: expected one of "nominal", .*; given "storm"'),
    (("omega_p = [0.2, 2.0]", "omega_p = [2.0, 0.2]"),
     r"parameters.pid.omega_p: expected \[lower, upper\] with lower < upper; given \[2.0, 0.2\]"),
    (("omega_p = [0.2, 2.0]", "omega_p = 0.2"),
     r"parameters.pid.omega_p: expected a list of 2 finite numbers > 0; given 0.2"),
    (("max_evaluations = 7", "max_evaluations = 0"),
     "optimiser.max_evaluations: expected a whole number >= 1; given 0"),
    (("max_evaluations = 7", "max_evaluations = 7.5"),
     "optimiser.max_evaluations: expected a whole number >= 1; given 7.5"),
    (("[parameters.pid]", "[parameters.pdi]"), "parameters.pdi: unknown key; the keys here are: "
                                               "fuzzy, fuzzy_i, pid, lqr"),
])
def test_bad_objective_files_name_the_file_and_the_key(tmp_path, edit, message):
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace(*edit))
    with pytest.raises(ToolboxError, match=message) as err:
        load_objective(path)
    assert "bad.toml" in str(err.value)


def test_a_start_outside_the_bounds_is_refused(tmp_path, capsys):
    path = tmp_path / "o.toml"
    path.write_text(SMALL.replace("omega_p = [0.2, 2.0]", "omega_p = [0.6, 2.0]"))
    assert main(["tune", "--controller", "pid", "--objective", str(path), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "omega_p" in err and "outside its bounds [0.6, 2]" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
    path.write_bytes(b"\xff\xfe stop")
    assert main(["tune", "--controller", "pid", "--objective", str(path), "--out",
                 str(tmp_path / "o")]) == 2
    assert "o.toml, line 1: not UTF-8 text (byte 0xff)" in capsys.readouterr().err


def test_compare_takes_the_tuned_gain_files_of_a_folder(tmp_path):
    with pytest.raises(ToolboxError, match="toolbox tune --controller fuzzy"):
        compare_cases(tuned=tmp_path)
    for c in ("fuzzy", "fuzzy_i", "pid", "lqr"):
        (tmp_path / f"{c}_tuned.toml").write_text("")
    cases = compare_cases(tuned=tmp_path)
    tuned = [c for c in cases if c.gains]
    assert len(tuned) == 4 * 9 and tuned[0].name == "fuzzy (tuned)"
    assert tuned[0].label == "fuzzy_tuned_xyz_10_nominal"


@pytest.mark.slow
def test_margin_limits_add_the_penalty_of_the_loops_at_hover(small):
    from toolbox.analysis.margins import hover_loop

    obj = replace(small, limits=(("min_phase_margin_deg", 60.0), ("min_gain_margin", 10.0)))
    J, runs = evaluate("pid", {"omega_att": 14.0}, obj, workers=1)
    hl = hover_loop("pid", design={"omega_att": 14.0})
    ms = [hl.margins(p) for p in ("u1", "u2", "u3", "u4")]
    pm = min(abs(m["phase_margin_deg"]) for m in ms)
    gm = min(m["gain_margin"] for m in ms)
    assert pm < 60 and gm < 10                 # both limits bite at this bandwidth
    margin = runs[-1]
    assert margin["variant"] == "margins at u1..u4"
    assert margin["penalty"] == pytest.approx((60 - pm) / 60 + (10 - gm) / 10, rel=1e-9)
    assert J == pytest.approx(sum(r["cost"] for r in runs[:-1]) + 10.0 * margin["penalty"])


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["fuzzy", "fuzzy_i", "pid", "lqr"])
def test_the_shipped_tuned_gains_score_what_their_header_says(controller):
    """models/*/<controller>_tuned.toml were made by `toolbox tune` on
    studies/tune.toml: loaded by name, they score the objective their header
    reports (a change of the objective file without a new tuning fails here)."""
    import re

    from toolbox.analysis.studies import tuned_gains

    path = tuned_gains("")[controller]
    from toolbox.plants.vehicle import models_dir
    sub = "fuzzy" if controller.startswith("fuzzy") else "control"
    header = (models_dir() / sub / f"{path}.toml").read_text()
    before, after = map(float, re.search(r"J from ([\d.]+) to ([\d.]+)", header).groups())
    J_tuned, _ = evaluate(controller, {}, load_objective(), gains=path)
    J_rule, _ = evaluate(controller, {}, load_objective())
    assert J_tuned == pytest.approx(after, rel=1e-3)
    assert J_rule == pytest.approx(before, rel=1e-3)
    assert J_tuned < J_rule
