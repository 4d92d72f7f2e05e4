"""Fly the painted-square setups measured on real PX4 SITL through the simulated autopilot, and
measure them the way /work/shared/data/px4_sitl/README.md defines it.

The stroke: a vertical square in the east-up plane, side 6 m, 10 m north of home, corners
(east, up) (-3, 8) -> (3, 8) -> (3, 14) -> (-3, 14) -> (-3, 8). Error = distance of each
position-estimate sample to the square polyline (3-D), between leaving the first corner and
reaching the last: for missions from MISSION_CURRENT = `first_stroke_seq` until the last item
is reached; for offboard over the stroke's scheduled window [t_stroke0, t_stroke1].
The stroke time of offboard flights is measured until the vehicle is back within 0.3 m of the
closing corner (after the schedule ended) - the lag shows there.

Used by tests/sim_harness/test_fidelity_px4.py and bench/bench_fidelity.py. Test support, not
part of the simulator: it only measures the simulator (and was `sim_harness.fidelity`), with the
tests' own distance to a polyline (tests/geometry_oracle.py). Pure computation on numpy arrays
plus an in-process Autopilot; reading the recorded CSV/JSON is the caller's job (`load_recorded`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from itertools import pairwise
from pathlib import Path

import numpy as np

from sim_harness.autopilot import Autopilot, PX4Mode, SimMissionItem
from sim_harness.errors import SimConfigError
from sim_harness.geodesy import geodetic2ned, ned2geodetic
from sim_harness.mission_items import DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT_INT, NAV_WAYPOINT
from tests.geometry_oracle import distance_to_polyline

HOME = (47.397742, 8.545594, 488.0)
SQUARE_EU_M = ((-3.0, 8.0), (3.0, 8.0), (3.0, 14.0), (-3.0, 14.0), (-3.0, 8.0))
SQUARE_NORTH_M = 10.0


def square_ned(north_m: float = SQUARE_NORTH_M, corners_eu=SQUARE_EU_M) -> np.ndarray:
    """The square's corners as NED metres from home, shape (5, 3)."""
    return np.array([(north_m, e, -u) for e, u in corners_eu], dtype=float)


def densify(corners_ned: np.ndarray, step_m: float) -> np.ndarray:
    """Points every `step_m` along the polyline, corners included."""
    out = [corners_ned[0]]
    for a, b in pairwise(corners_ned):
        n = max(1, round(float(np.linalg.norm(b - a)) / step_m))
        for k in range(1, n + 1):
            out.append(a + (b - a) * k / n)
    return np.array(out)


# ----------------------------------------------------------------------------- setups
@dataclass(frozen=True)
class StrokeResult:
    """What a flown stroke measured: errors in metres, times in seconds, samples for plots."""

    mean_err_m: float
    max_err_m: float
    stroke_time_s: float
    planned_time_s: float
    t_s: np.ndarray
    pos_ned_m: np.ndarray
    lag_m: float = math.nan

    @property
    def time_ratio(self) -> float:
        return self.stroke_time_s / self.planned_time_s


def _item(seq: int, lat: float, lon: float, alt_rel_m: float, hold_s: float, accept_m: float):
    return SimMissionItem(
        seq,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        NAV_WAYPOINT,
        0,
        1,
        hold_s,
        accept_m,
        0.0,
        math.nan,
        round(lat * 1e7),
        round(lon * 1e7),
        alt_rel_m,
    )


def mission_items_for(
    points_ned: np.ndarray,
    *,
    speed_m_s: float,
    accept_m: float,
    first_hold_s: float = 2.0,
    home=HOME,
) -> list[SimMissionItem]:
    """DO_CHANGE_SPEED then one NAV_WAYPOINT per point (relative altitude), the first with a
    hold - the layout of the recorded flights (first stroke item = seq 2)."""
    items = [SimMissionItem(0, 2, DO_CHANGE_SPEED, 0, 1, 1.0, speed_m_s, -1.0, 0.0, 0, 0, 0.0)]
    for i, (n, e, d) in enumerate(points_ned):
        lat, lon, _ = ned2geodetic(float(n), float(e), float(d), *home)
        items.append(_item(i + 1, lat, lon, -float(d), first_hold_s if i == 0 else 0.0, accept_m))
    return items


