"""How the live swarm flies what the session asks (`LiveConfig`), with every default read from
`gcs_plugin.flight_defaults` (the same source as `dronepaint fly`'s and `run`'s options), and the
outdoor configuration `run`, `demo` and `replay --sim` share (`outdoor_live_config`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from gcs_plugin import flight_defaults as fd
from gcs_plugin.errors import UsageError
from mission.config import PlanConfig, SafetyLimits
from mission.model import GeoPoint
from mission.swarm import SwarmConfig


@dataclass(frozen=True)
class LiveConfig:
    """How the swarm flies what the session asks.

    plan: the mission pipeline's configuration (origin = ENU origin of every link).
    mode: "offboard" (stream setpoints: the most precise, needs the link) or "mission" (upload
        PX4 missions with the PX4 tuning of `mission.px4_tuning`, one agreed start, monitored
        with a corridor: survives link loss). Both start from the hover after take-off.
    swarm: formation, spacing and separation (the formation name comes from the session).
    takeoff_alt_m: hover altitude above home after take-off.
    rate_hz / profile / max_acc_m_s2 / drag_coeff: the offboard schedule and stream. The
        default profile "curvature" streams the plan's own time law: the swarm planner verified
        separation at those times, so re-timing one drone (e.g. "rest_to_rest", which stops at
        every kink a deconflicted path has) would void that check. retime_rest_to_rest: give
        the drawing PX4-feasible timing (stop at corners, `mission.setpoints` "rest_to_rest")
        *before* the swarm planner, so the verified times are the flown ones (offboard only:
        in mission mode PX4 times the flight itself, the pipeline's timing is kept). settle_s: hover
        at the drawing's first point before painting (all drones, after their transits).
    transit_speed_m_s: the light-off leg from the hover point to the trajectory start.
    corridor_m: a drone farther than this from its path is put into hold (execution.Corridor).
    mission_timeout_s: mission mode: give up on a painting's missions after this long.
    endurance_s / battery_reserve_frac: the battery model of `mission.safety.check_battery`
        (a full battery's flight time; the fraction left at touchdown), checked before take-off
        and before each painting (`gcs_plugin.operator.battery_checks`); endurance_s None = no
        battery checks. Climb and descent speeds come from `plan.limits`. Defaults as
        `dronepaint fly`'s.
    battery_timeout_s: how long to wait for a vehicle's first battery report.
    require_fix: the GPS fix ("rtk-fixed" | "rtk-float" | "3d") every vehicle must keep while
        painting; one below it for 0.5 s holds the swarm (gcs_plugin.rtk.fix.FixGuard). None:
        not watched (`dronepaint run` checks it before the session and sets it).
    """

    plan: PlanConfig
    swarm: SwarmConfig = field(default_factory=SwarmConfig)
    mode: str = fd.MODE
    takeoff_alt_m: float = fd.TAKEOFF_ALT_M
    rate_hz: float = fd.OFFBOARD_RATE_HZ
    profile: str = "curvature"
    retime_rest_to_rest: bool = True
    settle_s: float = 5.0
    max_acc_m_s2: float = fd.MAX_ACC_M_S2
    drag_coeff: float = fd.DRAG_PER_S
    transit_speed_m_s: float = fd.TRANSIT_SPEED_M_S
    corridor_m: float = fd.CORRIDOR_M
    start_lead_s: float = 1.5
    step_timeout_s: float = 60.0
    mission_timeout_s: float = fd.MISSION_TIMEOUT_S
    endurance_s: float | None = fd.ENDURANCE_S
    battery_reserve_frac: float = fd.BATTERY_RESERVE_FRAC
    battery_timeout_s: float = fd.BATTERY_TIMEOUT_S
    require_fix: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("offboard", "mission"):
            raise UsageError(f"mode must be 'offboard' or 'mission', got {self.mode!r}")
        if self.endurance_s is not None and not 0 < self.endurance_s < math.inf:
            raise UsageError(f"endurance_s must be > 0 s (None: no battery check), got "
                             f"{self.endurance_s!r}")
        if not 0.0 <= self.battery_reserve_frac < 1.0:
            raise UsageError(f"battery_reserve_frac must be in [0, 1), got "
                             f"{self.battery_reserve_frac!r}")
        if not self.battery_timeout_s > 0:
            raise UsageError(f"battery_timeout_s must be > 0 s, got {self.battery_timeout_s!r}")

    def battery_limits(self) -> SafetyLimits | None:
        """`plan.limits` with this endurance and reserve; None when the checks are off."""
        if self.endurance_s is None:
            return None
        return replace(self.plan.limits, endurance_s=self.endurance_s,
                       battery_reserve_frac=self.battery_reserve_frac)


def outdoor_live_config(origin: GeoPoint, *, speed_m_s: float = fd.PAINT_SPEED_M_S,
                        canvas_width_m: float = fd.CANVAS_WIDTH_M, mode: str = fd.MODE,
                        formation: str = fd.FORMATION, spacing_m: float = fd.FORMATION_SPACING_M,
                        transit_speed_m_s: float = fd.TRANSIT_SPEED_M_S,
                        **live: object) -> LiveConfig:
    """The live configuration of PX4 vehicles outdoors, as `run`, `demo` and `replay --sim` fly:
    paint from the hover (no take-off item, hold at the end), formation copies `spacing_m`
    apart, light-off transits (the planner's and the lead-in to the start) at
    `transit_speed_m_s`; `live`: further `LiveConfig` fields."""
    plan = PlanConfig(origin=origin, speed_m_s=speed_m_s, canvas_width_m=canvas_width_m,
                      takeoff=False, end_action="hold")
    swarm = SwarmConfig(formation=formation, spacing_m=spacing_m,
                        transit_speed_m_s=transit_speed_m_s)
    return LiveConfig(plan=plan, swarm=swarm, mode=mode,  # type: ignore[arg-type]
                      transit_speed_m_s=transit_speed_m_s, **live)
