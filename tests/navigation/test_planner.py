"""The 2D limit-cycle method, the 3D planner (properties on random
scenarios, the analytic sphere optimum, the dissertation's scenarios) and
dynamic obstacles with the rules of the air."""
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from toolbox.config import ConfigError
from toolbox.navigation import MovingSphere, PlanningError, Sphere, first_contact, plan_2d, plan_path
from toolbox.navigation.geometry import shortest_length_around_sphere
from toolbox.navigation.limit_cycle import field_direction
from toolbox.navigation.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "studies" / "scenarios"


def test_shortest_length_around_a_sphere_in_closed_form_cases():
    # centred on the line, start and goal at distance L: 2 sqrt(L^2 - R^2) + R (pi - 2 acos(R/L))
    L, R = 10.0, 3.0
    expected = 2 * math.sqrt(L * L - R * R) + R * (math.pi - 2 * math.acos(R / L))
    got = shortest_length_around_sphere((-L, 0, 0), (L, 0, 0), (0, 0, 0), R)
    assert got == pytest.approx(expected, rel=1e-12)
    # a line that misses: the straight line
    assert shortest_length_around_sphere((-L, 5, 0), (L, 5, 0), (0, 0, 0), R) == \
        pytest.approx(2 * L)
    # in the plane: tangent points at angle phi +- acos(R/d); the shortest of the
    # four tangent-arc-tangent paths
    P, G = np.array([-8.0, 1.0]), np.array([9.0, -0.5])

    def tangents(Q):
        d, phi = np.linalg.norm(Q), math.atan2(Q[1], Q[0])
        a = math.acos(R / d)
        return [(phi + s * a, math.sqrt(d * d - R * R)) for s in (1, -1)]

    best = min(lp + lg + R * abs((ap - ag + math.pi) % (2 * math.pi) - math.pi)
               for ap, lp in tangents(P) for ag, lg in tangents(G))
    got = shortest_length_around_sphere((*P, 0), (*G, 0), (0, 0, 0), R)
    assert got == pytest.approx(best, rel=1e-12)


# ---------------------------------------------------------------- 2D method
def test_limit_cycle_field_winds_onto_the_circle():
    # Eq. 2.10 (scaled): the radial part vanishes on the circle, points out inside
    on = field_direction(np.array([3.0, 0.0]), (0.0, 0.0), 3.0, +1)
    np.testing.assert_allclose(on, [0.0, -1.0], atol=1e-12)        # clockwise, tangent
    inside = field_direction(np.array([1.0, 0.0]), (0.0, 0.0), 3.0, +1)
    assert inside[0] > 0
    outside = field_direction(np.array([9.0, 0.0]), (0.0, 0.0), 3.0, -1)
    assert outside[0] < 0 and outside[1] > 0                        # counter-clockwise


def test_2d_passes_on_the_side_away_from_the_centre():
    # centre above the line: pass below, and the other way round
    below = plan_2d((0, 0), (30, 0), [((15, 1.0), 4.0)], spacing=0.5, margin=0.5)
    above = plan_2d((0, 0), (30, 0), [((15, -1.0), 4.0)], spacing=0.5, margin=0.5)
    assert below.waypoints[:, 1].min() < -3 and below.waypoints[:, 1].max() < 0.5
    assert above.waypoints[:, 1].max() > 3 and above.waypoints[:, 1].min() > -0.5
    # dead ahead: turn right (travelling +x, right is -y)
    ahead = plan_2d((0, 0), (30, 0), [((15, 0.0), 4.0)], spacing=0.5, margin=0.5)
    assert ahead.waypoints[:, 1].min() < -3


def test_2d_several_obstacles_nearest_first():
    circles = [((30, 0.5), 3.0), ((12, -0.5), 3.0), ((50, 8.0), 2.0)]   # the last one: not
    p = plan_2d((0, 0), (45, 0), circles, spacing=0.5, margin=0.5)        # disturbing
    assert [k for k, _ in p.avoided] == [1, 0]
    for c, r in circles:
        assert np.linalg.norm(p.waypoints - c, axis=1).min() > r
    np.testing.assert_allclose(p.waypoints[-1], (45, 0))
    steps = np.linalg.norm(np.diff(p.waypoints, axis=0), axis=1)
    assert steps.max() <= 0.5 + 1e-9


