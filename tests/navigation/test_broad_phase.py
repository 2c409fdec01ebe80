"""The planner's broad phase and its ray tests at once (issue 40): the
grid finds the boxes a brute-force scan finds, the vectorised ray tests
give what the one-segment ones give, and the planner built on them gives
the very paths of the one-segment-at-a-time planner (``VECTOR = False``,
linear scans, no grid) on the dissertation's scenarios, a row of spheres
and random fields of 1,000 mixed obstacles."""
from pathlib import Path

import numpy as np
import pytest

import toolbox.navigation.planner as planner
from toolbox.navigation import Capsule, Cylinder, Sphere, plan_path
from toolbox.navigation.geometry import spheres_hit
from toolbox.navigation.planner import BoxIndex, path_clearance
from toolbox.navigation.scenario import load_scenario
from toolbox.navigation.study import random_field

SCENARIOS = Path(__file__).resolve().parents[2] / "studies" / "scenarios"


def _field(n, seed, kinds=("sphere",)):
    return random_field(n, seed, kinds=kinds, clear=8.0)


@pytest.mark.slow
def test_the_grid_finds_what_a_scan_of_every_box_finds():
    """Random boxes of mixed sizes (one spanning the whole field): every
    query box and every segment gets the indices a brute-force test over all
    the boxes gives, in the same order."""
    rng = np.random.default_rng(5)
    _, _, obs = _field(600, 1, kinds=("sphere", "cylinder", "capsule"))
    obs.append(Capsule((0.0, 0.0, 0.0), (120.0, 120.0, 60.0), 1.0))   # listed apart
    index = BoxIndex(obs)
    assert index._grid is not None and len(index._grid.apart) >= 1
    lo, hi = index.lo, index.hi
    for _ in range(120):
        a, b = rng.uniform(-10, 130, 3), rng.uniform(-10, 130, 3)
        if rng.random() < 0.7:                   # mostly short queries, as a detour's
            b = a + rng.normal(0, 6, 3)
        qlo, qhi = np.minimum(a, b), np.maximum(a, b)
        brute = np.flatnonzero(np.all((lo <= qhi) & (hi >= qlo), axis=1))
        assert np.array_equal(index.overlapping(qlo, qhi), brute)
        t = np.linspace(0, 1, 401)[:, None]
        pts = a + t * (b - a)                    # the segment, densely: boxes it passes
        inside = {k for k in range(len(obs))
                  if np.any(np.all((pts >= lo[k]) & (pts <= hi[k]), axis=1))}
        got = set(index.along(a, b).tolist())
        assert inside <= got and got <= set(brute.tolist())


@pytest.mark.parametrize("shape", [Sphere((1.0, 2.0, 3.0), 2.5),
                                   Cylinder((0.0, 0.0, 0.0), 2.0, 5.0),
                                   Capsule((0.0, 0.0, 0.0), (4.0, 1.0, 2.0), 1.5)],
                         ids=["sphere", "cylinder", "capsule"])
def test_the_ray_tests_of_many_segments_are_the_one_segment_tests(shape):
    rng = np.random.default_rng(3)
    A, B = rng.uniform(-6, 8, (500, 3)), rng.uniform(-6, 8, (500, 3))
    lo, hi = shape.segments_hit(A, B)
    for i in range(len(A)):
        h = shape.segment_hit(A[i], B[i])
        if h is None:
            assert np.isnan(lo[i]) and np.isnan(hi[i])
        else:
            assert lo[i] == pytest.approx(h[0], abs=1e-12)
            assert hi[i] == pytest.approx(h[1], abs=1e-12)
    if isinstance(shape, Sphere):               # the pairs form: a sphere per segment
        C = np.tile(shape.c, (len(A), 1))
        R = np.full(len(A), shape.radius)
        np.testing.assert_array_equal(spheres_hit(A, B, C, R)[0], lo)


def _both(start, goal, obstacles, monkeypatch, **kw):
    out = []
    for vector in (False, True):
        monkeypatch.setattr(planner, "VECTOR", vector)
        out.append(plan_path(start, goal, obstacles, **kw))
    return out


def _assert_same(a, b):
    assert a.choice == b.choice
    assert a.waypoints.shape == b.waypoints.shape
    np.testing.assert_allclose(b.waypoints, a.waypoints, rtol=0, atol=1e-9)
    assert b.length == pytest.approx(a.length, abs=1e-9)
    assert b.clearance == pytest.approx(a.clearance, abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["fig2_2b", "fig2_5", "fig2_13", "fig4_11", "fig2_17"])
def test_the_dissertations_scenarios_plan_the_same_paths(name, monkeypatch):
    sc = load_scenario(SCENARIOS / f"{name}.toml")
    for s in sc.starts:
        a, b = _both(s, sc.goal, sc.shapes, monkeypatch, spacing=sc.spacing, margin=sc.margin,
                     moving=sc.moving, speed=sc.speed, uav_radius=sc.uav_radius)
        _assert_same(a, b)


@pytest.mark.slow
def test_a_row_of_spheres_plans_the_same_path(monkeypatch):
    """Four spheres of 3 m in a row, 20 m apart (the look-ahead compares
    whole paths over them): the same path, over each."""
    row = [Sphere((20.0 * (k + 1), 0.0, 10.0), 3.0) for k in range(4)]
    a, b = _both((0.0, 0.0, 10.0), (100.0, 0.0, 10.0), row, monkeypatch, spacing=1.0,
                 margin=0.5)
    _assert_same(a, b)
    assert len(b.choice) == 4


@pytest.mark.slow
@pytest.mark.parametrize("kinds", [("sphere",), ("sphere", "cylinder", "capsule")],
                         ids=["spheres", "mixed"])
def test_random_fields_of_a_thousand_obstacles_plan_the_same_paths(kinds, monkeypatch):
    """Fields where the grid is used (1,000 boxes): the same waypoints,
    choices and clearance; among spheres the clearance is also the
    brute-force minimum over every obstacle and segment."""
    for seed in (0, 2):
        P, G, obs = _field(1000, seed, kinds=kinds)
        a, b = _both(P, G, obs, monkeypatch, spacing=1.0, margin=0.5)
        _assert_same(a, b)
        if kinds == ("sphere",):        # closed-form distances: the brute force is quick
            monkeypatch.setattr(planner, "VECTOR", True)
            brute = min(o.segment_distance(p, q) for o in obs
                        for p, q in zip(b.waypoints[:-1], b.waypoints[1:]))
            assert path_clearance(b.waypoints, obs) == pytest.approx(brute, abs=1e-12)
