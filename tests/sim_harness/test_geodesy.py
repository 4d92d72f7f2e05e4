"""sim_harness.geodesy.LocalTangentPlane against pymap3d: the bound its docstring states."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from sim_harness.geodesy import LocalTangentPlane

#: the bound the class docstring promises (measured: within 1 µm)
BOUND_M = 1e-5
LATITUDES = (0.0, 30.0, 47.397742, 60.0, 75.0, 85.0)
HOME_ALTS = (0.0, 488.0, 3000.0)
RANGES_M = (100.0, 500.0, 1000.0, 10_000.0)
UPS_M = (0.0, 120.0, 1000.0)


def _offsets():
    for r in RANGES_M:
        for up in UPS_M:
            for az in np.linspace(0.0, 2 * math.pi, 12, endpoint=False):
                yield r * math.cos(az), r * math.sin(az), -up


@pytest.mark.parametrize("alt0", HOME_ALTS)
@pytest.mark.parametrize("lat0", LATITUDES)
def test_to_geodetic_is_pymap3d_within_the_bound(lat0, alt0):
    ltp = LocalTangentPlane(lat0, -71.3, alt0)
    worst = 0.0
    for n, e, d in _offsets():
        ours = pymap3d.geodetic2ecef(*ltp.to_geodetic(n, e, d))
        truth = pymap3d.geodetic2ecef(*pymap3d.ned2geodetic(n, e, d, lat0, -71.3, alt0))
        worst = max(worst, math.dist(ours, truth))
    assert worst < BOUND_M, f"{worst * 1e3:.4f} mm off pymap3d at lat {lat0}, alt {alt0}"


@pytest.mark.parametrize("alt0", HOME_ALTS)
@pytest.mark.parametrize("lat0", LATITUDES)
def test_to_ned_is_pymap3d_within_the_bound(lat0, alt0):
    ltp = LocalTangentPlane(lat0, 8.545594, alt0)
    worst = 0.0
    for n, e, d in _offsets():
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, lat0, 8.545594, alt0)
        worst = max(worst, math.dist(ltp.to_ned(lat, lon, alt), (n, e, d)))
    assert worst < BOUND_M, f"{worst * 1e3:.4f} mm off pymap3d at lat {lat0}, alt {alt0}"


def test_the_origin_and_its_axes():
    ltp = LocalTangentPlane(47.397742, 8.545594, 488.0)
    assert ltp.to_geodetic(0.0, 0.0, 0.0) == pytest.approx((47.397742, 8.545594, 488.0),
                                                            abs=1e-9)
    lat, lon, alt = ltp.to_geodetic(0.0, 0.0, -10.0)  # straight up: 10 m higher, same place
    assert (lat, lon) == pytest.approx((47.397742, 8.545594), abs=1e-12)
    assert alt == pytest.approx(498.0, abs=1e-6)
    assert ltp.to_geodetic(1.0, 0.0, 0.0)[0] > 47.397742  # north is +latitude
    assert ltp.to_geodetic(0.0, 1.0, 0.0)[1] > 8.545594  # east is +longitude
