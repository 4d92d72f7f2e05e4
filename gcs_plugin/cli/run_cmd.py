"""`dronepaint run (--camera N | --video FILE | --recording FILE) (--sim N | --connect URL[,URL…] |
--crazyflie URI[,URI…] [--mocap SPEC]) [--console-port P] [--journal FILE]`: the whole system, live.

Frames (webcam, video file, or a recorded landmark stream) → MediaPipe hand tracking →
gesture classifier → command recognizer → operator session → mission pipeline and swarm planner
→ vehicles (simulated with --sim N, or PX4 over MAVLink with --connect). Before take-off and before
each painting the vehicles' batteries are checked (--endurance-s, --battery-reserve, as in
`dronepaint fly`; `gcs_plugin.operator.battery_checks`). The web console is
served on 127.0.0.1:P (default P 8765; 0 turns it off; --console-host 0.0.0.0 for every
interface, --console-name for each further name it is reached by): open the URL printed once on
stderr, with its token, which the console trades for a cookie (README, "Console security").
Every event goes to the session journal (default
`sessions/<UTC time>.jsonl`); `dronepaint replay` rebuilds it.

With --crazyflie the drones are Crazyflies indoors (`gcs_plugin.indoor.live_crazyflie`): the canvas
(default 1 m wide, bottom 1 m up) is placed in the motion-capture frame, every painting passes
the indoor check (--box, 0.3 m separation) and is flown as fitted poly7 trajectories from one
agreed start; --mocap feeds the drones their poses (a lost body lands its drone).

A webcam is shown as a selfie (mirrored) image, so the drawing appears the way the operator moves;
a video or recording is used as it is unless --mirror. Videos and recordings are played at their
own pace (--fast: as fast as possible). When the input ends, the swarm lands (--at-end land,
default) or holds (--at-end hold), and the command exits once that is done.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from gcs_plugin.cli.flight_args import (
    add_battery_check_arguments,
    add_rtk_arguments,
    battery_check_options,
    parse_urls,
    rtk_session,
)
from gcs_plugin.cli.indoor_args import add_indoor_arguments
from gcs_plugin.cli.plan_cmd import CANVAS_WIDTH, SPEED, parse_geopoint
from gcs_plugin.errors import UsageError
from gcs_plugin.flight_defaults import CANVAS_WIDTH_M, MODE, PAINT_SPEED_M_S, TELEMETRY_HZ

CONSOLE_PORT = 8765
INDOOR_CANVAS_WIDTH_M = 1.0


def register(subparsers) -> None:
    p = subparsers.add_parser("run", help="the live system: camera -> gestures -> swarm",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", type=int, metavar="N", help="webcam device index")
    src.add_argument("--video", type=Path, metavar="FILE", help="a video file")
    src.add_argument("--recording", type=Path, metavar="FILE",
                     help="a recorded landmark stream (dronepaint gesture record)")
    veh = p.add_mutually_exclusive_group(required=True)
    veh.add_argument("--sim", type=int, metavar="N", help="N in-process simulated PX4 vehicles")
    veh.add_argument("--connect", metavar="URL[,URL...]",
                     help="MAVSDK URLs of PX4 vehicles, e.g. udpin://0.0.0.0:14540")
    veh.add_argument("--crazyflie", metavar="URI[,URI...]",
                     help="Crazyflies indoors: radio://0/80/2M/E7E7E7E7E7 or udp://HOST:PORT "
                          "(dronepaint sim --crazyflies N)")
    add_indoor_arguments(p)
    _add_console_options(p)
    p.add_argument("--journal", type=Path, metavar="FILE", help="session journal (JSON lines)")
    _add_painting_options(p)
    add_rtk_arguments(p)
    add_battery_check_arguments(
        p, "PX4 vehicles: take-off is refused unless every charge covers a take-off and a "
           "landing plus the reserve, a painting unless it covers the painting's flight")
    p.set_defaults(func=run)


def _add_console_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--console-port", type=int, default=CONSOLE_PORT, metavar="P",
                   help=f"web console port (default {CONSOLE_PORT}; 0: no console)")
    p.add_argument("--console-host", default="127.0.0.1", metavar="HOST",
                   help="console address to bind (default 127.0.0.1; 0.0.0.0: every interface)")
    p.add_argument("--console-name", action="append", default=[], metavar="NAME",
                   help="a further host name or address the console is reached by (its Host "
                        "header is accepted), e.g. this machine's LAN address; repeatable")


def _add_painting_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--origin", metavar="LAT,LON,ALT",
                   help="plan origin (default: the first vehicle's home)")
    p.add_argument("--speed", type=SPEED, default=PAINT_SPEED_M_S, metavar="M_S",
                   help=f"painting speed (default {PAINT_SPEED_M_S:g} m/s)")
    p.add_argument("--canvas-width", type=CANVAS_WIDTH, metavar="M",
                   help=f"canvas width (default {CANVAS_WIDTH_M:g} m; Crazyflies "
                        f"{INDOOR_CANVAS_WIDTH_M:g} m)")
    p.add_argument("--mirror", action="store_true", help="mirror video/recording frames")
    p.add_argument("--fast", action="store_true", help="do not pace videos and recordings")
    p.add_argument("--at-end", choices=("land", "hold"), default="land")
    p.add_argument("--mode", choices=("mission", "offboard"), default=MODE,
                   help="mission (default: PX4 missions, survive link loss) or offboard "
                        "(streamed setpoints, most precise, needs the link)")


def check_run_args(args) -> None:
    """Every option `run` reads checked before anything starts (UsageError: exit 2); fills in
    the canvas width's default (outdoor or indoor)."""
    battery_check_options(args)
    if args.rtk:
        from gcs_plugin.rtk.spec import parse_rtk_spec

        parse_rtk_spec(args.rtk)      # a bad --rtk is exit 2 before anything starts
    if not 0 <= args.fix_wait <= 3600:
        raise UsageError(f"--fix-wait must be in [0, 3600] s, got {args.fix_wait}")
    if args.sim is not None and not 1 <= args.sim <= 50:
        raise UsageError(f"--sim must be 1..50, got {args.sim}")
    if args.canvas_width is None:
        args.canvas_width = INDOOR_CANVAS_WIDTH_M if args.crazyflie else CANVAS_WIDTH_M
    if not args.speed > 0 or not args.canvas_width > 0:
        raise UsageError("--speed and --canvas-width must be > 0")
    if not 0 <= args.console_port < 65536:
        raise UsageError(f"--console-port must be 0..65535, got {args.console_port}")


