"""Benchmark: potential-field deconfliction + independent separation check at drone-show scale.

One command: `.venv/bin/python bench/bench_deconflict.py` (options: --sizes, --naive-max,
--duration-s). Each case runs in its own subprocess (so its peak memory is its own):

- the show: N drones on a 4 m grid at 30 m, 60 s at 10 Hz, the whole formation drifting east at
  0.3 m/s while every drone draws a 1 m circle in the vertical plane (in phase: no conflict);
  four times during the show the drones of every other row swap places with their east
  neighbour head-on within 6 s (a real conflict for half of the swarm each time, resolved by the
  field) — so most drones are deviated for a while and then must return exactly to the stroke;
- "fast": `mission.deconflict.deconflict` with the k-d tree neighbour search, then
  `mission.separation.check_separation_grid` (k-d tree over step midpoints);
- "naive": the same field with `dense_pairs` (the O(N²) all-pairs distance matrix a plain
  potential-field implementation uses) and an all-pairs closest-approach check, run only for
  N ≤ --naive-max (default 2000). Its cost per step does not depend on where the drones are
  (always all N² pairs), so to spare the shared machine it runs the first --naive-window-s
  (default 12 s, which includes the start of the first swap) and the speed-up compares seconds
  per step: naive (window) / fast (whole show, conflicts included).

Reported per case: seconds to plan, to verify, the total; peak RSS (MB) of the case's process and
its RSS before planning; the verified minimum separation; drones deviated; the largest deviation.
Ends with one JSON line.
Targets (issue 6): 1000 drones < 10 s, 16000 < 180 s, speed-up >= 20 at N = 2000.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mission.deconflict import DeconflictConfig, deconflict, dense_pairs, kdtree_pairs  # noqa: E402
from mission.obstacles import Ground  # noqa: E402
from mission.separation import check_separation_grid  # noqa: E402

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


def naive_check(t: np.ndarray, positions_at, n: int) -> float:
    """All-pairs closest approach per step (the O(N²) verification baseline)."""
    iu, ju = np.triu_indices(n, 1)
    best = math.inf
    a = positions_at(0)
    for k in range(1, len(t)):
        b = positions_at(k)
        r0 = a[iu] - a[ju]
        w = (b[iu] - b[ju]) - r0
        ww = np.einsum("ij,ij->i", w, w)
        s = np.clip(-np.einsum("ij,ij->i", r0, w) / np.where(ww > 0, ww, 1.0), 0.0, 1.0)
        d = np.linalg.norm(r0 + s[:, None] * w, axis=1)
        best = min(best, float(d.min()))
        a = b
    return best


def run_case(n: int, mode: str, duration_s: float) -> dict:
    show = Show(n)
    t = np.arange(0.0, duration_s + 1e-9, 0.1)
    cfg = DeconflictConfig(min_separation_m=1.5)
    ground = (Ground(0.0),)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    devs = deconflict(t, lambda k: show.at(float(t[k])), n, cfg, ground,
                      pairs_fn=kdtree_pairs if mode == "fast" else dense_pairs, settle_s=5.0)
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
        min_sep = naive_check(tg, positions_at, n)
    t2 = time.perf_counter()
    deviated = int(np.count_nonzero(devs.max_deviation_m > 0))
    return {
        "n": n, "mode": mode, "steps": len(tg), "plan_s": t1 - t0, "verify_s": t2 - t1,
        "total_s": t2 - t0, "rss_before_mb": rss0,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "min_separation_m": min_sep, "deviated": deviated,
        "max_deviation_m": float(devs.max_deviation_m.max()),
        "deviated_samples": devs.deviated_samples,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,1000,2000,5000,16000")
    ap.add_argument("--naive-max", type=int, default=2000)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--naive-window-s", type=float, default=12.0)
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        n, mode = args.case.split(":")
        print(json.dumps(run_case(int(n), mode, args.duration_s)))
        return 0
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    for n in sizes:
        for mode in ("fast", "naive"):
            if mode == "naive" and n > args.naive_max:
                continue
            dur = args.duration_s if mode == "fast" else min(args.naive_window_s, args.duration_s)
            out = subprocess.run(
                [sys.executable, __file__, "--case", f"{n}:{mode}", "--duration-s", str(dur)],
                capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            r = rows[-1]
            print(f"  done N={n} {mode}: {r['total_s']:.2f} s", file=sys.stderr, flush=True)
    fast = {r["n"]: r for r in rows if r["mode"] == "fast"}
    naive = {r["n"]: r for r in rows if r["mode"] == "naive"}
    head = (f"{'N':>6} {'mode':>5} {'steps':>5} {'plan s':>8} {'verify s':>8} {'total s':>8} "
            f"{'peak MB':>8} {'base MB':>7} {'min sep m':>9} {'deviated':>8} {'max dev m':>9} "
            f"{'speed-up':>8}")
    print(head)
    print("-" * len(head))

    def per_step(r: dict) -> float:
        return r["total_s"] / r["steps"]

    speedup = {str(n): round(per_step(naive[n]) / per_step(fast[n]), 2) for n in naive}
    for r in rows:
        up = f"{speedup[str(r['n'])]:.1f}x" if r["mode"] == "naive" else ""
        print(f"{r['n']:>6} {r['mode']:>5} {r['steps']:>5} {r['plan_s']:>8.2f} "
              f"{r['verify_s']:>8.2f} {r['total_s']:>8.2f} {r['peak_rss_mb']:>8.0f} "
              f"{r['rss_before_mb']:>7.0f} {r['min_separation_m']:>9.3f} {r['deviated']:>8} "
              f"{r['max_deviation_m']:>9.3f} {up:>8}")
    targets = {}
    if 1000 in fast:
        targets["n1000_under_10s"] = fast[1000]["total_s"] < 10.0
    if 16000 in fast:
        targets["n16000_under_180s"] = fast[16000]["total_s"] < 180.0
    if 2000 in naive:
        targets["speedup_2000_at_least_20x"] = speedup["2000"] >= 20.0
    targets["all_min_separation_kept"] = all(r["min_separation_m"] >= 1.5 for r in rows)
    print(json.dumps({"bench": "deconflict", "duration_s": args.duration_s, "dt_s": 0.1,
                      "naive_window_s": args.naive_window_s,
                      "cases": [{k: (round(v, 4) if isinstance(v, float) else v)
                                 for k, v in r.items()} for r in rows],
                      "speedup_vs_naive": speedup, "targets": targets}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
