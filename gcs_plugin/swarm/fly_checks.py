"""The checks of `dronepaint fly` before anything is set or armed, per vehicle: not already in
the air (`VehicleAirborne`, exit 2), the GPS fix the show needs (`gcs_plugin.rtk.fix`), the light
output (`gcs_plugin.preflight.lights`) and the battery against the planned flight time
(`gcs_plugin.preflight.battery`). A vehicle that fails the light or battery check is left out;
the others fly."""

from __future__ import annotations

from gcs_plugin.errors import BatteryRefused, UsageError
from gcs_plugin.swarm.end_action import airborne, latest_status
from gcs_plugin.swarm.fly_options import FlyOptions
from gcs_plugin.swarm.fly_report import stroke_timing
from gcs_plugin.swarm.fly_run import FlyRun, FlyVehicle


class VehicleAirborne(UsageError):
    """A vehicle is already in the air (e.g. still flying the mission of an earlier run): fly
    refuses to upload and restart it from item 0 (exit 2, nothing sent)."""


async def check_fix(run: FlyRun) -> None:
    """Before anything is set or armed: every vehicle reports the GPS fix the show needs
    (gcs_plugin.rtk.fix.require_fix; FixTooLow, exit 2, names the vehicles below it)."""
    from gcs_plugin.rtk.fix import require_fix

    if run.opts.require_fix is None:
        return
    ok = [v for v in run.vs.values() if v.ok]
    ids = {v.link.name: v.plan.vehicle_id for v in ok}
    run.gps_fix = {"require_fix": run.opts.require_fix, "wait_s": run.opts.fix_wait_s}
    fixes = await require_fix([v.link for v in ok], run.opts.require_fix, run.opts.fix_wait_s,
                              ids)
    run.gps_fix["fix_type"] = {str(ids[n]): f for n, f in fixes.items()}


async def light_output(v: FlyVehicle) -> None:
    """Before arming: the light output drives "Peripheral via Actuator Set" (preflight.lights)."""
    from gcs_plugin.preflight.lights import ensure_light_output

    v.light_output = await ensure_light_output(v.link, v.plan.light)


async def refuse_airborne(vs: dict[str, FlyVehicle]) -> None:
    """A vehicle already in the air (armed and in air, e.g. flying an earlier run's mission) is
    never re-uploaded and restarted from item 0: VehicleAirborne (exit 2) naming it."""
    flying = []
    for v in vs.values():
        if not v.ok:
            continue
        st = await latest_status(v.link)
        if airborne(st):
            flying.append(f"vehicle {v.plan.vehicle_id} ({v.link.name}) is already in the air "
                          f"({st.flight_mode})")
    if flying:
        raise VehicleAirborne("; ".join(flying) + ": refusing to upload and restart its mission "
                              "from item 0 (no --restart: let it finish or land it first)")


async def check_battery(v: FlyVehicle, opts: FlyOptions) -> None:
    """Before arming: the first battery report against the planned flight time (take-off,
    transit, PX4's stroke time, landing / RTL: `mission.safety.flight_time_s`). Raises
    BatteryRefused (the vehicle is left out, the others fly). A report without a charge
    (voltage only) is recorded and let through; no report within the timeout refuses
    (`gcs_plugin.preflight.battery`, shared with the live loop)."""
    from gcs_plugin.preflight.battery import battery_verdict, first_battery_sample
    from mission.config import SafetyLimits
    from mission.errors import SafetyError
    from mission.px4_tuning import px4_stroke_time_s
    from mission.safety import flight_time_s

    link = v.link
    sample = await first_battery_sample(link, opts.battery_timeout_s)
    timing = stroke_timing(v)
    painting_s = 0.0
    if timing is not None:
        wp, _, radius = timing
        painting_s = px4_stroke_time_s(wp, None if opts.tune else {}, radius)
    limits = SafetyLimits(endurance_s=opts.endurance_s,
                          battery_reserve_frac=opts.battery_reserve_frac)
    try:
        phases = flight_time_s(v.plan.items, v.origin, painting_s, limits,
                               v.plan.cruise_speed_m_s)
    except SafetyError as exc:  # a virtual DronePaintError: re-raise as a real one
        raise BatteryRefused(link.name, "battery check", str(exc)) from exc
    try:
        v.battery = battery_verdict(link.name, v.plan.vehicle_id, sample, phases, limits)
    except BatteryRefused as exc:
        v.battery = exc.record
        raise
