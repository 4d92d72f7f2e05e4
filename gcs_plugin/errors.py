"""The ground station's errors, and the project's one exception tree.

    DronePaintError                     (common base for isinstance; catch DRONEPAINT_ERRORS)
    ├── mission.errors.PlanError            drawing, mission files, safety, separation
    ├── gesture.errors.GestureError         sources, landmarks, model, config
    ├── sim_harness.errors.SimError         simulated vehicles
    └── GcsError                            errors raised in gcs_plugin
        ├── LinkError                       a vehicle link step failed (vehicle, step)
        │   ├── BatteryRefused              battery cannot cover the planned flight + reserve
        │   ├── LinkTimeout                 a step did not finish in time
        │   ├── MissionRejected             the vehicle refused a mission / geofence
        │   └── CommandDenied               the vehicle refused a command (arm, takeoff, ...)
        ├── SwarmError                      a swarm-wide operation failed (per-vehicle results)
        ├── SessionError                    an operator command is not valid in this state
        └── UsageError                      bad command-line input (exit code 2)

`mission` and `gesture` import no other package of the project, so their bases are registered
here as virtual subclasses of DronePaintError rather than inheriting from it. `isinstance` and
`issubclass` honour that registration, but an `except` clause does not (it checks the real class
hierarchy), so code that catches "any project error" writes `except DRONEPAINT_ERRORS`.
"""

from __future__ import annotations

from abc import ABCMeta

from gesture.errors import GestureError
from mission.errors import PlanError
from sim_harness.errors import SimError


class DronePaintError(Exception, metaclass=ABCMeta):
    """Common base of every error this project raises on purpose."""


DronePaintError.register(PlanError)
DronePaintError.register(GestureError)
DronePaintError.register(SimError)

#: Catch every project error: `except DRONEPAINT_ERRORS as exc:` (see the module docstring).
DRONEPAINT_ERRORS: tuple[type[BaseException], ...] = (DronePaintError, PlanError, GestureError,
                                                      SimError)


class GcsError(DronePaintError):
    """Base of errors raised inside gcs_plugin."""


class LinkError(GcsError):
    """A step of a vehicle link failed. Always names the vehicle and the step."""

    def __init__(self, vehicle: str, step: str, detail: str) -> None:
        super().__init__(f"vehicle {vehicle}: {step} failed: {detail}")
        self.vehicle = vehicle
        self.step = step
        self.detail = detail


class BatteryRefused(LinkError):
    """Before arming: the vehicle's battery cannot cover the planned flight plus the reserve
    (or reports nothing); the vehicle is not armed, the others fly."""

    #: the check's record (`preflight.battery.battery_verdict`), when a report was checked
    record: dict | None = None


class LinkTimeout(LinkError):
    """A link step did not complete within its timeout."""

    def __init__(self, vehicle: str, step: str, timeout_s: float) -> None:
        super().__init__(vehicle, step, f"no answer within {timeout_s:g} s")
        self.timeout_s = timeout_s


class MissionRejected(LinkError):
    """The vehicle rejected a mission, geofence or rally upload."""


class CommandDenied(LinkError):
    """The vehicle denied a command (arm, take off, mode change, ...)."""


class SwarmError(GcsError):
    """A swarm-wide operation failed for at least one vehicle; `results` holds each outcome."""

    def __init__(self, message: str, results: dict | None = None) -> None:
        super().__init__(message)
        self.results = results or {}


class SessionError(GcsError):
    """An operator command is not valid in the session's current state; `reason` says why."""


class UsageError(GcsError):
    """Bad command-line input."""


class WorldMismatch(UsageError):
    """The world differs from the plan (a vehicle not standing at its plan home, more or fewer
    vehicles than slots, a verified trajectory missing): refused before anything is uploaded or
    armed. Exit 2."""
