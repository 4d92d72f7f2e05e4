"""The paper's evaluation (DronePaint, Table 1): how far a path lies from the path it should follow.

Pure functions over numpy arrays. A path's error at each of its samples is its distance to the
reference curve (the closest point of the reference polyline, in 2-D or 3-D); a trial's figures are
the maximum, the mean and the root mean square of those distances, and the time the trial took.
Two comparisons are made:

- drawn vs target: the operator's stroke (pixels, converted to canvas metres by
  `mission.canvas.pixels_to_canvas`) against the target shape the operator traced (square,
  circle, triangle, or any polyline);
- flown vs processed: a drone's flown positions (ENU metres) against the processed trajectory it
  was sent (only the samples with the light on, i.e. the painted part).

Across trials, the 95 % confidence interval of the mean error uses Student's t over the trials'
mean errors (the points within one trial are strongly correlated, so they are not independent
samples). With a single trial there is no interval (None).

Target shapes (`target_polyline`) are closed polylines inscribed in a square box of side `size`
around `center`: the square is the box; the circle has diameter `size`; the triangle is
equilateral with side `size`, apex up (y up), centred on its bounding box.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from mission.errors import PlanError
from mission.polyline import distance_to_polyline

SHAPES = ("square", "circle", "triangle")


class EvaluationError(PlanError):
    """Evaluation input is malformed (empty path, NaN, unknown shape); says what and where."""


@dataclass(frozen=True)
class ErrorStats:
    """Errors of one path against its reference, metres; time in seconds (None if untimed)."""

    max_m: float
    mean_m: float
    rmse_m: float
    n: int
    time_s: float | None = None

    def as_cm(self) -> dict:
        return {"max_cm": 100 * self.max_m, "mean_cm": 100 * self.mean_m,
                "rmse_cm": 100 * self.rmse_m, "n": self.n, "time_s": self.time_s}


@dataclass(frozen=True)
class TrialSummary:
    """Several trials of one shape: their mean figures and the 95 % CI of the mean error (m)."""

    shape: str
    trials: int
    max_m: float
    mean_m: float
    rmse_m: float
    time_s: float | None
    mean_ci95_m: tuple[float, float] | None

    def as_cm(self) -> dict:
        ci = None if self.mean_ci95_m is None else [100 * self.mean_ci95_m[0],
                                                    100 * self.mean_ci95_m[1]]
        return {"shape": self.shape, "trials": self.trials, "max_cm": 100 * self.max_m,
                "mean_cm": 100 * self.mean_m, "rmse_cm": 100 * self.rmse_m,
                "time_s": self.time_s, "mean_ci95_cm": ci}


def _as_points(a: np.ndarray, what: str, min_len: int = 1) -> np.ndarray:
    p = np.asarray(a, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise EvaluationError(f"{what}: expected an (N, 2) or (N, 3) array, got {p.shape}")
    if len(p) < min_len:
        raise EvaluationError(f"{what}: needs at least {min_len} point(s), got {len(p)}")
    bad = ~np.all(np.isfinite(p), axis=1)
    if bad.any():
        raise EvaluationError(f"{what}: NaN/inf at point {int(np.flatnonzero(bad)[0])}")
    return p


def target_polyline(shape: str, center: Sequence[float] = (0.0, 0.0), size: float = 1.0,
                    points_per_side: int = 100) -> np.ndarray:
    """A closed (first point repeated at the end) 2-D polyline of the named target shape."""
    if shape not in SHAPES:
        raise EvaluationError(f"unknown target shape {shape!r}; known: {', '.join(SHAPES)}")
    if not np.isfinite(size) or size <= 0:
        raise EvaluationError(f"target size must be > 0, got {size}")
    c = np.asarray(center, dtype=float)
    h = size / 2
    if shape == "circle":
        a = np.linspace(0, 2 * np.pi, 4 * points_per_side + 1)
        return c + h * np.stack([np.cos(a), np.sin(a)], axis=1)
    if shape == "square":
        corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    else:
        height = size * np.sqrt(3) / 2
        corners = np.array([[-h, -height / 2], [h, -height / 2], [0.0, height / 2]])
    corners = corners + c
    closed = np.vstack([corners, corners[:1]])
    f = np.linspace(0, 1, points_per_side, endpoint=False)
    pts = [a + f[:, None] * (b - a) for a, b in itertools.pairwise(closed)]
    return np.vstack([*pts, closed[:1]])


def path_errors(points: np.ndarray, reference: np.ndarray,
                t_s: np.ndarray | None = None) -> ErrorStats:
    """Max/mean/RMS distance of `points` from the `reference` polyline; time from `t_s`."""
    p = _as_points(points, "points")
    q = _as_points(reference, "reference polyline")
    if p.shape[1] != q.shape[1]:
        raise EvaluationError(f"points are {p.shape[1]}-D but the reference is {q.shape[1]}-D")
    d = distance_to_polyline(p, q)
    time_s = None
    if t_s is not None:
        t = np.asarray(t_s, dtype=float)
        if t.shape != (len(d),) or not np.all(np.isfinite(t)):
            raise EvaluationError(f"t_s must be {len(d)} finite times, got shape {t.shape}")
        time_s = float(t.max() - t.min())
    return ErrorStats(max_m=float(d.max()), mean_m=float(d.mean()),
                      rmse_m=float(np.sqrt(np.mean(d * d))), n=len(d), time_s=time_s)


def mean_ci95(values: Sequence[float]) -> tuple[float, float] | None:
    """95 % confidence interval of the mean (Student's t); None with fewer than two values."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return None
    m = float(v.mean())
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return (m - half, m + half)


def summarize(shape: str, trials: Sequence[ErrorStats]) -> TrialSummary:
    """Table-1 row for several trials of one shape: means over trials, CI of the mean error."""
    if not trials:
        raise EvaluationError(f"shape {shape!r}: no trials to summarize")
    times = [t.time_s for t in trials if t.time_s is not None]
    return TrialSummary(
        shape=shape, trials=len(trials),
        max_m=float(np.mean([t.max_m for t in trials])),
        mean_m=float(np.mean([t.mean_m for t in trials])),
        rmse_m=float(np.mean([t.rmse_m for t in trials])),
        time_s=float(np.mean(times)) if times else None,
        mean_ci95_m=mean_ci95([t.mean_m for t in trials]))


def fit_target(points: np.ndarray, shape: str) -> tuple[np.ndarray, float]:
    """Centre and size of the `shape` that best matches `points` (least mean distance).

    For recordings that did not store where the target was shown. Starts from the points'
    bounding box and refines with Nelder-Mead over (cx, cy, size).
    """
    from scipy.optimize import minimize

    p = _as_points(points, "points", min_len=3)[:, :2]
    lo, hi = p.min(axis=0), p.max(axis=0)
    x0 = np.array([*(lo + hi) / 2, float(max(hi - lo))])
    if x0[2] <= 0:
        raise EvaluationError("points all coincide: cannot fit a target")

    def cost(x: np.ndarray) -> float:
        if x[2] <= 0:
            return 1e9
        return float(np.mean(distance_to_polyline(p, target_polyline(shape, x[:2], x[2], 25))))

    res = minimize(cost, x0, method="Nelder-Mead",
                   options={"xatol": 1e-4 * x0[2], "fatol": 1e-7 * x0[2], "maxiter": 400})
    return np.asarray(res.x[:2]), float(res.x[2])