def run(args) -> int:
    check_run_args(args)
    urls = parse_urls(args.connect, None) if args.connect else None
    if args.crazyflie:
        from gcs_plugin.indoor.crazyflie_fly import parse_uris

        urls = parse_uris(args.crazyflie)
        _check_mocap(args, len(urls))
    origin = parse_geopoint(args.origin, "--origin") if args.origin is not None else None
    journal = args.journal or Path("sessions") / (
        datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ") + ".jsonl")
    if args.sim:
        from gcs_plugin.sim_fleet import ThreadedFleet
        from sim_harness.ports import free_udp_ports

        ports = free_udp_ports(args.sim)
        with ThreadedFleet(n_vehicles=args.sim, ports=ports, speedup=1.0,
                           telemetry_hz=TELEMETRY_HZ) as _fleet:
            urls = [f"udpin://0.0.0.0:{p}" for p in ports]
            return asyncio.run(_run(args, urls, origin, journal))
    return asyncio.run(_run(args, urls, origin, journal))


def _check_mocap(args, n_drones: int) -> None:
    """--mocap and --mocap-bodies checked before any Crazyflie is connected (UsageError)."""
    if not args.mocap:
        return
    from gcs_plugin.links.mocap import parse_mocap_spec

    parse_mocap_spec(args.mocap)
    if args.mocap_bodies and len(args.mocap_bodies.split(",")) != n_drones:
        raise UsageError(f"--mocap-bodies: {len(args.mocap_bodies.split(','))} bodies for "
                         f"{n_drones} Crazyflies")


def live_config(args, origin):
    """The `LiveConfig` `run` flies with (`check_run_args` first); `origin` None: a placeholder
    until the first vehicle's home is known."""
    from gcs_plugin.operator.live_config import LiveConfig, outdoor_live_config
    from mission.config import PlanConfig
    from mission.model import GeoPoint
    from mission.separation import INDOOR_MIN_SEPARATION_M
    from mission.swarm import SwarmConfig

    origin = origin or GeoPoint(0.0, 0.0, 0.0)
    if not args.crazyflie:
        return outdoor_live_config(origin, speed_m_s=args.speed, canvas_width_m=args.canvas_width,
                                   mode=args.mode, endurance_s=battery_check_options(args)[0],
                                   battery_reserve_frac=args.battery_reserve,
                                   require_fix=args.require_fix)
    # mocap frame: the origin is a label; Crazyflies fly fitted trajectories
    return LiveConfig(plan=PlanConfig(origin=origin, speed_m_s=args.speed,
                                      canvas_width_m=args.canvas_width, base_alt_m=1.0,
                                      depth_span_m=0.3, takeoff=False, end_action="hold"),
                      swarm=SwarmConfig(formation="line", spacing_m=1.2,
                                        min_separation_m=INDOOR_MIN_SEPARATION_M,
                                        transit_speed_m_s=0.5),
                      # the pipeline's own timing (≤ its max_acc): the rest-to-rest re-timing
                      # samples corners with jumps the indoor check refuses
                      mode="offboard", retime_rest_to_rest=False, takeoff_alt_m=1.0,
                      settle_s=1.0, max_acc_m_s2=1.0, start_lead_s=1.0,
                      # no endurance model for Crazyflies yet: no battery checks
                      endurance_s=None)


def _links(args, urls: list[str]) -> list:
    if args.crazyflie:
        from gcs_plugin.indoor.live_crazyflie import crazyflie_links

        return crazyflie_links(urls)
    from gcs_plugin.links.px4 import px4_links
    from gcs_plugin.preflight.lights import px4_light_kwargs
    from mission.config import LightConfig

    # the links every PX4 command makes (MAVSDK per vehicle up to 12, pymavlink beyond)
    links, _ = px4_links(urls, telemetry_rate_hz=TELEMETRY_HZ, **px4_light_kwargs(LightConfig()))
    return links


def _executor(args, links, cfg, session, model, now, log):
    if args.crazyflie:
        from gcs_plugin.indoor.crazyflie_fly import options_from_args
        from gcs_plugin.indoor.live_crazyflie import CrazyflieExecutor

        return CrazyflieExecutor(links, cfg, session, cf_opts=options_from_args(args),
                                 model=model, now=now, log=log)
    from gcs_plugin.operator.executor import SwarmExecutor

    return SwarmExecutor(links, cfg, session, model=model, now=now, log=log)


async def _origin_from_first_home(links, cfg):
    """`cfg` with the plan origin at the first vehicle's home (connects the links)."""
    from dataclasses import replace

    for link in links:
        await link.connect(30.0)
    await links[0].wait_ready(30.0)
    home = await links[0].home()
    return replace(cfg, plan=replace(cfg.plan, origin=home))


def _log(msg: str) -> None:
    print(f"dronepaint run: {msg}", file=sys.stderr)


async def _run(args, urls: list[str], origin, journal_path: Path) -> int:
    from gcs_plugin.cli.run_input import RunInput
    from gcs_plugin.operator.console import ConsoleModel
    from gcs_plugin.operator.journal import Journal
    from gcs_plugin.operator.live import LiveLoop
    from gcs_plugin.operator.perception import Perception
    from gcs_plugin.operator.session import Session
    from gesture.classifier import GestureClassifier
    from gesture.commands import CommandConfig, CommandRecognizer

    links = _links(args, urls)
    source = RunInput(args)
    with Journal(journal_path) as journal:
        session = Session(source.size_px, journal=journal, wall_clock=time.time,
                          meta={"source": source.name, "canvas_width_m": args.canvas_width,
                                "mirrored": source.mirror})
        model = ConsoleModel(session, canvas_width_m=args.canvas_width)
        source.start_pacing()
        clock = [0.0]
        # connect first: the plan origin defaults to the first vehicle's home
        executor = _executor(args, links, live_config(args, origin), session, model,
                             lambda: clock[0], _log)
        if origin is None and not args.crazyflie:
            executor.cfg = await _origin_from_first_home(links, executor.cfg)
        perception = Perception(GestureClassifier.load_default(),
                                CommandRecognizer(CommandConfig.from_toml()))
        loop = LiveLoop(session, executor, perception, model)
        await _serve(args, loop, source, clock)
    _log(f"session {session.state}; journal {journal_path}; "
         f"{len(session.flown)} painting(s) flown")
    return 0 if not loop.errors else 1


async def _serve(args, loop, source, clock: list[float]) -> None:
    """Connect, check the fix, start the loop and the console, play the input, end the session
    (--at-end); then stop everything, whatever happened."""
    from gcs_plugin.operator.console import ConsoleServer

    executor, indoor = loop.executor, bool(args.crazyflie)
    links = executor.links
    server = None
    rtk = None if indoor else rtk_session(args, links, executor.cfg.plan.origin, _log,
                                          every_s=10.0)
    try:
        if rtk is not None:
            await rtk.__aenter__()
        await executor.connect(30.0)
        if not indoor:
            await _check_fix(args, links, _log)
        loop.start()
        if args.console_port:
            server = ConsoleServer(loop.model, host=args.console_host, port=args.console_port,
                                   names=args.console_name, clock=lambda: clock[0])
            # the only place the token is shown (never journaled): stderr, once
            _log(f"console: {await server.start()} (open once; the token becomes a cookie)")
            loop.serve_console(server.commands)
        await source.play(loop, loop.model, clock)
        _log(f"input ended after {clock[0]:.1f} s")
        await _end_session(args, loop, clock[0])
    finally:
        if server is not None:
            await server.stop()
        await loop.stop()
        await executor.close()
        if rtk is not None:
            await rtk.__aexit__(None, None, None)


async def _end_session(args, loop, t_s: float) -> None:
    """The input ended: wait for the effects, then land or hold the swarm (--at-end)."""
    from gcs_plugin.operator.commands import OperatorCommand
    from gcs_plugin.operator.session import SessionState

    await loop.wait_idle(600.0)
    if loop.session.state not in (SessionState.IDLE, SessionState.LANDED):
        kind = "land_all" if args.at_end == "land" else "hold_all"
        loop.command(OperatorCommand(kind, t_s + 0.01, source="button"), "button")
        await loop.wait_idle(300.0)


async def _check_fix(args, links, log) -> None:
    """Before the session starts: every vehicle at --require-fix within --fix-wait, else
    FixTooLow (exit 2; nothing has been armed yet)."""
    from gcs_plugin.rtk.fix import fix_name, require_fix

    log(f"waiting up to {args.fix_wait:g} s for GPS fix {args.require_fix}…")
    fixes = await require_fix(links, args.require_fix, args.fix_wait)
    log("GPS fix: " + ", ".join(f"{n} {fix_name(f)}" for n, f in fixes.items()))
