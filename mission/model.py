"""Data passed between the mission pipeline's steps.

All are frozen dataclasses holding numpy arrays (treated as read-only) with the unit and frame in
each field's name. Frames (see DESIGN.md):

- pixel: (u, v), origin top-left of the image, u right, v down;
- canvas: metres in the drawing plane, x right and y up as the operator sees it, z toward the
  operator;
- ENU: metres east, north, up from the plan's geodetic origin;
- WGS84: degrees, altitude AMSL or relative to home (always named).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

RGB = tuple[int, int, int]
DEFAULT_COLOR_RGB: RGB = (255, 255, 255)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Stroke:
    """One pen-down stroke in the camera image.

    t_s: (N,) sample times in seconds, non-decreasing.
    points_px: (N, 2) image points (u right, v down), pixels.
    depth_m: (N,) hand distance from the camera in metres, or None when unknown.
    color_rgb: the light colour of this stroke.
    """

    t_s: np.ndarray
    points_px: np.ndarray
    depth_m: np.ndarray | None = None
    color_rgb: RGB = DEFAULT_COLOR_RGB

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_s", _readonly(self.t_s))
        object.__setattr__(self, "points_px", _readonly(self.points_px))
        if self.depth_m is not None:
            object.__setattr__(self, "depth_m", _readonly(self.depth_m))

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True)
class Drawing:
    """What the operator drew: strokes in one camera image of `image_size_px` = (width, height)."""

    image_size_px: tuple[int, int]
    strokes: tuple[Stroke, ...] = ()


@dataclass(frozen=True)
class Trajectory:
    """A timed path for one drone in local ENU metres.

    t_s: (N,) seconds from the start of the plan, strictly increasing.
    pos_enu_m: (N, 3) east, north, up metres from the plan origin (up relative to the origin).
    light_on: (N,) whether the light is on when arriving at each sample (pen down).
    color_rgb: (N, 3) light colour per sample (0..255), meaningful where light_on.
    """

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    light_on: np.ndarray
    color_rgb: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "t_s", _readonly(self.t_s))
        object.__setattr__(self, "pos_enu_m", _readonly(self.pos_enu_m))
        lo = np.array(self.light_on, dtype=bool, copy=True)
        lo.setflags(write=False)
        object.__setattr__(self, "light_on", lo)
        if self.color_rgb is None:
            c = np.full((len(lo), 3), 255.0)
        else:
            c = np.array(self.color_rgb, dtype=float, copy=True)
            if c.ndim == 1:
                c = np.tile(c, (len(lo), 1))
        c.setflags(write=False)
        object.__setattr__(self, "color_rgb", c)

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self) else 0.0

    @property
    def length_m(self) -> float:
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.pos_enu_m, axis=0), axis=1).sum())


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position: latitude/longitude in degrees, altitude above mean sea level in metres."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class MissionItem:
    """One MAVLink mission item in MISSION_ITEM_INT terms.

    x/y are latitude/longitude in degrees × 1e7 (int) for global frames, z the altitude in metres
    in `frame` (MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6 relative to home, GLOBAL_INT = 5 AMSL).
    `mission_type` is MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally).
    """

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: bool = True
    current: bool = False
    mission_type: int = 0

    def _key(self) -> tuple:
        """The fields, NaN as None: a NaN parameter means 'unchanged' to PX4 (DO_SET_ACTUATOR),
        so two items that both say NaN are the same item."""
        return tuple(None if isinstance(v, float) and math.isnan(v) else v
                     for v in dataclasses.astuple(self))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())


@dataclass(frozen=True)
class VehicleMission:
    """Everything one vehicle is sent: its mission items and where they came from."""

    vehicle_id: int
    items: tuple[MissionItem, ...]
    home: GeoPoint
    trajectory: Trajectory
    cruise_speed_m_s: float
    fence_items: tuple[MissionItem, ...] = ()
    rally_items: tuple[MissionItem, ...] = ()
