"""The devices DronePaint talks to, each checked twice by one check function: on the real device
(marked `hardware`: never in the default run; each skips naming what is missing and how to
point it at a device) and on its simulated twin in the default run, through the same code.

- webcam: `gesture.sources.CameraSource` (OpenCV `VideoCapture(int)`). Twin: a simulated
  capture device in place of `cv2.VideoCapture`. Real: OpenCV index `DRONEPAINT_CAMERA_INDEX`
  (default 0).
- Crazyflie over a Crazyradio: `gcs_plugin.links.crazyflie.CrazyflieLink` (cflib). Twin: the
  `sim_harness` Crazyflie on `udp://`. Real: `DRONEPAINT_CRAZYFLIE_URI`, else the first
  `radio://` a cflib scan finds through a Crazyradio on USB.
- Vicon: `gcs_plugin.links.mocap.MocapReader` (`motioncapture.connect`). Twins: the
  `motioncapture` package's `mock` backend (the very call "vicon" makes) and the sim's mocap
  feed. Real: `vicon` at `DRONEPAINT_VICON_HOST`.

The hardware tests never take off: a drone on the bench is read, not flown.
Run them with `.venv/bin/python -m pytest -m hardware tests/test_hardware.py`.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import os

import numpy as np
import pytest

from gcs_plugin.links.crazyflie import CrazyflieLink
from gcs_plugin.links.mocap import MocapReader
from gesture.errors import SourceError
from gesture.sources import CameraSource
from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.mocap_feed import SimMocapFeed
from sim_harness.ports import free_udp_ports

hardware = pytest.mark.hardware


class _Ticks:
    """An injected clock that advances 1/30 s per call (a 30 FPS camera)."""

    def __init__(self) -> None:
        self.n = 0

    def __call__(self) -> float:
        self.n += 1
        return self.n / 30.0


# ----- webcam -----
def check_camera_frames(cam: CameraSource, clock: _Ticks, n: int = 15) -> list:
    """n frames: BGR uint8 (H, W, 3) all of one size, indices 0.., each stamped by the clock."""
    frames = list(itertools.islice(cam, n))
    assert len(frames) == n, f"the camera gave {len(frames)} of {n} frames"
    h, w, c = frames[0].image_bgr.shape
    assert c == 3 and h > 0 and w > 0
    assert all(f.image_bgr.shape == (h, w, 3) and f.image_bgr.dtype == np.uint8 for f in frames)
    assert [f.index for f in frames] == list(range(n))
    assert [f.t_s for f in frames] == [(clock.n - n + 1 + k) / 30.0 for k in range(n)]
    assert all(f.name == cam.name for f in frames)
    return frames


class _SimCapture:
    """Stands in for `cv2.VideoCapture(index)`: a camera at index 3 that delivers frames of the
    size last set (a moving bright bar on grey, so every frame differs), `frames` of them, then
    fails to read as an unplugged camera does."""

    made: list[np.ndarray]

    def __init__(self, index: int, frames: int = 40) -> None:
        self.index, self.left, self.opened = index, frames, index == 3
        self.size = [320, 240]
        self.made = []

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's spelling
        return self.opened

    def set(self, prop: int, value: float) -> bool:
        import cv2

        if prop in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT):
            self.size[prop == cv2.CAP_PROP_FRAME_HEIGHT] = int(value)
        return True

    def read(self) -> tuple[bool, np.ndarray | None]:
        if not self.opened or self.left <= 0:
            return False, None
        self.left -= 1
        img = np.full((self.size[1], self.size[0], 3), 90, np.uint8)
        x = (7 * len(self.made)) % self.size[0]
        img[:, x:x + 5] = 250
        self.made.append(img)
        return True, img

    def release(self) -> None:
        self.opened = False


def test_camera_twin_frames_reach_the_pipeline_unchanged(monkeypatch):
    import cv2

    devices: list[_SimCapture] = []
    monkeypatch.setattr(cv2, "VideoCapture", lambda i: devices.append(_SimCapture(i))
                        or devices[-1])
    with pytest.raises(SourceError, match="camera index 1"):
        CameraSource(1)
    clock = _Ticks()
    with CameraSource(3, clock=clock) as cam:
        frames = check_camera_frames(cam, clock)
        dev = devices[-1]
        assert frames[0].image_bgr.shape == (480, 640, 3)  # the size CameraSource asks for
        assert all(np.array_equal(f.image_bgr, m) for f, m in zip(frames, dev.made, strict=True))
        assert len(list(cam)) == 40 - 15  # the rest, then the camera's end ends the source
    assert not dev.opened  # released on exit


@hardware
def test_camera_hardware_frames():
    index = int(os.environ.get("DRONEPAINT_CAMERA_INDEX", "0"))
    clock = _Ticks()
    try:
        cam = CameraSource(index, clock=clock)
    except SourceError as exc:
        pytest.skip(f"no webcam: {exc}; set DRONEPAINT_CAMERA_INDEX to the OpenCV index of one")
    with cam:
        check_camera_frames(cam, clock, n=30)


# ----- Crazyflie over cflib -----
async def check_crazyflie_telemetry(uri: str, at_m: tuple[float, float, float] | None) -> None:
    """Connect, read the state estimate and the battery, close; no take-off. `at_m`: where the
    drone stands (the twin knows), else only a drone at rest near the floor is asked for."""
    link = CrazyflieLink(uri, telemetry_period_ms=50)
    await link.connect(15.0)
    try:
        assert link.is_connected and link.protocol_version >= 4
        stream = link.positions()
        await link.wait_ready(10.0)
        samples = [await asyncio.wait_for(anext(stream), 5.0) for _ in range(10)]
        assert all(b.t_s > a.t_s for a, b in itertools.pairwise(samples))
        pos = np.array([s.pos_enu_m for s in samples])
        assert np.isfinite(pos).all()
        if at_m is not None:
            assert np.abs(pos - np.array(at_m)).max() < 0.01, (pos[-1], at_m)
        else:
            assert np.abs(pos[:, 2]).max() < 0.3, pos[:, 2]  # standing, not flying
        battery = link.battery_hub.latest
        assert 3.0 <= battery.voltage_v <= 4.3, battery  # one LiPo cell
        assert link.status_hub.latest is not None
    finally:
        await link.close()
    assert not link.is_connected


def test_crazyflie_twin_telemetry_over_udp():
    srv = CrazyflieSimServer(free_udp_ports(1), start_positions_m=[(0.4, -0.2, 0.0)])
    with srv:
        asyncio.run(asyncio.wait_for(
            check_crazyflie_telemetry(srv.uris[0], at_m=(0.4, -0.2, 0.0)), 60))
    assert srv.error is None


def _crazyflie_uri() -> str:
    uri = os.environ.get("DRONEPAINT_CRAZYFLIE_URI")
    if uri:
        return uri
    from cflib.drivers.crazyradio import get_serials

    try:
        radios = get_serials()
    except Exception as exc:  # no libusb backend, no permission: no radio to use
        pytest.skip(f"cannot look for a Crazyradio over USB: {exc}")
    if not radios:
        pytest.skip("no Crazyradio on USB (VID 1915, PID 7777); plug one in or set "
                    "DRONEPAINT_CRAZYFLIE_URI=radio://0/80/2M/E7E7E7E7E7")
    import cflib.crtp

    cflib.crtp.init_drivers()
    found = [u for u, _ in cflib.crtp.scan_interfaces() if u.startswith("radio://")]
    if not found:
        pytest.skip(f"Crazyradio {radios[0]} found no Crazyflie; switch one on or set "
                    "DRONEPAINT_CRAZYFLIE_URI")
    return found[0]


@hardware
def test_crazyflie_hardware_telemetry_over_crazyradio():
    uri = _crazyflie_uri()
    asyncio.run(asyncio.wait_for(check_crazyflie_telemetry(uri, at_m=None), 90))


# ----- motion capture -----
async def check_mocap_frames(reader: MocapReader, n: int = 20) -> dict:
    """n frames from the reader; every body's position finite, its quaternion of unit norm."""
    await reader.start(timeout_s=10.0)
    try:
        async with asyncio.timeout(10.0):
            while reader.frames < n:
                reader.frame_event.clear()
                await reader.frame_event.wait()
        assert reader.error is None
        bodies = dict(reader.latest)
        assert bodies, "the mocap system reports no rigid body"
        for b in bodies.values():
            assert all(math.isfinite(v) for v in b.pos_m), b
            assert math.hypot(*b.quat_xyzw) == pytest.approx(1.0, abs=1e-3), b
        return bodies
    finally:
        reader.stop()


