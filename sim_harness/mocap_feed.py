"""A simulated motion-capture system watching the simulated Crazyflies.

`SimMocapFeed` offers the API of a `motioncapture.MotionCapture` object — `waitForNextFrame()`
and `rigidBodies` (name → body with `.name`, `.position` (3,) float32 metres and `.rotation`
with `.w .x .y .z`) — so the ground station's mocap reader uses it exactly like a Vicon. One
frame per physics step of the `CrazyflieSimServer` (100 Hz by default), bodies named after the
drones (cf1, cf2, …) unless `names` maps drone index → body name. Positions are the true ones plus
seeded Gaussian noise (`noise_std_m`); yaw gives the quaternion (a point-mass body has no
roll/pitch). `occlude(name)` hides a body from the frames (as when markers are lost) until
`reveal(name)`; `stop()` ends the feed (waitForNextFrame then raises).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.errors import SimError


@dataclass(frozen=True)
class SimQuaternion:
    w: float
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class SimRigidBody:
    name: str
    position: np.ndarray
    rotation: SimQuaternion


class SimMocapFeed:
    def __init__(
        self,
        server: CrazyflieSimServer,
        *,
        names: Mapping[int, str] | None = None,
        noise_std_m: float = 0.0,
        rng: np.random.Generator | None = None,
        frame_timeout_s: float = 2.0,
    ) -> None:
        self.server = server
        self.names = dict(names) if names is not None else {
            i: v.name for i, v in enumerate(server.vehicles)
        }  # fmt: skip
        self.noise_std_m = noise_std_m
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.frame_timeout_s = frame_timeout_s
        self._hidden: set[str] = set()
        self._lock = threading.Lock()
        self._stopped = threading.Event()
        self._bodies: dict[str, SimRigidBody] = {}

    def occlude(self, name: str) -> None:
        with self._lock:
            self._hidden.add(name)

    def reveal(self, name: str) -> None:
        with self._lock:
            self._hidden.discard(name)

    def stop(self) -> None:
        self._stopped.set()

    def waitForNextFrame(self) -> None:  # noqa: N802 - the motioncapture API's spelling
        if self._stopped.is_set() or not self.server.wait_step(self.frame_timeout_s):
            raise SimError("simulated mocap feed stopped")
        with self.server.lock:
            states = [(v.body.pos_m.copy(), v.body.yaw_rad) for v in self.server.vehicles]
        with self._lock:
            hidden = set(self._hidden)
        bodies = {}
        for i, name in self.names.items():
            if name in hidden:
                continue
            pos, yaw = states[i]
            if self.noise_std_m > 0:
                pos = pos + self.rng.normal(0.0, self.noise_std_m, 3)
            q = SimQuaternion(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
            bodies[name] = SimRigidBody(name, pos.astype(np.float32), q)
        self._bodies = bodies

    @property
    def rigidBodies(self) -> dict[str, SimRigidBody]:  # noqa: N802
        return dict(self._bodies)

    def connect(self, kind: str = "sim", options: Mapping[str, str] | None = None) -> SimMocapFeed:
        """A `motioncapture.connect`-shaped factory: `MocapReader(..., connect=feed.connect)`."""
        return self
