"""Feasible offboard setpoint schedules (position + velocity + acceleration) from a Trajectory.

PX4 follows streamed position setpoints with a lag (1.2 m at 1 m/s measured) unless it gets
velocity and acceleration feed-forward from a schedule it can actually fly. Two profiles:

- ``"rest_to_rest"`` (default): the path is cut at corners (turns sharper than
  `corner_angle_deg` over ±`corner_window_m`), pen changes and holds; each piece is flown from
  rest to rest at its own speed V (the trajectory's top speed on it, lowered so that the
  centripetal acceleration V²·κ stays within `max_acc_m_s2`) with raised-cosine ramps:
  v(t) = V/2·(1 − cos(π t / T)), T = π V / (2 a_ramp), so the along-path acceleration peaks
  at exactly a_ramp and is continuous (zero at both ends of a ramp). A piece too short to
  reach V gets V = sqrt(2 a_ramp L / π). Feasible by construction on hand-drawn paths too: each
  piece is resampled every 5 mm (finer when one stream step V/rate is shorter) and
  Gaussian-smoothed (σ 3 cm, halved until every point is within SMOOTH_TOL_M = 1 cm of the
  original polyline; ends pinned, straight lines stay exact), so centimetre kinks from
  depth/tremor jitter no longer make the streamed direction jump. a_max bounds the combined
  acceleration (|a_tan + a_centripetal|, as `PlanConfig.max_acc_m_s2` does): a piece that bends
  ramps at a_ramp ≤ a_max (one of RAMP_ACC_SHARES × a_max) and flies the fastest (V, a_ramp)
  with V ≤ the top speed and hypot(a_ramp-profile a_tan(s), v(s)²·κ(s)) ≤ a_max along the ramp
  profile's own v(s), κ the discrete turn curvature (turn angle / mean spacing) of that path; a
  straight piece ramps at a_max. A piece that a missed kink would slow below 70 % of its top
  speed is split (stopped) at its sharpest bend when that is faster. The streamed positions'
  finite-difference acceleration stays within a_max plus what the 5 mm chords can add to it
  (tests/mission/test_setpoints_feasible.py derives the bound; on the example drawing at 20 Hz ≤
  0.999·a_max; until issue 19 the ramps allowed 1.2·a_max combined: 1.09·a_max there, and
  1.24·a_max on noisy strokes). (This is the profile of the measured 4.9/18 cm PX4 flight: a 6 m
  side at 1 m/s with a_max 2 m/s² takes 6 + π/4 s.)
- ``"curvature"``: the trajectory's own time law (curvature-limited, no stops at corners),
  resampled at the stream rate; velocity and acceleration by central differences.

Velocity feed-forward is the path tangent × speed; acceleration is tangent × along-path
acceleration + path curvature × speed². `drag_coeff` adds a drag feed-forward:
acc += drag_coeff · vel(t + drag_lead_s) (PX4 SIH needed 1.0 s⁻¹). The lead (default 0.5 s)
is there because a thrust command takes effect only after the attitude loop and the motors
and PX4's velocity loop have responded: it must balance the drag of the velocity the vehicle
will have then, not the one it has now. With the lag-free drag term the vehicle falls behind
when it speeds up and runs ahead when it brakes — at the corners, where the path turns, that
shows as overshoot. Measured on real PX4 SITL (the px4 tier's 5 m square at 1 m/s through
`dronepaint fly --mode offboard`, PX4's estimate): lead 0.25 s 3.3-3.9 cm mean / 10.5-14.0
max (3 flights), 0.5 s 2.5 / 6.2, 2.5 / 6.2 and 3.9 / 12.2 (a flight on a loaded machine);
without drag feed-forward 11.7 / 25.6. (0.25 s had been the optimum on the simulator before
its horizontal lag was calibrated to PX4's 0.3 s.) Frames: ENU metres from the plan origin
(the link converts to NED).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from mission.errors import PlanError
from mission.model import Trajectory
from mission.polyline import distance_to_polyline
from mission.resample import arc_length, resample_equidistant
from mission.timing import discrete_kinematics, turn_curvature
from mission.waypoints import corner_indices

PROFILES = ("rest_to_rest", "curvature")
#: spacing of the flown path a piece is resampled at (finer when the stream step is finer)
DENSE_SPACING_M = 0.005
MIN_SPACING_M = 0.0005
#: Gaussian smoothing scale for sub-resolution kinks, and the bound on the deviation it may add
SMOOTH_SIGMA_M = 0.03
SMOOTH_TOL_M = 0.01
#: along-path ramp peaks tried for a piece that bends, × max_acc_m_s2: along-path and
#: centripetal acceleration share max_acc_m_s2 (|a_tan + a_centripetal| ≤ max_acc_m_s2), so a
#: piece that bends during its ramps ramps more gently; the fastest pair (V, ramp) is flown
RAMP_ACC_SHARES = (1.0, 0.85, 0.7, 0.55, 0.4)
#: a piece slower than this share of its top speed is tried split at its sharpest bend
KINK_SPLIT_SPEED_SHARE = 0.7
KINK_SPLIT_DEPTH = 6


@dataclass(frozen=True)
class SetpointSchedule:
    """Setpoints at `t_s` (N,) seconds from the trajectory's first sample, ENU.

    pos_enu_m / vel_enu_m_s / acc_enu_m_s2: (N, 3). light_on: (N,) light state at each setpoint.
    """

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    vel_enu_m_s: np.ndarray
    acc_enu_m_s2: np.ndarray
    light_on: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.t_s))) if len(self) > 1 else 0.0


def _grid(t0: float, t1: float, rate_hz: float) -> np.ndarray:
    n = int(np.floor((t1 - t0) * rate_hz + 1e-9))
    t = t0 + np.arange(n + 1) / rate_hz
    return t if t[-1] >= t1 - 1e-9 else np.concatenate([t, [t1]])


def _path_derivatives(pos: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent and d(tangent)/ds at each vertex (central differences in arc length)."""
    if len(pos) < 3:
        d = (pos[-1] - pos[0]) / max(s[-1] - s[0], 1e-12)
        return np.tile(d, (len(pos), 1)), np.zeros_like(pos)
    tan = np.gradient(pos, s, axis=0)
    tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-12)
    return tan, np.gradient(tan, s, axis=0)


