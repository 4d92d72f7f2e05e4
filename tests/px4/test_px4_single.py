"""One real PX4 SIH quad (RTK-level noise, home from the plan): what PX4 accepts, what it flies.

Driven through `dronepaint plan` / `dronepaint fly` as subprocesses; judged from PX4's side only:
SIH ground truth (HIL_STATE_QUATERNION) for the path, PX4's GCS link for its mission, parameters,
modes and light output (SERVO_OUTPUT_RAW). Measured numbers go to tests/artifacts/px4_tier.json
before any assertion, so a missed target still leaves its figures.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission import px4_tuning
from sim_harness.params import PX4_PARAMS
from tests.px4 import helpers as h
from tests.px4.px4_observe import mavlink

pytestmark = [pytest.mark.px4, pytest.mark.timeout(420)]

#: every parameter the mission tuning writes (mission.px4_tuning.px4_params_for) or assumes a PX4
#: default for, the offboard take-off altitude fly sets, and the light output's function
TUNING_PARAMS = sorted({"MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN", "NAV_MC_ALT_RAD", "MPC_XY_CRUISE",
                        "MPC_XY_P", "MPC_ACC_HOR", "MPC_JERK_AUTO", *px4_tuning.PX4_DEFAULTS})
FLY_PARAMS = ["MIS_TAKEOFF_ALT", "PWM_MAIN_FUNC9"]
ON_US, OFF_US = 2000, 1000        # PX4's actuator-set output for +1 / -1 (measured, see README)
MISSION_TARGET = {"mean_cm": 6.0, "max_cm": 20.0, "time_band": 0.25}
#: a .plan's frames (QGC: 0 GLOBAL, 3 GLOBAL_RELATIVE_ALT) as MISSION_ITEM_INT carries them
INT_FRAME = {0: 5, 3: 6}
OFFBOARD_TARGET = {"mean_cm": 4.0, "max_cm": 15.0, "time_band": 0.25}


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return h.plan_square(tmp_path_factory.mktemp("plan") / "plan")


@pytest.fixture(scope="module")
def rig(px4_rig, plan_dir):
    px4_rig.start(1, plan_dir=plan_dir, params=h.PX4_LIGHT_PARAMS)
    return px4_rig


def test_tuning_parameters_exist_typed_and_read_back(rig, plan_dir):
    peer = rig.watches[0].peer
    wanted = h.json.loads((plan_dir / "summary.json").read_text())["vehicles"][0]["px4_params"]
    assert set(wanted) <= set(TUNING_PARAMS), wanted
    record, problems = {}, []
    for name in TUNING_PARAMS + FLY_PARAMS:
        got = peer.param_get(name)
        assert got is not None, f"PX4 has no parameter {name}"
        value, ptype = got
        spec = PX4_PARAMS.get(name)
        record[name] = {"px4_default": value, "px4_type": ptype,
                        "sim_default": spec and spec.default, "sim_type": spec and spec.param_type}
        if spec is None or spec.param_type != ptype:
            problems.append(f"{name}: PX4 type {ptype}, sim {spec and spec.param_type}")
        assumed = px4_tuning.PX4_DEFAULTS.get(name)
        if assumed is not None and not math.isclose(value, assumed, rel_tol=1e-6):
            problems.append(f"{name}: PX4 default {value}, mission.px4_tuning assumes {assumed}")
        new = wanted.get(name, value + (1 if ptype == mavlink.MAV_PARAM_TYPE_INT32 else 0.1))
        if name == "PWM_MAIN_FUNC9":
            new = 302
        echoed = peer.param_set(name, new, ptype)
        back = peer.param_get(name)
        restored = peer.param_set(name, value, ptype)
        record[name].update(set_to=new, echoed=echoed and echoed[0], read_back=back and back[0])
        assert echoed is not None and back is not None and restored is not None, name
        assert math.isclose(back[0], new, rel_tol=1e-6, abs_tol=1e-6), (name, new, back)
        assert back[1] == ptype and math.isclose(restored[0], value, rel_tol=1e-6), name
    h.write_artifact("px4_tier.json", "parameters", {"params": record, "problems": problems})
    assert not problems, problems


def _plan_items(plan_dir, vehicle_id=1) -> list[dict]:
    plan = h.json.loads((plan_dir / f"vehicle_{vehicle_id}.plan").read_text())
    home = plan["mission"]["plannedHomePosition"]
    return [{"seq": k, **it, "home": home} for k, it in enumerate(plan["mission"]["items"])]


def _same_item(px4, planned: dict) -> bool:
    p = [math.nan if v is None else float(v) for v in planned["params"]]
    got = [px4.param1, px4.param2, px4.param3, px4.param4]
    params_ok = all((math.isnan(a) and math.isnan(b)) or math.isclose(a, b, abs_tol=1e-4)
                    for a, b in zip(got, p[:4], strict=True))
    pos_ok = True
    if planned["frame"] != 2:  # MAV_FRAME_MISSION items carry no position
        pos_ok = (px4.x == round(p[4] * 1e7) and px4.y == round(p[5] * 1e7)
                  and math.isclose(px4.z, p[6], abs_tol=1e-3))
    frame = INT_FRAME.get(planned["frame"], planned["frame"])
    return px4.command == planned["command"] and px4.frame == frame and params_ok and pos_ok


def test_do_set_servo_refused_by_px4(rig, plan_dir, tmp_path):
    """(Before any flight: the vehicle must stand at its plan home.) PX4's mission protocol
    refuses DO_SET_SERVO (183): MISSION_ACK UNSUPPORTED, and `fly`
    of a `--light-command servo` plan fails naming it, nothing armed (the sim is held to the
    same refusal below)."""
    servo_plan = h.plan_square(tmp_path / "servo", "--light-command", "servo")
    items = _plan_items(servo_plan)
    assert 183 in {it["command"] for it in items}
    w = rig.watches[0]
    ack = w.peer.mission_upload([_wire(it) for it in items])
    flight = h.fly(rig, servo_plan, tmp_path / "log")
    said = flight.proc.stdout + flight.proc.stderr
    h.write_artifact("px4_tier.json", "do_set_servo", {
        "px4_ack": ack, "fly_rc": flight.proc.returncode, "fly_said": said[-400:]})
    assert ack == mavlink.MAV_MISSION_UNSUPPORTED, ack
    # fly refuses it before connecting (exit 2, bad input) or PX4 refuses the upload (exit 1)
    assert flight.proc.returncode in (1, 2), flight.describe()
    assert any(k in said for k in ("UNSUPPORTED", "DO_SET_SERVO", "183")), flight.describe()
    assert not any(m.armed for m in w.peer.modes if m.t_wall_s >= flight.t0_wall_s)


@pytest.fixture(scope="module")
def mission_pair(rig, plan_dir, tmp_path_factory):
    """The square flown once in mission mode through `dronepaint fly --land-at-end`, on PX4
    and (at the same time) on `dronepaint sim`."""
    return h.fly_px4_and_sim(rig, plan_dir, tmp_path_factory.mktemp("fly_mission"),
                             "--land-at-end")


@pytest.fixture(scope="module")
def mission_flight(mission_pair):
    return mission_pair.px4


def test_mission_items_accepted_flown_and_light_seen(rig, plan_dir, mission_flight):
    w = rig.watches[0]
    planned = _plan_items(plan_dir)
    kinds = sorted({it["command"] for it in planned})
    downloaded = w.peer.mission_download()
    lights = mission_flight.lights[0]
    modes = [m.mode for m in w.peer.mode_changes()
             if mission_flight.t0_wall_s <= m.t_wall_s <= mission_flight.t1_wall_s]
    sc = h.score(mission_flight, plan_dir, 1)
    h.write_artifact("px4_tier.json", "mission_items", {
        "fly_rc": mission_flight.proc.returncode, "commands": kinds,
        "downloaded": downloaded and len(downloaded), "planned": len(planned), "modes": modes,
        "light_us": [(round(t - sc.t_start_wall_s, 2), v) for t, v in lights]})
    assert 187 in kinds and 183 not in kinds, kinds
    assert mission_flight.proc.returncode == 0, mission_flight.describe()
    assert downloaded is not None and len(downloaded) == len(planned)
    bad = [it["seq"] for it, got in zip(planned, downloaded, strict=True) if not _same_item(got,
                                                                                        it)]
    assert not bad, f"PX4 holds other items than planned at {bad}"
    assert "AUTO.MISSION" in modes, modes
    assert sc.reached_end, sc
    on = [t for t, v in lights if v == ON_US]
    off = [t for t, v in lights if v == OFF_US and on and t > on[0]]
    assert on and off, f"light never switched on and off in PX4's outputs: {lights}"
    assert abs(on[0] - sc.t_start_wall_s) < 1.0, (on[0] - sc.t_start_wall_s)
    assert abs(off[0] - sc.t_end_wall_s) < 1.0, (off[0] - sc.t_end_wall_s)


def _precision(name: str, flight, plan_dir, target: dict, extra: dict):
    """Record, then check, the stroke's targets on PX4's own position estimate (as issue 20
    and the recorded flights state them); SIH's true path is recorded beside it."""
    sc = h.score(flight, plan_dir, 1, "estimate")
    truth = h.score(flight, plan_dir, 1, "truth")
    h.write_artifact("px4_tier.json", name, {**sc.as_dict(), "truth": truth.as_dict(),
                                             "target": target, **extra})
    return sc


