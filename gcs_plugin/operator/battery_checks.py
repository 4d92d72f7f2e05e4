"""The live swarm's battery checks (`gcs_plugin.preflight.battery`, the time model of
`mission.safety`).

Before arming, every vehicle's charge must cover a take-off to the hover altitude and a landing
from there (`hover_flight_time_s`) plus the reserve, else no vehicle is armed; before a confirmed
drawing is uploaded or streamed, every vehicle's latest charge must cover its transit from where it
hovers to its trajectory's start (at the plan's cruise speed), the trajectory and a landing from
the painting's highest point (`painting_flight_time_s`), else nothing is flown. The latest report
of each link is kept by a background consumer (`watch`, started when the executor connects): the
PLANNING → FLYING step then waits for nothing, and a link whose stream does not replay its last
value on a new subscription is checked as well. Every check is kept in `checks`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine, Sequence

from gcs_plugin.errors import BatteryRefused
from gcs_plugin.links.base import BatterySample, VehicleLink
from gcs_plugin.preflight.battery import battery_verdict, first_battery_sample, no_report
from mission.config import SafetyLimits


class BatteryChecks:
    """The latest battery report per link and every check made (see the module docstring).

    now: the session's clock (stamps each check); log: where unchecked reports are noted.
    """

    def __init__(self, now: Callable[[], float], log: Callable[[str], None]) -> None:
        self._now = now
        self._log = log
        #: the latest battery report per link name (kept from `watch` on)
        self.latest: dict[str, BatterySample] = {}
        self._seen: dict[str, asyncio.Event] = {}
        #: every battery check: {"check": "takeoff" | "painting", "t_s", "ok", "vehicles":
        #: {name: record (gcs_plugin.preflight.battery)}, "reason"}
        self.checks: list[dict] = []

    def watch(self, link: VehicleLink) -> Coroutine[None, None, None]:
        """The consumer that keeps `link`'s latest report in `latest` (run it as a task); from
        now on a check waits for the link's first report from it."""
        seen = self._seen[link.name] = asyncio.Event()
        return self._consume(link, seen)

    async def _consume(self, link: VehicleLink, seen: asyncio.Event) -> None:
        async for b in link.batteries():
            self.latest[link.name] = b
            seen.set()

    async def sample(self, link: VehicleLink, timeout_s: float) -> BatterySample:
        """The link's latest battery report; if none yet, wait up to `timeout_s` for the first
        (from the watcher, or read one where none runs)."""
        latest = self.latest.get(link.name)
        if latest is not None:
            return latest
        seen = self._seen.get(link.name)
        if seen is None:  # e.g. an executor whose connect() starts no watcher
            return await first_battery_sample(link, timeout_s)
        try:
            await asyncio.wait_for(seen.wait(), timeout_s)
        except TimeoutError:
            raise no_report(link.name, timeout_s) from None
        return self.latest[link.name]

    async def check(self, check: str, links: Sequence[VehicleLink], phases: dict[str, dict],
                    limits: SafetyLimits, timeout_s: float) -> str:
        """Check every link's charge against its flight `phases` ({name: `mission.safety`
        phases}); record the check in `checks`; return "" or the refusal reason naming each
        refused vehicle and its numbers. Unchecked (voltage-only) reports pass."""
        records: dict[str, dict | None] = {}
        errors: dict[str, str] = {}

        async def one(k: int, link: VehicleLink) -> None:
            try:
                sample = await self.sample(link, timeout_s)
                records[link.name] = battery_verdict(link.name, k + 1, sample,
                                                     phases[link.name], limits)
            except BatteryRefused as exc:
                records[link.name] = exc.record
                errors[link.name] = str(exc)

        await asyncio.gather(*(one(k, link) for k, link in enumerate(links)))
        reason = "; ".join(errors[x.name] for x in links if x.name in errors)
        self.checks.append({"check": check, "t_s": self._now(), "ok": not errors,
                            "vehicles": {x.name: records.get(x.name) for x in links},
                            "reason": reason})
        unchecked = [n for n, r in records.items() if r is not None and not r["checked"]]
        if unchecked:
            self._log(f"{check} battery check: no charge reported by {', '.join(unchecked)} "
                      f"(voltage only): not checked")
        return reason
