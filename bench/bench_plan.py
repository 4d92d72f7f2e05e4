"""Benchmark: `dronepaint plan` at drone-show scale (issue 17), the whole command beside its core.

One command: `.venv/bin/python bench/bench_plan.py` (options: --vehicles, --show-vehicles,
--baseline-n, --window-steps). Each command case runs `dronepaint plan` as a subprocess through a
small wrapper process, so its wall time is the user's and its peak memory (`resource.getrusage(
RUSAGE_CHILDREN).ru_maxrss` in the wrapper) is the command's alone:

- copies: N copies of the example drawing on a horizontal 8 m grid, 1.5 m minimum (the issue's
  target: exit 0, < 180 s, < 4 GB, N plan files, verified minimum >= 1.5 m);
- battery: the same N with a 40 s battery: must fail (exit 2) on the cheap check in < 10 s;
- show: a show-like flight of --show-vehicles: pads on the ground (`--home-layout layered`), a
  layered take-off into a vertical wall of copies 2 m apart (each row of the wall climbs to its
  own altitude and flies its leg in its own layer, 4 m/s), the drawing, the way back and a
  landing on the pads (a 1200 s battery: the 254 m wall's climb and 0.7 m/s descent need it);
  target < 180 s, minimum >= 1.5 m.

Core, in this process, with real baselines measured in the same run:

- verification of the N copies: the show planner's family check (exact: distances inside a
  family of translated copies are constant) against `mission.separation.check_separation_grid`
  (a scipy cKDTree neighbour search per 0.1 s step, the general streamed check) over the same
  flight; the baseline runs the first --window-steps steps and is scaled to the flight's steps
  (its cost per step does not depend on the step: every step has all N vehicles);
- assignment of --baseline-n vehicles: the sparse k-nearest LAPJVsp
  (`mission.assignment.sparse_assignment`) against scipy's dense `linear_sum_assignment` on the
  full cost matrix, speed and total distance: random positions (targets: >= 2x faster, within
  0.1 %; and 16,000 random positions sparse in < 30 s, where the dense cost matrix alone is
  2 GB), and a jittered 3 m ground grid to an 8 m sky grid (reported, no target: the sparse
  candidates crowd there and it came out ~5 % longer than the optimum; adding per-axis
  standardized candidates reached the optimum but made LAPJVsp 300x slower, 22 s at 1,500).

Prints a table and one JSON line; exits 1 when any target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
EXAMPLE = str(REPO / "mission" / "examples" / "square_circle.json")
ORIGIN = "47.397742,8.545594,488"
COPIES = ["--formation", "grid", "--formation-plane", "horizontal", "--share", "copy"]
SHOW = ["--formation", "grid", "--formation-plane", "vertical", "--formation-spacing", "2",
        "--home-layout", "layered", "--canvas-width", "1.5", "--transition-speed", "4",
        "--endurance-s", "1200", "--share", "copy"]


def run_command(argv: list[str]) -> dict:
    """In the wrapper process: run `argv`, report wall time, exit code, peak RSS of the child."""
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return {"rc": r.returncode, "wall_s": wall, "peak_rss_mb": rss,
            "stderr_tail": r.stderr.strip().splitlines()[-1:] if r.returncode else []}


def command_case(name: str, n: int, extra: list[str], out: Path) -> dict:
    argv = [DRONEPAINT, "plan", EXAMPLE, "--origin", ORIGIN, "--vehicles", str(n), *extra,
            "--out", str(out)]
    w = subprocess.run([sys.executable, __file__, "--wrap", json.dumps(argv)],
                       capture_output=True, text=True, check=True)
    row = {"case": name, "n": n, **json.loads(w.stdout.strip().splitlines()[-1])}
    summary = out / "summary.json"
    if row["rc"] == 0 and summary.is_file():
        s = json.loads(summary.read_text())
        row.update(min_separation_m=s.get("min_separation_m"), families=s.get("families"),
                   verification=s.get("verification"),
                   plans=len(list(out.glob("vehicle_*.plan"))))
    return row


def verification_core(n: int, window_steps: int) -> dict:
    from mission.config import PlanConfig
    from mission.files import read_drawing
    from mission.formation import formation_offsets
    from mission.model import GeoPoint
    from mission.pipeline import trajectories_for_drawing
    from mission.separation import check_separation_grid
    from mission.show_plan import ChunkedPositions, plan_show, verify_show
    from mission.swarm import SwarmConfig

    cfg = PlanConfig(origin=GeoPoint(47.397742, 8.545594, 488.0))
    sw = SwarmConfig(formation="grid", spacing_m=8.0, formation_plane="horizontal")
    plan = plan_show(trajectories_for_drawing(read_drawing(EXAMPLE), cfg), n,
                     formation_offsets("grid", n, 8.0), sw)
    t0 = time.perf_counter()
    rep, method = verify_show(plan, sw)
    fast = time.perf_counter() - t0
    pos = ChunkedPositions(plan, sw.dt_s)
    k = min(window_steps, len(pos.t_s))
    t0 = time.perf_counter()
    base = check_separation_grid(pos.t_s[:k], pos.at, n, 1.5, raise_on_violation=False)
    window = time.perf_counter() - t0
    base_full = window * (len(pos.t_s) - 1) / max(k - 1, 1)
    return {"n": n, "method": method, "family_check_s": fast, "ckdtree_window_s": window,
            "window_steps": k, "flight_steps": len(pos.t_s), "ckdtree_flight_s": base_full,
            "speedup": base_full / max(fast, 1e-9), "min_separation_m": rep.min_separation_m,
            "ckdtree_window_min_m": base.min_separation_m}


def _assign_pair(homes: np.ndarray, sky: np.ndarray) -> dict:
    from scipy.optimize import linear_sum_assignment

    from mission.assignment import sparse_assignment

    n = len(homes)
    t0 = time.perf_counter()
    sp = sparse_assignment(homes, sky)
    t_sparse = time.perf_counter() - t0
    t0 = time.perf_counter()
    cost = np.linalg.norm(homes[:, None, :] - sky[None, :, :], axis=2)
    r, c = linear_sum_assignment(cost)
    t_dense = time.perf_counter() - t0
    dense = np.empty(n, dtype=int)
    dense[r] = c
    d_sparse = float(np.linalg.norm(homes - sky[sp], axis=1).sum())
    d_dense = float(np.linalg.norm(homes - sky[dense], axis=1).sum())
    return {"n": n, "sparse_s": t_sparse, "dense_s": t_dense, "speedup": t_dense / t_sparse,
            "sparse_total_m": d_sparse, "dense_total_m": d_dense,
            "cost_ratio": d_sparse / d_dense}


def assignment_core(n: int) -> dict:
    """Random positions (the target case), and a scaled grid (reported: the known gap)."""
    from mission.formation import formation_offsets

    rng = np.random.default_rng(0)
    rand = _assign_pair(rng.uniform(0, 150, (n, 3)), rng.uniform(0, 150, (n, 3)))
    homes = formation_offsets("grid", n, 3.0) + rng.uniform(-0.5, 0.5, (n, 3)) * [1, 1, 0]
    sky = formation_offsets("grid", n, 8.0) + np.array([20.0, 0.0, 30.0])
    from mission.assignment import sparse_assignment

    big = rng.uniform(0, 400, (16000, 3))
    t0 = time.perf_counter()
    sparse_assignment(big, rng.uniform(0, 400, (16000, 3)))
    return {**rand, "scaled_grid": _assign_pair(homes, sky),
            "sparse_16000_s": time.perf_counter() - t0}


def command_rows(n: int, show_n: int) -> list[dict]:
    """The three `dronepaint plan` cases (copies, battery, show), each in a temporary folder."""
    with tempfile.TemporaryDirectory(prefix="bench_plan.") as tmp:
        rows = [command_case("copies", n, COPIES, Path(tmp) / "copies")]
        print(f"  done copies: {rows[-1]['wall_s']:.1f} s", file=sys.stderr, flush=True)
        rows.append(command_case("battery", n, [*COPIES, "--endurance-s", "40"],
                                 Path(tmp) / "battery"))
        rows.append(command_case("show", show_n, SHOW, Path(tmp) / "show"))
        print(f"  done show: {rows[-1]['wall_s']:.1f} s", file=sys.stderr, flush=True)
    return rows


def print_table(rows: list[dict], ver: dict, asg: dict) -> None:
    head = (f"{'case':>8} {'N':>6} {'exit':>4} {'wall s':>8} {'peak MB':>8} {'min sep m':>9} "
            f"{'families':>8} {'plans':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ms = r.get("min_separation_m")
        print(f"{r['case']:>8} {r['n']:>6} {r['rc']:>4} {r['wall_s']:>8.1f} "
              f"{r['peak_rss_mb']:>8.0f} {'' if ms is None else f'{ms:.3f}':>9} "
              f"{r.get('families') or '':>8} {r.get('plans') or '':>6}")
    print(f"verification N={ver['n']}: family check {ver['family_check_s']:.3f} s vs cKDTree "
          f"grid check {ver['ckdtree_flight_s']:.1f} s for {ver['flight_steps']} steps "
          f"(measured on {ver['window_steps']}): {ver['speedup']:.0f}x")
    for name, a in (("random", asg), ("scaled grid", asg["scaled_grid"])):
        print(f"assignment N={a['n']} {name}: sparse {a['sparse_s']:.2f} s vs dense "
              f"linear_sum_assignment {a['dense_s']:.2f} s ({a['speedup']:.1f}x), total "
              f"distance ratio {a['cost_ratio']:.5f}")
    print(f"assignment N=16000 random: sparse {asg['sparse_16000_s']:.2f} s (dense: a 2 GB "
          f"cost matrix, not run)")


def targets_met(rows: list[dict], ver: dict, asg: dict, n: int) -> dict[str, bool]:
    """Each target of the module docstring: met or not."""
    by = {r["case"]: r for r in rows}
    c, b, s = by["copies"], by["battery"], by["show"]
    return {
        "copies_exit_0": c["rc"] == 0,
        "copies_under_180s": c["wall_s"] < 180.0,
        "copies_under_4gb": c["peak_rss_mb"] < 4096.0,
        "copies_all_plans": c.get("plans") == n,
        "copies_min_separation_kept": (c.get("min_separation_m") or 0.0) >= 1.5,
        "battery_fails_exit_2": b["rc"] == 2,
        "battery_fails_under_10s": b["wall_s"] < 10.0,
        "show_exit_0": s["rc"] == 0,
        "show_under_180s": s["wall_s"] < 180.0,
        "show_min_separation_kept": (s.get("min_separation_m") or 0.0) >= 1.5,
        "verification_speedup_at_least_10x": ver["speedup"] >= 10.0,
        "assignment_speedup_at_least_2x": asg["speedup"] >= 2.0,
        "assignment_within_0_1pct": asg["cost_ratio"] <= 1.001,
        "assignment_16000_under_30s": asg["sparse_16000_s"] < 30.0,
    }


def _rounded(d: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=16000)
    ap.add_argument("--show-vehicles", type=int, default=16000)
    ap.add_argument("--baseline-n", type=int, default=3000)
    ap.add_argument("--window-steps", type=int, default=40)
    ap.add_argument("--wrap", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.wrap:
        print(json.dumps(run_command(json.loads(args.wrap))))
        return 0
    n = args.vehicles
    rows = command_rows(n, args.show_vehicles)
    ver = verification_core(n, args.window_steps)
    asg = assignment_core(args.baseline_n)
    print_table(rows, ver, asg)
    targets = targets_met(rows, ver, asg, n)
    asg_json = {**_rounded(asg), "scaled_grid": _rounded(asg["scaled_grid"])}
    print(json.dumps({"bench": "plan", "cases": [_rounded(r) for r in rows],
                      "verification": _rounded(ver), "assignment": asg_json,
                      "targets": targets}))
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
