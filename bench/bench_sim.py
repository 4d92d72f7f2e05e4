"""Benchmark of the simulated PX4 fleet: real-time factor and CPU per vehicle.

    .venv/bin/python bench/bench_sim.py [--vehicles 1,10,50,100] [--seconds S] [--quick]

For each N: the fleet runs as fast as possible (speedup inf) with telemetry at 10 Hz (position,
local position, attitude; the other streams at their defaults), sending real UDP datagrams to
loopback ports, for S seconds of vehicle time. Reported: real-time factor against the wall clock
and against this process's CPU time (= what one uncontended core gives; the wall figure also
pays for whatever else runs on the machine), CPU per vehicle (CPU ms per vehicle-second), the
number of vehicles one core could keep at 1x,
and the ratio to a baseline in the same run: the same N autopilots stepped without MAVLink
(physics + control only) — that ratio is the cost of the endpoint. Then the fleet of the largest
N runs paced at speedup 1 for a few wall seconds: achieved factor and worst lag behind the wall
clock. Every vehicle flies a looping 20 m square mission at 5 m/s (DO_JUMP forever), so that
navigation and control are measured, not a vehicle at rest.
Targets (issue 3): 100 vehicles >= 1x on one core; 10 vehicles >= 20x (a target whose N is not
run counts as missed). The user's command beside it: `dronepaint sim --vehicles N --speedup inf`
for the largest N, as a subprocess, the real-time factor it reports (its vehicles stand on the
ground); target >= 1x. Prints a table, then one JSON line; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from sim_harness.autopilot import Autopilot, SimMissionItem
from sim_harness.fleet import Fleet
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import consecutive_free_udp_ports, free_udp_ports


def _fly_square(ap: Autopilot, dt_s: float) -> None:
    """Set up a looping mission (20 m square at 10 m, 5 m/s, DO_JUMP forever) and start it."""
    corners = [ned2geodetic(n, e, 0.0, *ap.home)[:2]
               for n, e in ((0, 0), (20, 0), (20, 20), (0, 20))]
    items = [SimMissionItem(0, 2, 178, 1, 1, 1.0, 5.0, -1.0, 0.0, 0, 0, 0.0)]
    for lat, lon in corners:
        items.append(SimMissionItem(len(items), 6, 16, 0, 1, 0.0, 1.0, 0.0, math.nan,
                                    round(lat * 1e7), round(lon * 1e7), 10.0))
    items.append(SimMissionItem(len(items), 2, 177, 0, 1, 1.0, -1.0, 0.0, 0.0, 0, 0, 0.0))
    assert ap.validate_items(0, items) == 0 and ap.set_items(0, items) == 0
    ap.arm(True)
    ap.start_mission(0)
    for _ in range(int(10.0 / dt_s)):  # climb and get going
        ap.step(dt_s)


def baseline_cpu_s(n: int, seconds: float, dt_s: float) -> float:
    """CPU seconds to step n hovering autopilots for `seconds` without any MAVLink."""
    aps = [Autopilot(system_id=i + 1, home_lat_deg=47.397742, home_lon_deg=8.545594 + 1e-4 * i,
                     home_alt_amsl_m=488.0) for i in range(n)]
    for ap in aps:
        _fly_square(ap, dt_s)
    steps = math.floor(seconds / dt_s + 0.5)
    c0 = time.process_time()
    for _ in range(steps):
        for ap in aps:
            ap.step(dt_s)
    return time.process_time() - c0


async def fleet_run(n: int, seconds: float, speedup: float,
                    dt_s: float | None = None) -> dict[str, float]:
    kw = {"dt_s": dt_s} if dt_s else {}
    fleet = Fleet(n, ports=free_udp_ports(n), speedup=speedup, telemetry_hz=10.0, **kw)
    for v in fleet.vehicles:
        _fly_square(v.autopilot, fleet.dt_s)
    t_start = fleet.t_s
    async with fleet:
        loop = asyncio.get_running_loop()
        w0, c0 = loop.time(), time.process_time()
        if math.isinf(speedup):
            await fleet.run_until(lambda: fleet.t_s - t_start >= seconds, 600.0)
        else:
            await asyncio.sleep(seconds)
        wall, cpu = loop.time() - w0, time.process_time() - c0
        sim_s = fleet.t_s - t_start
        sent = sum(v.endpoint.messages_sent for v in fleet.vehicles)
        lag = fleet.loop_lag_max_s
    return {"sim_s": sim_s, "wall_s": wall, "cpu_s": cpu, "messages": sent, "lag_max_s": lag}


def command_rtf(n: int, wall_s: float) -> dict:
    """The user's command, `dronepaint sim --vehicles n --speedup inf --duration wall_s`, as a
    subprocess: the real-time factor it reports (its vehicles stand on the ground: no mission)."""
    dronepaint = str(Path(sys.executable).parent / "dronepaint")
    argv = [dronepaint, "sim", "--vehicles", str(n), "--speedup", "inf", "--duration",
            f"{wall_s:g}", "--base-port", str(consecutive_free_udp_ports(n))]
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True, timeout=wall_s + 120.0)
    wall = time.perf_counter() - t0
    m = re.search(r"vehicle time ([0-9.]+) s \(real-time factor ([0-9.]+)\)", r.stderr + r.stdout)
    return {"vehicles": n, "rc": r.returncode, "wall_s": round(wall, 2),
            "sim_s": float(m.group(1)) if m else None, "rtf": float(m.group(2)) if m else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", default="1,10,50,100")
    ap.add_argument("--seconds", type=float, default=10.0, help="vehicle seconds per N")
    ap.add_argument("--quick", action="store_true", help="shorter runs (3 vehicle s)")
    ap.add_argument("--dt", type=float, default=None,
                    help="physics step, s (default: the fleet's, 0.01)")
    args = ap.parse_args()
    ns = [int(x) for x in args.vehicles.split(",")]
    seconds = 3.0 if args.quick else args.seconds
    dt = args.dt or Fleet(1, ports=[9]).dt_s  # the fleet's default physics step
    rows = []
    for n in ns:
        secs = seconds if n <= 10 else max(seconds / 3, 2.0)
        r = asyncio.run(fleet_run(n, secs, math.inf, dt))
        base = baseline_cpu_s(n, secs, dt)
        cpu_ms_per_vs = 1000.0 * r["cpu_s"] / (n * r["sim_s"])
        rows.append({
            "vehicles": n, "sim_s": round(r["sim_s"], 2), "rtf": round(r["sim_s"] / r["wall_s"], 2),
            "rtf_one_core": round(r["sim_s"] / r["cpu_s"], 2),
            "cpu_ms_per_vehicle_s": round(cpu_ms_per_vs, 3),
            "vehicles_per_core_1x": round(1000.0 / cpu_ms_per_vs, 1),
            "msg_per_vehicle_s": round(r["messages"] / (n * r["sim_s"]), 1),
            "ratio_vs_physics_only": round(r["cpu_s"] / (base * r["sim_s"] / secs), 2),
        })
    n_max = max(ns)
    paced = asyncio.run(fleet_run(n_max, 3.0 if args.quick else 5.0, 1.0, dt))
    paced_rtf = paced["sim_s"] / paced["wall_s"]

    print(f"{'N':>4} {'sim s':>6} {'RTF wall':>9} {'RTF 1 core':>11} {'CPU ms/veh-s':>13} "
          f"{'veh/core@1x':>12} {'msg/veh-s':>10} {'x physics':>10}")
    for r in rows:
        print(f"{r['vehicles']:>4} {r['sim_s']:>6} {r['rtf']:>9} {r['rtf_one_core']:>11} "
              f"{r['cpu_ms_per_vehicle_s']:>13} {r['vehicles_per_core_1x']:>12} "
              f"{r['msg_per_vehicle_s']:>10} {r['ratio_vs_physics_only']:>10}")
    print(f"paced at speedup 1 with {n_max} vehicles: factor {paced_rtf:.3f}, "
          f"worst lag {paced['lag_max_s'] * 1000:.1f} ms")
    cmd = command_rtf(n_max, 5.0 if args.quick else 10.0)
    print(f"command: dronepaint sim --vehicles {n_max} --speedup inf: exit {cmd['rc']}, "
          f"real-time factor {cmd['rtf']} (vehicles on the ground) in {cmd['wall_s']} s wall")
    ten = next((r for r in rows if r["vehicles"] == 10), None)
    result = {
        "bench": "sim",
        "dt_s": dt,
        "rows": rows,
        "paced_1x": {"vehicles": n_max, "factor": round(paced_rtf, 3),
                     "lag_max_ms": round(paced["lag_max_s"] * 1000, 1)},
        "rtf_10_vehicles": ten["rtf"] if ten else None,
        "rtf_one_core_10_vehicles": ten["rtf_one_core"] if ten else None,
        # Targets are "on one core": judged by CPU time (wall RTF also counts other processes).
        "target_100_at_1x_met": any(
            r["vehicles"] >= 100 and r["rtf_one_core"] >= 1.0 for r in rows),
        "target_10_at_20x_met": bool(ten and ten["rtf_one_core"] >= 20.0),
        "command": cmd,
        "target_command_at_1x_met": cmd["rc"] == 0 and (cmd["rtf"] or 0.0) >= 1.0,
    }
    print(json.dumps(result))
    met = [v for k, v in result.items() if k.startswith("target_")]
    return 0 if all(met) else 1


if __name__ == "__main__":
    raise SystemExit(main())
