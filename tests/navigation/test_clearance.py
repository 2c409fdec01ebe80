"""Clearances and penetrations as the smallest signed distance over the
whole path (issue 39): the deepest cut, not the first found, against every
body and every cover, and where. Expectations: the geometry (a path through
a sphere's centre cuts the radius deep; through a box's centre, its
smallest half extent), a dense independent sampling of the same path, and
the depths recomputed by hand in the issue for the dissertation's method
on Figs. 2.13 and 2.12."""
from types import SimpleNamespace

import numpy as np
import pytest

from toolbox.navigation.clearance import body_distances, deepest
from toolbox.navigation.geometry import Box, Capsule, Cylinder, Sphere
from toolbox.navigation.mission import collisions
from toolbox.navigation.planner import path_clearance
from toolbox.navigation.scenario import load_scenario
from toolbox.resources import studies_dir


def test_a_path_through_a_spheres_centre_cuts_its_radius_deep():
    ball = Sphere((3.0, -1.0, 2.0), 2.5)
    pts = np.array([[-10.0, -1.0, 2.0], [0.0, -1.0, 2.0], [20.0, -1.0, 2.0]])
    r = deepest(pts, ball)
    assert r["depth_m"] == pytest.approx(2.5, abs=1e-9)
    np.testing.assert_allclose(r["at_m"], ball.center, atol=1e-9)
    assert r["segment"] == 1
    assert path_clearance(pts, [ball]) == pytest.approx(-2.5, abs=1e-12)


def test_the_deepest_cut_is_reported_not_the_first():
    """Two spheres on the line: the first grazed (0.3 m in), the second cut
    through its centre (4 m): the clearance is -4, whichever is met first."""
    first, second = Sphere((10.0, 2.7, 0.0), 3.0), Sphere((30.0, 0.0, 0.0), 4.0)
    pts = np.array([[0.0, 0.0, 0.0], [40.0, 0.0, 0.0]])
    assert path_clearance(pts, [first, second]) == pytest.approx(-4.0, abs=1e-12)
    assert path_clearance(pts, [second, first]) == pytest.approx(-4.0, abs=1e-12)
    pts = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [40.0, 0.0, 0.0]])
    assert path_clearance(pts, [first, second]) == pytest.approx(-4.0, abs=1e-12)


@pytest.mark.parametrize("shape,depth", [
    (Box((-1.0, -2.0, -3.0), (5.0, 2.0, 3.0)), 2.0),            # the smallest half extent
    (Cylinder((2.0, 0.0, -1.0), 3.0, 2.0), 1.0),                # from the caps
    (Capsule((2.0, -5.0, 0.0), (2.0, 5.0, 0.0), 1.5), 1.5),     # across its axis
])
def test_a_path_through_the_centre_of_a_box_cylinder_or_capsule(shape, depth):
    pts = np.array([[-20.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    assert deepest(pts, shape)["depth_m"] == pytest.approx(depth, abs=1e-9)


def _sampled(points, shape, step=1e-3):
    """The smallest signed distance over the path sampled every ``step`` m."""
    best = np.inf
    for a, b in zip(points[:-1], points[1:]):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        best = min(best, float(body_distances(shape, a + s * (b - a)).min()))
    return best


@pytest.mark.parametrize("name,start,cover,body", [("fig2_13", 1, 3.56, 1.55),
                                                   ("fig2_12", 1, 0.74, 0.09)])
def test_the_dissertations_method_cuts_as_deep_as_the_issue_recomputed(name, start, cover,
                                                                        body):
    from toolbox.navigation.dissertation import plan_dissertation

    sc = load_scenario(studies_dir() / "scenarios" / f"{name}.toml")
    p = plan_dissertation(sc.starts[start], sc.goal, sc.shapes, spacing=sc.spacing,
                          candidates=["over", "beside"])
    d = sc.depths(p.waypoints)
    assert -d["cover_clearance_m"] == pytest.approx(cover, abs=0.01)
    assert -d["body_clearance_m"] == pytest.approx(body, abs=0.01)
    assert p.clearance == pytest.approx(d["cover_clearance_m"], abs=1e-9)
    for r, shape in zip(d["bodies"], sc.obstacles):
        # a sampling every mm misses the exact minimum by at most the distance's
        # slope (1) times half a sample, and never goes below it
        dense = _sampled(p.waypoints, shape)
        assert dense - 1e-3 <= r["clearance_m"] <= dense + 1e-12
        assert body_distances(shape, np.array([r["at_m"]]))[0] == \
            pytest.approx(r["clearance_m"], abs=1e-9)


def test_a_flights_collision_record_says_where_and_when_it_was_deepest():
    ball = Sphere((5.0, 0.0, 0.0), 1.0)
    t = np.linspace(0.0, 10.0, 1001)
    pos = np.stack([t, 0.2 + 0 * t, 0 * t], axis=1)      # 1 m/s past the centre, 0.2 off
    sc = SimpleNamespace(obstacles=[ball], moving=[], uav_radius=0.5)
    (c,) = collisions(t, pos, sc)
    assert c["depth_m"] == pytest.approx(0.5 + 1.0 - 0.2, abs=1e-9)
    assert c["at_s"] == pytest.approx(5.0, abs=1e-9)
    np.testing.assert_allclose(c["at_m"], [5.0, 0.2, 0.0], atol=1e-9)
    assert c["start_s"] == pytest.approx(5.0 - np.sqrt(1.5 ** 2 - 0.2 ** 2), abs=0.011)


@pytest.mark.slow
def test_every_chapter_row_of_planners_md_is_recomputed_from_its_csv(tmp_path):
    """planners.md's lengths and clearances, covers and bodies, recomputed
    from planners_paths.csv and the scenario files alone: the length from
    the waypoints, the clearances by sampling every mm (no code of the
    planner's or of toolbox.navigation.clearance's search)."""
    import csv as _csv

    from toolbox.demo import planners_part

    planners_part(tmp_path)
    paths: dict = {}
    with open(tmp_path / "planners_paths.csv") as f:
        for r in _csv.DictReader(f):
            paths.setdefault((r["case"], r["method"]), []).append(
                [float(r["x"]), float(r["y"]), float(r["z"])])
    table = {}
    for line in (tmp_path / "planners.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if cells and cells[0].startswith("fig"):
            table[cells[0].replace(" **longer**", "")] = cells
    assert len(table) == 10
    methods = ("proposed", "dissertation", "extended")
    for case, cells in table.items():
        sc = load_scenario(studies_dir() / "scenarios" / f"{case.split()[0]}.toml")
        for k, m in enumerate(methods):
            length, clear = cells[2 + 2 * k], cells[3 + 2 * k]
            if length == "failed":
                continue
            pts = np.array(paths[case, m])
            assert float(length) == pytest.approx(
                np.linalg.norm(np.diff(pts, axis=0), axis=1).sum(), abs=0.005), (case, m)
            cover, body = (float(x) for x in clear.split(" / "))
            covers = sc.shapes
            assert cover == pytest.approx(min(_sampled(pts, s) for s in covers), abs=0.006)
            assert body == pytest.approx(min(_sampled(pts, s) for s in sc.obstacles),
                                         abs=0.006), (case, m)
