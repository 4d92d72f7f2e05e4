"""What `dronepaint fly` does with the vehicles still in the air when it ends — on every exit path
(normal end, a vehicle dropped or failed, an exception, SIGINT/SIGTERM): never nothing.

`secure_airborne(swarm, names, action, hold_s=..., immediate=...)`:
- a vehicle on the ground (disarmed, or armed and not in the air) needs nothing;
- a vehicle already landing or returning (AUTO.LAND / AUTO.RTL, e.g. a mission ending with its
  own NAV_LAND) is left to PX4 and waited for;
- every other vehicle in the air is put into HOLD, then after `hold_s` (the operator may still
  act from another station in that time) lands (`EndAction.LAND`, the safe default) or returns
  (`RTL`); `EndAction.HOLD` only holds (the operator takes over; PX4's own failsafes apply once
  the ground station is gone). `immediate=True` (`--land-at-end` on a normal end) skips the hold.
- a vehicle that does not answer (dropped out) gets its commands tried once each and is
  recorded `unreachable`: its own data-link-loss failsafe (NAV_DLL_ACT) is all that is left.
Then it waits (at most `wait_s`) until every commanded vehicle is on the ground and disarmed.
Returns, per vehicle, what was done and how it ended (`EndReport`), for fly_summary.json.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from gcs_plugin.errors import DRONEPAINT_ERRORS
from gcs_plugin.links.base import VehicleLink, VehicleStatus

LANDING_MODES = ("AUTO.LAND", "AUTO.RTL", "AUTO.PRECLAND")


class EndAction(enum.Enum):
    LAND = "land"
    RTL = "rtl"
    HOLD = "hold"


@dataclass
class EndReport:
    """One vehicle's end: `steps` taken (e.g. ["hold", "land"]), `result` one of "on_ground",
    "landed", "holding", "unreachable", "still_in_air"; `error` the first command failure."""

    vehicle: str
    steps: list[str] = field(default_factory=list)
    result: str = ""
    error: str = ""
    t_on_ground_unix_s: float | None = None

    def as_dict(self) -> dict:
        return {"steps": list(self.steps), "result": self.result, "error": self.error or None,
                "t_on_ground_unix_s": self.t_on_ground_unix_s}


async def latest_status(link: VehicleLink, within_s: float = 1.0) -> VehicleStatus | None:
    """The link's latest status (replayed at once by the link's stream), None if none came."""
    try:
        async with asyncio.timeout(within_s):
            return await anext(aiter(link.statuses()))
    except (TimeoutError, StopAsyncIteration, *DRONEPAINT_ERRORS):
        return None


def airborne(st: VehicleStatus | None) -> bool:
    return st is not None and st.armed and st.in_air


async def _command(link: VehicleLink, rep: EndReport, verb: str) -> bool:
    rep.steps.append(verb)
    try:
        if verb == "hold":
            await link.hold()
        elif verb == "land":
            await link.land()
        else:
            await link.return_to_launch()
    except DRONEPAINT_ERRORS as exc:
        rep.error = rep.error or f"{verb}: {exc}"
        return False
    return True


async def _on_ground(link: VehicleLink, rep: EndReport, clock) -> None:
    async for st in link.statuses():
        if not st.armed and not st.in_air:
            rep.t_on_ground_unix_s = clock()
            return


async def _secure_one(link: VehicleLink, action: EndAction, hold_s: float, immediate: bool,
                      wait_s: float, clock) -> EndReport:
    rep = EndReport(link.name)
    st = await latest_status(link)
    if st is None:
        rep.result = "unreachable"
        return rep
    if not airborne(st):
        rep.result = "on_ground"
        return rep
    if st.flight_mode not in LANDING_MODES:
        final = {EndAction.LAND: "land", EndAction.RTL: "rtl", EndAction.HOLD: None}[action]
        if not (immediate and final):
            if not await _command(link, rep, "hold"):
                rep.result = "unreachable"
                return rep
            if final is None:
                rep.result = "holding"
                return rep
            await asyncio.sleep(hold_s)  # the operator's window before the landing
        if not await _command(link, rep, final) and not await _command(link, rep, final):
            rep.result = "unreachable"
            return rep
    try:
        async with asyncio.timeout(wait_s):
            await _on_ground(link, rep, clock)
        rep.result = "landed"
    except TimeoutError:
        rep.result = "still_in_air"
    return rep


async def secure_airborne(links: Sequence[VehicleLink], action: EndAction = EndAction.LAND, *,
                          hold_s: float = 10.0, immediate: bool = False, wait_s: float = 180.0,
                          clock: Callable[[], float] = time.time) -> dict[str, EndReport]:
    """Apply the end action to every vehicle of `links` still in the air (module docstring);
    one EndReport per vehicle. Never raises a project error: failures are in the reports."""
    reports: dict[str, EndReport] = {}

    async def one(link: VehicleLink) -> None:
        try:
            reports[link.name] = await _secure_one(link, action, hold_s, immediate, wait_s,
                                                   clock)
        except DRONEPAINT_ERRORS as exc:
            reports[link.name] = EndReport(link.name, result="unreachable", error=str(exc))

    async with asyncio.TaskGroup() as tg:
        for link in links:
            tg.create_task(one(link))
    return {link.name: reports[link.name] for link in links}


async def run_detached(coro):
    """Await `coro` in a task of its own: it runs to the end even when the awaiting task was
    cancelled (SIGINT/SIGTERM), and timeouts inside it work (a cancelled task's own
    `asyncio.timeout` would turn into the pending cancellation)."""
    task = asyncio.create_task(coro)
    try:
        return await asyncio.shield(task)
    except asyncio.CancelledError:
        with contextlib.suppress(asyncio.CancelledError):
            return await task  # a second cancel while we wait: finish anyway
        raise
