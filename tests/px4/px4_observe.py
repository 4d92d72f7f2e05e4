"""Listening to PX4 itself: SIH ground truth and PX4's own GCS link, with pymavlink.

These are the tier's independent eyes. Nothing here imports the project's packages: the vehicle's
side is read with pymavlink only, so a test cannot pass because the ground station and its judge
share a bug.

- `TruthRecorder(port)`: SIH's ground truth, HIL_STATE_QUATERNION (25 Hz) that PX4 SITL sends to
  UDP 19410+i, recorded as (t_wall_s, lat_deg, lon_deg, alt_amsl_m).
- `MavPeer(url)`: one MAVLink peer on PX4's GCS link (`udpout:127.0.0.1:18570+i`; PX4 answers the
  first partner that talks to it) or on a `dronepaint sim` vehicle's port (`udpin:...`). It sends
  a GCS heartbeat at 1 Hz, records HEARTBEAT (mode, armed), GLOBAL_POSITION_INT (PX4's own
  estimate; 50 Hz on PX4's GCS link), SERVO_OUTPUT_RAW and STATUSTEXT, and
  speaks the parameter, mission and command protocols synchronously for the tests.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink import mavutil

mavlink = mavutil.mavlink
PX4_MAIN_MODE = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD",
                 7: "STABILIZED", 8: "RATTITUDE"}
PX4_AUTO_MODE = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND",
                 8: "FOLLOW", 9: "PRECLAND"}


def px4_mode_name(custom_mode: int) -> str:
    """PX4's custom mode as 'AUTO.LOITER', 'OFFBOARD', ..."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = PX4_MAIN_MODE.get(main, str(main))
    return f"{name}.{PX4_AUTO_MODE.get(sub, sub)}" if main == 4 else name


@dataclass(frozen=True)
class ModeSample:
    t_wall_s: float
    mode: str
    armed: bool


@dataclass(frozen=True)
class ServoSample:
    t_wall_s: float
    servo_raw_us: tuple[int, ...]


class _Reader:
    """A background thread draining one pymavlink connection into a handler."""

    def __init__(self, conn, handle: Callable) -> None:
        self.conn, self._handle = conn, handle
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._handle(msg, time.time())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


class TruthRecorder:
    """SIH ground truth of one PX4 instance (HIL_STATE_QUATERNION on UDP 19410+i)."""

    def __init__(self, port: int) -> None:
        self.samples: list[tuple[float, float, float, float]] = []
        self._lock = threading.Lock()
        self._reader = _Reader(mavutil.mavlink_connection(f"udpin:0.0.0.0:{port}"), self._on)

    def _on(self, msg, t: float) -> None:
        if msg.get_type() == "HIL_STATE_QUATERNION":
            with self._lock:
                self.samples.append((t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3))

    def between(self, t0: float, t1: float) -> list[tuple[float, float, float, float]]:
        with self._lock:
            return [s for s in self.samples if t0 <= s[0] <= t1]

    def wait_samples(self, n: int, timeout_s: float) -> bool:
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            with self._lock:
                if len(self.samples) >= n:
                    return True
            time.sleep(0.05)
        return False

    def close(self) -> None:
        self._reader.close()


