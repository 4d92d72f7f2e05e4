"""The request/answer protocols of a pymavlink `MavlinkLink` (`links.mavlink_link`): parameters
(PARAM_REQUEST_READ / PARAM_SET → PARAM_VALUE, PX4's bytewise INT32 encoding, each parameter's
type learnt by reading it) and missions (the upload PX4 drives with MISSION_REQUEST_INT, the
download the ground station drives; an upload is verified by downloading it and comparing item by
item, and a transfer that times out is started again, `upload_attempts` in all, as `PX4Link`'s).
Requests are sent again every `RESEND_S` until answered or `timeout_s` is over."""

from __future__ import annotations

import asyncio
import math
import struct
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from gcs_plugin.errors import LinkError, LinkTimeout, MissionRejected
from mission.model import MissionItem

RESEND_S = 0.5
#: an upload with no request from the vehicle for this long is lost (PX4 gives up after 5 s)
UPLOAD_STALL_S = 5.0
_MISSION_KINDS = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
                            "MISSION_COUNT", "MISSION_ITEM_INT"})
_INT32 = mavlink.MAV_PARAM_TYPE_INT32
_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32


def encode_int32(value: int) -> float:
    """An INT32 parameter as PX4 sends it: the int's bytes in the float field."""
    return struct.unpack("<f", struct.pack("<i", int(value)))[0]


def decode_param(raw: float, param_type: int) -> float:
    if param_type == _INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


class _Transfer:
    """The mission messages of one transfer, queued as they arrive."""

    def __init__(self, mission_type: int) -> None:
        self.mission_type = mission_type
        self.inbox: asyncio.Queue = asyncio.Queue()


