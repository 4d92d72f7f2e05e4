"""What the swarm knows about each vehicle during a flight: its state (`FlightState`), its track
(`VehicleTrack`: progress, status, last position, events, owned by the monitor), the drop-out
policy the others follow (`DropoutPolicy`, see `swarm.monitor`) and the corridor check's shape
(`CorridorCheck`)."""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass, field

from gcs_plugin.errors import UsageError
from gcs_plugin.links.base import MissionProgress, PositionSample, VehicleStatus


class DropoutPolicy(enum.Enum):
    CONTINUE = "continue"
    HOLD_ALL = "hold_all"
    RETURN_ALL = "return_all"

    @classmethod
    def parse(cls, text: str) -> DropoutPolicy:
        try:
            return cls(text.replace("-", "_"))
        except ValueError:
            names = ", ".join(p.value for p in cls)
            raise UsageError(f"unknown drop-out policy {text!r} (choose one of {names})") from None


class FlightState(enum.Enum):
    FLYING = "flying"
    FINISHED = "finished"
    DROPPED = "dropped"          # telemetry lost and not back
    HELD = "held"                # held by the drop-out policy or by the operator
    RETURNING = "returning"      # sent home by the drop-out policy
    CORRIDOR = "corridor"        # left its corridor: held
    FAILED = "failed"            # a command to it failed
    TIMEOUT = "timeout"          # mission not finished in time
    LOW_BATTERY = "low_battery"  # charge below the reserve: sent home / down


@dataclass
class VehicleTrack:
    """What the monitor knows about one vehicle during a flight (mutable, owned by the monitor)."""

    vehicle: str
    state: FlightState = FlightState.FLYING
    progress: MissionProgress | None = None
    status: VehicleStatus | None = None
    last_position: PositionSample | None = None
    last_heard_s: float | None = None
    items_reached: int = 0
    started_s: float | None = None
    finished_s: float | None = None
    reconnects: int = 0
    dropped_at_s: float | None = None
    reason: str = ""
    was_in_air: bool = False
    battery_frac: float | None = None   # latest reported charge 0..1 (None: unknown)
    events: list[str] = field(default_factory=list)
    progress_times: dict[int, float] = field(default_factory=dict)  # first time `current` == k


# A corridor check: the distance outside the corridor in metres (> 0 = breach), or None if fine.
CorridorCheck = Callable[[PositionSample], float | None]
