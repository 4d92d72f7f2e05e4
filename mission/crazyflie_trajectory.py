"""Timed ENU trajectories → Crazyflie high-level-commander trajectories (poly4d, 7th order).

The Crazyflie firmware flies piecewise polynomials: each piece has a duration and, for x, y, z and
yaw, 8 coefficients of a 7th-order polynomial in the piece's local time (seconds from the piece's
start, ascending powers). A piece takes 132 bytes (33 float32) in the 4 KB trajectory memory, so
the memory holds 31 pieces.

Fitting: a least-squares B-spline of degree 7 (continuous up to the 6th derivative at every knot, so
position, velocity and acceleration setpoints are smooth) through the processed trajectory sampled
densely (its piecewise-linear interpolation is the reference), with a knot of multiplicity 5
(C2: continuous acceleration) at every corner (turn > `corner_deg` or speed jump), starting from
pieces of `initial_piece_s` and halving every piece whose error exceeds the tolerance until all
pieces are within it (target < 1 cm) or `min_piece_s` is reached. Each spline span is converted to
the firmware's local power basis exactly (Taylor coefficients at the span's start).

Chunking: a plan longer than the memory is split into consecutive chunks of at most
`max_pieces_per_chunk` pieces (default 15: two chunks fit the memory at once, so the link can fly
one half while uploading the next). Yaw is held at `yaw_rad` (coefficients 0 except c0).

Light: `light_schedule` turns the per-sample pen state into on/off events with their colour, in the
same time base as the trajectory (seconds from the plan start).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_lsq_spline

from mission.errors import InfeasibleError, PlanError
from mission.model import Trajectory

POLY_ORDER = 7
POLY4D_BYTES = 132  # 4 axes × 8 float32 coefficients + float32 duration
TRAJECTORY_MEMORY_BYTES = 4096
MAX_POLY4D_PIECES = TRAJECTORY_MEMORY_BYTES // POLY4D_BYTES  # 31
DEFAULT_PIECES_PER_CHUNK = MAX_POLY4D_PIECES // 2  # 15: double-buffered memory halves


@dataclass(frozen=True)
class Poly4dPiece:
    """One trajectory piece.

    duration_s: length of the piece in seconds (> 0).
    coeffs: (4, 8) rows x, y, z (metres) and yaw (radians); column j multiplies tau**j, tau the time
        in seconds since the start of the piece.
    """

    duration_s: float
    coeffs: np.ndarray

    def __post_init__(self) -> None:
        c = np.array(self.coeffs, dtype=float, copy=True)
        if c.shape != (4, POLY_ORDER + 1):
            raise PlanError(f"poly4d piece coefficients must be (4, 8), got {c.shape}")
        if not (self.duration_s > 0.0 and math.isfinite(self.duration_s)):
            raise PlanError(f"poly4d piece duration must be > 0 s, got {self.duration_s}")
        c.setflags(write=False)
        object.__setattr__(self, "coeffs", c)

    def position_m(self, tau_s: np.ndarray) -> np.ndarray:
        """(N, 3) x, y, z at local times `tau_s` (clipped to the piece)."""
        tau = np.clip(np.asarray(tau_s, dtype=float), 0.0, self.duration_s)
        powers = tau[:, None] ** np.arange(POLY_ORDER + 1)[None, :]
        return powers @ self.coeffs[:3].T


@dataclass(frozen=True)
class PolyTrajectory:
    """Consecutive pieces starting at `t0_s` (seconds from the plan start)."""

    t0_s: float
    pieces: tuple[Poly4dPiece, ...]

    @property
    def duration_s(self) -> float:
        return float(sum(p.duration_s for p in self.pieces))

    @property
    def memory_bytes(self) -> int:
        return POLY4D_BYTES * len(self.pieces)

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) position at plan times `t_s` (held at the ends outside the trajectory)."""
        t = np.asarray(t_s, dtype=float) - self.t0_s
        starts = np.concatenate([[0.0], np.cumsum([p.duration_s for p in self.pieces])])
        idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        out = np.empty((t.shape[0], 3))
        for i in np.unique(idx):
            sel = idx == i
            out[sel] = self.pieces[i].position_m(t[sel] - starts[i])
        return out


@dataclass(frozen=True)
class LightEvent:
    """At `t_s` (seconds from the plan start) the LED turns to `color_rgb`, or off when None."""

    t_s: float
    color_rgb: tuple[int, int, int] | None