def test_2d_bad_input():
    with pytest.raises(PlanningError, match="the start .* is inside obstacle 0"):
        plan_2d((0, 0), (10, 0), [((0, 0), 1.0)])
    with pytest.raises(PlanningError, match="spacing 0 must be a positive number of metres"):
        plan_2d((0, 0), (10, 0), [], spacing=0)
    with pytest.raises(PlanningError, match="finite"):
        plan_2d((0, float("nan")), (10, 0), [])


# ------------------------------------------------------------- 3D planner
@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), n=st.integers(1, 3))
def test_random_scenarios_reach_the_goal_outside_every_obstacle(seed, n):
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 50, 3)
    G = P + rng.uniform(30, 60) * (lambda d: d / np.linalg.norm(d))(rng.normal(size=3))
    obs = []
    for _ in range(n):
        c = P + rng.uniform(0.25, 0.75) * (G - P) + rng.normal(scale=3.0, size=3)
        r = rng.uniform(1.0, 5.0)
        if min(np.linalg.norm(c - P), np.linalg.norm(c - G)) > r + 2.0 and \
                all(np.linalg.norm(c - o.c) > r + o.radius + 3.0 for o in obs):
            obs.append(Sphere(tuple(c), r))
    try:
        path = plan_path(P, G, obs, spacing=1.0, margin=0.5)
    except PlanningError as exc:       # allowed: a clear refusal, never a loop
        assert "no candidate" in str(exc) or "went around" in str(exc)
        return
    w = path.waypoints
    np.testing.assert_allclose(w[0], P)
    np.testing.assert_allclose(w[-1], G)
    assert path.length >= np.linalg.norm(G - P) - 1e-9
    assert path.clearance > 0.0                       # the polyline never enters one
    assert len(w) < 20 * np.linalg.norm(G - P) + 5000  # bounded


@pytest.mark.slow
def test_length_is_close_to_the_geometric_optimum_around_a_sphere():
    from toolbox.navigation.study import random_sphere_scenarios

    ratios = []
    for P, G, C, R, margin in random_sphere_scenarios(60, seed=11):
        path = plan_path(P, G, [Sphere(tuple(C), R)], spacing=1.0, margin=margin)
        assert path.clearance > 0
        ratios.append(path.length / shortest_length_around_sphere(P, G, C, R + margin))
    ratios = np.array(ratios)
    assert ratios.min() >= 1.0 - 1e-3        # nothing shorter than the optimum
    assert ratios.mean() <= 1.10 and ratios.max() <= 1.25, (ratios.mean(), ratios.max())


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig2_11", "fig2_12", "fig2_13"])
def test_dissertation_scenarios_keep_the_shorter_candidate(name):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    for s in sc.starts:
        path = plan_path(s, sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                         candidates=sc.candidates)
        assert path.clearance >= sc.margin - 1e-9        # never below the margin
        for k, lengths in path.candidates.items():
            if lengths and k in path.choice:      # decided on the path kept
                assert lengths[path.choice[k]] == min(lengths.values())
    if name == "fig2_11":
        # Sec. 2.6: over 82.43 m (kept), beside 89.1 m, within 2 %; the
        # building's cover is a cylinder and a sphere on its roof, met first
        assert [type(s).__name__ for s in sc.shapes] == ["Cylinder", "Sphere"]
        first = min(path.candidates)
        assert path.choice[first] == "over"
        assert path.candidates[first]["over"] == pytest.approx(82.43, rel=0.02)
        assert path.candidates[first]["beside"] == pytest.approx(89.1, rel=0.02)
        assert path.length == pytest.approx(82.43, rel=0.02)
    if name == "fig2_12":
        # the dissertation's three paths all go round the building
        for s in sc.starts:
            p = plan_path(s, sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                          candidates=sc.candidates)
            assert p.choice, s


def test_start_or_goal_inside_an_obstacle_names_it():
    with pytest.raises(PlanningError, match="the goal .* is inside obstacle 1 \\(Sphere"):
        plan_path((0, 0, 0), (20, 0, 0), [Sphere((10, 5, 0), 1.0), Sphere((20, 0, 0), 2.0)])
    with pytest.raises(PlanningError, match="within the margin of obstacle 0"):
        plan_path((0, 0, 0), (20, 0, 0), [Sphere((0, 2.3, 0), 2.0)], margin=0.5)
    with pytest.raises(PlanningError, match="spacing -1 must be a positive"):
        plan_path((0, 0, 0), (20, 0, 0), [], spacing=-1)
    with pytest.raises(PlanningError, match="the start must be three finite"):
        plan_path((0, np.nan, 0), (20, 0, 0), [])


