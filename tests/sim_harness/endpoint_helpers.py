"""A blocking pymavlink (`mavutil`) ground-station client for the endpoint tests.

It is a second, independent consumer of the simulated vehicles' MAVLink (besides MAVSDK):
it speaks the mission and parameter protocols itself, with its own retries, so that a test
cannot pass because the vehicle and one client library share a bug. Run its calls in a thread
(`asyncio.to_thread`) while the fleet runs in the event loop.
"""

from __future__ import annotations

import asyncio
import os
import threading
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

M = mavlink  # short name for the dialect's constants

GCS_SYSID = 245


@dataclass(frozen=True)
class Item:
    """What the client uploads: one MISSION_ITEM_INT (lat/lon in degE7 for global frames)."""

    frame: int
    command: int
    x: int
    y: int
    z: float
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = float("nan")
    autocontinue: int = 1


class MavutilGcs:
    """Listens on udpin 127.0.0.1:port like a GCS; answers to the vehicle's address."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=GCS_SYSID, source_component=190,
            dialect="common",
        )
        self.target = 1
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None

    def close(self) -> None:
        self._hb_stop.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2)
        self.conn.close()

    def wait_heartbeat(self, timeout_s: float = 10.0):
        msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=timeout_s)
        if msg is None:
            raise TimeoutError("no vehicle heartbeat")
        self.target = msg.get_srcSystem()
        return msg

    def start_heartbeats(self, period_s: float = 0.2) -> None:
        """Send GCS heartbeats from a thread (wall time) until close()."""

        def beat() -> None:
            while not self._hb_stop.wait(period_s):
                self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

        self._hb_thread = threading.Thread(target=beat, daemon=True)
        self._hb_thread.start()

    def recv(self, types, timeout_s: float, cond=None):
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=types, blocking=True, timeout=left)
            if msg is not None and (cond is None or cond(msg)):
                return msg

    # --- commands -------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout_s: float = 5.0, retries: int = 3) -> int:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        for _ in range(retries):
            self.conn.mav.command_long_send(self.target, 1, cmd, 0, *p)
            ack = self.recv("COMMAND_ACK", timeout_s / retries, lambda m: m.command == cmd)
            if ack is not None:
                return ack.result
        raise TimeoutError(f"no COMMAND_ACK for command {cmd}")

    # --- parameters -------------------------------------------------------------------------
    def param_read(self, name: str, timeout_s: float = 3.0):
        for _ in range(3):
            self.conn.mav.param_request_read_send(self.target, 1, name.encode(), -1)
            msg = self.recv("PARAM_VALUE", timeout_s / 3, lambda m: m.param_id == name)
            if msg is not None:
                return msg
        raise TimeoutError(f"no PARAM_VALUE for {name}")

    def param_set(self, name: str, raw_value: float, param_type: int, timeout_s: float = 3.0):
        for _ in range(3):
            self.conn.mav.param_set_send(self.target, 1, name.encode(), raw_value, param_type)
            msg = self.recv("PARAM_VALUE", timeout_s / 3, lambda m: m.param_id == name)
            if msg is not None:
                return msg
        raise TimeoutError(f"no PARAM_VALUE echo for {name}")

    # --- missions -------------------------------------------------------------------------
    def upload(self, items: list[Item], mission_type: int = 0, timeout_s: float = 30.0,
               retry_s: float = 0.5) -> tuple[int, int]:
        """Upload; returns (MAV_MISSION_RESULT of the final ACK, number of client resends)."""
        mav = self.conn.mav
        resends = 0
        last_sent = -1

        def send_item(seq: int) -> None:
            it = items[seq]
            mav.mission_item_int_send(
                self.target, 1, seq, it.frame, it.command, 0, it.autocontinue, it.param1,
                it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type,
            )

        mav.mission_count_send(self.target, 1, len(items), mission_type)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], retry_s,
                            lambda m: getattr(m, "mission_type", 0) == mission_type)
            if msg is None:  # our COUNT or item (or the vehicle's answer) got lost: resend
                resends += 1
                if last_sent < 0:
                    mav.mission_count_send(self.target, 1, len(items), mission_type)
                else:
                    send_item(last_sent)
                continue
            if msg.get_type() == "MISSION_ACK":
                return msg.type, resends
            if 0 <= msg.seq < len(items):
                send_item(msg.seq)
                last_sent = msg.seq
        raise TimeoutError("mission upload did not finish")

    def download(self, mission_type: int = 0, timeout_s: float = 30.0, retry_s: float = 0.5):
        """Download; returns the MISSION_ITEM_INT messages in order."""
        mav = self.conn.mav
        deadline = time.monotonic() + timeout_s
        count = None
        while count is None and time.monotonic() < deadline:
            mav.mission_request_list_send(self.target, 1, mission_type)
            msg = self.recv("MISSION_COUNT", retry_s,
                            lambda m: getattr(m, "mission_type", 0) == mission_type)
            if msg is not None:
                count = msg.count
        if count is None:
            raise TimeoutError("no MISSION_COUNT")
        got = []
        while len(got) < count and time.monotonic() < deadline:
            seq = len(got)
            mav.mission_request_int_send(self.target, 1, seq, mission_type)
            msg = self.recv("MISSION_ITEM_INT", retry_s, lambda m, s=seq: m.seq == s)
            if msg is not None:
                got.append(msg)
        if len(got) < count:
            raise TimeoutError(f"download stalled at {len(got)}/{count}")
        mav.mission_ack_send(self.target, 1, M.MAV_MISSION_ACCEPTED, mission_type)
        return got


async def first_matching(agen, pred=lambda _v: True, timeout_s: float = 30.0):
    """The first value of the async generator `agen` for which `pred` holds (None if it ends),
    within `timeout_s`; the generator is always closed (its MAVSDK stream cancelled)."""

    async def scan():
        async for value in agen:
            if pred(value):
                return value
        return None

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    finally:
        await agen.aclose()
