"""Battery checks before a vehicle flies, shared by `dronepaint fly`
(`gcs_plugin.swarm.fly_checks`) and the live loop (`gcs_plugin.operator.battery_checks`).

The time model is `mission.safety` (pure): a flight's phases (`flight_time_s`,
`hover_flight_time_s`, `painting_flight_time_s`) must fit in
`endurance_s * (charge - battery_reserve_frac)` (`check_battery`). Here: reading a link's
battery report with a timeout, and turning a report plus the phases into a verdict and the
record kept in fly_summary.json / the live loop's painting records:

    {"remaining_frac", "voltage_v", "required_s", "endurance_s", "reserve_frac", "phases_s",
     "end_action", "checked", "ok", "available_s"}

A report without a charge (voltage only: MAVLink battery_remaining -1, as from an airframe
without a calibrated battery monitor; `dronepaint sim --faults 1:battery_unknown` makes one) is
recorded with `checked: False` and let through; no report within the timeout and a charge that
does not cover the flight raise `BatteryRefused`.
"""

from __future__ import annotations

import asyncio
import math

from gcs_plugin.errors import BatteryRefused
from gcs_plugin.links.base import BatterySample, VehicleLink
from mission.config import SafetyLimits
from mission.errors import SafetyError
from mission.safety import check_battery

STEP = "battery check"


async def first_battery_sample(link: VehicleLink, timeout_s: float) -> BatterySample:
    """The link's first battery report (PX4Link replays its latest one at once); BatteryRefused
    if none arrives within `timeout_s`."""
    try:
        async with asyncio.timeout(timeout_s):
            return await anext(aiter(link.batteries()))
    except TimeoutError:
        raise no_report(link.name, timeout_s) from None


def no_report(vehicle: str, timeout_s: float) -> BatteryRefused:
    return BatteryRefused(vehicle, STEP, f"no battery report within {timeout_s:g} s")


def battery_verdict(vehicle: str, vehicle_id: int | None, sample: BatterySample, phases: dict,
                    limits: SafetyLimits) -> dict:
    """The record of one check of `sample` against the flight `phases` (`mission.safety`);
    raises BatteryRefused (record attached as `.record`) when the charge does not cover it."""
    rec = {"remaining_frac": sample.remaining_frac, "voltage_v": _r(sample.voltage_v),
           "required_s": _r(phases["total"]), "endurance_s": limits.endurance_s,
           "reserve_frac": limits.battery_reserve_frac,
           "phases_s": {k: v for k, v in phases.items() if k not in ("total", "end_action")},
           "end_action": phases["end_action"]}
    if sample.remaining_frac is None:
        rec["checked"] = False
        return rec
    try:
        res = check_battery(vehicle_id, phases, limits, sample.remaining_frac)
    except SafetyError as exc:  # a virtual DronePaintError: re-raise as a real one
        rec.update(checked=True, ok=False, available_s=_r(exc.limit))
        err = BatteryRefused(vehicle, STEP, str(exc))
        err.record = rec
        raise err from exc
    rec.update(checked=True, ok=True, available_s=res["limit"])
    return rec


def _r(x, nd: int = 3):
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None
