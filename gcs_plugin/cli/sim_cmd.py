"""`dronepaint sim`: run a fleet of simulated PX4 vehicles on PX4 SITL's ports until stopped.

    dronepaint sim (--vehicles N [--origin LAT,LON,ALT] [--spacing M] | --plan PLAN_DIR)
                   [--base-port P] [--gcs-port G] [--speedup K] [--dynamics pointmass|jsbsim]
                   [--faults SPEC] [--log DIR] [--seed S] [--telemetry-hz HZ] [--duration S]
                   [--light-output N] [--param NAME=VALUE ...] [--accept-servo]
                   [--gnss rtk-fixed|corrections]

Vehicle i (0-based) has system id i+1 and sends to 127.0.0.1:P+i (P default 14540: connect with
`udpin://0.0.0.0:1454i`) and to 127.0.0.1:G if --gcs-port is given. With --plan, one vehicle per
PLAN_DIR/vehicle_<id>.plan (in id order) stands at that plan's plannedHomePosition with system
id <id>. Parameters start at PX4's defaults (PWM_MAIN_FUNCn 0 beyond the motors: no light
output, as a fresh PX4); --light-output N sets PWM_MAIN_FUNC<N> = 301 ("Peripheral via Actuator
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
from pathlib import Path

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
    p.add_argument("--plan", default=None, metavar="PLAN_DIR",
                   help="one vehicle at the plannedHomePosition of each "
                        "PLAN_DIR/vehicle_<id>.plan, system id <id>")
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


def _plan_homes(plan_dir: str) -> tuple[list[int], list[tuple[float, float, float]]]:
    """(vehicle ids, homes) of PLAN_DIR/vehicle_<id>.plan in id order; UsageError when none."""
    from mission.errors import PlanError
    from mission.files import read_plan

    folder = Path(plan_dir)
    found = []
    for f in folder.glob("vehicle_*.plan"):
        stem = f.stem.removeprefix("vehicle_")
        if stem.isdigit():
            found.append((int(stem), f))
    if not found:
        raise UsageError(f"--plan {plan_dir}: no vehicle_<id>.plan files")
    ids, homes = [], []
    for vid, f in sorted(found):
        try:
            home = read_plan(f).home
        except (PlanError, OSError) as exc:
            raise UsageError(f"--plan: {f}: {exc}") from exc
        ids.append(vid)
        homes.append((home.lat_deg, home.lon_deg, home.alt_amsl_m))
    return ids, homes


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
    args.system_ids, args.homes = None, None
    if args.plan is not None:
        args.system_ids, args.homes = _plan_homes(args.plan)
        if args.vehicles is not None and args.vehicles != len(args.homes):
            raise UsageError(f"--vehicles {args.vehicles} but --plan has {len(args.homes)} plans")
        args.vehicles = len(args.homes)
    args.vehicles = args.vehicles or 1
    args.params = _params(args)
    last = args.base_port + args.vehicles - 1
    if args.base_port < 1 or last > 65535:
        raise UsageError(f"--base-port {args.base_port} + {args.vehicles} vehicles leaves 1..65535")
    try:
        spec = parse_fault_spec(args.faults)
    except SimConfigError as exc:
        raise UsageError(f"--faults: {exc}") from exc
    ids = args.system_ids or list(range(1, args.vehicles + 1))
    unknown = [k for k in spec if k != "*" and int(k) not in ids]
    if unknown:
        raise UsageError(f"--faults names vehicles {unknown}, the fleet has system ids {ids}")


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


async def _serve(args: argparse.Namespace) -> int:
    from sim_harness.fleet import Fleet

    fleet = Fleet(
        args.vehicles, origin=args.origin, spacing_m=args.spacing, base_port=args.base_port,
        gcs_port=args.gcs_port, speedup=args.speedup, dynamics=args.dynamics,
        faults=args.faults or None, log_dir=args.log, seed=args.seed,
        telemetry_hz=args.telemetry_hz, homes=args.homes, system_ids=args.system_ids,
        params=args.params, accept_servo=args.accept_servo,
        gnss=getattr(args, "gnss", "rtk-fixed"), gps_noise_m=args.noise,
    )
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        async with fleet:
            ports = f"{fleet.ports[0]}..{fleet.ports[-1]}" if args.vehicles > 1 else fleet.ports[0]
            ids = fleet.system_ids
            id_text = f"{ids[0]}..{ids[-1]}" if ids == list(range(ids[0], ids[-1] + 1)) \
                else ",".join(map(str, ids))
            print(f"dronepaint sim: {args.vehicles} vehicle(s), system ids {id_text}, "
                  f"sending to udp ports {ports}"
                  + (f" and {args.gcs_port}" if args.gcs_port else "")
                  + f", speedup {args.speedup:g}", file=sys.stderr, flush=True)
            if args.speedup != 1.0:
                print("dronepaint sim: note: offboard from a ground station needs --speedup 1 "
                      "(its setpoints run on wall time; PX4 SITL runs in real time only)",
                      file=sys.stderr, flush=True)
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
        from gcs_plugin.indoor.crazyflie_sim import run_crazyflie_sim

        return run_crazyflie_sim(args)
    _validate(args)
    if math.isinf(args.speedup) and args.duration is None:
        raise UsageError("--speedup inf needs --duration (it would run away from any client)")
    return asyncio.run(_serve(args))
