"""The box shape module and geometry.py against brute force: dense sampling of segments, independent point-box formulas."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from drake_crane.geometry import rope_points
from drake_crane.scenario import Box
from drake_crane.shapes import box as box_shape


def box_bounds(box):
    return box_shape.bounds(box_shape.params(box))


def point_box_distance(p, lo, hi):
    return box_shape.point_distance(p, np.concatenate([lo, hi]))


def point_box_signed_distance(p, lo, hi):
    return box_shape.signed_distance(p, np.concatenate([lo, hi]))


def segment_box_distance(a, b, lo, hi, iterations=60):
    return box_shape.segment_distance(a, b, np.concatenate([lo, hi]), iterations)

LO, HI = np.array([0.1, 0.2, -0.6]), np.array([0.3, 0.35, -0.2])


def clip_distance(p, lo, hi):
    """Distance to the closest point of the box (projection by clipping)."""
    p = np.asarray(p, float)
    return np.linalg.norm(p - np.clip(p, lo, hi), axis=-1)


def test_point_box_distance_outside_and_inside():
    rng = np.random.default_rng(20)
    p = rng.uniform(-0.5, 1.0, (2000, 3))
    np.testing.assert_allclose(point_box_distance(p, LO, HI), clip_distance(p, LO, HI), atol=1e-15)
    inside = rng.uniform(LO, HI, (200, 3))
    assert np.all(point_box_distance(inside, LO, HI) == 0.0)
    # known values: 0.05 beyond a face, a corner offset (3, 4, 12) * 0.01 -> 0.13
    assert point_box_distance([0.35, 0.3, -0.4], LO, HI) == pytest.approx(0.05)
    assert point_box_distance(HI + [0.03, 0.04, 0.12], LO, HI) == pytest.approx(0.13)


def test_point_box_signed_distance():
    rng = np.random.default_rng(21)
    outside = rng.uniform(-0.5, 1.0, (2000, 3))
    outside = outside[clip_distance(outside, LO, HI) > 0]
    np.testing.assert_allclose(point_box_signed_distance(outside, LO, HI), clip_distance(outside, LO, HI),
                               atol=1e-15)
    inside = rng.uniform(LO, HI, (500, 3))
    depth = np.min(np.concatenate([inside - LO, HI - inside], axis=-1), axis=-1)  # nearest face
    np.testing.assert_allclose(point_box_signed_distance(inside, LO, HI), -depth, atol=1e-15)
    center = 0.5 * (LO + HI)
    assert point_box_signed_distance(center, LO, HI) == pytest.approx(-0.075)  # half of the y size
    assert point_box_signed_distance(np.array([0.1, 0.3, -0.4]), LO, HI) == 0.0  # on a face


def brute_force_segment_distance(a, b, lo, hi, n=200001):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return float(np.min(clip_distance(a + s * (b - a), lo, hi)))


coordinates = st.floats(-0.6, 1.0, allow_nan=False)


@given(a=st.tuples(coordinates, coordinates, coordinates), b=st.tuples(coordinates, coordinates, coordinates))
def test_segment_box_distance_matches_dense_sampling(a, b):
    a, b = np.array(a), np.array(b)
    exact, s = segment_box_distance(a, b, LO, HI)
    brute = brute_force_segment_distance(a, b, LO, HI)
    step = np.linalg.norm(b - a) / 200000
    assert brute - step <= exact <= brute + 1e-12
    assert 0.0 <= s <= 1.0
    assert clip_distance(a + s * (b - a), LO, HI) == pytest.approx(float(exact), abs=1e-12)


def test_segment_box_distance_cases_and_vectorization():
    rng = np.random.default_rng(22)
    a = rng.uniform(-0.6, 1.0, (60, 3))
    b = rng.uniform(-0.6, 1.0, (60, 3))
    d, s = segment_box_distance(a, b, LO, HI)
    assert d.shape == s.shape == (60,)
    for k in range(60):
        assert d[k] == pytest.approx(brute_force_segment_distance(a[k], b[k], LO, HI, 20001),
                                     abs=np.linalg.norm(b[k] - a[k]) / 20000 + 1e-12)
    # a segment through the box: 0; a segment parallel to a face at 0.02: 0.02
    assert float(segment_box_distance(np.array([0.0, 0.3, -0.4]), np.array([0.5, 0.3, -0.4]), LO, HI)[0]) == 0.0
    d, _ = segment_box_distance(np.array([0.0, 0.37, -0.4]), np.array([0.5, 0.37, -0.4]), LO, HI)
    assert float(d) == pytest.approx(0.02, abs=1e-12)
    # a vertical rope passing a box edge diagonally: sqrt(0.03^2 + 0.04^2)
    d, s = segment_box_distance(np.array([0.33, 0.39, 0.0]), np.array([0.33, 0.39, -0.5]), LO, HI)
    assert float(d) == pytest.approx(0.05, abs=1e-12)
    # degenerate segment = point
    p = np.array([0.5, 0.5, 0.0])
    assert float(segment_box_distance(p, p, LO, HI)[0]) == pytest.approx(float(clip_distance(p, LO, HI)))


def test_rope_points_and_box_bounds():
    trolley, payload = np.array([0.1, 0.2, 0.0]), np.array([0.2, 0.4, -0.5])
    pts = rope_points(trolley, payload, 6)
    assert pts.shape == (6, 3)
    np.testing.assert_allclose(pts[0], trolley)
    np.testing.assert_allclose(pts[-1], payload)
    np.testing.assert_allclose(np.diff(pts, axis=0), np.tile((payload - trolley) / 5, (5, 1)), atol=1e-15)
    many = rope_points(np.tile(trolley, (4, 1)), np.tile(payload, (4, 1)), 3)
    assert many.shape == (4, 3, 3)
    lo, hi = box_bounds(Box(name="b", x=[0.1, 0.3], y=[0.2, 0.35], z=[-0.6, -0.2]))
    np.testing.assert_array_equal(lo, LO)
    np.testing.assert_array_equal(hi, HI)


def test_the_compiled_segment_distance_is_the_golden_section_to_the_bit():
    """box.segment_distance (compiled) makes the golden-section search of base.golden_segment
    over the numpy point distance, the same floating-point steps: equal to the bit, for
    segments crossing, touching, inside, degenerate, broadcast, at any iteration count."""
    from drake_crane.shapes.base import golden_segment

    rng = np.random.default_rng(7)
    prm = np.concatenate([LO, HI])
    a = rng.uniform(-0.5, 1.0, size=(400, 3))
    b = rng.uniform(-0.5, 1.0, size=(400, 3))
    b[:40] = a[:40]  # points
    a[40:80] = 0.5 * (LO + HI)  # starting inside the box
    a[80:120, 2] = 0.0  # from the trolley plane
    cases = [(a, b, 60), (a, b, 7), (a.reshape(20, 20, 3), b.reshape(20, 20, 3), 60), (a[0], b, 60)]
    for p, q, iterations in cases:
        want = golden_segment(box_shape.point_distance, p, q, prm, iterations)
        got = box_shape.segment_distance(p, q, prm, iterations)
        for w, g in zip(want, got):
            assert g.shape == w.shape and np.array_equal(g.view(np.int64), w.view(np.int64))
