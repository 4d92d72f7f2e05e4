"""Time parametrization of a path: cruise speed, acceleration limit, curvature slow-down.

Each piece of path (a stroke or a pen-up transition) starts and ends at rest. The speed at each
sample is the largest that satisfies, in order:

1. the cruise speed, and the curvature limit v ≤ sqrt(0.8·a_max / κ) (κ: turn angle over the
   mean neighbouring spacing);
2. the along-path acceleration limit v_{j}² ≤ v_i² + 2·∫a_tan ds forward and backward, with
   a_tan what the friction circle leaves beside the centripetal part (computed in closed form
   with cumulative minima, no Python loop);
3. the acceleration of the discrete trajectory itself (`discrete_kinematics`, the same definition
   the safety checks use) ≤ a_max (within ACC_TOL = 0.1 %): where discretization exceeds it the
   local speed limit is lowered and the profile recomputed; as a last resort the whole piece is
   slowed uniformly.

Between samples the speed varies linearly in distance-squared terms (constant acceleration), so
dt = 2·ds / (v_i + v_{i+1}) — the paper's "time follows from distance and speed".
"""

from __future__ import annotations

import numpy as np

from mission.errors import PlanError

_MAX_PASSES = 12
#: relative excess of the discrete acceleration over a_max that is accepted (0.1 %)
ACC_TOL = 1e-3
#: share of a_max that the centripetal acceleration may use (the rest is left along the path)
LATERAL_SHARE = 0.8


def discrete_kinematics(t_s: np.ndarray, pos_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment velocities (N−1, D) and sample accelerations (N, D) of a timed polyline.

    Segment velocity u_i = Δp_i / Δt_i. Acceleration at an interior sample is
    (u_i − u_{i−1}) / ((Δt_{i−1} + Δt_i) / 2); the first and last samples are treated as
    reached from / left to rest. A trajectory that starts and ends at rest has accelerations of
    the size a constant-acceleration profile would give.
    """
    t = np.asarray(t_s, dtype=float)
    p = np.asarray(pos_m, dtype=float)
    dt = np.diff(t)
    u = np.diff(p, axis=0) / dt[:, None]
    acc = np.zeros_like(p)
    if len(t) < 2:
        return u, acc
    acc[1:-1] = (u[1:] - u[:-1]) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    acc[0] = u[0] / (0.5 * dt[0])
    acc[-1] = -u[-1] / (0.5 * dt[-1])
    return u, acc


def turn_curvature(pos_m: np.ndarray) -> np.ndarray:
    """(N,) discrete curvature 1/m: turn angle at each interior sample / mean adjacent spacing."""
    p = np.asarray(pos_m, dtype=float)
    k = np.zeros(len(p))
    if len(p) < 3:
        return k
    d = np.diff(p, axis=0)
    ds = np.linalg.norm(d, axis=1)
    a, b = d[:-1], d[1:]
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(ds[:-1] * ds[1:], 1e-300)
    ang = np.arccos(np.clip(cos, -1.0, 1.0))
    k[1:-1] = ang / np.maximum(0.5 * (ds[:-1] + ds[1:]), 1e-12)
    return k


def _profile(work: np.ndarray, vlim: np.ndarray) -> np.ndarray:
    """Fastest speeds under vlim with v_j² ≤ v_i² + 2·|work_j − work_i| (work = ∫ a_tan ds)."""
    w = vlim**2
    fwd = 2 * work + np.minimum.accumulate(w - 2 * work)
    bwd = -2 * work + np.minimum.accumulate((w + 2 * work)[::-1])[::-1]
    return np.sqrt(np.maximum(np.minimum(fwd, bwd), 0.0))


def _times(ds: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(2 * ds / (v[:-1] + v[1:]))])


def time_path(pos_m: np.ndarray, speed_m_s: float, max_acc_m_s2: float) -> np.ndarray:
    """Times (N,) seconds from 0 for a polyline (N, D) flown rest-to-rest (see module doc).

    Friction circle: curvature may use at most LATERAL_SHARE (80 %) of a_max, v ≤
    sqrt(0.8·a_max/κ); a first profile at full a_max bounds every speed from above, so its
    centripetal accelerations bound the final ones, and the along-path acceleration at each
    sample is limited to sqrt(a_max² − (v²κ)²) ≥ 0.6·a_max from them (conservative, no
    iteration needed). Discretization residues above a_max (beyond ACC_TOL) are removed by
    lowering the local speed limit; a last uniform slow-down guarantees the limit.
    """
    p = np.asarray(pos_m, dtype=float)
    if len(p) < 2:
        raise PlanError(f"timing needs at least 2 points, got {len(p)}")
    if not (speed_m_s > 0 and max_acc_m_s2 > 0):
        raise PlanError(f"speed and acceleration must be > 0, got {speed_m_s}, {max_acc_m_s2}")
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    if not (ds > 0).all():
        raise PlanError("timing needs distinct consecutive points")
    a = max_acc_m_s2
    kappa = turn_curvature(p)
    vlim = np.minimum(speed_m_s, np.sqrt(LATERAL_SHARE * a / np.maximum(kappa, 1e-12)))
    vlim[0] = vlim[-1] = 0.0
    s_arc = np.concatenate([[0.0], np.cumsum(ds)])
    v0 = _profile(a * s_arc, vlim)
    lat = np.minimum(v0**2 * kappa, LATERAL_SHARE * a)
    a_node = np.sqrt(a * a - lat * lat)
    a_seg = np.minimum(a_node[:-1], a_node[1:])
    t = None
    for _ in range(_MAX_PASSES):
        v = _profile(np.concatenate([[0.0], np.cumsum(a_seg * ds)]), vlim)
        t = _times(ds, v)
        _, acc = discrete_kinematics(t, p)
        mag = np.linalg.norm(acc, axis=1)
        over = mag > a * (1 + ACC_TOL)
        if not over.any():
            return t
        factor = np.ones_like(v)
        factor[over] = np.sqrt(a / mag[over]) * 0.995
        # the discrete acceleration at a sample depends on its neighbours' speeds too
        factor[1:] = np.minimum(factor[1:], factor[:-1])
        factor[:-1] = np.minimum(factor[:-1], factor[1:].copy())
        vlim = np.minimum(vlim, np.maximum(v * factor, 1e-6))
        vlim[0] = vlim[-1] = 0.0
    _, acc = discrete_kinematics(t, p)
    worst = float(np.linalg.norm(acc, axis=1).max())
    if worst > a * (1 + ACC_TOL):
        t = t * np.sqrt(worst / a) * (1 + 1e-9)
    return t
