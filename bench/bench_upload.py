"""Mission upload to 1, 10 and 50 simulated PX4 vehicles: concurrent vs one after another.

One command: `.venv/bin/python bench/bench_upload.py [--sizes 1,10,50] [--items 500]`.
For each fleet size N, in the same run and against the same vehicles:
- sequential: upload (with download + compare) to each vehicle in turn;
- concurrent: `SwarmController.upload_all` (TaskGroup over all links);
items per second for both and the speed-up ratio; then every vehicle is armed and started at one
agreed instant and the spread of the start acknowledgements is reported. `--mavsdk` chooses how
links map to MAVSDK instances (see gcs_plugin.links.px4.px4_links): auto, per_vehicle, pooled,
shared; a comma list runs several. Prints a table and a final JSON line.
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


async def run_size(n: int, n_items: int, kind: str, latency_ms: float,
                   sequential: bool = True) -> dict:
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
            t0 = time.perf_counter()
            con = await swarm.connect_all(30.0)
            t_connect = time.perf_counter() - t0
            ok = [name for name, r in con.items() if r.ok]
            ready = await swarm.wait_ready_all(60.0, ok)
            ok = [name for name in ok if ready[name].ok]
            missions = {name: mission(await swarm.links[name].home(), n_items) for name in ok}
            t0 = time.perf_counter()
            seq_ok = 0
            for name in ok if sequential else ():
                res = await swarm.each(lambda link: link.upload_mission(missions[link.name], 120),
                                       [name])
                seq_ok += res[name].ok
            t_seq = time.perf_counter() - t0
            t0 = time.perf_counter()
            res = await swarm.upload_all(missions, 120.0)
            t_conc = time.perf_counter() - t0
            conc_ok = sum(r.ok for r in res.values())
            arm = await swarm.arm_all(ok)
            armed = [name for name in ok if arm[name].ok]
            spread_ms = math.nan
            if armed:
                rep = await swarm.start_all(armed, lead_s=1.0)
                if len(rep.acked_unix_s) >= 2:
                    spread_ms = rep.ack_spread_s * 1000
                await swarm.land_all(armed)
            errors = sorted({r.error for r in (*con.values(), *res.values()) if r.error})[:3]
            resolved = kind if kind != "auto" else (
                "per_vehicle" if n <= PER_VEHICLE_LIMIT else "pooled")
            return {"vehicles": n, "mavsdk": resolved,
                    "connected": len(ok), "connect_s": round(t_connect, 3),
                    "seq_s": round(t_seq, 3), "seq_ok": seq_ok,
                    "seq_items_per_s": round(seq_ok * n_items / t_seq, 1) if seq_ok else None,
                    "conc_s": round(t_conc, 3), "conc_ok": conc_ok,
                    "conc_items_per_s": round(conc_ok * n_items / t_conc, 1) if t_conc else None,
                    "speedup": round(t_seq / t_conc, 2) if (t_conc and sequential) else None,
                    "armed": len(armed),
                    "start_spread_ms": None if math.isnan(spread_ms) else round(spread_ms, 2),
                    "errors": errors}
        finally:
            await swarm.close_all()
            if pool is not None:
                pool.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,10,50")
    ap.add_argument("--items", type=int, default=500)
    ap.add_argument("--latency-ms", type=float, default=2.0,
                    help="one-way latency the simulator adds to every datagram (default 2 ms, "
                         "LAN-like; 0 makes the upload CPU-bound on loopback)")
    ap.add_argument("--mavsdk", default="auto",
                    help="comma list of: auto (default: per_vehicle up to 12 vehicles, else "
                         "pooled), per_vehicle, pooled (8 shared instances), shared (one)")
    ap.add_argument("--skip-sequential", action="store_true",
                    help="only the concurrent upload (no speed-up ratio)")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    route_mavsdk_log("ERROR")
    ap_seq = not args.skip_sequential
    kinds = [k.strip() for k in args.mavsdk.split(",")]
    rows = [asyncio.run(run_size(n, args.items, kind, args.latency_ms, ap_seq))
            for kind in kinds for n in sizes]
    hdr = ("vehicles", "mavsdk", "connected", "seq_s", "seq_items_per_s", "conc_s",
           "conc_items_per_s", "speedup", "start_spread_ms")
    print(" | ".join(f"{h:>16}" for h in hdr))
    for r in rows:
        print(" | ".join(f"{r[h]!s:>16}" for h in hdr))
        if r["errors"]:
            print("   errors:", "; ".join(r["errors"]))
    largest = max(rows, key=lambda r: (r["speedup"] is not None, r["vehicles"]))
    print(json.dumps({"bench": "upload", "items_per_mission": args.items,
                      "latency_ms": args.latency_ms, "rows": rows,
                      "speedup_at_largest": largest["speedup"],
                      "target_speedup_at_50": 10.0}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
