"""PlanConfig: every knob of the single-vehicle pipeline, in one frozen dataclass.

Defaults are chosen for light painting on PX4 multirotors (see DESIGN.md, "How PX4 follows a
painted stroke"); each field names its unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from mission.errors import PlanError
from mission.model import GeoPoint

#: MAV_FRAME_GLOBAL_INT: `z` is altitude above mean sea level.
FRAME_GLOBAL_INT = 5
#: MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: `z` is altitude above home.
FRAME_GLOBAL_RELATIVE_ALT_INT = 6

END_ACTIONS = ("land", "rtl", "hold")
PX4_DEFAULT_HOME = GeoPoint(47.397742, 8.545594, 488.0)


#: How the light is switched: PX4's actuator set (default) or a servo command.
LIGHT_COMMANDS = ("actuator", "servo")


@dataclass(frozen=True)
class LightConfig:
    """How the light is switched, and which vehicle output drives the LED controller.

    command: "actuator" (default) — `MAV_CMD_DO_SET_ACTUATOR` (187), PX4's way to drive a
        payload: param `actuator_set` carries +1 (on) / −1 (off), the other params are NaN
        (unchanged). The output `output` must have the function "Peripheral via Actuator Set n"
        (PX4 `PWM_MAIN_FUNC<output>` = 300 + n): `dronepaint fly` checks and sets it before arming.
        "servo" — `MAV_CMD_DO_SET_SERVO` (183) with param1 = output, param2 = PWM, only for
        autopilots that accept it: PX4's mission protocol rejects 183 (MAV_MISSION_UNSUPPORTED).
    actuator_set: 1..6, the DO_SET_ACTUATOR parameter of the on/off light.
    output: the autopilot output (1..16) wired to the LED controller: the output whose reported
        value (SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS) confirms the light, and the servo number
        of the "servo" command.
    pwm_on_us / pwm_off_us: "servo" command PWM for on / off; the reported output reads on above
        their midpoint (PX4 maps actuator set +1 → 2000 µs, −1 → 1000 µs, so 1500 for both).
    rgb_sets: optional three actuator sets (red, green, blue), e.g. (2, 3, 4): pen-down sets each
        to −1..+1 from the stroke colour 0..255, pen-up to −1. With "servo", the three servo
        numbers, driven pwm_off_us..pwm_on_us.
    """

    command: str = "actuator"
    actuator_set: int = 1
    output: int = 9
    pwm_on_us: int = 1900
    pwm_off_us: int = 1100
    rgb_sets: tuple[int, int, int] | None = None

    def __post_init__(self) -> None:
        if self.command not in LIGHT_COMMANDS:
            raise PlanError(f"LightConfig.command must be one of {LIGHT_COMMANDS}, got "
                            f"{self.command!r}")
        if not 1 <= self.output <= 16:
            raise PlanError(f"LightConfig.output must be an output number 1..16, got "
                            f"{self.output!r}")
        sets = (self.actuator_set, *(self.rgb_sets or ()))
        if self.command == "actuator" and not all(1 <= s <= 6 for s in sets):
            raise PlanError(f"LightConfig: actuator sets must be 1..6, got {sets!r}")
        if self.command == "servo" and not all(1 <= s <= 16 for s in (self.rgb_sets or ())):
            raise PlanError(f"LightConfig.rgb_sets: servo numbers must be 1..16, got "
                            f"{self.rgb_sets!r}")
        if not 800 <= self.pwm_off_us < self.pwm_on_us <= 2200:
            raise PlanError(f"LightConfig: PWM must satisfy 800 <= off < on <= 2200 µs, got "
                            f"off {self.pwm_off_us!r}, on {self.pwm_on_us!r}")

    @property
    def px4_output_function(self) -> int:
        """PX4's PWM_MAIN_FUNCn value for the light output: 300 + actuator set (301..306)."""
        return 300 + self.actuator_set

    @property
    def on_above_us(self) -> float:
        """A reported output above this many µs means the light is on."""
        if self.command == "actuator":
            return 1500.0
        return 0.5 * (self.pwm_on_us + self.pwm_off_us)

    def to_json(self) -> dict:
        return {"command": self.command, "actuator_set": self.actuator_set,
                "output": self.output, "pwm_on_us": self.pwm_on_us,
                "pwm_off_us": self.pwm_off_us,
                "rgb_sets": list(self.rgb_sets) if self.rgb_sets else None}

    @classmethod
    def from_json(cls, d: dict) -> LightConfig:
        """The inverse of to_json; PlanError naming the field when it does not fit."""
        try:
            rgb = d.get("rgb_sets")
            return cls(command=str(d.get("command", "actuator")),
                       actuator_set=int(d.get("actuator_set", 1)), output=int(d.get("output", 9)),
                       pwm_on_us=int(d.get("pwm_on_us", 1900)),
                       pwm_off_us=int(d.get("pwm_off_us", 1100)),
                       rgb_sets=tuple(int(v) for v in rgb) if rgb else None)
        except (TypeError, ValueError, AttributeError) as exc:
            raise PlanError(f"light settings {d!r}: {exc}") from None


