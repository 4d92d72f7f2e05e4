"""How precisely a painted stroke is flown, on the simulator calibrated against PX4 SITL.

    .venv/bin/python bench/bench_fidelity.py [--speeds 0.5,1,2] [--dynamics pointmass|jsbsim]

The vertical 6 m square of the recorded flights (10 m north of home, 8..14 m up) at each speed,
flown in virtual time through sim_harness.autopilot (RTK-level estimate noise, seeded):

- mission: waypoints from mission.waypoints.choose_waypoints (corners / sparse spacing,
  acceptance 0.3 m) and the parameters of mission.px4_tuning.px4_params_for (Z speeds = stroke
  speed, NAV_MC_ALT_RAD 0.2, MPC_XY_P 1.8, MPC_ACC_HOR 4, MPC_JERK_AUTO 6). Its time is judged
  against mission.px4_tuning.px4_stroke_time_s (the time PX4 needs with the stops at the
  corners: the planned time the ground station reports); `len/v` is the ratio to
  length / speed, shown beside it;
- mission as recorded: the same waypoints with only the parameters of the measured 9/21 cm PX4
  flight (MPC_Z_V_AUTO_UP/DN = speed, NAV_MC_ALT_RAD 0.2) - the planner before this round;
- offboard: what the ground station streams - one mission.setpoints schedule (20 Hz,
  rest-to-rest, 2 m/s^2, velocity + acceleration feed-forward, drag 1.0 with its 0.25 s lead)
  from the hover point after take-off, pen up, to the first corner, a 1.5 s hold there (the
  link's pre-stream + start lead) and the square, pen down; errors over the lit part;
- offboard as recorded: the recorded 4.9/18 cm setup - the square's schedule alone (50 Hz, drag
  term without lead) after the harness' position-only transit and 5.7 s settle; errors from the
  schedule's start, so the unsettled start counts - the setpoints before this round;
- mission stiff (exploratory, not validated on real PX4): corner waypoints, the tuned
  parameters plus MPC_XY_P 1.8, MPC_XY_VEL_P_ACC 4, MPC_JERK_AUTO 20, MPC_ACC_HOR 5;
- baselines in the same run: mission with PX4 defaults and waypoints every 0.25 m (what a naive
  planner sends), offboard position-only setpoints at constant speed.

Errors as /work/shared/data/px4_sitl/README.md: distance of each position-estimate sample to the
square, from leaving the first corner to reaching the last. Time = stroke time / planned time.
Targets (issue 9): mission <= 6 cm mean, <= 20 cm max, within 25 % of the planned time;
offboard <= 4 cm mean, <= 15 cm max. Prints a table, then one JSON line; exits 1 when the
mission or offboard row misses its target at any speed (the other setups are for comparison).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' measuring helpers

from tests.geometry_oracle import distance_to_polyline
from tests.sim_harness import fidelity as fid

RECORDED_MISSION_PARAMS = ("MPC_Z_V_AUTO_UP", "MPC_Z_V_AUTO_DN", "NAV_MC_ALT_RAD")
HOVER_ENU_M = (0.0, 0.0, 8.0)  # where the harness' take-off ends (home, first corner's height)
SETTLE_S = 1.5  # the link's 1 s pre-stream + 0.5 s start lead, holding the first point


def _square_traj(speed_m_s: float, step_m: float = 0.05):
    """The square as a mission.model.Trajectory (ENU), light on, constant speed."""
    from mission.model import Trajectory

    enu = np.array([(e, 10.0, u) for e, u in fid.SQUARE_EU_M])
    pts = fid.densify(enu, step_m)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return Trajectory(t_s=s / speed_m_s, pos_enu_m=pts, light_on=np.ones(len(pts), bool))


def _gcs_traj(speed_m_s: float, step_m: float = 0.05):
    """Hover point -> first corner (pen up), SETTLE_S hold there, then the square (pen down)."""
    from mission.model import Trajectory

    sq = _square_traj(speed_m_s, step_m)
    tr = fid.densify(np.array([HOVER_ENU_M, sq.pos_enu_m[0]]), step_m)
    t_tr = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tr, axis=0), axis=1))])
    t_tr = t_tr / speed_m_s
    t0 = t_tr[-1] + SETTLE_S
    return Trajectory(
        t_s=np.concatenate([t_tr, [t0], t0 + sq.t_s[1:]]),
        pos_enu_m=np.vstack([tr, tr[-1:], sq.pos_enu_m[1:]]),
        light_on=np.concatenate([np.zeros(len(tr) + 1, bool), np.ones(len(sq) - 1, bool)]),
    )


def _enu_to_ned(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    return np.stack([p[:, 1], p[:, 0], -p[:, 2]], axis=1)


def _sim_params(params: dict[str, float]) -> dict[str, float]:
    from sim_harness.params import PX4_PARAMS

    return {k: v for k, v in params.items() if k in PX4_PARAMS}


def mission_planner(speed: float, dynamics: str, recorded: bool = False):
    """(result vs the PX4-aware planned time, ratio to length/speed, how)."""
    from mission.px4_tuning import px4_params_for, px4_stroke_time_s
    from mission.waypoints import choose_waypoints

    wp = choose_waypoints(_square_traj(speed), acceptance_radius_m=0.3)
    params = px4_params_for(wp)
    if recorded:
        params = {k: params[k] for k in RECORDED_MISSION_PARAMS}
    res = fid.fly_mission(
        _enu_to_ned(wp.pos_enu_m), speed_m_s=speed, accept_m=0.3, params=_sim_params(params),
        dynamics=dynamics,
    )
    naive = res.time_ratio
    res = replace(res, planned_time_s=px4_stroke_time_s(wp, params))
    return res, naive, f"mission.waypoints ({len(wp)} wp) + " + (
        "Z speeds, ALT_RAD" if recorded else "px4_params_for")


# Exploratory: stiffer horizontal position/velocity loops and faster jerk/acceleration on top of
# the planner's parameters (not measured on real PX4: changes the velocity-loop tuning).
STIFF = {"MPC_XY_P": 1.8, "MPC_XY_VEL_P_ACC": 4.0, "MPC_JERK_AUTO": 20.0, "MPC_ACC_HOR": 5.0}


def mission_stiff(speed: float, dynamics: str) -> fid.StrokeResult:
    params = dict(
        NAV_MC_ALT_RAD=0.2, MPC_Z_V_AUTO_UP=speed, MPC_Z_V_AUTO_DN=speed, MPC_XY_CRUISE=speed,
        **STIFF,
    )
    return fid.fly_mission(
        fid.square_ned(), speed_m_s=speed, accept_m=0.3, params=params, dynamics=dynamics
    )


def mission_baseline(speed: float, dynamics: str) -> fid.StrokeResult:
    return fid.fly_mission(
        fid.densify(fid.square_ned(), 0.25), speed_m_s=speed, accept_m=0.3, dynamics=dynamics
    )


def offboard_gcs(speed: float, dynamics: str) -> fid.StrokeResult:
    """The ground station's schedule (see module doc), measured over its lit part."""
    from mission.setpoints import offboard_setpoints

    sch = offboard_setpoints(
        _gcs_traj(speed), rate_hz=20.0, profile="rest_to_rest", max_acc_m_s2=2.0, drag_coeff=1.0
    )
    r = fid.fly_schedule(
        sch.t_s,
        _enu_to_ned(sch.pos_enu_m),
        _enu_to_ned(sch.vel_enu_m_s),
        _enu_to_ned(sch.acc_enu_m_s2),
        corners_ned=fid.square_ned(),
        transit_speed_m_s=speed,
        dynamics=dynamics,
    )
    t_start = float(r.t_s[0]) - 0.5 * 0.01  # first sample is one step after the start
    lit0 = t_start + float(sch.t_s[np.flatnonzero(sch.light_on)[0]])
    lit1 = t_start + float(sch.t_s[-1])
    m = (r.t_s >= lit0) & (r.t_s <= lit1)
    d = distance_to_polyline(r.pos_ned_m[m], fid.square_ned())
    arrived = float(r.t_s[-1])  # fly_schedule stops recording on arrival at the last point
    return replace(
        r, mean_err_m=float(d.mean()), max_err_m=float(d.max()), stroke_time_s=arrived - lit0,
        planned_time_s=lit1 - lit0,
    )


