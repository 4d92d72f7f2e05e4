import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesture.datasets import read_landmark_csv
from gesture.errors import LandmarkError
from gesture.features import (
    FEATURE_DIM,
    PALM_LENGTH_PER_WIDTH,
    canonical_points,
    features_from_points,
)
from tests.gesture.helpers import shared_path


@pytest.fixture(scope="module")
def hagrid_points():
    return read_landmark_csv(shared_path("hagrid512_landmarks_trainval.csv")).points[:40]


def _rot_z(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


@settings(max_examples=25, deadline=None)
@given(th=st.floats(-np.pi, np.pi), scale=st.floats(0.2, 20.0),
       shift=st.tuples(st.floats(-500, 500), st.floats(-500, 500)), mirror=st.booleans())
def test_shape_part_invariant_to_rotation_scale_translation_mirror(th, scale, shift, mirror):
    pts = read_landmark_csv(shared_path("hagrid512_landmarks_trainval.csv")).points[:5]
    q = (pts - pts[:, :1]) @ _rot_z(th).T * scale
    q[..., 0] += shift[0]
    q[..., 1] += shift[1]
    if mirror:
        q[..., 0] *= -1
    f0, f1 = features_from_points(pts), features_from_points(q)
    np.testing.assert_allclose(f1[:, :-8], f0[:, :-8], atol=2e-4)  # all but orientation
    # orientation features turn with the hand: the angles between them stay
    np.testing.assert_allclose(_gram(f1[:, -8:]), _gram(f0[:, -8:]), atol=2e-4)


def _gram(orient):
    v = orient.reshape(-1, 4, 2)
    return np.einsum("nij,nkj->nik", v, v)


def test_canonical_hand_points_up_with_unit_palm(hagrid_points):
    p, has_z, _ = canonical_points(hagrid_points)
    axis = p[:, [5, 9, 13, 17], :2].mean(axis=1)
    knuckles = p[:, 17, :2] - p[:, 5, :2]  # index -> pinky MCP, left to right (chirality)
    ref = axis + PALM_LENGTH_PER_WIDTH * np.stack([-knuckles[:, 1], knuckles[:, 0]], axis=1)
    assert np.allclose(ref[:, 0], 0, atol=1e-9) and np.all(ref[:, 1] > 0)
    assert np.all(axis[:, 1] > 0)
    size = np.maximum(np.linalg.norm(p[:, [5, 9, 13, 17], :2], axis=2).mean(axis=1),
                      PALM_LENGTH_PER_WIDTH * np.linalg.norm(knuckles, axis=1))
    np.testing.assert_allclose(size, 1.0, atol=1e-12)
    assert np.all(p[:, 5, 0] <= p[:, 17, 0])  # canonical chirality
    assert has_z.all()


def test_a_hand_tipped_toward_the_camera_keeps_its_scale_and_direction(hagrid_points):
    """Pitching the hand 70 degrees (pointing at the lens) shortens the palm axis to a third; the
    knuckle line keeps its length, so the canonical knuckles barely move (measured: the palm
    size of v2 scaled the hand up 1.9x, v3 1.03x)."""
    q = hagrid_points - hagrid_points[:, :1]
    y_axis = q[:, [5, 9, 13, 17], :2].mean(axis=1)
    up = y_axis / np.linalg.norm(y_axis, axis=1, keepdims=True)  # squash along the palm axis
    along = np.einsum("nkd,nd->nk", q[..., :2], up)
    q2 = q.copy()
    q2[..., :2] -= (1 - np.cos(np.deg2rad(70)))[None, None] * along[..., None] * up[:, None, :]
    p0, _, _ = canonical_points(q[..., :2])
    p1, _, _ = canonical_points(q2[..., :2])
    w0 = np.linalg.norm(p0[:, 17, :2] - p0[:, 5, :2], axis=1)
    w1 = np.linalg.norm(p1[:, 17, :2] - p1[:, 5, :2], axis=1)
    assert np.median(w1 / w0) < 1.5


def test_thumbs_up_and_thumbs_down_differ_only_in_orientation(hagrid_points):
    q = hagrid_points @ _rot_z(np.pi).T
    f0, f1 = features_from_points(hagrid_points), features_from_points(q)
    np.testing.assert_allclose(f1[:, :-8], f0[:, :-8], atol=1e-4)
    assert np.all(np.abs(f1[:, -8:] - f0[:, -8:]).max(axis=1) > 1.0)


def test_2d_input_works_and_has_no_z_part(hagrid_points):
    f2 = features_from_points(hagrid_points[..., :2])
    f3 = features_from_points(hagrid_points)
    assert f2.shape == (40, FEATURE_DIM)
    np.testing.assert_allclose(f2[:, :42], f3[:, :42], atol=1e-5)  # x, y identical
    assert np.all(f2[:, 42:63] == 0) and np.all(f2[:, -9] == 0)  # z part zero, has-z flag off
    assert np.all(f3[:, -9] == 1)


def test_nan_landmarks_are_a_typed_error(hagrid_points):
    bad = hagrid_points.copy()
    bad[3, 7, 1] = np.nan
    with pytest.raises(LandmarkError, match="row"):
        features_from_points(bad)


def test_wrong_shape_and_degenerate_hand_are_typed_errors():
    with pytest.raises(LandmarkError, match="shape"):
        features_from_points(np.zeros((4, 20, 3)))
    with pytest.raises(LandmarkError, match="degenerate"):
        features_from_points(np.ones((1, 21, 3)))