@dataclass(frozen=True)
class Geofence:
    """An inclusion polygon (lat, lon degrees, at least 3 vertices) and altitude limits.

    Altitudes are metres relative to home, as PX4's GF_MAX_VER_DIST is.
    """

    polygon_latlon_deg: tuple[tuple[float, float], ...]
    min_alt_rel_home_m: float = 0.0
    max_alt_rel_home_m: float = 120.0


@dataclass(frozen=True)
class SafetyLimits:
    """Limits every plan must meet before anything is written or sent."""

    max_speed_m_s: float = 5.0
    max_acc_m_s2: float = 3.0
    max_items: int = 10000
    max_distance_from_home_m: float = 500.0
    min_alt_rel_home_m: float = 1.0
    # Battery margin (`mission.safety.check_battery`): the whole flight (take-off climb, transit,
    # painting, landing / RTL) must fit in endurance_s * (charge - battery_reserve_frac).
    # 900 s: a typical light-painting quad's hover time at full charge (conservative for an
    # X500-class frame); 0.25 of full charge left at touchdown (PX4 warns at 0.15, BAT_LOW_THR).
    endurance_s: float = 900.0
    battery_reserve_frac: float = 0.25
    # PX4 defaults the flight-time estimate uses: MPC_TKO_SPEED, MPC_LAND_SPEED, RTL_RETURN_ALT.
    climb_speed_m_s: float = 1.5
    descent_speed_m_s: float = 0.7
    rtl_return_alt_m: float = 60.0

    def __post_init__(self) -> None:
        for name in ("endurance_s", "climb_speed_m_s", "descent_speed_m_s"):
            v = getattr(self, name)
            if not (v > 0 and v < float("inf")):
                raise PlanError(f"SafetyLimits.{name} must be a positive finite number, got {v!r}")
        if not 0.0 <= self.battery_reserve_frac < 1.0:
            raise PlanError(f"SafetyLimits.battery_reserve_frac must be in [0, 1), got "
                            f"{self.battery_reserve_frac!r}")


