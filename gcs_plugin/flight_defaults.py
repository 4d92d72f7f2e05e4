"""One source for the flight defaults that `dronepaint fly`, `dronepaint run`, `replay` and the
demo share (`FlyOptions`, `LiveConfig` and the CLI options read them from here).

- MIN_SEPARATION_M: outdoor minimum distance between two vehicles (mission.separation's).
- SEPARATION_BUFFER_M: the live monitor holds the whole swarm when two vehicles close below
  the minimum less this buffer (telemetry noise and latency eat into the margin before it acts).
- corridor_for(min_sep): a vehicle's corridor around its own path, at most (separation −
  buffer) / 2, so two vehicles each inside their corridors can never close below the minimum
  less the buffer where their paths are verified apart; never more than 1 m.
- TIMING_TOLERANCE_S: mission mode is verified for every timing within this lag of PX4's own
  timing model, and the live monitor holds the swarm when a vehicle drifts further.
- REQUIRE_FIX / FIX_WAIT_S: the GPS fix every vehicle must report before a show (an outdoor
  light painting needs RTK fixed: stock GPS puts strokes 0.5-1 m off) and how long fly waits for
  it while corrections converge (gcs_plugin.rtk.fix).
- The offboard stream and schedule (rate, acceleration limit, drag feed-forward), the light-off
  transit speed, the battery model (endurance and reserve: `mission.config.SafetyLimits`'; how
  long to wait for a first report) and the mission time-out: `fly`'s options, `FlyOptions` and
  `LiveConfig`.
- The live painting outdoors (`run`, `demo`, `replay --sim`): painting speed and canvas width
  (`mission.config.PlanConfig`'s), formation and its spacing, hover altitude after take-off,
  the telemetry rate asked of PX4. MEASURED_MODE: the mode `demo` and `replay --sim` fly, the
  one with a streamed schedule to measure the flight against.

`tests/gcs_plugin/test_defaults.py` checks that the commands' options and the configurations
read these values.
"""

from __future__ import annotations

from mission.config import PlanConfig, SafetyLimits
from mission.separation import OUTDOOR_MIN_SEPARATION_M

MIN_SEPARATION_M = OUTDOOR_MIN_SEPARATION_M
SEPARATION_BUFFER_M = 0.3
TIMING_TOLERANCE_S = 3.0
GUARD_RATE_HZ = 10.0           # the swarm-wide separation check on telemetry (≥ 5 Hz)
MODE = "mission"               # survives link loss; "offboard" is the most precise
DRAG_PER_S = 1.0               # offboard drag feed-forward of SIH-like quadrotors
MAX_CORRIDOR_M = 1.0
REQUIRE_FIX = "rtk-fixed"      # "rtk-fixed" | "rtk-float" | "3d"
FIX_WAIT_S = 60.0

OFFBOARD_RATE_HZ = 20.0        # offboard setpoints (fly --offboard-rate, LiveConfig.rate_hz)
MAX_ACC_M_S2 = 2.0             # the offboard schedule's acceleration limit
TRANSIT_SPEED_M_S = 1.0        # light-off leg from the take-off / hover point to the first point
ENDURANCE_S = SafetyLimits.endurance_s     # a full battery's flight time (--endurance-s)
BATTERY_RESERVE_FRAC = SafetyLimits.battery_reserve_frac   # left at touchdown (--battery-reserve)
BATTERY_TIMEOUT_S = 10.0       # wait this long for a vehicle's first battery report
MISSION_TIMEOUT_S = 600.0      # give up on a mission after this long (fly --timeout)

PAINT_SPEED_M_S = PlanConfig.speed_m_s        # run / demo / replay --speed
CANVAS_WIDTH_M = PlanConfig.canvas_width_m    # run / demo canvas outdoors
TAKEOFF_ALT_M = PlanConfig.base_alt_m         # live hover after take-off: the canvas bottom
FORMATION = "line"
FORMATION_SPACING_M = 7.0      # between the formation's copies of the drawing outdoors
TELEMETRY_HZ = 20.0            # PX4 telemetry rate the live commands ask for
MEASURED_MODE = "offboard"     # demo, replay --sim


def corridor_for(min_separation_m: float = MIN_SEPARATION_M,
                 buffer_m: float = SEPARATION_BUFFER_M) -> float:
    """The per-vehicle corridor a separation allows: min(1 m, (separation − buffer) / 2)."""
    return max(min(MAX_CORRIDOR_M, (min_separation_m - buffer_m) / 2.0), 0.05)


CORRIDOR_M = corridor_for()
