"""Show-scale planning: families of translated copies, the sparse assignment, cheap checks first,
verification against the independent `check_separation` on the materialized flights."""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mission.assignment import optimal_assignment, sparse_assignment
from mission.config import PlanConfig
from mission.errors import SafetyError, SeparationError
from mission.files import read_drawing
from mission.formation import formation_offsets
from mission.items import mission_items
from mission.model import GeoPoint
from mission.obstacles import Sphere
from mission.pipeline import trajectories_for_drawing
from mission.separation import check_separation
from mission.show_pipeline import _member_items, plan_show_drawing
from mission.show_plan import plan_show
from mission.swarm import SwarmConfig

EXAMPLE = Path(__file__).resolve().parents[2] / "mission" / "examples" / "square_circle.json"
ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)


def _drawing_trajs(cfg: PlanConfig):
    return trajectories_for_drawing(read_drawing(EXAMPLE), cfg)


@pytest.mark.parametrize("seed", range(6))
def test_sparse_assignment_is_the_dense_optimum_when_every_target_is_a_candidate(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-30, 30, (7, 3)), rng.uniform(-30, 30, (9, 3))
    got = sparse_assignment(a, b, neighbours=9)
    cost = np.linalg.norm(a[:, None] - b[None], axis=2)
    best = min(sum(cost[i, p[i]] for i in range(7)) for p in itertools.permutations(range(9), 7))
    assert len(set(got.tolist())) == 7
    assert cost[np.arange(7), got].sum() == pytest.approx(best, rel=1e-9)


def test_sparse_assignment_matches_a_translated_grid_exactly_and_is_near_the_dense_optimum():
    a = formation_offsets("grid", 3000, 4.0)
    shift = np.array([30.0, -12.0, 8.0])
    np.testing.assert_array_equal(sparse_assignment(a, a + shift), np.arange(3000))
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0, 100, (600, 3)), rng.uniform(0, 100, (650, 3))
    c = lambda o: np.linalg.norm(a - b[o], axis=1).sum()  # noqa: E731
    assert c(sparse_assignment(a, b)) <= 1.001 * c(optimal_assignment(a, b))


def _swarm(**kw) -> SwarmConfig:
    base = dict(formation="grid", spacing_m=8.0, formation_plane="horizontal", share="copy")
    return SwarmConfig(**{**base, **kw})


def test_one_family_is_verified_exactly_and_agrees_with_the_independent_check():
    cfg = PlanConfig(origin=ORIGIN)
    n = 30
    homes = formation_offsets("grid", n, 8.0)
    plan = plan_show(_drawing_trajs(cfg), n, homes, _swarm())
    assert len(plan.families) == 1 and plan.extra["verification"] == "translation"
    trajs = plan.trajectories()
    ref = check_separation(trajs, 1.5)
    assert plan.report.min_separation_m == pytest.approx(8.0, abs=1e-6)
    # the grid check is conservative by the resampling gap of each trajectory (subtracted)
    assert ref.min_separation_m - 1e-9 <= plan.report.min_separation_m
    assert plan.report.min_separation_m <= ref.min_separation_m + 2 * ref.resample_error_m + 1e-9
    # every member flies the template moved by one constant vector
    for tr in trajs[1:]:
        d = tr.pos_enu_m - trajs[0].pos_enu_m
        np.testing.assert_allclose(d - d[0], 0.0, atol=1e-9)


def test_several_families_use_the_streamed_grid_check_and_agree_with_check_separation():
    cfg = PlanConfig(origin=ORIGIN)
    n = 16
    homes = formation_offsets("grid", n, 5.0)  # a tighter ground grid: every leg differs
    plan = plan_show(_drawing_trajs(cfg), n, homes, _swarm())
    assert len(plan.families) > 1 and plan.extra["verification"] in ("families", "grid")
    ref = check_separation(plan.trajectories(), 1.5)
    # a proven lower bound (bounding boxes of families, conservative) that passes the limit
    assert 1.5 <= plan.report.min_separation_m <= ref.min_separation_m + 2 * ref.resample_error_m


def test_families_close_in_time_get_the_grid_check_on_their_members():
    cfg = PlanConfig(origin=ORIGIN)
    n = 16
    homes = formation_offsets("grid", n, 3.0)  # legs converge to slots 1.52 m apart
    plan = plan_show(_drawing_trajs(cfg), n, homes, _swarm(spacing_m=1.52))
    assert plan.extra["verification"] == "grid"
    ref = check_separation(plan.trajectories(), 1.5)
    assert ref.min_separation_m >= 1.5
    # proven lower bound: the grid check of the close families or the boxes of the others
    assert 1.5 <= plan.report.min_separation_m <= ref.min_separation_m + 2 * ref.resample_error_m
    assert plan.report.worst_pair is not None


