"""Judging a flown stroke from the vehicle's side: PX4's true path against the plan's stroke.

Independent of the ground station's own code (numpy, pymap3d and the tests' geometry oracle): the
stroke is the lit part of `vehicle_<id>.trajectory.csv` that `dronepaint plan` wrote (the
trajectory the plan's checks were verified on, ENU metres from the plan's origin); the flown path
is SIH's ground truth or PX4's own estimate (GLOBAL_POSITION_INT), both (t, lat, lon, alt AMSL)
samples.

Checked against the recorded PX4 flights: on `rtk_O_smooth_posvelacc_drag1_v1` (EKF estimate)
this scoring gives 4.88 / 18.4 cm and 26.3 s where the data README states 4.9 / 18 and 26 s (the
true path of the same flight: 6.7 / 24.8 cm).

The stroke window is found geometrically, the way the recorded PX4 flights in
`../shared/data/px4_sitl` were scored ("between leaving the first corner and reaching the last"):
each true sample is projected onto the stroke polyline, searching only near the previous
projection (so a closed square's end is not mistaken for its start); the window runs from the
last sample still at the start (smallest arc position before the vehicle gets a third of the way
round, within DEPART_M of it: a vehicle resting there jitters) to the first sample where the arc
position reaches its maximum.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from tests.geometry_oracle import distance_to_polyline

START_RADIUS_M = 0.5   # progress is tracked once the vehicle is this close to the stroke start
SEARCH_M = 1.0         # a projection moves at most this far along the stroke per sample
DEPART_M = 0.10        # the stroke starts when the vehicle leaves its resting place for good


@dataclass(frozen=True)
class Stroke:
    """The plan's lit stroke: vertices in ENU metres from the plan origin, its planned time."""

    pos_enu_m: np.ndarray
    duration_s: float

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.pos_enu_m, axis=0), axis=1).sum())


@dataclass(frozen=True)
class StrokeScore:
    """How the vehicle flew the stroke (truth samples inside the stroke window)."""

    mean_error_m: float
    max_error_m: float
    stroke_time_s: float
    planned_time_s: float
    samples: int
    t_start_wall_s: float
    t_end_wall_s: float
    reached_end: bool

    @property
    def time_ratio(self) -> float:
        return self.stroke_time_s / self.planned_time_s

    def as_dict(self) -> dict:
        return {"mean_error_cm": round(self.mean_error_m * 100, 2),
                "max_error_cm": round(self.max_error_m * 100, 2),
                "stroke_time_s": round(self.stroke_time_s, 2),
                "planned_time_s": round(self.planned_time_s, 2),
                "time_ratio": round(self.time_ratio, 3), "samples": self.samples,
                "reached_end": self.reached_end}


def read_stroke(trajectory_csv: Path) -> Stroke:
    """The first lit run of a plan's trajectory file."""
    rows = list(csv.DictReader(trajectory_csv.open()))
    lit = [r for r in rows if r["light_on"] == "1"]
    if not lit:
        raise ValueError(f"{trajectory_csv}: no lit sample")
    pos = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in lit])
    keep = np.r_[True, np.linalg.norm(np.diff(pos, axis=0), axis=1) > 1e-6]
    return Stroke(pos[keep], float(lit[-1]["t_s"]) - float(lit[0]["t_s"]))


def truth_enu(samples, origin_lat_lon_alt: tuple[float, float, float]) -> tuple:
    """(t_wall_s array, ENU positions) of ground-truth samples (t, lat, lon, alt_amsl)."""
    arr = np.asarray(samples, dtype=float).reshape(-1, 4)
    e, n, u = pymap3d.geodetic2enu(arr[:, 1], arr[:, 2], arr[:, 3], *origin_lat_lon_alt)
    return arr[:, 0], np.column_stack([e, n, u])


def _segments(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Segment starts, directions, squared lengths and the arc position of each start."""
    a, ab = verts[:-1], np.diff(verts, axis=0)
    len2 = np.einsum("ij,ij->i", ab, ab)
    cum = np.r_[0.0, np.cumsum(np.sqrt(len2))]
    return a, ab, len2, cum


def _nearest(pts: np.ndarray, a: np.ndarray, ab: np.ndarray, len2: np.ndarray,
             mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """For each point: (index of its nearest segment, fraction along it, distance), vectorized
    over points x segments; `mask` (points x segments) excludes segments."""
    rel = pts[:, None, :] - a[None, :, :]
    f = np.clip(np.einsum("psk,sk->ps", rel, ab) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    d = np.linalg.norm(rel - f[..., None] * ab[None], axis=2)
    if mask is not None:
        d = np.where(mask, d, np.inf)
    k = np.argmin(d, axis=1)
    rows = np.arange(len(pts))
    return k, f[rows, k], d[rows, k]


def _progress(pts: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Arc position of each sample, each searched only within SEARCH_M of the previous one."""
    a, ab, len2, cum = _segments(verts)
    arc = np.empty(len(pts))
    s_prev = 0.0
    for i, p in enumerate(pts):
        near = (cum[1:] >= s_prev - SEARCH_M) & (cum[:-1] <= s_prev + SEARCH_M)
        k, f, _ = _nearest(p[None], a, ab, len2, near[None])
        s_prev = float(cum[k[0]] + f[0] * (cum[k[0] + 1] - cum[k[0]]))
        arc[i] = s_prev
    return arc


def score_stroke(t_s: np.ndarray, pos_enu_m: np.ndarray, stroke: Stroke) -> StrokeScore:
    """Error and time of the flown stroke; a vehicle that never came near the start scores inf."""
    verts = stroke.pos_enu_m
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(verts, axis=0), axis=1))]
    near = np.linalg.norm(pos_enu_m - verts[0], axis=1) < START_RADIUS_M
    if not near.any():
        return StrokeScore(np.inf, np.inf, np.inf, stroke.duration_s, 0, np.nan, np.nan, False)
    first = int(np.argmax(near))
    arc = np.full(len(t_s), np.nan)
    arc[first:] = _progress(pos_enu_m[first:], verts)
    a = arc[first:]
    third = np.nonzero(a > cum[-1] / 3)[0]
    head = a[: third[0]] if len(third) else a
    # the last sample within DEPART_M of the smallest arc position: a vehicle resting at the
    # start jitters by its estimate's noise, and after its transit PX4 overshoots the start
    # and rests a few cm into the stroke (seen: 7 cm for 2 s); the single smallest sample can
    # lie seconds before it moves off
    k0 = first + int(np.flatnonzero(head <= head.min() + DEPART_M)[-1])
    k1 = k0 + int(np.argmax(arc[k0:] >= np.nanmax(arc[k0:]) - 0.01))
    d = distance_to_polyline(pos_enu_m[k0:k1 + 1], verts)
    return StrokeScore(float(d.mean()), float(d.max()), float(t_s[k1] - t_s[k0]),
                       stroke.duration_s, len(d), float(t_s[k0]), float(t_s[k1]),
                       bool(arc[k1] >= cum[-1] - 0.3))