@dataclass(frozen=True)
class PlanConfig:
    """Where and how a drawing is flown.

    origin: geodetic origin of local ENU (0, 0, 0); the canvas's bottom-centre lies straight
        above it at `base_alt_m`. Home defaults to the origin.
    heading_deg: compass direction (clockwise from north) the drawing faces, i.e. where its
        audience stands. 180: the audience is south looking north, canvas x runs east.
    canvas_width_m: width of the image on the canvas; height follows the image aspect ratio.
    base_alt_m: ENU up of the canvas bottom edge, metres above the origin.
    speed_m_s: cruise speed along strokes; transition_speed_m_s: pen-up moves (None = same).
    spacing_m: resampling spacing of the trajectory (equidistant along arc length).
    jitter_step_m: pen dead-band before resampling: canvas points closer than this to the
        previous kept one are dropped (tracking noise while the hand is nearly still).
    max_acc_m_s2: acceleration the timing may use (along path and lateral, combined).
    smoothing_alpha / smoothing_beta: g-h (alpha-beta) gains; alpha 0.7 as in the paper, beta by
        default the Benedict-Bordner value alpha^2 / (2 - alpha).
    depth_range_m: hand-to-camera distance range (near, far) mapped onto the canvas normal;
    depth_span_m: extent along the canvas normal; near hand → away from the audience (−z).
    acceptance_radius_m: per-waypoint param2 (PX4's default is metres; 0.3 m suits painting).
    max_deviation_m: allowed distance between the trajectory and the waypoint polyline.
    corner_angle_deg: turns sharper than this are corners and always get a waypoint.
    altitude_frame: FRAME_GLOBAL_INT (5, AMSL, default) or FRAME_GLOBAL_RELATIVE_ALT_INT (6).
        AMSL is the default because PX4 re-estimates the home altitude during the first ~120 s
        after take-off on noisy GPS, which shifts every relative-altitude waypoint by up to
        ±1.5 m (measured, DESIGN.md); absolute altitudes stay put. Relative frame remains
        available for fields where the AMSL of the origin is not known accurately.
    takeoff: start with NAV_TAKEOFF at home to the first waypoint's altitude.
    end_action: "land" (NAV_LAND at the last point), "rtl" (RETURN_TO_LAUNCH) or "hold".
    pen_hold_s: hold time (param1) at each stroke's first waypoint before painting.
    corner_hold_s: hold (param1) at every interior corner and pen change, so PX4 stops there
        instead of flying through at its corner speed (`mission.simplify.with_corner_holds`);
        0 flies through.
    """

    origin: GeoPoint
    home: GeoPoint | None = None
    heading_deg: float = 180.0
    canvas_width_m: float = 6.0
    base_alt_m: float = 5.0
    speed_m_s: float = 1.0
    transition_speed_m_s: float | None = None
    spacing_m: float = 0.05
    jitter_step_m: float = 0.03
    max_acc_m_s2: float = 1.5
    smoothing_alpha: float = 0.7
    smoothing_beta: float | None = None
    depth_range_m: tuple[float, float] = (0.3, 0.8)
    depth_span_m: float = 1.0
    acceptance_radius_m: float = 0.3
    max_deviation_m: float = 0.05
    max_simplify_deviation_m: float = 0.5
    corner_angle_deg: float = 30.0
    altitude_frame: int = FRAME_GLOBAL_INT
    takeoff: bool = True
    end_action: str = "land"
    pen_hold_s: float = 0.0
    corner_hold_s: float = 0.1
    light: LightConfig = field(default_factory=LightConfig)
    geofence: Geofence | None = None
    limits: SafetyLimits = field(default_factory=SafetyLimits)

    def __post_init__(self) -> None:
        positive = ("canvas_width_m", "speed_m_s", "spacing_m", "max_acc_m_s2",
                    "acceptance_radius_m", "max_deviation_m")
        for name in positive:
            v = getattr(self, name)
            if not (v > 0 and v < float("inf")):
                raise PlanError(f"PlanConfig.{name} must be a positive finite number, got {v!r}")
        if self.transition_speed_m_s is not None and not self.transition_speed_m_s > 0:
            raise PlanError(f"PlanConfig.transition_speed_m_s must be > 0, got "
                            f"{self.transition_speed_m_s!r}")
        if not 0 < self.smoothing_alpha <= 1:
            raise PlanError(f"PlanConfig.smoothing_alpha must be in (0, 1], got "
                            f"{self.smoothing_alpha!r}")
        if self.altitude_frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT):
            raise PlanError(f"PlanConfig.altitude_frame must be 5 (AMSL) or 6 (relative), got "
                            f"{self.altitude_frame!r}")
        if self.end_action not in END_ACTIONS:
            raise PlanError(f"PlanConfig.end_action must be one of {END_ACTIONS}, got "
                            f"{self.end_action!r}")
        near, far = self.depth_range_m
        if not far > near:
            raise PlanError(f"PlanConfig.depth_range_m must be (near, far) with far > near, got "
                            f"{self.depth_range_m!r}")

    @property
    def home_point(self) -> GeoPoint:
        return self.home if self.home is not None else self.origin

    @property
    def beta(self) -> float:
        a = self.smoothing_alpha
        return self.smoothing_beta if self.smoothing_beta is not None else a * a / (2.0 - a)

    @property
    def pen_up_speed_m_s(self) -> float:
        return self.transition_speed_m_s or self.speed_m_s

    def with_(self, **changes) -> PlanConfig:
        """A copy with some fields changed (dataclasses.replace)."""
        return replace(self, **changes)
