"""Autopilot test helpers: a vehicle at a fixed home, missions in NED, virtual-time runs."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim_harness.autopilot import Autopilot, AutopilotEvent, SimMissionItem
from sim_harness.geodesy import ned2geodetic
from sim_harness.mission_items import (
    DO_CHANGE_SPEED,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_MISSION,
    NAV_WAYPOINT,
)

HOME = (47.397742, 8.545594, 488.0)


def make_ap(params: dict[str, float] | None = None, **kw) -> Autopilot:
    kw.setdefault("rng", np.random.default_rng(1))
    return Autopilot(
        system_id=1,
        home_lat_deg=HOME[0],
        home_lon_deg=HOME[1],
        home_alt_amsl_m=HOME[2],
        params=params,
        **kw,
    )


def wp(
    seq: int,
    n: float,
    e: float,
    up: float,
    *,
    hold_s: float = 0.0,
    accept_m: float = 0.0,
    command: int = NAV_WAYPOINT,
) -> SimMissionItem:
    lat, lon, _ = ned2geodetic(n, e, -up, *HOME)
    return SimMissionItem(
        seq,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        command,
        0,
        1,
        hold_s,
        accept_m,
        0.0,
        math.nan,
        round(lat * 1e7),
        round(lon * 1e7),
        up,
    )


def cmd_item(
    seq: int, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0, p4: float = 0.0
) -> SimMissionItem:
    return SimMissionItem(seq, FRAME_MISSION, command, 0, 1, p1, p2, p3, p4, 0, 0, 0.0)


def speed_item(seq: int, speed_m_s: float) -> SimMissionItem:
    return cmd_item(seq, DO_CHANGE_SPEED, 1.0, speed_m_s, -1.0)


def mission(
    points_neu, *, speed_m_s: float | None = None, accept_m: float = 0.0, hold_s: float = 0.0
) -> list[SimMissionItem]:
    items: list[SimMissionItem] = []
    if speed_m_s is not None:
        items.append(speed_item(0, speed_m_s))
    for n, e, u in points_neu:
        items.append(wp(len(items), n, e, u, hold_s=hold_s, accept_m=accept_m))
    return items


class Run:
    """Step an autopilot in virtual time, recording events and samples."""

    def __init__(self, ap: Autopilot, dt_s: float = 0.02) -> None:
        self.ap = ap
        self.dt_s = dt_s
        self.events: list[AutopilotEvent] = []
        self.t: list[float] = []
        self.pos: list[np.ndarray] = []
        self.vel: list[np.ndarray] = []
        self.modes: list[str] = []

    def step(self) -> list[AutopilotEvent]:
        ev = self.ap.step(self.dt_s)
        self.events.extend(ev)
        self.t.append(self.ap.t_s)
        self.pos.append(self.ap.true_pos_ned_m)
        self.vel.append(self.ap.vel_ned_m_s)
        self.modes.append(self.ap.mode.name)
        return ev

    def until(self, cond: Callable[[Autopilot], bool], timeout_s: float) -> bool:
        """Step until cond(ap) holds; False if `timeout_s` of virtual time passed first."""
        end = self.ap.t_s + timeout_s
        while self.ap.t_s < end:
            self.step()
            if cond(self.ap):
                return True
        return False

    def for_(self, seconds: float) -> None:
        end = self.ap.t_s + seconds
        while self.ap.t_s < end - 1e-9:
            self.step()

    def kinds(self, kind: str) -> list[AutopilotEvent]:
        return [e for e in self.events if e.kind == kind]

    def texts(self) -> list[str]:
        return [e.text for e in self.events if e.kind == "statustext"]

    @property
    def positions(self) -> np.ndarray:
        return np.array(self.pos)

    @property
    def velocities(self) -> np.ndarray:
        return np.array(self.vel)

    @property
    def times(self) -> np.ndarray:
        return np.array(self.t)
