"""The dissertation's ray-tracing planner as written (Sec. 2.5.2) beside
ours, and ours never longer than the extended limit-cycle method."""
import json

import numpy as np
import pytest

from toolbox.navigation import Cylinder, PlanningError, Sphere, plan_extended, plan_path
from toolbox.navigation.dissertation import plan_dissertation
from toolbox.navigation.scenario import load_scenario
from toolbox.navigation.study import random_sphere_scenarios


def test_the_distance_rule_picks_the_shorter_way_out_of_the_cover():
    """Sec. 2.5.2: from the line's point nearest the centre, up to the top
    against sideways to the side. A tall thin tower (50 m up, 5 m aside)
    is passed beside; a low wide one (2 m up, 30 m aside) is passed over."""
    P, G = (0.0, 0.0, 50.0), (100.0, 0.0, 50.0)
    tall = plan_dissertation(P, G, [Cylinder((50.0, 0.0, 0.0), 5.0, 100.0)])
    assert tall.rule[0]["up_m"] == pytest.approx(50.0)
    assert tall.rule[0]["side_m"] == pytest.approx(5.0)
    assert tall.choice == {0: "beside"}
    low = plan_dissertation(P, G, [Cylinder((50.0, 0.0, 0.0), 30.0, 52.0)])
    assert low.rule[0]["up_m"] == pytest.approx(2.0)
    assert low.rule[0]["side_m"] == pytest.approx(30.0)
    assert low.choice == {0: "over"}


def test_over_runs_in_the_vertical_plane_on_the_midpoint_circle():
    """A sphere centred on the line: the chord is the diameter, the circle
    is centred on the sphere's centre with its radius; the path rises to
    about R above the line and never leaves the line's vertical plane."""
    R = 5.0
    path = plan_dissertation((0.0, 0.0, 20.0), (60.0, 0.0, 20.0), [Sphere((30.0, 0.0, 20.0), R)],
                             spacing=0.25, candidates=("over",))
    wp = path.waypoints
    assert path.choice == {0: "over"}
    assert np.abs(wp[:, 1]).max() < 1e-9
    top = wp[:, 2].max() - 20.0
    assert R <= top <= R + 0.25


def test_beside_runs_in_the_horizontal_plane_the_altitude_following_the_line():
    """The beside cycle is drawn in the horizontal plane; the altitude of
    every waypoint is the line's at that distance along the direction of
    travel. It passes away from the centre (here left of it, y > 0 being
    left of travel along +x)."""
    P, G = np.array([0.0, 0.0, 10.0]), np.array([100.0, 0.0, 30.0])
    path = plan_dissertation(P, G, [Cylinder((50.0, -1.0, 0.0), 4.0, 200.0)], spacing=0.5)
    wp = path.waypoints
    assert path.choice == {0: "beside"}
    line_z = P[2] + (wp[:, 0] - P[0]) / (G[0] - P[0]) * (G[2] - P[2])
    assert np.abs(wp[:, 2] - line_z).max() < 1e-9
    assert wp[:, 1].max() > 3.0 and wp[:, 1].min() > -1e-9


def test_with_the_centre_on_the_line_beside_turns_right():
    path = plan_dissertation((0.0, 0.0, 10.0), (100.0, 0.0, 10.0),
                             [Cylinder((50.0, 0.0, 0.0), 4.0, 200.0)], spacing=0.5)
    assert path.choice == {0: "beside"}
    assert path.waypoints[:, 1].min() < -3.0 and path.waypoints[:, 1].max() < 1e-9


def test_fig_2_11_both_candidates_and_the_rules_choice():
    """Sec. 2.6 plans over and beside on Fig. 2.11 and keeps over; the
    distance rule of Sec. 2.5.2 picks over too, and over is the shorter."""
    sc = load_scenario("fig2_11")
    path = plan_dissertation(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing)
    (k, lengths), = path.candidates.items()
    assert set(lengths) == {"over", "beside"}
    assert path.choice[k] == "over" and path.rule[k]["rule"] == "over"
    assert lengths["over"] < lengths["beside"]
    assert path.length == pytest.approx(lengths["over"])


