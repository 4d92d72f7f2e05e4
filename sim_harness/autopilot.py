"""A simulated PX4 autopilot: commander (modes, arming, failsafes, land detector), navigator,
flight task, position controller and a dynamics backend, advanced only by `step(dt)`.

Synchronous, no sockets, no wall clock: time advances only in `step()`, so tests run in virtual
time and the MAVLink endpoint (sim_harness.mavlink_endpoint) schedules it at any speed-up.

Frames: `pos_ned_m` is NED metres from home (what PX4 reports in LOCAL_POSITION_NED when the EKF
origin is home); altitude AMSL and relative to home are both given and always named.
Telemetry reports the *estimate* (truth + seeded GPS-like noise when `gps_noise_m` > 0); the
controller flies on the estimate as PX4 flies on its EKF; `true_pos_ned_m` is the truth.

Commands return a MAV_RESULT: 0 accepted, 1 temporarily rejected, 2 denied, 3 unsupported,
4 failed. Failsafes (data-link loss, offboard loss, low battery, geofence, GPS loss) act here
from the PX4 parameters named in `sim_harness.params`; transport faults live in the endpoint.

Calibrated against PX4 only, never against the planner (mission/ is not imported, see
tests/test_sim_planner_independence.py): the recorded PX4 SITL square flights
(tests/sim_harness/test_fidelity_px4.py: errors and stroke times within the stated bands for
dense/sparse/corner missions and position-only / feed-forward offboard, with either dynamics
backend) and PX4 SITL itself (tests/px4/test_px4_single.py: the same plan flown through
`dronepaint fly` on PX4 and on `dronepaint sim`, path error at least 0.9 x PX4's, like with
like: true position against SIH's truth, estimate against PX4's estimate).

Deviations from PX4 that a user may notice (none makes flying easier): manual modes
(MANUAL/ALTCTL/POSCTL) are refused as PX4 refuses them without RC; home stays at the
construction position (PX4 re-sets it on arming); RTL ignores rally points and the RTL cone;
heading is held (PX4's MPC_YAW_MODE turning towards waypoints is not modelled); with
stock-level GPS noise (>= 0.2 m) the sim flies dense missions faster than PX4 did (its
estimator is simpler), so calibrated figures are for RTK-level noise.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace
from types import MappingProxyType

import numpy as np

from sim_harness import mission_items as mi
from sim_harness.actuators import ActuatorOutputs
from sim_harness.dynamics import make_dynamics
from sim_harness.errors import SimConfigError
from sim_harness.flight_task import FlightTaskAuto
from sim_harness.geodesy import LocalTangentPlane
from sim_harness.mission_items import SimMissionItem
from sim_harness.navigator import (
    B_LAND,
    B_MISSION,
    B_RTL,
    B_TAKEOFF,
    Navigator,
)
from sim_harness.params import ParamTable
from sim_harness.position_control import ControlSetpoint, PositionController
from sim_harness.position_smoothing import max_speed_from_distance

__all__ = ["Autopilot", "AutopilotEvent", "PX4Mode", "SimMissionItem"]

# MAV_RESULT
ACCEPTED = 0
TEMPORARILY_REJECTED = 1
DENIED = 2
UNSUPPORTED = 3
FAILED = 4

# MAV_LANDED_STATE
LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

# MAV_SEVERITY
SEV_CRITICAL = 2
SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6

G_M_S2 = 9.80665


class PX4Mode(enum.Enum):
    """PX4 flight modes; value = (custom main mode, custom sub mode) as PX4 encodes them in
    HEARTBEAT.custom_mode (main << 16 | sub << 24)."""

    MANUAL = (1, 0)
    ALTCTL = (2, 0)
    POSCTL = (3, 0)
    AUTO_READY = (4, 1)
    AUTO_TAKEOFF = (4, 2)
    AUTO_LOITER = (4, 3)
    AUTO_MISSION = (4, 4)
    AUTO_RTL = (4, 5)
    AUTO_LAND = (4, 6)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode as PX4 sends it."""
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_custom(cls, custom_main: int, custom_sub: int) -> PX4Mode | None:
        """The mode for a (main, sub) pair; sub is ignored for non-AUTO modes; None if unknown."""
        for m in cls:
            main, sub = m.value
            if main == custom_main and (main != 4 or sub == custom_sub):
                return m
        return None


@dataclass(frozen=True)
class AutopilotEvent:
    """Something the endpoint reports to the GCS.

    kind: "item_reached" (seq), "current_changed" (seq), "statustext" (text, severity),
    "mode_changed" (text = mode name), "landed", "disarmed", "armed", "failsafe" (text),
    "light_changed" (seq = first light output or None, text = "on"/"off"; also on any change of
    a light output's value).
    t_s: virtual time of the event (s since construction). severity: MAV_SEVERITY.
    """

    kind: str
    t_s: float
    seq: int | None = None
    text: str = ""
    severity: int = 6


_NOISE_BATCH = 256
#: the position estimate's error per metre of GPS noise (`gps_noise_m`), modelled on PX4's EKF
#: on SIH at RTK-level GPS noise (2 cm) and calibrated against PX4 itself (../shared/data/
#: px4_sitl: estimate vs SIH truth; the px4 tier: the same plan through `dronepaint fly` on PX4
#: and on the sim):
#: - a bias held for the whole flight: 1.5 × the GPS noise horizontally in a seeded direction,
#:   3 × it vertically with a seeded sign (3 / 6 cm at RTK level). PX4's EKF was off SIH's
#:   truth by 0.5-2.2 cm horizontally and 0.2-7.5 cm vertically, from flight to flight; the
#:   sim takes the upper end and never a value near zero, since one flight of each is compared
#:   and an unbiased sim flight would be kinder than most PX4 flights;
#: - a fast part, first-order Gauss-Markov with 2 s correlation (PX4: 1-3 s), σ 1.1 × the GPS
#:   noise horizontally, 1.5 × that vertically: twice PX4's EKF-vs-truth jitter (0.7-1.2 cm
#:   per axis), for what the point mass lacks (PX4's controller acting on the EKF's GPS-rate
#:   steps, IMU noise on the attitude); with 0.5 × the sim tracked its estimate better than
#:   PX4 did (offboard square 1.9 vs PX4's 1.7-2.8 cm), with 1.25 × it was near 2 × PX4's
#:   best flight.
#: On the px4 tier's offboard square (drag lead 0.5 s, MPC_XY_P 1.8) PX4 flew 1.7-2.8 cm
#: mean on its estimate and 3.1-6.6 cm on SIH's truth over 8 flights; the sim (8 seeds,
#: virtual time) 2.9 and 5.5 on average. Recorded traces: 0.91-1.28 × PX4.
EST_NOISE_PER_GPS = 1.1
EST_BIAS_H_PER_GPS = 1.5
EST_BIAS_V_PER_GPS = 3.0

