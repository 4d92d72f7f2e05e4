"""Benchmark: one 10,000-point hand stroke through the mission pipeline, ms per stage.

Stages: validate → smoothing (filterpy g-h, complex-scalar state) → canvas + dead-band +
resampling →
ENU → timing → waypoints → items (geo-referencing) → safety checks → export (.plan + WPL text).
Baselines in the same run: the same filterpy GHFilter with a 2-vector numpy state (its
documented multi-variable use) and per-point pymap3d calls instead of one vectorized call.
Target: all stages < 50 ms in total with the default PlanConfig (6 m canvas); a 20 m canvas
(a longer, denser path: more samples, waypoints and items) is run as a stress case.
The user's command beside the core: `dronepaint plan` of the same stroke (written as a drawing
file) as a subprocess, its wall time including the interpreter's start and imports, and the
same with `--help` (start and imports alone); target: exit 0 with one plan written.
Prints a table, then one JSON line; exits 1 when a target is missed.

Run: .venv/bin/python bench/bench_trajectory.py [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pymap3d
from filterpy.gh import GHFilter

from mission.canvas import canvas_to_enu, pixels_to_canvas
from mission.config import PlanConfig, SafetyLimits
from mission.drawing import validate_drawing
from mission.files import plan_to_text, wpl_to_text, write_drawing
from mission.geo import enu_to_geodetic
from mission.model import Drawing, GeoPoint, Stroke, Trajectory, VehicleMission
from mission.resample import drop_jitter, resample_equidistant
from mission.safety import check_mission
from mission.simplify import fit_item_budget
from mission.smoothing import alpha_beta_smooth
from mission.timing import time_path

N_POINTS = 10_000
ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)


def make_stroke(rng: np.random.Generator) -> Stroke:
    """A 333 s hand stroke at 30 FPS: a Lissajous figure (~130 px/s) with 1.5 px noise."""
    t = np.cumsum(np.r_[0, 1 / 30 + rng.normal(0, 0.002, N_POINTS - 1).clip(-0.01, 0.01)])
    u = 320 + 250 * np.sin(2 * np.pi * t / 12)
    v = 240 + 180 * np.sin(2 * np.pi * t / 9 + 0.5)
    p = np.column_stack([u, v]) + rng.normal(0, 1.5, (N_POINTS, 2))
    return Stroke(t_s=t, points_px=p.clip([0, 0], [640, 480]))


def baseline_smooth(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    f = GHFilter(x=p[0].copy(), dx=np.zeros(2), dt=1.0, g=0.7, h=0.49 / 1.3)
    out = np.empty_like(p)
    out[0] = p[0]
    for i in range(1, len(p)):
        f.dt = t[i] - t[i - 1]
        out[i] = f.update(p[i])[0]
    return out


def run_once(stroke: Stroke, cfg: PlanConfig) -> dict[str, float]:
    ms: dict[str, float] = {}
    clock = time.perf_counter

    def stage(name, fn, *a):
        t0 = clock()
        r = fn(*a)
        ms[name] = (clock() - t0) * 1e3
        return r

    drawing = Drawing((640, 480), (stroke,))
    stage("validate", validate_drawing, drawing)
    sm = stage("smoothing", alpha_beta_smooth, stroke.t_s, stroke.points_px, 0.7, None)

    def canvas_resample():
        xy = pixels_to_canvas(sm, (640, 480), cfg.canvas_width_m)
        c = np.column_stack([xy, np.zeros(len(xy))])
        return resample_equidistant(c[drop_jitter(c, cfg.jitter_step_m)], cfg.spacing_m)[0]

    res = stage("canvas+resample", canvas_resample)
    enu = stage("enu", canvas_to_enu, res, cfg.heading_deg, cfg.base_alt_m)
    t = stage("timing", time_path, enu, cfg.speed_m_s, cfg.max_acc_m_s2)
    traj = Trajectory(t_s=t, pos_enu_m=enu, light_on=np.ones(len(t), bool))
    wp, items, _ = stage("waypoints+items(geo)", fit_item_budget, traj, cfg, ORIGIN)
    vm = VehicleMission(1, items, ORIGIN, traj, cfg.speed_m_s)
    stage("safety", check_mission, vm, ORIGIN, cfg.limits, None)
    stage("geo(all samples)", enu_to_geodetic, enu, ORIGIN)

    def export():
        return plan_to_text(items, ORIGIN, 1.0, 1.0), wpl_to_text(items, ORIGIN)

    stage("export", export)
    ms["_samples"] = len(t)
    ms["_items"] = len(items)
    ms["_waypoints"] = len(wp)
    return ms


def command_case(stroke: Stroke) -> dict:
    """`dronepaint plan` of the stroke as a subprocess (wall s), beside `dronepaint plan --help`
    (the interpreter's start and the imports alone)."""
    dronepaint = str(Path(sys.executable).parent / "dronepaint")
    with tempfile.TemporaryDirectory(prefix="bench_trajectory.") as tmp:
        drawing = Path(tmp) / "stroke.json"
        write_drawing(drawing, Drawing((640, 480), (stroke,)))
        origin = f"{ORIGIN.lat_deg},{ORIGIN.lon_deg},{ORIGIN.alt_amsl_m}"
        argv = [dronepaint, "plan", str(drawing), "--origin", origin, "--endurance-s", "7200",
                "--out", str(Path(tmp) / "out")]
        t0 = time.perf_counter()
        r = subprocess.run(argv, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        plans = len(list((Path(tmp) / "out").glob("*.plan")))
    t0 = time.perf_counter()
    subprocess.run([dronepaint, "plan", "--help"], capture_output=True, text=True)
    start = time.perf_counter() - t0
    return {"rc": r.returncode, "wall_ms": round(wall * 1e3, 1), "plans": plans,
            "start_and_imports_ms": round(start * 1e3, 1),
            "stderr_tail": r.stderr.strip().splitlines()[-1:] if r.returncode else []}


def baselines_ms(stroke: Stroke) -> tuple[float, float]:
    """(numpy-state smoothing of the stroke, one per-point pymap3d call), ms."""
    t0 = time.perf_counter()
    baseline_smooth(stroke.t_s, stroke.points_px)
    base_smooth_ms = (time.perf_counter() - t0) * 1e3
    pts = np.random.default_rng(1).normal(0, 10, (1000, 3))
    t0 = time.perf_counter()
    for e, n, u in pts:
        pymap3d.enu2geodetic(e, n, u, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m)
    return base_smooth_ms, (time.perf_counter() - t0) * 1e3 / len(pts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    stroke = make_stroke(rng)
    # A 10,000-point stroke (5.5 min of drawing at 30 FPS) flies longer than one default
    # battery: give the benchmark a long endurance so the battery check passes and is timed.
    limits = replace(SafetyLimits(), endurance_s=7200.0)
    configs = {"default (6 m canvas)": PlanConfig(origin=ORIGIN, limits=limits),
               "stress (20 m canvas)": PlanConfig(origin=ORIGIN, canvas_width_m=20.0,
                                                  limits=limits)}
    results = {}
    for label, cfg in configs.items():
        runs = [run_once(stroke, cfg) for _ in range(args.repeat)]
        names = [k for k in runs[0] if not k.startswith("_")]
        med = {k: statistics.median(r[k] for r in runs) for k in names}
        results[label] = (med, runs[0])

    base_smooth_ms, per_point_geo_ms = baselines_ms(stroke)
    labels = list(results)
    print(f"one {N_POINTS:,}-point hand stroke, median of {args.repeat} runs; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(f"{'stage':<24}" + "".join(f"{lb:>24}" for lb in labels))
    for k in results[labels[0]][0]:
        print(f"{k:<24}" + "".join(f"{results[lb][0][k]:>21.2f} ms" for lb in labels))
    totals = {lb: sum(results[lb][0].values()) for lb in labels}
    print(f"{'TOTAL':<24}" + "".join(f"{totals[lb]:>21.2f} ms" for lb in labels))
    for lb in labels:
        r = results[lb][1]
        print(f"{lb}: {r['_samples']} samples, {r['_waypoints']} waypoints, {r['_items']} items")
    med0 = results[labels[0]][0]
    samples0 = results[labels[0]][1]["_samples"]
    print(f"target < 50 ms (default config): {'ok' if totals[labels[0]] < 50 else 'MISSED'}")
    print(f"baseline smoothing (filterpy, numpy 2-vector state): {base_smooth_ms:.1f} ms "
          f"= x{base_smooth_ms / med0['smoothing']:.1f} the complex-scalar state")
    print(f"baseline geo (per-point pymap3d, {samples0} samples): "
          f"{per_point_geo_ms * samples0:.1f} ms = x"
          f"{per_point_geo_ms * samples0 / med0['geo(all samples)']:.0f} the vectorized call")
    cmd = command_case(stroke)
    print(f"command: dronepaint plan of the stroke: exit {cmd['rc']}, {cmd['wall_ms']:.0f} ms "
          f"wall ({cmd['start_and_imports_ms']:.0f} ms of it: start and imports, "
          f"`dronepaint plan --help`), {cmd['plans']} plan written")
    ok = totals[labels[0]] < 50 and cmd["rc"] == 0 and cmd["plans"] == 1
    print(json.dumps({
        "bench": "trajectory", "points": N_POINTS, "repeat": args.repeat, "command": cmd,
        "targets_met": ok,
        "ms": {lb: {k: round(v, 3) for k, v in results[lb][0].items()} for lb in labels},
        "total_ms": {lb: round(totals[lb], 3) for lb in labels},
        "items": {lb: results[lb][1]["_items"] for lb in labels},
        "target_ms": 50, "ok": totals[labels[0]] < 50,
        "baseline_ms": {"smoothing_numpy_state": round(base_smooth_ms, 2),
                        "geo_per_point": round(per_point_geo_ms * samples0, 2)},
        "load_avg_1min": round(os.getloadavg()[0], 2)}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
