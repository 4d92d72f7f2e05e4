import numpy as np
import pytest

from mission.drawing import erase, validate_drawing
from mission.errors import DrawingError
from mission.model import Drawing, Stroke


def _stroke(n=10, **kw):
    t = np.arange(n) / 30.0
    p = np.column_stack([np.linspace(10, 100, n), np.full(n, 50.0)])
    args = {"t_s": t, "points_px": p}
    args.update(kw)
    return Stroke(**args)


def test_valid_drawing_passes():
    validate_drawing(Drawing((640, 480), (_stroke(),)))


@pytest.mark.parametrize("stroke, match", [
    (Stroke(np.zeros(0), np.zeros((0, 2))), "at least 2 points"),
    (Stroke(np.zeros(1), np.zeros((1, 2))), "at least 2 points"),
    (_stroke(points_px=np.array([[1, 1], [np.nan, 2], [3, 3]] + [[4, 4]] * 7, float)),
     "point 1: points_px is not finite"),
    (_stroke(t_s=np.array([0, 1, np.inf, *range(3, 10)], float)), "t_s is not finite"),
    (_stroke(t_s=np.array([0, 0.1, 0.05] + [1.0] * 7)), "point 2: timestamp goes backwards"),
    (_stroke(points_px=np.array([[1, 1], [700, 2]] + [[4, 4]] * 8, float)), "point 1.*outside"),
    (_stroke(points_px=np.array([[1, -1]] + [[4, 4]] * 9, float)), "point 0.*outside"),
    (_stroke(depth_m=np.ones(3)), "depth_m has shape"),
    (_stroke(depth_m=np.r_[np.ones(9), -1.0]), "point 9: depth_m must be > 0"),
    (_stroke(color_rgb=(0, 0, 300)), "color_rgb"),
])
def test_bad_strokes_raise_typed_errors_naming_where(stroke, match):
    d = Drawing((640, 480), (_stroke(), stroke))
    with pytest.raises(DrawingError, match=match) as ei:
        validate_drawing(d)
    assert "stroke 1" in str(ei.value)


def test_empty_drawing_and_bad_image_size():
    with pytest.raises(DrawingError, match="no strokes"):
        validate_drawing(Drawing((640, 480), ()))
    with pytest.raises(DrawingError, match="image_size_px"):
        validate_drawing(Drawing((0, 480), (_stroke(),)))


def test_erase_splits_stroke_and_drops_short_pieces():
    s = _stroke(n=101)  # u from 10 to 100 in 0.9 px steps, v = 50
    d = Drawing((640, 480), (s,))
    out = erase(d, np.array([[55.0, 0.0], [55.0, 100.0]]), radius_px=5.0)
    assert len(out.strokes) == 2
    left, right = out.strokes
    assert left.points_px[:, 0].max() < 50.0 and right.points_px[:, 0].min() > 60.0
    assert len(left) + len(right) == 101 - int((np.abs(s.points_px[:, 0] - 55) <= 5).sum())
    # timestamps travel with their points
    assert np.allclose(right.t_s, s.t_s[-len(right):])
    # an eraser far away leaves the drawing as it was; erasing everything leaves nothing
    assert erase(d, np.array([[500.0, 400.0]]), 5.0).strokes == (s,)
    assert erase(d, np.array([[0.0, 50.0], [200.0, 50.0]]), 5.0).strokes == ()