def _gauss_smooth(p: np.ndarray, sigma_n: float) -> np.ndarray:
    """Gaussian smoothing (σ in samples) of an equidistant polyline with its ends pinned.

    Padding by point reflection through each end (2·p₀ − p_k) keeps straight lines exactly
    straight and the end points where they are."""
    k = int(np.ceil(3 * sigma_n))
    if k < 1 or len(p) < 3:
        return p.copy()
    k = min(k, len(p) - 1)
    w = np.exp(-0.5 * (np.arange(-k, k + 1) / sigma_n) ** 2)
    w /= w.sum()
    padded = np.vstack([2 * p[0] - p[k:0:-1], p, 2 * p[-1] - p[-2:-k - 2:-1]])
    out = np.column_stack([np.convolve(padded[:, c], w, mode="valid") for c in range(3)])
    out[0], out[-1] = p[0], p[-1]
    return out


def _piece_path(sub: np.ndarray, spacing_m: float) -> np.ndarray:
    """The piece's path as flown: resampled every `spacing_m`, sub-resolution kinks smoothed.

    Hand-drawn paths carry kinks of a few cm (depth/tremor jitter) that no curvature bound sees
    at the vertex scale but that the streamed velocity direction would jump at. Gaussian
    smoothing (σ = SMOOTH_SIGMA_M, halved until it fits) removes them; every flown point stays
    within SMOOTH_TOL_M of the original polyline (checked, not assumed)."""
    dense, _ = resample_equidistant(sub, spacing_m)
    h = arc_length(dense)[-1] / max(len(dense) - 1, 1)
    sigma = SMOOTH_SIGMA_M
    while sigma >= 2 * h:
        sm = _gauss_smooth(dense, sigma / h)
        if distance_to_polyline(sm, sub).max() <= SMOOTH_TOL_M:
            return sm
        sigma /= 2
    return dense


def _ramp_kinematics(s: np.ndarray, L: float, V: float,
                     a_ramp: float) -> tuple[np.ndarray, np.ndarray]:
    """Speed and |along-path acceleration| (M,) at arc lengths s of a piece of length L flown
    rest to rest at cruise V (raised-cosine ramps peaking at a_ramp, see module doc)."""
    V = min(V, float(np.sqrt(2 * a_ramp * L / np.pi)))
    Tr = np.pi * V / (2 * a_ramp)
    tau = np.linspace(0.0, Tr, 257)
    s_r = V / 2 * (tau - Tr / np.pi * np.sin(np.pi * tau / Tr))
    v_r = V / 2 * (1 - np.cos(np.pi * tau / Tr))
    a_r = a_ramp * np.sin(np.pi * tau / Tr)
    d = np.minimum(s, L - s)
    return np.interp(d, s_r, v_r), np.interp(d, s_r, a_r, right=0.0)


