"""FenceENU clamping (pure) used by live following."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_plugin.operator.following import FenceENU

SQUARE_CCW = ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0))


@pytest.mark.parametrize("poly", [SQUARE_CCW, tuple(reversed(SQUARE_CCW))])
def test_clamp_moves_inside_by_margin_either_winding(poly):
    f = FenceENU(poly, min_up_m=0.0, max_up_m=20.0, margin_m=0.5)
    np.testing.assert_allclose(f.clamp([0, 0, 5]), [0, 0, 5])
    np.testing.assert_allclose(f.clamp([15, 0, 25]), [9.5, 0, 19.5])
    np.testing.assert_allclose(f.clamp([0, -30, -1]), [0, -9.5, 0.5])
    np.testing.assert_allclose(f.clamp([9.8, 0, 5]), [9.5, 0, 5])


@settings(max_examples=100, deadline=None)
@given(st.floats(-100, 100), st.floats(-100, 100), st.floats(-50, 80))
def test_clamped_point_is_inside_and_idempotent(e, n, u):
    f = FenceENU(SQUARE_CCW, min_up_m=2.0, max_up_m=30.0, margin_m=0.5)
    c = f.clamp([e, n, u])
    assert -9.5 - 1e-9 <= c[0] <= 9.5 + 1e-9 and -9.5 - 1e-9 <= c[1] <= 9.5 + 1e-9
    assert 2.5 - 1e-9 <= c[2] <= 29.5 + 1e-9
    np.testing.assert_allclose(f.clamp(c), c, atol=1e-9)
    assert f.contains(c)
