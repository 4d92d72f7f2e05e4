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

from gcs_plugin.cli.fly_cmd import (
    add_battery_check_arguments,
    add_rtk_arguments,
    battery_check_options,
)
from gcs_plugin.cli.indoor_args import add_indoor_arguments
from gcs_plugin.errors import UsageError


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
    p.add_argument("--console-port", type=int, default=8765, metavar="P",
                   help="web console port (default 8765; 0: no console)")
    p.add_argument("--console-host", default="127.0.0.1", metavar="HOST",
                   help="console address to bind (default 127.0.0.1; 0.0.0.0: every interface)")
    p.add_argument("--console-name", action="append", default=[], metavar="NAME",
                   help="a further host name or address the console is reached by (its Host "
                        "header is accepted), e.g. this machine's LAN address; repeatable")
    p.add_argument("--journal", type=Path, metavar="FILE", help="session journal (JSON lines)")
    p.add_argument("--origin", metavar="LAT,LON,ALT",
                   help="plan origin (default: the first vehicle's home)")
    p.add_argument("--speed", type=float, default=1.0, metavar="M_S", help="painting speed")
    p.add_argument("--canvas-width", type=float, metavar="M",
                   help="canvas width (default 6 m; Crazyflies 1 m)")
    p.add_argument("--mirror", action="store_true", help="mirror video/recording frames")
    p.add_argument("--fast", action="store_true", help="do not pace videos and recordings")
    p.add_argument("--at-end", choices=("land", "hold"), default="land")
    p.add_argument("--mode", choices=("mission", "offboard"), default="mission",
                   help="mission (default: PX4 missions, survive link loss) or offboard "
                        "(streamed setpoints, most precise, needs the link)")
    add_rtk_arguments(p)
    add_battery_check_arguments(
        p, "PX4 vehicles: take-off is refused unless every charge covers a take-off and a "
           "landing plus the reserve, a painting unless it covers the painting's flight")
    p.set_defaults(func=run)


def _parse_origin(text: str | None):
    from mission.model import GeoPoint

    if text is None:
        return None
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--origin: expected LAT,LON,ALT_AMSL, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise UsageError(f"--origin: {lat}, {lon} is not a latitude/longitude")
    return GeoPoint(lat, lon, alt)


