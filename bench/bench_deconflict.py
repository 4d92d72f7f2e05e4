"""Benchmark: potential-field deconfliction + independent separation check at drone-show scale,
and the `dronepaint plan` command in which the field runs.

One command: `.venv/bin/python bench/bench_deconflict.py` (options: --sizes, --baseline-max,
--duration-s, --baseline-window-s, --command-vehicles). Each case runs in its own subprocess (so
its peak memory is its own):

- the show: N drones on a 4 m grid at 30 m, 60 s at 10 Hz, the whole formation drifting east at
  0.3 m/s while every drone draws a 1 m circle in the vertical plane (in phase: no conflict);
  four times during the show the drones of every other row swap places with their east
  neighbour head-on within 6 s (a real conflict for half of the swarm each time, resolved by the
  field) — so most drones are deviated for a while and then must return exactly to the stroke;
- "fast" (the product): `mission.deconflict.deconflict` with its k-d tree neighbour search
  (`kdtree_pairs`), then `mission.separation.check_separation_grid` (k-d tree over step
  midpoints, exact closest approach between samples, the ground as an obstacle);
- "pdist" (the baseline, a real library routine, not an N x N x 3 numpy matrix): the same field
  with neighbours from `scipy.spatial.distance.pdist` (C, all pairs, no spatial index) and the
  same per-step closest-pair check with `pdist` over the step midpoints in place of the k-d tree
  (same radius rule, same closest approach). Run for N <= --baseline-max (default 2000) over the
  same whole show, so both fly the same conflicts: the speed-up is the ratio of the totals, and
  the two verified minima must agree to 1 mm (an independent cross-check of the neighbour
  searches and of the checks). --baseline-window-s S runs the baseline on the first S seconds
  only (then the ratio is of seconds per step, and the minima are not compared);
- "command": the user's command, `dronepaint plan` of the example drawing for
  --command-vehicles (200) copies on a vertical circle 3 m apart (the default ground grid of
  homes: the legs to the circle cross, and the field deviates about 90 vehicles), timed as a
  subprocess with its peak RSS; its `summary.json` gives the verified minimum and the deviations.

Reported per show case: seconds to plan, to verify, the total; peak RSS (MB) of the case's
process and its RSS before planning; the verified minimum separation; drones deviated; the
largest deviation. Prints a table and one JSON line; exits 1 when a target is missed.
Targets: 1000 drones < 10 s, 16000 < 180 s (issue 6), >= 2x the pdist baseline at N = 2000 and
its minimum within 1 mm, every minimum >= 1.5 m; the command exits 0 in < 60 s with a verified
minimum >= 1.5 m and the field deviating at least one vehicle (else it does not measure the
field).
"""

from __future__ import annotations

import argparse
import json
import math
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
from scipy.spatial.distance import pdist  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mission.deconflict import DeconflictConfig, deconflict, kdtree_pairs  # noqa: E402
from mission.obstacles import Ground  # noqa: E402
from mission.separation import check_separation_grid  # noqa: E402

DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
EXAMPLE = str(REPO / "mission" / "examples" / "square_circle.json")
COMMAND = ["--origin", "47.397742,8.545594,488", "--share", "copy", "--formation", "circle",
           "--formation-spacing", "3"]


SPACING_M = 4.0
ALT_M = 30.0
SWAPS = ((10.0, 40.0, 0), (25.0, 50.0, 1))  # (swap at, swap back at, row parity), s
SWAP_S = 6.0


def _ease(t: float, t0: float) -> float:
    s = min(max((t - t0) / SWAP_S, 0.0), 1.0)
    return 0.5 * (1.0 - math.cos(math.pi * s))


class Show:
    """The benchmark show's reference positions, computed per step (nothing stored)."""

    def __init__(self, n: int) -> None:
        cols = math.ceil(math.sqrt(n))
        idx = np.arange(n)
        self.n = n
        self.row, self.col = idx // cols, idx % cols
        self.base = np.column_stack([self.col * SPACING_M, self.row * SPACING_M,
                                     np.full(n, ALT_M)]).astype(float)
        has_partner = (self.col % 2 == 0) & (idx + 1 < n) & (self.col + 1 < cols)
        self.sign = np.zeros(n)
        self.sign[has_partner] = 1.0
        self.sign[np.flatnonzero(has_partner) + 1] = -1.0

    def at(self, t: float) -> np.ndarray:
        p = self.base.copy()
        p[:, 0] += 0.3 * t
        w = 2.0 * math.pi / 10.0
        p[:, 0] += math.cos(w * t) - 1.0
        p[:, 2] += math.sin(w * t)
        shift = np.zeros(self.n)
        for t_out, t_back, parity in SWAPS:
            shift[self.row % 2 == parity] = _ease(t, t_out) - _ease(t, t_back)
        p[:, 0] += self.sign * SPACING_M * shift
        return p


