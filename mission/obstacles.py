"""Obstacles in local ENU metres, as signed distance fields.

Every obstacle answers `distance_and_normal(p_enu_m)` for an (M, 3) array of points:

- `d` (M,): signed distance in metres from the point to the obstacle's surface, positive in free
  space, negative inside the obstacle (for the geofence: positive inside the allowed volume);
- `n` (M, 3): unit vector along which `d` grows fastest (away from the obstacle).

Each `d` is 1-Lipschitz (moving a point by L metres changes `d` by at most L). The separation
checker relies on that to bound `d` between two samples: along a segment of length L with end
values d0, d1 the minimum is at least (d0 + d1 - L) / 2.

Shapes: `Sphere`, `VerticalCylinder` (capped, z_min..z_max), `Box` (axis-aligned), `Ground`
(the plane up = z_m, free space above) and `GeofenceWalls` (a polygon's vertical walls with a
floor and a ceiling, free space inside). The JSON file format is read by `mission.obstacle_files`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mission.errors import PlanError
from mission.polyline import nearest_on_polyline

_UP = np.array([0.0, 0.0, 1.0])


class Obstacle(Protocol):
    """What the planner and the separation checker need from an obstacle."""

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def describe(self) -> str: ...


def _pts(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise PlanError(f"obstacle query: points must be (M, 3), got shape {p.shape}")
    return p


def _vec(name: str, v, n: int) -> np.ndarray:
    a = np.array(v, dtype=float, copy=True).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise PlanError(f"obstacle: {name} must be {n} finite numbers, got {v!r}")
    a.setflags(write=False)
    return a


def _positive(name: str, x: float) -> float:
    if not (isinstance(x, int | float) and math.isfinite(x) and x > 0):
        raise PlanError(f"obstacle: {name} must be a finite number > 0, got {x!r}")
    return float(x)


def _unit(v: np.ndarray, fallback: np.ndarray = _UP) -> np.ndarray:
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    out = np.where(norm > 1e-12, v / np.maximum(norm, 1e-12), fallback)
    return out


@dataclass(frozen=True)
class Sphere:
    """A ball: centre (E, N, U) metres and radius metres."""

    center_enu_m: np.ndarray
    radius_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_enu_m", _vec("center_enu_m", self.center_enu_m, 3))
        object.__setattr__(self, "radius_m", _positive("radius_m", self.radius_m))

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = _pts(p_enu_m) - self.center_enu_m
        dist = np.linalg.norm(r, axis=1)
        return dist - self.radius_m, _unit(r)

    def describe(self) -> str:
        c = self.center_enu_m
        return f"sphere r={self.radius_m:g} m at ({c[0]:g}, {c[1]:g}, {c[2]:g})"


@dataclass(frozen=True)
class VerticalCylinder:
    """An upright capped cylinder: axis at (E, N) metres, radius, from z_min_m to z_max_m (up)."""

    center_en_m: np.ndarray
    radius_m: float
    z_min_m: float
    z_max_m: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center_en_m", _vec("center_en_m", self.center_en_m, 2))
        object.__setattr__(self, "radius_m", _positive("radius_m", self.radius_m))
        zmin, zmax = float(self.z_min_m), float(self.z_max_m)
        if not (math.isfinite(zmin) and math.isfinite(zmax) and zmax > zmin):
            raise PlanError(
                f"obstacle: cylinder needs finite z_min_m < z_max_m, got {zmin}, {zmax}"
            )
        object.__setattr__(self, "z_min_m", zmin)
        object.__setattr__(self, "z_max_m", zmax)

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = _pts(p_enu_m)
        h = p[:, :2] - self.center_en_m
        rho = np.linalg.norm(h, axis=1)
        radial = np.zeros_like(p)
        radial[:, :2] = h
        radial = _unit(radial, np.array([1.0, 0.0, 0.0]))
        zc = 0.5 * (self.z_min_m + self.z_max_m)
        half = 0.5 * (self.z_max_m - self.z_min_m)
        qr = rho - self.radius_m
        qz = np.abs(p[:, 2] - zc) - half
        sz = np.where(p[:, 2] >= zc, 1.0, -1.0)[:, None] * _UP
        outside = np.hypot(np.maximum(qr, 0.0), np.maximum(qz, 0.0))
        d = np.minimum(np.maximum(qr, qz), 0.0) + outside
        both = (qr > 0) & (qz > 0)
        n = np.where((qr >= qz)[:, None], radial, sz)
        w = np.maximum(outside, 1e-12)[:, None]
        n_both = radial * (np.maximum(qr, 0.0)[:, None] / w)
        n_both = n_both + sz * (np.maximum(qz, 0.0)[:, None] / w)
        n = np.where(both[:, None], n_both, n)
        return d, n

    def describe(self) -> str:
        c = self.center_en_m
        return (
            f"cylinder r={self.radius_m:g} m at ({c[0]:g}, {c[1]:g}), "
            f"z {self.z_min_m:g}..{self.z_max_m:g} m"
        )


@dataclass(frozen=True)
class Box:
    """An axis-aligned box between corners min_enu_m and max_enu_m (metres)."""

    min_enu_m: np.ndarray
    max_enu_m: np.ndarray

    def __post_init__(self) -> None:
        lo = _vec("min_enu_m", self.min_enu_m, 3)
        hi = _vec("max_enu_m", self.max_enu_m, 3)
        if not np.all(hi > lo):
            raise PlanError(f"obstacle: box needs min_enu_m < max_enu_m per axis, got {lo}, {hi}")
        object.__setattr__(self, "min_enu_m", lo)
        object.__setattr__(self, "max_enu_m", hi)

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = _pts(p_enu_m)
        c = 0.5 * (self.min_enu_m + self.max_enu_m)
        half = 0.5 * (self.max_enu_m - self.min_enu_m)
        rel = p - c
        sgn = np.where(rel >= 0, 1.0, -1.0)
        q = np.abs(rel) - half
        qpos = np.maximum(q, 0.0)
        outside = np.linalg.norm(qpos, axis=1)
        qmax = q.max(axis=1)
        d = outside + np.minimum(qmax, 0.0)
        n_out = sgn * qpos / np.maximum(outside, 1e-12)[:, None]
        axis = np.argmax(q, axis=1)
        n_in = np.zeros_like(p)
        n_in[np.arange(len(p)), axis] = sgn[np.arange(len(p)), axis]
        n = np.where((outside > 0)[:, None], n_out, n_in)
        return d, n

    def describe(self) -> str:
        lo, hi = self.min_enu_m, self.max_enu_m
        return f"box ({lo[0]:g}, {lo[1]:g}, {lo[2]:g})..({hi[0]:g}, {hi[1]:g}, {hi[2]:g})"


@dataclass(frozen=True)
class Ground:
    """The ground plane at up = z_m; free space above it."""

    z_m: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.z_m)):
            raise PlanError(f"obstacle: ground z_m must be finite, got {self.z_m!r}")
        object.__setattr__(self, "z_m", float(self.z_m))

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = _pts(p_enu_m)
        return p[:, 2] - self.z_m, np.broadcast_to(_UP, p.shape).copy()

    def describe(self) -> str:
        return f"ground at z={self.z_m:g} m"


def _signed_polygon_distance(xy: np.ndarray, poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (positive inside) of (M, 2) points to a closed polygon, with gradient."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    dmin, closest, _ = nearest_on_polyline(xy, np.vstack([poly, poly[:1]]))
    away = (xy - closest) / np.maximum(dmin, 1e-12)[:, None]  # from the wall toward the point
    # even-odd crossing test
    ya, yb = a[:, 1][None], b[:, 1][None]
    y = xy[:, 1:2]
    crosses = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = a[:, 0][None] + (y - ya) * (b[:, 0] - a[:, 0])[None] / (yb - ya)
    inside = (crosses & (xy[:, 0:1] < x_at)).sum(axis=1) % 2 == 1
    sign = np.where(inside, 1.0, -1.0)
    # gradient of the signed distance: inside it points from the wall inward (toward the point)
    grad = away * sign[:, None]
    return sign * dmin, grad


@dataclass(frozen=True)
class GeofenceWalls:
    """The allowed flight volume: a polygon (E, N metres, ≥ 3 vertices) from z_min_m to z_max_m.

    As an obstacle its walls, floor and ceiling repel; the signed distance is positive inside.
    """

    polygon_en_m: np.ndarray
    z_min_m: float
    z_max_m: float

    def __post_init__(self) -> None:
        poly = np.array(self.polygon_en_m, dtype=float, copy=True)
        if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
            raise PlanError(f"obstacle: geofence polygon_en_m must be (k>=3, 2), got {poly.shape}")
        if not np.all(np.isfinite(poly)):
            raise PlanError("obstacle: geofence polygon_en_m has non-finite values")
        if np.any(np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1) <= 0):
            raise PlanError("obstacle: geofence polygon_en_m has a repeated vertex")
        poly.setflags(write=False)
        zmin, zmax = float(self.z_min_m), float(self.z_max_m)
        if not (math.isfinite(zmin) and math.isfinite(zmax) and zmax > zmin):
            raise PlanError(
                f"obstacle: geofence needs finite z_min_m < z_max_m, got {zmin}, {zmax}"
            )
        object.__setattr__(self, "polygon_en_m", poly)
        object.__setattr__(self, "z_min_m", zmin)
        object.__setattr__(self, "z_max_m", zmax)

    def distance_and_normal(self, p_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = _pts(p_enu_m)
        dh, gh = _signed_polygon_distance(p[:, :2], self.polygon_en_m)
        floor = p[:, 2] - self.z_min_m
        ceiling = self.z_max_m - p[:, 2]
        stack = np.stack([dh, floor, ceiling], axis=1)
        which = np.argmin(stack, axis=1)
        n = np.zeros_like(p)
        n[:, :2] = gh
        n[which == 1] = _UP
        n[which == 2] = -_UP
        return stack[np.arange(len(p)), which], n

    def describe(self) -> str:
        return (
            f"geofence of {len(self.polygon_en_m)} vertices, z {self.z_min_m:g}..{self.z_max_m:g} m"
        )
