"""The session's effects: what the live loop must carry out against the swarm (take off, plan
and fly this drawing, land, follow this point, ...). `Session.handle` returns them."""

from __future__ import annotations

from dataclasses import dataclass

from mission.model import Drawing


@dataclass(frozen=True)
class TakeOff:
    pass


@dataclass(frozen=True)
class PlanAndFly:
    """Plan `drawing` (mission pipeline + deconfliction) and fly it with `formation`."""

    drawing: Drawing
    formation: str


@dataclass(frozen=True)
class Land:
    pass


@dataclass(frozen=True)
class ReturnHome:
    pass


@dataclass(frozen=True)
class Hold:
    pass


@dataclass(frozen=True)
class StartFollow:
    formation: str


@dataclass(frozen=True)
class FollowTarget:
    """Move the followed point to the pen: pixels, with the hand's depth (m) if known."""

    t_s: float
    pen_px: tuple[float, float]
    depth_m: float | None


@dataclass(frozen=True)
class StopFollow:
    pass


@dataclass(frozen=True)
class FormationChanged:
    formation: str


Effect = TakeOff | PlanAndFly | Land | ReturnHome | Hold | StartFollow | FollowTarget | StopFollow \
    | FormationChanged
