"""`dronepaint replay JOURNAL [--out DIR] [--sim N [--speed M_S]]`

Rebuilds a session from its journal: the journaled commands (gestures, mouse, buttons) and the
live loop's feedback go through a fresh session, which ends in the state the original had. Prints
what happened (states, strokes, refusals, plans, vehicle results) and checks that every drawing
the operator confirmed is rebuilt point for point.

--out DIR writes each confirmed drawing as `DIR/drawing_<k>.json` (and the drawing left on the
canvas at the end as `DIR/drawing_open.json`) in the project's drawing format, ready for
`dronepaint plan DIR/drawing_0.json --origin ... --out PLAN` and `dronepaint fly PLAN ...`
(re-plan, re-fly). --sim N re-flies the last confirmed drawing straight away on N simulated
vehicles (take off, plan, paint — offboard, or --mode mission — land) and prints the
flown-vs-processed errors.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

import numpy as np

from gcs_plugin.cli.arg_types import float_in, int_in
from gcs_plugin.errors import SessionError, UsageError
from gcs_plugin.flight_defaults import MEASURED_MODE, PAINT_SPEED_M_S, TELEMETRY_HZ


def register(subparsers) -> None:
    p = subparsers.add_parser("replay", help="rebuild a session from its journal; re-plan/re-fly",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("journal", type=Path, metavar="JOURNAL")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the rebuilt drawings here")
    p.add_argument("--sim", type=int_in(1, 50), metavar="N", help="re-fly on N simulated vehicles")
    p.add_argument("--speed", type=float_in(0, 5, unit="m/s", lo_open=True),
                   default=PAINT_SPEED_M_S, metavar="M_S",
                   help=f"painting speed when re-flying (default {PAINT_SPEED_M_S:g} m/s)")
    p.add_argument("--mode", choices=("offboard", "mission"), default=MEASURED_MODE,
                   help=f"how to re-fly: offboard or mission (default {MEASURED_MODE}: the "
                        "streamed strokes are what the flight is measured against)")
    p.set_defaults(func=run)


def run(args) -> int:
    from gcs_plugin.operator.journal import confirmed_drawings, read_journal, replay
    from mission.files import write_drawing

    read = read_journal(args.journal)
    events = read.events
    session = replay(events)
    confirmed = confirmed_drawings(events)
    for k, d in enumerate(confirmed):
        rebuilt = session.flown + ([session.pending] if session.pending is not None else [])
        if k < len(rebuilt) and not _same(d, rebuilt[k]):
            raise SessionError(f"{args.journal}: confirmed drawing {k} does not replay to the "
                               "same strokes")
    counts: dict[str, int] = {}
    for e in events:
        counts[e["type"]] = counts.get(e["type"], 0) + 1
    transitions = [f"{e['from_state']}→{e['to_state']}" for e in events
                   if e["type"] == "transition"]
    refusals = [f"{e['kind']}: {e['reason']}" for e in events if e["type"] == "refusal"]
    info = {
        "journal": str(args.journal), "events": len(events),
        "truncated_tail": read.truncated_tail, "state": str(session.state),
        "confirmed_drawings": len(confirmed), "flown_drawings": len(session.flown),
        "open_strokes": len(session.strokes), "refusals": refusals,
        "transitions": transitions, "vehicle_results": session.vehicle_results,
        "event_counts": counts,
    }
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        for k, d in enumerate(confirmed):
            write_drawing(args.out / f"drawing_{k}.json", d)
        if session.strokes and session.pending is None:  # not the confirmed one again
            write_drawing(args.out / "drawing_open.json", session.drawing())
        info["written"] = sorted(p.name for p in args.out.glob("drawing_*.json"))
    out = sys.stdout
    print(f"{args.journal}: {len(events)} events"
          f"{' (incomplete last line dropped)' if read.truncated_tail else ''}", file=out)
    print("states: " + (" ".join(transitions) or "(none)"), file=out)
    print(f"confirmed drawings: {len(confirmed)}, flown: {len(session.flown)}, "
          f"strokes left open: {len(session.strokes)}, final state: {session.state}", file=out)
    for r in refusals:
        print(f"refused {r}", file=out)
    if args.sim:
        if not confirmed:
            raise UsageError(f"{args.journal}: no confirmed drawing to re-fly")
        info["refly"] = asyncio.run(_refly(confirmed[-1], args.sim, args.speed, args.mode))
    print(json.dumps(info, default=str))
    return 0 if not info.get("refly") or info["refly"]["ok"] else 1


def _same(a, b) -> bool:
    if len(a.strokes) != len(b.strokes):
        return False
    return all(np.array_equal(x.points_px, y.points_px) and np.array_equal(x.t_s, y.t_s)
               for x, y in zip(a.strokes, b.strokes, strict=True))


async def _refly(drawing, n: int, speed_m_s: float, mode: str) -> dict:
    """Take off, paint `drawing`, land on n simulated vehicles; flown-vs-processed errors."""
    from gcs_plugin.links.px4 import px4_links
    from gcs_plugin.operator.executor import SwarmExecutor
    from gcs_plugin.operator.live_config import outdoor_live_config
    from gcs_plugin.operator.session import Session
    from gcs_plugin.preflight.lights import px4_light_kwargs
    from gcs_plugin.sim_fleet import ThreadedFleet
    from mission.model import GeoPoint
    from sim_harness.ports import free_udp_ports

    ports = free_udp_ports(n)
    with ThreadedFleet(n_vehicles=n, ports=ports, speedup=1.0,
                       telemetry_hz=TELEMETRY_HZ) as fleet:
        cfg = outdoor_live_config(GeoPoint(*fleet.homes[0]), speed_m_s=speed_m_s, mode=mode)
        session = Session(drawing.image_size_px)
        links, _ = px4_links([f"udpin://0.0.0.0:{p}" for p in ports],
                             telemetry_rate_hz=TELEMETRY_HZ, **px4_light_kwargs(cfg.plan.light))
        ex = SwarmExecutor(links, cfg, session)
        try:
            await ex.connect()
            await _paint_again(ex, session, drawing)
        finally:
            await ex.close()
    return _refly_errors(ex)


async def _paint_again(ex, session, drawing) -> None:
    """Take off, redraw `drawing` sample by sample as the operator did, confirm, fly, land."""
    from gcs_plugin.operator.commands import OperatorCommand
    from gcs_plugin.operator.effects import PlanAndFly

    session.handle(OperatorCommand("takeoff", 0.0, source="replay"))
    await ex.takeoff()
    t = 0.0
    for st in drawing.strokes:
        depth = [None] * len(st) if st.depth_m is None else st.depth_m.tolist()
        for tt, p, d in zip(st.t_s, st.points_px, depth, strict=True):
            t = float(tt)
            session.handle(OperatorCommand("draw", t, (float(p[0]), float(p[1])), d,
                                           source="replay"))
        session.handle(OperatorCommand("pen_up", t, source="replay"))
    eff = session.handle(OperatorCommand("confirm", t + 0.1, source="replay"))
    if not eff or not isinstance(eff[0], PlanAndFly):
        raise SessionError(f"re-fly: the drawing was not accepted: {session.last_refusal}")
    await ex.plan_and_fly(eff[0])
    session.handle(OperatorCommand("land", t + 0.2, source="replay"))
    await ex.land()


def _refly_errors(ex) -> dict:
    """The last painting per vehicle: the painted runs it reported against those it was sent
    (offboard), or its whole flight against its path (mission)."""
    from mission.evaluation import path_errors

    painting = ex.paintings[-1]
    result = {"ok": painting.ok, "vehicles": {}}
    for name, vf in painting.vehicles.items():
        planned = vf.light_runs()  # offboard: the strokes as sent (the reference)
        # painted: the runs of the light the vehicle reported, never the schedule
        runs = ex.recorders[name].reported_light_runs(vf.started_unix_s) \
            if vf.started_unix_s is not None else []
        errs = [path_errors(flown, ref).as_cm()
                for (_, _, flown), (_, _, ref) in zip(runs, planned, strict=False)]
        entry = {"error": vf.error, "strokes": errs, "lit_runs_reported": len(runs),
                 "lit_runs_planned": len(planned)}
        if not planned and vf.started_unix_s is not None:  # mission: the whole flight vs path
            whole = ex.recorders[name].enu_between(vf.started_unix_s, vf.finished_unix_s)
            if len(whole) >= 3:
                entry["whole_flight"] = path_errors(whole, vf.trajectory.pos_enu_m).as_cm()
        result["vehicles"][name] = entry
    return result
