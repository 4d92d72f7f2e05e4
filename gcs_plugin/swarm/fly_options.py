"""What `dronepaint fly` flies and how: one vehicle's plan as read from PLAN_DIR
(`VehiclePlan`) and the options of the flight (`FlyOptions`, defaults from
`gcs_plugin.flight_defaults`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gcs_plugin import flight_defaults
from gcs_plugin.swarm.end_action import EndAction
from gcs_plugin.swarm.fleet import DropoutPolicy
from mission.config import LightConfig
from mission.model import GeoPoint, MissionItem, Trajectory


@dataclass(frozen=True)
class VehiclePlan:
    """What one vehicle should fly, as read from `vehicle_<id>.plan`."""

    vehicle_id: int
    items: tuple[MissionItem, ...]
    home: GeoPoint | None
    cruise_speed_m_s: float
    fence_items: tuple[MissionItem, ...] = ()
    # how the plan switches the light (summary.json config.light; PX4's actuator set default)
    light: LightConfig = field(default_factory=LightConfig)
    # the verified timed trajectory (vehicle_<id>.trajectory.csv), ENU metres from
    # `plan_origin` (the plan's --origin, the same frame for every vehicle); None: not written
    trajectory: Trajectory | None = None
    plan_origin: GeoPoint | None = None
    # the vehicle's MAVLink address (`mission.networks`): the network it talks on and its
    # system id there; None: the plan's vehicle id on network 0 (plans from before networks)
    network: int = 0
    system_id_in_plan: int | None = None

    @property
    def system_id(self) -> int:
        """The MAVLink system id the plan gives this vehicle on its network."""
        return self.system_id_in_plan if self.system_id_in_plan is not None else self.vehicle_id


@dataclass(frozen=True)
class FlyOptions:
    mode: str = flight_defaults.MODE      # "mission" | "offboard"
    land_at_end: bool = False
    policy: DropoutPolicy = DropoutPolicy.HOLD_ALL
    corridor_m: float = flight_defaults.CORRIDOR_M    # ≤ (separation − buffer) / 2
    timeout_s: float = flight_defaults.MISSION_TIMEOUT_S
    start_lead_s: float = 0.5             # arm, then start this long after (all together)
    connect_timeout_s: float = 30.0
    ready_timeout_s: float = 60.0
    tune: bool = True                     # set/restore PX4's painting params (both modes)
    offboard_rate_hz: float = flight_defaults.OFFBOARD_RATE_HZ
    offboard_max_acc_m_s2: float = flight_defaults.MAX_ACC_M_S2
    transit_speed_m_s: float = flight_defaults.TRANSIT_SPEED_M_S  # take-off point -> first point
    # offboard: acc feed-forward += drag_coeff * vel (1/s), stroke and transit alike. 1.0 suits
    # SIH-like quadrotors (the sim leaves ~14 cm mean without it); set 0 for other airframes.
    drag_coeff: float = flight_defaults.DRAG_PER_S
    dropout_after_s: float = 3.0
    # Battery margin before arming (`mission.safety.check_battery`): a vehicle whose reported
    # charge cannot cover the planned flight plus the reserve is refused. endurance_s None = off.
    endurance_s: float | None = flight_defaults.ENDURANCE_S
    battery_reserve_frac: float = flight_defaults.BATTERY_RESERVE_FRAC
    battery_timeout_s: float = flight_defaults.BATTERY_TIMEOUT_S  # for the first battery report
    # The end of every flight (gcs_plugin.swarm.end_action): the vehicles still in the air are held,
    # then after abort_hold_s landed / returned (on_abort; land_at_end on a normal end lands
    # at once); wait at most land_wait_s for them to be on the ground.
    on_abort: EndAction = EndAction.LAND
    abort_hold_s: float = 10.0
    land_wait_s: float = 180.0
    # Mid-flight: a charge below battery_reserve_frac sends that vehicle home ("return") or
    # down ("land"); the others follow `policy`. None: not watched.
    low_battery: str | None = "return"
    # Where each vehicle's own PX4 parameters are saved before tuning (preflight.param_store);
    # None: not saved to a file (kept in memory only).
    params_dir: Path | None = None
    summary_every_s: float = 2.0          # fly_summary.json rewritten this often during flight
    # separation: the streamed schedules (offboard) / the missions on PX4's timing within
    # timing_tolerance_s (mission) are verified against min_separation_m (the plan's summary.json
    # min_separation_limit_m) before arming; live, the guards hold every vehicle when a pair
    # closes below min_separation_m - separation_buffer_m or a mission drifts off its timing by
    # more than timing_tolerance_s (gcs_plugin.flight_defaults, gcs_plugin.swarm.separation_guard)
    min_separation_m: float = flight_defaults.MIN_SEPARATION_M
    separation_buffer_m: float = flight_defaults.SEPARATION_BUFFER_M
    timing_tolerance_s: float = flight_defaults.TIMING_TOLERANCE_S
    guard_rate_hz: float = flight_defaults.GUARD_RATE_HZ
    # GPS fix (gcs_plugin.rtk.fix): before anything is tuned or armed every vehicle must report
    # require_fix ("rtk-fixed" | "rtk-float" | "3d"; None: not checked) within fix_wait_s, else
    # FixTooLow (exit 2); live, a vehicle below it for fix_grace_s holds the swarm
    require_fix: str | None = flight_defaults.REQUIRE_FIX
    fix_wait_s: float = flight_defaults.FIX_WAIT_S
    fix_grace_s: float = 0.5