def _cruise_speed(path: np.ndarray, v_top: float, a_max: float) -> tuple[float, float]:
    """(V, a_ramp): the fastest rest-to-rest flight of the piece with V ≤ v_top (in 2 % steps)
    and ramps peaking at a_ramp (one of RAMP_ACC_SHARES × a_max) such that along the piece
    |a_tan + a_centripetal| = hypot(a_tan(s), v(s)²·κ(s)) ≤ a_max.

    v(s) is the rest-to-rest profile's own speed, so a tight bend near a piece end (where the
    vehicle is slow anyway) does not slow the whole piece."""
    kappa = turn_curvature(path)
    if not kappa.max() > 0:
        return v_top, a_max
    s = arc_length(path)
    L = float(s[-1])
    best = (np.inf, v_top * 0.98**400, a_max)
    for share in RAMP_ACC_SHARES:
        a_ramp = share * a_max
        V = v_top
        for _ in range(400):
            duration = _piece_timing(L, V, a_ramp)[4]
            if duration >= best[0]:
                break
            v, at = _ramp_kinematics(s, L, V, a_ramp)
            if float(np.hypot(v * v * kappa, at).max()) <= a_max:
                best = (duration, V, a_ramp)
                break
            V *= 0.98
    return best[1], best[2]


def _flown_piece(sub: np.ndarray, v_top: float, a_max: float,
                 rate_hz: float) -> tuple[np.ndarray, float, float]:
    """(path (M, 3), cruise speed V, ramp peak acceleration) of one rest-to-rest piece.

    V ≤ v_top and the accelerations bounded as in `_cruise_speed`, κ the discrete curvature
    (turn angle / mean spacing, `timing.turn_curvature`) of the smoothed path at a spacing no
    coarser than one stream step V/rate_hz, so that the streamed positions turn no faster than
    the bound (a coarser spacing would let a whole vertex turn happen within one setpoint step)."""
    spacing = DENSE_SPACING_M
    for _ in range(4):
        path = _piece_path(sub, spacing)
        V, a_ramp = _cruise_speed(path, v_top, a_max)
        step = V / rate_hz
        if step >= spacing or spacing <= MIN_SPACING_M:
            return path, V, a_ramp
        spacing = max(step / 2, MIN_SPACING_M)
    return path, V, a_ramp


def _piece_timing(L: float, V: float, a_ramp: float) -> tuple[float, float, float, float, float]:
    """(L, V, ramp time Tr, cruise time Tc, duration) of a rest-to-rest piece whose ramps peak
    at a_ramp."""
    Tr = np.pi * V / (2 * a_ramp)
    if V * Tr > L:
        V = float(np.sqrt(2 * a_ramp * L / np.pi))
        Tr = np.pi * V / (2 * a_ramp)
    Tc = (L - V * Tr) / V
    return L, V, Tr, Tc, 2 * Tr + Tc


def _split_at_kinks(pos: np.ndarray, seg_len: np.ndarray, a: int, b: int, v_top: float,
                    a_max: float, rate_hz: float, depth: int) -> list[tuple]:
    """[(a, b, path, V, a_ramp)] for the piece pos[a..b]: split (stop) at its sharpest bend
    when that is faster than flying the whole piece at the speed the bend allows (a kink a
    corner detector missed costs one short stop instead of a slow piece)."""
    ids = a + np.flatnonzero(np.concatenate([[True], seg_len[a:b] > 0]))
    path, V, a_ramp = _flown_piece(pos[ids], v_top, a_max, rate_hz)
    whole = [(a, b, path, V, a_ramp)]
    if depth <= 0 or v_top * KINK_SPLIT_SPEED_SHARE <= V or len(ids) < 5:
        return whole
    k = int(turn_curvature(path).argmax())
    inner = ids[1:-1]
    c = int(inner[np.linalg.norm(pos[inner] - path[k], axis=1).argmin()])
    parts = (_split_at_kinks(pos, seg_len, a, c, v_top, a_max, rate_hz, depth - 1)
             + _split_at_kinks(pos, seg_len, c, b, v_top, a_max, rate_hz, depth - 1))

    def duration(ps: list[tuple]) -> float:
        return sum(_piece_timing(float(arc_length(p)[-1]), v, ar)[4] for _, _, p, v, ar in ps)

    return parts if duration(parts) < duration(whole) else whole


