"""The demo's report, per shape (the paper's Table 1):

- drawn vs target: the operator's stroke (canvas metres) against the shape the operator traced;
- flown vs processed: each drone's flown positions while painting (the runs of its reported
  light output) against the processed trajectory it was streamed (its painted run), errors
  pooled over the drones.

`build_report` makes it, `write_png` draws it, `write_json` writes it, `table_rows` prints it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gcs_plugin.demo.config import IMAGE_SIZE_PX, DemoConfig, DemoError
from gcs_plugin.demo.virtual_operator import shape_path_px
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.session import Session
from mission.canvas import enu_to_canvas, pixels_to_canvas
from mission.evaluation import ErrorStats, path_errors


def _stats_json(e: ErrorStats | None) -> dict | None:
    if e is None:
        return None
    d = e.as_cm()
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in d.items()}


def _pool(stats: list[ErrorStats]) -> ErrorStats | None:
    if not stats:
        return None
    n = sum(s.n for s in stats)
    mean = sum(s.mean_m * s.n for s in stats) / n
    rmse = math.sqrt(sum(s.rmse_m ** 2 * s.n for s in stats) / n)
    times = [s.time_s for s in stats if s.time_s is not None]
    return ErrorStats(max(s.max_m for s in stats), mean, rmse, n,
                      float(np.mean(times)) if times else None)


def build_report(cfg: DemoConfig, session: Session, executor: SwarmExecutor,
                 targets: list[tuple[str, tuple[float, float]]], wall_s: float) -> dict:
    if not session.flown:
        raise DemoError(f"nothing was flown (session {session.state}; last refusal "
                        f"{session.last_refusal})")
    drawing = session.flown[-1]
    painting = executor.paintings[-1]
    shapes = [s for s, _ in targets]
    if len(drawing.strokes) != len(shapes):
        raise DemoError(f"{len(drawing.strokes)} strokes flown for {len(shapes)} shapes")
    w_m = cfg.canvas_width_m
    out: dict = {"vehicles": cfg.vehicles, "mode": executor.cfg.mode, "speed_m_s": cfg.speed_m_s,
                 "canvas_width_m": w_m, "image_size_px": list(IMAGE_SIZE_PX), "shapes": {},
                 "plan": painting.summary, "wall_time_s": round(wall_s, 2)}
    plot: dict = {}
    for k, ((shape, center), stroke) in enumerate(zip(targets, drawing.strokes, strict=True)):
        drawn_m = pixels_to_canvas(stroke.points_px, IMAGE_SIZE_PX, w_m)
        target_m = pixels_to_canvas(shape_path_px(shape, center, cfg.shape_size_px),
                                    IMAGE_SIZE_PX, w_m)
        drawn = path_errors(drawn_m, target_m, stroke.t_s)
        per_vehicle, flown_plot = {}, None
        for name, vf in painting.vehicles.items():
            planned = vf.light_runs()           # what was sent: the reference of each stroke
            # what the vehicle painted: the runs of its reported light output, never the schedule
            runs = executor.recorders[name].reported_light_runs(
                vf.started_unix_s, (vf.finished_unix_s or math.inf) + 2.0) \
                if vf.started_unix_s is not None else []
            if len(runs) != len(shapes) or len(planned) != len(shapes) or vf.error:
                per_vehicle[name] = {"error": vf.error or f"the vehicle reported {len(runs)} lit "
                                              f"runs for {len(shapes)} strokes"}
                continue
            t0, t1, flown = runs[k]
            ref = planned[k][2]
            tt = np.array([r["t_unix_s"] for r in executor.recorders[name].rows
                           if t0 <= r["t_unix_s"] <= t1 and r["light_on"] == 1])
            e = path_errors(flown, ref, tt if len(tt) == len(flown) else None)
            per_vehicle[name] = {"stats": e}
            if flown_plot is None:
                flown_plot = (ref, flown)
        pooled = _pool([v["stats"] for v in per_vehicle.values() if "stats" in v])
        out["shapes"][shape] = {
            "drawn_vs_target": _stats_json(drawn),
            "flown_vs_processed": _stats_json(pooled),
            "per_vehicle": {n: _stats_json(v["stats"]) if "stats" in v else v
                            for n, v in per_vehicle.items()},
        }
        plot[shape] = (target_m, drawn_m, flown_plot)
    out["plot"] = plot  # removed before writing JSON
    return out


def write_png(report: dict, cfg: DemoConfig, path: Path, painting) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pc = painting
    shapes = list(report["plot"])
    fig, axes = plt.subplots(1, len(shapes), figsize=(5 * len(shapes), 5), squeeze=False)
    for ax, shape in zip(axes[0], shapes, strict=True):
        target_m, drawn_m, flown = report["plot"][shape]
        ax.plot(target_m[:, 0], target_m[:, 1], "--", color="0.5", label="target")
        ax.plot(drawn_m[:, 0], drawn_m[:, 1], color="tab:red", lw=1, label="drawn (hand)")
        if flown is not None:
            ref, fl = flown
            # the drone's copy sits at its formation offset: show it over the drawing
            ref_c = enu_to_canvas(ref, pc["heading_deg"], pc["base_alt_m"])
            fl_c = enu_to_canvas(fl, pc["heading_deg"], pc["base_alt_m"])
            off = ref_c[:, :2].mean(axis=0) - drawn_m.mean(axis=0)
            ax.plot(ref_c[:, 0] - off[0], ref_c[:, 1] - off[1], color="tab:blue", lw=1.5,
                    label="processed")
            ax.plot(fl_c[:, 0] - off[0], fl_c[:, 1] - off[1], ".", ms=2, color="tab:green",
                    label="flown (drone 1)")
        s = report["shapes"][shape]
        d, f = s["drawn_vs_target"], s["flown_vs_processed"]
        title = f"{shape}\ndrawn-target mean {d['mean_cm']:.1f} cm"
        if f:
            title += f", flown-processed mean {f['mean_cm']:.1f} cm"
        ax.set_title(title, fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("canvas x (m)")
        ax.set_ylabel("canvas y (m)")
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_json(report: dict, path: Path) -> None:
    """`report` (without its plot data) as JSON, replacing `path` in one step."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(report, indent=2, allow_nan=False, default=_json_default) + "\n")
    tmp.replace(path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def table_rows(report: dict) -> list[list[str]]:
    """The Table-1-like rows: shape, drawn-vs-target max/mean/RMSE/time, flown-vs-processed."""
    rows = []

    def f(d: dict | None, k: str, fmt: str = "{:.1f}") -> str:
        return "—" if not d or d.get(k) is None else fmt.format(d[k])

    for shape, s in report["shapes"].items():
        d, fl = s["drawn_vs_target"], s["flown_vs_processed"]
        rows.append([shape, f(d, "max_cm"), f(d, "mean_cm"), f(d, "rmse_cm"), f(d, "time_s"),
                     f(fl, "max_cm"), f(fl, "mean_cm"), f(fl, "rmse_cm"), f(fl, "time_s")])
    return rows
