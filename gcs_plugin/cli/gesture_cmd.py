"""`dronepaint gesture train|eval|classify`: train, measure and use the gesture classifier."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gcs_plugin.cli.arg_types import SEED, int_in
from gcs_plugin.errors import UsageError
from gesture.errors import ConfigError, GestureError, LandmarkError, SourceError


def register(subparsers) -> None:
    p = subparsers.add_parser("gesture", help="train / evaluate / run the hand-gesture classifier")
    sub = p.add_subparsers(dest="gesture_command", required=True, metavar="ACTION")

    t = sub.add_parser("train", help="train on the shared landmark CSVs, write model + metadata")
    t.add_argument("--data", required=True, help="folder with the three shared gesture CSVs")
    t.add_argument("--out", required=True, help="model path (.pt); metadata next to it (.json)")
    t.add_argument("--seed", type=SEED, default=0)
    t.add_argument("--epochs", type=int_in(1, 10000), default=80)
    t.add_argument("--threads", type=int, default=1, choices=(1, 2))
    t.add_argument("--report-loso", action="store_true",
                   help="also train once per webcam author / HaGRID source left out and record "
                        "its accuracy (metadata metrics_leave_one_out; ~1 min per unit)")
    t.add_argument("--report-cv", action="store_true",
                   help="also score every webcam row by blocked 5-fold cross-validation "
                        "(metadata metrics_blocked_cv; 5 more trainings)")
    t.set_defaults(func=_guarded(run_train))

    e = sub.add_parser("eval", help="accuracy, per-class precision/recall, confusion matrix")
    e.add_argument("--landmarks", nargs="+", required=True, metavar="FILE.csv")
    e.add_argument("--model", default=None, help="model .pt (default: the committed one)")
    e.add_argument("--commands", action="store_true",
                   help="also replay the rows as a 30 FPS stream through the command recognizer "
                        "and count right and false commands (JSON key `commands`)")
    e.add_argument("--commands-config", default=None, metavar="FILE.toml",
                   help="recognizer settings for --commands (default: the packaged TOML)")
    e.set_defaults(func=_guarded(run_eval))

    c = sub.add_parser("classify", help="one JSON line per image or CSV row")
    c.add_argument("images", nargs="*", metavar="IMAGE")
    c.add_argument("--landmarks", default=None, metavar="FILE.csv")
    c.add_argument("--model", default=None, help="model .pt (default: the committed one)")
    c.add_argument("--mirrored", action="store_true", help="images are selfie (mirrored) views")
    c.set_defaults(func=_guarded(run_classify))

    r = sub.add_parser("record", help="track hands from a camera/video/images into a JSON-lines "
                                      "recording (replay with `dronepaint run --recording`)")
    src = r.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", type=int_in(0, 63), metavar="N", help="OpenCV camera index")
    src.add_argument("--video", metavar="FILE")
    src.add_argument("--images", nargs="+", metavar="PATH", help="image files or folders")
    r.add_argument("--out", required=True, metavar="FILE.jsonl")
    r.add_argument("--max-frames", type=int_in(1, 10**9), default=None)
    r.add_argument("--mirrored", action="store_true", help="frames are selfie (mirrored) views")
    r.set_defaults(func=_guarded(run_record))


def _guarded(fn):
    """Map gesture errors to exit codes here: `except DronePaintError` in cli.main does not catch
    them, because an `except` clause ignores ABC-registered (virtual) subclasses."""

    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except GestureError as exc:
            print(f"dronepaint gesture: error: {exc}", file=sys.stderr)
            return 2 if isinstance(exc, (SourceError, LandmarkError, ConfigError)) else 1

    run.__name__ = fn.__name__
    return run


def _load(model: str | None):
    from gesture.classifier import GestureClassifier

    return GestureClassifier.load_default() if model is None else GestureClassifier.load(model)


def run_train(args: argparse.Namespace) -> int:
    import platform

    import torch

    from gesture.datasets import read_shared_data
    from gesture.training import (
        TrainConfig,
        blocked_cross_validation,
        leave_one_out,
        train,
        validation_mask,
    )

    cfg = TrainConfig(seed=args.seed, epochs=args.epochs, threads=args.threads)
    data, hashes = read_shared_data(args.data)
    val = validation_mask(data, np.random.default_rng(cfg.split_seed))
    print(f"training on {int((~val).sum())} rows, validating on {int(val.sum())}", file=sys.stderr)
    clf, metrics = train(data, val, cfg, log=lambda s: print(s, file=sys.stderr))
    meta = {
        "data_files": [{"name": k, "sha256": v} for k, v in hashes.items()],
        "config": {k: (list(v) if isinstance(v, tuple) else v)
                   for k, v in cfg.__dict__.items()},
        "validation": "hagrid512 rows of HaGRID's user-disjoint val split; 15% stratified random "
                      "of hagrid_landmarks_train (no person ids); last 20% per (author, label) "
                      "of the webcam recordings; rows whose label contradicts their finger "
                      "geometry (gesture.label_audit) are not trained on",
        "metrics_validation": metrics,
        "torch": torch.__version__, "python": platform.python_version(),
    }
    if args.report_loso:
        meta["metrics_leave_one_out"] = leave_one_out(
            data, cfg, log=lambda s: print(s, file=sys.stderr))
    if args.report_cv:
        meta["metrics_blocked_cv"] = blocked_cross_validation(
            data, cfg, log=lambda s: print(s, file=sys.stderr))
    clf.save(args.out, meta)
    print(json.dumps({"model": str(args.out), "val_accuracy": metrics.get("accuracy"),
                      "per_source": metrics.get("per_source"),
                      "per_author": metrics.get("per_author"),
                      "temperature": clf.temperature,
                      "leave_one_out": {k: v["accuracy"] for k, v in
                                        meta.get("metrics_leave_one_out", {}).items()},
                      "blocked_cv": {k: v["accuracy"] for k, v in
                                     meta.get("metrics_blocked_cv", {}).items()}}))
    return 0


def confusion_report(y: np.ndarray, pred: np.ndarray, classes: tuple[str, ...]) -> dict:
    """accuracy, n, per_class {precision, recall, support}, confusion [true][pred]."""
    k = len(classes)
    cm = np.zeros((k, k), dtype=np.int64)
    np.add.at(cm, (y, pred), 1)
    per = {}
    for i, c in enumerate(classes):
        tp, col, row = cm[i, i], cm[:, i].sum(), cm[i].sum()
        per[c] = {"precision": float(tp / col) if col else None,
                  "recall": float(tp / row) if row else None, "support": int(row)}
    return {"accuracy": float(np.trace(cm) / max(cm.sum(), 1)), "n": int(cm.sum()),
            "per_class": per, "confusion": cm.tolist()}


def run_eval(args: argparse.Namespace) -> int:
    from gesture.datasets import CLASSES, LandmarkSet, read_landmark_csv
    from gesture.label_audit import disputed_rows

    if args.commands_config and not args.commands:
        raise UsageError("gesture eval: --commands-config needs --commands")
    commands_cfg = None
    if args.commands:  # gesture.commands imports torch (~2 s): only when needed
        from gesture.commands import DEFAULT_COMMANDS_TOML, CommandConfig

        commands_cfg = CommandConfig.from_toml(args.commands_config or DEFAULT_COMMANDS_TOML)
    data = LandmarkSet.concat([read_landmark_csv(p) for p in args.landmarks])  # input first
    clf = _load(args.model)
    pred = np.argmax(clf.probs_from_points(data.points), axis=1)
    y = data.label_idx()
    rep = confusion_report(y, pred, CLASSES)
    rep["per_source"] = {str(s): float(np.mean(pred[data.source == s] == y[data.source == s]))
                         for s in np.unique(data.source)}
    fair = ~disputed_rows(data.points, data.labels, data.orig_label)
    rep["n_disputed"] = int((~fair).sum())
    rep["accuracy_undisputed"] = float(np.mean(pred[fair] == y[fair])) if fair.any() else None
    print(f"accuracy {rep['accuracy']:.4f} on {rep['n']} hands")
    if rep["n_disputed"]:
        print(f"  {rep['accuracy_undisputed']:.4f} without the {rep['n_disputed']} rows whose "
              "label contradicts their finger geometry (gesture.label_audit)")
    for s, a in rep["per_source"].items():
        print(f"  {s}: {a:.4f}")
    print(f"{'class':>10} {'precision':>9} {'recall':>7} {'n':>6}")
    for c, v in rep["per_class"].items():
        fmt = lambda x: "   -" if x is None else f"{x:.4f}"  # noqa: E731
        print(f"{c:>10} {fmt(v['precision']):>9} {fmt(v['recall']):>7} {v['support']:>6}")
    print("confusion (rows true, columns predicted): " + " ".join(c[:5] for c in CLASSES))
    for c, row in zip(CLASSES, rep["confusion"], strict=True):
        print(f"{c:>10} " + " ".join(f"{v:5d}" for v in row))
    if args.commands:
        from gesture.stream_eval import replay_as_stream

        stream = replay_as_stream(data, clf.probs_from_points(data.points), commands_cfg)
        rep["commands"] = stream.to_json()
        print(f"as a 30 FPS stream ({stream.frames} frames, {stream.takes} takes, "
              f"{stream.duration_s:.0f} s): right commands {stream.right_commands}, "
              f"false commands {rep['commands']['false_commands'] or 'none'}")
    print(json.dumps(rep))
    return 0


def run_classify(args: argparse.Namespace) -> int:
    if bool(args.images) == bool(args.landmarks):
        raise UsageError("gesture classify: give IMAGE files or --landmarks FILE.csv (not both)")
    if args.landmarks:
        from gesture.datasets import read_landmark_csv

        data = read_landmark_csv(args.landmarks)  # bad input fails before the model loads
        clf = _load(args.model)
        probs = clf.probs_from_points(data.points)
        for i, p in enumerate(probs):
            k = int(np.argmax(p))
            print(json.dumps({"input": f"{args.landmarks}:{i + 2}", "hand_found": True,
                              "gesture": clf.classes[k], "confidence": round(float(p[k]), 4)}))
        return 0
    from gesture.sources import read_image
    from gesture.tracking import MediaPipeHandTracker

    clf = _load(args.model)

    with MediaPipeHandTracker(static_image_mode=True, mirrored=args.mirrored) as tracker:
        for i, path in enumerate(args.images):
            hands = tracker.process(read_image(path), float(i))
            rec = {"input": str(Path(path)), "hand_found": bool(hands), "gesture": None,
                   "confidence": None}
            if hands:
                r = clf.classify(hands[0])
                rec.update(gesture=r.gesture, confidence=round(r.confidence, 4),
                           handedness=hands[0].handedness)
            print(json.dumps(rec))
    return 0


def run_record(args: argparse.Namespace) -> int:
    from gesture.sources import CameraSource, ImageSource, RecordingWriter, VideoSource, record
    from gesture.tracking import MediaPipeHandTracker

    if args.camera is not None:
        source = CameraSource(args.camera)
    elif args.video is not None:
        source = VideoSource(args.video)
    else:
        source = ImageSource(args.images)
    static = args.images is not None
    with source, MediaPipeHandTracker(static_image_mode=static, mirrored=args.mirrored) as tr, \
            RecordingWriter(args.out) as writer:
        n = record(source, tr, writer, max_frames=args.max_frames)
    print(json.dumps({"recording": str(args.out), "frames": n}))
    return 0
