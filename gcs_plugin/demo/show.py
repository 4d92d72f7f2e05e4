"""`dronepaint demo`: the whole system with no hardware and no camera.

A virtual operator — the project's hand-pose synthesizer (`gesture.synthetic_hands`) — stands in
front of a virtual camera: thumbs up (take off), traces a square, a circle and a triangle with the
index finger ("one", the pen), draws a slip and erases it ("two"), confirms ("okay"), waits for the
painting, and lands ("rock"). Every frame goes through the real classifier and command recognizer,
the session, the mission pipeline and swarm planner, and MAVSDK links (`PX4Link`) to an in-process
simulated fleet (`sim_harness.Fleet`, real MAVLink over UDP loopback on free ports, real time) that
flies it in offboard mode.

The fleet runs on its own event loop in a background thread: the ground station's loop (MAVSDK,
session, console) and the vehicles' physics then never wait on each other.

The report compares, per shape (the paper's Table 1):
- drawn vs target: the operator's stroke (canvas metres) against the shape the operator traced;
- flown vs processed: each drone's flown positions while painting against the processed
  trajectory it was streamed (its painted run), errors pooled over the drones.
It is written to `OUT/report.json` and drawn in `OUT/report.png`; the session journal is
`OUT/session.jsonl` and the vehicles' telemetry `OUT/flight_<name>.csv`.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_plugin.errors import GcsError
from gcs_plugin.operator.console.model import ConsoleModel
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.journal import Journal
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.perception import Perception
from gcs_plugin.operator.session import Session, SessionState
from gcs_plugin.sim_fleet import ThreadedFleet
from gesture.classifier import GestureClassifier
from gesture.commands import CommandConfig, CommandRecognizer
from gesture.synthetic_hands import HandSynthesizer, SynthConfig
from mission.canvas import enu_to_canvas, pixels_to_canvas
from mission.config import PlanConfig
from mission.evaluation import ErrorStats, path_errors, target_polyline
from mission.model import GeoPoint
from mission.swarm import SwarmConfig
from sim_harness.fleet import free_udp_ports

IMAGE_SIZE_PX = (640, 480)


class DemoError(GcsError):
    """The demo could not run (fleet, links, or the operator script stalled); says where."""


@dataclass(frozen=True)
class DemoConfig:
    """vehicles: simulated drones; shapes: what the operator traces (square/circle/triangle).

    shape_size_px: each target's size in the 640x480 image (the canvas is canvas_width_m wide).
    hand_speed_px_s: how fast the fingertip moves while tracing. slip: draw and erase a slip.
    """

    vehicles: int = 3
    shapes: tuple[str, ...] = ("square", "circle", "triangle")
    speed_m_s: float = 1.0
    canvas_width_m: float = 6.0
    shape_size_px: float = 160.0
    hand_speed_px_s: float = 170.0
    fps: float = 30.0
    hand_depth_m: float = 0.55
    slip: bool = True
    seed: int = 7
    formation: str = "line"
    formation_spacing_m: float = 7.0
    home_spacing_m: float = 5.0
    transit_speed_m_s: float = 1.0
    drag_coeff: float = 1.0
    max_acc_m_s2: float = 2.0
    telemetry_hz: float = 20.0
    flight_timeout_s: float = 240.0
    console_port: int | None = None
    """Serve the web console on 127.0.0.1:<port> while the demo runs (0: any free port)."""


def shape_path_px(shape: str, center_px: tuple[float, float], size_px: float) -> np.ndarray:
    """The closed target shape as an image path (pixels, v down), starting at a corner/left."""
    poly = target_polyline(shape, (0.0, 0.0), size_px, 60)
    if shape == "circle":  # start on the left, go round like a hand would
        poly = poly[::-1]
    return np.column_stack([center_px[0] + poly[:, 0], center_px[1] - poly[:, 1]])


def layout(cfg: DemoConfig) -> list[tuple[str, tuple[float, float]]]:
    """Targets side by side across the image."""
    w, h = IMAGE_SIZE_PX
    n = len(cfg.shapes)
    xs = np.linspace(w / (2 * n), w - w / (2 * n), n)
    return [(s, (float(x), h * 0.45)) for s, x in zip(cfg.shapes, xs, strict=True)]


def points_along(path: np.ndarray, speed_px_s: float, fps: float) -> np.ndarray:
    """Points along `path` (pixels) at constant speed, one per frame, both ends included."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(math.ceil(s[-1] / (speed_px_s / fps)), 1)
    q = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(q, s, path[:, 0]), np.interp(q, s, path[:, 1])])