def _assert_targets(sc, target: dict) -> None:
    assert sc.reached_end, sc
    assert sc.mean_error_m * 100 <= target["mean_cm"], sc.as_dict()
    assert sc.max_error_m * 100 <= target["max_cm"], sc.as_dict()
    assert abs(sc.time_ratio - 1) <= target["time_band"], sc.as_dict()


def test_mission_stroke_precision_on_px4(rig, plan_dir, mission_flight):
    v = (mission_flight.summary or {"vehicles": [{}]})["vehicles"][0]
    sc = _precision("mission_precision", mission_flight, plan_dir, MISSION_TARGET, {
        "fly_rc": mission_flight.proc.returncode,
        "fly_planned_duration_s": v.get("planned_duration_s"),
        "fly_deviation_mean_m": v.get("deviation_mean_m")})
    assert mission_flight.proc.returncode == 0, mission_flight.describe()
    _assert_targets(sc, MISSION_TARGET)


def _acceptance_times(flight, plan_dir, alt_radius_m: float) -> list[float]:
    """When PX4's own position estimate came within each waypoint's acceptance (its param2
    horizontally, NAV_MC_ALT_RAD vertically), waypoint after waypoint (wall s)."""
    import pymap3d

    items = _plan_items(plan_dir)
    t, pos = h.truth_enu(flight.estimate[0], h.ORIGIN)
    out: list[float] = []
    for it in (i for i in items if i["command"] == 16):
        lat, lon, alt = it["params"][4:7]
        alt += 0.0 if it["frame"] == 0 else it["home"][2]
        w = np.array(pymap3d.geodetic2enu(lat, lon, alt, *h.ORIGIN))
        after = t > (out[-1] if out else -np.inf)
        near = after & (np.hypot(*(pos[:, :2] - w[:2]).T) < it["params"][1]) \
            & (np.abs(pos[:, 2] - w[2]) < alt_radius_m)
        if not near.any():
            break
        out.append(float(t[np.argmax(near)]))
    return out


