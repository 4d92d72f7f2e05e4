"""Motion capture → Crazyflies: read rigid bodies, send each drone its external pose, land the
drones whose body goes missing.

`MocapReader` runs the `motioncapture` package (backends "vicon", "qualisys", "optitrack",
"vrpn", "mock"; or any object with the same API, e.g. `sim_harness.mocap_feed.SimMocapFeed`) in
a worker thread: `motioncapture.connect` blocks for seconds when no server answers, so `start()`
waits for it with a timeout (`LinkTimeout("mocap", "connect", …)`; the blocked worker is a daemon
thread and is abandoned). Frames are posted to the asyncio loop as {name: RigidBodyPose}.

`MocapBridge` maps rigid-body names to links (anything with `send_extpose(pos_m, quat_xyzw)` and
`land()`, e.g. `CrazyflieLink`) and forwards every fresh pose, at most `max_rate_hz` (default 100;
the mocap system's frame rate sets the pace, ≥ 50 Hz needed). A body not seen for `stale_after_s`
(default 0.3 s; also when the whole feed stops) triggers that drone's `on_lost` action once per
loss: "land" (default), "hold", "emergency_stop" or "none"; `events` records what happened.

Spec strings (CLI `--mocap`): "vicon:HOST", "qualisys:HOST", "optitrack:HOST", "vrpn:HOST",
"mock" (no bodies), "mock:NAME(x,y,z,qw,qx,qy,qz);NAME2(...)" (static bodies; the order of the
quaternion is the mock backend's: w first).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from gcs_plugin.errors import LinkError, LinkTimeout, UsageError
from gcs_plugin.links.mavsdk_bridge import _post

BACKENDS = ("vicon", "qualisys", "optitrack", "vrpn", "mock")
LOST_ACTIONS = ("land", "hold", "emergency_stop", "none")


@dataclass(frozen=True)
class RigidBodyPose:
    """A body in the mocap world frame: metres, z up; quaternion (x, y, z, w) body → world."""

    name: str
    t_s: float
    pos_m: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]


@dataclass(frozen=True)
class MocapEvent:
    t_s: float
    body: str
    kind: str  # "lost", "recovered", "action_failed"
    detail: str = ""


def parse_mocap_spec(spec: str) -> tuple[str, dict[str, str]]:
    """("vicon", {"hostname": HOST}) from "vicon:HOST"; ("mock", {"rigid_bodies": …}) from mock."""
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind not in BACKENDS:
        raise UsageError(f"--mocap {spec!r}: backend must be one of {', '.join(BACKENDS)}")
    if kind == "mock":
        return kind, ({"rigid_bodies": rest} if rest else {})
    if not rest:
        raise UsageError(f"--mocap {spec!r}: give the server as {kind}:HOST")
    return kind, {"hostname": rest}


def _default_connect(kind: str, options: dict[str, str]) -> Any:
    try:
        import motioncapture
    except ImportError as exc:  # pragma: no cover - it is a declared dependency
        raise UsageError("motion capture needs the `motioncapture` package") from exc
    return motioncapture.connect(kind, options)


class MocapReader:
    """Worker thread around a motioncapture object; `latest` holds the last frame's bodies."""

    def __init__(
        self,
        kind: str,
        options: Mapping[str, str] | None = None,
        *,
        connect: Callable[[str, dict[str, str]], Any] = _default_connect,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.kind = kind
        self.options = dict(options or {})
        self._connect = connect
        self._clock = clock
        self.latest: dict[str, RigidBodyPose] = {}
        self.frames = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.frame_event: asyncio.Event | None = None

    async def start(self, timeout_s: float = 10.0) -> None:
        loop = self._loop = asyncio.get_running_loop()
        self.frame_event = asyncio.Event()
        connected: asyncio.Future = loop.create_future()
        self._thread = threading.Thread(
            target=self._run, args=(loop, connected), name=f"mocap-{self.kind}", daemon=True
        )
        self._thread.start()
        try:
            await asyncio.wait_for(asyncio.shield(connected), timeout_s)
        except TimeoutError:
            self._stop.set()
            raise LinkTimeout("mocap", f"connect {self.kind}", timeout_s) from None
        if self.error is not None:
            raise LinkError("mocap", f"connect {self.kind}", str(self.error)) from self.error

    def _run(self, loop: asyncio.AbstractEventLoop, connected: asyncio.Future) -> None:
        def settle() -> None:
            if not connected.done():
                connected.set_result(None)

        try:
            mc = self._connect(self.kind, self.options)
        except Exception as exc:  # reported to start(); the worker ends
            self.error = exc
            _post(loop, settle)
            return
        _post(loop, settle)
        while not self._stop.is_set():
            try:
                mc.waitForNextFrame()
                t = self._clock()
                frame = {
                    name: RigidBodyPose(
                        name, t, tuple(float(v) for v in body.position),  # type: ignore[arg-type]
                        (float(body.rotation.x), float(body.rotation.y),
                         float(body.rotation.z), float(body.rotation.w)),
                    )
                    for name, body in mc.rigidBodies.items()
                }  # fmt: skip
            except Exception as exc:  # a dying feed: the bridge sees the bodies go stale
                self.error = exc
                return
            _post(loop, self._publish, frame)

    def _publish(self, frame: dict[str, RigidBodyPose]) -> None:
        self.frames += 1
        self.latest.update(frame)
        if self.frame_event is not None:
            self.frame_event.set()

    def stop(self) -> None:
        self._stop.set()


class MocapBridge:
    """Forward rigid-body poses to drones; land (or `on_lost`) a drone whose body is stale."""

    def __init__(
        self,
        reader: MocapReader,
        links: Mapping[str, Any],
        *,
        max_rate_hz: float = 100.0,
        stale_after_s: float = 0.3,
        on_lost: str | Mapping[str, str] = "land",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        actions = {b: on_lost for b in links} if isinstance(on_lost, str) else dict(on_lost)
        bad = {a for a in actions.values() if a not in LOST_ACTIONS}
        if bad:
            raise UsageError(f"mocap on_lost must be one of {LOST_ACTIONS}, got {sorted(bad)}")
        self.reader = reader
        self.links = dict(links)
        self.actions = actions
        self.min_period_s = 1.0 / max_rate_hz
        self.stale_after_s = stale_after_s
        self._clock = clock
        self.sent: dict[str, int] = {b: 0 for b in links}
        self.lost: set[str] = set()
        self.events: list[MocapEvent] = []
        self._last_sent_t: dict[str, float] = {}
        self._started_s: float | None = None
        self._task: asyncio.Task | None = None
        self._stopping = False
        self._actions_running: set[asyncio.Task] = set()

    def start(self) -> None:
        self._started_s = self._clock()
        self._task = asyncio.get_running_loop().create_task(self._run())

    async def stop(self) -> None:
        self._stopping = True
        if self.reader.frame_event is not None:
            self.reader.frame_event.set()
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for t in list(self._actions_running):
            with contextlib.suppress(Exception):
                await t

    async def _run(self) -> None:
        ev = self.reader.frame_event
        assert ev is not None, "start the reader first"
        # a stop flag, not task.cancel(): Python 3.11's wait_for can swallow a cancellation
        # that arrives as the awaited event fires (frames come at 100 Hz), hanging stop()
        while not self._stopping:
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(self.stale_after_s / 3):
                    await ev.wait()
            ev.clear()
            if not self._stopping:
                self._forward()

    def _forward(self) -> None:
        now = self._clock()
        for body, link in self.links.items():
            pose = self.reader.latest.get(body)
            seen = pose.t_s if pose is not None else self._started_s
            if seen is None or now - seen > self.stale_after_s:
                if body not in self.lost:
                    self.lost.add(body)
                    self.events.append(MocapEvent(now, body, "lost", self.actions[body]))
                    self._act(body, link)
                continue
            if body in self.lost:
                self.lost.discard(body)
                self.events.append(MocapEvent(now, body, "recovered"))
            if pose is None or pose.t_s == self._last_sent_t.get(body):
                continue  # nothing new
            if now - self._last_sent_t.get(body, -1e9) < self.min_period_s * 0.9:
                continue
            self._last_sent_t[body] = pose.t_s
            link.send_extpose(pose.pos_m, pose.quat_xyzw)
            self.sent[body] += 1

    def _act(self, body: str, link: Any) -> None:
        action = self.actions[body]
        if action == "none":
            return
        coro = {"land": link.land, "hold": link.hold, "emergency_stop": link.emergency_stop}[action]

        async def run() -> None:
            try:
                await coro()
            except LinkError as exc:
                self.events.append(MocapEvent(self._clock(), body, "action_failed", str(exc)))

        task = asyncio.get_running_loop().create_task(run())
        self._actions_running.add(task)
        task.add_done_callback(self._actions_running.discard)
