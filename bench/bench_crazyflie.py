"""Crazyflie path benchmark: poly7 fitting quality/cost and a simulated synchronized flight.

    .venv/bin/python bench/bench_crazyflie.py [--no-flight]

Fit table (square 1.5 m, circle r 0.75 m, triangle 1.5 m; 0.5 and 1.0 m/s, timed by
mission.timing.time_path with a_max 2 m/s² and as constant-speed polylines): pieces, chunks,
max/rms error vs the processed trajectory, fit time; baseline = a uniform-knot least-squares poly7
with the same number of pieces (no corner knots, no adaptive split): error ratio baseline/ours.
Flight (2 simulated Crazyflies over UDP, real cflib): trajectory upload time, tracking error
of the flown square (sim truth vs plan), start skew with one broadcast packet vs per-link starts.
Targets: every fit < 1 cm max error, never 1 mm worse than the baseline, better on the shapes
with corners (on the circle both fit alike); each flight's tracking max
< 5 cm, LED switch error max < 50 ms; the broadcast start skew < 10 ms. Prints a table and a
final JSON line; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import itertools

from mission.crazyflie_trajectory import (
    _dense_reference,
    _fit_spline,
    plan_crazyflie_trajectory,
)
from mission.model import Trajectory
from mission.timing import time_path


def shape(name: str) -> np.ndarray:
    if name == "square":
        c = np.array([[0, 1], [1.5, 1], [1.5, 2.5], [0, 2.5], [0, 1]], float)
    elif name == "triangle":
        c = np.array([[0, 1], [1.5, 1], [0.75, 2.3], [0, 1]], float)
    else:
        th = np.linspace(0, 2 * np.pi, 200)
        return np.column_stack([0.75 * np.cos(th), np.zeros(200), 1.75 + 0.75 * np.sin(th)])
    pts = [c[0]]
    for a, b in itertools.pairwise(c):
        n = int(np.ceil(np.linalg.norm(b - a) / 0.05))
        pts += [a + (b - a) * k / n for k in range(1, n + 1)]
    p = np.array(pts)
    return np.column_stack([p[:, 0], np.zeros(len(p)), p[:, 1]])


def baseline_error(traj: Trajectory, n_pieces: int) -> float:
    t, ref = _dense_reference(traj, 0.005)
    breaks = np.linspace(t[0], t[-1], n_pieces + 1)
    spl = _fit_spline(t, ref, breaks, np.array([]))
    return float(np.linalg.norm(spl(t) - ref, axis=1).max())


def fit_rows() -> list[dict]:
    rows = []
    for name in ("square", "circle", "triangle"):
        p = shape(name)
        for speed in (0.5, 1.0):
            for timing in ("time_path", "constant"):
                if timing == "time_path":
                    t = time_path(p, speed, 2.0)
                else:
                    t = (
                        np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
                        / speed
                    )
                tr = Trajectory(t_s=t, pos_enu_m=p, light_on=np.ones(len(p), bool))
                t0 = time.perf_counter()
                plan = plan_crazyflie_trajectory(tr)
                ms = (time.perf_counter() - t0) * 1000
                base = baseline_error(tr, plan.n_pieces)
                rows.append({"shape": name, "speed_m_s": speed, "timing": timing,
                             "duration_s": round(tr.duration_s, 2), "pieces": plan.n_pieces,
                             "chunks": len(plan.chunks),
                             "err_max_cm": round(plan.fit_error_max_m * 100, 3),
                             "err_rms_cm": round(plan.fit_error_rms_m * 100, 3),
                             "baseline_err_max_cm": round(base * 100, 3),
                             "baseline_ratio": round(base / plan.fit_error_max_m, 2),
                             "fit_ms": round(ms, 1)})  # fmt: skip
    return rows


def _flight_squares() -> list[Trajectory]:
    """Two half-size squares 2 m apart, pen up along their second side."""
    trajs = []
    for x0 in (-1.0, 1.0):
        p = shape("square") * np.array([0.5, 1, 0.5]) + np.array([x0 - 0.4, 0, 0.5])
        lit = np.ones(len(p), bool)
        n4 = len(p) // 4
        lit[n4 + 1 : 2 * n4 + 1] = False  # pen up along the second side
        trajs.append(Trajectory(t_s=time_path(p, 0.5, 2.0), pos_enu_m=p, light_on=lit))
    return trajs


async def _start(links: list, srv, start_mode: str) -> None:
    """Start every trajectory 0.3 s from now: one broadcast packet, or each link's own start."""
    from gcs_plugin.links.crazyflie import CrazyflieBroadcaster

    t0 = time.time() + 0.3
    if start_mode == "broadcast":
        bc = CrazyflieBroadcaster(srv.broadcast_uri)
        bc.open()
        await asyncio.sleep(t0 - time.time())
        bc.start_trajectory(1)
        for k in links:
            k.mark_started(t0)
        await bc.aclose()  # cflib's UDP driver takes up to 1 s to close: not on the loop
    else:
        await asyncio.gather(*(k.start_mission(t0) for k in links))


def _tracking(vehicles: list, trajs: list[Trajectory]) -> tuple[np.ndarray, list[float]]:
    """(sim-truth distance to the plan over each flight, each vehicle's trajectory start time)."""
    errs, starts = [], []
    for v, t in zip(vehicles, trajs, strict=True):
        (st,) = [e.t_s for e in v.events if e.kind == "start_trajectory"][:1]
        starts.append(st)
        tr = np.array(v.track)
        sel = (tr[:, 0] >= st) & (tr[:, 0] <= st + t.duration_s)
        ref = np.column_stack([np.interp(tr[sel, 0] - st, t.t_s, t.pos_enu_m[:, d])
                               for d in range(3)])  # fmt: skip
        errs.append(np.linalg.norm(tr[sel, 1:] - ref, axis=1))
    return np.concatenate(errs), starts