@dataclass(frozen=True)
class CrazyflieTrajectoryPlan:
    """What one Crazyflie flies: chunks played back to back, the light events, the fit quality."""

    chunks: tuple[PolyTrajectory, ...]
    light_events: tuple[LightEvent, ...]
    fit_error_max_m: float
    fit_error_rms_m: float

    @property
    def t0_s(self) -> float:
        return self.chunks[0].t0_s

    @property
    def duration_s(self) -> float:
        return float(sum(c.duration_s for c in self.chunks))

    @property
    def n_pieces(self) -> int:
        return sum(len(c.pieces) for c in self.chunks)

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        out = self.chunks[0].position_m(t)
        for c in self.chunks[1:]:
            sel = t >= c.t0_s
            if sel.any():
                out[sel] = c.position_m(t[sel])
        return out


def _check_trajectory(traj: Trajectory) -> None:
    if len(traj) < 2:
        raise PlanError(f"trajectory needs at least 2 samples, got {len(traj)}")
    dt = np.diff(traj.t_s)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0))
        raise PlanError(
            f"trajectory times must increase strictly: sample {i + 1} at {traj.t_s[i + 1]} s"
        )
    if not np.all(np.isfinite(traj.pos_enu_m)):
        i = int(np.argmax(~np.all(np.isfinite(traj.pos_enu_m), axis=1)))
        raise PlanError(f"trajectory position {i} is not finite")


def _dense_reference(traj: Trajectory, sample_dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    t0, t1 = float(traj.t_s[0]), float(traj.t_s[-1])
    n = max(math.ceil((t1 - t0) / sample_dt_s) + 1, 2)
    t = np.union1d(np.linspace(t0, t1, n), traj.t_s)
    ref = np.column_stack([np.interp(t, traj.t_s, traj.pos_enu_m[:, k]) for k in range(3)])
    return t, ref


# Knot multiplicity at a corner: degree 7 - multiplicity 5 = C2 there (smooth acceleration).
_CORNER_MULTIPLICITY = 5


def _corner_times(traj: Trajectory, angle_deg: float) -> np.ndarray:
    """Sample times where the path turns by more than `angle_deg` or the speed jumps."""
    v = np.diff(traj.pos_enu_m, axis=0) / np.diff(traj.t_s)[:, None]
    a, b = v[:-1], v[1:]
    na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
    cos = np.einsum("ij,ij->i", a, b) / np.maximum(na * nb, 1e-12)
    turn = cos < math.cos(math.radians(angle_deg))
    jump = np.abs(na - nb) > 0.25 * np.maximum(np.maximum(na, nb), 1e-3)
    moving = np.maximum(na, nb) > 1e-6
    return traj.t_s[1:-1][(turn | jump) & moving]


def _fit_spline(t: np.ndarray, ref: np.ndarray, breaks: np.ndarray, corners: np.ndarray):
    k = POLY_ORDER
    inner = np.sort(np.concatenate([breaks[1:-1], np.repeat(corners, _CORNER_MULTIPLICITY - 1)]))
    knots = np.concatenate([[breaks[0]] * (k + 1), inner, [breaks[-1]] * (k + 1)])
    return make_lsq_spline(t, ref, knots, k=k)


def fit_poly7(
    traj: Trajectory,
    *,
    tol_m: float = 0.01,
    initial_piece_s: float = 1.0,
    min_piece_s: float = 0.04,
    sample_dt_s: float = 0.005,
    yaw_rad: float = 0.0,
    corner_deg: float = 20.0,
    max_rounds: int = 12,
) -> tuple[PolyTrajectory, float, float]:
    """Fit `traj` with 7th-order pieces; returns (trajectory, max error m, rms error m).

    The error is the distance, at equal times, between the polynomial and the processed
    trajectory's piecewise-linear interpolation sampled every `sample_dt_s`.
    """
    _check_trajectory(traj)
    if tol_m <= 0 or initial_piece_s <= 0 or min_piece_s <= 0 or sample_dt_s <= 0:
        raise PlanError(
            "fit_poly7: tol_m, initial_piece_s, min_piece_s and sample_dt_s must be > 0"
        )
    t, ref = _dense_reference(traj, sample_dt_s)
    t0, t1 = float(t[0]), float(t[-1])
    n0 = max(math.ceil((t1 - t0) / initial_piece_s), 1)
    min_piece_s = max(min_piece_s, (POLY_ORDER + 1) * sample_dt_s)
    corners = _corner_times(traj, corner_deg)
    uniform = np.linspace(t0, t1, n0 + 1)
    # drop uniform breaks too close to a corner, then add the corners
    if corners.size:
        near = np.min(np.abs(uniform[:, None] - corners[None, :]), axis=1) < min_piece_s
        near[[0, -1]] = False
        uniform = uniform[~near]
    corners = corners[(corners - t0 >= min_piece_s) & (t1 - corners >= min_piece_s)]
    breaks = np.union1d(uniform, corners)
    for _ in range(max_rounds):
        spl = _fit_spline(t, ref, breaks, corners)
        err = np.linalg.norm(spl(t) - ref, axis=1)
        seg = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(breaks) - 2)
        seg_err = np.zeros(len(breaks) - 1)
        np.maximum.at(seg_err, seg, err)
        widths = np.diff(breaks)
        split = (seg_err > tol_m) & (widths >= 2 * min_piece_s)
        if not split.any():
            break
        mids = 0.5 * (breaks[:-1] + breaks[1:])[split]
        breaks = np.union1d(breaks, mids)
    pieces = []
    for a, b in itertools.pairwise(breaks):
        c = np.zeros((4, POLY_ORDER + 1))
        for j in range(POLY_ORDER + 1):
            c[:3, j] = spl(a, nu=j) / math.factorial(j)
        c[3, 0] = yaw_rad
        pieces.append(Poly4dPiece(duration_s=float(b - a), coeffs=c))
    poly = PolyTrajectory(t0_s=t0, pieces=tuple(pieces))
    err = np.linalg.norm(poly.position_m(t) - ref, axis=1)
    return poly, float(err.max()), float(np.sqrt(np.mean(err**2)))