def _condensed_pairs(k: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j, of the condensed `pdist` indices k for n points."""
    i = n - 2 - np.floor(np.sqrt(-8.0 * k + 4.0 * n * (n - 1) - 7.0) / 2.0 - 0.5).astype(np.intp)
    j = k + i + 1 - n * (n - 1) // 2 + (n - i) * (n - i - 1) // 2
    return i, j.astype(np.intp)


def pdist_pairs(x_enu_m: np.ndarray, radius_m: float) -> np.ndarray:
    """All pairs (i < j) within radius_m by scipy's `pdist` (all pairs, in C), (P, 2)."""
    n = len(x_enu_m)
    if n < 2:
        return np.empty((0, 2), dtype=np.intp)
    i, j = _condensed_pairs(np.flatnonzero(pdist(x_enu_m) <= radius_m), n)
    return np.column_stack([i, j])


def _closest_approach(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Smallest |r0 + s (r1 - r0)| over s in [0, 1], per row (linear relative motion)."""
    w = r1 - r0
    ww = np.einsum("ij,ij->i", w, w)
    s = np.clip(-np.einsum("ij,ij->i", r0, w) / np.where(ww > 0, ww, 1.0), 0.0, 1.0)
    return np.linalg.norm(r0 + s[:, None] * w, axis=1)


def pdist_check(t: np.ndarray, positions_at, n: int) -> tuple[float, float]:
    """(minimum distance between drones, lowest altitude) over the flight, exact between samples:
    per step the pairs within (nearest midpoint distance + largest step) of each other by `pdist`
    over the step midpoints, then their closest approach (the baseline of the product's check)."""
    best, low = math.inf, math.inf
    a = positions_at(0)
    for k in range(1, len(t)):
        b = positions_at(k)
        d = pdist(0.5 * (a + b))
        radius = float(d.min()) + float(np.linalg.norm(b - a, axis=1).max()) + 1e-9
        i, j = _condensed_pairs(np.flatnonzero(d <= radius), n)
        best = min(best, float(_closest_approach(a[i] - a[j], b[i] - b[j]).min()))
        low = min(low, float(a[:, 2].min()), float(b[:, 2].min()))
        a = b
    return best, low


def run_case(n: int, mode: str, duration_s: float) -> dict:
    show = Show(n)
    t = np.arange(0.0, duration_s + 1e-9, 0.1)
    cfg = DeconflictConfig(min_separation_m=1.5)
    ground = (Ground(0.0),)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    devs = deconflict(t, lambda k: show.at(float(t[k])), n, cfg, ground,
                      pairs_fn=kdtree_pairs if mode == "fast" else pdist_pairs, settle_s=5.0)
    t1 = time.perf_counter()
    tg = devs.t_s

    def positions_at(k: int) -> np.ndarray:
        p = show.at(float(min(tg[k], t[-1])))
        idx, dev = devs.steps[k]
        p[idx] += dev
        return p

    if mode == "fast":
        rep = check_separation_grid(tg, positions_at, n, 1.5, ground, 0.75)
        min_sep = rep.min_separation_m
    else:
        min_sep = pdist_check(tg, positions_at, n)[0]
    t2 = time.perf_counter()
    return {
        "n": n, "mode": mode, "steps": len(tg), "plan_s": t1 - t0, "verify_s": t2 - t1,
        "total_s": t2 - t0, "rss_before_mb": rss0,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "min_separation_m": min_sep, "deviated": int(np.count_nonzero(devs.max_deviation_m > 0)),
        "max_deviation_m": float(devs.max_deviation_m.max()),
        "deviated_samples": devs.deviated_samples,
    }


def run_command(argv: list[str]) -> dict:
    """In the wrapper process: run `argv`, report wall time, exit code, peak RSS of the child."""
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return {"rc": r.returncode, "wall_s": wall,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
            "stderr_tail": r.stderr.strip().splitlines()[-1:] if r.returncode else []}


def command_case(n: int) -> dict:
    """`dronepaint plan` for n copies on a circle (see the module docstring), through the
    wrapper process; the summary's verified minimum and deviations."""
    with tempfile.TemporaryDirectory(prefix="bench_deconflict.") as tmp:
        out = Path(tmp) / "plan"
        argv = [DRONEPAINT, "plan", EXAMPLE, "--vehicles", str(n), *COMMAND, "--out", str(out)]
        w = subprocess.run([sys.executable, __file__, "--wrap", json.dumps(argv)],
                           capture_output=True, text=True, check=True)
        row = {"n": n, **json.loads(w.stdout.strip().splitlines()[-1])}
        summary = out / "summary.json"
        if row["rc"] == 0 and summary.is_file():
            s = json.loads(summary.read_text())
            dev = [float(x) for x in s.get("max_deviation_m") or []]
            row.update(min_separation_m=s.get("min_separation_m"),
                       deviated=sum(1 for x in dev if x > 0),
                       max_deviation_m=max(dev, default=0.0),
                       plans=len(list(out.glob("vehicle_*.plan"))))
    return row


def show_rows(sizes: list[int], args: argparse.Namespace) -> list[dict]:
    """The fast case of every size and the pdist baseline up to --baseline-max, each in its own
    subprocess."""
    rows = []
    for n in sizes:
        for mode in ("fast", "pdist"):
            if mode == "pdist" and n > args.baseline_max:
                continue
            dur = args.duration_s
            if mode == "pdist" and args.baseline_window_s is not None:
                dur = min(args.baseline_window_s, dur)
            out = subprocess.run(
                [sys.executable, __file__, "--case", f"{n}:{mode}", "--duration-s", str(dur)],
                capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(f"  done N={n} {mode}: {rows[-1]['total_s']:.2f} s", file=sys.stderr,
                  flush=True)
    return rows


def speedups(rows: list[dict]) -> dict[str, float]:
    """Per N with a baseline: its seconds per step over the fast case's (over the same steps
    unless --baseline-window-s)."""
    fast = {r["n"]: r for r in rows if r["mode"] == "fast"}
    per_step = {r["n"]: r["total_s"] / r["steps"] for r in rows if r["mode"] == "pdist"}
    return {str(n): round(v / (fast[n]["total_s"] / fast[n]["steps"]), 2)
            for n, v in per_step.items()}


def print_table(rows: list[dict], speedup: dict[str, float], cmd: dict) -> None:
    head = (f"{'N':>6} {'mode':>5} {'steps':>5} {'plan s':>8} {'verify s':>8} {'total s':>8} "
            f"{'peak MB':>8} {'base MB':>7} {'min sep m':>9} {'deviated':>8} {'max dev m':>9} "
            f"{'speed-up':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        up = f"{speedup[str(r['n'])]:.1f}x" if r["mode"] == "pdist" else ""
        print(f"{r['n']:>6} {r['mode']:>5} {r['steps']:>5} {r['plan_s']:>8.2f} "
              f"{r['verify_s']:>8.2f} {r['total_s']:>8.2f} {r['peak_rss_mb']:>8.0f} "
              f"{r['rss_before_mb']:>7.0f} {r['min_separation_m']:>9.3f} {r['deviated']:>8} "
              f"{r['max_deviation_m']:>9.3f} {up:>8}")
    ms = cmd.get("min_separation_m")
    print(f"command: dronepaint plan --vehicles {cmd['n']} (circle 3 m, copies): exit {cmd['rc']}"
          f", {cmd['wall_s']:.1f} s, {cmd['peak_rss_mb']:.0f} MB, verified minimum "
          f"{'-' if ms is None else f'{ms:.3f} m'}, deviated {cmd.get('deviated', '-')} "
          f"(max {cmd.get('max_deviation_m', 0.0):.3f} m)")


def targets_met(rows: list[dict], speedup: dict[str, float], cmd: dict) -> dict[str, bool]:
    fast = {r["n"]: r for r in rows if r["mode"] == "fast"}
    targets = {}
    if 1000 in fast:
        targets["n1000_under_10s"] = fast[1000]["total_s"] < 10.0
    if 16000 in fast:
        targets["n16000_under_180s"] = fast[16000]["total_s"] < 180.0
    if "2000" in speedup:
        targets["speedup_vs_pdist_2000_at_least_2x"] = speedup["2000"] >= 2.0
    for r in rows:
        if r["mode"] == "pdist" and r["steps"] == fast[r["n"]]["steps"]:
            agree = abs(r["min_separation_m"] - fast[r["n"]]["min_separation_m"]) <= 1e-3
            targets[f"pdist_minimum_agrees_{r['n']}"] = agree
    targets["all_min_separation_kept"] = all(r["min_separation_m"] >= 1.5 for r in rows)
    targets["command_exit_0"] = cmd["rc"] == 0
    targets["command_under_60s"] = cmd["wall_s"] < 60.0
    targets["command_min_separation_kept"] = (cmd.get("min_separation_m") or 0.0) >= 1.5
    targets["command_field_deviated_vehicles"] = (cmd.get("deviated") or 0) > 0
    return targets


def _rounded(d: dict) -> dict:
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,1000,2000,5000,16000")
    ap.add_argument("--baseline-max", type=int, default=2000)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--baseline-window-s", type=float, default=None)
    ap.add_argument("--command-vehicles", type=int, default=200)
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--wrap", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.wrap:
        print(json.dumps(run_command(json.loads(args.wrap))))
        return 0
    if args.case:
        n, mode = args.case.split(":")
        print(json.dumps(run_case(int(n), mode, args.duration_s)))
        return 0
    rows = show_rows([int(s) for s in args.sizes.split(",")], args)
    cmd = command_case(args.command_vehicles)
    speedup = speedups(rows)
    print_table(rows, speedup, cmd)
    targets = targets_met(rows, speedup, cmd)
    print(json.dumps({"bench": "deconflict", "duration_s": args.duration_s, "dt_s": 0.1,
                      "baseline_window_s": args.baseline_window_s,
                      "cases": [_rounded(r) for r in rows], "command": _rounded(cmd),
                      "speedup_vs_pdist": speedup, "targets": targets}))
    return 0 if all(targets.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
