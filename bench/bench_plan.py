"""Benchmark: `dronepaint plan` at drone-show scale (issue 17), the whole command beside its core.

One command: `.venv/bin/python bench/bench_plan.py` (options: --vehicles, --show-vehicles,
--baseline-n, --grid-n, --scale-n, --window-steps). Each command case runs `dronepaint plan` as
a subprocess through a small wrapper process, so its wall time is the user's and its peak memory
(`resource.getrusage(RUSAGE_CHILDREN).ru_maxrss` in the wrapper) is the command's alone:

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
- assignment (`mission.assignment.sparse_assignment`: an ε-scaling auction on a sparse
  candidate graph, `mission.auction`), total distance and time:
  - --baseline-n random positions against scipy's dense `linear_sum_assignment` on the full
    distance matrix (the exact optimum): targets >= 2x faster and within 0.1 %;
  - --grid-n vehicles on a jittered 3 m ground grid to an 8 m sky grid (a scaled layout, where
    the plain nearest targets crowd): within 0.1 % of the dense optimum; and a 3 m ground grid
    onto a vertical wall 2 m apart 20 m up (homes to a vertical formation's slots: crowded
    candidates): reported, no target (the known gap);
  - --scale-n random positions (16,000: the dense matrix alone would be 2 GB): target < 30 s;
    baselines in the same run: scipy's exact sparse LAPJVsp (`min_weight_full_bipartite_matching`)
    on the same candidate graph (the same optimum: the speed-up is the solver's), and the
    optimum of the whole problem (`mission.auction_certify`: ε-complementary slackness checked
    on all N² pairs), which this script proves with its own weak-duality lower bound; target:
    certified and within 0.1 %.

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


def _total_m(a: np.ndarray, b: np.ndarray, target_of: np.ndarray) -> float:
    return float(np.linalg.norm(a - b[target_of], axis=1).sum())


def _vs_dense(case: str, a: np.ndarray, b: np.ndarray) -> dict:
    """The product's sparse assignment against scipy's dense `linear_sum_assignment` on the
    full distance matrix (the exact optimum): time and total distance."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    from mission.assignment import sparse_assignment

    t0 = time.perf_counter()
    ours = _total_m(a, b, sparse_assignment(a, b))
    t_sparse = time.perf_counter() - t0
    t0 = time.perf_counter()
    cost = cdist(a, b)
    r, c = linear_sum_assignment(cost)
    t_dense = time.perf_counter() - t0
    opt = float(cost[r, c].sum())
    return {"case": case, "n": len(a), "sparse_s": t_sparse, "baseline": "dense Hungarian",
            "baseline_s": t_dense, "speedup": t_dense / t_sparse, "total_m": ours,
            "optimum_m": opt, "gap_pct": 100.0 * (ours - opt) / opt}


def _dual_lower_bound_m(a: np.ndarray, b: np.ndarray, price_um: np.ndarray) -> float:
    """Weak duality, for any prices p (square problem): sum_i min_j (d_ij + p_j) - sum_j p_j is
    at most the optimum. Computed here on all pairs (scipy cdist, 512 sources at a time)."""
    from scipy.spatial.distance import cdist

    p = price_um / 1e6
    best = np.concatenate([(cdist(a[s:s + 512], b) + p[None, :]).min(axis=1)
                           for s in range(0, len(a), 512)])
    return float(best.sum() - p.sum())


def _at_scale(n: int, rng: np.random.Generator) -> dict:
    """n random positions: the product's sparse assignment; baselines in the same run: scipy's
    LAPJVsp on the same candidate graph (same optimum), and the optimum of the whole problem
    (`mission.auction_certify`), proven by the dual bound computed here."""
    from mission.assignment import SPARSE_NEIGHBOURS, sparse_assignment
    from mission.auction import candidate_graph, lapjvsp_matching
    from mission.auction_certify import certified_matching

    side = 400.0 * (n / 16000) ** (1 / 3)
    a, b = rng.uniform(0, side, (n, 3)), rng.uniform(0, side, (n, 3))
    t0 = time.perf_counter()
    ours = _total_m(a, b, sparse_assignment(a, b))
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    lap = _total_m(a, b, lapjvsp_matching(candidate_graph(a, b, SPARSE_NEIGHBOURS)).target_of)
    t_lap = time.perf_counter() - t0
    t0 = time.perf_counter()
    cert = certified_matching(a, b, SPARSE_NEIGHBOURS)
    t_cert = time.perf_counter() - t0
    opt = _total_m(a, b, cert.target_of)
    lower = _dual_lower_bound_m(a, b, cert.price_um)
    return {"case": "random", "n": n, "sparse_s": t_ours, "baseline": "LAPJVsp same graph",
            "baseline_s": t_lap, "speedup": t_lap / t_ours, "total_m": ours,
            "lapjvsp_total_m": lap, "optimum_m": opt, "gap_pct": 100.0 * (ours - opt) / opt,
            "optimum_certified": cert.certified, "optimum_s": t_cert, "lower_bound_m": lower,
            "optimum_proven_within_m": opt - lower}


