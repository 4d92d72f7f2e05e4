"""`dronepaint sim`: run a fleet of simulated PX4 vehicles on PX4 SITL's ports until stopped.

    dronepaint sim (--vehicles N [--origin LAT,LON,ALT] [--spacing M] | --plan PLAN_DIR
                   [--network N]) [--base-port P] [--gcs-port G] [--speedup K]
                   [--dynamics pointmass|jsbsim]
                   [--faults SPEC] [--log DIR] [--seed S] [--telemetry-hz HZ] [--duration S]
                   [--light-output N] [--param NAME=VALUE ...] [--accept-servo]
                   [--gnss rtk-fixed|corrections]

Vehicle i (0-based) has system id i+1 and sends to 127.0.0.1:P+i (P default 14540: connect with
`udpin://0.0.0.0:1454i`) and to 127.0.0.1:G if --gcs-port is given. With --plan, one vehicle per
PLAN_DIR/vehicle_<id>.plan stands at that plan's plannedHomePosition with the plan's MAVLink
address (network, system id; `mission.networks`; <id> on network 0 in plans from before
networks): each network's vehicles in system-id order, the i-th sending to its network's base
port + i; --network N runs network N alone from P (one `dronepaint sim` per network), else
network k starts at P + 256·k; --part K/M runs the K-th of M parts of them (same ports), for a
fleet too large for one process; with several networks the logs go to DIR/network_<k>/.
Parameters start at PX4's defaults (PWM_MAIN_FUNCn 0 beyond the motors: no light output, as a
fresh PX4); --light-output N sets PWM_MAIN_FUNC<N> = 301 ("Peripheral via Actuator
Set 1"), --param sets any parameter, like PX4 SITL's PX4_PARAM_<NAME>; --accept-servo makes the
vehicles take DO_SET_SERVO, which PX4 rejects. SIGINT / SIGTERM (or
--duration seconds of wall time) stop it cleanly; flight logs are flushed then. Prints one
status line on start and one summary line on stop to stderr (the CLI talks, the library not).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from gcs_plugin.cli.arg_types import PORT, SEED, float_in, int_in
from gcs_plugin.errors import UsageError
from sim_harness.errors import SimConfigError
from sim_harness.faults import parse_fault_spec

DYNAMICS = ("pointmass", "jsbsim")
#: with several networks in one `dronepaint sim`, network k sends from --base-port + k * this
NETWORK_PORT_STRIDE = 256


def _origin(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--origin must be LAT,LON,ALT, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"--origin {text!r}: latitude/longitude out of range")
    if not -500.0 <= alt <= 9000.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"--origin {text!r}: altitude must be in [-500, 9000] "
                                         "m AMSL")
    return lat, lon, alt


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sim",
        help="run simulated PX4 vehicles (MAVLink on PX4 SITL's ports)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Fault SPEC: '1:loss=20,latency=50ms;2:outage=10-20;3:gps_loss=30;"
        "*:battery=0.2@60;2:silent=40;1:reject_mission;3:battery_unknown' (ids are system ids, "
        "times vehicle s; battery_unknown[=T]: charge reported as unknown, MAVLink "
        "battery_remaining -1, voltage kept; see sim_harness.faults).",
    )
    p.add_argument("--vehicles", type=int_in(1, 250), default=None,
                   help="number of vehicles (default 1, or one per plan with --plan)")
    _add_plan_options(p)
    p.add_argument("--light-output", type=int_in(1, 16), default=None, metavar="N",
                   help="give output N the function 'Peripheral via Actuator Set 1' "
                        "(PWM_MAIN_FUNC<N> = 301; default: PX4's 0, no light output)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a PX4 parameter at start (repeatable), like PX4_PARAM_<NAME>")
    p.add_argument("--accept-servo", action="store_true",
                   help="accept DO_SET_SERVO (183) like autopilots that support it (PX4 does not)")
    p.add_argument("--origin", type=_origin, default=(47.397742, 8.545594, 488.0),
                   help="grid origin LAT,LON,ALT_AMSL (default 47.397742,8.545594,488)")
    p.add_argument("--spacing", type=float_in(0, 10000, unit="m", lo_open=True),
                   default=5.0, help="home grid spacing, m (default 5)")
    p.add_argument("--base-port", type=PORT, default=14540, help="vehicle i sends to P+i")
    p.add_argument("--gcs-port", type=PORT, default=None,
                   help="also send to this port (e.g. 14550)")
    p.add_argument("--speedup", type=float_in(0, 1000, lo_open=True, allow_inf=True), default=1.0,
                   help="virtual clock rate vs wall time; 'inf' = as fast as possible")
    p.add_argument("--dynamics", choices=DYNAMICS, default="pointmass")
    p.add_argument("--faults", default="", metavar="SPEC", help="fault injection spec")
    p.add_argument("--log", default=None, metavar="DIR", help="write DIR/vehicle_<id>.csv")
    p.add_argument("--gnss", choices=("rtk-fixed", "corrections"), default="rtk-fixed",
                   help="rtk-fixed (default): RTK fixed from the start; corrections: a 3-D fix "
                        "with metre-level error until RTCM3 corrections (GPS_RTCM_DATA) bring "
                        "RTK float, then fixed (sim_harness.gnss; fault corrections_lost=T)")
    p.add_argument("--noise", type=_noise, default=0.0, metavar="none|rtk|M",
                   help="position-estimate noise the vehicles fly on, 1-sigma horizontal metres "
                        "(vertical 1.5x): none (default), rtk = 0.02 as PX4 SITL's --noise rtk "
                        "(GPS 2 cm), or a number up to 5")
    p.add_argument("--seed", type=SEED, default=0, help="seed of all randomness (default 0)")
    p.add_argument("--telemetry-hz", type=float_in(0, 500, unit="Hz", lo_open=True), default=10.0,
                   help="position/attitude stream rate, Hz of vehicle time (default 10)")
    p.add_argument("--duration", type=float_in(0, 1e6, unit="s", lo_open=True), default=None,
                   help="stop after this many wall seconds (default: run until SIGINT/SIGTERM)")
    p.add_argument("--crazyflies", type=int_in(0, 100), default=0, metavar="N",
                   help="run N simulated Crazyflies (CRTP over UDP, udp://127.0.0.1:P+i, "
                        "P default 19850) instead of PX4 vehicles")
    p.add_argument("--cf-host", default="127.0.0.1", metavar="ADDR",
                   help="address the simulated Crazyflies bind (default 127.0.0.1; cflib's scan "
                        "looks at $SCAN_ADDRESS, default 127.0.0.1)")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class SimNetwork:
    """One MAVLink network of simulated vehicles (or the part of it this process runs): its
    system ids (in order), their homes, the port each sends to, and where its logs go (None:
    not logged)."""

    network: int
    system_ids: list[int]
    homes: list[tuple[float, float, float]]
    ports: list[int]
    log_dir: Path | None


def _add_plan_options(p: argparse.ArgumentParser) -> None:
    """--plan, --network, --part: the vehicles of a plan, by MAVLink network."""
    p.add_argument("--plan", default=None, metavar="PLAN_DIR",
                   help="one vehicle at the plannedHomePosition of each "
                        "PLAN_DIR/vehicle_<id>.plan, with the plan's network and system id "
                        "(<id> in plans from before networks)")
    p.add_argument("--network", type=int_in(0, 255), default=None, metavar="N",
                   help="with --plan: run only network N's vehicles, from --base-port (default: "
                        f"every network, network k from --base-port + {NETWORK_PORT_STRIDE}·k)")
    p.add_argument("--part", type=_part, default=(1, 1), metavar="K/M",
                   help="with --plan: run the K-th of M equal parts of each network's vehicles "
                        "(in system-id order, each on its own port as without --part), so that "
                        "M processes share a large fleet (e.g. --part 2/3)")


def _plan_networks(plan_dir: str) -> dict[int, tuple[list[int], list[tuple[float, ...]]]]:
    """{network: (system ids, homes)} of PLAN_DIR/vehicle_<id>.plan, each network in system-id
    order (`mission.networks`; a plan from before networks is network 0, ids = vehicle ids);
    UsageError when there are none or an address is not unique."""
    from mission.errors import PlanError
    from mission.files import read_plan
    from mission.networks import address_of, by_network

    folder = Path(plan_dir)
    found = []
    for f in folder.glob("vehicle_*.plan"):
        stem = f.stem.removeprefix("vehicle_")
        if stem.isdigit():
            found.append((int(stem), f))
    if not found:
        raise UsageError(f"--plan {plan_dir}: no vehicle_<id>.plan files")
    addresses, homes = {}, {}
    for vid, f in sorted(found):
        try:
            pf = read_plan(f)
            addresses[vid] = address_of(vid, *(pf.mavlink or (None, None)))
            nets = by_network(addresses)
        except (PlanError, OSError) as exc:
            raise UsageError(f"--plan: {f}: {exc}") from exc
        homes[vid] = (pf.home.lat_deg, pf.home.lon_deg, pf.home.alt_amsl_m)
    return {net: ([addresses[v].system_id for v in vids], [homes[v] for v in vids])
            for net, vids in nets.items()}


def _networks(args: argparse.Namespace) -> list[SimNetwork]:
    """The networks this sim runs: --plan's (or the one --network names), else one network 0
    of --vehicles on the home grid. Network k's logs go to LOG/network_<k>/ when the plan has
    several networks, else to LOG/."""
    log = Path(args.log) if args.log else None
    if args.plan is None:
        if args.network not in (None, 0):
            raise UsageError("--network needs --plan (without it the sim is network 0)")
        n = args.vehicles or 1
        if args.part != (1, 1):
            raise UsageError("--part needs --plan")
        return [SimNetwork(0, list(range(1, n + 1)), [],
                           list(range(args.base_port, args.base_port + n)), log)]
    plan = _plan_networks(args.plan)
    several = len(plan) > 1
    if args.network is not None and args.network not in plan:
        raise UsageError(f"--network {args.network}: the plan's networks are {sorted(plan)}")
    chosen = [args.network] if args.network is not None else sorted(plan)
    out = []
    for net in chosen:
        ids, homes = plan[net]
        base = args.base_port if args.network is not None else args.base_port + \
            NETWORK_PORT_STRIDE * net
        k, m = args.part
        lo, hi = (k - 1) * len(ids) // m, k * len(ids) // m
        if lo < hi:
            out.append(SimNetwork(net, ids[lo:hi], homes[lo:hi],
                                  list(range(base + lo, base + hi)),
                                  (log / f"network_{net}") if log and several else log))
    total = sum(len(plan[net][0]) for net in chosen)
    if args.vehicles is not None and args.vehicles != total:
        raise UsageError(f"--vehicles {args.vehicles} but --plan has {total} plans"
                         + (f" on network {args.network}" if args.network is not None else ""))
    if not out:
        raise UsageError(f"--part {k}/{m}: no vehicle in this part")
    return out


def _params(args: argparse.Namespace) -> dict[str, float]:
    """The --param NAME=VALUE list and --light-output as a parameter dict."""
    from sim_harness.params import PX4_PARAMS

    out: dict[str, float] = {}
    for text in args.param:
        name, sep, value = text.partition("=")
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or name not in PX4_PARAMS or not math.isfinite(v):
            raise UsageError(f"--param {text!r}: need NAME=VALUE with a known PX4 parameter "
                             "and a finite number")
        out[name] = v
    if args.light_output is not None:
        out[f"PWM_MAIN_FUNC{args.light_output}"] = 301.0
    return out


def _validate(args: argparse.Namespace) -> None:
    """Checks across options (each numeric option is range-checked by its argparse type)."""
    args.networks = _networks(args)
    args.params = _params(args)
    for net in args.networks:
        if net.ports[0] < 1 or net.ports[-1] > 65535:
            where = f" (network {net.network} at {net.ports[0]})" if args.plan else ""
            raise UsageError(f"--base-port {args.base_port}{where} + {len(net.system_ids)} "
                             f"vehicles leaves 1..65535")
    try:
        spec = parse_fault_spec(args.faults)
    except SimConfigError as exc:
        raise UsageError(f"--faults: {exc}") from exc
    ids = {i for net in args.networks for i in net.system_ids}
    unknown = [k for k in spec if k != "*" and int(k) not in ids]
    if unknown:
        raise UsageError(f"--faults names vehicles {unknown}, the fleet has system ids "
                         f"{sorted(ids)}")


def _part(text: str) -> tuple[int, int]:
    """--part K/M → (K, M), 1 <= K <= M <= 64 (argparse type)."""
    k, sep, m = text.partition("/")
    if not (sep and k.isdigit() and m.isdigit() and 1 <= int(k) <= int(m) <= 64):
        raise argparse.ArgumentTypeError(f"{text!r} is not K/M with 1 <= K <= M <= 64")
    return int(k), int(m)


def _noise(text: str) -> float:
    """--noise none|rtk|M → 1-sigma metres (argparse type)."""
    named = {"none": 0.0, "rtk": 0.02}
    if text in named:
        return named[text]
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not none, rtk or a number of metres"
                                         ) from None
    if not 0.0 <= v <= 5.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not in [0, 5] m")
    return v


def _fleet(args: argparse.Namespace, net: SimNetwork):
    """The Fleet of one network (faults by system id, for the ids this network has)."""
    from sim_harness.faults import parse_fault_spec
    from sim_harness.fleet import Fleet

    spec = {k: v for k, v in parse_fault_spec(args.faults).items()
            if k == "*" or int(k) in net.system_ids}
    return Fleet(
        len(net.system_ids), origin=args.origin, spacing_m=args.spacing,
        ports=net.ports, gcs_port=args.gcs_port, speedup=args.speedup,
        dynamics=args.dynamics, faults=spec or None, log_dir=net.log_dir, seed=args.seed,
        telemetry_hz=args.telemetry_hz, homes=net.homes or None, system_ids=net.system_ids,
        params=args.params, accept_servo=args.accept_servo,
        gnss=getattr(args, "gnss", "rtk-fixed"), gps_noise_m=args.noise,
    )


def _started_line(args: argparse.Namespace, net: SimNetwork, fleet) -> str:
    n = len(fleet.system_ids)
    ports = f"{fleet.ports[0]}..{fleet.ports[-1]}" if n > 1 else fleet.ports[0]
    ids = fleet.system_ids
    id_text = f"{ids[0]}..{ids[-1]}" if n > 1 and ids == list(range(ids[0], ids[-1] + 1)) \
        else ",".join(map(str, ids))
    where = f"network {net.network}: " if args.plan is not None else ""
    return (f"dronepaint sim: {where}{n} vehicle(s), system ids {id_text}, sending to udp ports "
            f"{ports}" + (f" and {args.gcs_port}" if args.gcs_port else "")
            + f", speedup {args.speedup:g}")


async def _serve(args: argparse.Namespace) -> int:
    fleets = [(net, _fleet(args, net)) for net in args.networks]
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        async with contextlib.AsyncExitStack() as stack:
            for net, fleet in fleets:
                await stack.enter_async_context(fleet)
                print(_started_line(args, net, fleet), file=sys.stderr, flush=True)
            if args.speedup != 1.0:
                print("dronepaint sim: note: offboard from a ground station needs --speedup 1 "
                      "(its setpoints run on wall time; PX4 SITL runs in real time only)",
                      file=sys.stderr, flush=True)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=args.duration)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    for net, fleet in fleets:
        where = f"network {net.network} " if len(fleets) > 1 else ""
        print(f"dronepaint sim: {where}stopped at vehicle time {fleet.t_s:.1f} s "
              f"(real-time factor {fleet.real_time_factor():.2f}, worst lag "
              f"{fleet.loop_lag_max_s * 1000:.0f} ms)"
              + (f", logs in {net.log_dir}" if net.log_dir else ""), file=sys.stderr, flush=True)
    return 0


def run(args: argparse.Namespace) -> int:
    if getattr(args, "crazyflies", 0):
        from gcs_plugin.indoor.crazyflie_sim import run_crazyflie_sim

        return run_crazyflie_sim(args)
    _validate(args)
    if math.isinf(args.speedup) and args.duration is None:
        raise UsageError("--speedup inf needs --duration (it would run away from any client)")
    return asyncio.run(_serve(args))
