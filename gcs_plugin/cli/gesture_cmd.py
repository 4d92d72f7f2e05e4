"""`dronepaint gesture train|eval|classify`: train, measure and use the gesture classifier."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gcs_plugin.cli.arg_types import SEED, float_in, int_in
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
    t.add_argument("--report-holdout", action="store_true",
                   help="also train once per person fold (5: webcam authors, HaGRID users) and "
                        "record the held-out figures and relaxed-hand streams (metadata "
                        "metrics_holdout_by_person; 5 more trainings)")
    t.set_defaults(func=_guarded(run_train))

    e = sub.add_parser("eval", help="accuracy, per-class precision/recall, confusion matrix")
    e.add_argument("--landmarks", nargs="+", required=True, metavar="FILE.csv")
    e.add_argument("--model", default=None, help="model .pt (default: the committed one)")
    e.add_argument("--commands", action="store_true",
                   help="also replay the rows as a 30 FPS stream through the command recognizer "
                        "and count right and false commands (JSON key `commands`)")
    e.add_argument("--commands-config", default=None, metavar="FILE.toml",
                   help="recognizer settings for --commands/--streams (default: packaged TOML)")
    e.add_argument("--streams", action="store_true",
                   help="also make webcam-like streams of the relaxed hands (no_gesture rows, "
                        "else all `none` rows) with the gesture rows spliced in, and report "
                        "false commands per minute (JSON key `streams`)")
    e.add_argument("--stream-minutes", type=float_in(0.1, 600.0, unit="min"), default=10.0,
                   help="minutes of each stream kind (relaxed only, spliced), default 10")
    e.add_argument("--stream-seed", type=SEED, default=0)
    e.set_defaults(func=_guarded(run_eval))

    c = sub.add_parser("classify", help="one JSON line per image or CSV row")
    c.add_argument("images", nargs="*", metavar="IMAGE")
    c.add_argument("--landmarks", default=None, metavar="FILE.csv")
    c.add_argument("--model", default=None, help="model .pt (default: the committed one)")
    c.add_argument("--mirrored", action="store_true", help="images are selfie (mirrored) views")
    _tracker_args(c)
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
    _tracker_args(r)
    r.set_defaults(func=_guarded(run_record))


def _tracker_args(p) -> None:
    p.add_argument("--tracker", choices=("hands", "tasks"), default="hands",
                   help="hands: MediaPipe Hands with its bundled models (default); tasks: "
                        "MediaPipe's Tasks HandLandmarker with --hand-model")
    p.add_argument("--hand-model", default=None, metavar="FILE.task",
                   help="your own hand_landmarker.task for --tracker tasks (none is shipped)")


def _tracker(args: argparse.Namespace, static: bool):
    """The tracker the options choose; a missing or wrong model file is bad input (exit 2)."""
    from gesture.errors import ModelError
    from gesture.tracking import open_tracker

    try:
        return open_tracker(args.tracker, args.hand_model, static_image_mode=static,
                            mirrored=args.mirrored)
    except ModelError as exc:
        if args.tracker == "tasks":
            raise UsageError(f"--hand-model: {exc}") from exc
        raise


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

    from gesture.cross_validation import blocked_cross_validation, leave_one_out
    from gesture.datasets import read_shared_data
    from gesture.training import TrainConfig, train, validation_mask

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
                      "of the webcam recordings; 25% of the no_gesture users (person-disjoint); "
                      "rows whose label contradicts their finger geometry "
                      "(gesture.label_audit) are not trained on; temperature and reject "
                      "thresholds are fitted on these rows",
        "metrics_validation": metrics,
        "torch": torch.__version__, "python": platform.python_version(),
    }
    if args.report_loso:
        meta["metrics_leave_one_out"] = leave_one_out(
            data, cfg, log=lambda s: print(s, file=sys.stderr))
    if args.report_cv:
        meta["metrics_blocked_cv"] = blocked_cross_validation(
            data, cfg, log=lambda s: print(s, file=sys.stderr))
    if args.report_holdout:
        from gesture.holdout import holdout_by_person

        meta["metrics_holdout_by_person"] = holdout_by_person(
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
    from gesture.reject import accept_rates

    if args.commands_config and not (args.commands or args.streams):
        raise UsageError("gesture eval: --commands-config needs --commands or --streams")
    commands_cfg = None
    if args.commands or args.streams:  # gesture.commands imports torch: only when needed
        from gesture.commands import DEFAULT_COMMANDS_TOML, CommandConfig

        commands_cfg = CommandConfig.from_toml(args.commands_config or DEFAULT_COMMANDS_TOML)
    data = LandmarkSet.concat([read_landmark_csv(p) for p in args.landmarks])  # input first
    relaxed = _relaxed_rows(data) if args.streams else None
    clf = _load(args.model)
    probs = clf.probs_from_points(data.points)
    pred = clf.reject.decide(probs)  # the decision: per-class reject thresholds
    y = data.label_idx()
    rep = confusion_report(y, pred, CLASSES)
    rep["reject_thresholds"] = clf.reject.to_json()
    rep.update({f"{k}_rate" if k in ("false_accept", "miss") else k: v
                for k, v in accept_rates(pred, y).items()})
    rep["per_source"] = {str(s): float(np.mean(pred[data.source == s] == y[data.source == s]))
                         for s in np.unique(data.source)}
    fair = ~disputed_rows(data.points, data.labels, data.orig_label)
    rep["n_disputed"] = int((~fair).sum())
    rep["accuracy_undisputed"] = float(np.mean(pred[fair] == y[fair])) if fair.any() else None
    print(f"accuracy {rep['accuracy']:.4f} on {rep['n']} hands (after the reject rule)")
    if rep["n_negative"]:
        print(f"  negatives read as a gesture (false accepts) {rep['false_accept_rate']:.4f} "
              f"of {rep['n_negative']}")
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

        stream = replay_as_stream(data, probs, commands_cfg, reject=clf.reject)
        rep["commands"] = stream.to_json()
        print(f"as a 30 FPS stream ({stream.frames} frames, {stream.takes} takes, "
              f"{stream.duration_s:.0f} s): right commands {stream.right_commands}, "
              f"false commands {rep['commands']['false_commands'] or 'none'}")
    if args.streams:
        rep["streams"] = _print_streams(clf, data, relaxed, args, commands_cfg)
    print(json.dumps(rep))
    return 0


def _relaxed_rows(data) -> np.ndarray:
    """Rows the streams show as the idle hand: HaGRIDv2 relaxed hands, else all negatives."""
    from gesture.datasets import RELAXED_FILE

    rel = data.source == RELAXED_FILE
    if not rel.any():
        rel = data.labels == "none"
    if not rel.any():
        raise UsageError("gesture eval --streams: the landmark files hold no relaxed-hand or "
                         "`none` rows to make streams of")
    return rel


def _print_streams(clf, data, relaxed: np.ndarray, args, commands_cfg) -> dict:
    from gesture.streams import evaluate_streams

    gest = data.labels != "none"
    res = evaluate_streams(clf, data.points[relaxed], data.points[gest], data.labels[gest],
                           args.stream_minutes, args.stream_seed, config=commands_cfg)
    out = {k: v.to_json() for k, v in res.items()}
    for name, r in out.items():
        print(f"{name} stream ({r['minutes']:.1f} min, {r['relaxed_minutes']:.1f} of relaxed "
              f"hands): false commands {r['n_false']} = {r['false_per_min']:.3f} per minute "
              f"({10 * r['false_per_relaxed_min']:.2f} per 10 min of relaxed hands); intended "
              f"{r['intended_commands']}, right {r['right_commands']}"
              + (f"; {r['false_commands']}" if r["false_commands"] else ""))
    return out


def run_classify(args: argparse.Namespace) -> int:
    if bool(args.images) == bool(args.landmarks):
        raise UsageError("gesture classify: give IMAGE files or --landmarks FILE.csv (not both)")
    if args.landmarks:
        from gesture.datasets import read_landmark_csv

        data = read_landmark_csv(args.landmarks)  # bad input fails before the model loads
        clf = _load(args.model)
        probs = clf.probs_from_points(data.points)
        for i, p in enumerate(probs):
            r = clf.reading_from_probs(p)
            print(json.dumps({"input": f"{args.landmarks}:{i + 2}", "hand_found": True,
                              "gesture": r.gesture, "confidence": round(r.confidence, 4)}))
        return 0
    from gesture.sources import read_image

    clf = _load(args.model)

    with _tracker(args, static=True) as tracker:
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

    if args.camera is not None:
        source = CameraSource(args.camera)
    elif args.video is not None:
        source = VideoSource(args.video)
    else:
        source = ImageSource(args.images)
    static = args.images is not None
    with source, _tracker(args, static) as tr, \
            RecordingWriter(args.out) as writer:
        n = record(source, tr, writer, max_frames=args.max_frames)
    print(json.dumps({"recording": str(args.out), "frames": n}))
    return 0