class MavlinkTransfers:
    """`MavlinkLink`'s parameters and missions (a mixin). Uses the link's `_send`, `_require`,
    `name`, `system_id`, `progress_hub`, `upload_attempts`, `transfer_retries`,
    `_mission_total`."""

    def _start_transfers(self) -> None:
        self._param_waiters: dict[str, list[asyncio.Future]] = {}
        self._param_types: dict[str, int] = {}
        self._transfer: _Transfer | None = None
        self._transfer_lock = asyncio.Lock()

    def _on_transfer_message(self, kind: str, msg: Any) -> bool:
        if kind == "PARAM_VALUE":
            name = msg.param_id
            self._param_types[name] = msg.param_type
            for fut in self._param_waiters.pop(name, []):
                if not fut.done():
                    fut.set_result(decode_param(msg.param_value, msg.param_type))
            return True
        if kind in _MISSION_KINDS:
            tr = self._transfer
            if tr is not None and getattr(msg, "mission_type", 0) == tr.mission_type:
                tr.inbox.put_nowait(msg)
            return True
        return False

    # ----------------------------------------------------------------- parameters
    async def _param_exchange(self, step: str, name: str, make, timeout_s: float) -> float:
        """Send `make()` every RESEND_S until PARAM_VALUE for `name` arrives; its value."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            fut = loop.create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self._send(make())
            try:
                return await asyncio.wait_for(fut, max(0.0, min(RESEND_S,
                                                                 deadline - loop.time())))
            except TimeoutError:
                if loop.time() >= deadline:
                    raise LinkTimeout(self.name, f"{step} {name}", timeout_s) from None

    async def get_param(self, name: str, timeout_s: float = 10.0) -> float:
        """A PX4 parameter's value (ints come back as float)."""
        self._require("get_param")
        return await self._param_exchange(
            "get_param", name, lambda: mavlink.MAVLink_param_request_read_message(
                self.system_id, 1, name.encode(), -1), timeout_s)

    async def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        """Set a parameter with its own type (read first when not known), and wait for the
        vehicle's PARAM_VALUE to show the new value."""
        self._require("set_param")
        if name not in self._param_types:
            await self.get_param(name, timeout_s)
        ptype = self._param_types[name]
        want = float(round(value)) if ptype == _INT32 else float(value)
        raw = encode_int32(int(want)) if ptype == _INT32 else want
        for _ in range(3):
            got = await self._param_exchange(
                "set_param", name, lambda: mavlink.MAVLink_param_set_message(
                    self.system_id, 1, name.encode(), raw, ptype), timeout_s)
            if _close_f32(got, want):
                return
        raise LinkError(self.name, f"set_param {name}", f"the vehicle kept {got}, not {want}")

    # ----------------------------------------------------------------- missions
    async def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 60.0) -> None:
        """Upload, download, compare (module docstring)."""
        await self._upload("upload_mission", items, 0, timeout_s)
        self._mission_total = len(items)

    async def upload_geofence(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None:
        await self._upload("upload_geofence", items, 1, timeout_s)

    async def download_mission(self, timeout_s: float = 60.0) -> list[MissionItem]:
        self._require("download_mission")
        async with self._transfer_lock:
            try:
                return await asyncio.wait_for(self._download(0), timeout_s)
            except TimeoutError:
                raise LinkTimeout(self.name, "download_mission", timeout_s) from None

    async def _upload(self, step: str, items: Sequence[MissionItem], mission_type: int,
                      timeout_s: float) -> None:
        self._require(step)
        if not items:
            raise MissionRejected(self.name, step, "no items to upload")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        async with self._transfer_lock:
            for attempt in range(1, self.upload_attempts + 1):
                left = deadline - loop.time()
                try:
                    await asyncio.wait_for(self._send_items(step, items, mission_type), left)
                    got = await asyncio.wait_for(self._download(mission_type),
                                                 max(1.0, deadline - loop.time()))
                except TimeoutError:
                    if attempt == self.upload_attempts or loop.time() >= deadline:
                        raise LinkTimeout(self.name, step, timeout_s) from None
                    self.transfer_retries += 1
                    continue
                mismatch = first_mismatch(list(items), got)
                if mismatch is not None:
                    raise MissionRejected(self.name, f"{step} (verify)", mismatch)
                return

    async def _send_items(self, step: str, items: Sequence[MissionItem], mission_type: int
                          ) -> None:
        """MISSION_COUNT, then each item the vehicle asks for, until its MISSION_ACK."""
        self._transfer = tr = _Transfer(mission_type)
        loop = asyncio.get_running_loop()
        try:
            count = mavlink.MAVLink_mission_count_message(self.system_id, 1, len(items),
                                                          mission_type)
            self._send(count)
            asked, last_progress = False, loop.time()
            while True:
                try:
                    msg = await asyncio.wait_for(tr.inbox.get(), RESEND_S)
                except TimeoutError:
                    if loop.time() - last_progress > UPLOAD_STALL_S:
                        raise TimeoutError from None
                    if not asked:
                        self._send(count)
                    continue
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and \
                        0 <= msg.seq < len(items):
                    asked, last_progress = True, loop.time()
                    self._send(_item_message(self.system_id, items[msg.seq], mission_type))
                elif kind == "MISSION_ACK":
                    if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                        return
                    result = mavlink.enums["MAV_MISSION_RESULT"][msg.type].name \
                        if msg.type in mavlink.enums["MAV_MISSION_RESULT"] else str(msg.type)
                    raise MissionRejected(self.name, step,
                                          f"vehicle refused {len(items)} items ({result})")
        finally:
            self._transfer = None

    async def _download(self, mission_type: int) -> list[MissionItem]:
        """MISSION_REQUEST_LIST → MISSION_COUNT, then MISSION_REQUEST_INT item by item."""
        self._transfer = tr = _Transfer(mission_type)
        try:
            req = mavlink.MAVLink_mission_request_list_message(self.system_id, 1, mission_type)
            count = (await self._ask(tr, req, lambda m: m.get_type() == "MISSION_COUNT")).count
            got = []
            for seq in range(count):
                ask = mavlink.MAVLink_mission_request_int_message(self.system_id, 1, seq,
                                                                  mission_type)
                msg = await self._ask(tr, ask, lambda m, s=seq: m.get_type() ==
                                      "MISSION_ITEM_INT" and m.seq == s)
                got.append(_from_item_message(msg))
            self._send(mavlink.MAVLink_mission_ack_message(
                self.system_id, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type))
            return got
        finally:
            self._transfer = None

    async def _ask(self, tr: _Transfer, msg, want) -> Any:
        """Send msg every RESEND_S until a queued message satisfies `want` (the caller's
        timeout bounds it)."""
        while True:
            self._send(msg)
            loop = asyncio.get_running_loop()
            until = loop.time() + RESEND_S
            while (left := until - loop.time()) > 0:
                try:
                    got = await asyncio.wait_for(tr.inbox.get(), left)
                except TimeoutError:
                    break
                if want(got):
                    return got

    async def set_mission_current(self, seq: int, timeout_s: float = 5.0) -> None:
        """Make item `seq` the current one (MISSION_SET_CURRENT, sent again every 0.25 s until
        the vehicle's progress shows it at `seq` or past it). LinkTimeout after `timeout_s`."""
        self._require("set_mission_current")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        msg = mavlink.MAVLink_mission_set_current_message(self.system_id, 1, int(seq))
        while True:
            self._send(msg)
            left = deadline - loop.time()
            try:
                await self.progress_hub.wait_for(lambda p: p.current >= seq,
                                                 max(min(0.25, left), 0.0))
                return
            except TimeoutError:
                if loop.time() >= deadline:
                    raise LinkTimeout(self.name, "set_mission_current", timeout_s) from None


def _item_message(target: int, it: MissionItem, mission_type: int):
    return mavlink.MAVLink_mission_item_int_message(
        target, 1, it.seq, it.frame, it.command, int(it.current), int(it.autocontinue),
        it.param1, it.param2, it.param3, it.param4, int(it.x), int(it.y), float(it.z),
        mission_type)


def _from_item_message(m: Any) -> MissionItem:
    return MissionItem(seq=m.seq, frame=m.frame, command=m.command, param1=m.param1,
                       param2=m.param2, param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
                       autocontinue=bool(m.autocontinue), current=bool(m.current),
                       mission_type=m.mission_type)


def _close_f32(a: float, b: float) -> bool:
    """Equal as MAVLink float32 fields (NaN equals NaN: PX4 uses NaN for 'unchanged')."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


def first_mismatch(sent: list[MissionItem], got: list[MissionItem]) -> str | None:
    """The first difference between sent and downloaded items, or None."""
    if len(sent) != len(got):
        return f"sent {len(sent)} items, downloaded {len(got)}"
    for a, b in zip(sent, got, strict=True):
        for f in ("seq", "frame", "command", "x", "y", "autocontinue"):
            if int(getattr(a, f)) != int(getattr(b, f)):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
        for f in ("param1", "param2", "param3", "param4", "z"):
            if not _close_f32(float(getattr(a, f)), float(getattr(b, f))):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
    return None
