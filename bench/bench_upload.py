"""Mission upload to 1, 10 and 50 simulated PX4 vehicles: concurrent vs one after another, at
0 ms and at a telemetry radio's latency.

One command: `.venv/bin/python bench/bench_upload.py [--sizes 1,10,50] [--items 500]
[--latencies-ms 0,20] [--sequential-sample 3]`. For each one-way latency the simulator adds to
every datagram (0: loopback, the upload is CPU-bound; 20 ms: the order of a SiK-class telemetry
radio) and each fleet size N, in the same run and against the same vehicles:
- sequential (the baseline): upload (with download + compare) to one vehicle after another. A
  vehicle's upload does not depend on how many others wait, so it runs on the first
  --sequential-sample vehicles and is scaled by N / sample (all N when the sample is >= N);
- concurrent: `SwarmController.upload_all` (TaskGroup over all links);
items per second for both and the speed-up ratio; then every vehicle is armed and started at one
agreed instant and the spread of the start acknowledgements is reported. `--mavsdk` chooses how
links map to MAVSDK instances (see gcs_plugin.links.px4.px4_links): auto, per_vehicle, pooled,
shared; a comma list runs several.
Targets: every concurrent upload succeeds; at the largest N >= 10x at the radio latency (the
largest of --latencies-ms) and not slower than sequential at 0 ms. Prints a table and a final
JSON line; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log
from gcs_plugin.links.px4 import PER_VEHICLE_LIMIT, px4_links
from gcs_plugin.swarm.fleet import SwarmController
from mission.geo import enu_to_geodetic
from mission.model import GeoPoint, MissionItem
from sim_harness.fleet import Fleet
from sim_harness.ports import free_udp_ports


def mission(home: GeoPoint, n_items: int) -> list[MissionItem]:
    """n_items waypoints 0.5 m apart on a 10 m square pattern, 5 m above home (AMSL frame)."""
    en = []
    for i in range(n_items):
        side, f = divmod(i % 80, 20)
        en.append([(f * 0.5, 0), (10, f * 0.5), (10 - f * 0.5, 10), (0, 10 - f * 0.5)][side])
    enu = np.column_stack([np.array(en, float).reshape(-1, 2), np.zeros(n_items)])
    lat, lon, _ = enu_to_geodetic(enu, home)
    return [MissionItem(seq=i, frame=5, command=16, param2=0.3, x=round(float(lat[i]) * 1e7),
                        y=round(float(lon[i]) * 1e7), z=home.alt_amsl_m + 5.0, current=(i == 0))
            for i in range(n_items)]


async def _sequential_s(swarm: SwarmController, names: list[str],
                        missions: dict[str, list[MissionItem]]) -> tuple[float, int]:
    """(seconds, uploads that succeeded) uploading to `names` one after another."""
    t0 = time.perf_counter()
    ok = 0
    for name in names:
        res = await swarm.each(lambda link: link.upload_mission(missions[link.name], 120), [name])
        ok += res[name].ok
    return time.perf_counter() - t0, ok


async def _start_spread_ms(swarm: SwarmController, ok: list[str]) -> tuple[int, float]:
    """(vehicles armed, spread of their start acknowledgements in ms) after one agreed start."""
    arm = await swarm.arm_all(ok)
    armed = [name for name in ok if arm[name].ok]
    spread_ms = math.nan
    if armed:
        rep = await swarm.start_all(armed, lead_s=1.0)
        if len(rep.acked_unix_s) >= 2:
            spread_ms = rep.ack_spread_s * 1000
        await swarm.land_all(armed)
    return len(armed), spread_ms


async def _measure(swarm: SwarmController, n: int, n_items: int, sample: int) -> dict:
    t0 = time.perf_counter()
    con = await swarm.connect_all(30.0)
    t_connect = time.perf_counter() - t0
    ok = [name for name, r in con.items() if r.ok]
    ready = await swarm.wait_ready_all(60.0, ok)
    ok = [name for name in ok if ready[name].ok]
    missions = {name: mission(await swarm.links[name].home(), n_items) for name in ok}
    seq_names = ok[:sample] if sample > 0 else []
    t_seq, seq_ok = await _sequential_s(swarm, seq_names, missions)
    scale = len(ok) / len(seq_names) if seq_names else math.nan
    t0 = time.perf_counter()
    res = await swarm.upload_all(missions, 120.0)
    t_conc = time.perf_counter() - t0
    conc_ok = sum(r.ok for r in res.values())
    armed, spread_ms = await _start_spread_ms(swarm, ok)
    seq_est = t_seq * scale
    return {"connected": len(ok), "connect_s": round(t_connect, 3),
            "seq_vehicles": len(seq_names), "seq_s": round(seq_est, 3), "seq_ok": seq_ok,
            "seq_items_per_s": round(seq_ok * n_items / t_seq, 1) if seq_ok else None,
            "conc_s": round(t_conc, 3), "conc_ok": conc_ok,
            "conc_items_per_s": round(conc_ok * n_items / t_conc, 1) if t_conc else None,
            "speedup": round(seq_est / t_conc, 2) if (t_conc and seq_names) else None,
            "armed": armed,
            "start_spread_ms": None if math.isnan(spread_ms) else round(spread_ms, 2),
            "errors": sorted({r.error for r in (*con.values(), *res.values()) if r.error})[:3]}


async def run_size(n: int, n_items: int, kind: str, latency_ms: float, sample: int) -> dict:
    ports = free_udp_ports(n)
    faults = f"*:latency={latency_ms:g}ms" if latency_ms > 0 else None
    async with Fleet(n, ports=ports, speedup=1.0, dt_s=1 / 50, telemetry_hz=5.0, faults=faults):
        urls = [f"udpin://127.0.0.1:{p}" for p in ports]
        ids = list(range(1, n + 1))
        if kind == "shared":
            links, pool = px4_links(urls, ids, mavsdk="pooled", pool_size=1)
        else:
            links, pool = px4_links(urls, ids, mavsdk=kind)
        swarm = SwarmController(links)
        try:
            row = await _measure(swarm, n, n_items, sample)
        finally:
            await swarm.close_all()
            if pool is not None:
                pool.close()
    resolved = kind if kind != "auto" else ("per_vehicle" if n <= PER_VEHICLE_LIMIT else "pooled")
    return {"vehicles": n, "mavsdk": resolved, "latency_ms": latency_ms, **row}


def targets_met(rows: list[dict], latencies: list[float]) -> dict[str, bool]:
    """The targets of the module docstring, judged at the largest N."""
    n_max = max(r["vehicles"] for r in rows)
    top = [r for r in rows if r["vehicles"] == n_max]
    radio, zero = max(latencies), min(latencies)
    out = {"all_concurrent_uploads_ok": all(r["conc_ok"] == r["vehicles"] for r in rows)}
    for r in top:
        if r["speedup"] is None:
            continue
        key = f"{r['mavsdk']}_{n_max}"
        if r["latency_ms"] == radio and radio > 0:
            out[f"speedup_{key}_at_{radio:g}ms_at_least_10x"] = r["speedup"] >= 10.0
        if r["latency_ms"] == zero:
            out[f"speedup_{key}_at_{zero:g}ms_at_least_1x"] = r["speedup"] >= 1.0
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,10,50")
    ap.add_argument("--items", type=int, default=500)
    ap.add_argument("--latencies-ms", default="0,20",
                    help="comma list of one-way latencies the simulator adds to every datagram "
                         "(default 0 = loopback, CPU-bound, and 20 = a telemetry radio)")
    ap.add_argument("--mavsdk", default="auto",
                    help="comma list of: auto (default: per_vehicle up to 12 vehicles, else "
                         "pooled), per_vehicle, pooled (8 shared instances), shared (one)")
    ap.add_argument("--sequential-sample", type=int, default=3,
                    help="vehicles the sequential baseline uploads to (scaled to N); 0: none")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    latencies = [float(x) for x in args.latencies_ms.split(",")]
    route_mavsdk_log("ERROR")
    kinds = [k.strip() for k in args.mavsdk.split(",")]
    rows = [asyncio.run(run_size(n, args.items, kind, lat, args.sequential_sample))
            for lat in latencies for kind in kinds for n in sizes]
    hdr = ("latency_ms", "vehicles", "mavsdk", "connected", "seq_s", "seq_items_per_s",
           "conc_s", "conc_items_per_s", "speedup", "start_spread_ms")
    print(" | ".join(f"{h:>16}" for h in hdr))
    for r in rows:
        print(" | ".join(f"{r[h]!s:>16}" for h in hdr))
        if r["errors"]:
            print("   errors:", "; ".join(r["errors"]))
    targets = targets_met(rows, latencies)
    print(json.dumps({"bench": "upload", "items_per_mission": args.items,
                      "latencies_ms": latencies, "sequential_sample": args.sequential_sample,
                      "rows": rows, "targets": targets}))
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
