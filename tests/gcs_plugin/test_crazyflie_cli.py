"""`dronepaint sim --crazyflies` (subprocess) + `dronepaint fly PLAN_DIR --crazyflie …`."""

import json
import subprocess
import sys

import numpy as np
import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.indoor.crazyflie_fly import (
    read_trajectory_csv,
    trajectory_from_plan,
    write_trajectory_csv,
)
from mission.files import plan_from_text
from mission.model import Trajectory
from mission.timing import time_path
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import consecutive_free_udp_ports


def line(x0, z0, length=0.6, speed=0.5):
    p = np.column_stack([x0 + np.linspace(0, length, 40), np.zeros(40), np.full(40, z0)])
    lit = np.ones(40, bool)
    lit[:1] = False
    return Trajectory(
        t_s=time_path(p, speed, 2.0), pos_enu_m=p, light_on=lit, color_rgb=(255, 0, 0)
    )


def test_trajectory_csv_round_trip_and_errors(tmp_path):
    tr = line(0.0, 1.0)
    write_trajectory_csv(tmp_path / "vehicle_1.trajectory.csv", tr)
    back = read_trajectory_csv(tmp_path / "vehicle_1.trajectory.csv")
    np.testing.assert_array_equal(back.t_s, tr.t_s)
    np.testing.assert_array_equal(back.pos_enu_m, tr.pos_enu_m)
    assert back.light_on.tolist() == tr.light_on.tolist()
    assert back.color_rgb[5].tolist() == [255, 0, 0]
    (tmp_path / "bad.csv").write_text("t,x\n1,2\n")
    from mission.errors import MissionFileError

    with pytest.raises(MissionFileError, match="header"):
        read_trajectory_csv(tmp_path / "bad.csv")


def test_trajectory_from_qgc_plan():
    home = [47.397742, 8.545594, 488.0]
    items = []

    def wp(lat, lon, alt):
        items.append({"type": "SimpleItem", "autoContinue": True, "command": 16, "frame": 3,
                      "doJumpId": len(items) + 1, "params": [0, 0.2, 0, 0, lat, lon, alt]})

    def servo(pwm):  # the light as PX4's actuator set 1 (DO_SET_ACTUATOR): +1 on, -1 off
        items.append({"type": "SimpleItem", "autoContinue": True, "command": 187, "frame": 2,
                      "doJumpId": len(items) + 1,
                      "params": [1 if pwm > 1500 else -1, None, None, None, 0, 0, 0]})

    lat_e, lon_e, _ = ned2geodetic(0.0, 1.0, 0.0, *home)  # 1 m east
    wp(home[0], home[1], 1.0)
    servo(1900)
    wp(lat_e, lon_e, 1.0)
    servo(1100)
    wp(lat_e, lon_e, 1.5)
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 0.5,
                        "hoverSpeed": 0.5, "plannedHomePosition": home, "items": items}}
    tr = trajectory_from_plan(plan_from_text(json.dumps(plan)))
    assert tr.pos_enu_m[0] == pytest.approx([0, 0, 1.0], abs=1e-3)
    assert tr.pos_enu_m[-1] == pytest.approx([1.0, 0, 1.5], abs=0.01)
    horizontal = tr.pos_enu_m[:, 2] < 1.0 + 1e-6
    assert tr.light_on[1:][horizontal[1:]].all() and not tr.light_on[~horizontal].any()
    assert np.linalg.norm(np.diff(tr.pos_enu_m, axis=0), axis=1).max() <= 0.05 + 1e-9


def test_cli_sim_and_fly_two_crazyflies(tmp_path):
    base = consecutive_free_udp_ports(3) + 1  # broadcast P-1, drones P and P+1
    sim = subprocess.Popen(
        [sys.executable, "-m", "gcs_plugin.cli.main", "sim", "--crazyflies", "2",
         "--base-port", str(base), "--duration", "60"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        first = sim.stderr.readline()
        assert "2 Crazyflie(s)" in first, first
        write_trajectory_csv(tmp_path / "vehicle_1.trajectory.csv", line(-0.6, 1.0))
        write_trajectory_csv(tmp_path / "vehicle_2.trajectory.csv", line(0.4, 1.0))
        uris = f"udp://127.0.0.1:{base},udp://127.0.0.1:{base + 1}"
        rc = main(["fly", str(tmp_path), "--crazyflie", uris,
                   "--cf-broadcast", f"udp://127.0.0.1:{base - 1}",
                   "--mocap", "mock:cf1(0,0,0,1,0,0,0);cf2(1,0,0,1,0,0,0)"])  # fmt: skip
        assert rc == 0
        s = json.loads((tmp_path / "fly_summary.json").read_text())
        assert s["synchronized_start"] == "broadcast" and s["mocap_lost"] == []
        for v in s["vehicles"]:
            assert v["fit_error_max_m"] < 0.01
            # on time, not just on the path: the deviation compares each sample with where the
            # trajectory is at that instant after the common start (a 1 m line in 1.45 s: a
            # drone 50 ms late is ~5 cm off; measured 1.2 cm)
            assert v["deviation_mean_m"] < 0.05 and v["deviation_max_m"] < 0.05
        assert s["safety"]["min_separation_m"] == pytest.approx(1.0, abs=0.01)
        # an unsafe plan (separation) is refused before anything flies: exit 2
        write_trajectory_csv(tmp_path / "vehicle_2.trajectory.csv", line(-0.5, 1.0))
        assert main(["fly", str(tmp_path), "--crazyflie", uris]) == 2
    finally:
        sim.terminate()
        sim.wait(10)
