"""Errors raised by the mission pipeline.

    PlanError (ValueError)              anything wrong with what is being planned
    ├── DrawingError                    malformed drawing or stroke (where: stroke, point)
    ├── MissionFileError                malformed .plan / WPL / JSON file (where: path, line or key)
    ├── SafetyError                     a safety check failed (vehicle, item or time, value, limit)
    │   └── SeparationError             two drones (or a drone and an obstacle) too close
    └── InfeasibleError                 a request the planner cannot satisfy (e.g. too many items)

`gcs_plugin.errors.DronePaintError` is the common base of every package's errors (registered
virtually so that `mission` imports no other package of the project).
"""

from __future__ import annotations


class PlanError(ValueError):
    """Base of all mission-pipeline errors."""


class DrawingError(PlanError):
    """A drawing or stroke is malformed; the message names the stroke and point."""


class MissionFileError(PlanError):
    """A mission or drawing file cannot be read; the message names the file and where."""


class SafetyError(PlanError):
    """A plan failed a safety check: names the vehicle, the item or time, value and limit."""

    def __init__(
        self,
        message: str,
        *,
        check: str = "",
        vehicle_id: int | None = None,
        item: int | None = None,
        t_s: float | None = None,
        value: float | None = None,
        limit: float | None = None,
    ) -> None:
        super().__init__(message)
        self.check = check
        self.vehicle_id = vehicle_id
        self.item = item
        self.t_s = t_s
        self.value = value
        self.limit = limit


class SeparationError(SafetyError):
    """The minimum separation between two drones, or a drone and an obstacle, was violated."""


class InfeasibleError(PlanError):
    """The planner cannot produce what was asked within its limits."""