def new_autopilot(
    params: dict[str, float] | None = None,
    *,
    gps_noise_m: float = 0.02,
    seed: int = 7,
    dynamics: str = "pointmass",
) -> Autopilot:
    """A vehicle at HOME with RTK-like estimate noise (the recorded flights' setting)."""
    return Autopilot(
        system_id=1,
        home_lat_deg=HOME[0],
        home_lon_deg=HOME[1],
        home_alt_amsl_m=HOME[2],
        params=params,
        dynamics=dynamics,
        rng=np.random.default_rng(seed),
        gps_noise_m=gps_noise_m,
        max_substep_s=0.01,
    )


def fly_mission(
    points_ned: np.ndarray,
    *,
    speed_m_s: float,
    accept_m: float,
    params: dict[str, float] | None = None,
    dt_s: float = 0.01,
    timeout_s: float = 400.0,
    **ap_kwargs,
) -> StrokeResult:
    """Upload and fly the waypoint stroke from the ground; measure it (see module doc)."""
    ap = new_autopilot(params, **ap_kwargs)
    items = mission_items_for(points_ned, speed_m_s=speed_m_s, accept_m=accept_m)
    if ap.set_items(0, items) != 0 or ap.arm(True) != 0 or ap.start_mission(0) != 0:
        raise SimConfigError("the simulated vehicle refused the stroke mission")
    last_seq = len(items) - 1
    t0 = t1 = None
    ts, ps = [], []
    while ap.t_s < timeout_s:
        for ev in ap.step(dt_s):
            if ev.kind == "current_changed" and ev.seq == 2 and t0 is None:
                t0 = ev.t_s
            if ev.kind == "item_reached" and ev.seq == last_seq:
                t1 = ev.t_s
        if t0 is not None:
            ts.append(ap.t_s)
            ps.append(ap.pos_ned_m)
        if t1 is not None:
            break
    if t0 is None or t1 is None:
        t1 = ap.t_s
        t0 = t0 if t0 is not None else t1
    return _measure(
        np.array(ts),
        np.array(ps).reshape(-1, 3),
        t0,
        t1,
        t1 - t0,
        _planned_time(points_ned, speed_m_s),
    )


def _planned_time(points_ned: np.ndarray, speed_m_s: float) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points_ned, axis=0), axis=1))) / speed_m_s


def _measure(t, p, t0, t1, stroke_time_s, planned_s, corners=None) -> StrokeResult:
    corners = square_ned() if corners is None else corners
    m = (t >= t0) & (t <= t1)
    if not np.any(m):
        return StrokeResult(math.inf, math.inf, stroke_time_s, planned_s, t, p)
    d = distance_to_polyline(p[m], corners)
    return StrokeResult(float(d.mean()), float(d.max()), float(stroke_time_s), planned_s, t, p)


# ----------------------------------------------------------------------------- offboard
def offboard_schedule(
    corners_ned: np.ndarray,
    speed_m_s: float,
    *,
    profile: str,
    amax_m_s2: float = 2.0,
    rate_hz: float = 50.0,
):
    """Setpoint schedule along the polyline: arrays t_s, pos, vel, acc (NED).

    profile "const": constant speed along the path (infeasible at corners: the vehicle lags);
    "smooth": rest-to-rest per side with raised-cosine velocity ramps of peak acceleration
    `amax_m_s2` (ramp time pi*v/(2*amax)), as the recorded flight.
    """
    dt = 1.0 / rate_hz
    segs = []
    for a, b in pairwise(corners_ned):
        length = float(np.linalg.norm(b - a))
        u = (b - a) / length
        if profile == "const":
            T = length / speed_m_s

            def s_fn(t, L=length):
                return (speed_m_s * t, speed_m_s, 0.0)
        elif profile == "smooth":
            Tr = math.pi * speed_m_s / (2.0 * amax_m_s2)
            T = length / speed_m_s + Tr

            def s_fn(t, L=length, Tr=Tr, T=T):
                v = speed_m_s
                if t < Tr:
                    x = math.pi * t / Tr
                    return (
                        v / 2 * (t - Tr / math.pi * math.sin(x)),
                        v / 2 * (1 - math.cos(x)),
                        v / 2 * math.pi / Tr * math.sin(x),
                    )
                if t > T - Tr:
                    r = T - t
                    x = math.pi * r / Tr
                    return (
                        L - v / 2 * (r - Tr / math.pi * math.sin(x)),
                        v / 2 * (1 - math.cos(x)),
                        -v / 2 * math.pi / Tr * math.sin(x),
                    )
                return (v * Tr / 2 + v * (t - Tr), v, 0.0)
        else:
            raise SimConfigError(f"unknown offboard profile {profile!r}")
        segs.append((a, u, T, s_fn))
    total = sum(s[2] for s in segs)
    ts = np.arange(0.0, total + 1e-9, dt)
    pos = np.empty((len(ts), 3))
    vel = np.empty((len(ts), 3))
    acc = np.empty((len(ts), 3))
    for i, t in enumerate(ts):
        start = 0.0
        for a, u, T, s_fn in segs:
            if t <= start + T + 1e-12 or (a is segs[-1][0]):
                s, v, ac = s_fn(min(t - start, T))
                pos[i], vel[i], acc[i] = a + u * s, u * v, u * ac
                break
            start += T
    return ts, pos, vel, acc