def _cut_indices(pos: np.ndarray, light: np.ndarray, seg_len: np.ndarray,
                 corner_angle_deg: float, corner_window_m: float) -> np.ndarray:
    """Sample indices where the drone stops: ends, light changes, holds and corners."""
    n = len(pos)
    still = np.flatnonzero(seg_len == 0)
    change = np.flatnonzero(light[1:-1] != light[2:]) + 1 if n > 2 else np.zeros(0, np.int64)
    cuts = [np.array([0, n - 1]), change, still, still + 1]
    moving = np.concatenate([[True], seg_len > 0])
    idx = np.flatnonzero(moving)
    if len(idx) >= 3:
        cuts.append(idx[corner_indices(pos[idx], corner_window_m, corner_angle_deg)])
    return np.unique(np.concatenate(cuts)).astype(np.int64)


def _timed_pieces(traj: Trajectory, seg_len: np.ndarray, cuts_i: np.ndarray, rate_hz: float,
                  a_max: float) -> tuple[list[tuple], list[np.ndarray]]:
    """([(a, b, L, V, Tr, Tc, duration)], flown path of each piece (a hold: its one point))."""
    pos = traj.pos_enu_m
    u, _ = discrete_kinematics(traj.t_s, pos)
    speed = np.linalg.norm(u, axis=1)
    pieces = []  # (a, b, L, V, Tr, Tc, duration)
    paths = []  # flown path of each piece (smoothed, dense), one point for a hold
    for a, b in itertools.pairwise(cuts_i.tolist()):
        L = float(seg_len[a:b].sum())
        if L == 0:
            pieces.append((a, b, 0.0, 0.0, 0.0, 0.0, float(traj.t_s[b] - traj.t_s[a])))
            paths.append(pos[a:a + 1])
            continue
        for aa, bb, path, V, a_ramp in _split_at_kinks(pos, seg_len, a, b, float(speed[a:b].max()),
                                                       a_max, rate_hz, KINK_SPLIT_DEPTH):
            paths.append(path)
            pieces.append((aa, bb, *_piece_timing(float(arc_length(path)[-1]), V, a_ramp)))
    return pieces, paths


