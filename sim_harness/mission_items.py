"""MAVLink mission item constants and the PX4 checks on an uploaded mission (plain data).

As PX4 (`mavlink_mission.cpp` `parse_mavlink_mission_item`, measured on PX4 SITL): an item whose
command the mission protocol does not take — DO_SET_SERVO (183), DO_SET_RELAY (181),
DO_REPEAT_SERVO (184), anything not in MISSION_COMMANDS — ends the upload at that item with
MAV_MISSION_UNSUPPORTED (`check_item`). CONDITION_DELAY (112) uploads, but PX4's multicopter
feasibility check then rejects the mission (FEASIBILITY_REJECTED: it cannot start).
"""

from __future__ import annotations

from dataclasses import dataclass

# MAV_CMD
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TURNS = 18
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_LOITER_TO_ALT = 31
NAV_DELAY = 93
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_SET_HOME = 179
DO_SET_RELAY = 181
DO_SET_SERVO = 183
DO_REPEAT_SERVO = 184
DO_SET_ACTUATOR = 187
DO_LAND_START = 189
DO_REPOSITION = 192
CONDITION_DELAY = 112
CONDITION_YAW = 115
DO_SET_ROI_LOCATION = 195
DO_SET_ROI_NONE = 197
DO_SET_CAM_TRIGG_DIST = 206
DO_DIGICAM_CONTROL = 203
DO_MOUNT_CONTROL = 205
DO_GIMBAL_MANAGER_PITCHYAW = 1000
IMAGE_START_CAPTURE = 2000
IMAGE_STOP_CAPTURE = 2001
NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
NAV_FENCE_CIRCLE_INCLUSION = 5003
NAV_FENCE_CIRCLE_EXCLUSION = 5004
NAV_RALLY_POINT = 5100

POSITION_COMMANDS = frozenset(
    {
        NAV_WAYPOINT,
        NAV_LOITER_UNLIM,
        NAV_LOITER_TURNS,
        NAV_LOITER_TIME,
        NAV_LAND,
        NAV_TAKEOFF,
        NAV_LOITER_TO_ALT,
    }
)
MISSION_COMMANDS = POSITION_COMMANDS | frozenset(
    {
        NAV_RETURN_TO_LAUNCH,
        NAV_DELAY,
        DO_JUMP,
        DO_CHANGE_SPEED,
        DO_SET_HOME,
        DO_SET_ACTUATOR,
        DO_LAND_START,
        CONDITION_DELAY,
        CONDITION_YAW,
        DO_SET_ROI_LOCATION,
        DO_SET_ROI_NONE,
        DO_SET_CAM_TRIGG_DIST,
        DO_DIGICAM_CONTROL,
        DO_MOUNT_CONTROL,
        DO_GIMBAL_MANAGER_PITCHYAW,
        IMAGE_START_CAPTURE,
        IMAGE_STOP_CAPTURE,
    }
)
# uploads, but PX4's multicopter feasibility check rejects the mission ("unsupported cmd")
FEASIBILITY_REJECTED = frozenset({CONDITION_DELAY})
FENCE_COMMANDS = frozenset(
    {
        NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        NAV_FENCE_CIRCLE_INCLUSION,
        NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS = frozenset({NAV_RALLY_POINT})

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})

# MAV_MISSION_TYPE
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2
MISSION_TYPE_ALL = 255

# MAV_MISSION_RESULT
MISSION_ACCEPTED = 0
MISSION_ERROR = 1
MISSION_UNSUPPORTED_FRAME = 2
MISSION_UNSUPPORTED = 3
MISSION_NO_SPACE = 4
MISSION_INVALID = 5
MISSION_INVALID_PARAM1 = 6
MISSION_INVALID_PARAM2 = 7
MISSION_INVALID_SEQUENCE = 13

MAX_MISSION_ITEMS = 10000


@dataclass(frozen=True)
class SimMissionItem:
    """One MISSION_ITEM_INT as stored on the vehicle.

    x, y: latitude / longitude in degE7 for global frames (local frames: metres * 1e4, unused
    by PX4 missions); z: altitude in metres (frame says AMSL or relative to home).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7


def _allowed(mission_type: int, accept_servo: bool) -> frozenset[int]:
    allowed = {
        MISSION_TYPE_MISSION: MISSION_COMMANDS,
        MISSION_TYPE_FENCE: FENCE_COMMANDS,
        MISSION_TYPE_RALLY: RALLY_COMMANDS,
    }.get(mission_type, frozenset())
    if accept_servo and mission_type == MISSION_TYPE_MISSION:
        allowed = allowed | {DO_SET_SERVO}
    return allowed


def check_item(mission_type: int, item: SimMissionItem, *, accept_servo: bool = False) -> int:
    """PX4's check of one item as it arrives: MAV_MISSION_UNSUPPORTED for a command the
    mission protocol does not take (the upload ends there), else MAV_MISSION_ACCEPTED."""
    if item.command not in _allowed(mission_type, accept_servo):
        return MISSION_UNSUPPORTED
    return MISSION_ACCEPTED


def validate(mission_type: int, items: list[SimMissionItem], *, accept_servo: bool = False) -> int:
    """PX4's acceptance of an uploaded list; returns a MAV_MISSION_RESULT."""
    if mission_type not in (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY):
        return MISSION_UNSUPPORTED
    if len(items) > MAX_MISSION_ITEMS:
        return MISSION_NO_SPACE
    allowed = _allowed(mission_type, accept_servo)
    for i, it in enumerate(items):
        if it.seq != i:
            return MISSION_INVALID_SEQUENCE
        if it.command not in allowed:
            return MISSION_UNSUPPORTED
        positional = (
            it.command in POSITION_COMMANDS
            or it.command in FENCE_COMMANDS
            or (it.command in RALLY_COMMANDS)
        )
        if positional:
            if it.frame not in GLOBAL_FRAMES and it.frame not in RELATIVE_FRAMES:
                return MISSION_UNSUPPORTED_FRAME
            if not (
                -900_000_000 <= it.x <= 900_000_000 and -1_800_000_000 <= it.y <= 1_800_000_000
            ):
                return MISSION_INVALID
        if it.command == DO_JUMP and not (0 <= int(it.param1) < len(items)):
            return MISSION_INVALID_PARAM1
        polygon = (NAV_FENCE_POLYGON_VERTEX_INCLUSION, NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        if it.command in polygon and int(it.param1) < 3:
            return MISSION_INVALID_PARAM1
        if (
            it.command in (NAV_FENCE_CIRCLE_INCLUSION, NAV_FENCE_CIRCLE_EXCLUSION)
            and it.param1 <= 0
        ):
            return MISSION_INVALID_PARAM1
    return MISSION_ACCEPTED