# -------------------------------------------------------- dynamic obstacles
def test_first_contact_is_the_smaller_root():
    # A = P - O, relative velocity B; contact when |A + t B| = R
    t = first_contact(np.array([-10.0, 0, 0]), np.array([2.0, 0, 0]), 2.0, 100.0)
    assert t == pytest.approx(4.0)                       # (10 - 2) / 2, not (10 + 2) / 2
    assert first_contact(np.array([-10.0, 5, 0]), np.array([2.0, 0, 0]), 2.0, 100.0) is None
    assert first_contact(np.array([-10.0, 0, 0]), np.array([2.0, 0, 0]), 2.0, 3.0) is None
    assert first_contact(np.array([-10.0, 0, 0]), np.zeros(3), 2.0, 100.0) is None


def test_head_on_encounter_turns_right_and_clears():
    sc = load_scenario(SCENARIOS / "fig2_17.toml")
    path = plan_path(sc.starts[0], sc.goal, (), spacing=sc.spacing, margin=sc.margin,
                     moving=sc.moving, speed=sc.speed, uav_radius=sc.uav_radius)
    rules = [c["rule"] for c in path.conflicts]
    assert rules[0] == "turn right"
    # Sec. 2.7.3: the predicted position of the collision, (42, 52), is the
    # obstacle's; the virtual obstacle (r_P + r_O) is centred there
    assert np.linalg.norm(np.array(path.conflicts[0]["obstacle_point"][:2]) - (42, 52)) < 3.0
    # travelling east, right is south: the path bends to y < 50, never north
    assert path.waypoints[:, 1].min() < 50 - 1.0 and path.waypoints[:, 1].max() <= 50 + 1e-9
    _assert_separated(path, sc)


def test_crossing_obstacle_makes_the_vehicle_wait_then_go():
    sc = load_scenario(SCENARIOS / "fig4_18.toml")
    # at 1.2 m/s the vehicle meets the crossing traffic (at the scenario's
    # 1.9 m/s it passes ahead of it)
    path = plan_path(sc.starts[0], sc.goal, (), spacing=sc.spacing, margin=sc.margin,
                     moving=sc.moving, speed=1.2, uav_radius=sc.uav_radius,
                     accel=sc.accel)
    assert [c["rule"] for c in path.conflicts] == ["wait"]
    assert path.conflicts[0]["angle_deg"] < 90
    (t0, t1, where), = path.waits
    assert 5.0 < t1 - t0 < 30.0           # several seconds (about 20 s in the dissertation)
    _assert_separated(path, sc)


def _assert_separated(path, sc):
    """Sample the timed path finely: never closer than the two radii."""
    t = np.linspace(0, path.times[-1], 20001)
    pos = np.array([np.interp(t, path.times, path.waypoints[:, k]) for k in range(3)]).T
    for ob in sc.moving:
        d = np.linalg.norm(pos - np.array([ob.at(s) for s in t]), axis=1)
        assert d.min() >= sc.uav_radius + ob.radius - 1e-6


def test_moving_obstacles_need_a_speed():
    with pytest.raises(PlanningError, match="need the vehicle's speed"):
        plan_path((0, 0, 0), (10, 0, 0), moving=[MovingSphere((20, 0, 0), (-1, 0, 0), 1.0)])


# -------------------------------------------------------------- scenarios
def test_scenario_errors_name_the_file_and_the_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('goal = [1, 2, 3]\nstart = [0, 0, 0]\n[[obstacles]]\ntype = "sphere"\n'
                 'center = [5, 5, 5]\nradius = -1\n')
    with pytest.raises(ConfigError, match=r"bad.toml: obstacles\[0\].radius: expected a finite "
                                          r"number > 0 \[m\]; given -1$"):
        load_scenario(f)
    f.write_text('goal = [1, 2, 3]\nstart = [0, 0, 0]\ncolour = "red"\n')
    with pytest.raises(ConfigError, match="colour: unknown key; the keys here are: scenario, "):
        load_scenario(f)
    f.write_text('start = [0, 0, 0]\n')
    with pytest.raises(ConfigError, match=r"goal: expected a list of 3 finite numbers \[m\]; "
                                          "given nothing"):
        load_scenario(f)
    f.write_text('goal = [1, 2]\nstart = [0, 0, 0]\n')
    with pytest.raises(ConfigError, match=r"goal: expected a list of 3 finite numbers \[m\]; "
                                          r"given \[1, 2\]"):
        load_scenario(f)
    f.write_text('goal = [1, 2, 3]\nstart = [0, 0, 0]\n[[moving]]\np0 = [0, 0, 0]\n'
                 'velocity = [1, 0, 0]\nradius = 1\n')
    with pytest.raises(ConfigError, match="dynamics.speed: expected the vehicle's speed"):
        load_scenario(f)
    f.write_text('goal = [1, 2, 3]\n')
    with pytest.raises(ConfigError, match="bad.toml: start: give start = .*; given neither"):
        load_scenario(f)