def assignment_core(n: int, grid_n: int, scale_n: int) -> list[dict]:
    """Random positions (n) and two structured layouts (grid_n) against the dense optimum, and
    scale_n random positions against LAPJVsp and the certified optimum."""
    from mission.formation import formation_offsets

    rng = np.random.default_rng(0)
    side = 400.0 * (n / 16000) ** (1 / 3)
    rows = [_vs_dense("random", rng.uniform(0, side, (n, 3)), rng.uniform(0, side, (n, 3)))]
    homes = formation_offsets("grid", grid_n, 3.0) + rng.uniform(-0.5, 0.5, (grid_n, 3)) * [1, 1, 0]
    sky = formation_offsets("grid", grid_n, 8.0) + np.array([20.0, 0.0, 30.0])
    rows.append(_vs_dense("scaled grid", homes, sky))
    wall = formation_offsets("grid", grid_n, 2.0, 0.0, "vertical") + np.array([0.0, 0.0, 20.0])
    rows.append(_vs_dense("ground->wall", formation_offsets("grid", grid_n, 3.0), wall))
    rows.append(_at_scale(scale_n, rng))
    return rows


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


def print_table(rows: list[dict], ver: dict, asg: list[dict]) -> None:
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
    print_assignment(asg)


def print_assignment(asg: list[dict]) -> None:
    head = (f"{'assignment':>12} {'N':>6} {'sparse s':>8} {'baseline':>19} {'base s':>7} "
            f"{'speed-up':>8} {'total m':>11} {'optimum m':>11} {'gap %':>7}")
    print(head)
    print("-" * len(head))
    for a in asg:
        print(f"{a['case']:>12} {a['n']:>6} {a['sparse_s']:>8.2f} {a['baseline']:>19} "
              f"{a['baseline_s']:>7.2f} {a['speedup']:>7.1f}x {a['total_m']:>11.1f} "
              f"{a['optimum_m']:>11.1f} {a['gap_pct']:>7.4f}")
    big = asg[-1]
    print(f"N={big['n']} optimum: {big['optimum_s']:.1f} s, certified on all pairs: "
          f"{big['optimum_certified']}, dual lower bound {big['lower_bound_m']:.2f} m (proven "
          f"within {big['optimum_proven_within_m']:.4f} m); LAPJVsp total "
          f"{big['lapjvsp_total_m']:.2f} m")


def targets_met(rows: list[dict], ver: dict, asg: list[dict], n: int) -> dict[str, bool]:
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
        **assignment_targets(asg),
    }


def assignment_targets(asg: list[dict]) -> dict[str, bool]:
    """Random layouts: >= 2x the dense Hungarian at the smaller N, within 0.1 % of the optimum
    (dense, or certified on all pairs at scale), the large N in < 30 s; the scaled grid within
    0.1 % of its optimum. The ground grid onto a wall is reported without a target."""
    by = {a["case"]: a for a in asg[:-1]}
    big = asg[-1]
    return {
        "assignment_speedup_vs_dense_at_least_2x": by["random"]["speedup"] >= 2.0,
        "assignment_random_within_0_1pct": by["random"]["gap_pct"] <= 0.1,
        "assignment_scaled_grid_within_0_1pct": by["scaled grid"]["gap_pct"] <= 0.1,
        f"assignment_{big['n']}_under_30s": big["sparse_s"] < 30.0,
        f"assignment_{big['n']}_within_0_1pct_of_certified_optimum":
            bool(big["optimum_certified"]) and big["gap_pct"] <= 0.1,
    }


def _rounded(d: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=16000)
    ap.add_argument("--show-vehicles", type=int, default=16000)
    ap.add_argument("--baseline-n", type=int, default=3000,
                    help="random positions against the dense Hungarian")
    ap.add_argument("--grid-n", type=int, default=2000,
                    help="the two structured layouts against the dense Hungarian")
    ap.add_argument("--scale-n", type=int, default=16000,
                    help="random positions against LAPJVsp and the certified optimum")
    ap.add_argument("--window-steps", type=int, default=40)
    ap.add_argument("--wrap", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.wrap:
        print(json.dumps(run_command(json.loads(args.wrap))))
        return 0
    n = args.vehicles
    rows = command_rows(n, args.show_vehicles)
    ver = verification_core(n, args.window_steps)
    asg = assignment_core(args.baseline_n, args.grid_n, args.scale_n)
    print_table(rows, ver, asg)
    targets = targets_met(rows, ver, asg, n)
    asg_json = [_rounded(a) for a in asg]
    print(json.dumps({"bench": "plan", "cases": [_rounded(r) for r in rows],
                      "verification": _rounded(ver), "assignment": asg_json,
                      "targets": targets}))
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