class MavPeer:
    """A GCS-side MAVLink peer of one vehicle (PX4's GCS link or a sim vehicle's port)."""

    def __init__(self, url: str, target_system: int) -> None:
        self.target = target_system
        self.conn = mavutil.mavlink_connection(url, source_system=250, source_component=190)
        self.modes: list[ModeSample] = []
        self.servos: list[ServoSample] = []
        self.texts: list[tuple[float, int, str]] = []
        #: PX4's own position estimate, GLOBAL_POSITION_INT: (t_wall_s, lat, lon, alt_amsl_m)
        self.estimates: list[tuple[float, float, float, float]] = []
        self._inbox: list = []
        self._count = 0
        self._cv = threading.Condition()
        self._send_lock = threading.Lock()
        self._stop = threading.Event()
        self._hb = threading.Thread(target=self._heartbeats, daemon=True)
        self._heartbeat()
        self._reader = _Reader(self.conn, self._on)
        self._hb.start()

    # --- background ---------------------------------------------------------------------------
    def _heartbeats(self) -> None:
        while not self._stop.wait(1.0):
            self._heartbeat()

    def _heartbeat(self) -> None:
        self.send("heartbeat_send", mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def send(self, name: str, *args) -> None:
        with self._send_lock, contextlib.suppress(OSError):
            getattr(self.conn.mav, name)(*args)

    def _on(self, msg, t: float) -> None:
        if msg.get_srcSystem() != self.target:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.modes.append(ModeSample(t, px4_mode_name(msg.custom_mode), armed))
        elif kind == "SERVO_OUTPUT_RAW" and msg.port == 0:
            raw = tuple(getattr(msg, f"servo{k}_raw", 0) for k in range(1, 17))
            self.servos.append(ServoSample(t, raw))
        elif kind == "GLOBAL_POSITION_INT":
            self.estimates.append((t, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3))
        elif kind == "STATUSTEXT":
            self.texts.append((t, msg.severity, msg.text))
        with self._cv:
            self._inbox.append(msg)
            self._count += 1
            del self._inbox[:-5000]
            self._cv.notify_all()

    def expect(self, kinds: set[str], cond: Callable = lambda m: True,
               timeout_s: float = 3.0, since: int = 0):
        """The first message of `kinds` matching cond at or after inbox position `since`
        (from `mark()`), or None after timeout_s."""
        deadline = time.time() + timeout_s
        with self._cv:
            pos = since
            while True:
                first = self._count - len(self._inbox)
                for msg in self._inbox[max(0, pos - first):]:
                    if msg.get_type() in kinds and cond(msg):
                        return msg
                pos = self._count
                left = deadline - time.time()
                if left <= 0:
                    return None
                self._cv.wait(left)

    def mark(self) -> int:
        with self._cv:
            return self._count

    def wait_heartbeat(self, timeout_s: float) -> bool:
        return self.expect({"HEARTBEAT"}, lambda m: m.autopilot != 8, timeout_s) is not None

    # --- parameters ---------------------------------------------------------------------------
    def param_get(self, name: str, timeout_s: float = 3.0) -> tuple[float, int] | None:
        """(value, MAV_PARAM_TYPE) as PX4 reports it, INT32 decoded bytewise; None if absent."""
        for _ in range(3):
            mark = self.mark()
            self.send("param_request_read_send", self.target, 1, name.encode(), -1)
            msg = self.expect({"PARAM_VALUE"}, lambda m: m.param_id == name, timeout_s, mark)
            if msg is not None:
                return _decode_param(msg.param_value, msg.param_type), msg.param_type
        return None

    def param_set(self, name: str, value: float, param_type: int,
                  timeout_s: float = 3.0) -> tuple[float, int] | None:
        """Set a parameter and return what PX4 echoes back (value, type)."""
        for _ in range(3):
            mark = self.mark()
            self.send("param_set_send", self.target, 1, name.encode(),
                      _encode_param(value, param_type), param_type)
            msg = self.expect({"PARAM_VALUE"}, lambda m: m.param_id == name, timeout_s, mark)
            if msg is not None:
                return _decode_param(msg.param_value, msg.param_type), msg.param_type
        return None

    # --- commands -----------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int | None:
        """COMMAND_LONG; the COMMAND_ACK result (MAV_RESULT), None without an answer."""
        p = [*params, *([0.0] * 7)][:7]
        for _ in range(3):
            mark = self.mark()
            self.send("command_long_send", self.target, 1, cmd, 0, *p)
            msg = self.expect({"COMMAND_ACK"}, lambda m: m.command == cmd, timeout_s, mark)
            if msg is not None:
                return msg.result
        return None

    # --- missions -----------------------------------------------------------------------------
    def mission_download(self, timeout_s: float = 3.0) -> list | None:
        """Every MISSION_ITEM_INT of the vehicle's mission, or None on a failed transfer."""
        mark = self.mark()
        self.send("mission_request_list_send", self.target, 1, 0)
        count = self.expect({"MISSION_COUNT"}, timeout_s=timeout_s, since=mark)
        if count is None:
            return None
        items = []
        for seq in range(count.count):
            item = None
            for _ in range(3):
                mark = self.mark()
                self.send("mission_request_int_send", self.target, 1, seq, 0)
                item = self.expect({"MISSION_ITEM_INT"}, lambda m, s=seq: m.seq == s,
                                   timeout_s, mark)
                if item is not None:
                    break
            if item is None:
                return None
            items.append(item)
        self.send("mission_ack_send", self.target, 1, mavlink.MAV_MISSION_ACCEPTED, 0)
        return items

    def mission_upload(self, items: list[dict], timeout_s: float = 5.0) -> int | None:
        """Upload MISSION_ITEM_INT fields (dicts); the vehicle's MISSION_ACK type, None if
        it never answered."""
        mark = self.mark()
        self.send("mission_count_send", self.target, 1, len(items), 0)
        while True:
            msg = self.expect({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"},
                              timeout_s=timeout_s, since=mark)
            if msg is None:
                return None
            if msg.get_type() == "MISSION_ACK":
                return msg.type
            it = items[msg.seq]
            mark = self.mark()
            self.send("mission_item_int_send", self.target, 1, msg.seq, it["frame"],
                      it["command"], int(msg.seq == 0), 1, *it["params"][:4],
                      int(it["x"]), int(it["y"]), float(it["z"]), 0)

    # --- what the vehicle did -----------------------------------------------------------------
    def servo_changes(self, channel: int) -> list[tuple[float, int]]:
        """(t, value) at every change of servo<channel>_raw."""
        out: list[tuple[float, int]] = []
        for s in list(self.servos):
            v = s.servo_raw_us[channel - 1]
            if not out or out[-1][1] != v:
                out.append((s.t_wall_s, v))
        return out

    def mode_changes(self) -> list[ModeSample]:
        out: list[ModeSample] = []
        for s in list(self.modes):
            if not out or (out[-1].mode, out[-1].armed) != (s.mode, s.armed):
                out.append(s)
        return out

    def close(self) -> None:
        self._stop.set()
        self._reader.close()


def _encode_param(value: float, param_type: int) -> float:
    if param_type == mavlink.MAV_PARAM_TYPE_REAL32:
        return float(value)
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def _decode_param(value: float, param_type: int) -> float:
    if param_type == mavlink.MAV_PARAM_TYPE_REAL32 or math.isnan(value):
        return float(value)
    return float(struct.unpack("<i", struct.pack("<f", value))[0])
