"""Benchmark of one `dronepaint fly` flying large simulated swarms (issue 17), run as a user runs
it: `dronepaint plan`, `dronepaint sim --plan --network K --part J/M` processes and one
`dronepaint fly --network …`, all subprocesses (`tests/gcs_plugin/network_show.py`).

    .venv/bin/python bench/bench_fly_scale.py [--vehicles 100] [--parts 3] [--show 300]
        [--show-parts 3] [--show-speedup 0.25] [--no-baseline]

1. `--vehicles` (100) on one network, the sims at real time in `--parts` processes, one fly with
   the default links (pymavlink past 12 vehicles). Reported: exit code, vehicles ok, vehicles
   whose own sim log lit their own stroke, the sims' real-time factor and worst lag behind the
   wall clock, the telemetry rate each vehicle reached the ground station at (fly_summary
   `link.rate_hz`), fly's CPU (cores) and wall time, the machine's load.
2. Baseline, the same run with MAVSDK (`--mavsdk pooled`: 8 shared instances; one instance per
   vehicle dies past MAVLink's 16 channels).
3. `--show` (300) vehicles on 2 networks, `--show-parts` sims per network at `--show-speedup`
   (mission mode is timed by the vehicles; this machine cannot step 300 at real time).
Targets: (1) every vehicle ok and its stroke flown, real time held (every sim's factor >= 0.99,
worst lag <= 0.5 s), >= 9 Hz telemetry for every vehicle; (3) every vehicle ok and its stroke
flown. Prints a table, then one JSON line; exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.gcs_plugin.network_show import fly_show, plan_show, strokes_flown


def _measure(label: str, vehicles: int, per_network: int, parts: int, speedup: float,
             fly_args: tuple[str, ...] = ()) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_fly_scale.") as tmp:
        tmp = Path(tmp)
        plan_dir = plan_show(tmp, vehicles, per_network)
        run = fly_show(plan_dir, tmp, parts=parts, speedup=speedup, fly_args=fly_args,
                       timeout_s=1800)
        out = {"case": label, "vehicles": vehicles, "networks": len(run.networks),
               "sim_processes": len(run.sims), "speedup": speedup, "exit": run.fly.returncode,
               "fly_wall_s": round(run.fly_wall_s, 1),
               "fly_cores": round(run.fly_cpu_s / run.fly_wall_s, 2),
               "sim_rtf_min": min(s.get("real_time_factor", 0.0) for s in run.sims),
               "sim_worst_lag_s": max(s.get("worst_lag_ms", 1e9) for s in run.sims) / 1000,
               "load": [u.split("load average:")[-1].strip() for u in run.uptime]}
        fly_summary = run.fly_dir / "fly_summary.json"
        if fly_summary.exists():
            s = run.summary
            out["ok"] = sum(1 for v in s["vehicles"] if v["ok"])
            rates = [v["link"]["rate_hz"] for v in s["vehicles"] if v.get("link")]
            out["telemetry_hz_min"] = min(rates) if rates else 0.0
            out["start_spread_s"] = s["start_spread_s"]
            why = Counter(re.sub(r"\d+", "N", v["reason"] or "")[:90]
                          for v in s["vehicles"] if not v["ok"])
            out["failures"] = dict(why.most_common(3))
            flown = strokes_flown(run)
            out["strokes_flown"] = sum(1 for c in flown.values()
                                       if c["coverage"] >= 0.9 and c["stray_share"] <= 0.05)
        else:
            out.update(ok=0, telemetry_hz_min=0.0, strokes_flown=0, start_spread_s=None)
            out["error"] = run.fly.stderr[-300:]
        return out


def _targets(rows: list[dict]) -> list[str]:
    missed = []
    for r in rows:
        if r["case"] == "baseline":
            continue
        if not (r["exit"] == 0 and r["ok"] == r["strokes_flown"] == r["vehicles"]):
            missed.append(f"{r['case']}: {r['ok']}/{r['vehicles']} ok, "
                          f"{r['strokes_flown']} strokes flown, exit {r['exit']}")
        if r["case"] == "real time" and not (r["sim_rtf_min"] >= 0.99
                                             and r["sim_worst_lag_s"] <= 0.5
                                             and r["telemetry_hz_min"] >= 9.0):
            missed.append(f"real time not held: sims {r['sim_rtf_min']}x, worst lag "
                          f"{r['sim_worst_lag_s']} s, telemetry {r['telemetry_hz_min']} Hz")
    return missed


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", type=int, default=100)
    ap.add_argument("--parts", type=int, default=3)
    ap.add_argument("--show", type=int, default=300)
    ap.add_argument("--show-parts", type=int, default=3)
    ap.add_argument("--show-speedup", type=float, default=0.25)
    ap.add_argument("--no-baseline", action="store_true")
    args = ap.parse_args()
    rows = [_measure("real time", args.vehicles, 250, args.parts, 1.0)]
    if not args.no_baseline:
        rows.append(_measure("baseline", args.vehicles, 250, args.parts, 1.0,
                             ("--mavsdk", "pooled")))
    if args.show:
        rows.append(_measure("networks", args.show, (args.show + 1) // 2, args.show_parts,
                             args.show_speedup))
    cols = ("case", "vehicles", "networks", "sim_processes", "speedup", "exit", "ok",
            "strokes_flown", "telemetry_hz_min", "sim_rtf_min", "sim_worst_lag_s", "fly_cores",
            "fly_wall_s")
    print(" | ".join(cols))
    for r in rows:
        print(" | ".join(str(r.get(c)) for c in cols) + f"   load {r['load']}")
        if r.get("failures"):
            print(f"    failed: {r['failures']}")
    missed = _targets(rows)
    for m in missed:
        print(f"MISSED: {m}")
    print(json.dumps({"bench": "fly_scale", "rows": rows, "missed": missed}))
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