def offboard_recorded(speed: float, dynamics: str) -> fid.StrokeResult:
    from mission.setpoints import offboard_setpoints

    sch = offboard_setpoints(
        _square_traj(speed), rate_hz=50.0, profile="rest_to_rest", max_acc_m_s2=2.0,
        drag_coeff=1.0, drag_lead_s=0.0,
    )
    return fid.fly_schedule(
        sch.t_s,
        _enu_to_ned(sch.pos_enu_m),
        _enu_to_ned(sch.vel_enu_m_s),
        _enu_to_ned(sch.acc_enu_m_s2),
        corners_ned=fid.square_ned(),
        transit_speed_m_s=speed,
        dynamics=dynamics,
    )


def offboard_baseline(speed: float, dynamics: str) -> fid.StrokeResult:
    return fid.fly_offboard(fid.square_ned(), speed, profile="const", ff="pos", dynamics=dynamics)


MISSION_TGT = (0.06, 0.20, 0.25)
OFFBOARD_TGT = (0.04, 0.15, None)


def _target_met(r: fid.StrokeResult, tgt: tuple | None) -> bool | None:
    """Mean, max and (when given) time-ratio targets all met; None without a target."""
    if tgt is None:
        return None
    return (
        r.mean_err_m <= tgt[0]
        and r.max_err_m <= tgt[1]
        and (tgt[2] is None or abs(r.time_ratio - 1.0) <= tgt[2])
    )


