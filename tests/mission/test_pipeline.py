from pathlib import Path

import numpy as np
import pytest

import mission
from mission.canvas import enu_to_canvas
from mission.config import PlanConfig
from mission.errors import DrawingError, PlanError
from mission.files import read_drawing
from mission.model import Drawing, GeoPoint, Stroke
from mission.pipeline import plan_drawing, plan_missions, trajectories_for_drawing
from mission.timing import discrete_kinematics
from tests.mission.helpers import ORIGIN

EXAMPLE = Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json"


@pytest.fixture(scope="module")
def example():
    return read_drawing(EXAMPLE)


def test_example_plans_end_to_end(example):
    cfg = PlanConfig(origin=ORIGIN)
    res = plan_drawing(example, cfg)
    assert len(res.missions) == 1
    vm = res.missions[0]
    v = res.summary["vehicles"][0]
    assert set(v) >= {"id", "items", "length_m", "duration_s", "bounds_enu_m"}
    assert v["id"] == 1 and v["items"] == len(vm.items)
    assert res.summary["checks"]["passed"] is True
    assert set(res.summary["checks"]["vehicle_1"]) >= {"speed", "acceleration", "item_count"}
    traj = vm.trajectory
    assert v["length_m"] == pytest.approx(traj.length_m, abs=1e-3)
    # two strokes: lit, then a pen-up transition, then lit again
    runs = np.flatnonzero(np.diff(traj.light_on.astype(int)) != 0)
    assert len(runs) == 2 and traj.light_on[0] and traj.light_on[-1]
    # speed and acceleration stay in the configured limits
    u, a = discrete_kinematics(traj.t_s, traj.pos_enu_m)
    assert np.linalg.norm(u, axis=1).max() <= cfg.speed_m_s + 1e-9
    assert np.linalg.norm(a, axis=1).max() <= cfg.max_acc_m_s2 * (1 + 1e-3)
    # colours follow the strokes
    assert tuple(traj.color_rgb[1]) == (255, 40, 40) and tuple(traj.color_rgb[-1]) == (40, 120, 255)


def test_canvas_placement_of_the_example(example):
    cfg = PlanConfig(origin=ORIGIN, heading_deg=180.0, canvas_width_m=6.4, base_alt_m=5.0,
                     depth_span_m=0.0)
    traj = trajectories_for_drawing(example, cfg, groups=[[0]])[0]
    c = enu_to_canvas(traj.pos_enu_m, 180.0, 5.0)
    assert np.allclose(c[:, 2], 0.0)  # flat: no depth span
    # the square was drawn in pixels 170..370 (u) of a 640 px wide image: 0.01 m per pixel
    sq = c
    assert sq[:, 0].min() == pytest.approx(-1.5, abs=0.08)
    assert sq[:, 0].max() == pytest.approx(0.5, abs=0.08)
    assert traj.pos_enu_m[:, 2].min() >= 5.0 + 1.0 - 0.08  # bottom of the square at v=370


def test_groups_make_one_trajectory_each_and_missions_per_home(example):
    cfg = PlanConfig(origin=ORIGIN)
    trajs = trajectories_for_drawing(example, cfg, groups=[[0], [1]])
    assert len(trajs) == 2 and all(t.light_on.all() for t in trajs)
    homes = [ORIGIN, GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg + 1e-5, ORIGIN.alt_amsl_m)]
    res = plan_missions(trajs, cfg, homes)
    assert [m.vehicle_id for m in res.missions] == [1, 2]
    assert res.missions[1].home == homes[1]
    assert res.missions[1].items[0].y == round(homes[1].lon_deg * 1e7)  # takeoff at its home
    with pytest.raises(PlanError, match="no stroke 5"):
        trajectories_for_drawing(example, cfg, groups=[[5]])
    with pytest.raises(PlanError, match="2 trajectories but 1 homes"):
        plan_missions(trajs, cfg, homes[:1])


def test_bad_drawing_and_config():
    t = np.arange(5) / 30
    p = np.column_stack([np.full(5, 10.0), np.full(5, 10.0)])
    with pytest.raises(DrawingError, match="stroke 0: polyline has zero length"):
        plan_drawing(Drawing((64, 48), (Stroke(t, p),)), PlanConfig(origin=ORIGIN))
    with pytest.raises(PlanError, match="speed_m_s"):
        PlanConfig(origin=ORIGIN, speed_m_s=float("nan"))
    with pytest.raises(PlanError, match="altitude_frame"):
        PlanConfig(origin=ORIGIN, altitude_frame=3)


def test_public_api_is_exported_sorted_and_complete():
    # ruff's RUF022 ("isort-style") order: CONSTANTS, then Classes, then functions
    def key(n):
        return (0 if n.isupper() else 1 if n[0].isupper() else 2, n)
    assert mission.__all__ == sorted(mission.__all__, key=key)
    assert len(set(mission.__all__)) == len(mission.__all__)
    for name in mission.__all__:
        assert hasattr(mission, name), name
