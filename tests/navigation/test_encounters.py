"""The rules of the air over random encounters: head-on (more than 90
degrees) and converging (less), lateral offsets -5..5 m, vehicle and
obstacle speeds 0.5-5 m/s, in the plane and in 3D. Over 500 of them the
planner always finds a path, the timed path keeps at least r_P + r_O from
the moving sphere at every instant, head-on encounters turn right and
converging ones wait."""
import math

import numpy as np
import pytest

from toolbox.navigation import MovingSphere, plan_path
from toolbox.navigation.dynamic import predict_contacts

N = 500


def encounter(rng, head_on: bool, three_d: bool):
    start = np.array([0.0, 0.0, 20.0])
    goal = np.array([60.0, 0.0, 20.0 + (rng.uniform(-8, 8) if three_d else 0.0)])
    u = (goal - start) / np.linalg.norm(goal - start)
    speed = rng.uniform(0.5, 5.0)
    v_o = rng.uniform(0.5, 5.0)
    if head_on:                                   # from ahead, up to 45 degrees off
        ang = math.pi + rng.uniform(-math.pi / 4, math.pi / 4)
    else:                                         # from a side, converging
        ang = rng.choice([-1, 1]) * rng.uniform(math.radians(20), math.radians(80))
    c, s = math.cos(ang), math.sin(ang)
    heading = np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], 0.0])
    if three_d:
        heading[2] = rng.uniform(-0.3, 0.3)
        heading /= np.linalg.norm(heading)
    meet = rng.uniform(20.0, 40.0)                # m along the path
    t_meet = meet / speed
    left = np.cross([0.0, 0.0, 1.0], u)
    left /= np.linalg.norm(left)
    at_meet = start + meet * u + rng.uniform(-5.0, 5.0) * left
    radius = rng.uniform(1.5, 4.0)
    ob = MovingSphere(tuple(at_meet - v_o * t_meet * heading), tuple(v_o * heading), radius)
    return start, goal, speed, ob


def sample(path, t):
    """The vehicle's position at the times t on the timed path."""
    return np.stack([np.interp(t, path.times, path.waypoints[:, i]) for i in range(3)], axis=1)


@pytest.mark.slow
@pytest.mark.parametrize("three_d", [False, True], ids=["2d", "3d"])
@pytest.mark.parametrize("head_on", [True, False], ids=["head-on", "converging"])
def test_random_encounters(head_on, three_d):
    rng = np.random.default_rng(7 + 2 * head_on + three_d)
    rp, n = 1.0, N // 4
    rules_seen = []
    for _ in range(n):
        start, goal, speed, ob = encounter(rng, head_on, three_d)
        path = plan_path(start, goal, (), spacing=1.0, margin=0.5, moving=[ob], speed=speed,
                         uav_radius=rp)                     # never a PlanningError
        t = np.arange(0.0, path.times[-1], 0.01)
        d = np.linalg.norm(sample(path, t) - (np.array(ob.p0) + t[:, None] *
                                               np.array(ob.velocity)), axis=1)
        assert d.min() >= rp + ob.radius - 1e-6, (start, goal, speed, ob)
        rules = [c["rule"] for c in path.conflicts]
        # what the straight flight would have met: the rule is decided by it
        straight = predict_contacts([start, goal], [0.0, np.linalg.norm(goal - start) / speed],
                                    [ob.p0], [ob.velocity], [rp + ob.radius], 1e9)
        assert bool(rules) == bool(straight)
        if straight:
            assert rules[0] == straight[0].rule
        rules_seen.append(rules[0] if rules else "none")
        if rules and rules[0] == "turn right":
            # only to the right of the direction of travel, never to its left
            u = (goal - start) / np.linalg.norm(goal - start)
            left = np.cross([0.0, 0.0, 1.0], u)
            lateral = (path.waypoints - start) @ (left / np.linalg.norm(left))
            assert lateral.max() <= 1e-6 and lateral.min() < -0.1
    # most encounters were conflicts (the others pass beside: offset > r_P + r_O),
    # and the rule is the angle's
    assert rules_seen.count("none") < 0.4 * n
    assert set(rules_seen) - {"none"} == ({"turn right"} if head_on else {"wait"})


def test_predict_contacts_is_the_closed_form_of_the_dissertation():
    # vehicle along x at 2 m/s from 0; obstacle from x = 20 towards it at 3 m/s,
    # R = 2.5: contact when 20 - 5 t = 2.5, t = 3.5 s (Eq. 2.28's smaller root)
    pts = np.array([[0.0, 0, 0], [40.0, 0, 0]])
    c = predict_contacts(pts, [0.0, 20.0], [[20.0, 0, 0]], [[-3.0, 0, 0]], [2.5], 100.0)
    assert len(c) == 1 and c[0].time == pytest.approx(3.5)
    assert c[0].point == pytest.approx((7.0, 0, 0)) and c[0].rule == "turn right"
    assert c[0].obstacle_point == pytest.approx((9.5, 0, 0))
    # beyond the horizon: none; crossing at 60 degrees: wait
    assert predict_contacts(pts, [0.0, 20.0], [[20.0, 0, 0]], [[-3.0, 0, 0]], [2.5], 3.0) == []
    v = 2.0 * np.array([math.cos(math.radians(60)), -math.sin(math.radians(60)), 0.0])
    c = predict_contacts(pts, [0.0, 20.0], [[10.0 - 5 * v[0], -5 * v[1], 0]], [v], [1.0],
                         100.0)
    assert c[0].rule == "wait" and c[0].angle_deg == pytest.approx(60.0)


def test_nonsensical_horizons_are_refused_and_short_ones_do_not_hide_contacts():
    from toolbox.navigation.limit_cycle import PlanningError

    ob = MovingSphere((40.0, 0.0, 0.0), (-2.0, 0.0, 0.0), 1.5)
    for h in (0.0, -1.0, float("nan")):
        with pytest.raises(PlanningError, match="horizon"):
            plan_path((0, 0, 0), (60, 0, 0), (), moving=[ob], speed=2.0, horizon=h)
    path = plan_path((0, 0, 0), (60, 0, 0), (), moving=[ob], speed=2.0, horizon=1.0)
    assert path.conflicts and path.conflicts[0]["rule"] == "turn right"


def test_with_the_obstacle_on_the_right_the_rule_still_turns_right(tmp_path):
    """Fig. 2.17 mirrored (studies/scenarios/fig2_17_right.toml): the
    intruder's track 2 m to the vehicle's right. Sec. 2.7.3's first rule says
    turn right, so the vehicle crosses to the far side of the track (the
    obstacle on its left, both radii clear) and never to the left of its
    line, where turning away from the obstacle would take it: the rule
    decides, not the geometry."""
    import numpy as _np

    from toolbox.navigation.study import plan_scenario
    from toolbox.resources import studies_dir

    s = plan_scenario(studies_dir() / "scenarios" / "fig2_17_right.toml", tmp_path / "r")
    (p,) = s["paths"]
    assert [c["rule"] for c in p["conflicts"]] == ["turn right"]
    w = _np.genfromtxt(tmp_path / "r" / "waypoints.csv", delimiter=",", names=True)
    assert w["y"].min() < 48.0 - (1.0 + 1.5)       # beyond the track by both radii
    assert w["y"].max() <= 50.0 + 1e-9             # never to the left of the line
