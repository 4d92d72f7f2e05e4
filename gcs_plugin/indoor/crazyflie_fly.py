"""`dronepaint fly PLAN_DIR --crazyflie URI[,URI…]`: fly a plan on Crazyflies indoors.

Trajectories come from PLAN_DIR, per vehicle id, preferring the exact timed trajectory
`vehicle_<id>.trajectory.csv` (columns `t_s,x_m,y_m,z_m,light_on,r,g,b`, ENU from the plan
origin; `dronepaint plan` writes it, see `plan_io.trajectory_files`) and otherwise rebuilt
from `vehicle_<id>.plan`: waypoints → local ENU from the plan's home (taken as the mocap
origin; with several vehicles only right when they share the home: prefer the .csv files),
the pen state from the light items (`mission.items.light_of_item`), and the timing by
`mission.timing.time_path`
(rest-to-rest per pen state, curvature and acceleration limited) at the plan's cruise speed.
Vehicles are matched to URIs in order (sorted ids).

The flight: indoor safety check (`mission.indoor`: box, limits, separation — the plan's
`min_separation_limit_m` from summary.json, else 0.3 m — a violation is exit 2) on the
trajectories and their poly7 fits → connect all links → optional motion capture
(`--mocap`, bodies named `cf1`, `cf2`, … in URI order unless `--mocap-bodies`; a lost body lands
its drone) → take off to each start height, go to the start points → upload → synchronized start
(`--cf-broadcast URI`: one broadcast packet; otherwise each link starts at the same instant)
→ follow to the end → land (unless `--no-land`). `fly_summary.json` in the log dir holds, per
vehicle, the fit error, pieces and the flown deviation from the trajectory (telemetry).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gcs_plugin.errors import LinkError, SwarmError, UsageError
from gcs_plugin.plan_io.trajectory_files import (  # noqa: F401  (re-exported: the Crazyflie file API)
    TRAJ_RE,
    read_trajectory_csv,
    write_trajectory_csv,
)
from mission.config import LightConfig
from mission.errors import MissionFileError, PlanError
from mission.items import light_of_item
from mission.model import GeoPoint, Trajectory

PLAN_RE = re.compile(r"^vehicle_(\d+)\.plan$")
NAV_WAYPOINT, DO_CHANGE_SPEED = 16, 178


def trajectory_from_plan(pf: Any, *, light: LightConfig | None = None, max_acc_m_s2: float = 2.0,
                         spacing_m: float = 0.05) -> Trajectory:  # fmt: skip
    """Rebuild a timed ENU trajectory (origin = the plan's home) from a read .plan file."""
    from mission.geo import geodetic_to_enu
    from mission.timing import time_path

    light = light or LightConfig()
    home: GeoPoint = pf.home
    speed = pf.cruise_speed_m_s or 0.5
    pts, pen, speeds = [], [], []
    on = False
    for it in pf.items:
        if it.command == DO_CHANGE_SPEED and it.param2 > 0:
            speed = float(it.param2)
        elif (state := light_of_item(it, light)) is not None:
            on = state
        elif it.command == NAV_WAYPOINT:
            alt = it.z + (home.alt_amsl_m if it.frame == 6 else 0.0)
            enu = geodetic_to_enu(np.array([it.x / 1e7]), np.array([it.y / 1e7]),
                                  np.array([alt]), home)[0]  # fmt: skip
            pts.append(tuple(float(v) for v in enu))
            pen.append(on)
            speeds.append(speed)
    if len(pts) < 2:
        raise MissionFileError("plan: fewer than 2 waypoints, nothing to fly")
    P = np.array(pts)
    # pieces of constant pen state, each timed rest-to-rest
    t_all, p_all, lit_all = [0.0], [P[0]], [False]
    i = 0
    while i < len(P) - 1:
        j = i + 1
        while j + 1 < len(P) and pen[j + 1] == pen[i + 1]:
            j += 1
        seg = P[i : j + 1]
        dense = [seg[0]]
        for a, b in itertools.pairwise(seg):
            k = max(int(np.ceil(np.linalg.norm(b - a) / spacing_m)), 1)
            dense.extend(a + (b - a) * (q / k) for q in range(1, k + 1))
        dense_arr = np.array(dense)
        keep = np.r_[True, np.linalg.norm(np.diff(dense_arr, axis=0), axis=1) > 1e-9]
        dense_arr = dense_arr[keep]
        if len(dense_arr) >= 2:
            t = time_path(dense_arr, speeds[i + 1], max_acc_m_s2)
            t_all.extend(t_all[-1] + t[1:])
            p_all.extend(dense_arr[1:])
            lit_all.extend([pen[i + 1]] * (len(dense_arr) - 1))
        i = j
    return Trajectory(t_s=np.array(t_all), pos_enu_m=np.array(p_all), light_on=np.array(lit_all))


def load_indoor_trajectories(plan_dir: Path) -> dict[int, Trajectory]:
    from mission.files import read_plan

    if not plan_dir.is_dir():
        raise UsageError(f"{plan_dir}: not a directory (expected the output of dronepaint plan)")
    out: dict[int, Trajectory] = {}
    files = sorted(plan_dir.iterdir())
    for f in files:
        m = TRAJ_RE.match(f.name)
        if m:
            out[int(m.group(1))] = read_trajectory_csv(f)
    for f in files:
        m = PLAN_RE.match(f.name)
        if m and int(m.group(1)) not in out:
            out[int(m.group(1))] = trajectory_from_plan(read_plan(f))
    if not out:
        raise UsageError(f"{plan_dir}: no vehicle_<id>.trajectory.csv or vehicle_<id>.plan")
    return dict(sorted(out.items()))


@dataclass(frozen=True)
class CrazyflieFlyOptions:
    box: Any = None  # mission.indoor.FlightBox; None = its default
    mocap: str | None = None
    mocap_bodies: tuple[str, ...] | None = None
    broadcast_uri: str | None = None
    land_at_end: bool = True
    connect_timeout_s: float = 20.0
    start_lead_s: float = 1.0
    transit_speed_m_s: float = 0.4
    stale_after_s: float = 0.3
    on_lost: str = "land"
    min_separation_m: float | None = None  # None: mission.indoor's 0.3 m


def deviation_vs_trajectory(track: list[tuple[float, tuple[float, float, float]]],
                            traj: Trajectory, t0: float) -> tuple[float | None, float | None]:
    """(mean, max) distance of the recorded (unix t, position) samples from `traj` started at
    unix time `t0`, compared at equal times; (None, None) without samples in the window."""
    pts = [(t - t0, p) for t, p in track if 0.0 <= t - t0 <= traj.duration_s]
    if not pts:
        return None, None
    tt = np.array([a for a, _ in pts]) + traj.t_s[0]
    flown = np.array([b for _, b in pts])
    ref = np.column_stack([np.interp(tt, traj.t_s, traj.pos_enu_m[:, k]) for k in range(3)])
    e = np.linalg.norm(flown - ref, axis=1)
    return float(e.mean()), float(e.max())


async def fly_crazyflies(
    uris: Sequence[str],
    trajectories: dict[int, Trajectory],
    opts: CrazyflieFlyOptions = CrazyflieFlyOptions(),
    *,
    mocap_connect: Callable | None = None,
    log: Callable[[str], None] = lambda s: None,
) -> dict:
    """Fly `trajectories` (vehicle id → trajectory, matched to `uris` in order); a summary."""
    from gcs_plugin.links.crazyflie import CrazyflieLink

    ids, trajs, plans, safety = _checked_plans(uris, trajectories, opts)
    links = [CrazyflieLink(u) for u in uris]
    results = await asyncio.gather(*(link.connect(opts.connect_timeout_s) for link in links),
                                   return_exceptions=True)  # fmt: skip
    failed = {link.name: str(r) for link, r in zip(links, results, strict=True)
              if isinstance(r, BaseException)}  # fmt: skip
    reader = bridge = None
    tracks: dict[str, list] = {link.name: [] for link in links}
    recorders: list[asyncio.Task] = []
    try:
        if failed:
            raise SwarmError(f"cannot connect: {failed}", results=failed)
        reader, bridge = await start_mocap(opts, links, mocap_connect)
        await _take_off_to_start(links, trajs, opts, log)
        log("uploading trajectories")
        for link, plan in zip(links, plans, strict=True):
            await link.upload_trajectory(plan)
        recorders = [asyncio.create_task(_record(link, tracks[link.name])) for link in links]
        t0 = await _start_together(links, opts)
        log("drawing")
        duration = max(p.duration_s for p in plans)
        await asyncio.gather(*(link.wait_finished(duration + 30.0) for link in links))
        for r in recorders:
            r.cancel()
        if opts.land_at_end:
            await asyncio.gather(*(link.land() for link in links))
        return _flight_summary(ids, links, trajs, plans, tracks, t0, safety, bridge, opts)
    except (LinkError, SwarmError):
        with contextlib.suppress(Exception):
            await asyncio.gather(*(link.land() for link in links if link.is_connected),
                                 return_exceptions=True)  # fmt: skip
        raise
    finally:
        for r in recorders:
            r.cancel()
        await stop_mocap(reader, bridge)
        await asyncio.gather(*(link.close() for link in links), return_exceptions=True)


def _checked_plans(uris: Sequence[str], trajectories: dict[int, Trajectory],
                   opts: CrazyflieFlyOptions) -> tuple[list[int], list[Trajectory], list, dict]:
    """(ids, trajectories, poly7 plans, safety report) of the vehicles flown, after the indoor
    safety check (`mission.indoor.check_indoor`: a violation raises, nothing is connected)."""
    from mission.crazyflie_trajectory import plan_crazyflie_trajectory
    from mission.indoor import FlightBox, IndoorLimits, check_indoor

    if len(uris) > len(trajectories):
        raise UsageError(f"{len(uris)} Crazyflies but only {len(trajectories)} trajectories")
    ids = list(trajectories)[: len(uris)]
    trajs = [trajectories[i] for i in ids]
    plans = [
        plan_crazyflie_trajectory(t, vehicle=f"vehicle {i}")
        for i, t in zip(ids, trajs, strict=True)
    ]
    limits = IndoorLimits(box=opts.box or FlightBox())
    if opts.min_separation_m is not None:
        limits = replace(limits, min_separation_m=float(opts.min_separation_m))
    safety = check_indoor(trajs, limits, plans=plans, vehicle_ids=ids)
    return ids, trajs, plans, safety


async def _take_off_to_start(links: Sequence, trajs: Sequence[Trajectory],
                             opts: CrazyflieFlyOptions, log: Callable[[str], None]) -> None:
    """Every drone ready, up to its start height, then at its start point."""
    await asyncio.gather(*(link.wait_ready(10.0) for link in links))
    log("taking off")
    await asyncio.gather(*(link.takeoff(float(t.pos_enu_m[0, 2])) for link, t in
                           zip(links, trajs, strict=True)))  # fmt: skip

    async def to_start(link, t: Trajectory) -> None:
        here = np.array(link.position_m())
        d = float(np.linalg.norm(t.pos_enu_m[0] - here))
        await link.goto_m(t.pos_enu_m[0], max(d / opts.transit_speed_m_s, 1.0))

    await asyncio.gather(*(to_start(link, t) for link, t in zip(links, trajs, strict=True)))


async def _record(link, track: list) -> None:
    """(t, position) of every telemetry sample, until cancelled."""
    async for s in link.positions():
        track.append((s.t_s, s.pos_enu_m))


async def _start_together(links: Sequence, opts: CrazyflieFlyOptions) -> float:
    """Start every uploaded trajectory `opts.start_lead_s` from now — one broadcast packet with
    `opts.broadcast_uri`, else each link at that instant; the start (Unix s)."""
    from gcs_plugin.links.crazyflie_broadcast import CrazyflieBroadcaster

    t0 = time.time() + opts.start_lead_s
    if opts.broadcast_uri:
        bc = CrazyflieBroadcaster(opts.broadcast_uri,
                                  min(link.protocol_version for link in links))
        bc.open()
        try:
            await asyncio.sleep(max(t0 - time.time(), 0.0))
            bc.start_trajectory(1)
            for link in links:  # before closing: cflib's driver takes up to 1 s to close
                link.mark_started(t0)
        finally:
            await bc.aclose()
    else:
        await asyncio.gather(*(link.start_mission(t0) for link in links))
    return t0


def _flight_summary(ids, links, trajs, plans, tracks: dict[str, list], t0: float, safety: dict,
                    bridge, opts: CrazyflieFlyOptions) -> dict:
    """fly_summary.json: per vehicle the fit, pieces and the flown deviation; the safety check,
    lost mocap bodies and how the start was synchronized."""
    vehicles = []
    for i, link, t, p in zip(ids, links, trajs, plans, strict=True):
        mean, mx = deviation_vs_trajectory(tracks[link.name], t, t0)
        vehicles.append({"id": i, "uri": link.uri, "ok": True,
                         "fit_error_max_m": round(p.fit_error_max_m, 5),
                         "pieces": p.n_pieces, "chunks": len(p.chunks),
                         "duration_s": round(p.duration_s, 3),
                         "deviation_mean_m": None if mean is None else round(mean, 4),
                         "deviation_max_m": None if mx is None else round(mx, 4)})  # fmt: skip
    lost = [] if bridge is None else [e.body for e in bridge.events if e.kind == "lost"]
    return {
        "vehicles": vehicles,
        "safety": safety,
        "mocap_lost": lost,
        "synchronized_start": "broadcast" if opts.broadcast_uri else "per-link",
    }


async def start_mocap(opts: CrazyflieFlyOptions, links: Sequence, mocap_connect=None):
    """(reader, bridge) feeding each link its rigid body's pose (`opts.mocap`), or (None, None).
    Bodies are `opts.mocap_bodies`, else cf1, cf2, … in link order; a lost body → `on_lost`."""
    from gcs_plugin.links.mocap import MocapBridge, MocapReader, parse_mocap_spec

    if not opts.mocap:
        return None, None
    kind, options = parse_mocap_spec(opts.mocap)
    kw = {} if mocap_connect is None else {"connect": mocap_connect}
    reader = MocapReader(kind, options, **kw)
    await reader.start(timeout_s=10.0)
    try:
        bodies = opts.mocap_bodies or tuple(f"cf{k + 1}" for k in range(len(links)))
        if len(bodies) != len(links):
            raise UsageError(f"{len(bodies)} mocap bodies for {len(links)} Crazyflies")
        bridge = MocapBridge(reader, dict(zip(bodies, links, strict=True)),
                             stale_after_s=opts.stale_after_s, on_lost=opts.on_lost)
        bridge.start()
    except BaseException:
        reader.stop()
        raise
    return reader, bridge


async def stop_mocap(reader, bridge) -> None:
    if bridge is not None:
        await bridge.stop()
    if reader is not None:
        reader.stop()


def parse_uris(text: str) -> list[str]:
    """`--crazyflie URI[,URI…]`: radio:// or udp:// URIs (UsageError otherwise)."""
    uris = [u.strip() for u in (text or "").split(",") if u.strip()]
    for u in uris:
        if not (u.startswith("radio://") or u.startswith("udp://")):
            raise UsageError(f"--crazyflie: {u!r} is not a radio:// or udp:// URI")
    if not uris:
        raise UsageError("--crazyflie: no URI given")
    return uris


def options_from_args(args) -> CrazyflieFlyOptions:
    """--box, --mocap, --mocap-bodies, --mocap-lost, --cf-broadcast, --no-land (all optional)."""
    from mission.indoor import FlightBox

    box = FlightBox.parse(args.box) if getattr(args, "box", None) else None
    bodies = tuple(args.mocap_bodies.split(",")) if getattr(args, "mocap_bodies", None) else None
    return CrazyflieFlyOptions(box=box, mocap=getattr(args, "mocap", None), mocap_bodies=bodies,
                               broadcast_uri=getattr(args, "cf_broadcast", None),
                               land_at_end=not getattr(args, "no_land", False),
                               on_lost=getattr(args, "mocap_lost", "land"))  # fmt: skip


def run_fly(args) -> int:
    """The `--crazyflie` branch of `dronepaint fly`."""
    import sys

    from gcs_plugin.plan_io.trajectory_files import plan_separation_limit_m
    from mission.separation import INDOOR_MIN_SEPARATION_M

    uris = parse_uris(args.crazyflie)
    opts = options_from_args(args)
    trajectories = load_indoor_trajectories(Path(args.plan_dir))
    # the separation is re-checked (check_indoor, before connecting) with the plan's own limit
    limit = plan_separation_limit_m(args.plan_dir, INDOOR_MIN_SEPARATION_M)
    opts = replace(opts, min_separation_m=limit)
    try:
        summary = asyncio.run(fly_crazyflies(uris, trajectories, opts,
                                             log=lambda s: print(s, file=sys.stderr)))  # fmt: skip
    except PlanError as exc:
        # `except DronePaintError` in main cannot catch PlanError: `except` ignores ABC
        # virtual subclasses. A plan that fails its checks is bad input (exit 2).
        raise UsageError(f"{type(exc).__name__}: {exc}") from exc
    log_dir = Path(args.log or args.plan_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    (log_dir / "fly_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for v in summary["vehicles"]:
        dev = v["deviation_mean_m"]
        print(f"vehicle {v['id']} ({v['uri']}): {v['pieces']} poly7 pieces, fit ≤ "
              f"{v['fit_error_max_m'] * 100:.2f} cm"
              + (f", flown deviation mean {dev:.3f} m max {v['deviation_max_m']:.3f} m"
                 if dev is not None else ""))  # fmt: skip
    print(f"summary in {log_dir / 'fly_summary.json'}")
    return 0