def _along_track(pieces: list[tuple], rate_hz: float) -> tuple[np.ndarray, ...]:
    """(t, piece index j, distance along the piece, speed, tangential acceleration) on the grid."""
    starts = np.concatenate([[0.0], np.cumsum([p[6] for p in pieces])])
    t = _grid(0.0, float(starts[-1]), rate_hz)
    j = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
    P = np.array([p[:6] for p in pieces], dtype=float)
    _, _, L, V, Tr, Tc = (P[j, k] for k in range(6))
    tau = np.clip(t - starts[j], 0.0, np.array([p[6] for p in pieces])[j])
    Trs = np.where(Tr > 0, Tr, 1.0)

    def ramp(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = np.pi * x / Trs
        return (V / 2 * (x - Trs / np.pi * np.sin(w)), V / 2 * (1 - np.cos(w)),
                V * np.pi / (2 * Trs) * np.sin(w))

    s1, v1, a1 = ramp(np.minimum(tau, Tr))
    s_loc, v, at = s1.copy(), v1.copy(), a1.copy()
    cru = (tau > Tr) & (tau <= Tr + Tc)
    s_loc[cru] = (V * Tr / 2 + V * (tau - Tr))[cru]
    v[cru], at[cru] = V[cru], 0.0
    dec = tau > Tr + Tc
    s3, v3, a3 = ramp(np.clip(2 * Tr + Tc - tau, 0.0, None))
    s_loc[dec], v[dec], at[dec] = (L - s3)[dec], v3[dec], -a3[dec]
    return t, j, np.clip(s_loc, 0.0, L), v, at


def _on_paths(pieces: list[tuple], paths: list[np.ndarray], j: np.ndarray, s_loc: np.ndarray,
              v: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, acceleration) at distance s_loc along piece j's flown path."""
    # path geometry per piece, so that tangents and curvature never smear across a corner
    out_p, out_t, out_k = (np.zeros((len(j), 3)) for _ in range(3))
    for jj, ((_a, _b, Lj, *_rest), sub) in enumerate(zip(pieces, paths, strict=True)):
        sel = j == jj
        if not sel.any():
            continue
        if Lj == 0:
            out_p[sel] = sub[0]
            continue
        s_sub = arc_length(sub)
        tan, dtan = _path_derivatives(sub, s_sub)
        q = s_loc[sel]
        out_p[sel] = np.column_stack([np.interp(q, s_sub, sub[:, k]) for k in range(3)])
        out_t[sel] = np.column_stack([np.interp(q, s_sub, tan[:, k]) for k in range(3)])
        out_k[sel] = np.column_stack([np.interp(q, s_sub, dtan[:, k]) for k in range(3)])
    out_t /= np.maximum(np.linalg.norm(out_t, axis=1, keepdims=True), 1e-12)
    vel = out_t * v[:, None]
    acc = out_t * at[:, None] + out_k * (v * v)[:, None]
    return out_p, vel, acc


def _rest_to_rest(traj: Trajectory, rate_hz: float, a_max: float, corner_angle_deg: float,
                  corner_window_m: float) -> tuple[np.ndarray, ...]:
    """(t, pos, vel, acc, light) of the rest-to-rest schedule (see module doc)."""
    pos, light = traj.pos_enu_m, traj.light_on
    seg_len = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    cuts_i = _cut_indices(pos, light, seg_len, corner_angle_deg, corner_window_m)
    pieces, paths = _timed_pieces(traj, seg_len, cuts_i, rate_hz, a_max)
    t, j, s_loc, v, at = _along_track(pieces, rate_hz)
    out_p, vel, acc = _on_paths(pieces, paths, j, s_loc, v, at)
    b_idx = np.array([p[1] for p in pieces])[j]
    return t, out_p, vel, acc, light[b_idx]


def _curvature(traj: Trajectory, rate_hz: float) -> tuple[np.ndarray, ...]:
    t0, t1 = float(traj.t_s[0]), float(traj.t_s[-1])
    t = _grid(t0, t1, rate_hz)
    pos = np.column_stack([np.interp(t, traj.t_s, traj.pos_enu_m[:, k]) for k in range(3)])
    vel = np.gradient(pos, t, axis=0) if len(t) > 2 else np.zeros_like(pos)
    acc = np.gradient(vel, t, axis=0) if len(t) > 2 else np.zeros_like(pos)
    vel[0] = vel[-1] = 0.0
    idx = np.clip(np.searchsorted(traj.t_s, t, side="left"), 0, len(traj) - 1)
    return t - t0, pos, vel, acc, traj.light_on[idx]


def offboard_setpoints(traj: Trajectory, rate_hz: float = 20.0, profile: str = "rest_to_rest",
                       max_acc_m_s2: float = 2.0, drag_coeff: float = 0.0,
                       corner_angle_deg: float = 30.0, corner_window_m: float = 0.3,
                       drag_lead_s: float = 0.5) -> SetpointSchedule:
    """A setpoint schedule for streaming `traj` at `rate_hz` (see module doc)."""
    if not 1.0 <= rate_hz <= 200.0:
        raise PlanError(f"rate_hz must be within 1..200 Hz (PX4 needs > 2 Hz), got {rate_hz!r}")
    if profile not in PROFILES:
        raise PlanError(f"profile must be one of {PROFILES}, got {profile!r}")
    if not 0.0 <= drag_lead_s <= 1.0:
        raise PlanError(f"drag_lead_s must be within 0..1 s, got {drag_lead_s!r}")
    if not max_acc_m_s2 > 0 or not drag_coeff >= 0:
        raise PlanError(f"max_acc_m_s2 must be > 0 and drag_coeff ≥ 0, got {max_acc_m_s2!r}, "
                        f"{drag_coeff!r}")
    if len(traj) < 2:
        raise PlanError(f"a schedule needs a trajectory of at least 2 samples, got {len(traj)}")
    if profile == "rest_to_rest":
        t, p, v, a, lo = _rest_to_rest(traj, rate_hz, max_acc_m_s2, corner_angle_deg,
                                       corner_window_m)
    else:
        t, p, v, a, lo = _curvature(traj, rate_hz)
    if drag_coeff > 0:
        v_ahead = (np.column_stack([np.interp(t + drag_lead_s, t, v[:, k]) for k in range(3)])
                   if drag_lead_s > 0 and len(t) > 1 else v)
        a = a + drag_coeff * v_ahead
    return SetpointSchedule(t_s=t, pos_enu_m=p, vel_enu_m_s=v, acc_enu_m_s2=a,
                            light_on=np.asarray(lo, dtype=bool))