def test_mission_timing_matches_the_planner_model_on_px4(rig, plan_dir, mission_flight):
    """mission.px4_tuning's stroke time (fly's `planned_duration_s`) against PX4: from PX4
    accepting the first waypoint to accepting the last, judged on its own estimate."""
    v = (mission_flight.summary or {"vehicles": [{}]})["vehicles"][0]
    wanted = h.json.loads((plan_dir / "summary.json").read_text())["vehicles"][0]["px4_params"]
    times = _acceptance_times(mission_flight, plan_dir, wanted["NAV_MC_ALT_RAD"])
    planned = v.get("planned_duration_s")
    measured = times[-1] - times[0] if len(times) >= 2 else math.inf
    h.write_artifact("px4_tier.json", "mission_timing", {
        "accepted_s": [round(x - times[0], 2) for x in times], "px4_stroke_s": round(measured, 2),
        "planned_s": planned, "ratio": planned and round(measured / planned, 3)})
    waypoints = sum(1 for it in _plan_items(plan_dir) if it["command"] == 16)
    assert len(times) == waypoints, times
    assert planned and abs(measured / planned - 1) <= 0.10, (measured, planned)


def _wire(item: dict) -> dict:
    """A .plan SimpleItem as MISSION_ITEM_INT fields."""
    p = [math.nan if v is None else float(v) for v in item["params"]]
    if item["frame"] == 2:
        return {"frame": 2, "command": item["command"], "params": p[:4], "x": 0, "y": 0, "z": 0}
    return {"frame": INT_FRAME.get(item["frame"], item["frame"]), "command": item["command"],
            "params": p[:4],
            "x": round(p[4] * 1e7), "y": round(p[5] * 1e7), "z": p[6]}


@pytest.fixture(scope="module")
def offboard_pair(rig, plan_dir, tmp_path_factory, mission_flight):
    """The square in offboard mode on a fresh PX4 (the mission flight landed off home), then on
    `dronepaint sim`."""
    rig.start(1, plan_dir=plan_dir, params=h.PX4_LIGHT_PARAMS)
    return h.fly_px4_and_sim(rig, plan_dir, tmp_path_factory.mktemp("fly_offboard"),
                             "--mode", "offboard", "--land-at-end", together=False)


@pytest.fixture(scope="module")
def offboard_flight(offboard_pair):
    return offboard_pair.px4


