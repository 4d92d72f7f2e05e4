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
vehicle's reassembled frame (p50/p95/max), every vehicle's fix at the end. Table + JSON line;
exits 1 when a target (`targets_met`) is missed.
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
from sim_harness.ports import consecutive_free_udp_ports
from tests.conftest import REPO
from tests.gcs_plugin.rtk_testkit import Caster, epoch_frames

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")


class _LightVehicles:
    """N minimal MAVLink autopilots (pymavlink, one UDP socket each, one thread): heartbeats
    to the ground station's port, GPS_RTCM_DATA reassembled (sim_harness.gnss) and timed at
    arrival. Without physics they keep up at any N, so what they time is the ground station."""

    def __init__(self, port0: int, n: int) -> None:
        import socket

        from pymavlink.dialects.v20 import common as mav

        from sim_harness.gnss import RtcmFragmentAssembler

        self.socks, self.mavs, self.asm = [], [], []
        for i in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            self.socks.append(s)
            m = mav.MAVLink(None, srcSystem=i + 1, srcComponent=1)
            m.robust_parsing = True
            self.mavs.append(m)
            self.asm.append(RtcmFragmentAssembler())
        self.port0, self.mav = port0, mav
        self.arrivals: list[list[tuple[float, bytes]]] = [[] for _ in range(n)]
        self.wire_bytes = [0] * n
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        import selectors

        sel = selectors.DefaultSelector()
        for i, s in enumerate(self.socks):
            sel.register(s, selectors.EVENT_READ, i)
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.time()
            if now >= next_hb:
                next_hb = now + 0.5
                for i, (s, m) in enumerate(zip(self.socks, self.mavs, strict=True)):
                    hb = m.heartbeat_encode(self.mav.MAV_TYPE_QUADROTOR,
                                            self.mav.MAV_AUTOPILOT_PX4, 0, 0, 3)
                    s.sendto(hb.pack(m), ("127.0.0.1", self.port0 + i))
            for key, _ in sel.select(0.05):
                i = key.data
                data = key.fileobj.recv(65535)
                t = time.time()
                for msg in self.mavs[i].parse_buffer(data) or []:
                    if msg.get_type() == "GPS_RTCM_DATA":
                        self.wire_bytes[i] += len(msg.get_msgbuf())
                        for whole in self.asm[i].feed(msg.flags, bytes(msg.data[: msg.len])):
                            self.arrivals[i].append((t, whole))

    def __enter__(self):
        self._th.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._th.join(timeout=5)
        for s in self.socks:
            s.close()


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
    span = (t[-1] - t[0] + 1.0) if len(t) > 1 else float("nan")   # + one epoch period
    n_frag = sum(-(-int(r["bytes"]) // 180) for r in rows)   # fragments, ≤ 720 B per call
    return {"rtcm_bytes": len(data), "span_s": span, "latency_s": lat,
            "mavlink_bytes": len(data) + 14 * n_frag}


def _light(n: int, seconds: float) -> dict:
    """The ground station's side alone: N light vehicles (see _LightVehicles)."""
    port = consecutive_free_udp_ports(n)
    caster = Caster()
    caster.start()
    stop, pushed = threading.Event(), []
    with _LightVehicles(port, n) as veh:
        th = threading.Thread(target=_push, args=(caster, stop, pushed), daemon=True)
        th.start()
        try:
            res = asyncio.run(_forward(n, port, seconds, caster))
        finally:
            stop.set()
            caster.stop()
    push_t: dict[bytes, list[float]] = {}
    for t, f in pushed:
        push_t.setdefault(f, []).append(t)
    lat, bps, wire = [], [], []
    for i in range(n):
        arr = veh.arrivals[i]
        for t, msg in arr:
            sent = [x for x in push_t.get(msg, []) if x <= t + 1e-3]
            if sent:
                lat.append(t - max(sent))
        if len(arr) > 1:
            span = arr[-1][0] - arr[0][0] + 1.0      # + one 1 s epoch period
            bps.append(sum(len(m) for _, m in arr) / span)
            wire.append(veh.wire_bytes[i] / span)
    return {"res": res, "lat": np.array(lat), "bps": np.array(bps), "wire": np.array(wire),
            "sim": "light vehicles (pymavlink, no physics)", "pushed": pushed}


def _with_sim(n: int, seconds: float) -> dict:
    """Against `dronepaint sim --gnss corrections` (its logs judge)."""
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
            res = asyncio.run(_forward(n, port, seconds, caster))
        finally:
            stop.set()
            sim.terminate()
            sim_tail = sim.communicate(timeout=60)[1].strip().splitlines()[-1:]
            caster.stop()
        push_t: dict[bytes, list[float]] = {}
        for t, f in pushed:
            push_t.setdefault(f, []).append(t)
        side = [_vehicle_side(log, v, push_t) for v in range(1, n + 1)]
    return {"res": res, "lat": np.array([x for s in side for x in s["latency_s"]]),
            "bps": np.array([s["rtcm_bytes"] / s["span_s"] for s in side]),
            "wire": np.array([s["mavlink_bytes"] / s["span_s"] for s in side]),
            "sim": sim_tail[0] if sim_tail else "", "pushed": pushed}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--receivers", choices=("light", "sim"), default="light",
                    help="light: minimal MAVLink vehicles that keep up at any N (default); "
                         "sim: dronepaint sim --gnss corrections (needs a machine that runs N "
                         "vehicles in real time)")
    args = ap.parse_args()
    route_mavsdk_log("ERROR")
    n = args.vehicles
    m = _light(n, args.seconds) if args.receivers == "light" else _with_sim(n, args.seconds)
    res, lat = m["res"], m["lat"]
    in_gcs = [t_sent - t_recv for t_recv, t_sent, _raw in res["gcs"]]
    fixed = sum(1 for f in res["fixes"].values() if f == 6)
    out = {"vehicles": n, "receivers": args.receivers, "mavsdk": res["mavsdk"],
           "caster_bytes_per_s": round(sum(len(f) for _, f in m["pushed"]) / (
               m["pushed"][-1][0] - m["pushed"][0][0] + 1.0), 1),
           "rtcm_bytes_per_s_per_vehicle_median": round(float(np.median(m["bps"])), 1),
           "mavlink_bytes_per_s_per_vehicle_median": round(float(np.median(m["wire"])), 1),
           "mavlink_bytes_per_s_all_vehicles": round(float(m["wire"].sum()), 1),
           "latency_ms_p50": round(1e3 * float(np.percentile(lat, 50)), 1),
           "latency_ms_p95": round(1e3 * float(np.percentile(lat, 95)), 1),
           "latency_ms_max": round(1e3 * float(lat.max()), 1),
           "frames_latency_measured": len(lat),
           "gcs_forwarding_ms_max": round(1e3 * float(np.max(in_gcs)), 2),
           "rtk_fixed": f"{fixed}/{n}" if args.receivers == "sim" else None,
           "missed_frames": sum(v["missed"] for v in res["stats"]["vehicles"].values()),
           "send_errors": sum(v["errors"] for v in res["stats"]["vehicles"].values()),
           "sim": m["sim"]}
    out["delivered_vs_caster"] = round(out["rtcm_bytes_per_s_per_vehicle_median"]
                                       / max(out["caster_bytes_per_s"], 1e-9), 3)
    out["targets"] = targets_met(out, fixed, n, args.receivers)
    for k, v in out.items():
        print(f"{k:40s} {v}")
    print(json.dumps(out))
    return 0 if all(out["targets"].values()) else 1


def targets_met(out: dict, fixed: int, n: int, receivers: str) -> dict[str, bool]:
    """No frame missed, no send error, each vehicle gets >= 95 % of the caster's bytes (the
    baseline: what the caster pushed in the same run), caster-to-vehicle p95 < 1 s; with the
    simulated vehicles every one RTK fixed at the end."""
    t = {"no_missed_frames": out["missed_frames"] == 0, "no_send_errors": out["send_errors"] == 0,
         "each_vehicle_gets_95pct_of_the_caster": out["delivered_vs_caster"] >= 0.95,
         "latency_p95_under_1s": out["latency_ms_p95"] < 1000.0}
    if receivers == "sim":
        t["every_vehicle_rtk_fixed"] = fixed == n
    return t


if __name__ == "__main__":
    sys.exit(main())