def test_mocap_twin_through_motioncapture_mock_backend():
    """The package's own `mock` backend: the same `motioncapture.connect` call as "vicon"."""
    reader = MocapReader("mock", {"rigid_bodies": "cf1(0.1,0.2,0.3,1,0,0,0)"})
    bodies = asyncio.run(check_mocap_frames(reader))
    assert set(bodies) == {"cf1"}
    assert bodies["cf1"].pos_m == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)
    assert bodies["cf1"].quat_xyzw == pytest.approx((0.0, 0.0, 0.0, 1.0), abs=1e-6)


def test_mocap_twin_sim_feed_sees_the_simulated_drones():
    srv = CrazyflieSimServer(free_udp_ports(2), start_positions_m=[(0, 0, 0), (1, 0.5, 0)])
    feed = SimMocapFeed(srv, noise_std_m=0.001, rng=np.random.default_rng(5))
    with srv:
        bodies = asyncio.run(check_mocap_frames(MocapReader("sim", connect=feed.connect)))
        feed.stop()
    assert set(bodies) == {"cf1", "cf2"}
    assert bodies["cf2"].pos_m == pytest.approx((1.0, 0.5, 0.0), abs=0.005)  # 5 σ of noise


@hardware
def test_vicon_hardware_frames():
    host = os.environ.get("DRONEPAINT_VICON_HOST")
    if not host:
        pytest.skip("no Vicon configured: set DRONEPAINT_VICON_HOST to its DataStream server")
    asyncio.run(check_mocap_frames(MocapReader("vicon", {"hostname": host}), n=100))
