"""The tier's judge checked against PX4 itself: scoring a recorded real PX4 SITL flight
(../shared/data/px4_sitl) gives the figures its README states."""

from __future__ import annotations

import csv
import json

import numpy as np
import pymap3d
import pytest

from tests.px4.px4_paths import Stroke, score_stroke

pytestmark = pytest.mark.px4
#: the recorded stroke: east-up square 10 m north of home, (east, up) corners, metres
SQUARE_FROM_HOME = np.array([[-3, 10, 8], [3, 10, 8], [3, 10, 14], [-3, 10, 14], [-3, 10, 8]],
                            dtype=float)


def _recorded(shared_data, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    meta = json.loads((shared_data / "px4_sitl" / f"{name}.json").read_text())
    home_enu = pymap3d.geodetic2enu(*meta["home"], *meta["origin"])
    rows = list(csv.DictReader((shared_data / "px4_sitl" / f"{name}.csv").open()))
    t = np.array([float(r["t_s"]) for r in rows])
    est = np.array([[float(r["est_e_m"]), float(r["est_n_m"]), -float(r["est_d_m"])]
                    for r in rows])
    return t, est, SQUARE_FROM_HOME + np.array(home_enu)


@pytest.mark.parametrize(("name", "mean_cm", "max_cm", "time_s"), [
    ("rtk_O_smooth_posvelacc_drag1_v1", 4.9, 18.0, 26.0),     # data README: 4.9 / 18, 26 s
    ("rtk_M_corners_a0.3_v1_zv1_altrad0.2", 9.0, 21.0, 35.0),  # 9 / 21, 35 s
])
def test_scoring_a_recorded_px4_flight_gives_its_stated_figures(shared_data, name, mean_cm,
                                                                max_cm, time_s):
    t, est, square = _recorded(shared_data, name)
    sc = score_stroke(t, est, Stroke(square, 24.0))
    assert sc.reached_end
    assert abs(sc.mean_error_m * 100 - mean_cm) < 1.0, sc.as_dict()
    assert abs(sc.max_error_m * 100 - max_cm) < 1.5, sc.as_dict()
    assert abs(sc.stroke_time_s - time_s) < 2.5, sc.as_dict()