def test_offboard_stroke_precision_and_light_on_px4(rig, plan_dir, offboard_flight):
    lights = offboard_flight.lights[0]
    v = (offboard_flight.summary or {"vehicles": [{}]})["vehicles"][0]
    truth = h.score(offboard_flight, plan_dir, 1)
    sc = _precision("offboard_precision", offboard_flight, plan_dir, OFFBOARD_TARGET, {
        "fly_rc": offboard_flight.proc.returncode,
        "fly_planned_duration_s": v.get("planned_duration_s"),
        "light_us": [(round(t - truth.t_start_wall_s, 2), val) for t, val in lights]})
    assert offboard_flight.proc.returncode == 0, offboard_flight.describe()
    on = [t for t, val in lights if val == ON_US]
    off = [t for t, val in lights if val == OFF_US and on and t > on[0]]
    assert on and off, f"light never switched on and off in PX4's outputs: {lights}"
    assert abs(on[0] - truth.t_start_wall_s) < 1.0, on[0] - truth.t_start_wall_s
    assert abs(off[0] - truth.t_end_wall_s) < 1.0, off[0] - truth.t_end_wall_s
    _assert_targets(sc, OFFBOARD_TARGET)


def test_sim_refuses_do_set_servo_like_px4(plan_dir, tmp_path):
    """The project's simulator, asked the same: a DO_SET_SERVO mission must end UNSUPPORTED."""
    from tests.px4.px4_observe import MavPeer

    servo_plan = h.plan_square(tmp_path / "servo", "--light-command", "servo")
    with h.SimVehicles(plan_dir, tmp_path / "simlog") as sim:
        peer = MavPeer(f"udpin:127.0.0.1:{sim.ports[0]}", 1)
        try:
            assert peer.wait_heartbeat(10.0), sim.stderr
            ack = peer.mission_upload([_wire(it) for it in _plan_items(servo_plan)])
            ok_ack = peer.mission_upload([_wire(it) for it in _plan_items(plan_dir)])
        finally:
            peer.close()
    h.write_artifact("px4_tier.json", "sim_do_set_servo", {"sim_ack": ack, "sim_ack_187": ok_ack})
    assert ack == mavlink.MAV_MISSION_UNSUPPORTED, ack
    assert ok_ack == mavlink.MAV_MISSION_ACCEPTED, ok_ack


#: the sim must not be kinder than PX4 (issue 19/20), nor absurdly worse
SIM_BAND = (0.9, 2.0)


def _side_by_side(pair, plan_dir) -> dict:
    """PX4's and the sim's stroke scores on the same source, and their ratios."""
    out = {}
    for source in ("truth", "estimate"):
        px4 = h.score(pair.px4, plan_dir, 1, source)
        sim = h.sim_score(pair.sim_log, plan_dir, 1, source)
        out[source] = {"px4": px4, "sim": sim, "ratio": {
            k: round(a / b, 3) if b and math.isfinite(b) else None for k, a, b in (
                ("mean", sim.mean_error_m, px4.mean_error_m),
                ("max", sim.max_error_m, px4.max_error_m),
                ("time", sim.stroke_time_s, px4.stroke_time_s))}}
    return out


@pytest.mark.parametrize("mode", ["mission", "offboard"])
def test_sim_is_not_kinder_than_px4(mode, plan_dir, mission_pair, offboard_pair):
    """The same plan and the same `dronepaint fly` command on `dronepaint sim` (real time;
    mission mode flown alongside PX4, offboard after it), both with RTK-level GPS noise:
    acceptance, stroke time and path error side by side, like with like — PX4's estimate
    against the sim's estimate, SIH's true position against the sim's true position.

    Held: the mean error on the estimate within SIM_BAND × PX4's (what the targets and the
    recorded PX4 flights are stated in, and what PX4's controller makes of a plan: 1.7-2.8 cm
    over 8 identical offboard flights here) and the stroke time within 25 %. Recorded beside
    it, not held: the maxima (one sample each) and the errors on the truth, whose gap to the
    estimate is PX4's EKF error of that flight — SIH truth 3.1-6.6 cm over 7 identical offboard
    flights, a spread no single pair of flights can be held to 0.9 × against (the sim's
    estimate bias is set at the upper end of PX4's, `sim_harness.autopilot.EST_*`)."""
    pair = mission_pair if mode == "mission" else offboard_pair
    both = _side_by_side(pair, plan_dir)
    h.write_artifact("px4_vs_sim.json", mode, {
        "px4_fly_rc": pair.px4.proc.returncode, "sim_fly_rc": pair.sim_proc.returncode,
        **{src: {"px4": v["px4"].as_dict(), "sim": v["sim"].as_dict(),
                 **{f"sim_over_px4_{k}": r for k, r in v["ratio"].items()}}
           for src, v in both.items()}})
    assert pair.px4.proc.returncode == pair.sim_proc.returncode, (
        pair.px4.describe(), pair.sim_proc.stderr[-2000:])
    lo, hi = SIM_BAND
    for src, v in both.items():
        assert v["sim"].reached_end and v["px4"].reached_end, (src, v["sim"], v["px4"])
        assert abs(v["ratio"]["time"] - 1) <= 0.25, (src, v["ratio"])
    est = both["estimate"]
    assert lo <= est["ratio"]["mean"] <= hi, (est["ratio"], est["sim"].as_dict(),
                                              est["px4"].as_dict())