def _chapter_cases():
    for name in ("fig2_2b", "fig2_4", "fig2_5", "fig2_11", "fig2_12", "fig2_13"):
        sc = load_scenario(name)
        for s in sc.starts:
            yield s, sc.goal, sc.shapes, sc.spacing, sc.margin, sc.candidates
    for P, G, C, R, m in random_sphere_scenarios(40, seed=5):
        yield P, G, [Sphere(tuple(C), R)], 1.0, m, ("over", "beside", "plane", "horizontal")


@pytest.mark.slow
def test_ours_is_never_longer_than_the_extended_method():
    """On every scenario of the chapter and the random set: where the
    extended method of Sec. 2.3 (a different algorithm) plans, ours is no
    longer, and keeps the margin."""
    compared = 0
    for P, G, shapes, spacing, margin, cands in _chapter_cases():
        ours = plan_path(P, G, shapes, spacing=spacing, margin=margin, candidates=cands)
        assert ours.clearance >= margin * (1 - 1e-9)
        try:
            ext = plan_extended(P, G, shapes, spacing=spacing, margin=margin)
        except PlanningError:
            continue
        compared += 1
        assert ours.length <= ext.length + 1e-6, (P, G, ours.length, ext.length)
    assert compared >= 40


def test_the_extended_method_says_why_it_cannot_go_round_a_capsule():
    sc = load_scenario("fig2_13")
    with pytest.raises(PlanningError, match=r"circle of radius .* holds the start"):
        plan_extended(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin)


@pytest.mark.slow
def test_plan_method_from_the_command_line_and_the_scenario_file(tmp_path):
    from toolbox.cli import main

    assert main(["plan", "--scenario", "fig2_11", "--method", "dissertation",
                 "--out", str(tmp_path / "d")]) == 0
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["method"] == "dissertation" and s["margin_m"] == 0.0
    (rule,) = s["paths"][0]["sec_2_5_2_rule"].values()
    assert rule["rule"] == "over" and rule["up_m"] < rule["side_m"]
    text = load_scenario("fig2_11").path
    own = tmp_path / "mine.toml"
    own.write_text(open(text).read().replace('candidates = ["over", "beside"]',
                                             'candidates = ["over", "beside"]\n'
                                             'method = "dissertation"'))
    assert main(["plan", "--scenario", str(own), "--out", str(tmp_path / "e")]) == 0
    e = json.loads((tmp_path / "e" / "summary.json").read_text())
    assert e["method"] == "dissertation"
    assert e["paths"][0]["path_length_m"] == pytest.approx(s["paths"][0]["path_length_m"])


def test_the_dissertation_method_refuses_moving_obstacles_by_name(tmp_path, capsys):
    from toolbox.cli import main

    assert main(["plan", "--scenario", "fig2_17", "--method", "dissertation",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "moving obstacles" in err and 'method = "enhanced"' in err
    assert not (tmp_path / "x").exists()


@pytest.mark.compile
@pytest.mark.slow
def test_mission_method_from_the_command_line(tmp_path, capsys):
    """``toolbox mission --method dissertation`` flies the text's plan (its
    summary says so, the planned length is the text's method's); with moving
    obstacles the method is refused before anything is written."""
    from toolbox.cli import main

    assert main(["mission", "--scenario", "fig4_11", "--method", "dissertation",
                 "--stop-time", "2", "--out", str(tmp_path / "m")]) == 1     # not arrived
    s = json.loads((tmp_path / "m" / "summary.json").read_text())
    sc = load_scenario("fig4_11")
    want = plan_dissertation(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing,
                             candidates=sc.candidates)
    assert s["planner_method"] == "dissertation"
    assert s["path_length_planned_m"] == pytest.approx(want.length, abs=1e-9)
    capsys.readouterr()
    assert main(["mission", "--scenario", "fig4_18", "--method", "dissertation",
                 "--out", str(tmp_path / "x")]) == 2
    assert "moving obstacles" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