@pytest.mark.slow
def test_plan_command_writes_its_outputs(tmp_path, capsys):
    import json

    from toolbox.cli import main

    assert main(["plan", "--scenario", str(SCENARIOS / "fig2_11.toml"), "--out",
                 str(tmp_path)]) == 0
    data = json.loads((tmp_path / "summary.json").read_text())
    p = data["paths"][0]
    assert p["choice"] == {"1": "over"} and p["path_length_m"] > p["straight_line_length_m"]
    assert set(p) >= {"clearance_m", "candidate_lengths_m"}
    timing = json.loads((tmp_path / "timing.json").read_text())
    assert timing["paths"]["0"]["planning_time_s"] > 0
    rows = (tmp_path / "waypoints.csv").read_text().splitlines()
    assert rows[0] == "start,x,y,z" and len(rows) == p["waypoints"] + 1
    assert (tmp_path / "paths.png").stat().st_size > 10_000


def test_crossing_in_2d_waits_and_two_moving_obstacles_are_resolved_pairwise():
    from types import SimpleNamespace

    # 2D (z = 0): one obstacle crosses at 60 degrees (wait), one meets head-on (turn right)
    crossing = MovingSphere((15.0, -25.98, 0.0), (0.5, 0.866, 0.0), 1.0)   # at (30, 0) at 30 s
    head_on = MovingSphere((110.0, 0.5, 0.0), (-1.0, 0.0, 0.0), 1.0)
    path = plan_path((0, 0, 0), (60, 0, 0), (), spacing=1.0, margin=0.5,
                     moving=[crossing, head_on], speed=1.0, uav_radius=0.5)
    rules = {c["obstacle"]: c["rule"] for c in path.conflicts}
    assert rules.get(0) == "wait" and rules.get(1) == "turn right"
    assert path.waits and np.all(np.abs(path.waypoints[:, 2]) < 1e-9)
    _assert_separated(path, SimpleNamespace(moving=[crossing, head_on], uav_radius=0.5))


@pytest.mark.slow
def test_ten_spheres_in_a_row_plan_with_the_cost_growing_linearly():
    import time

    def row(n):
        obs = [Sphere((36.0 * (k + 1), 0.0, 10.0), 5.0) for k in range(n)]
        return (0.0, 0.0, 10.0), (36.0 * (n + 1), 0.0, 10.0), obs

    steps, extra = {}, {}
    for n in (5, 10):
        P, G, obs = row(n)
        t0 = time.process_time()
        path = plan_path(P, G, obs, spacing=1.0, margin=0.5)
        steps[n] = time.process_time() - t0
        assert len(path.choice) == n and path.clearance >= 0.5 - 1e-9
        extra[n] = (path.length - 36.0 * (n + 1)) / n      # detour per sphere, m
    # each sphere costs a detour shorter than half way round it (grown: 5.5 m),
    # and twice the spheres about twice the work (3^n candidates, the
    # exhaustive search, would be 243 times)
    for n in (5, 10):
        assert 0 < extra[n] < math.pi * 5.5 - 2 * 5.5
    assert steps[10] < 6 * steps[5]


@pytest.mark.slow
def test_a_thousand_random_obstacles_plan_and_keep_the_margin():
    rng = np.random.default_rng(3)
    P, G = np.array([5.0, 5.0, 30.0]), np.array([115.0, 115.0, 30.0])
    obs = []
    while len(obs) < 1000:
        c, r = rng.uniform([0, 0, 0], [120, 120, 60]), rng.uniform(1.0, 3.0)
        if np.linalg.norm(c - P) > r + 3 and np.linalg.norm(c - G) > r + 3:
            obs.append(Sphere(tuple(c), r))
    path = plan_path(P, G, obs, spacing=1.0, margin=0.5)
    assert len(path.choice) >= 1                       # it really went around some
    # the clearance by brute force over every obstacle and segment
    brute = min(ob.segment_distance(a, b) for a, b in zip(path.waypoints[:-1],
                                                          path.waypoints[1:]) for ob in obs)
    assert brute == pytest.approx(path.clearance, abs=1e-9)
    assert brute >= 0.95 * 0.5 - 1e-9


