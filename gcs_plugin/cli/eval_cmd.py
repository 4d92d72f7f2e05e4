"""`dronepaint eval (JOURNAL… | --strokes FILE…) --target square|circle|triangle|FILE`

The paper's evaluation (DronePaint, Table 1) for recorded sessions, hand or mouse: every stroke is
one trial; its error is the distance of each stroke point from the target shape, in canvas
metres (pixels × canvas width / image width). Prints max, mean and RMSE in cm and the drawing
time per trial, then the mean over trials with the 95 % confidence interval of the mean error
(Student's t over trials), and as its last line a JSON object with the same figures.

Where the target was shown: a journal written by the demo or the console records the targets'
placement (`session_start.meta.targets`), and only the strokes traced over a target of the given
shape are evaluated; otherwise, or with `--fit`, every stroke is a trial and the target's centre
and size are fitted to it (least mean distance). A target FILE is JSON
`{"polyline_px": [[u, v], ...]}` in the strokes' image pixels. Journals contribute the strokes of
every drawing the operator confirmed (or, if none was confirmed, of the drawing left at the end).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from gcs_plugin.cli.arg_types import float_in
from gcs_plugin.errors import UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser("eval", help="the paper's Table-1 evaluation of recorded strokes",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("journals", nargs="*", type=Path, metavar="JOURNAL",
                   help="session journals (JSON lines)")
    p.add_argument("--strokes", nargs="+", type=Path, metavar="FILE", default=[],
                   help="drawing JSON files instead of journals")
    p.add_argument("--target", required=True, help="square, circle, triangle, or a JSON FILE")
    p.add_argument("--canvas-width", type=float_in(0, 1000, unit="m", lo_open=True),
                   default=6.0, metavar="M",
                   help="flight-zone width the image width maps to (default 6 m)")
    p.add_argument("--fit", action="store_true",
                   help="fit the target's centre and size to each stroke")
    p.add_argument("--plot", type=Path, metavar="PNG", help="write a plot of strokes and target")
    p.set_defaults(func=run)


def _strokes(args) -> list[tuple[str, object, tuple[int, int], dict]]:
    """(label, Stroke, image size, meta) for every stroke of the inputs."""
    from gcs_plugin.operator.journal import confirmed_drawings, read_journal, replay, session_meta
    from mission.files import read_drawing

    if not args.journals and not args.strokes:
        raise UsageError("give JOURNAL files or --strokes FILE...")
    out = []
    for path in args.journals:
        events = read_journal(path).events
        drawings = confirmed_drawings(events) or [replay(events).drawing()]
        meta = session_meta(events)
        for k, d in enumerate(drawings):
            for i, s in enumerate(d.strokes):
                out.append((f"{path.parent.name}/{path.name}#{k}.{i}", s, d.image_size_px, meta))
    for path in args.strokes:
        d = read_drawing(path)
        for i, s in enumerate(d.strokes):
            out.append((f"{path.name}#{i}", s, d.image_size_px, {}))
    if not out:
        raise UsageError("no strokes in the given inputs")
    return out


def _target_px(args, stroke, meta: dict) -> np.ndarray | None:
    """The target polyline in pixels, or None when it must be fitted."""
    from gcs_plugin.demo.virtual_operator import shape_path_px
    from mission.evaluation import SHAPES

    if args.target not in SHAPES:
        path = Path(args.target)
        try:
            doc = json.loads(path.read_text())
            poly = np.asarray(doc["polyline_px"], dtype=float)
        except (OSError, ValueError, KeyError, TypeError, OverflowError, RecursionError) as exc:
            raise UsageError(f"--target {path}: expected a shape name or a JSON file with "
                             f"'polyline_px' ({exc})") from exc
        numbers = isinstance(doc["polyline_px"], list) and all(
            isinstance(p, list) and all(type(v) in (int, float) for v in p)
            for p in doc["polyline_px"])
        if not numbers or poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 2 \
                or not np.isfinite(poly).all():
            raise UsageError(f"--target {path}: polyline_px must be [[u, v], ...] (>= 2 points, "
                             "finite numbers)")
        return poly
    if args.fit:
        return None
    t = _nearest_target(stroke, meta)
    if t is None or t["shape"] != args.target:
        return None
    return shape_path_px(args.target, tuple(t["center_px"]), float(t["size_px"]))


def _nearest_target(stroke, meta: dict) -> dict | None:
    """The recorded target placement closest to the stroke (None if none was recorded)."""
    placed = [t for t in meta.get("targets", []) if "center_px" in t and "size_px" in t]
    if not placed:
        return None
    c = np.asarray(stroke.points_px).mean(axis=0)
    return min(placed, key=lambda t: float(np.linalg.norm(np.asarray(t["center_px"]) - c)))


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from mission.canvas import pixels_to_canvas
    from mission.evaluation import SHAPES, fit_target, path_errors, summarize, target_polyline

    rows, trials, plots = [], [], []
    for label, stroke, size, meta in _strokes(args):
        near = _nearest_target(stroke, meta)
        if args.target in SHAPES and near is not None and near.get("shape") != args.target \
                and not args.fit:
            continue  # a stroke traced over another target of the session
        pts_m = pixels_to_canvas(stroke.points_px, size, args.canvas_width)
        tgt_px = _target_px(args, stroke, meta)
        if tgt_px is None:
            centre, side = fit_target(pts_m, args.target)
            tgt_m = target_polyline(args.target, centre, side)
            how = "fitted"
        else:
            tgt_m = pixels_to_canvas(tgt_px, size, args.canvas_width)
            how = "as shown"
        e = path_errors(pts_m, tgt_m, stroke.t_s)
        trials.append(e)
        rows.append((label, how, e))
        plots.append((label, pts_m, tgt_m))
    if not trials:
        raise UsageError(f"no stroke was traced over a {args.target} target")
    shape = args.target if args.target in SHAPES else Path(args.target).stem
    summary = summarize(shape, trials)
    table = Table(title=f"{shape}: {len(trials)} trial(s), errors in cm, time in s")
    for col in ("trial", "target", "max", "mean", "RMSE", "time"):
        table.add_column(col, justify="right")
    for label, how, e in rows:
        c = e.as_cm()
        table.add_row(label, how, f"{c['max_cm']:.1f}", f"{c['mean_cm']:.1f}",
                      f"{c['rmse_cm']:.1f}", f"{c['time_s']:.1f}")
    s = summary.as_cm()
    ci = "—" if s["mean_ci95_cm"] is None else \
        f"{s['mean_ci95_cm'][0]:.1f}–{s['mean_ci95_cm'][1]:.1f}"
    table.add_row("mean", f"95% CI {ci}", f"{s['max_cm']:.1f}", f"{s['mean_cm']:.1f}",
                  f"{s['rmse_cm']:.1f}", f"{s['time_s']:.1f}" if s["time_s"] else "—")
    Console(file=sys.stdout).print(table)
    if args.plot:
        _plot(args.plot, plots, shape)
    print(json.dumps({"summary": s, "trials": [{"trial": r[0], "target": r[1], **r[2].as_cm()}
                                               for r in rows]}))
    return 0


def _plot(path: Path, plots, shape: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(plots)
    cols = min(n, 4)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, (label, pts, tgt) in zip(axes.flat, plots, strict=False):
        ax.plot(tgt[:, 0], tgt[:, 1], "--", color="0.5", label=f"target {shape}")
        ax.plot(pts[:, 0], pts[:, 1], color="tab:red", lw=1, label="drawn")
        ax.set_title(label, fontsize=8)
        ax.set_aspect("equal")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
