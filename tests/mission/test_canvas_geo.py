import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.canvas import (
    canvas_axes_enu,
    canvas_to_enu,
    depth_to_canvas_z,
    enu_to_canvas,
    pixels_to_canvas,
)
from mission.errors import PlanError
from mission.geo import alt_amsl_m, alt_rel_home_m, enu_to_geodetic, geodetic_to_enu, to_e7
from mission.model import GeoPoint


def test_pixels_to_canvas_keeps_aspect_and_flips_v():
    xy = pixels_to_canvas(np.array([[0, 480], [640, 0], [320, 240]], float), (640, 480), 6.0)
    assert np.allclose(xy, [[-3, 0], [3, 4.5], [0, 2.25]])


@pytest.mark.parametrize("size, width", [((0, 480), 6.0), ((640, -1), 6.0), ((640, 480), 0.0)])
def test_pixels_to_canvas_refuses_a_bad_image_or_canvas(size, width):
    with pytest.raises(PlanError, match="bad image size"):
        pixels_to_canvas(np.zeros((1, 2)), size, width)


def test_canvas_axes_orthonormal_and_heading_180_faces_south():
    for h in (0.0, 37.0, 180.0, 271.5):
        ax = canvas_axes_enu(h)
        assert np.allclose(ax @ ax.T, np.eye(3))
        assert np.isclose(np.linalg.det(ax), -1.0) or np.isclose(np.linalg.det(ax), 1.0)
    ax = canvas_axes_enu(180.0)
    assert np.allclose(ax[0], [1, 0, 0])   # canvas x runs east
    assert np.allclose(ax[2], [0, -1, 0])  # faces the audience in the south
    ax = canvas_axes_enu(90.0)             # audience in the east: x runs north
    assert np.allclose(ax[0], [0, 1, 0])


def test_canvas_enu_round_trip_and_base_alt():
    c = np.array([[1.0, 2.0, 0.3], [-2.0, 0.0, 0.0]])
    e = canvas_to_enu(c, 123.0, 5.0)
    assert np.allclose(e[1, 2], 5.0)
    assert np.allclose(enu_to_canvas(e, 123.0, 5.0), c)


def test_depth_maps_onto_normal_within_range():
    z = depth_to_canvas_z(np.array([0.1, 0.3, 0.55, 0.8, 2.0]), 5, (0.3, 0.8), 1.0)
    assert np.allclose(z, [-0.5, -0.5, 0.0, 0.5, 0.5])
    assert np.allclose(depth_to_canvas_z(None, 3, (0.3, 0.8), 1.0), 0.0)


@settings(max_examples=60, deadline=None)
@given(lat=st.floats(-80, 80), lon=st.floats(-179, 179), alt=st.floats(-100, 4000),
       e=st.floats(-2000, 2000), n=st.floats(-2000, 2000), u=st.floats(-50, 500))
def test_enu_geodetic_round_trip_within_1mm_and_matches_independent_route(lat, lon, alt, e, n, u):
    o = GeoPoint(lat, lon, alt)
    p = np.array([[e, n, u]])
    la, lo, al = enu_to_geodetic(p, o)
    back = geodetic_to_enu(la, lo, al, o)
    assert np.linalg.norm(back - p) < 1e-3
    # independent: ENU → ECEF → geodetic with pymap3d's lower-level functions
    x, y, z = pymap3d.enu2ecef(e, n, u, lat, lon, alt)
    la2, lo2, al2 = pymap3d.ecef2geodetic(x, y, z)
    e2, n2, u2 = pymap3d.geodetic2enu(la2, lo2, al2, lat, lon, alt)
    assert np.linalg.norm(np.array([e2, n2, u2]) - p[0]) < 1e-3
    assert abs(la[0] - la2) < 1e-9 and abs(al[0] - al2) < 1e-3


def test_known_offset_north_and_altitudes():
    o = GeoPoint(47.397742, 8.545594, 488.0)
    la, lo, al = enu_to_geodetic(np.array([[0.0, 111.2, 10.0]]), o)
    assert abs(la[0] - 47.397742 - 0.001) < 2e-6 and abs(lo[0] - 8.545594) < 1e-9
    assert abs(al[0] - 498.0) < 1e-3
    home = GeoPoint(47.0, 8.0, 480.0)
    assert np.allclose(alt_rel_home_m(al, home), al - 480.0)
    assert np.allclose(alt_amsl_m(alt_rel_home_m(al, home), home), al)
    assert to_e7(np.array([47.3977421]))[0] == 473977421
