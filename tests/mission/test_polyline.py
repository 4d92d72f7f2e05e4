"""mission.polyline against the independent oracle (tests/geometry_oracle.py) and known cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mission import polyline
from mission.errors import PlanError
from mission.polyline import distance_to_polyline, nearest_on_polyline, segment_distance
from tests.geometry_oracle import distance_to_polyline as oracle

coord = st.floats(-100, 100, allow_nan=False, allow_infinity=False)


@st.composite
def cases(draw):
    dim = draw(st.sampled_from([2, 3]))
    m = draw(st.integers(1, 12))
    verts = draw(arrays(float, (m, dim), elements=coord))
    if m > 1 and draw(st.booleans()):  # repeated vertices: zero-length segments
        verts[draw(st.integers(1, m - 1))] = verts[0]
    pts = draw(arrays(float, (draw(st.integers(0, 20)), dim), elements=coord))
    return pts, verts


@settings(max_examples=300, deadline=None)
@given(cases())
def test_agrees_with_the_brute_force_oracle(case):
    pts, verts = case
    np.testing.assert_allclose(distance_to_polyline(pts, verts), oracle(pts, verts),
                               rtol=1e-9, atol=1e-9)


def test_known_distances_in_2d_and_3d():
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], float)
    pts = np.array([[0, 0], [1, 0], [1.5, 0], [2, 2], [0, -1]], float)
    np.testing.assert_allclose(distance_to_polyline(pts, sq), [1, 0, 0.5, np.sqrt(2), 0],
                               atol=1e-12)
    path = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0]], float)
    pts3 = np.array([[5, 3, 0], [12, 5, 0], [-4, 0, 3], [10, 10, 0]], float)
    np.testing.assert_allclose(distance_to_polyline(pts3, path), [3, 2, 5, 0], atol=1e-12)
    np.testing.assert_allclose(distance_to_polyline(pts3, path[:1]), [np.hypot(5, 3),
                               np.hypot(12, 5), 5, np.hypot(10, 10)], atol=1e-12)


def test_blocks_give_the_same_answer_as_one_block(monkeypatch):
    rng = np.random.default_rng(3)
    verts = np.cumsum(rng.normal(size=(300, 3)), axis=0)
    pts = verts[rng.integers(0, 300, 500)] + rng.normal(scale=2.0, size=(500, 3))
    whole = distance_to_polyline(pts, verts)
    monkeypatch.setattr(polyline, "BLOCK", 1)  # one point × one segment at a time
    np.testing.assert_array_equal(distance_to_polyline(pts, verts), whole)
    monkeypatch.setattr(polyline, "BLOCK", 7)  # partial last blocks (500 = 71·7 + 3)
    np.testing.assert_array_equal(distance_to_polyline(pts, verts), whole)
    d, q, _ = nearest_on_polyline(pts, verts)
    np.testing.assert_array_equal(d, whole)
    np.testing.assert_allclose(np.linalg.norm(pts - q, axis=1), whole, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(whole, oracle(pts, verts), rtol=1e-9, atol=1e-9)


@settings(max_examples=100, deadline=None)
@given(cases())
def test_nearest_point_lies_on_its_segment_at_the_distance(case):
    pts, verts = case
    d, q, k = nearest_on_polyline(pts, verts)
    np.testing.assert_allclose(d, oracle(pts, verts), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pts - q, axis=1), d, rtol=1e-9, atol=1e-9)
    for qi, ki in zip(q, k, strict=True):
        seg = verts[[ki, min(ki + 1, len(verts) - 1)]]
        assert oracle(qi[None], seg)[0] <= 1e-9 * (1 + np.abs(seg).max())


@settings(max_examples=100, deadline=None)
@given(cases())
def test_segment_distance_is_the_two_vertex_polyline(case):
    pts, verts = case
    if len(verts) < 2:
        verts = np.vstack([verts, verts])
    a = np.resize(verts[:-1], pts.shape)
    b = np.resize(verts[1:], pts.shape)
    want = [oracle(p[None], np.stack([x, y]))[0] for p, x, y in zip(pts, a, b, strict=True)]
    np.testing.assert_allclose(segment_distance(pts, a, b), np.array(want).reshape(-1),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("call, match", [
    (lambda: distance_to_polyline(np.zeros((1, 2)), np.zeros((0, 2))), "at least 1 vertex"),
    (lambda: distance_to_polyline(np.zeros((1, 3)), np.zeros((2, 2))), "3-D but the polyline"),
    (lambda: distance_to_polyline(np.array([[np.nan, 0]]), np.zeros((2, 2))), "not finite"),
    (lambda: distance_to_polyline(np.zeros(3), np.zeros((2, 3))), "expected an"),
    (lambda: segment_distance(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((1, 2))), "alike"),
])
def test_bad_input(call, match):
    with pytest.raises(PlanError, match=match):
        call()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)), min_size=2,
                max_size=8),
       st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)))
def test_distance_matches_dense_sampling(poly, point):
    """A third construction: the minimum over a dense sampling of the polyline."""
    q = np.array(poly)
    p = np.array([point])
    f = np.linspace(0, 1, 2001)[:, None]
    dense = np.vstack([a + f * (b - a) for a, b in itertools.pairwise(q)])
    brute = np.linalg.norm(dense - p, axis=1).min()
    d = distance_to_polyline(p, q)[0]
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1).max()
    assert d <= brute + 1e-9
    assert brute - d <= seg / 2000 + 1e-9
