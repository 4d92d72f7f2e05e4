"""`dronepaint sim`: run a fleet of simulated PX4 vehicles on PX4 SITL's ports until stopped.

    dronepaint sim --vehicles N [--origin LAT,LON,ALT] [--spacing M] [--base-port P]
                   [--gcs-port G] [--speedup K] [--dynamics pointmass|jsbsim]
                   [--faults SPEC] [--log DIR] [--seed S] [--telemetry-hz HZ] [--duration S]

Vehicle i (0-based) has system id i+1 and sends to 127.0.0.1:P+i (P default 14540: connect with
`udpin://0.0.0.0:1454i`) and to 127.0.0.1:G if --gcs-port is given. SIGINT / SIGTERM (or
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

from gcs_plugin.cli.arg_types import PORT, SEED, float_in, int_in
from gcs_plugin.errors import UsageError
from sim_harness.errors import SimConfigError
from sim_harness.faults import parse_fault_spec

DYNAMICS = ("pointmass", "jsbsim")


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
    p.add_argument("--vehicles", type=int_in(1, 250), default=1,
                   help="number of vehicles (default 1)")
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
    p.add_argument("--seed", type=SEED, default=0, help="seed of all randomness (default 0)")
    p.add_argument("--telemetry-hz", type=float_in(0, 500, unit="Hz", lo_open=True), default=10.0,
                   help="position/attitude stream rate, Hz of vehicle time (default 10)")
    p.add_argument("--duration", type=float_in(0, 1e6, unit="s", lo_open=True), default=None,
                   help="stop after this many wall seconds (default: run until SIGINT/SIGTERM)")
    p.add_argument("--crazyflies", type=int_in(0, 100), default=0, metavar="N",
                   help="run N simulated Crazyflies (CRTP over UDP, udp://127.0.0.1:P+i, "
                        "P default 19850) instead of PX4 vehicles")
    p.set_defaults(func=run)


def _validate(args: argparse.Namespace) -> None:
    """Checks across options (each numeric option is range-checked by its argparse type)."""
    last = args.base_port + args.vehicles - 1
    if args.base_port < 1 or last > 65535:
        raise UsageError(f"--base-port {args.base_port} + {args.vehicles} vehicles leaves 1..65535")
    try:
        parse_fault_spec(args.faults)
    except SimConfigError as exc:
        raise UsageError(f"--faults: {exc}") from exc


async def _serve(args: argparse.Namespace) -> int:
    from sim_harness.fleet import Fleet

    fleet = Fleet(
        args.vehicles, origin=args.origin, spacing_m=args.spacing, base_port=args.base_port,
        gcs_port=args.gcs_port, speedup=args.speedup, dynamics=args.dynamics,
        faults=args.faults or None, log_dir=args.log, seed=args.seed,
        telemetry_hz=args.telemetry_hz,
    )
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        async with fleet:
            ports = f"{fleet.ports[0]}..{fleet.ports[-1]}" if args.vehicles > 1 else fleet.ports[0]
            print(f"dronepaint sim: {args.vehicles} vehicle(s), system ids 1..{args.vehicles}, "
                  f"sending to udp ports {ports}"
                  + (f" and {args.gcs_port}" if args.gcs_port else "")
                  + f", speedup {args.speedup:g}", file=sys.stderr, flush=True)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), timeout=args.duration)
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    rtf = fleet.real_time_factor()
    print(f"dronepaint sim: stopped at vehicle time {fleet.t_s:.1f} s "
          f"(real-time factor {rtf:.2f})"
          + (f", logs in {args.log}" if args.log else ""), file=sys.stderr, flush=True)
    return 0


def run(args: argparse.Namespace) -> int:
    if getattr(args, "crazyflies", 0):
        from gcs_plugin.crazyflie_sim import run_crazyflie_sim

        return run_crazyflie_sim(args)
    _validate(args)
    if math.isinf(args.speedup) and args.duration is None:
        raise UsageError("--speedup inf needs --duration (it would run away from any client)")
    return asyncio.run(_serve(args))