def fly_offboard(
    corners_ned: np.ndarray,
    speed_m_s: float,
    *,
    profile: str,
    ff: str,
    drag_ff: float = 0.0,
    amax_m_s2: float = 2.0,
    rate_hz: float = 50.0,
    **kwargs,
) -> StrokeResult:
    """The recorded offboard setups: `offboard_schedule` streamed by `fly_schedule`.

    ff: "pos" (position only) or "posvelacc" (+ velocity, + acceleration + drag_ff * velocity).
    """
    ts, pos, vel, acc = offboard_schedule(
        corners_ned, speed_m_s, profile=profile, amax_m_s2=amax_m_s2, rate_hz=rate_hz
    )
    if ff == "pos":
        vel_sp = acc_sp = None
    elif ff == "posvelacc":
        vel_sp, acc_sp = vel, acc + drag_ff * vel
    else:
        raise SimConfigError(f"unknown feed-forward {ff!r}: use 'pos' or 'posvelacc'")
    return fly_schedule(
        ts, pos, vel_sp, acc_sp, corners_ned=corners_ned, transit_speed_m_s=speed_m_s, **kwargs
    )


def fly_schedule(
    sched_t_s: np.ndarray,
    pos_ned_m: np.ndarray,
    vel_ned_m_s: np.ndarray | None,
    acc_ned_m_s2: np.ndarray | None,
    *,
    corners_ned: np.ndarray,
    transit_speed_m_s: float = 1.0,
    params: dict[str, float] | None = None,
    dt_s: float = 0.01,
    settle_s: float | None = None,
    **ap_kwargs,
) -> StrokeResult:
    """Take off, move the position setpoint to the schedule's start at `transit_speed_m_s`
    and hold it there until `settle_s` after the switch to offboard (default: the transit
    time + 5.7 s, i.e. 16.1 s at 1 m/s as in the recorded flights), then stream the schedule
    at its own rate (sample k sent at t_start + t_s[k]).
    Errors are measured against the polyline `corners_ned` over the schedule's window."""
    ap = new_autopilot(params, **ap_kwargs)
    ts = np.asarray(sched_t_s, dtype=float)
    pos = np.asarray(pos_ned_m, dtype=float)
    ap.arm(True)
    ap.takeoff(-float(pos[0][2]))
    while ap.t_s < 12.0:
        ap.step(dt_s)
    hover = ap.pos_ned_m
    first = pos[0]
    transit_len = float(np.linalg.norm(first - hover))
    t_transit0 = ap.t_s
    period = float(np.median(np.diff(ts))) if len(ts) > 1 else 0.02

    def transit_sp(now: float) -> np.ndarray:
        s = min((now - t_transit0) * transit_speed_m_s, transit_len)
        return hover + (first - hover) * (s / transit_len if transit_len > 0 else 1.0)

    ap.offboard_setpoint(pos_ned_m=hover)
    if ap.set_mode(*PX4Mode.OFFBOARD.value) != 0:
        raise SimConfigError("offboard switch denied")
    if settle_s is None:
        settle_s = transit_len / transit_speed_m_s + 5.7
    t_start = ap.t_s + settle_s
    next_sp = ap.t_s
    rec_t, rec_p = [], []
    end = t_start + ts[-1]
    arrived = None
    while ap.t_s < end + 15.0:
        now = ap.t_s
        if now + 1e-9 >= next_sp:
            if now < t_start:
                ap.offboard_setpoint(pos_ned_m=transit_sp(now))
            else:
                k = min(
                    int(np.searchsorted(ts, now - t_start + 1e-9, side="right")) - 1, len(ts) - 1
                )
                ap.offboard_setpoint(
                    pos_ned_m=pos[k],
                    vel_ned_m_s=None if vel_ned_m_s is None else vel_ned_m_s[k],
                    acc_ned_m_s2=None if acc_ned_m_s2 is None else acc_ned_m_s2[k],
                )
            next_sp += period
        ap.step(dt_s)
        if ap.t_s >= t_start:
            rec_t.append(ap.t_s)
            p = ap.pos_ned_m
            rec_p.append(p)
            if arrived is None and ap.t_s >= end - 0.5 and np.linalg.norm(p - pos[-1]) <= 0.3:
                arrived = ap.t_s
                break
    t = np.array(rec_t)
    p = np.array(rec_p).reshape(-1, 3)
    stroke_time = (arrived if arrived is not None else ap.t_s) - t_start
    res = _measure(t, p, t_start, end, stroke_time, float(ts[-1]), corners_ned)
    return replace(res, lag_m=schedule_lag(t, p, t_start, ts, pos))


