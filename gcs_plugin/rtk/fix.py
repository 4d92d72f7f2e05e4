"""The RTK fix a show needs: levels, the pre-flight check and the live guard.

Levels are GPS_RAW_INT.fix_type (MAVLink GPS_FIX_TYPE): `3d` = 3, `rtk-float` = 5,
`rtk-fixed` = 6. `require_fix` waits up to `wait_s` for every vehicle to report at least the
level (corrections need a while to converge) and raises `FixTooLow` (a UsageError: exit 2,
nothing armed) naming each vehicle below it and what it reports. `FixGuard` watches every
vehicle's GPS reports during the show and calls `trip(reason)` once when one stays below the
level for longer than `grace_s` (the caller holds the swarm, as the separation guard does).
A link without GPS reports (e.g. a Crazyflie on motion capture) is not checked: `gps` missing.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable, Mapping, Sequence

from gcs_plugin.errors import UsageError

__all__ = ["FIX_LEVELS", "FixGuard", "FixTooLow", "fix_level", "fix_name", "require_fix"]

FIX_LEVELS = {"3d": 3, "rtk-float": 5, "rtk-fixed": 6}
_NAMES = {0: "no GPS", 1: "no fix", 2: "2-D fix", 3: "3-D fix", 4: "DGPS", 5: "RTK float",
          6: "RTK fixed", 7: "static", 8: "PPP"}


def fix_level(name: str) -> int:
    if name not in FIX_LEVELS:
        raise UsageError(f"--require-fix must be one of {', '.join(FIX_LEVELS)}, not {name!r}")
    return FIX_LEVELS[name]


def fix_name(fix_type: int | None) -> str:
    return "no report" if fix_type is None else _NAMES.get(fix_type, f"fix {fix_type}")


def _meets(fix: int | None, level: int) -> bool:
    # 7 (static) / 8 (PPP) are not RTK: only 3-D for the purposes of a show
    return fix is not None and (fix if fix <= 6 else 3) >= level


class FixTooLow(UsageError):
    """A vehicle does not report the GPS fix the show needs (exit 2, nothing armed)."""


async def _latest_fix(link, until: Callable[[int], bool], wait_s: float) -> int | None:
    last: int | None = None
    try:
        async with asyncio.timeout(wait_s):
            async for g in link.gps():
                last = g.fix_type
                if until(last):
                    return last
    except TimeoutError:
        pass
    return last


async def require_fix(links: Sequence, level_name: str, wait_s: float,
                      ids: Mapping[str, int] | None = None) -> dict[str, int | None]:
    """Every link with GPS reports at `level_name` or better within `wait_s`; returns each
    link's fix (name → fix_type, None: no report); FixTooLow naming the vehicles below."""
    level = fix_level(level_name)
    checked = [x for x in links if hasattr(x, "gps")]
    got = await asyncio.gather(*(_latest_fix(x, lambda f: _meets(f, level), wait_s)
                                 for x in checked))
    fixes = {x.name: f for x, f in zip(checked, got, strict=True)}
    low = [n for n, f in fixes.items() if not _meets(f, level)]
    if low:
        who = "; ".join((f"vehicle {ids[n]} ({n})" if ids else n) + f": {fix_name(fixes[n])}"
                        for n in low)
        raise FixTooLow(f"GPS fix below the required {level_name} after {wait_s:g} s: {who}; "
                        f"nothing armed (give corrections with --rtk, or --require-fix "
                        f"{'rtk-float' if level == 6 else '3d'} to accept less)")
    return fixes


Trip = Callable[[str], Awaitable[None]]


class FixGuard:
    """See the module doc. `links`: name → link; `vehicle_ids`: name → plan id."""

    def __init__(self, links: Mapping[str, object], vehicle_ids: Mapping[str, int],
                 level_name: str, trip: Trip, *, grace_s: float = 0.5,
                 clock: Callable[[], float] = time.time) -> None:
        self.links = {n: x for n, x in links.items() if hasattr(x, "gps")}
        self.ids, self.level_name = dict(vehicle_ids), level_name
        self.level, self.grace_s = fix_level(level_name), float(grace_s)
        self._trip, self._clock = trip, clock
        self.tripped: str | None = None
        self.lowest: dict[str, int] = {}
        self._below_since: dict[str, float] = {}

    async def _watch(self, name: str) -> None:
        async for g in self.links[name].gps():
            f = g.fix_type
            self.lowest[name] = min(self.lowest.get(name, f), f)
            if _meets(f, self.level):
                self._below_since.pop(name, None)
                continue
            since = self._below_since.setdefault(name, self._clock())
            if self._clock() - since >= self.grace_s and self.tripped is None:
                self.tripped = (f"vehicle {self.ids.get(name, name)} lost its GPS fix: "
                                f"{fix_name(f)}, below the required {self.level_name} for "
                                f"{self._clock() - since:.1f} s")
                await self._trip(self.tripped)

    async def run(self) -> None:
        """Until cancelled."""
        async with asyncio.TaskGroup() as tg:
            for name in self.links:
                tg.create_task(self._watch(name))

    def to_json(self) -> dict:
        return {"require_fix": self.level_name, "grace_s": self.grace_s,
                "lowest_fix": {str(self.ids.get(n, n)): f for n, f in self.lowest.items()},
                "tripped": self.tripped}
