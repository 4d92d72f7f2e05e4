"""Swarm formations: slot offsets in local ENU metres around a formation centre.

A formation is a set of `n` slot offsets, an (n, 3) array in ENU metres (east, north, up), centred
on the formation's centroid so that a copied drawing stays where it was drawn. The built-in shapes
lie in the horizontal plane (up = 0) and are rotated by `heading_deg` (compass sense, see
`formation_offsets`), so that a line can run along a vertical canvas facing the audience:

- ``line``: slots every `spacing_m` along one axis;
- ``grid``: the smallest near-square grid with `spacing_m` between rows and columns, row-major;
- ``circle``: slots evenly on a circle whose chord between neighbours is `spacing_m`;
- ``v``: a V (wedge) opening backwards, leader at the tip, `spacing_m` between neighbours along
  each arm;
- custom: any (n, 3) offsets (see `mission.obstacle_files.load_formation_file`).

Neighbouring slots of every built-in shape are exactly `spacing_m` apart, and no two slots are
closer (tested), so a copied drawing starts with at least `spacing_m` between drones.

The operator's "next formation" command cycles through `FORMATION_ORDER` (`next_formation`).
"""

from __future__ import annotations

import math

import numpy as np

from mission.errors import PlanError

FORMATION_ORDER: tuple[str, ...] = ("line", "grid", "circle", "v")


def next_formation(current: str) -> str:
    """The formation after `current` in `FORMATION_ORDER`, wrapping around (custom → line)."""
    if current not in FORMATION_ORDER:
        return FORMATION_ORDER[0]
    return FORMATION_ORDER[(FORMATION_ORDER.index(current) + 1) % len(FORMATION_ORDER)]


def _line(n: int, s: float) -> np.ndarray:
    x = np.arange(n, dtype=float) * s
    return np.column_stack([x, np.zeros(n), np.zeros(n)])


def _grid(n: int, s: float) -> np.ndarray:
    cols = math.ceil(math.sqrt(n))
    idx = np.arange(n)
    return np.column_stack([(idx % cols) * s, -(idx // cols) * s, np.zeros(n)]).astype(float)


def _circle(n: int, s: float) -> np.ndarray:
    if n == 1:
        return np.zeros((1, 3))
    if n == 2:
        return np.array([[-s / 2, 0.0, 0.0], [s / 2, 0.0, 0.0]])
    radius = s / (2.0 * math.sin(math.pi / n))
    a = 2.0 * math.pi * np.arange(n) / n
    return np.column_stack([radius * np.sin(a), radius * np.cos(a), np.zeros(n)])


def _v(n: int, s: float, half_angle_deg: float = 45.0) -> np.ndarray:
    h = math.radians(half_angle_deg)
    out = np.zeros((n, 3))
    for i in range(1, n):
        k = (i + 1) // 2  # position along the arm
        side = 1.0 if i % 2 else -1.0
        out[i] = (side * k * s * math.sin(h), -k * s * math.cos(h), 0.0)
    return out


_SHAPES = {"line": _line, "grid": _grid, "circle": _circle, "v": _v}


def formation_offsets(
    kind: str, n: int, spacing_m: float, heading_deg: float = 0.0, plane: str = "horizontal"
) -> np.ndarray:
    """(n, 3) slot offsets in ENU metres.

    kind: one of `FORMATION_ORDER`. In the shape's own frame the line runs along +x (east) and the
    V points toward +y (north); `heading_deg` then rotates the whole shape clockwise seen from
    above (compass convention: 90 turns the V to point east).
    plane: "horizontal" (shape y → north; centred on the centroid) or "vertical" (shape y → up,
    for copies tiled on a vertical canvas; centred along x, lowest slot at up = 0 so that no
    copy goes below the drawing).
    """
    if kind not in _SHAPES:
        raise PlanError(f"formation: unknown kind {kind!r} (expected one of {FORMATION_ORDER})")
    if not isinstance(n, int | np.integer) or n < 1:
        raise PlanError(f"formation: vehicle count must be an integer >= 1, got {n!r}")
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        raise PlanError(f"formation: spacing_m must be finite and > 0, got {spacing_m!r}")
    if not math.isfinite(heading_deg):
        raise PlanError(f"formation: heading_deg must be finite, got {heading_deg!r}")
    if plane not in ("horizontal", "vertical"):
        raise PlanError(f"formation: plane must be 'horizontal' or 'vertical', got {plane!r}")
    off = _SHAPES[kind](int(n), float(spacing_m))
    off = off - off.mean(axis=0)
    if plane == "vertical":
        off = np.column_stack([off[:, 0], np.zeros(len(off)), off[:, 1] - off[:, 1].min()])
    return rotate_heading(off, heading_deg)


def rotate_heading(offsets_enu_m: np.ndarray, heading_deg: float) -> np.ndarray:
    """Rotate ENU offsets clockwise seen from above by `heading_deg` (compass sense); new array."""
    h = math.radians(heading_deg)
    c, s = math.cos(h), math.sin(h)
    # compass rotation: north (0, 1) → (sin h, cos h), east (1, 0) → (cos h, -sin h)
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(offsets_enu_m, dtype=float) @ rot.T


def custom_offsets(offsets_enu_m: np.ndarray, n: int, min_spacing_m: float = 0.0) -> np.ndarray:
    """Validate custom (k, 3) offsets for `n` vehicles: the first `n` rows, centred.

    Raises PlanError when there are fewer than `n` rows, a value is not finite, or two slots are
    closer than `min_spacing_m`.
    """
    off = np.asarray(offsets_enu_m, dtype=float)
    if off.ndim != 2 or off.shape[1] != 3:
        raise PlanError(f"formation: custom offsets must be (k, 3), got shape {off.shape}")
    if off.shape[0] < n:
        raise PlanError(f"formation: {off.shape[0]} custom offsets for {n} vehicles")
    if not np.all(np.isfinite(off)):
        bad = int(np.argwhere(~np.isfinite(off))[0, 0])
        raise PlanError(f"formation: custom offset {bad} is not finite")
    off = off[:n]
    if n > 1 and min_spacing_m > 0:
        from scipy.spatial import cKDTree

        d, _ = cKDTree(off).query(off, k=2)
        i = int(np.argmin(d[:, 1]))
        if d[i, 1] < min_spacing_m:
            raise PlanError(
                f"formation: custom offset {i} is {d[i, 1]:.3f} m from its nearest slot "
                f"(minimum {min_spacing_m} m)"
            )
    return off - off.mean(axis=0)
