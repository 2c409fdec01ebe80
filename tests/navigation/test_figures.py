"""The figures that put the methods side by side (Figs. 2.2(b)-2.5) and the
enlarged views of Figs. 4.12 and 4.16, checked against the geometry and
the sequencer's rules they draw."""

import numpy as np
import pytest

from toolbox.navigation.figures import enlarged_views, methods_figure
from toolbox.navigation.mission import body_distances, run_mission
from toolbox.navigation.scenario import load_scenario

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_fig_2_2b_every_method_goes_round_the_three_buildings(tmp_path):
    """Fig. 2.2(b): towers far taller than the flight level, start and goal
    at one altitude. The extended method is then the 2D method (its
    altitude constant, its track the 2D plan exactly); each path ends at
    the goal, stays at the flight level and never enters a tower; the text's
    2D method turns one way round each."""
    sc = load_scenario("fig2_2b")
    s = methods_figure(sc, tmp_path / "f.png")
    assert (tmp_path / "f.png").read_bytes()[:8] == PNG
    ext = s["extended"]
    assert ext["track_vs_2d_plan_m"] == 0.0 and ext["end_altitude_m"] == sc.goal[2]
    assert set(ext["choice"]) == {"0", "1", "2"}
    assert set(ext["choice"].values()) <= {"clockwise", "counter-clockwise"}
    straight = float(np.linalg.norm(sc.goal - sc.starts[0]))
    for name in ("extended", "dissertation", "enhanced"):
        assert straight < s[name]["length_m"] < 1.2 * straight
    # ours keeps the 2 m margin; the text's (covers as the margin) may graze them
    assert s["enhanced"]["clearance_m"] >= sc.margin * (1 - 1e-9)
    assert s["enhanced"]["length_m"] <= ext["length_m"] + 1e-9


def test_fig_2_3_the_extended_path_is_its_2d_plan_lifted_by_psi(tmp_path):
    sc = load_scenario("fig2_12")
    s = methods_figure(sc, tmp_path / "f.png")["extended"]
    assert s["track_vs_2d_plan_m"] == 0.0
    assert s["end_altitude_m"] == pytest.approx(sc.goal[2], abs=1e-12)


@pytest.mark.slow
def test_enlarged_views_stop_and_go_passes_every_waypoint_within_its_tolerance(tmp_path):
    """Figs. 4.12 and 4.16 on the first 60 s of Fig. 4.11's first start: in
    stop mode the target moves on only within ``stop_tolerance`` of a
    waypoint, so the flight comes that close to each; the spheres move it on
    3 m out and the vehicle cuts closer to none of them, flying faster."""
    flights = {}
    for mode, radius in (("stop", None), ("spheres", 3.0)):
        r = run_mission("fig4_11", mode=mode, stop_time=60.0, jit=False,
                        out=tmp_path / mode)
        flights[mode] = (tmp_path / mode, radius)
        if mode == "stop":
            tol = 0.3                                   # MissionSettings' default
            assert r.waypoint_miss_max_m <= tol
    s = enlarged_views(flights, tmp_path / "e.png", around=0.03, count=3)
    assert (tmp_path / "e.png").read_bytes()[:8] == PNG
    assert max(s["stop"]["closest_approach_m"]) <= 0.3
    assert s["spheres"]["median_m"] > s["stop"]["median_m"]
    assert s["spheres"]["speed_min_m_s"] > 2 * s["stop"]["speed_min_m_s"]


@pytest.mark.compile
def test_a_mission_planned_by_the_dissertations_method_flies_that_plan():
    from toolbox.navigation.dissertation import plan_dissertation

    sc = load_scenario("fig4_11")
    r = run_mission("fig4_11", method="dissertation", stop_time=5.0, jit=False)
    want = plan_dissertation(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing,
                             candidates=sc.candidates)
    assert r.planner_method == "dissertation"
    assert r.path_length_planned_m == pytest.approx(want.length, abs=1e-9)
    assert r.path_length_planned_m != pytest.approx(
        run_mission("fig4_11", stop_time=5.0, jit=False).path_length_planned_m, abs=1e-3)


def test_body_distances_of_a_tower_are_the_geometry():
    sc = load_scenario("fig2_2b")
    tower = sc.obstacles[0]                              # A: centre (78, 53), r = 7
    d = body_distances(tower, np.array([[78.0, 53.0 + 10.0, 20.0], [78.0, 53.0, 20.0]]))
    np.testing.assert_allclose(d, [3.0, -7.0])
