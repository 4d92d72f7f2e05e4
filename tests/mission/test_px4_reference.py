"""Our planner against the recorded PX4 SITL square flights (../shared/data/px4_sitl)."""

import json

import numpy as np
import pytest

from mission.px4_tuning import px4_params_for
from mission.setpoints import offboard_setpoints
from mission.waypoints import choose_waypoints
from tests.mission.helpers import SQUARE_ENU, timed


def _load(shared_data, name):
    return json.loads((shared_data / "px4_sitl" / f"{name}.json").read_text())


def test_waypoints_and_params_match_the_best_measured_mission(shared_data):
    ref = _load(shared_data, "rtk_M_corners_a0.3_v1_zv1_altrad0.2")
    wp = choose_waypoints(timed(SQUARE_ENU, speed=ref["speed"]), acceptance_radius_m=ref["acc"])
    ref_enu = np.array(ref["waypoints"])[:, [1, 0, 2]]  # [north, east, up] → ENU
    assert np.allclose(wp.pos_enu_m, ref_enu)
    p = px4_params_for(wp)
    for k in ("MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN", "NAV_MC_ALT_RAD"):
        assert p[k] == pytest.approx(ref["params"][k], abs=1e-6), k
    # the dense and 1 m-spaced flights used PX4's vertical defaults: we do not
    dense = _load(shared_data, "rtk_M_dense_a0.3_v1")
    assert dense["params"]["MPC_Z_V_AUTO_UP"] != p["MPC_Z_V_AUTO_UP"]


def test_offboard_schedule_matches_the_best_measured_offboard_flight(shared_data):
    ref = _load(shared_data, "rtk_O_smooth_posvelacc_drag1_v1")
    s = offboard_setpoints(timed(SQUARE_ENU, speed=ref["speed"]), rate_hz=ref["rate_hz"],
                           max_acc_m_s2=ref["amax"], drag_coeff=ref["drag_ff"])
    assert s.t_s[-1] == pytest.approx(ref["planned_T"], abs=1e-6)
    assert s.rate_hz == pytest.approx(ref["rate_hz"])
