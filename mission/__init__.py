"""mission: pure geometry and planning, from drawn strokes to checked per-vehicle missions.

No I/O (except `mission.files` and `mission.obstacle_files`), no asyncio. The single-vehicle
pipeline is in `mission.pipeline`; see its docstring for the order of the steps. The swarm step
(formations, sharing, deconfliction, separation check) is `mission.swarm.plan_swarm`, and the
whole multi-vehicle pipeline `mission.swarm_pipeline.plan_swarm_drawing`.
"""

from mission.config import (
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    Geofence,
    LightConfig,
    PlanConfig,
    SafetyLimits,
)
from mission.deconflict import DeconflictConfig
from mission.drawing import erase, validate_drawing
from mission.formation import FORMATION_ORDER, formation_offsets, next_formation
from mission.model import (
    Drawing,
    GeoPoint,
    MissionItem,
    Stroke,
    Trajectory,
    VehicleMission,
)
from mission.obstacle_files import load_obstacles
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
from mission.separation import (
    INDOOR_MIN_SEPARATION_M,
    OUTDOOR_MIN_SEPARATION_M,
    SeparationReport,
    check_separation,
)
from mission.setpoints import SetpointSchedule, offboard_setpoints
from mission.swarm import SwarmConfig, SwarmPlan, plan_swarm
from mission.swarm_pipeline import plan_swarm_drawing
from mission.waypoints import WaypointPlan, choose_waypoints

__all__ = [
    "FORMATION_ORDER",
    "FRAME_GLOBAL_INT",
    "FRAME_GLOBAL_RELATIVE_ALT_INT",
    "INDOOR_MIN_SEPARATION_M",
    "OUTDOOR_MIN_SEPARATION_M",
    "DeconflictConfig",
    "Drawing",
    "GeoPoint",
    "Geofence",
    "LightConfig",
    "MissionItem",
    "PlanConfig",
    "PlanResult",
    "SafetyLimits",
    "SeparationReport",
    "SetpointSchedule",
    "Stroke",
    "StrokePath",
    "SwarmConfig",
    "SwarmPlan",
    "Trajectory",
    "VehicleMission",
    "WaypointPlan",
    "check_separation",
    "choose_waypoints",
    "erase",
    "formation_offsets",
    "load_obstacles",
    "missions_for_trajectories",
    "next_formation",
    "offboard_setpoints",
    "plan_drawing",
    "plan_missions",
    "plan_swarm",
    "plan_swarm_drawing",
    "px4_params_for",
    "trajectories_for_drawing",
    "trajectory_from_paths",
    "validate_drawing",
]