# PX4 failsafe parameter values -> action
_DLL_ACT = MappingProxyType({0: "none", 1: "hold", 2: "rtl", 3: "land", 5: "disarm", 6: "disarm"})
# COM_OBL_RC_ACT: position/altitude/manual need RC, which the sim has not. Real PX4 SITL (main
# of 2026-03, no RC) then falls back to return-home: measured, the offboard stream stopped ->
# failsafe after 1.0-1.1 s -> AUTO.RTL at the current altitude (tests/px4/test_px4_faults.py)
_OBL_ACT = MappingProxyType(
    {0: "rtl", 1: "rtl", 2: "rtl", 3: "rtl", 4: "land", 5: "hold", 6: "disarm", 7: "disarm"}
)
_GF_ACT = MappingProxyType({0: "none", 1: "warn", 2: "hold", 3: "rtl", 4: "disarm", 5: "land"})


class Autopilot:
    """One simulated PX4 multirotor. See the module docstring.

    Args:
        system_id: MAVLink system id (also written to MAV_SYS_ID).
        home_lat_deg, home_lon_deg, home_alt_amsl_m: home = where the vehicle stands.
        dynamics: "pointmass" or "jsbsim".
        params: PX4 parameter overrides (names from sim_harness.params).
        rng: seeded generator for sensor noise (default: seeded from system_id).
        wind_ned_m_s: steady wind (the air's velocity).
        gps_noise_m: the GPS's 1-sigma horizontal position noise (PX4 SITL --noise rtk: 0.02);
            the estimate the vehicle flies on carries the error PX4's EKF showed at that noise
            (`EST_*`: a bias held for the flight plus a 2 s Gauss-Markov part).
        max_substep_s: internal control/physics step; `step(dt)` is split into pieces no longer
            than this (PX4's position loop runs at 50-100 Hz).
        battery_endurance_s: flight time from full to empty (hover drain; 10 % of it on the
            ground while armed).
        accept_servo: accept MAV_CMD_DO_SET_SERVO (183) in missions and as a command, driving
            the output's raw PWM, like autopilots that support it. False (default): PX4, which
            rejects it (mission upload MAV_MISSION_UNSUPPORTED, command UNSUPPORTED).
        home_alt_reestimation_m: bound of the home-altitude re-estimation error during the
            first 120 s after take-off; items in a relative-altitude frame are flown relative to
            the drifting estimate (PX4 on stock-noise GPS: up to +-1.5 m; on RTK none). None:
            0 below 0.1 m of GPS noise, else min(1.5, 4 * gps_noise_m).
        gnss: a `sim_harness.gnss.GnssReceiver` (RTK fix and its position error, fed by
            GPS_RTCM_DATA); None: a plain GPS with a 3-D fix and only `gps_noise_m`.
    """

    def __init__(
        self,
        *,
        system_id: int,
        home_lat_deg: float,
        home_lon_deg: float,
        home_alt_amsl_m: float,
        dynamics: str = "pointmass",
        params: dict[str, float] | None = None,
        rng: np.random.Generator | None = None,
        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        gps_noise_m: float = 0.0,
        max_substep_s: float = 0.02,
        battery_endurance_s: float = 1200.0,
        home_alt_reestimation_m: float | None = None,
        accept_servo: bool = False,
        gnss=None,
    ) -> None:
        overrides = {"MAV_SYS_ID": float(system_id)}
        overrides.update(params or {})
        self.system_id = int(system_id)
        self._params = ParamTable(overrides)
        self._rng = rng if rng is not None else np.random.default_rng(system_id)
        self._ltp = LocalTangentPlane(home_lat_deg, home_lon_deg, home_alt_amsl_m)
        self.dynamics_name = dynamics
        self._dyn = make_dynamics(dynamics, wind_ned_m_s=tuple(float(w) for w in wind_ned_m_s))
        self._ctrl = PositionController()
        self._ctrl.configure(self._params.get)
        self._params_version = self._params.version
        self._events: list[AutopilotEvent] = []
        self._nav = Navigator(self._params, self._ltp, self._emit, self._mission_do)
        self._task = FlightTaskAuto(self._params)
        self._max_substep_s = float(max_substep_s)
        self._battery_endurance_s = float(battery_endurance_s)
        self._init_flight_state()
        self.gnss = gnss
        self._init_estimator(float(gps_noise_m), home_alt_reestimation_m)
        self.accept_servo = bool(accept_servo)
        self._outputs = ActuatorOutputs(self._params)
        self._light_dirty = True
        self._light_params_version = -1
        self._light_state: tuple[bool, dict[int, int]] = (False, {})
        self._mission_valid = True
        self._items: dict[int, list[SimMissionItem]] = {0: [], 1: [], 2: []}
        self._fence: list[tuple[str, object]] = []
        self._of_sp: tuple | None = None
        self._of_last_t: float | None = None
        self._gcs_last_t: float | None = None
        self._dl_lost = False
        self._bat_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency
        self._gf_breached = False
        self._gf_next_check = 0.0
        self._hold_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._yaw_sp = 0.0
        self._est = (0.0, 0.0, 0.0)
        self._active_key: object = None
        self._light_state = (self.light_on, self.light_pwm)

    def _init_flight_state(self) -> None:
        """On the ground, disarmed, full battery, GPS up, at t = 0 (construction)."""
        self._t = 0.0
        self._mode = PX4Mode.AUTO_LOITER
        self._armed = False
        self._landed = True
        self._landed_since: float | None = 0.0
        self._ground_contact_since: float | None = 0.0
        self._armed_at = 0.0
        self._took_off = False
        self._battery = 1.0
        self._battery_unknown = False
        self._gps_lost = False

    def _init_estimator(self, gps_noise_m: float, home_alt_reestimation_m: float | None) -> None:
        """The position estimate's error model (EST_*) and the home-altitude re-estimation."""
        self._gps_noise_m = gps_noise_m
        self._noise_tau_s = 2.0
        self._est_bias = self._draw_estimate_bias(gps_noise_m)
        if home_alt_reestimation_m is None:
            home_alt_reestimation_m = 0.0 if gps_noise_m < 0.1 else min(1.5, 4.0 * gps_noise_m)
        self._home_alt_bound_m = float(home_alt_reestimation_m)
        self._home_alt_err_m = 0.0
        self._takeoff_t: float | None = None
        self._noise = [0.0, 0.0, 0.0]
        self._noise_buf = np.empty(0)
        self._noise_i = 0

    # ================================================================== read-only state
    @property
    def t_s(self) -> float:
        """Virtual time since construction, seconds."""
        return self._t

    @property
    def mode(self) -> PX4Mode:
        return self._mode

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def in_air(self) -> bool:
        return not self._landed

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE: 1 on ground, 2 in air, 3 taking off, 4 landing."""
        if self._landed:
            return LANDED_ON_GROUND
        b = self._nav.behaviour
        if self._mode != PX4Mode.OFFBOARD and b == B_LAND:
            return LANDED_LANDING
        if self._mode != PX4Mode.OFFBOARD and (
            b == B_TAKEOFF or (b == B_MISSION and self._nav.in_mission_takeoff)
        ):
            return LANDED_TAKEOFF
        return LANDED_IN_AIR

    @property
    def pos_ned_m(self) -> np.ndarray:
        """Estimated position, NED metres from home."""
        return np.array(self._est)

    @property
    def true_pos_ned_m(self) -> np.ndarray:
        """True position of the simulated body, NED metres from home."""
        d = self._dyn
        return np.array((d.pn, d.pe, d.pd))

    @property
    def true_geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of the true position."""
        d = self._dyn
        lat, lon, _ = self._ltp.to_geodetic(d.pn, d.pe, d.pd)
        return lat, lon, self._ltp.alt0_amsl_m - d.pd

    @property
    def vel_ned_m_s(self) -> np.ndarray:
        d = self._dyn
        return np.array((d.vn, d.ve, d.vd))

    @property
    def lat_deg(self) -> float:
        return self._ltp.to_geodetic(*self._est)[0]

    @property
    def lon_deg(self) -> float:
        return self._ltp.to_geodetic(*self._est)[1]

    @property
    def alt_amsl_m(self) -> float:
        return self._ltp.alt0_amsl_m - self._est[2]

    @property
    def alt_rel_home_m(self) -> float:
        return -self._est[2]

    @property
    def roll_rad(self) -> float:
        return self._dyn.roll

    @property
    def pitch_rad(self) -> float:
        return self._dyn.pitch

    @property
    def yaw_rad(self) -> float:
        return self._dyn.yaw

    @property
    def rollspeed_rad_s(self) -> float:
        return self._dyn.rollspeed

    @property
    def pitchspeed_rad_s(self) -> float:
        return self._dyn.pitchspeed

    @property
    def yawspeed_rad_s(self) -> float:
        return self._dyn.yawspeed

    @property
    def heading_deg(self) -> float:
        """Yaw as a compass heading, [0, 360)."""
        return math.degrees(self._dyn.yaw) % 360.0

    @property
    def battery_remaining_frac(self) -> float:
        """The true charge (0..1), also while the vehicle reports it as unknown."""
        return self._battery

    @property
    def battery_remaining_known(self) -> bool:
        """False while the vehicle does not estimate its charge (`inject_battery_unknown`)."""
        return not self._battery_unknown

    @property
    def battery_voltage_v(self) -> float:
        p = self._params
        cells = p.get("BAT1_N_CELLS")
        v_cell = (
            p.get("BAT1_V_EMPTY")
            + (p.get("BAT1_V_CHARGED") - p.get("BAT1_V_EMPTY")) * self._battery
        )
        if self._armed and not self._landed:
            v_cell -= 0.1  # load sag
        return cells * v_cell

    @property
    def gps_fix_type(self) -> int:
        """GPS_FIX_TYPE: 0 when GPS is lost, else the receiver's (3 3-D, 5 RTK float, 6 RTK
        fixed; 3 without a `gnss` model)."""
        if self._gps_lost:
            return 0
        return self.gnss.fix_type if self.gnss is not None else 3

    @property
    def gps_satellites(self) -> int:
        return 0 if self._gps_lost else 16

    @property
    def gps_eph_m(self) -> float:
        """Horizontal position accuracy (1 sigma), metres."""
        if self._gps_lost:
            return 99.99
        if self.gnss is not None:
            return max(self.gnss.eph_m, self._gps_noise_m)
        return max(0.3, self._gps_noise_m)

    @property
    def home(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of home."""
        return (self._ltp.lat0_deg, self._ltp.lon0_deg, self._ltp.alt0_amsl_m)

    @property
    def sensors_healthy(self) -> bool:
        """Everything needed to arm and fly a position mode (GPS fix, estimator)."""
        return not self._gps_lost

    @property
    def mission_current_seq(self) -> int:
        return self._nav.current_seq

    @property
    def mission_finished(self) -> bool:
        return self._nav.finished

    @property
    def light_pwm(self) -> dict[int, int]:
        """Light output number -> the µs it puts out now: outputs whose PWM_MAIN_FUNCn is
        301..306 (actuator sets), and outputs driven by an accepted DO_SET_SERVO (a copy)."""
        return self._outputs.light_us(self._armed)

    @property
    def light_on(self) -> bool:
        """The light is on when a light output reads above 1500 µs (what the vehicle outputs)."""
        return self._outputs.light_on(self._armed)

    @property
    def outputs_us(self) -> list[int]:
        """The 16 MAIN outputs, µs (0 = disabled), as SERVO_OUTPUT_RAW reports them."""
        return self._outputs.outputs_us(self._armed)

    @property
    def actuator_sets(self) -> tuple[float, ...]:
        """Actuator sets 1..6 as last commanded by DO_SET_ACTUATOR (NaN: never)."""
        return self._outputs.actuator_sets

    @property
    def mission_valid(self) -> bool:
        """False when the stored mission failed PX4's feasibility check (it cannot start)."""
        return self._mission_valid

    @property
    def params(self) -> ParamTable:
        return self._params

    @property
    def setpoint_ned_m(self) -> tuple[float, float, float]:
        """The smoothed position setpoint of the auto modes (NED), for logs."""
        return self._task.smoother.pos

    # ================================================================== events
    def _emit(
        self, kind: str, seq: int | None = None, text: str = "", severity: int = SEV_INFO
    ) -> None:
        self._events.append(AutopilotEvent(kind, self._t, seq, text, severity))

    def _text(self, text: str, severity: int = SEV_INFO) -> None:
        self._emit("statustext", text=text, severity=severity)

    def _set_mode(self, mode: PX4Mode) -> None:
        if mode != self._mode:
            self._mode = mode
            self._emit("mode_changed", text=mode.name)

    # ================================================================== commands
    def arm(self, arm: bool, force: bool = False) -> int:
        """Arm / disarm. Arming needs a GPS fix and a battery above BAT_CRIT_THR (unless
        forced); disarming in the air is refused unless forced (PX4 then cuts the motors)."""
        if arm:
            if self._armed:
                return ACCEPTED
            if not force:
                if not self.sensors_healthy:
                    self._text("Arming denied: no GPS fix / position estimate", SEV_CRITICAL)
                    return TEMPORARILY_REJECTED
                if not self._battery_unknown and self._battery <= self._params.get("BAT_CRIT_THR"):
                    self._text("Arming denied: battery critically low", SEV_CRITICAL)
                    return TEMPORARILY_REJECTED
                if self._mode == PX4Mode.OFFBOARD and not self._offboard_signal_ok():
                    return TEMPORARILY_REJECTED
            self._do_arm()
            return ACCEPTED
        if not self._armed:
            return ACCEPTED
        if not self._landed and not force:
            self._text("Disarming denied: not landed", SEV_CRITICAL)
            return TEMPORARILY_REJECTED
        self._do_disarm("Disarmed by external command")
        return ACCEPTED

    def _do_arm(self) -> None:
        self._armed = True
        self._light_dirty = True
        self._armed_at = self._t
        self._took_off = False
        self._ctrl.reset()
        self._emit("armed")
        self._text("Armed by external command")
        pos = self._est
        if self._mode == PX4Mode.AUTO_MISSION and self._nav.items:
            self._nav.start_mission(self._nav.current_seq, pos, self._landed, self._t)
        elif self._mode == PX4Mode.AUTO_TAKEOFF:
            self._nav.takeoff(pos, -self._params.get("MIS_TAKEOFF_ALT"))
        elif self._mode in (PX4Mode.AUTO_LOITER, PX4Mode.AUTO_READY):
            self._nav.loiter_at(pos)

    def _do_disarm(self, why: str) -> None:
        self._armed = False
        self._light_dirty = True
        self._emit("disarmed")
        self._text(why)
        self._nav.idle()

    def takeoff(self, alt_rel_home_m: float | None = None) -> int:
        """AUTO.TAKEOFF to `alt_rel_home_m` (None -> MIS_TAKEOFF_ALT); needs to be armed."""
        if not self._armed:
            self._text("Takeoff denied: disarmed", SEV_CRITICAL)
            return TEMPORARILY_REJECTED
        if not self.sensors_healthy:
            return TEMPORARILY_REJECTED
        alt = (
            self._params.get("MIS_TAKEOFF_ALT") if alt_rel_home_m is None else float(alt_rel_home_m)
        )
        if not math.isfinite(alt) or alt <= 0.0:
            alt = self._params.get("MIS_TAKEOFF_ALT")
        self._set_mode(PX4Mode.AUTO_TAKEOFF)
        self._nav.takeoff(self._est, -alt)
        return ACCEPTED

    def land(self) -> int:
        """AUTO.LAND at the current position."""
        self._set_mode(PX4Mode.AUTO_LAND)
        if self._armed and not self._landed:
            self._nav.land(self._est)
        return ACCEPTED

    def return_to_launch(self) -> int:
        """AUTO.RTL (needs a position estimate)."""
        if not self.sensors_healthy:
            return TEMPORARILY_REJECTED
        self._set_mode(PX4Mode.AUTO_RTL)
        if self._armed and not self._landed:
            self._nav.rtl(self._est)
        return ACCEPTED

    def _stop_point(self) -> tuple[float, float, float]:
        """Where the vehicle can stop from its current velocity (PX4 braking point)."""
        p = self._params
        vn, ve = self._dyn.vn, self._dyn.ve
        sp = math.hypot(vn, ve)
        n, e, d = self._est
        if sp < 0.05:
            return (n, e, d)
        acc, jerk = p.get("MPC_ACC_HOR"), p.get("MPC_JERK_AUTO")
        # invert max_speed_from_distance: distance needed to stop from `sp`
        lo, hi = 0.0, 2.0 * sp * sp / acc + sp * acc / jerk + 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if max_speed_from_distance(jerk, acc, mid, 0.0) < sp:
                lo = mid
            else:
                hi = mid
        return (n + vn / sp * hi, e + ve / sp * hi, d)

    def hold(self) -> int:
        """AUTO.LOITER (HOLD) at the braking point from the current velocity."""
        if not self.sensors_healthy:
            return TEMPORARILY_REJECTED
        self._set_mode(PX4Mode.AUTO_LOITER)
        if self._armed and not self._landed:
            self._nav.loiter_at(self._stop_point())
        else:
            self._nav.idle()
        return ACCEPTED

    def set_mode(self, custom_main: int, custom_sub: int) -> int:
        """DO_SET_MODE / SET_MODE with PX4 custom modes."""
        mode = PX4Mode.from_custom(int(custom_main), int(custom_sub))
        if mode is None:
            return UNSUPPORTED
        if mode == self._mode:
            return ACCEPTED
        if mode in (PX4Mode.MANUAL, PX4Mode.ALTCTL, PX4Mode.POSCTL):
            self._text(
                f"Switching to {mode.name} is currently not available (no manual control)",
                SEV_CRITICAL,
            )
            return TEMPORARILY_REJECTED
        if mode == PX4Mode.AUTO_LOITER or mode == PX4Mode.AUTO_READY:
            return self.hold()
        if mode == PX4Mode.AUTO_TAKEOFF:
            return self.takeoff(None)
        if mode == PX4Mode.AUTO_LAND:
            return self.land()
        if mode == PX4Mode.AUTO_RTL:
            return self.return_to_launch()
        if mode == PX4Mode.AUTO_MISSION:
            if not self._mission_valid:  # PX4: the mode's requirements are not met
                self._text("Switching to Mission is currently not possible", SEV_CRITICAL)
                return TEMPORARILY_REJECTED
            return self.start_mission(self._nav.current_seq if not self._nav.finished else 0)
        if mode == PX4Mode.OFFBOARD:
            if not self._offboard_signal_ok():
                self._text("Switching to Offboard is currently not available", SEV_CRITICAL)
                return TEMPORARILY_REJECTED
            self._set_mode(PX4Mode.OFFBOARD)
            return ACCEPTED
        return UNSUPPORTED

    def start_mission(self, first_seq: int = 0) -> int:
        """MISSION_START: AUTO.MISSION from `first_seq` (on the ground: climb first). A mission
        that failed the feasibility check is DENIED, as PX4's commander does."""
        if not self._mission_valid:
            self._text("Mission start denied! No valid mission", SEV_CRITICAL)
            return DENIED
        if not self._nav.items:
            self._text("Mission start denied: no valid mission", SEV_CRITICAL)
            return DENIED
        if not (0 <= first_seq < len(self._nav.items)):
            return DENIED
        if not self.sensors_healthy:
            return TEMPORARILY_REJECTED
        self._set_mode(PX4Mode.AUTO_MISSION)
        if self._armed:
            self._nav.start_mission(first_seq, self._est, self._landed, self._t)
        else:
            self._nav.set_current(first_seq, self._est, self._t)
        return ACCEPTED

    def set_mission_current(self, seq: int) -> int:
        """DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT."""
        if not (0 <= seq < len(self._nav.items)):
            return DENIED
        self._nav.set_current(seq, self._est, self._t)
        return ACCEPTED

    def reposition(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float, speed_m_s: float | None = None
    ) -> int:
        """DO_REPOSITION: fly to the point and hold there (AUTO.LOITER). NaN lat/lon keeps the
        current horizontal position, NaN altitude the current altitude."""
        if not self._armed or self._landed:
            return TEMPORARILY_REJECTED
        if not self.sensors_healthy:
            return TEMPORARILY_REJECTED
        n, e, d = self._est
        if math.isfinite(lat_deg) and math.isfinite(lon_deg):
            alt = alt_amsl_m if math.isfinite(alt_amsl_m) else self.alt_amsl_m
            n, e, d = self._ltp.to_ned(lat_deg, lon_deg, alt)
        elif math.isfinite(alt_amsl_m):
            d = self._ltp.alt0_amsl_m - alt_amsl_m
        self._set_mode(PX4Mode.AUTO_LOITER)
        self._nav.goto((n, e, d), speed_m_s, self._est)
        return ACCEPTED

    def change_speed(self, speed_m_s: float) -> int:
        """DO_CHANGE_SPEED: horizontal cruise speed of the auto modes (vertical unchanged)."""
        if not math.isfinite(speed_m_s):
            return DENIED
        self._nav.cruise_speed_m_s = float(speed_m_s) if speed_m_s > 0 else None
        tr = self._nav.triplet
        if tr is not None:
            self._nav.triplet = replace(tr, cruise_speed_m_s=self._nav.cruise_speed_m_s)
        return ACCEPTED

    def set_servo(self, servo: int, pwm: int) -> int:
        """DO_SET_SERVO (servo 1..16, pwm µs): UNSUPPORTED, as on PX4, unless the vehicle was
        built with `accept_servo=True`; then the output puts out that PWM."""
        if not self.accept_servo:
            return UNSUPPORTED
        if not (1 <= int(servo) <= 16) or not (0 <= int(pwm) <= 3000):
            return DENIED
        self._outputs.set_servo(int(servo), int(pwm))
        self._light_dirty = True
        return ACCEPTED

    def set_actuator(self, values: list[float], index: float = 0.0) -> int:
        """DO_SET_ACTUATOR: param1..6 = actuator sets 1..6 (−1..+1, NaN unchanged), `index`
        (param7) 0. Accepted as PX4 does, also when no output has an actuator-set function
        (then no output changes)."""
        if self._outputs.set_actuator(values, index):
            self._light_dirty = True
        return ACCEPTED

    def _check_light(self) -> None:
        """Emit "light_changed" when a light output's value or the light state changed."""
        self._light_dirty = False
        now = (self.light_on, self.light_pwm)
        if now != self._light_state:
            self._light_state = now
            first = min(now[1]) if now[1] else None
            self._emit("light_changed", seq=first, text="on" if now[0] else "off")

    def _mission_do(self, it: SimMissionItem) -> None:
        if it.command == mi.DO_SET_SERVO and self.accept_servo:
            if 1 <= int(it.param1) <= 16:
                self.set_servo(int(it.param1), int(it.param2))
        elif it.command == mi.DO_SET_ACTUATOR:
            # PX4 stores a MISSION_ITEM_INT's x / y as param5 / param6 (so sets 5 and 6 get the
            # integers 0 unless given) and z as param7 (the index)
            self.set_actuator(
                [it.param1, it.param2, it.param3, it.param4, float(it.x), float(it.y)], it.z
            )

    # ================================================================== mission storage
    def check_item(self, mission_type: int, item: SimMissionItem) -> int:
        """PX4's check of one item as it arrives (MAV_MISSION_RESULT): 3 UNSUPPORTED for a
        command PX4's mission protocol does not take (DO_SET_SERVO unless `accept_servo`)."""
        return mi.check_item(mission_type, item, accept_servo=self.accept_servo)

    def validate_items(self, mission_type: int, items: list[SimMissionItem]) -> int:
        """MAV_MISSION_RESULT for an upload: 0 accepted, 4 NO_SPACE above 10000 items,
        3 UNSUPPORTED for commands PX4 does not run, 2 UNSUPPORTED_FRAME, 13 bad sequence."""
        return mi.validate(mission_type, items, accept_servo=self.accept_servo)

    def set_items(self, mission_type: int, items: list[SimMissionItem]) -> int:
        """Store an uploaded list (after validation). A new mission resets the current item."""
        res = self.validate_items(mission_type, items)
        if res != mi.MISSION_ACCEPTED:
            return res
        self._items[mission_type] = list(items)
        if mission_type == mi.MISSION_TYPE_MISSION:
            self._check_feasibility(items)
            self._nav.set_mission(items if self._mission_valid else [])
            if self._mode == PX4Mode.AUTO_MISSION and self._armed and not self._landed:
                self._nav.start_mission(0, self._est, False, self._t)
        elif mission_type == mi.MISSION_TYPE_FENCE:
            self._fence = self._build_fence(items)
        return mi.MISSION_ACCEPTED

    def _check_feasibility(self, items: list[SimMissionItem]) -> None:
        """PX4's multicopter feasibility check of a stored mission (navigator): an item it
        cannot fly makes the whole mission invalid; it uploads, but cannot start."""
        self._mission_valid = True
        for i, it in enumerate(items):
            if it.command in mi.FEASIBILITY_REJECTED:
                self._mission_valid = False
                self._text(f"Mission rejected: item {i + 1}: unsupported cmd: {it.command}",
                           SEV_CRITICAL)
                return

    def get_items(self, mission_type: int) -> list[SimMissionItem]:
        return list(self._items.get(mission_type, []))

    def clear_items(self, mission_type: int) -> int:
        types = (0, 1, 2) if mission_type == mi.MISSION_TYPE_ALL else (mission_type,)
        for mt in types:
            if mt not in self._items:
                return mi.MISSION_UNSUPPORTED
            self._items[mt] = []
            if mt == mi.MISSION_TYPE_MISSION:
                self._nav.set_mission([])
                self._mission_valid = True
            elif mt == mi.MISSION_TYPE_FENCE:
                self._fence = []
        return mi.MISSION_ACCEPTED

    def _build_fence(self, items: list[SimMissionItem]) -> list[tuple[str, object]]:
        fence: list[tuple[str, object]] = []
        i = 0
        while i < len(items):
            it = items[i]
            n, e, _ = self._ltp.to_ned(it.lat_deg, it.lon_deg, self._ltp.alt0_amsl_m)
            if it.command in (mi.NAV_FENCE_CIRCLE_INCLUSION, mi.NAV_FENCE_CIRCLE_EXCLUSION):
                kind = "circle_in" if it.command == mi.NAV_FENCE_CIRCLE_INCLUSION else "circle_out"
                fence.append((kind, (n, e, float(it.param1))))
                i += 1
            else:
                count = int(it.param1)
                verts = []
                for v in items[i : i + count]:
                    vn, ve, _ = self._ltp.to_ned(v.lat_deg, v.lon_deg, self._ltp.alt0_amsl_m)
                    verts.append((vn, ve))
                kind = (
                    "poly_in" if it.command == mi.NAV_FENCE_POLYGON_VERTEX_INCLUSION else "poly_out"
                )
                fence.append((kind, verts))
                i += max(count, 1)
        return fence

    # ================================================================== offboard, links, faults
    def offboard_setpoint(
        self, pos_ned_m=None, vel_ned_m_s=None, acc_ned_m_s2=None, yaw_rad: float | None = None
    ) -> None:
        """Latest offboard setpoint (NED from home). Each argument is a 3-sequence or None;
        NaN components are "not controlled" (MAVLink type_mask). Records the arrival time."""

        def conv(v) -> tuple:
            if v is None:
                return (None, None, None)
            return tuple(None if (c is None or not math.isfinite(c)) else float(c) for c in v)

        yaw = None if yaw_rad is None or not math.isfinite(yaw_rad) else float(yaw_rad)
        self._of_sp = ControlSetpoint(conv(pos_ned_m), conv(vel_ned_m_s), conv(acc_ned_m_s2), yaw)
        self._of_last_t = self._t

    def _offboard_signal_ok(self) -> bool:
        return self._of_last_t is not None and (
            self._t - self._of_last_t <= max(self._params.get("COM_OF_LOSS_T"), 0.5)
        )

    def gcs_heartbeat(self) -> None:
        """A GCS heartbeat arrived (data-link-loss failsafe uses COM_DL_LOSS_T / NAV_DLL_ACT)."""
        self._gcs_last_t = self._t
        if self._dl_lost:
            self._dl_lost = False
            self._text("Data link regained", SEV_INFO)

    def inject_gps_loss(self, lost: bool) -> None:
        """GPS (and with it the position estimate) lost / restored."""
        if lost and not self._gps_lost:
            self._text("GPS lost: no position estimate", SEV_CRITICAL)
        self._gps_lost = bool(lost)

    def inject_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        """Change the steady wind (the air's velocity, NED m/s) from now on, e.g. a gust."""
        self._dyn.set_wind(tuple(float(w) for w in wind_ned_m_s))

    def inject_battery(self, remaining_frac: float) -> None:
        """Set the remaining battery fraction (0..1); failsafes follow from BAT_*_THR."""
        self._battery = min(max(float(remaining_frac), 0.0), 1.0)

    def inject_battery_unknown(self, unknown: bool) -> None:
        """The vehicle stops / resumes estimating its charge, as an airframe without a
        calibrated battery monitor: it reports the charge (and current) as unknown, keeps
        reporting the voltage, arms, and takes no charge-based arming check or low-battery
        failsafe (it cannot know the charge). The true charge still drains."""
        self._battery_unknown = bool(unknown)

    # ================================================================== failsafes
    def _failsafe(self, reason: str, action: str) -> None:
        """Apply a failsafe action: hold / rtl / land / descend / disarm / warn / none."""
        if action in ("none",):
            return
        self._emit("failsafe", text=f"{reason}: {action}", severity=SEV_CRITICAL)
        self._text(f"Failsafe activated: {reason}, {action}", SEV_CRITICAL)
        if action == "warn" or not self._armed:
            return
        if action == "hold":
            if self.sensors_healthy:
                self.hold()
            else:
                action = "land"
        if action == "rtl" and self.return_to_launch() != ACCEPTED:
            action = "land"
        if action == "land":
            self.land()
        elif action == "disarm":
            self._do_disarm("Disarmed by failsafe (termination)")

    def _check_failsafes(self) -> None:
        p = self._params
        t = self._t
        flying = self._armed and not self._landed
        # data link
        last_hb = self._gcs_last_t
        dl_timeout = last_hb is not None and t - last_hb > p.get("COM_DL_LOSS_T")
        if dl_timeout and not self._dl_lost:
            self._dl_lost = True
            self._text("Data link lost", SEV_CRITICAL)
            if flying:
                self._failsafe("data link lost", _DLL_ACT.get(int(p.get("NAV_DLL_ACT")), "none"))
        # offboard signal
        if self._mode == PX4Mode.OFFBOARD and self._armed and not self._offboard_signal_ok():
            act = _OBL_ACT.get(int(p.get("COM_OBL_RC_ACT")), "hold")
            if not flying and act != "disarm":
                self._set_mode(PX4Mode.AUTO_LOITER)
                self._nav.idle()
                self._text("Offboard signal lost", SEV_CRITICAL)
            else:
                self._failsafe("offboard signal lost", act)
            if self._mode == PX4Mode.OFFBOARD:  # nothing else took over
                self._set_mode(PX4Mode.AUTO_LOITER)
                self._nav.loiter_at(self._stop_point())
        # battery
        level = 0
        if self._battery_unknown:
            pass  # no charge estimate: no charge-based failsafe
        elif self._battery <= p.get("BAT_EMERGEN_THR"):
            level = 3
        elif self._battery <= p.get("BAT_CRIT_THR"):
            level = 2
        elif self._battery <= p.get("BAT_LOW_THR"):
            level = 1
        if level > self._bat_level:
            self._bat_level = level
            act_p = int(p.get("COM_LOW_BAT_ACT"))
            name = {1: "low", 2: "critical", 3: "emergency"}[level]
            action = "warn"
            if level == 2 and act_p in (1, 3):
                action = "rtl"
            elif (level == 2 and act_p == 2) or (level == 3 and act_p != 0):
                action = "land"
            if flying and action != "warn":
                self._failsafe(f"battery {name}", action)
            else:
                self._text(f"Battery {name}: {self._battery * 100:.0f} % remaining", SEV_WARNING)
        elif level < self._bat_level:
            self._bat_level = level
        # GPS: no position -> descend (land without horizontal control)
        if self._gps_lost and flying and self._mode != PX4Mode.AUTO_LAND:
            self._failsafe("no position estimate", "land")
        # geofence (5 Hz)
        if t >= self._gf_next_check:
            self._gf_next_check = t + 0.2
            breach = self._fence_breached()
            if breach and not self._gf_breached and flying:
                self._text("Geofence breached", SEV_CRITICAL)
                self._failsafe("geofence breached", _GF_ACT.get(int(p.get("GF_ACTION")), "hold"))
            self._gf_breached = breach

    def _fence_breached(self) -> bool:
        p = self._params
        n, e, d = self._est
        hmax, vmax = p.get("GF_MAX_HOR_DIST"), p.get("GF_MAX_VER_DIST")
        if hmax > 0.0 and math.hypot(n, e) > hmax:
            return True
        if vmax > 0.0 and -d > vmax:
            return True
        for kind, geom in self._fence:
            if kind in ("circle_in", "circle_out"):
                cn, ce, r = geom  # type: ignore[misc]
                inside = math.hypot(n - cn, e - ce) <= r
            else:
                inside = _point_in_polygon(n, e, geom)  # type: ignore[arg-type]
            if kind.endswith("_in") and not inside:
                return True
            if kind.endswith("_out") and inside:
                return True
        return False

    # ================================================================== simulation
    def step(self, dt_s: float) -> list[AutopilotEvent]:
        """Advance the vehicle by `dt_s` seconds of virtual time; returns the events."""
        if dt_s < 0.0 or not math.isfinite(dt_s):
            raise SimConfigError(f"step dt_s must be finite and >= 0, got {dt_s}")
        n = max(1, math.ceil(dt_s / self._max_substep_s - 1e-9))
        h = dt_s / n
        for _ in range(n):
            self._tick(h)
        if self.gnss is not None:
            self.gnss.step(self._t, dt_s)
        ev, self._events = self._events, []
        return ev

    def _next_noise(self) -> float:
        if self._noise_i >= self._noise_buf.size:
            self._noise_buf = self._rng.standard_normal(_NOISE_BATCH * 3)
            self._noise_i = 0
        v = float(self._noise_buf[self._noise_i])
        self._noise_i += 1
        return v

    def _draw_estimate_bias(self, gps_noise_m: float) -> tuple[float, float, float]:
        """The estimate's bias for this flight (NED m, see EST_BIAS_*): zero without noise."""
        if gps_noise_m <= 0.0:
            return (0.0, 0.0, 0.0)
        az = float(self._rng.uniform(0.0, 2.0 * math.pi))
        up = 1.0 if self._rng.uniform() < 0.5 else -1.0
        b_h, b_v = EST_BIAS_H_PER_GPS * gps_noise_m, EST_BIAS_V_PER_GPS * gps_noise_m
        return (b_h * math.cos(az), b_h * math.sin(az), up * b_v)

    def _update_estimate(self, h: float) -> None:
        d = self._dyn
        if self._gps_noise_m > 0.0 and not self._gps_lost:
            tau = self._noise_tau_s
            a = math.exp(-h / tau)
            b = math.sqrt(max(1.0 - a * a, 0.0))
            s = EST_NOISE_PER_GPS * self._gps_noise_m
            nz, bias = self._noise, self._est_bias
            nz[0] = a * nz[0] + b * s * self._next_noise()
            nz[1] = a * nz[1] + b * s * self._next_noise()
            nz[2] = a * nz[2] + b * 1.5 * s * self._next_noise()
            self._est = (d.pn + nz[0] + bias[0], d.pe + nz[1] + bias[1], d.pd + nz[2] + bias[2])
        else:
            self._est = (d.pn, d.pe, d.pd)
        if self.gnss is not None and not self._gps_lost:
            en, ee, ed = self.gnss.error_ned_m
            self._est = (self._est[0] + en, self._est[1] + ee, self._est[2] + ed)

    def _update_home_alt_estimate(self, h: float) -> None:
        """Random walk of the home-altitude estimate for 120 s after take-off, then frozen."""
        if self._home_alt_bound_m <= 0.0 or self._takeoff_t is None:
            return
        if self._t - self._takeoff_t > 120.0:
            return
        b = self._home_alt_bound_m
        tau = 30.0
        a = math.exp(-h / tau)
        step = math.sqrt(max(1.0 - a * a, 0.0)) * 0.5 * b * self._next_noise()
        self._home_alt_err_m = min(max(a * self._home_alt_err_m + step, -b), b)
        self._nav.home_alt_error_m = self._home_alt_err_m

    def _tick(self, h: float) -> None:
        self._t += h
        if self._params.version != self._params_version:
            self._params_version = self._params.version
            self._ctrl.configure(self._params.get)
        self._update_estimate(h)
        self._update_home_alt_estimate(h)
        self._check_failsafes()
        if self._armed and self._mode != PX4Mode.OFFBOARD:
            self._nav.update(self._t, self._est)
        self._handle_nav_requests()
        d = self._dyn
        pos = self._est
        vel = (d.vn, d.ve, d.vd)
        thrust = (0.0, 0.0, 0.0)
        motors = self._armed
        if self._armed:
            sp = self._setpoint(h, pos, vel)
            if sp is None:  # idle on the ground
                thrust = (0.0, 0.0, -0.1 * G_M_S2)
                self._ctrl.reset()
            else:
                if sp.yaw_rad is not None:
                    self._yaw_sp = sp.yaw_rad
                thrust = self._ctrl.update(h, pos, vel, sp)
        d.step(h, thrust, self._yaw_sp, motors)
        self._land_detector()
        self._drain_battery(h)
        if self._light_dirty or self._params.version != self._light_params_version:
            self._light_params_version = self._params.version
            self._check_light()

    def _handle_nav_requests(self) -> None:
        req = self._nav.requested
        if req is None:
            return
        self._nav.requested = None
        if req == "mission_done" or req == "loiter":
            self._set_mode(PX4Mode.AUTO_LOITER)
        elif req == "rtl":
            self._set_mode(PX4Mode.AUTO_RTL)
            self._nav.rtl(self._est)
        elif req == "mission_land":
            pass  # PX4 lands inside AUTO.MISSION

    def _setpoint(self, h: float, pos, vel) -> ControlSetpoint | None:
        """The controller setpoint for this tick, None to idle on the ground."""
        if self._landed and self._t - self._armed_at < self._params.get("COM_SPOOLUP_TIME"):
            self._active_key = None
            return None  # motors spool up at idle after arming before any take-off
        if self._gps_lost:
            # no position: level attitude, descend
            vz = self._params.get("MPC_LAND_SPEED")
            self._active_key = None
            if self._landed:
                return None
            return ControlSetpoint((None, None, None), (None, None, vz), (0.0, 0.0, None), None)
        if self._mode == PX4Mode.OFFBOARD:
            self._active_key = "offboard"
            sp = self._of_sp
            if sp is None:
                return None
            if self._landed:
                wants_up = (
                    (sp.pos_ned_m[2] is not None and sp.pos_ned_m[2] < pos[2] - 0.3)
                    or (sp.vel_ned_m_s[2] is not None and sp.vel_ned_m_s[2] < -0.3)
                    or (sp.acc_ned_m_s2[2] is not None and sp.acc_ned_m_s2[2] < -0.5)
                )
                if not wants_up:
                    return None
            return sp
        tr = self._nav.triplet
        if tr is None:
            if self._landed:
                self._active_key = None
                return None
            self._nav.loiter_at(self._stop_point())
            tr = self._nav.triplet
        # One auto flight task for mission, hold, takeoff, land and RTL (as PX4's FlightTaskAuto):
        # its trajectory continues across those switches; it restarts from the vehicle's state
        # only when entered from offboard, from the ground or after GPS loss.
        if self._active_key != "auto":
            self._active_key = "auto"
            self._task.activate(pos, vel)
        sp = self._task.update(h, pos, vel, tr)
        if self._landed and not self._task.want_takeoff:
            self._active_key = None
            return None
        return sp

    def _land_detector(self) -> None:
        d = self._dyn
        t = self._t
        if d.on_ground:
            if self._ground_contact_since is None:
                self._ground_contact_since = t
        else:
            self._ground_contact_since = None
        if self._landed:
            if not d.on_ground and -d.pd > 0.1:
                self._landed = False
                self._landed_since = None
                self._took_off = True
                if self._takeoff_t is None:
                    self._takeoff_t = t
                self._text("Takeoff detected")
        elif self._ground_contact_since is not None and t - self._ground_contact_since >= 0.5:
            self._landed = True
            self._landed_since = t
            self._text("Landing detected")
            self._emit("landed")
            if self._nav.behaviour in (B_LAND, B_RTL):
                self._nav.idle()
        if self._armed and self._landed:
            p = self._params
            t_land = p.get("COM_DISARM_LAND")
            if (
                self._took_off
                and t_land > 0
                and self._landed_since is not None
                and (t - self._landed_since >= t_land)
            ):
                self._do_disarm("Disarmed by landing")
            elif (
                not self._took_off
                and p.get("COM_DISARM_PRFLT") > 0
                and (t - self._armed_at >= p.get("COM_DISARM_PRFLT"))
                and not self._task.want_takeoff
            ):
                self._do_disarm("Disarmed by auto preflight disarming")

    def _drain_battery(self, h: float) -> None:
        if not self._armed:
            return
        rate = 1.0 / self._battery_endurance_s
        if self._landed:
            rate *= 0.1
        self._battery = max(0.0, self._battery - rate * h)


def _point_in_polygon(n: float, e: float, verts: list[tuple[float, float]]) -> bool:
    inside = False
    k = len(verts)
    for i in range(k):
        n1, e1 = verts[i]
        n2, e2 = verts[(i + 1) % k]
        if (e1 > e) != (e2 > e):
            n_at = n1 + (e - e1) / (e2 - e1) * (n2 - n1)
            if n < n_at:
                inside = not inside
    return inside
