"""Gesture benchmark: classifier per hand, and the whole path on 640x480 frames, on one core.

    .venv/bin/python bench/bench_gesture.py [--frames-per-photo 30] [--iters 2000] \
        [--min-fps 60] [--max-classifier-p99-ms 1.0]

Targets (issue 16): the whole path (MediaPipe + features + classifier) >= 60 FPS in video mode on
one core at 640x480, and the classifier (features + MLP + reject rule, per hand) p99 < 1 ms. The
script exits 1 when either target is missed (0 when both are met), after printing the table.

The process pins itself to one CPU core (sched_setaffinity) and torch to one thread, so MediaPipe,
features and classifier all share one core. Frames: each real photo of ../shared/data/gestures/
images placed in a 640x480 frame (edge-replicated border) and moved 2 px per frame, 30 frames per
photo — a hand that moves and changes gesture every second. Baselines in the same run: static
(per-image palm detection) vs video mode (tracking), and the classifier against the 33.3 ms frame
budget of a 30 FPS camera. Prints a table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

PHOTOS = REPO.parent / "shared" / "data" / "gestures" / "images"
EXPECTED = {"fist": "none", "four": "four", "like": "thumbs up", "ok": "okay", "one": "one",
            "palm": "five", "peace": "two", "rock": "rock", "three": "three", "three2": "three"}


def frames_from_photos(per_photo: int) -> list[tuple[str, np.ndarray]]:
    import cv2

    out = []
    for p in sorted(PHOTOS.glob("*.png")):
        img = cv2.imread(str(p))
        base = cv2.copyMakeBorder(img, 90, 90, 170, 170, cv2.BORDER_REPLICATE)  # 640 x 480
        for i in range(per_photo):
            out.append((p.stem, np.ascontiguousarray(np.roll(base, 2 * i - per_photo, axis=1))))
    return out


def pct(a: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(a) * 1e3, q))


def time_classifier(clf, hands: list, iters: int) -> tuple[list[float], list[float]]:
    """(features s, classify s) per call: the classifier alone (features + MLP + softmax)."""
    from gesture.features import hand_features

    t_feat, t_cls = [], []
    for i in range(iters):
        h = hands[i % len(hands)]
        t0 = time.perf_counter()
        hand_features(h)
        t1 = time.perf_counter()
        clf.classify(h)
        t2 = time.perf_counter()
        t_feat.append(t1 - t0)
        t_cls.append(t2 - t1)
    return t_feat, t_cls


def whole_path(clf, frames: list[tuple[str, np.ndarray]], static: bool) -> dict:
    """MediaPipe + classifier on every frame: FPS, per-frame percentiles, found and right shares."""
    from gesture.tracking import MediaPipeHandTracker

    with MediaPipeHandTracker(static_image_mode=static) as tr:
        tr.process(frames[0][1], 0.0)  # warm-up
        n_ok = n_found = 0
        per_frame = []
        t_start = time.perf_counter()
        for k, (name, f) in enumerate(frames):
            t0 = time.perf_counter()
            hs = tr.process(f, k / 30)
            g = clf.classify(hs[0]).gesture if hs else None
            per_frame.append(time.perf_counter() - t0)
            n_found += bool(hs)
            n_ok += g == EXPECTED[name]
        wall = time.perf_counter() - t_start
    return {"fps": len(frames) / wall, "p50_ms": pct(per_frame, 50),
            "p99_ms": pct(per_frame, 99), "found": n_found / len(frames),
            "correct": n_ok / len(frames), "frames": len(frames)}


def _print_table(rows: list[tuple], res: dict, cls: dict, args, core: int, n_frames: int
                 ) -> tuple[float, bool, bool]:
    """The table and the target lines; returns (video/static FPS ratio, fps met, p99 met)."""
    print(f"one core (cpu {core}), torch threads 1, {n_frames} frames 640x480, "
          f"{args.iters} classifier calls")
    print(f"{'stage':<34}{'p50 ms':>9}{'p99 ms':>9}  note")
    for name, p50, p99, note in rows:
        print(f"{name:<34}{p50:9.3f}{p99:9.3f}  {note}")
    ratio = res["video"]["fps"] / res["static"]["fps"]
    print(f"video vs static mode: {ratio:.2f}x FPS")
    fps_ok = res["video"]["fps"] >= args.min_fps
    p99_ok = cls["p99_ms"] < args.max_classifier_p99_ms
    print(f"target video mode >= {args.min_fps:g} FPS: {'met' if fps_ok else 'MISSED'} "
          f"({res['video']['fps']:.1f}); classifier p99 < {args.max_classifier_p99_ms:g} ms: "
          f"{'met' if p99_ok else 'MISSED'} ({cls['p99_ms']:.3f})")
    return ratio, fps_ok, p99_ok


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames-per-photo", type=int, default=30)
    ap.add_argument("--iters", type=int, default=2000)
    ap.add_argument("--min-fps", type=float, default=60.0, help="video-mode target (FPS)")
    ap.add_argument("--max-classifier-p99-ms", type=float, default=1.0)
    args = ap.parse_args()
    core = sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {core})
    import torch

    torch.set_num_threads(1)
    from gesture.classifier import GestureClassifier
    from gesture.tracking import MediaPipeHandTracker

    clf = GestureClassifier.load_default()
    frames = frames_from_photos(args.frames_per_photo)
    with MediaPipeHandTracker(static_image_mode=True) as tr:
        hands = [h for name, f in frames[:: args.frames_per_photo] for h in tr.process(f, 0.0)[:1]]
    t_feat, t_cls = time_classifier(clf, hands, args.iters)
    rows, res = [], {}
    for mode, static in (("static", True), ("video", False)):
        res[mode] = whole_path(clf, frames, static)
        rows.append((f"whole path, {mode} mode", res[mode]["p50_ms"], res[mode]["p99_ms"],
                     f"{res[mode]['fps']:.1f} FPS, right {res[mode]['correct']:.1%}"))
    cls = {"p50_ms": pct(t_cls, 50), "p99_ms": pct(t_cls, 99)}
    feat = {"p50_ms": pct(t_feat, 50), "p99_ms": pct(t_feat, 99)}
    rows.insert(0, ("features only", feat["p50_ms"], feat["p99_ms"], ""))
    rows.insert(1, ("classify(hand): features + MLP", cls["p50_ms"], cls["p99_ms"],
                    f"{33.33 / cls['p50_ms']:.0f}x inside a 30 FPS frame"))
    ratio, fps_ok, p99_ok = _print_table(rows, res, cls, args, core, len(frames))
    print(json.dumps({"bench": "gesture", "cpu_core": core,
                      "classifier_p50_ms": cls["p50_ms"], "classifier_p99_ms": cls["p99_ms"],
                      "features_p50_ms": feat["p50_ms"],
                      "video_fps": res["video"]["fps"], "static_fps": res["static"]["fps"],
                      "video_vs_static": ratio, "video": res["video"], "static": res["static"],
                      "target_fps": args.min_fps,
                      "target_classifier_p99_ms": args.max_classifier_p99_ms,
                      "meets_fps": fps_ok, "meets_classifier_p99": p99_ok,
                      "meets_target": fps_ok and p99_ok}))
    return 0 if fps_ok and p99_ok else 1


if __name__ == "__main__":
    sys.exit(main())
