"""The one interface every vehicle link implements (PX4 via MAVSDK, Crazyflie via cflib).

Positions in telemetry are in the link's world frame: for PX4 WGS84 + local ENU from the swarm's
plan origin; for Crazyflie the motion-capture frame (metres, no GPS), reported as ENU-like
(x, y, z up). Every method raises `gcs_plugin.errors.LinkError` (or a subclass) naming the vehicle
and the step; every method that waits has a timeout.
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from mission.model import GeoPoint, MissionItem


@dataclass(frozen=True)
class PositionSample:
    """Where the vehicle is. `pos_enu_m` is relative to the link's ENU origin (None if unknown)."""

    t_s: float
    lat_deg: float | None
    lon_deg: float | None
    alt_amsl_m: float | None
    alt_rel_home_m: float | None
    pos_enu_m: tuple[float, float, float] | None


@dataclass(frozen=True)
class VelocitySample:
    t_s: float
    vel_enu_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class BatterySample:
    """`remaining_frac` is the charge 0..1, None when the vehicle reports none (unknown)."""

    t_s: float
    voltage_v: float
    remaining_frac: float | None


@dataclass(frozen=True)
class MissionProgress:
    """`current` is the index of the item being flown, `total` the item count."""

    t_s: float
    current: int
    total: int


@dataclass(frozen=True)
class VehicleStatus:
    """A snapshot for the operator: mode name as PX4 spells it (e.g. "AUTO.MISSION", "OFFBOARD")."""

    t_s: float
    flight_mode: str
    armed: bool
    in_air: bool
    light_on: bool


@runtime_checkable
class VehicleLink(Protocol):
    """One vehicle. `name` is what errors and logs call it (e.g. "px4:1" or "cf:E7E7E7E701")."""

    name: str
    system_id: int

    async def connect(self, timeout_s: float = 20.0) -> None: ...
    async def wait_ready(self, timeout_s: float = 30.0) -> None: ...
    async def close(self) -> None: ...

    async def home(self) -> GeoPoint: ...
    def positions(self) -> AsyncIterator[PositionSample]: ...
    def velocities(self) -> AsyncIterator[VelocitySample]: ...
    def batteries(self) -> AsyncIterator[BatterySample]: ...
    def statuses(self) -> AsyncIterator[VehicleStatus]: ...
    def mission_progress(self) -> AsyncIterator[MissionProgress]: ...

    async def upload_mission(
        self, items: Sequence[MissionItem], timeout_s: float = 60.0
    ) -> None: ...
    async def upload_geofence(
        self, items: Sequence[MissionItem], timeout_s: float = 30.0
    ) -> None: ...
    async def arm(self, timeout_s: float = 10.0) -> None: ...
    async def takeoff(self, alt_rel_home_m: float, timeout_s: float = 30.0) -> None: ...
    async def start_mission(
        self, at_unix_s: float | None = None, timeout_s: float = 10.0
    ) -> None: ...
    async def hold(self, timeout_s: float = 10.0) -> None: ...
    async def set_light(
        self, on: bool, color_rgb: tuple[int, int, int] | None = None,
        rgb_sets: tuple[int, int, int] | None = None, timeout_s: float = 5.0
    ) -> None: ...
    async def resume(self, timeout_s: float = 10.0) -> None: ...
    async def land(self, timeout_s: float = 10.0) -> None: ...
    async def return_to_launch(self, timeout_s: float = 10.0) -> None: ...
    async def goto(
        self, target: GeoPoint, yaw_deg: float = 0.0, timeout_s: float = 10.0
    ) -> None: ...
    async def set_position_setpoint(
        self,
        pos_enu_m: tuple[float, float, float],
        vel_enu_m_s: tuple[float, float, float] | None = None,
        acc_enu_m_s2: tuple[float, float, float] | None = None,
    ) -> None: ...
    async def start_offboard(self, timeout_s: float = 10.0) -> None: ...
    async def stop_offboard(self, timeout_s: float = 10.0) -> None: ...
