"""Shapes: segment intersection against brute-force sampling, signed
distances against closed forms, covers of boxes."""
import math

import numpy as np
import pytest

from toolbox.navigation.geometry import Box, Capsule, Cylinder, GeometryError, Sphere

RNG = np.random.default_rng(3)
SHAPES = [Sphere((1.0, 2.0, 3.0), 2.0), Cylinder((0.0, 0.0, -1.0), 1.5, 4.0),
          Capsule((-2.0, 0.0, 0.0), (3.0, 1.0, 1.0), 1.2)]


@pytest.mark.slow
@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_segment_hit_matches_sampling(shape):
    t = np.linspace(0, 1, 4001)
    for _ in range(30):
        a, b = RNG.uniform(-5, 6, (2, 3))
        inside = np.array([shape.distance(a + s * (b - a)) < 0 for s in t])
        hit = shape.segment_hit(a, b)
        if not inside.any():
            assert hit is None or hit[1] - hit[0] < 1e-3
            continue
        assert hit is not None
        ts = t[inside]
        assert hit[0] == pytest.approx(ts.min(), abs=5e-4)
        assert hit[1] == pytest.approx(ts.max(), abs=5e-4)


def test_a_segment_through_a_cylinder_cap_is_caught():
    cyl = Cylinder((0.0, 0.0, 0.0), 2.0, 5.0)
    # straight down through the top disc, never crossing the lateral surface
    hit = cyl.segment_hit((0.5, 0.0, 8.0), (0.5, 0.0, 3.0))
    assert hit == pytest.approx((0.6, 1.0))
    assert cyl.segment_hit((3.0, 0.0, 8.0), (3.0, 0.0, 3.0)) is None


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: type(s).__name__)
def test_segment_distance_is_the_minimum_along_the_segment(shape):
    t = np.linspace(0, 1, 2001)
    for _ in range(20):
        a, b = RNG.uniform(-6, 7, (2, 3))
        brute = min(shape.distance(a + s * (b - a)) for s in t)
        assert shape.segment_distance(a, b) == pytest.approx(brute, abs=5e-3)


def test_signed_distances():
    s = Sphere((0, 0, 0), 2.0)
    assert s.distance((3, 0, 0)) == pytest.approx(1.0)
    assert s.distance((0, 0.5, 0)) == pytest.approx(-1.5)
    c = Cylinder((0, 0, 0), 1.0, 2.0)
    assert c.distance((2, 0, 1)) == pytest.approx(1.0)
    assert c.distance((0, 0, 3)) == pytest.approx(1.0)
    assert c.distance((2, 0, 3)) == pytest.approx(math.sqrt(2))     # past the rim
    assert c.distance((0, 0, 1)) == pytest.approx(-1.0)
    k = Capsule((0, 0, 0), (4, 0, 0), 1.0)
    assert k.distance((2, 3, 0)) == pytest.approx(2.0)
    assert k.distance((6, 0, 0)) == pytest.approx(1.0)


def test_box_covers():
    tall = Box((0, 0, 0), (10, 10, 40)).covering(1.0)
    assert isinstance(tall, Cylinder) and tall.radius == pytest.approx(math.hypot(5, 5) + 1)
    long_ = Box((0, 0, 0), (50, 10, 8)).covering(0.0)
    assert isinstance(long_, Capsule)
    cube = Box((0, 0, 0), (10, 10, 8)).covering(0.0)
    assert isinstance(cube, Sphere)
    for box in (Box((0, 0, 0), (10, 10, 40)), Box((0, 0, 0), (50, 10, 8)),
                Box((0, 0, 0), (10, 10, 8))):
        cover = box.covering(0.5)
        assert all(cover.distance(p) <= -0.5 + 1e-9 for p in box.corners())


@pytest.mark.parametrize("make,match", [
    (lambda: Sphere((0, 0, 0), 0.0), "sphere radius must be a positive"),
    (lambda: Cylinder((0, 0, 0), 1.0, -2.0), "cylinder height must be a positive"),
    (lambda: Sphere((0, float("nan"), 0), 1.0), "sphere centre must be three finite"),
    (lambda: Box((0, 0, 0), (1, -1, 1)), "every coordinate of hi must exceed lo"),
])
def test_bad_shapes(make, match):
    with pytest.raises(GeometryError, match=match):
        make()