def test_a_spacing_too_small_for_the_path_is_refused():
    with pytest.raises(PlanningError, match="more than 200000 waypoints"):
        plan_path((0, 0, 0), (100, 0, 0), (), spacing=1e-6)


def test_the_extended_limit_cycle_method_goes_round_the_side_at_the_lines_altitude():
    from toolbox.navigation import plan_extended
    from toolbox.navigation.limit_cycle import plan_2d

    # one sphere across the line: the horizontal path is the 2D limit cycle's,
    # the altitude climbs steadily by the angle Psi (Fig. 2.3)
    P, G, ob = (0.0, 0.0, 10.0), (60.0, 0.0, 22.0), Sphere((30.0, 1.0, 16.0), 5.0)
    e = plan_extended(P, G, [ob], spacing=1.0, margin=0.5)
    flat = plan_2d(P[:2], G[:2], [((30.0, 1.0), 5.0)], spacing=1.0, margin=0.5)
    np.testing.assert_allclose(e.waypoints[:-1, :2], flat.waypoints[:-1], atol=1e-12)
    z = e.waypoints[:, 2]
    assert np.all(np.diff(z) >= -1e-12) and z[-1] == 22.0
    # each step climbs its horizontal length times tan Psi = BC / AB
    xy = e.waypoints[:, :2]
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)[:-1]
    AB = np.linalg.norm(np.asarray(G[:2]) - xy, axis=1)[:-2]
    np.testing.assert_allclose(np.diff(z)[:-1], step * (22.0 - z[:-2]) / AB, rtol=1e-12)
    assert e.clearance > 0 and abs(e.waypoints[:, 1]).max() > 4.0   # round the side


def test_fig_2_5_going_over_beats_the_extended_methods_side_path():
    from toolbox.navigation import plan_extended

    sc = load_scenario(SCENARIOS / "fig2_5.toml")
    over = plan_path(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin)
    side = plan_extended(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing,
                         margin=sc.margin)
    straight = float(np.linalg.norm(sc.goal - sc.starts[0]))
    roof = sc.obstacles[0].base_center[2] + sc.obstacles[0].height
    # the line runs under the roof (Fig. 2.5(b)): the kept path is a cycle over
    # it, clearing the roof by the margin, a little longer than the line
    x = sc.starts[0] + (sc.goal - sc.starts[0]) * 0.5
    assert x[2] < roof
    assert over.choice == {0: "over"} and over.waypoints[:, 2].max() >= roof + sc.margin
    assert over.length < 1.03 * straight and over.clearance >= sc.margin * (1 - 1e-9)
    assert side.length > 1.15 * straight and side.clearance > sc.margin


def test_fig_2_4_the_extended_method_leaves_a_gap_the_proposed_one_does_not():
    from toolbox.navigation import plan_extended

    sc = load_scenario(SCENARIOS / "fig2_4.toml")
    args = dict(spacing=sc.spacing, margin=sc.margin)
    proposed = plan_path(sc.starts[0], sc.goal, sc.shapes, **args)
    extended = plan_extended(sc.starts[0], sc.goal, sc.shapes, **args)
    # the proposed path hugs the margin; the extended one goes round the
    # sphere's equator at an altitude where the sphere is much narrower
    assert proposed.clearance == pytest.approx(sc.margin, abs=0.3)
    assert extended.clearance > 3 * sc.margin and extended.length > 1.05 * proposed.length


def test_the_kept_candidate_is_never_drawn_as_not_kept():
    """Fig. 2.17: the planner names a moving obstacle's choice "v0"; the
    figures look it up under that name, so the path it kept ('right', the
    first rule of the air) is not labelled "(not kept)"."""
    from toolbox.navigation import plan_path
    from toolbox.navigation.scenario import load_scenario
    from toolbox.navigation.study import _others

    sc = load_scenario("fig2_17")
    p = plan_path(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                  moving=sc.moving, speed=sc.speed or 1.0, uav_radius=sc.uav_radius,
                  horizon=sc.horizon, candidates=sc.candidates, accel=sc.accel)
    assert p.choice == {"v0": "right"}
    assert "right" not in [name for name, _ in _others(p)]
    sc = load_scenario("fig2_11")
    p = plan_path(sc.starts[0], sc.goal, sc.shapes, spacing=sc.spacing, margin=sc.margin,
                  candidates=sc.candidates)
    assert [name for name, _ in _others(p)] == ["beside"] and p.choice == {1: "over"}


