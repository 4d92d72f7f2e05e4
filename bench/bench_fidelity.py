"""How precisely a painted stroke is flown, on the simulator calibrated against PX4 SITL.

    .venv/bin/python bench/bench_fidelity.py [--speeds 0.5,1,2] [--dynamics pointmass|jsbsim]

The vertical 6 m square of the recorded flights (10 m north of home, 8..14 m up) at each speed,
flown in virtual time through sim_harness.autopilot (RTK-level estimate noise, seeded):

- mission (tuned): waypoints from mission.waypoints.choose_waypoints (corners / sparse spacing,
  acceptance 0.3 m) and the parameters of mission.px4_tuning.px4_params_for
  (MPC_Z_V_AUTO_UP/DN = stroke speed, NAV_MC_ALT_RAD 0.2, jerk where needed); without the
  mission package: corner waypoints and those parameters set directly;
- offboard: mission.setpoints.offboard_setpoints rest-to-rest at 50 Hz, 2 m/s^2, with
  velocity + acceleration feed-forward and the drag term 1.0 x v (else the same profile built
  by sim_harness.fidelity);
- mission stiff (exploratory, not validated on real PX4): corner waypoints, the tuned
  parameters plus MPC_XY_P 1.8, MPC_XY_VEL_P_ACC 4, MPC_JERK_AUTO 20, MPC_ACC_HOR 5;
- baselines in the same run: mission with PX4 defaults and waypoints every 0.25 m (what a naive
  planner sends), offboard position-only setpoints at constant speed.

Errors as /work/shared/data/px4_sitl/README.md: distance of each position-estimate sample to the
square, from leaving the first corner to reaching the last. Time = stroke time / planned time.
Targets (issue 9): mission <= 6 cm mean, <= 20 cm max, within 25 % of the planned time;
offboard <= 4 cm mean, <= 15 cm max. Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from sim_harness import fidelity as fid

TUNED_FALLBACK = {"NAV_MC_ALT_RAD": 0.2}


def _square_traj(speed_m_s: float, step_m: float = 0.05):
    """The square as a mission.model.Trajectory (ENU), light on, constant speed."""
    from mission.model import Trajectory

    enu = np.array([(e, 10.0, u) for e, u in fid.SQUARE_EU_M])
    pts = fid.densify(enu, step_m)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return Trajectory(t_s=s / speed_m_s, pos_enu_m=pts, light_on=np.ones(len(pts), bool))


def _enu_to_ned(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    return np.stack([p[:, 1], p[:, 0], -p[:, 2]], axis=1)


def mission_tuned(speed: float, dynamics: str) -> tuple[fid.StrokeResult, str]:
    try:
        from mission.px4_tuning import px4_params_for
        from mission.waypoints import choose_waypoints
    except ImportError:
        params = dict(TUNED_FALLBACK, MPC_Z_V_AUTO_UP=speed, MPC_Z_V_AUTO_DN=speed)
        pts, how = fid.square_ned(), "corners (fallback)"
    else:
        wp = choose_waypoints(_square_traj(speed), acceptance_radius_m=0.3)
        params = {k: v for k, v in px4_params_for(wp).items() if k in fid_param_names()}
        pts, how = _enu_to_ned(wp.pos_enu_m), f"mission.waypoints ({len(wp)} wp)"
    res = fid.fly_mission(pts, speed_m_s=speed, accept_m=0.3, params=params, dynamics=dynamics)
    return res, how


def fid_param_names() -> set[str]:
    from sim_harness.params import PX4_PARAMS

    return set(PX4_PARAMS)


# Exploratory: stiffer horizontal position/velocity loops and faster jerk/acceleration on top of
# the planner's parameters (not measured on real PX4: a hint for mission.px4_tuning).
STIFF = {"MPC_XY_P": 1.8, "MPC_XY_VEL_P_ACC": 4.0, "MPC_JERK_AUTO": 20.0, "MPC_ACC_HOR": 5.0}


def mission_stiff(speed: float, dynamics: str) -> fid.StrokeResult:
    params = dict(
        TUNED_FALLBACK, MPC_Z_V_AUTO_UP=speed, MPC_Z_V_AUTO_DN=speed, MPC_XY_CRUISE=speed, **STIFF
    )
    return fid.fly_mission(
        fid.square_ned(), speed_m_s=speed, accept_m=0.3, params=params, dynamics=dynamics
    )


def mission_baseline(speed: float, dynamics: str) -> fid.StrokeResult:
    return fid.fly_mission(
        fid.densify(fid.square_ned(), 0.25), speed_m_s=speed, accept_m=0.3, dynamics=dynamics
    )


def offboard_ff(speed: float, dynamics: str) -> tuple[fid.StrokeResult, str]:
    try:
        from mission.setpoints import offboard_setpoints
    except ImportError:
        return fid.fly_offboard(
            fid.square_ned(),
            speed,
            profile="smooth",
            ff="posvelacc",
            drag_ff=1.0,
            dynamics=dynamics,
        ), "fidelity.smooth (fallback)"
    sch = offboard_setpoints(
        _square_traj(speed), rate_hz=50.0, profile="rest_to_rest", max_acc_m_s2=2.0, drag_coeff=1.0
    )
    res = fid.fly_schedule(
        sch.t_s,
        _enu_to_ned(sch.pos_enu_m),
        _enu_to_ned(sch.vel_enu_m_s),
        _enu_to_ned(sch.acc_enu_m_s2),
        corners_ned=fid.square_ned(),
        transit_speed_m_s=speed,
        dynamics=dynamics,
    )
    return res, "mission.setpoints rest_to_rest"


def offboard_baseline(speed: float, dynamics: str) -> fid.StrokeResult:
    return fid.fly_offboard(fid.square_ned(), speed, profile="const", ff="pos", dynamics=dynamics)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speeds", default="0.5,1,2")
    ap.add_argument("--dynamics", default="pointmass", choices=("pointmass", "jsbsim"))
    args = ap.parse_args()
    speeds = [float(s) for s in args.speeds.split(",")]
    rows = []
    t0 = time.perf_counter()
    for v in speeds:
        m, m_how = mission_tuned(v, args.dynamics)
        mb = mission_baseline(v, args.dynamics)
        ms = mission_stiff(v, args.dynamics)
        o, o_how = offboard_ff(v, args.dynamics)
        ob = offboard_baseline(v, args.dynamics)
        for mode, r, how, tgt in (
            ("mission", m, m_how, (0.06, 0.20, 0.25)),
            (
                "mission stiff",
                ms,
                "corners + MPC_XY_P 1.8, VEL_P 4, jerk 20, acc 5",
                (0.06, 0.20, 0.25),
            ),
            ("mission baseline", mb, "every 0.25 m, PX4 defaults", None),
            ("offboard", o, o_how, (0.04, 0.15, None)),
            ("offboard baseline", ob, "position only, constant speed", None),
        ):
            ok = None
            if tgt is not None:
                ok = (
                    r.mean_err_m <= tgt[0]
                    and r.max_err_m <= tgt[1]
                    and (tgt[2] is None or abs(r.time_ratio - 1.0) <= tgt[2])
                )
            rows.append(
                {
                    "speed_m_s": v,
                    "mode": mode,
                    "how": how,
                    "mean_cm": round(r.mean_err_m * 100, 1),
                    "max_cm": round(r.max_err_m * 100, 1),
                    "time_s": round(r.stroke_time_s, 1),
                    "planned_s": round(r.planned_time_s, 1),
                    "time_ratio": round(r.time_ratio, 2),
                    "target_met": ok,
                }
            )
    wall = time.perf_counter() - t0
    print(f"vertical 6 m square, dynamics={args.dynamics}, RTK-level noise; errors in cm")
    print(
        f"{'v m/s':>5} {'mode':<18} {'mean':>6} {'max':>7} {'time':>7} {'plan':>6} "
        f"{'ratio':>6} {'target':>7}  how"
    )
    for r in rows:
        tgt = {True: "met", False: "MISSED", None: "-"}[r["target_met"]]
        print(
            f"{r['speed_m_s']:>5} {r['mode']:<18} {r['mean_cm']:>6} {r['max_cm']:>7} "
            f"{r['time_s']:>7} {r['planned_s']:>6} {r['time_ratio']:>6} {tgt:>7}  {r['how']}"
        )
    by = {(r["speed_m_s"], r["mode"]): r for r in rows}
    vs_base = {
        f"{v}": {
            "mission_mean_vs_baseline": round(
                by[(v, "mission")]["mean_cm"] / max(by[(v, "mission baseline")]["mean_cm"], 1e-9), 2
            ),
            "offboard_mean_vs_baseline": round(
                by[(v, "offboard")]["mean_cm"] / max(by[(v, "offboard baseline")]["mean_cm"], 1e-9),
                2,
            ),
        }
        for v in speeds
    }
    print(f"wall time {wall:.1f} s")
    print(
        json.dumps(
            {
                "bench": "fidelity",
                "dynamics": args.dynamics,
                "rows": rows,
                "ratios_vs_baseline": vs_base,
                "wall_s": round(wall, 1),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
