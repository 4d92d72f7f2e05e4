"""Canvas placement: image pixels → canvas metres → local ENU metres.

Canvas frame: x right and y up as the audience sees the drawing, z toward the audience, metres,
origin at the bottom-centre of the image. The image keeps its aspect ratio: one pixel is
`canvas_width_m / W` metres on both axes (the pixel points are taken as the operator sees them;
mirroring the selfie camera image is the gesture side's job).

Placement in ENU: the canvas's bottom-centre is at ENU (0, 0, base_alt_m), straight above the
geodetic origin; the canvas faces `heading_deg` (compass bearing of its normal, toward the
audience). Its x axis points to bearing heading − 90°, its y axis up.

Depth: the hand's distance from the camera, clipped to depth_range_m = (near, far), maps
linearly onto z ∈ [−span/2, +span/2]: a hand pushed toward the camera (near) paints away from
the audience (−z), the middle of the range lies in the canvas plane.
"""

from __future__ import annotations

import math

import numpy as np

from mission.errors import PlanError


def canvas_height_m(image_size_px: tuple[int, int], canvas_width_m: float) -> float:
    w, h = image_size_px
    return canvas_width_m * h / w


def pixels_to_canvas(points_px: np.ndarray, image_size_px: tuple[int, int],
                     canvas_width_m: float) -> np.ndarray:
    """(N, 2) pixels (u right, v down) → (N, 2) canvas metres (x right, y up from bottom)."""
    p = np.asarray(points_px, dtype=float).reshape(-1, 2)
    w, h = image_size_px
    if not (w > 0 and h > 0 and canvas_width_m > 0):
        raise PlanError(f"bad image size {image_size_px} or canvas width {canvas_width_m} m")
    scale = canvas_width_m / w
    return np.column_stack([(p[:, 0] - 0.5 * w) * scale, (h - p[:, 1]) * scale])


def depth_to_canvas_z(depth_m: np.ndarray | None, n: int, depth_range_m: tuple[float, float],
                      depth_span_m: float) -> np.ndarray:
    """(N,) hand distances → canvas z (toward the audience), zeros when depth is unknown."""
    if depth_m is None or depth_span_m == 0:
        return np.zeros(n)
    near, far = depth_range_m
    frac = (np.clip(np.asarray(depth_m, dtype=float), near, far) - near) / (far - near)
    return (frac - 0.5) * depth_span_m


def canvas_axes_enu(heading_deg: float) -> np.ndarray:
    """(3, 3) rows: canvas x, y, z axes as ENU unit vectors for a canvas facing `heading_deg`."""
    h = math.radians(heading_deg)
    ex = (-math.cos(h), math.sin(h), 0.0)
    ey = (0.0, 0.0, 1.0)
    ez = (math.sin(h), math.cos(h), 0.0)
    return np.array([ex, ey, ez])


def canvas_to_enu(xyz_canvas_m: np.ndarray, heading_deg: float, base_alt_m: float) -> np.ndarray:
    """(N, 3) canvas metres → (N, 3) ENU metres (bottom-centre at (0, 0, base_alt_m))."""
    c = np.asarray(xyz_canvas_m, dtype=float)
    return c @ canvas_axes_enu(heading_deg) + np.array([0.0, 0.0, base_alt_m])


def enu_to_canvas(pos_enu_m: np.ndarray, heading_deg: float, base_alt_m: float) -> np.ndarray:
    """Inverse of `canvas_to_enu` (the axes are orthonormal)."""
    e = np.asarray(pos_enu_m, dtype=float) - np.array([0.0, 0.0, base_alt_m])
    return e @ canvas_axes_enu(heading_deg).T