def test_the_field_repairs_a_conflict_and_the_repaired_swarm_is_verified():
    cfg = PlanConfig(origin=ORIGIN)
    trajs = _drawing_trajs(cfg)
    offsets = np.array([[-4.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    start = trajs[0].pos_enu_m[0]
    homes = np.column_stack([start[:2] + offsets[:, :2] + [0.0, 10.0], np.zeros(2)])
    # a sphere on vehicle 1's straight leg from above its home to its slot
    ball = Sphere(np.array([start[0] - 4.0, start[1] + 5.0, start[2]]), 1.0)
    sw = _swarm(formation="custom", custom_offsets_enu_m=offsets, obstacles=(ball,))
    plan = plan_show(trajs, 2, homes, sw)
    assert plan.extra["deviated"] >= 1 and plan.extra["verification"] == "grid"
    ref = check_separation(plan.trajectories(), 1.5, (ball,), sw.clearance_m)
    assert ref.min_obstacle_clearance_m >= sw.clearance_m
    assert plan.report.min_obstacle_clearance_m >= sw.clearance_m


def test_layout_is_checked_first_and_names_the_slots():
    cfg = PlanConfig(origin=ORIGIN)
    with pytest.raises(SeparationError, match="formation slots") as err:
        plan_show(_drawing_trajs(cfg), 9, formation_offsets("grid", 9, 8.0),
                  _swarm(spacing_m=1.0))
    assert err.value.check == "layout"
    with pytest.raises(SeparationError, match="takeoff columns"):
        plan_show(_drawing_trajs(cfg), 9, formation_offsets("grid", 9, 1.0), _swarm())


def test_battery_bound_fails_before_planning():
    cfg = PlanConfig(origin=ORIGIN)
    cfg = replace(cfg, limits=replace(cfg.limits, endurance_s=40.0))
    with pytest.raises(SafetyError, match="battery margin too small") as err:
        plan_show_drawing(read_drawing(EXAMPLE), cfg, 400, _swarm())
    assert err.value.check == "battery"


def test_member_items_are_mission_items_of_the_moved_waypoints():
    cfg = PlanConfig(origin=ORIGIN)
    n = 9
    homes_enu = formation_offsets("grid", n, 8.0)
    result, plan = plan_show_drawing(read_drawing(EXAMPLE), cfg, n, _swarm(),
                                     homes_enu_m=homes_enu)
    f = plan.families[0]
    rep = result.missions[int(f.members[0])]
    wp = result.waypoints[int(f.members[0])]
    homes = [m.home for m in result.missions]
    got = _member_items(rep.items, wp, f, homes, cfg)
    for j, v in enumerate(f.members.tolist()):
        moved = replace(wp, pos_enu_m=wp.pos_enu_m + f.offsets_enu_m[j])
        colors = f.template.color_rgb[wp.index[1:]]
        want = mission_items(moved, colors, cfg, homes[v])
        # the same items apart from the sync holds (param1), which members share with the rep
        assert [(i.command, i.x, i.y, i.z) for i in got[j]] == \
               [(i.command, i.x, i.y, i.z) for i in want]
        assert [i.param1 for i in got[j]] == [i.param1 for i in rep.items]
    assert result.summary["families"] == 1
    assert result.summary["takeoff"]["min_column_separation_m"] == pytest.approx(8.0)


def test_layered_pads_make_one_family_per_row_each_in_its_own_layer():
    cfg = PlanConfig(origin=ORIGIN, canvas_width_m=1.5)
    sw = _swarm(spacing_m=2.0, formation_plane="vertical")
    n = 30  # 6 columns, 5 rows
    result, plan = plan_show_drawing(read_drawing(EXAMPLE), cfg, n, sw, home_layout="layered")
    assert len(plan.families) == 5 and result.summary["home_layout"] == "layered"
    for f in plan.families:  # a row: one altitude, one leg
        assert np.ptp(f.offsets_enu_m[:, 2]) == 0.0
    ref = check_separation(plan.trajectories(), 1.5)
    assert ref.min_separation_m >= 1.5
    assert 1.5 <= plan.report.min_separation_m <= ref.min_separation_m + 2 * ref.resample_error_m
    homes = np.array([m.home.alt_amsl_m for m in result.missions])
    np.testing.assert_allclose(homes, homes[0])  # every pad on the ground


def test_pads_under_a_horizontal_grid_are_one_family():
    cfg = PlanConfig(origin=ORIGIN)
    result, plan = plan_show_drawing(read_drawing(EXAMPLE), cfg, 20, _swarm(),
                                     home_layout="under")
    assert len(plan.families) == 1 and plan.extra["verification"] == "translation"
    assert result.summary["takeoff"]["min_column_separation_m"] == pytest.approx(8.0)
