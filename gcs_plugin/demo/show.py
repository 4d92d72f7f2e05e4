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

Its parts: the configuration (`demo.config`), the virtual operator (`demo.virtual_operator`) and
the report per shape, the paper's Table 1 (`demo.report`), written to `OUT/report.json` and drawn
in `OUT/report.png`; the session journal is `OUT/session.jsonl` and the vehicles' telemetry
`OUT/flight_<name>.csv`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from gcs_plugin import flight_defaults
from gcs_plugin.demo.config import IMAGE_SIZE_PX, DemoConfig, DemoError
from gcs_plugin.demo.report import build_report, write_json, write_png
from gcs_plugin.demo.virtual_operator import VirtualOperator, layout, shape_path_px
from gcs_plugin.operator.console.model import ConsoleModel
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.journal import Journal
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.live_config import LiveConfig, outdoor_live_config
from gcs_plugin.operator.perception import Perception
from gcs_plugin.operator.session import Session
from gcs_plugin.sim_fleet import ThreadedFleet
from gesture.classifier import GestureClassifier
from gesture.commands import CommandConfig, CommandRecognizer
from mission.evaluation import target_polyline
from mission.model import GeoPoint
from sim_harness.ports import free_udp_ports


@dataclass
class DemoResult:
    report: dict
    out_dir: Path
    session: Session
    log_lines: list[str] = field(default_factory=list)


def live_config(cfg: DemoConfig, origin: GeoPoint) -> LiveConfig:
    """The swarm's configuration for the demo: `run`'s outdoor one, flown in
    `flight_defaults.MEASURED_MODE`."""
    return outdoor_live_config(origin, speed_m_s=cfg.speed_m_s, canvas_width_m=cfg.canvas_width_m,
                               mode=flight_defaults.MEASURED_MODE, formation=cfg.formation,
                               spacing_m=cfg.formation_spacing_m,
                               transit_speed_m_s=cfg.transit_speed_m_s,
                               drag_coeff=cfg.drag_coeff, max_acc_m_s2=cfg.max_acc_m_s2)


async def run_demo(cfg: DemoConfig, out_dir: Path,
                   log: Callable[[str], None] = lambda _m: None) -> DemoResult:
    """Run the demo (see the module docstring); writes OUT/report.json, report.png, journal."""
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
        live_cfg = live_config(cfg, GeoPoint(*fleet.homes[0]))
        with Journal(out_dir / "session.jsonl") as journal:
            session = Session(IMAGE_SIZE_PX, journal=journal, wall_clock=time.time,
                              formations=(cfg.formation, "line", "grid", "circle", "v"),
                              meta={"demo": True, "targets": [
                                  {"shape": s, "center_px": list(c), "size_px": cfg.shape_size_px}
                                  for s, c in layout(cfg)], "canvas_width_m": cfg.canvas_width_m})
            executor, operator = await _perform(cfg, live_cfg, session, ports, log)
            for link in executor.links:
                executor.recorders[link.name].write_csv(
                    out_dir / f"flight_{link.name.replace(':', '_')}.csv")
    report = build_report(cfg, session, executor, layout(cfg), time.monotonic() - t_wall0)
    report["frames"] = operator.frames
    report["gesture_frames"] = operator.readings
    report["refusals"] = None if session.last_refusal is None else session.last_refusal.reason
    plan_cfg = live_cfg.plan
    write_png(report, cfg, out_dir / "report.png",
              {"heading_deg": plan_cfg.heading_deg, "base_alt_m": plan_cfg.base_alt_m})
    report.pop("plot")
    write_json(report, out_dir / "report.json")
    return DemoResult(report, out_dir, session)


async def _perform(cfg: DemoConfig, live_cfg: LiveConfig, session: Session, ports: list[int],
                   log: Callable[[str], None]) -> tuple[SwarmExecutor, VirtualOperator]:
    """Connect to the fleet on `ports`, let the virtual operator perform the show through the
    live loop (and the console, when asked), then stop everything."""
    from gcs_plugin.links.px4 import px4_links
    from gcs_plugin.preflight.lights import px4_light_kwargs

    plan_cfg = live_cfg.plan
    model = ConsoleModel(session, canvas_width_m=cfg.canvas_width_m, spacing_m=plan_cfg.spacing_m)
    links, _ = px4_links([f"udpin://0.0.0.0:{p}" for p in ports],
                         telemetry_rate_hz=cfg.telemetry_hz, **px4_light_kwargs(plan_cfg.light))
    executor = SwarmExecutor(links, live_cfg, session, model=model, log=log)
    perception = Perception(GestureClassifier.load_default(),
                            CommandRecognizer(CommandConfig.from_toml(), clock=lambda: 0.0))
    loop = LiveLoop(session, executor, perception, model)
    operator = VirtualOperator(loop, session, cfg, log)
    executor.now = lambda: operator.t  # the session's clock is the operator's (frame) clock
    server = None
    try:
        await executor.connect(timeout_s=30.0)
        loop.start()
        if cfg.console_port is not None:
            from gcs_plugin.operator.console.server import ConsoleServer

            server = ConsoleServer(model, port=cfg.console_port, clock=lambda: operator.t)
            log(f"console: {await server.start()}")
        targets = [(s, shape_path_px(s, c, cfg.shape_size_px)) for s, c in layout(cfg)]
        await operator.perform(targets)
    finally:
        if server is not None:
            await server.stop()
        await loop.stop()
        await executor.close()
    return executor, operator
