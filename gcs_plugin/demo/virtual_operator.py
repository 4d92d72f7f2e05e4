"""The demo's virtual operator: the project's hand-pose synthesizer (`gesture.synthetic_hands`) in
front of a virtual camera, giving thumbs up, tracing each target shape with the index finger
("one"), drawing a slip and erasing it ("two"), confirming ("okay"), waiting for the painting and
landing ("rock") — one synthesized frame at a time into the live loop."""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import numpy as np

from gcs_plugin.demo.config import IMAGE_SIZE_PX, DemoConfig, DemoError
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.session import Session, SessionState
from gesture.synthetic_hands import HandSynthesizer, SynthConfig
from mission.evaluation import target_polyline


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