def _led_errors(vehicles: list, plans: list, starts: list[float]) -> list[float]:
    """|LED switch time − planned| per switch (nan for a vehicle whose switches differ)."""
    led_err = []
    for v, pl, st in zip(vehicles, plans, starts, strict=True):
        got = [(t - st, c is not None) for t, c in v.ring_history if t >= st - 0.5]
        want = [(ev.t_s - pl.t0_s, ev.color_rgb is not None) for ev in pl.light_events]
        if [g[1] for g in got] == [w[1] for w in want]:
            led_err += [abs(g[0] - w[0]) for g, w in zip(got, want, strict=True)]
        else:
            led_err.append(float("nan"))
    return led_err


async def _flight(start_mode: str) -> dict:
    from gcs_plugin.links.crazyflie import CrazyflieLink
    from sim_harness.crazyflie.server import CrazyflieSimServer
    from sim_harness.ports import free_udp_ports

    ports = free_udp_ports(3)
    srv = CrazyflieSimServer(ports[:2], broadcast_port=ports[2],
                             start_positions_m=[(-1.0, 0, 0), (1.0, 0, 0)]).start()  # fmt: skip
    try:
        links = [CrazyflieLink(u) for u in srv.uris]
        await asyncio.gather(*(k.connect(10) for k in links))
        await asyncio.gather(*(k.wait_ready(10) for k in links))
        trajs = _flight_squares()
        plans = [plan_crazyflie_trajectory(t) for t in trajs]
        await asyncio.gather(*(k.takeoff(float(t.pos_enu_m[0, 2])) for k, t in
                               zip(links, trajs, strict=True)))  # fmt: skip
        await asyncio.gather(*(k.goto_m(t.pos_enu_m[0], 2.0) for k, t in
                               zip(links, trajs, strict=True)))  # fmt: skip
        t_up = time.perf_counter()
        for k, pl in zip(links, plans, strict=True):
            await k.upload_trajectory(pl)
        upload_ms = (time.perf_counter() - t_up) * 1000 / 2
        await _start(links, srv, start_mode)
        await asyncio.gather(*(k.wait_finished(60) for k in links))
        await asyncio.gather(*(k.land() for k in links))
        await asyncio.gather(*(k.close() for k in links))
        e, starts = _tracking(srv.vehicles, trajs)
        led_err = _led_errors(srv.vehicles, plans, starts)
        return {"start": start_mode, "upload_ms_per_drone": round(upload_ms, 1),
                "track_err_mean_cm": round(float(e.mean()) * 100, 2),
                "track_err_max_cm": round(float(e.max()) * 100, 2),
                "start_skew_ms": round(abs(starts[0] - starts[1]) * 1000, 1),
                "led_err_mean_ms": round(float(np.mean(led_err)) * 1000, 1),
                "led_err_max_ms": round(float(np.max(led_err)) * 1000, 1),
                "pieces": [p.n_pieces for p in plans]}  # fmt: skip
    finally:
        srv.close()


def targets_met(rows: list[dict], flights: list[dict]) -> dict[str, bool]:
    corners = [r for r in rows if r["shape"] != "circle"]
    out = {"fit_under_1cm": all(r["err_max_cm"] < 1.0 for r in rows),
           "fit_with_corners_better_than_baseline": all(r["baseline_ratio"] > 1.0
                                                        for r in corners),
           "fit_never_1mm_worse_than_baseline": all(
               r["err_max_cm"] <= r["baseline_err_max_cm"] + 0.1 for r in rows)}
    for f in flights:
        out[f"{f['start']}_tracking_max_under_5cm"] = f["track_err_max_cm"] < 5.0
        out[f"{f['start']}_led_error_max_under_50ms"] = f["led_err_max_ms"] < 50.0
        if f["start"] == "broadcast":
            out["broadcast_start_skew_under_10ms"] = f["start_skew_ms"] < 10.0
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-flight", action="store_true")
    args = ap.parse_args()
    rows = fit_rows()
    print(f"{'shape':9} {'v':>4} {'timing':10} {'dur s':>6} {'pcs':>4} {'chk':>3} "
          f"{'max cm':>7} {'rms cm':>7} {'base cm':>8} {'ratio':>6} {'ms':>6}")  # fmt: skip
    for r in rows:
        print(f"{r['shape']:9} {r['speed_m_s']:4} {r['timing']:10} {r['duration_s']:6} "
              f"{r['pieces']:4} {r['chunks']:3} {r['err_max_cm']:7} {r['err_rms_cm']:7} "
              f"{r['baseline_err_max_cm']:8} {r['baseline_ratio']:6} {r['fit_ms']:6}")  # fmt: skip
    flights = []
    if not args.no_flight:
        for mode in ("per-link", "broadcast"):
            f = asyncio.run(_flight(mode))
            flights.append(f)
            print(f"flight {mode:9}: upload {f['upload_ms_per_drone']} ms/drone, tracking "
                  f"mean {f['track_err_mean_cm']} cm max {f['track_err_max_cm']} cm, "
                  f"start skew {f['start_skew_ms']} ms, LED switch error mean "
                  f"{f['led_err_mean_ms']} ms max {f['led_err_max_ms']} ms")  # fmt: skip
    targets = targets_met(rows, flights)
    print(json.dumps({"bench": "crazyflie", "fit": rows, "flights": flights,
                      "fit_err_max_cm_worst": max(r["err_max_cm"] for r in rows),
                      "targets": targets}))  # fmt: skip
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