class VirtualOperator:
    """Plays the operator: synthesized hands, one frame at a time, into the live loop."""

    def __init__(self, loop: LiveLoop, session: Session, cfg: DemoConfig,
                 log: Callable[[str], None]) -> None:
        self.loop = loop
        self.session = session
        self.cfg = cfg
        self.log = log
        self.synth = HandSynthesizer(np.random.default_rng(cfg.seed),
                                     SynthConfig(image_size_px=IMAGE_SIZE_PX))
        self.t = 0.0
        self.pos = np.array([IMAGE_SIZE_PX[0] / 2, IMAGE_SIZE_PX[1] * 0.6])
        self.frames = 0
        self.readings: dict[str, int] = {}

    async def _frame(self, gesture: str | None, at: np.ndarray) -> None:
        hand = None
        if gesture is not None:
            hand = self.synth.hand(gesture, (float(at[0]), float(at[1])), self.cfg.hand_depth_m,
                                   self.t)
        r = self.loop.frame(hand, self.t)
        if r is not None:
            self.readings[r.gesture] = self.readings.get(r.gesture, 0) + 1
        self.frames += 1
        self.t += 1.0 / self.cfg.fps
        self.pos = np.asarray(at, dtype=float)
        await asyncio.sleep(0)  # let the console, links and executor run

    async def show(self, gesture: str, seconds: float) -> None:
        for _ in range(round(seconds * self.cfg.fps)):
            await self._frame(gesture, self.pos)

    async def move(self, to_px: np.ndarray, gesture: str = "five") -> None:
        for p in points_along(np.vstack([self.pos, to_px]), self.cfg.hand_speed_px_s * 1.5,
                        self.cfg.fps)[1:]:
            await self._frame(gesture, p)

    async def trace(self, path_px: np.ndarray, gesture: str = "one") -> None:
        await self.move(path_px[0])
        await self.show("five", 0.2)
        # hold the pen still at the start until the recognizer has opened the stroke
        for _ in range(int(self.cfg.fps)):
            await self._frame(gesture, path_px[0])
            if self.loop.perception.recognizer.stroke_open:
                break
        for p in points_along(path_px, self.cfg.hand_speed_px_s, self.cfg.fps)[1:]:
            await self._frame(gesture, p)
        await self.show("five", 0.3)

    async def hold_until(self, gesture: str, done: Callable[[], bool], max_s: float,
                         what: str) -> None:
        for _ in range(int(max_s * self.cfg.fps)):
            await self._frame(gesture, self.pos)
            if done():
                await self.show(gesture, 0.1)
                return
        raise DemoError(f"virtual operator: {what} not recognized after {max_s:g} s of "
                        f"'{gesture}' (session {self.session.state}, readings {self.readings})")

    async def wait(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Hand down (no frames) until `done()`, the operator clock following the wall clock."""
        t_wall = time.monotonic()
        t0 = self.t
        while not done():
            if time.monotonic() - t_wall > timeout_s:
                raise DemoError(f"{what}: not done within {timeout_s:g} s "
                                f"(session {self.session.state}; {self.loop.errors})")
            await asyncio.sleep(0.05)
            self.t = t0 + (time.monotonic() - t_wall)

    async def perform(self, targets: list[tuple[str, np.ndarray]]) -> None:
        s, S = self.session, SessionState
        await self.show("five", 0.5)
        self.log("operator: thumbs up (take off)")
        await self.hold_until("thumbs up", lambda: s.state is not S.IDLE, 4.0, "take-off")
        await self.show("five", 0.3)
        for i, (shape, path) in enumerate(targets):
            self.log(f"operator: tracing the {shape}")
            await self.trace(path)
            if self.cfg.slip and i == 0:
                self.log("operator: a slip, erased")
                slip_start = np.array([path[:, 0].max() + 45.0, path[:, 1].min() + 20.0])
                slip = np.vstack([slip_start, slip_start + np.array([18.0, 45.0])])
                n_before = len(s.strokes)
                await self.trace(slip)
                if len(s.strokes) != n_before + 1:
                    raise DemoError("virtual operator: the slip was not drawn")
                await self.trace(slip, gesture="two")
                await self.trace(slip[::-1], gesture="two")
        self.log("operator: okay (confirm)")
        await self.hold_until("okay", lambda: s.state is not S.DRAWING
                              and s.state is not S.ERASING, 4.0, "confirm")
        await self.show("five", 0.3)
        self.log("swarm: planning and painting")
        await self.wait(lambda: self.loop.idle.is_set() and s.state in (S.DRAWING, S.AIRBORNE),
                        self.cfg.flight_timeout_s, "painting")
        self.log("operator: rock (land)")
        await self.show("five", 0.3)
        await self.hold_until("rock", lambda: s.state is S.LANDING, 4.0, "land")
        await self.show("five", 0.3)
        await self.wait(lambda: self.loop.idle.is_set() and s.state is S.LANDED, 90.0, "landing")


# ---- report ----------------------------------------------------------------------------------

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
    out: dict = {"vehicles": cfg.vehicles, "mode": "offboard", "speed_m_s": cfg.speed_m_s,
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


@dataclass
class DemoResult:
    report: dict
    out_dir: Path
    session: Session
    log_lines: list[str] = field(default_factory=list)


async def run_demo(cfg: DemoConfig, out_dir: Path,
                   log: Callable[[str], None] = lambda _m: None) -> DemoResult:
    """Run the demo (see the module docstring); writes OUT/report.json, report.png, journal."""
    from gcs_plugin.links.px4 import PX4Link
    from gcs_plugin.preflight.lights import px4_light_kwargs

    for s in cfg.shapes:
        target_polyline(s)  # raises for an unknown shape before anything starts
    if cfg.vehicles < 1:
        raise DemoError(f"--vehicles must be >= 1, got {cfg.vehicles}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t_wall0 = time.monotonic()
    ports = free_udp_ports(cfg.vehicles)
    log(f"starting {cfg.vehicles} simulated PX4 vehicle(s) on UDP ports {ports}")
    with ThreadedFleet(n_vehicles=cfg.vehicles, ports=ports, speedup=1.0,
                       spacing_m=cfg.home_spacing_m, telemetry_hz=cfg.telemetry_hz,
                       seed=cfg.seed, log_dir=out_dir / "sim") as fleet:
        origin = GeoPoint(*fleet.homes[0])
        plan_cfg = PlanConfig(origin=origin, canvas_width_m=cfg.canvas_width_m,
                              speed_m_s=cfg.speed_m_s, base_alt_m=5.0, takeoff=False,
                              end_action="hold")
        live_cfg = LiveConfig(plan=plan_cfg, swarm=SwarmConfig(
            formation=cfg.formation, spacing_m=cfg.formation_spacing_m, share="copy",
            transit_speed_m_s=cfg.transit_speed_m_s),
            takeoff_alt_m=5.0, drag_coeff=cfg.drag_coeff, max_acc_m_s2=cfg.max_acc_m_s2,
            mode="offboard")
        with Journal(out_dir / "session.jsonl") as journal:
            session = Session(IMAGE_SIZE_PX, journal=journal, wall_clock=time.time,
                              formations=(cfg.formation, "line", "grid", "circle", "v"),
                              meta={"demo": True, "targets": [
                                  {"shape": s, "center_px": list(c), "size_px": cfg.shape_size_px}
                                  for s, c in layout(cfg)], "canvas_width_m": cfg.canvas_width_m})
            model = ConsoleModel(session, canvas_width_m=cfg.canvas_width_m,
                                 spacing_m=plan_cfg.spacing_m)
            links = [PX4Link(f"udpin://0.0.0.0:{p}", telemetry_rate_hz=cfg.telemetry_hz,
                             **px4_light_kwargs(plan_cfg.light)) for p in ports]
            executor = SwarmExecutor(links, live_cfg, session, model=model,
                                     log=log)
            perception = Perception(GestureClassifier.load_default(),
                                    CommandRecognizer(CommandConfig.from_toml(), clock=lambda: 0.0))
            loop = LiveLoop(session, executor, perception, model)
            operator = VirtualOperator(loop, session, cfg, log)
            # the session's clock is the operator's (frame) clock
            executor.now = lambda: operator.t
            server = None
            try:
                await executor.connect(timeout_s=30.0)
                loop.start()
                if cfg.console_port is not None:
                    from gcs_plugin.operator.console.server import ConsoleServer

                    server = ConsoleServer(model, port=cfg.console_port,
                                           clock=lambda: operator.t)
                    log(f"console: {await server.start()}")
                targets = [(s, shape_path_px(s, c, cfg.shape_size_px)) for s, c in layout(cfg)]
                await operator.perform(targets)
            finally:
                if server is not None:
                    await server.stop()
                await loop.stop()
                await executor.close()
            for link in links:
                executor.recorders[link.name].write_csv(
                    out_dir / f"flight_{link.name.replace(':', '_')}.csv")
    wall_s = time.monotonic() - t_wall0
    report = build_report(cfg, session, executor, layout(cfg), wall_s)
    report["frames"] = operator.frames
    report["gesture_frames"] = operator.readings
    report["refusals"] = None if session.last_refusal is None else session.last_refusal.reason
    write_png(report, cfg, out_dir / "report.png",
              {"heading_deg": plan_cfg.heading_deg, "base_alt_m": plan_cfg.base_alt_m})
    report.pop("plot")
    tmp = out_dir / "report.json.tmp"
    tmp.write_text(json.dumps(report, indent=2, allow_nan=False, default=_json_default) + "\n")
    tmp.replace(out_dir / "report.json")
    return DemoResult(report, out_dir, session)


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