def chunk_pieces(
    poly: PolyTrajectory, max_pieces: int = DEFAULT_PIECES_PER_CHUNK
) -> tuple[PolyTrajectory, ...]:
    """Split into consecutive trajectories of at most `max_pieces` pieces (≤ 31 fit the memory)."""
    if not 1 <= max_pieces <= MAX_POLY4D_PIECES:
        raise PlanError(f"max_pieces must be in 1..{MAX_POLY4D_PIECES}, got {max_pieces}")
    chunks = []
    t = poly.t0_s
    for i in range(0, len(poly.pieces), max_pieces):
        part = poly.pieces[i : i + max_pieces]
        chunks.append(PolyTrajectory(t0_s=t, pieces=part))
        t += sum(p.duration_s for p in part)
    return tuple(chunks)


def light_schedule(traj: Trajectory) -> tuple[LightEvent, ...]:
    """On/off events of the pen light. `light_on[i]` is the state on arriving at sample i, so a
    change at sample i takes effect from the previous sample's time (the segment into i is lit)."""
    events: list[LightEvent] = []
    state: tuple[int, int, int] | None = None
    n = len(traj)
    for i in range(n):
        if i + 1 < n:
            on, j = bool(traj.light_on[i + 1]), i + 1
        else:
            on, j = False, i
        color = tuple(round(v) for v in traj.color_rgb[j]) if on else None
        if i == 0 or color != state:
            events.append(LightEvent(t_s=float(traj.t_s[i]), color_rgb=color))  # type: ignore[arg-type]
            state = color
    return tuple(events)


def plan_crazyflie_trajectory(
    traj: Trajectory,
    *,
    tol_m: float = 0.01,
    max_pieces_per_chunk: int = DEFAULT_PIECES_PER_CHUNK,
    vehicle: str = "",
    **fit_kwargs: float,
) -> CrazyflieTrajectoryPlan:
    """Fit, check the error (InfeasibleError naming the vehicle above `tol_m`), chunk, add light."""
    poly, err_max, err_rms = fit_poly7(traj, tol_m=tol_m, **fit_kwargs)
    if err_max > tol_m:
        raise InfeasibleError(
            f"crazyflie trajectory {vehicle or '?'}: poly7 fit error {err_max * 100:.2f} cm "
            "exceeds "
            f"{tol_m * 100:.2f} cm (pieces down to the minimum duration)"
        )
    return CrazyflieTrajectoryPlan(
        chunks=chunk_pieces(poly, max_pieces_per_chunk),
        light_events=light_schedule(traj),
        fit_error_max_m=err_max,
        fit_error_rms_m=err_rms,
    )