@pytest.mark.slow
def test_the_limit_cycle_of_eq_2_10_has_its_analytic_radius_and_sense():
    """Fig. 2.1's dynamics in polar form: r' = r (1 - r^2), so r(t) =
    1 / sqrt(1 + (1/r0^2 - 1) e^(-2t)), and the angle turns at -s rad per
    unit time (s = +1 clockwise); from inside and outside, both senses."""
    import numpy as np

    from toolbox.navigation.limit_cycle import limit_cycle_trajectory

    h, T = 1e-3, 6.0
    t = np.arange(0, T + h / 2, h)
    for s in (1, -1):
        for start in ((0.1, 0.0), (0.0, 2.5), (-1.5, 1.5)):
            q = limit_cycle_trajectory(start, s, duration=T, h=h)
            r0 = np.hypot(*start)
            r = 1.0 / np.sqrt(1.0 + (1.0 / r0 ** 2 - 1.0) * np.exp(-2 * t))
            np.testing.assert_allclose(np.hypot(q[:, 0], q[:, 1]), r, rtol=1e-9)
            ang = np.unwrap(np.arctan2(q[:, 1], q[:, 0]))
            np.testing.assert_allclose(ang - ang[0], -s * t, atol=1e-9)


def test_no_detour_goes_under_the_ground():
    """A tower standing on the ground, its centre high above a low line: the
    plane through the line and the centre passes below the line, away from
    the centre, through the earth (z < 0) unless the ground is given; with
    it that candidate is refused and the error names the ground. A scenario's
    [planner] ground is 0 m by default."""
    from toolbox.navigation.geometry import Cylinder
    from toolbox.navigation.planner import plan_static

    tower = [Cylinder((50.0, 3.0, 0.0), 8.0, 120.0)]
    args = dict(spacing=1.0, margin=2.0, candidates=("plane",), baseline=False)
    under = plan_static((0, 0, 5.0), (100, 0, 5.0), tower, **args)
    assert under.waypoints[:, 2].min() < 0.0
    with pytest.raises(PlanningError, match=r"below the ground \(z = 0 m\)"):
        plan_static((0, 0, 5.0), (100, 0, 5.0), tower, ground=0.0, **args)
    with pytest.raises(PlanningError, match="the start .* is below the ground"):
        plan_static((0, 0, -1.0), (100, 0, 5.0), tower, ground=0.0)
    path = plan_static((0, 0, 5.0), (100, 0, 5.0), tower, ground=0.0, spacing=1.0, margin=2.0)
    assert path.waypoints[:, 2].min() >= 0.0 + 2.0 - 1e-9       # the ground plus the margin
    assert load_scenario(SCENARIOS / "fig2_2b.toml").ground == 0.0


def test_a_side_blocked_by_another_obstacle_is_rounded_on_the_far_side():
    """A tower whose centre is 1 m left of the line, a second tower on its
    right leaving less than twice the margin, and a roof on the first: every
    candidate that passes away from the centre (beside, horizontal, plane)
    enters the second tower or goes under the ground, over enters the roof.
    The planner then rounds the tower on the side of its centre: no obstacle
    within the margin, and the length of the shortest path around the
    tower's disc grown by the margin (two tangents and the arc between
    them) to 3 %."""
    from toolbox.navigation.geometry import Cylinder
    from toolbox.navigation.planner import plan_static

    margin = 1.0
    towers = [Cylinder((20.0, 1.0, 0.0), 3.0, 40.0), Cylinder((20.0, -5.5, 0.0), 2.5, 40.0),
              Cylinder((20.0, 0.0, 40.0), 30.0, 5.0)]
    p = plan_static((0, 0, 10), (40, 0, 10), towers, spacing=0.5, margin=margin, ground=0.0)
    assert p.choice == {0: "beside (far side)"}
    wp = p.waypoints
    assert wp[:, 1].max() > 4.0 + margin - 0.1                # left of the first tower
    mids = 0.5 * (wp[1:] + wp[:-1])
    assert min(ob.distance(q) for ob in towers for q in np.vstack([wp, mids])) >= 0.99 * margin
    R, c = 3.0 + margin, np.array([20.0, 1.0])
    d = np.linalg.norm(c)                                      # from the start (and the goal)
    arc = math.pi + 2 * math.atan(1.0 / 20.0) - 2 * math.acos(R / d)
    shortest = 2 * math.sqrt(d * d - R * R) + R * arc
    assert shortest <= p.length <= 1.03 * shortest