# ----------------------------------------------------------------------------- recordings
@dataclass(frozen=True)
class Recorded:
    """A recorded PX4 flight re-expressed in NED from its home, with the README's window."""

    name: str
    setup: dict
    t_s: np.ndarray
    pos_ned_m: np.ndarray
    t0_s: float
    t1_s: float


def load_recorded(data_dir: Path, name: str) -> Recorded:
    """Read NAME.csv/.json; estimates re-based from the EKF origin to home."""
    setup = json.loads((data_dir / f"{name}.json").read_text())
    raw = np.genfromtxt(data_dir / f"{name}.csv", delimiter=",", names=True)
    h, o = setup["home"], setup["origin"]
    hn, he, hd = geodetic2ned(h[0], h[1], h[2], o[0], o[1], o[2])
    p = np.stack([raw["est_n_m"] - hn, raw["est_e_m"] - he, raw["est_d_m"] - hd], axis=1)
    if setup["kind"] == "mission":
        prog = setup["progress"]
        t0 = next(pt for pt, seq, _ in prog if seq == setup["first_stroke_seq"])
        t1 = prog[-1][0]
    else:
        t0, t1 = setup["t_stroke0"], setup["t_stroke1"]
    return Recorded(name, setup, raw["t_s"], p, float(t0), float(t1))


def measure_recorded(rec: Recorded) -> StrokeResult:
    """The README's errors of a recorded flight; stroke time as `fly_*` measure it."""
    corners = square_ned()
    if rec.setup["kind"] == "mission":
        stroke = rec.t1_s - rec.t0_s
        planned = 24.0 / rec.setup["speed"]
    else:
        m = (rec.t_s >= rec.t1_s - 0.5) & (
            np.linalg.norm(rec.pos_ned_m - corners[-1], axis=1) <= 0.3
        )
        arrive = float(rec.t_s[np.argmax(m)]) if np.any(m) else float(rec.t_s[-1])
        stroke = arrive - rec.t0_s
        planned = float(rec.setup.get("planned_T", 24.0))
    return _measure(rec.t_s, rec.pos_ned_m, rec.t0_s, rec.t1_s, stroke, planned, corners)


def schedule_lag(
    t_s: np.ndarray,
    pos_ned_m: np.ndarray,
    t_start_s: float,
    sched_t_s: np.ndarray,
    sched_pos_ned_m: np.ndarray,
) -> float:
    """Median distance between the scheduled position and the vehicle over the schedule."""
    m = (t_s >= t_start_s) & (t_s <= t_start_s + sched_t_s[-1])
    if not np.any(m):
        return math.nan
    k = np.clip(np.searchsorted(sched_t_s, t_s[m] - t_start_s), 0, len(sched_t_s) - 1)
    return float(np.median(np.linalg.norm(pos_ned_m[m] - sched_pos_ned_m[k], axis=1)))


def trace_distance(pos_a_ned_m: np.ndarray, pos_b_ned_m: np.ndarray) -> tuple[float, float]:
    """(mean, max) distance from each point of path a to the nearest point of path b (m)."""
    from scipy.spatial import cKDTree

    d, _ = cKDTree(np.asarray(pos_b_ned_m)).query(np.asarray(pos_a_ned_m))
    return float(np.mean(d)), float(np.max(d))


def recorded_offboard_lag(rec: Recorded) -> float:
    """`schedule_lag` of a recorded offboard flight (its schedule rebuilt from the setup)."""
    st = rec.setup
    ts, pos, _, _ = offboard_schedule(
        square_ned(),
        st["speed"],
        profile=st["profile"],
        amax_m_s2=st.get("amax", 2.0),
        rate_hz=st["rate_hz"],
    )
    return schedule_lag(rec.t_s, rec.pos_ned_m, rec.t0_s, ts, pos)
