"""`dronepaint fly PLAN_DIR (--connect URL[,URL…] | --ports A-B) [--network N=PORTS|URLS …]
[--land-at-end] [--log DIR] [--mode mission|offboard]`: fly what `dronepaint plan` wrote.

Reads `PLAN_DIR/vehicle_<id>.plan` (each with its MAVLink network and system id), connects to
every URL of every network (`--ports` / `--connect` are network 0; links from
`links.px4.px4_links`: MAVSDK up to 12 vehicles, pymavlink beyond), maps each network's vehicles
to that network's plan slots by where they stand (`preflight.home_check`), flies (see
`gcs_plugin.swarm.flight`), shows rich progress bars, and writes `DIR/flight_<id>.csv` and
`DIR/fly_summary.json` (DIR = --log, default PLAN_DIR). Exit 1 if any vehicle failed.

Before uploading, when 2+ vehicles fly, the separation between them is re-checked on
`PLAN_DIR/vehicle_<id>.trajectory.csv` (written by `dronepaint plan`) against the plan's limit
(summary.json `min_separation_limit_m`, else 1.5 m): a violation is exit 2, nothing uploaded.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
from pathlib import Path

from gcs_plugin.cli.flight_args import (
    add_battery_check_arguments,
    add_rtk_arguments,
    battery_check_options,
    parse_networks,
    rtk_session,
)
from gcs_plugin.cli.fly_interrupt import interruptible
from gcs_plugin.cli.fly_plans import load_plans, skip_slots
from gcs_plugin.cli.indoor_args import add_indoor_arguments
from gcs_plugin.errors import DRONEPAINT_ERRORS, UsageError
from gcs_plugin.flight_defaults import (
    DRAG_PER_S,
    MIN_SEPARATION_M,
    MISSION_TIMEOUT_S,
    MODE,
    OFFBOARD_RATE_HZ,
    SEPARATION_BUFFER_M,
    TIMING_TOLERANCE_S,
    corridor_for,
)
from gcs_plugin.preflight.home_check import DEFAULT_HOME_TOLERANCE_M
from gcs_plugin.swarm.fleet import DropoutPolicy


def register(subparsers) -> None:
    p = subparsers.add_parser("fly", help="fly planned missions on PX4 vehicles (or simulated)",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("plan_dir", metavar="PLAN_DIR", type=Path)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--connect", metavar="URL[,URL...]",
                   help="connection URLs (network 0), e.g. udpin://0.0.0.0:14540")
    g.add_argument("--ports", metavar="A-B",
                   help="UDP ports to listen on (udpin://0.0.0.0:P; network 0), e.g. "
                        "14540-14542")
    g.add_argument("--crazyflie", metavar="URI[,URI...]",
                   help="fly Crazyflies instead (radio://0/80/2M/E7E7E7E7E7, udp://HOST:PORT); "
                        "see gcs_plugin.indoor.crazyflie_fly")
    p.add_argument("--network", action="append", default=[], metavar="N=PORTS|URLS",
                   help="MAVLink network N's vehicles (repeatable; the plan gives each vehicle a "
                        "network, mission.networks): N=A-B listens on those UDP ports, "
                        "N=URL[,URL...] connects there; vehicles are matched to the plan's slots "
                        "of their own network")
    add_indoor_arguments(p)
    p.add_argument("--cf-broadcast", metavar="URI",
                   help="Crazyflie: broadcast URI for the synchronized start (simulator: udp://)")
    p.add_argument("--no-land", action="store_true", help="Crazyflie: hover at the end")
    p.add_argument("--mode", choices=("mission", "offboard"), default=MODE,
                   help="mission (default; survives link loss) or offboard (most precise)")
    _add_end_options(p)
    _add_slot_options(p)
    _add_guard_options(p)
    _add_timing_options(p)
    add_rtk_arguments(p)
    # links.px4.LINK_KINDS (not imported here: MAVSDK loads only when a command flies)
    p.add_argument("--mavsdk", choices=("auto", "per_vehicle", "pooled", "pymavlink"),
                   default="auto",
                   help="the MAVLink library: MAVSDK with one instance per vehicle up to 12 "
                        "vehicles, pymavlink beyond (auto, default); per_vehicle; pooled (8 "
                        "shared MAVSDK instances; each network's links take its plans' system "
                        "ids in order); pymavlink (README: why MAVSDK does not fly 100)")
    add_battery_check_arguments(
        p, "before arming, a vehicle whose reported charge cannot cover the planned flight plus "
           "the reserve is refused")
    p.set_defaults(func=run)


def _add_end_options(p: argparse.ArgumentParser) -> None:
    """How the flight ends: --land-at-end, --on-abort, --abort-hold, --low-battery."""
    p.add_argument("--land-at-end", action="store_true",
                   help="land every vehicle still in the air at the end (finished or not)")
    p.add_argument("--on-abort", choices=("land", "rtl", "hold"), default="land",
                   help="what a vehicle still in the air gets when the flight ends without "
                        "--land-at-end, fails, is interrupted (SIGINT/SIGTERM) or loses a "
                        "vehicle: hold, then land (default) or RTL after --abort-hold; "
                        "hold = hold and leave it to the operator")
    p.add_argument("--abort-hold", type=float, default=10.0, metavar="S",
                   help="hold this long before the --on-abort landing / RTL (default 10)")
    p.add_argument("--low-battery", choices=("rtl", "land"), default="rtl",
                   help="mid-flight, a vehicle whose charge falls below --battery-reserve "
                        "returns (default) or lands; the others follow --policy")


def _add_slot_options(p: argparse.ArgumentParser) -> None:
    """Which vehicle flies which plan, where parameters and logs go: --params-dir,
    --home-tolerance, --skip-slots, --log."""
    p.add_argument("--params-dir", metavar="DIR", type=Path,
                   help="where each vehicle's own PX4 parameters are saved before tuning, "
                        "params_saved_sys<ID>.json (params_saved_net<N>_sys<ID>.json on "
                        "network N > 0; default PLAN_DIR)")
    p.add_argument("--home-tolerance", type=float, default=DEFAULT_HOME_TOLERANCE_M, metavar="M",
                   help="refuse (exit 2, nothing armed) when a vehicle stands farther than M "
                        "metres from its plan slot's home (default 1, for RTK); vehicles are "
                        "matched to slots by where they stand")
    p.add_argument("--skip-slots", metavar="ID[,ID...]",
                   help="plan vehicle ids (or ranges A-B) to leave out when fewer vehicles fly "
                        "than the plan has")
    p.add_argument("--log", metavar="DIR", type=Path, help="where to write logs (default PLAN_DIR)")


def _add_guard_options(p: argparse.ArgumentParser) -> None:
    """What holds the swarm: --policy, --corridor, --separation-buffer, --timing-tolerance."""
    p.add_argument("--policy", default="hold_all",
                   help="when a vehicle drops out: hold_all (default), return_all or continue")
    p.add_argument("--corridor", type=float, default=None, metavar="M",
                   help="hold a vehicle farther than M metres from its planned path (default "
                        "min(1, (separation - buffer) / 2): 0.6 m for the outdoor 1.5 m)")
    p.add_argument("--separation-buffer", type=float, default=SEPARATION_BUFFER_M, metavar="M",
                   help="the live guard holds every vehicle when two close below the plan's "
                        f"minimum separation less M metres (default {SEPARATION_BUFFER_M:g})")
    p.add_argument("--timing-tolerance", type=float, default=TIMING_TOLERANCE_S, metavar="S",
                   help="mission mode: separation is verified for every timing within S seconds "
                        "of PX4's own timing model, and the swarm is held live when a vehicle "
                        f"drifts further (default {TIMING_TOLERANCE_S:g})")


def _add_timing_options(p: argparse.ArgumentParser) -> None:
    """The flight's timing and stream: --timeout, --offboard-rate, --drag, --start-lead,
    --no-tune."""
    p.add_argument("--timeout", type=float, default=MISSION_TIMEOUT_S, metavar="S",
                   help=f"give up on a mission after S seconds (default {MISSION_TIMEOUT_S:g})")
    p.add_argument("--offboard-rate", type=float, default=OFFBOARD_RATE_HZ, metavar="HZ",
                   help=f"offboard setpoint rate, 20..50 Hz (default {OFFBOARD_RATE_HZ:g})")
    p.add_argument("--drag", type=float, default=DRAG_PER_S, metavar="PER_S",
                   help="offboard: drag feed-forward coefficient of the vehicle type, "
                        "acc += PER_S * vel, stroke and transit (default "
                        f"{DRAG_PER_S:g}, for SIH-like quadrotors; set 0 for other airframes)")
    p.add_argument("--start-lead", type=float, default=0.5, metavar="S",
                   help="start every mission S seconds after arming, all at one instant")
    p.add_argument("--no-tune", action="store_true",
                   help="do not set (and restore) the PX4 parameters for the stroke (mission: "
                        "mission.px4_tuning; offboard: MPC_XY_P); the offboard-loss action is "
                        "set either way")


async def wait_for_fix(args, links, ids, console) -> dict:
    """Connect every link and wait for the required fix (before the home check: with metre
    error on a 3-D fix a vehicle cannot be placed within the RTK home tolerance). FixTooLow
    (exit 2) closes the links; nothing was armed."""
    from gcs_plugin.rtk.fix import require_fix

    res = await asyncio.gather(*(link.connect(args.connect_timeout) for link in links),
                               return_exceptions=True)
    if any(isinstance(r, BaseException) for r in res):
        return {}   # the home check names who does not answer; fly_swarm checks the fix too
    console.print(f"waiting up to {args.fix_wait:g} s for GPS fix {args.require_fix}…")
    try:
        return await require_fix(links, args.require_fix, args.fix_wait, ids)
    except DRONEPAINT_ERRORS:
        for link in links:
            with contextlib.suppress(Exception):
                await link.close()
        raise


async def _fly(args, networks: dict[int, list[str]], plans: dict, log_dir: Path) -> dict:
    from rich.console import Console

    from gcs_plugin.plan_io.trajectory_files import plan_light
    from gcs_plugin.preflight.lights import px4_light_kwargs

    console = Console(stderr=True)
    closers: list = []
    try:
        links = _network_links(args, networks, plans, px4_light_kwargs(plan_light(args.plan_dir)),
                               closers)
        first_home = next((p.home for p in plans.values() if p.home is not None), None)
        every = [link for net in links.values() for link in net]
        rtk = rtk_session(args, every, first_home, console.print)
        async with rtk or contextlib.nullcontext():
            summary = await _fly_links(args, links, plans, log_dir, console, rtk)
        return summary
    finally:
        for closer in closers:
            closer.close()


def _network_links(args, networks: dict[int, list[str]], plans: dict, link_kw: dict,
                   closers: list) -> dict[int, list]:
    """Each network's links (`links.px4.px4_links`, one library for all of them, chosen by the
    vehicles of every network together); what must be closed afterwards goes to `closers`."""
    from gcs_plugin.links.px4 import link_kind, px4_links

    kind = link_kind(args.mavsdk, sum(len(u) for u in networks.values()))
    out = {}
    for net, urls in networks.items():
        ids = None
        if kind == "pooled":  # shared instances tell vehicles apart by system id, in plan order
            ids = sorted(p.system_id for p in plans.values() if p.network == net)[: len(urls)]
            if len(ids) < len(urls):
                raise UsageError(f"network {net}: {len(urls)} URLs but the plan has "
                                 f"{len(ids)} vehicles there")
        links, closer = px4_links(urls, ids, mavsdk=kind, network=net, **link_kw)
        if closer is not None:
            closers.append(closer)
        out[net] = links
    return out


async def _fly_links(args, links_by_network: dict[int, list], plans: dict, log_dir: Path,
                     console, rtk) -> dict:
    from gcs_plugin.plan_io.trajectory_files import plan_separation_limit_m
    from gcs_plugin.rtk.fix import FixTooLow
    from gcs_plugin.swarm.flight import fly_swarm

    links = [link for net in links_by_network.values() for link in net]
    console.print(f"connecting to {len(links)} vehicle(s) on network(s) "
                  f"{', '.join(map(str, links_by_network))}…")
    try:
        await wait_for_fix(args, links, None, console)
    except FixTooLow as exc:
        if rtk is None:
            raise
        st = rtk.source.status
        state = "connected" if st.connected else f"down: {st.last_error}"
        raise FixTooLow(f"{exc} [RTK source {st.source}: {st.frames} frames, {state}]") from None
    pairs, slots = await _pair(args, links_by_network, plans, console)
    await _recheck_separation(args, pairs, console)
    opts = _fly_options(args, plan_separation_limit_m(args.plan_dir, MIN_SEPARATION_M))

    def extras() -> dict:  # in every fly_summary.json written, the last one too
        return {"slots": slots.to_json(), **({"rtk": rtk.to_json()} if rtk else {})}

    with _FlightProgress(pairs, console) as on_update:
        return await fly_swarm(pairs, opts, log_dir=log_dir, on_update=on_update,
                               extras=extras)


async def _pair(args, links_by_network, plans, console):
    """Vehicles to plan slots, each network on its own (`preflight.home_check`), printed."""
    from gcs_plugin.preflight.home_check import pair_by_network

    pairs, slots = await pair_by_network(
        links_by_network, plans, tolerance_m=args.home_tolerance,
        skip=skip_slots(args.skip_slots), connect_timeout_s=args.connect_timeout)
    for plan, link in pairs[:SHOWN_VEHICLES]:
        console.print(f"{link.name} stands {slots.distance_m[link.name]:.2f} m from the home "
                      f"of vehicle_{plan.vehicle_id}: it flies vehicle_{plan.vehicle_id}")
    if len(pairs) > SHOWN_VEHICLES:
        worst = max(slots.distance_m.values())
        console.print(f"… {len(pairs) - SHOWN_VEHICLES} more: every vehicle within "
                      f"{worst:.2f} m of its slot's home (fly_summary.json slots)")
    return pairs, slots


#: up to this many vehicles fly prints each one's slot and shows a progress bar per vehicle;
#: beyond, one bar for the swarm (a bar per vehicle of 300 costs the event loop its time)
SHOWN_VEHICLES = 20


class _FlightProgress:
    """rich progress: a bar per vehicle, or one for the swarm past SHOWN_VEHICLES; entering
    gives the `on_update(name, track)` for `fly_swarm`."""

    def __init__(self, pairs, console) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TextColumn("{task.fields[state]}"),
                                 console=console)
        self.pairs = pairs
        self.swarm = len(pairs) > SHOWN_VEHICLES
        self.done: dict[str, int] = {}
        self.states: dict[str, str] = {}

    def __enter__(self):
        p = self.progress.__enter__()
        if self.swarm:
            total = sum(len(plan.items) for plan, _ in self.pairs)
            self.bar = p.add_task(f"{len(self.pairs)} vehicles, mission items", total=total,
                                  state="")
        else:
            self.bars = {link.name: p.add_task(f"vehicle {plan.vehicle_id} ({link.name})",
                                               total=len(plan.items), state="")
                         for plan, link in self.pairs}
        return self.on_update

    def on_update(self, name, tr) -> None:
        if self.swarm:
            self.done[name], self.states[name] = tr.items_reached, tr.state.value
            counts = {s: list(self.states.values()).count(s) for s in set(self.states.values())}
            self.progress.update(self.bar, completed=sum(self.done.values()),
                                 state=", ".join(f"{n} {s}" for s, n in sorted(counts.items())))
        elif name in self.bars:
            mode = tr.status.flight_mode if tr.status else ""
            self.progress.update(self.bars[name], completed=tr.items_reached,
                                 state=f"{tr.state.value} {mode}")

    def __exit__(self, *exc) -> None:
        self.progress.__exit__(*exc)


def _fly_options(args, min_sep: float):
    """FlyOptions from the command line (`min_sep`: the plan's separation limit)."""
    from gcs_plugin.swarm.flight import FlyOptions

    return FlyOptions(mode=args.mode, land_at_end=args.land_at_end,
                      policy=DropoutPolicy.parse(args.policy),
                      corridor_m=args.corridor if args.corridor is not None
                      else corridor_for(min_sep, args.separation_buffer),
                      separation_buffer_m=args.separation_buffer,
                      timing_tolerance_s=args.timing_tolerance,
                      timeout_s=args.timeout, offboard_rate_hz=args.offboard_rate,
                      tune=not args.no_tune, start_lead_s=args.start_lead,
                      drag_coeff=args.drag,
                      endurance_s=battery_check_options(args)[0],
                      battery_reserve_frac=args.battery_reserve,
                      min_separation_m=min_sep, require_fix=args.require_fix,
                      fix_wait_s=args.fix_wait,
                      **_safety_options(args))


async def _recheck_separation(args, pairs, console) -> None:
    """Before anything is uploaded: the separation between the vehicles about to fly, on their
    `vehicle_<id>.trajectory.csv` files (when 2+ fly and the files are there). A violation
    closes the links and raises (exit 2)."""
    from gcs_plugin.plan_io.trajectory_files import recheck_separation

    ids = [plan.vehicle_id for plan, _ in pairs]
    try:
        rep = recheck_separation(args.plan_dir, ids)
    except DRONEPAINT_ERRORS:
        for _, link in pairs:
            with contextlib.suppress(Exception):
                await link.close()
        raise
    if rep is not None:
        missing = f" (no trajectory file for {rep['missing']})" if rep["missing"] else ""
        console.print(f"separation re-checked for vehicles {rep['vehicles']}: minimum "
                      f"{rep['min_separation_m']} m ≥ {rep['limit_m']} m{missing}")


#: (option, attribute, low, high, low inclusive, unit): every numeric `fly` option's range.
#: NaN fails every comparison and so every range.
NUMERIC_RANGES = (
    ("--corridor", "corridor", 0.0, 100.0, False, "m"),
    ("--separation-buffer", "separation_buffer", 0.0, 10.0, True, "m"),
    ("--timing-tolerance", "timing_tolerance", 0.0, 600.0, True, "s"),
    ("--timeout", "timeout", 0.0, 86400.0, False, "s"),
    ("--offboard-rate", "offboard_rate", 1.0, 50.0, True, "Hz"),
    ("--start-lead", "start_lead", 0.0, 10.0, True, "s (PX4 disarms after ~10 s)"),
    ("--drag", "drag", 0.0, 5.0, True, "per second"),
    ("--abort-hold", "abort_hold", 0.0, 600.0, True, "s"),
    ("--home-tolerance", "home_tolerance", 0.0, 100.0, False, "m"),
    ("--fix-wait", "fix_wait", 0.0, 3600.0, True, "s"),
)


def check_numeric_options(args: argparse.Namespace) -> None:
    """Every numeric option inside its range (UsageError naming it: exit 2)."""
    for flag, attr, lo, hi, lo_incl, unit in NUMERIC_RANGES:
        v = getattr(args, attr, None)
        if v is None:
            continue
        ok = (lo <= v <= hi) if lo_incl else (lo < v <= hi)
        if not ok:
            bound = "[" if lo_incl else "("
            raise UsageError(f"{flag} must be in {bound}{lo:g}, {hi:g}] {unit}, got {v}")
    battery_check_options(args)


def _safety_options(args) -> dict:
    """FlyOptions for the end of the flight, mid-flight battery and saved parameters."""
    from gcs_plugin.swarm.end_action import EndAction

    return {"on_abort": EndAction(args.on_abort), "abort_hold_s": args.abort_hold,
            "low_battery": {"rtl": "return", "land": "land"}[args.low_battery],
            "params_dir": args.params_dir or args.plan_dir}


def run(args) -> int:
    if getattr(args, "crazyflie", None):
        from gcs_plugin.indoor.crazyflie_fly import run_fly

        if args.network:
            raise UsageError("--network is for MAVLink vehicles, not --crazyflie")
        return run_fly(args)
    networks = parse_networks(args.connect, args.ports, args.network)
    check_numeric_options(args)
    DropoutPolicy.parse(args.policy)
    if args.rtk:
        from gcs_plugin.rtk.spec import parse_rtk_spec

        parse_rtk_spec(args.rtk)   # a bad --rtk is exit 2 before any link is opened
    plans = load_plans(args.plan_dir)
    from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log

    route_mavsdk_log("WARN")  # MAVSDK's own lines go to Python logging, not stdout
    args.connect_timeout = getattr(args, "connect_timeout", 30.0)
    log_dir = args.log or args.plan_dir
    summary = asyncio.run(interruptible(_fly(args, networks, plans, log_dir)))
    for v in summary["vehicles"]:
        print(_vehicle_line(v), file=sys.stderr if not v["ok"] else sys.stdout)
    if len(summary["vehicles"]) > 1:
        ok = sum(1 for v in summary["vehicles"] if v["ok"])
        print(f"{ok} of {len(summary['vehicles'])} vehicles ok")
    print(f"start spread {summary['start_spread_s']} s; summary in {log_dir / 'fly_summary.json'}")
    return 1 if summary["failed"] else 0


def _vehicle_line(v: dict) -> str:
    """One vehicle's outcome as `fly` prints it (fly_summary.json's "vehicles" entry)."""
    dev = v["deviation_mean_m"]
    line = f"vehicle {v['id']}: {v['state']}"
    if v["items_reached"] is not None:
        line += f", items {v['items_reached']}/{v['items_total']}"
    if dev is not None:
        line += f", deviation mean {dev:.3f} m max {v['deviation_max_m']:.3f} m"
    if v.get("end") and v["end"]["steps"]:
        line += f", end: {' → '.join(v['end']['steps'])} ({v['end']['result']})"
    if not v["ok"]:
        line += f" — FAILED: {v['reason']}"
    return line
