"""What the console shows, gathered in one place and turned into a JSON snapshot.

The live loop (or the demo, or a test) writes into a `ConsoleModel`: the latest camera frame and
hand, the gesture reading, the session, the vehicles' telemetry, the target shape. The server sends
`snapshot()` to every page at its update rate. Everything is in the units the page draws: pixels
of the camera image for the hand and the drawing, ENU metres for the swarm.

The processed stroke shown in blue is the paper's processing applied in the image: the mission
pipeline's alpha-beta smoothing (real time steps) then equidistant resampling, at the planner's
spacing converted to pixels by the canvas width (`canvas_width_m`).
"""

from __future__ import annotations

import base64
from dataclasses import dataclass

import numpy as np

from gcs_plugin.operator.session import Session
from mission.errors import PlanError
from mission.evaluation import target_polyline
from mission.model import Drawing
from mission.resample import resample_equidistant
from mission.smoothing import alpha_beta_smooth


@dataclass(frozen=True)
class VehicleView:
    """One drone as the console shows it. pos_enu_m: east, north, up metres from the plan origin."""

    name: str
    pos_enu_m: tuple[float, float, float] | None
    mode: str = ""
    armed: bool = False
    battery_frac: float | None = None
    light_on: bool = False
    progress: tuple[int, int] | None = None

    def to_json(self) -> dict:
        return {"name": self.name,
                "pos_enu_m": None if self.pos_enu_m is None else [round(v, 3) for v in
                                                                  self.pos_enu_m],
                "mode": self.mode, "armed": self.armed, "battery_frac": self.battery_frac,
                "light_on": self.light_on,
                "progress": None if self.progress is None else list(self.progress)}


def processed_px(drawing: Drawing, alpha: float, spacing_px: float) -> list[list[list[float]]]:
    """Each stroke smoothed (alpha-beta) and resampled at `spacing_px`, in pixels."""
    out = []
    for s in drawing.strokes:
        if len(s) < 2:
            continue
        try:
            sm = alpha_beta_smooth(s.t_s, s.points_px, alpha)
            res, _ = resample_equidistant(sm, spacing_px)
        except PlanError:
            continue  # a stroke too short to resample is shown raw only
        out.append(np.round(res, 1).tolist())
    return out


class ConsoleModel:
    """The console's state. Single-threaded: written and read from the event loop's thread.

    canvas_width_m: flight-zone width that the image width maps to (to convert the planner's
    spacing into pixels); spacing_m: the planner's resampling spacing; alpha: its smoothing gain.
    """

    def __init__(self, session: Session, *, canvas_width_m: float = 6.0, spacing_m: float = 0.1,
                 alpha: float = 0.7) -> None:
        self.session = session
        self.canvas_width_m = canvas_width_m
        self.spacing_m = spacing_m
        self.alpha = alpha
        self.frame_jpeg: bytes | None = None
        self.frame_seq = 0
        self.hand_norm: np.ndarray | None = None
        self.gesture: tuple[str, float] | None = None
        self.vehicles: dict[str, VehicleView] = {}
        self.target: dict | None = None
        self.flown_enu_m: dict[str, list[list[float]]] = {}
        self.planned_enu_m: list[list[list[float]]] = []
        self.message = ""
        self.t_s = 0.0
        self._processed_cache: tuple[int, list] | None = None

    # ---- writers ---------------------------------------------------------------------------
    def set_frame(self, jpeg: bytes | None) -> None:
        self.frame_jpeg = jpeg
        self.frame_seq += 1

    def set_hand(self, landmarks_norm: np.ndarray | None, gesture: str | None = None,
                 confidence: float | None = None) -> None:
        self.hand_norm = None if landmarks_norm is None else np.asarray(landmarks_norm)[:, :2]
        self.gesture = None if gesture is None else (gesture, float(confidence or 0.0))

    def set_vehicle(self, view: VehicleView) -> None:
        self.vehicles[view.name] = view

    def set_target(self, shape: str | None, center_px: tuple[float, float] | None = None,
                   size_px: float | None = None) -> None:
        """Show a practice target (square/circle/triangle) in image pixels; None clears it."""
        if shape is None:
            self.target = None
            return
        w, h = self.session.image_size_px
        c = center_px or (w / 2, h / 2)
        size = size_px or 0.5 * min(w, h)
        poly = target_polyline(shape, (0.0, 0.0), size, 50)
        poly = np.column_stack([c[0] + poly[:, 0], c[1] - poly[:, 1]])  # y up -> v down
        self.target = {"shape": shape, "center_px": list(c), "size_px": size,
                       "polyline_px": np.round(poly, 1).tolist()}

    # ---- snapshot --------------------------------------------------------------------------
    def _processed(self, drawing: Drawing) -> list:
        key = hash(tuple((len(s), float(s.t_s[-1]) if len(s) else 0.0) for s in drawing.strokes))
        if self._processed_cache is None or self._processed_cache[0] != key:
            spacing_px = self.spacing_m * self.session.image_size_px[0] / self.canvas_width_m
            self._processed_cache = (key, processed_px(drawing, self.alpha, spacing_px))
        return self._processed_cache[1]

    def snapshot(self, include_frame: bool = True) -> dict:
        s = self.session
        drawing = s.drawing(include_open_stroke=True)
        shown = drawing if drawing.strokes or not s.flown else s.flown[-1]
        return {
            "t_s": self.t_s,
            "image_size_px": list(s.image_size_px),
            "session": s.snapshot(),
            "gesture": None if self.gesture is None else
            {"name": self.gesture[0], "confidence": round(self.gesture[1], 3)},
            "hand_norm": None if self.hand_norm is None else
            np.round(self.hand_norm, 4).tolist(),
            "frame_seq": self.frame_seq,
            "frame_jpeg_b64": base64.b64encode(self.frame_jpeg).decode()
            if include_frame and self.frame_jpeg else None,
            "drawing": {
                "raw_px": [np.round(st.points_px, 1).tolist() for st in shown.strokes],
                "processed_px": self._processed(shown),
                "target": self.target,
                "showing_flown": shown is not drawing,
            },
            "swarm": {
                "vehicles": [v.to_json() for v in self.vehicles.values()],
                "planned_enu_m": self.planned_enu_m,
                "flown_enu_m": self.flown_enu_m,
            },
            "message": self.message,
        }
