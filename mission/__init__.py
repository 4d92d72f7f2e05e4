"""mission: pure geometry and planning, from drawn strokes to checked per-vehicle missions.

No I/O (except `mission.files`), no asyncio. The single-vehicle pipeline is in
`mission.pipeline`; see its docstring for the order of the steps.
"""

from mission.config import (
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    Geofence,
    LightConfig,
    PlanConfig,
    SafetyLimits,
)
from mission.drawing import erase, validate_drawing
from mission.model import (
    Drawing,
    GeoPoint,
    MissionItem,
    Stroke,
    Trajectory,
    VehicleMission,
)
from mission.pipeline import (
    PlanResult,
    StrokePath,
    missions_for_trajectories,
    plan_drawing,
    plan_missions,
    trajectories_for_drawing,
    trajectory_from_paths,
)
from mission.px4_tuning import px4_params_for
from mission.setpoints import SetpointSchedule, offboard_setpoints
from mission.waypoints import WaypointPlan, choose_waypoints

__all__ = [
    "FRAME_GLOBAL_INT",
    "FRAME_GLOBAL_RELATIVE_ALT_INT",
    "Drawing",
    "GeoPoint",
    "Geofence",
    "LightConfig",
    "MissionItem",
    "PlanConfig",
    "PlanResult",
    "SafetyLimits",
    "SetpointSchedule",
    "Stroke",
    "StrokePath",
    "Trajectory",
    "VehicleMission",
    "WaypointPlan",
    "choose_waypoints",
    "erase",
    "missions_for_trajectories",
    "offboard_setpoints",
    "plan_drawing",
    "plan_missions",
    "px4_params_for",
    "trajectories_for_drawing",
    "trajectory_from_paths",
    "validate_drawing",
]