def _rows_at(v: float, dynamics: str) -> list[dict]:
    """Every mode flown at speed `v`: one table row each."""
    m, m_naive, m_how = mission_planner(v, dynamics)
    mr, mr_naive, mr_how = mission_planner(v, dynamics, recorded=True)
    ms = mission_stiff(v, dynamics)
    mb = mission_baseline(v, dynamics)
    o = offboard_gcs(v, dynamics)
    orec = offboard_recorded(v, dynamics)
    ob = offboard_baseline(v, dynamics)
    return [
        {
            "speed_m_s": v,
            "mode": mode,
            "how": how,
            "mean_cm": round(r.mean_err_m * 100, 1),
            "max_cm": round(r.max_err_m * 100, 1),
            "time_s": round(r.stroke_time_s, 1),
            "planned_s": round(r.planned_time_s, 1),
            "time_ratio": round(r.time_ratio, 2),
            "time_ratio_len_over_v": None if naive is None else round(naive, 2),
            "target_met": _target_met(r, tgt),
        }
        for mode, r, naive, how, tgt in (
            ("mission", m, m_naive, m_how, MISSION_TGT),
            ("mission as recorded", mr, mr_naive, mr_how, MISSION_TGT),
            ("mission stiff", ms, ms.time_ratio, "corners + MPC_XY_P 1.8, VEL_P 4, jerk 20, acc 5",
             MISSION_TGT),
            ("mission baseline", mb, mb.time_ratio, "every 0.25 m, PX4 defaults", None),
            ("offboard", o, None, "transit + 1.5 s hold + square, 20 Hz, drag 1 lead 0.25 s",
             OFFBOARD_TGT),
            ("offboard as recorded", orec, None, "square only, 50 Hz, drag 1 no lead",
             OFFBOARD_TGT),
            ("offboard baseline", ob, None, "position only, constant speed", None),
        )
    ]


def _print_table(rows: list[dict], dynamics: str) -> None:
    print(f"vertical 6 m square, dynamics={dynamics}, RTK-level noise; errors in cm")
    print(
        f"{'v m/s':>5} {'mode':<21} {'mean':>6} {'max':>7} {'time':>7} {'plan':>6} "
        f"{'ratio':>6} {'len/v':>6} {'target':>7}  how"
    )
    for r in rows:
        tgt = {True: "met", False: "MISSED", None: "-"}[r["target_met"]]
        nv = "-" if r["time_ratio_len_over_v"] is None else r["time_ratio_len_over_v"]
        print(
            f"{r['speed_m_s']:>5} {r['mode']:<21} {r['mean_cm']:>6} {r['max_cm']:>7} "
            f"{r['time_s']:>7} {r['planned_s']:>6} {r['time_ratio']:>6} {nv:>6} {tgt:>7}  "
            f"{r['how']}"
        )


def _ratios_vs_baseline(rows: list[dict], speeds: list[float]) -> dict:
    """Per speed, the mean error of mission and offboard over their baselines and old setups."""
    by = {(r["speed_m_s"], r["mode"]): r for r in rows}

    def ratio(v, a, b):
        return round(by[(v, a)]["mean_cm"] / max(by[(v, b)]["mean_cm"], 1e-9), 2)

    return {
        f"{v}": {
            "mission_mean_vs_baseline": ratio(v, "mission", "mission baseline"),
            "mission_mean_vs_recorded_setup": ratio(v, "mission", "mission as recorded"),
            "offboard_mean_vs_baseline": ratio(v, "offboard", "offboard baseline"),
            "offboard_mean_vs_recorded_setup": ratio(v, "offboard", "offboard as recorded"),
        }
        for v in speeds
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0.5,1,2")
    ap.add_argument("--dynamics", default="pointmass", choices=("pointmass", "jsbsim"))
    args = ap.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    t0 = time.perf_counter()
    rows = [row for v in speeds for row in _rows_at(v, args.dynamics)]
    wall = time.perf_counter() - t0
    _print_table(rows, args.dynamics)
    vs_base = _ratios_vs_baseline(rows, speeds)
    # the product's two setups; the recorded and exploratory ones are shown for comparison
    missed = [f"{r['mode']} {r['speed_m_s']} m/s" for r in rows
              if r["mode"] in ("mission", "offboard") and r["target_met"] is False]
    print(f"wall time {wall:.1f} s; targets {'MISSED: ' + ', '.join(missed) if missed else 'met'}")
    print(
        json.dumps(
            {
                "bench": "fidelity",
                "dynamics": args.dynamics,
                "rows": rows,
                "ratios_vs_baseline": vs_base,
                "wall_s": round(wall, 1),
                "targets_met": not missed,
            }
        )
    )
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(main())
