"""What the demo is asked to do (`DemoConfig`), its virtual camera (`IMAGE_SIZE_PX`), its error."""

from __future__ import annotations

from dataclasses import dataclass

from gcs_plugin import flight_defaults as fd
from gcs_plugin.errors import GcsError

IMAGE_SIZE_PX = (640, 480)


class DemoError(GcsError):
    """The demo could not run (fleet, links, or the operator script stalled); says where."""


@dataclass(frozen=True)
class DemoConfig:
    """vehicles: simulated drones; shapes: what the operator traces (square/circle/triangle).

    shape_size_px: each target's size in the 640x480 image (the canvas is canvas_width_m wide).
    hand_speed_px_s: how fast the fingertip moves while tracing. slip: draw and erase a slip.
    The swarm's defaults are `gcs_plugin.flight_defaults`' (as `run`'s); it paints in
    `flight_defaults.MEASURED_MODE` (offboard: the streamed schedule is what the flight is
    measured against).
    """

    vehicles: int = 3
    shapes: tuple[str, ...] = ("square", "circle", "triangle")
    speed_m_s: float = fd.PAINT_SPEED_M_S
    canvas_width_m: float = fd.CANVAS_WIDTH_M
    shape_size_px: float = 160.0
    hand_speed_px_s: float = 170.0
    fps: float = 30.0
    hand_depth_m: float = 0.55
    slip: bool = True
    seed: int = 7
    formation: str = fd.FORMATION
    formation_spacing_m: float = fd.FORMATION_SPACING_M
    home_spacing_m: float = 5.0
    transit_speed_m_s: float = fd.TRANSIT_SPEED_M_S
    drag_coeff: float = fd.DRAG_PER_S
    max_acc_m_s2: float = fd.MAX_ACC_M_S2
    telemetry_hz: float = fd.TELEMETRY_HZ
    flight_timeout_s: float = 240.0
    console_port: int | None = None
    """Serve the web console on 127.0.0.1:<port> while the demo runs (0: any free port)."""
