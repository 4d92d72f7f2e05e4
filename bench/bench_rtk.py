"""RTK corrections to N simulated vehicles: bytes per second per vehicle and caster-to-vehicle
latency.

One command: `.venv/bin/python bench/bench_rtk.py [--vehicles 50] [--seconds 30]`.
A real NTRIP caster on loopback (pygnssutils, tests/gcs_plugin/rtk_testkit.py) serves one epoch a
second of real RTCM3 frames (1005 + MSM7 1077/1087/1097, ~1.2 kB/s); `dronepaint sim --vehicles N
--gnss corrections --log DIR` runs as its own process; this process holds N PX4Links (MAVSDK as
`dronepaint fly` picks it: per vehicle up to 12, pooled beyond) and an RtkSession forwarding
every frame. Measured from the vehicles' side (the sim's logs): RTCM bytes/s each vehicle
reassembled, the MAVLink bytes/s that took (GPS_RTCM_DATA: 12 bytes MAVLink 2 framing + flags +
len + the data, trailing zeros truncated), the latency from the caster's push (wall clock) to the
vehicle's reassembled frame (p50/p95/max), every vehicle's fix at the end. Table + JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import csv
import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gcs_plugin.links.mavsdk_bridge import route_mavsdk_log
from gcs_plugin.links.px4 import PER_VEHICLE_LIMIT, px4_links
from gcs_plugin.rtk.session import RtkSession
from gcs_plugin.rtk.spec import parse_rtk_spec
from tests.conftest import REPO, consecutive_free_udp_ports
from tests.gcs_plugin.rtk_testkit import Caster, epoch_frames

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")


def _push(caster: Caster, stop: threading.Event, pushed: list) -> None:
    rng, k = np.random.default_rng(5), 0
    while not stop.is_set():
        for f in epoch_frames(k, rng):
            t = time.time()
            caster.push(f, t)
            pushed.append((t, f))
        k += 1
        stop.wait(1.0)


async def _forward(n: int, port: int, seconds: float, caster: Caster) -> dict:
    urls = [f"udpin://0.0.0.0:{port + i}" for i in range(n)]
    kind = "per_vehicle" if n <= PER_VEHICLE_LIMIT else "pooled"
    links, pool = px4_links(urls, list(range(1, n + 1)), mavsdk=kind)
    try:
        await asyncio.gather(*(x.connect(60.0) for x in links))
        async with RtkSession(parse_rtk_spec(caster.url()), links) as rtk:
            send, gcs = rtk.forwarder.send, []

            def timed(frame) -> None:        # when the ground station got / sent each frame
                gcs.append((frame.t_unix_s, time.time(), frame.raw))
                send(frame)

            rtk.forwarder.send = timed
            await asyncio.sleep(seconds)
            fixes = {}
            for x in links:
                g = x.gps_hub.latest
                fixes[x.name] = g.fix_type if g else None
            return {"mavsdk": kind, "stats": rtk.to_json(), "fixes": fixes, "gcs": gcs}
    finally:
        for x in links:
            await x.close()
        if pool is not None:
            pool.close()


def _vehicle_side(log: Path, vid: int, push_t: dict[bytes, list[float]]) -> dict:
    rows = list(csv.DictReader((log / f"vehicle_{vid}.rtcm.csv").open()))
    data = (log / f"vehicle_{vid}.rtcm").read_bytes()
    lat, pos = [], 0
    for r in rows:
        size = int(r["bytes"])
        frame = data[pos:pos + size]
        pos += size
        sent = [t for t in push_t.get(frame, []) if t <= float(r["unix_s"]) + 1e-3]
        if sent:
            lat.append(float(r["unix_s"]) - max(sent))
    t = [float(r["unix_s"]) for r in rows]
    span = (t[-1] - t[0]) if len(t) > 1 else float("nan")
    n_frag = sum(-(-int(r["bytes"]) // 180) for r in rows)   # fragments, ≤ 720 B per call
    return {"rtcm_bytes": len(data), "span_s": span, "latency_s": lat,
            "mavlink_bytes": len(data) + 14 * n_frag}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    route_mavsdk_log("ERROR")
    n = args.vehicles
    port = consecutive_free_udp_ports(n)
    caster = Caster()
    caster.start()
    stop, pushed = threading.Event(), []
    with TemporaryDirectory() as tmp:
        log = Path(tmp)
        sim = subprocess.Popen([DRONEPAINT, "sim", "--vehicles", str(n), "--base-port",
                                str(port), "--gnss", "corrections", "--log", str(log)],
                               stderr=subprocess.PIPE, text=True)
        try:
            assert "vehicle(s)" in sim.stderr.readline()
            th = threading.Thread(target=_push, args=(caster, stop, pushed), daemon=True)
            th.start()
            res = asyncio.run(_forward(n, port, args.seconds, caster))
        finally:
            stop.set()
            sim.terminate()
            sim_tail = sim.communicate(timeout=60)[1].strip().splitlines()[-1:]
            caster.stop()
        push_t: dict[bytes, list[float]] = {}
        for t, f in pushed:
            push_t.setdefault(f, []).append(t)
        side = [_vehicle_side(log, v, push_t) for v in range(1, n + 1)]
    lat = np.array([x for s in side for x in s["latency_s"]])
    to_gcs, in_gcs = [], []
    for t_recv, t_sent, raw in res["gcs"]:
        sent = [t for t in push_t.get(raw, []) if t <= t_recv + 1e-3]
        if sent:
            to_gcs.append(t_recv - max(sent))
        in_gcs.append(t_sent - t_recv)
    rtcm_bps = np.array([s["rtcm_bytes"] / s["span_s"] for s in side])
    mav_bps = np.array([s["mavlink_bytes"] / s["span_s"] for s in side])
    fixed = sum(1 for f in res["fixes"].values() if f == 6)
    out = {"vehicles": n, "mavsdk": res["mavsdk"], "caster_bytes_per_s":
           res["stats"]["bytes_per_s"], "rtcm_bytes_per_s_per_vehicle_median":
           round(float(np.median(rtcm_bps)), 1), "mavlink_bytes_per_s_per_vehicle_median":
           round(float(np.median(mav_bps)), 1), "mavlink_bytes_per_s_all_vehicles":
           round(float(mav_bps.sum()), 1), "latency_ms_p50": round(1e3 * float(
               np.percentile(lat, 50)), 1), "latency_ms_p95": round(1e3 * float(
               np.percentile(lat, 95)), 1), "latency_ms_max": round(1e3 * float(lat.max()), 1),
           "frames_latency_measured": len(lat),
           "caster_to_gcs_ms_p50": round(1e3 * float(np.percentile(to_gcs, 50)), 1),
           "caster_to_gcs_ms_max": round(1e3 * float(np.max(to_gcs)), 1),
           "gcs_forwarding_ms_max": round(1e3 * float(np.max(in_gcs)), 2),
           "rtk_fixed": f"{fixed}/{n}",
           "missed_frames": sum(v["missed"] for v in res["stats"]["vehicles"].values()),
           "send_errors": sum(v["errors"] for v in res["stats"]["vehicles"].values()),
           "sim": sim_tail[0] if sim_tail else ""}
    for k, v in out.items():
        print(f"{k:40s} {v}")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