def run(args) -> int:
    from gcs_plugin.cli.fly_cmd import parse_urls

    battery_check_options(args)
    if args.rtk:
        from gcs_plugin.rtk.spec import parse_rtk_spec

        parse_rtk_spec(args.rtk)      # a bad --rtk is exit 2 before anything starts
    if not 0 <= args.fix_wait <= 3600:
        raise UsageError(f"--fix-wait must be in [0, 3600] s, got {args.fix_wait}")

    if args.sim is not None and not 1 <= args.sim <= 50:
        raise UsageError(f"--sim must be 1..50, got {args.sim}")
    if args.canvas_width is None:
        args.canvas_width = 1.0 if args.crazyflie else 6.0
    if not args.speed > 0 or not args.canvas_width > 0:
        raise UsageError("--speed and --canvas-width must be > 0")
    if not 0 <= args.console_port < 65536:
        raise UsageError(f"--console-port must be 0..65535, got {args.console_port}")
    urls = parse_urls(args.connect, None) if args.connect else None
    if args.crazyflie:
        from gcs_plugin.indoor.crazyflie_fly import parse_uris

        urls = parse_uris(args.crazyflie)
    origin = _parse_origin(args.origin)
    journal = args.journal or Path("sessions") / (
        datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ") + ".jsonl")
    if args.sim:
        from gcs_plugin.sim_fleet import ThreadedFleet
        from sim_harness.fleet import free_udp_ports

        ports = free_udp_ports(args.sim)
        with ThreadedFleet(n_vehicles=args.sim, ports=ports, speedup=1.0,
                           telemetry_hz=20.0) as _fleet:
            urls = [f"udpin://0.0.0.0:{p}" for p in ports]
            return asyncio.run(_run(args, urls, origin, journal))
    return asyncio.run(_run(args, urls, origin, journal))


def _rtk(args, links, origin, log):
    """The RTK corrections session for --rtk (None without it), reporting every 10 s."""
    from gcs_plugin.cli.fly_cmd import rtk_session

    return rtk_session(args, links, origin, log, every_s=10.0)


async def _check_fix(args, links, log) -> None:
    """Before the session starts: every vehicle at --require-fix within --fix-wait, else
    FixTooLow (exit 2; nothing has been armed yet)."""
    from gcs_plugin.rtk.fix import fix_name, require_fix

    log(f"waiting up to {args.fix_wait:g} s for GPS fix {args.require_fix}…")
    fixes = await require_fix(links, args.require_fix, args.fix_wait)
    log("GPS fix: " + ", ".join(f"{n} {fix_name(f)}" for n, f in fixes.items()))


def _frames(args):
    """(t_s, image or None, hands or None) per frame; hands given only for recordings."""
    from gesture.sources import CameraSource, VideoSource, read_recording

    if args.recording is not None:
        for t, hands in read_recording(args.recording):
            yield t, None, hands
        return
    src = CameraSource(args.camera) if args.camera is not None else VideoSource(args.video)
    with src:
        for fr in src:
            yield fr.t_s, fr.image_bgr, None


async def _run(args, urls: list[str], origin, journal_path: Path) -> int:
    import cv2
    import numpy as np

    from gcs_plugin.links.px4 import PX4Link
    from gcs_plugin.operator.commands import OperatorCommand
    from gcs_plugin.operator.console import ConsoleModel, ConsoleServer
    from gcs_plugin.operator.executor import SwarmExecutor
    from gcs_plugin.operator.journal import Journal
    from gcs_plugin.operator.live import LiveLoop
    from gcs_plugin.operator.live_config import LiveConfig
    from gcs_plugin.operator.perception import Perception
    from gcs_plugin.operator.session import Session, SessionState
    from gesture.classifier import GestureClassifier
    from gesture.commands import CommandConfig, CommandRecognizer
    from gesture.hand import HandLandmarks
    from mission.config import PlanConfig
    from mission.model import GeoPoint
    from mission.swarm import SwarmConfig

    def log(msg: str) -> None:
        print(f"dronepaint run: {msg}", file=sys.stderr)

    indoor = bool(args.crazyflie)
    endurance_s = battery_check_options(args)[0]
    if indoor:
        from gcs_plugin.indoor.live_crazyflie import crazyflie_links

        links = crazyflie_links(urls)
    else:
        from gcs_plugin.preflight.lights import px4_light_kwargs
        from mission.config import LightConfig

        links = [PX4Link(u, telemetry_rate_hz=20.0, **px4_light_kwargs(LightConfig()))
                 for u in urls]
    mirror = args.camera is not None or args.mirror
    frames = _frames(args)
    first = next(frames, None)
    if first is None:
        raise UsageError("the input has no frames")
    t_first, img, hands = first
    if img is not None:
        size = (img.shape[1], img.shape[0])
    elif hands:
        size = hands[0].image_size_px
    else:
        size = (640, 480)
    tracker = None
    if args.recording is None:
        from gesture.tracking import MediaPipeHandTracker

        tracker = MediaPipeHandTracker(static_image_mode=False)
    with Journal(journal_path) as journal:
        session = Session(size, journal=journal, wall_clock=time.time,
                          meta={"source": str(args.camera if args.camera is not None
                                              else args.video or args.recording),
                                "canvas_width_m": args.canvas_width, "mirrored": mirror})
        model = ConsoleModel(session, canvas_width_m=args.canvas_width)
        t0_wall = time.monotonic()
        clock = [0.0]
        # connect first: the plan origin defaults to the first vehicle's home
        probe_origin = origin or GeoPoint(0.0, 0.0, 0.0)
        if indoor:  # mocap frame: the origin is a label; Crazyflies fly fitted trajectories
            from gcs_plugin.indoor.crazyflie_fly import options_from_args
            from gcs_plugin.indoor.live_crazyflie import CrazyflieExecutor
            from mission.separation import INDOOR_MIN_SEPARATION_M

            cfg = LiveConfig(plan=PlanConfig(origin=probe_origin, speed_m_s=args.speed,
                                             canvas_width_m=args.canvas_width, base_alt_m=1.0,
                                             depth_span_m=0.3, takeoff=False,
                                             end_action="hold"),
                             swarm=SwarmConfig(formation="line", spacing_m=1.2,
                                               min_separation_m=INDOOR_MIN_SEPARATION_M,
                                               transit_speed_m_s=0.5),
                             # the pipeline's own timing (≤ its max_acc): the rest-to-rest
                             # re-timing samples corners with jumps the indoor check refuses
                             mode="offboard", retime_rest_to_rest=False,
                             takeoff_alt_m=1.0, settle_s=1.0,
                             max_acc_m_s2=1.0, start_lead_s=1.0,
                             # no endurance model for Crazyflies yet: no battery checks
                             endurance_s=None)
            executor = CrazyflieExecutor(links, cfg, session, cf_opts=options_from_args(args),
                                         model=model, now=lambda: clock[0], log=log)
        else:
            cfg = LiveConfig(plan=PlanConfig(origin=probe_origin, speed_m_s=args.speed,
                                             canvas_width_m=args.canvas_width, takeoff=False,
                                             end_action="hold"),
                             swarm=SwarmConfig(formation="line", spacing_m=7.0,
                                               transit_speed_m_s=1.0), drag_coeff=1.0,
                             mode=args.mode, endurance_s=endurance_s,
                             battery_reserve_frac=args.battery_reserve,
                             require_fix=args.require_fix)
            executor = SwarmExecutor(links, cfg, session, model=model, now=lambda: clock[0],
                                     log=log)
        if origin is None and not indoor:
            for link in links:
                await link.connect(30.0)
            await links[0].wait_ready(30.0)
            home = await links[0].home()
            from dataclasses import replace

            executor.cfg = replace(cfg, plan=replace(cfg.plan, origin=home))
        perception = Perception(GestureClassifier.load_default(),
                                CommandRecognizer(CommandConfig.from_toml()))
        loop = LiveLoop(session, executor, perception, model)
        server = None
        rtk = None if indoor else _rtk(args, links, executor.cfg.plan.origin, log)
        try:
            if rtk is not None:
                await rtk.__aenter__()
            await executor.connect(30.0)
            if not indoor:
                await _check_fix(args, links, log)
            loop.start()
            if args.console_port:
                server = ConsoleServer(model, host=args.console_host, port=args.console_port,
                                       names=args.console_name, clock=lambda: clock[0])
                # the only place the token is shown (never journaled): stderr, once
                log(f"console: {await server.start()} (open once; the token becomes a cookie)")
                loop.serve_console(server.commands)
            last_jpeg = -1.0
            frame = first
            pace = args.camera is None and not args.fast
            while frame is not None:
                t, img, hands = frame
                t_rel = t - t_first
                if pace:
                    await asyncio.sleep(max(0.0, t_rel - (time.monotonic() - t0_wall)))
                clock[0] = t_rel
                if img is not None:
                    if mirror:
                        img = cv2.flip(img, 1)
                    hands = await asyncio.to_thread(tracker.process, img, t_rel)
                    if t_rel - last_jpeg >= 0.1:
                        ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 70])
                        if ok:
                            model.set_frame(jpg.tobytes())
                            last_jpeg = t_rel
                elif mirror and hands:
                    hands = [HandLandmarks(
                        landmarks_norm=np.column_stack([1.0 - h.landmarks_norm[:, 0],
                                                        h.landmarks_norm[:, 1:]]),
                        world_landmarks_m=h.world_landmarks_m, handedness=h.handedness,
                        score=h.score, t_s=h.t_s, image_size_px=h.image_size_px)
                        for h in hands]
                loop.frame(hands[0] if hands else None, t_rel)
                await asyncio.sleep(0)
                frame = next(frames, None)
            log(f"input ended after {clock[0]:.1f} s")
            await loop.wait_idle(600.0)
            if session.state not in (SessionState.IDLE, SessionState.LANDED):
                kind = "land_all" if args.at_end == "land" else "hold_all"
                loop.command(OperatorCommand(kind, clock[0] + 0.01, source="button"), "button")
                await loop.wait_idle(300.0)
        finally:
            if server is not None:
                await server.stop()
            await loop.stop()
            await executor.close()
            if rtk is not None:
                await rtk.__aexit__(None, None, None)
    log(f"session {session.state}; journal {journal_path}; "
        f"{len(session.flown)} painting(s) flown")
    return 0 if not loop.errors else 1
