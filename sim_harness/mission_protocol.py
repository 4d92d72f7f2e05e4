"""Vehicle side of the MAVLink mission protocol, for missions, geofence and rally points.

Upload  (GCS → vehicle): MISSION_COUNT → vehicle requests each item with MISSION_REQUEST_INT →
        MISSION_ITEM_INT (or the deprecated float MISSION_ITEM) → vehicle MISSION_ACK.
Download (vehicle → GCS): MISSION_REQUEST_LIST → MISSION_COUNT → GCS MISSION_REQUEST_INT (or
        MISSION_REQUEST) per item → MISSION_ITEM_INT (MISSION_ITEM) → GCS MISSION_ACK.
Also MISSION_CLEAR_ALL (per type or MAV_MISSION_TYPE_ALL) and MISSION_SET_CURRENT.

Like PX4 (`mavlink_mission.cpp`), the vehicle drives an upload: it re-requests an item that did
not arrive after `retry_s` (PX4: 250 ms) and gives up after `timeout_s` without progress (PX4:
5 s). A count above the storage of a type is refused at once with MAV_MISSION_NO_SPACE (missions:
10000 items, as PX4's dataman). Each arriving item goes to `store.check_item`: a refused one
(PX4: a command its mission protocol does not take, e.g. DO_SET_SERVO) ends the upload at once
with that result and
STATUSTEXT severity 2 "IGN MISSION_ITEM: Invalid item", as PX4 does. A completed upload goes to
`store.validate_items`; its
MAV_MISSION_RESULT is the final ACK, and only an accepted list reaches `store.set_items`. When
the final ACK is lost, the GCS re-sends the last item: the vehicle answers with the same ACK.
The protocol clock (`clock_s`) is wall time: these are network timeouts, not vehicle behaviour.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from sim_harness.mission_items import SimMissionItem

__all__ = ["MAX_ITEMS", "MissionServer", "MissionStore"]

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
ACCEPTED, ERROR, NO_SPACE, INVALID_SEQUENCE, DENIED, CANCELLED = 0, 1, 4, 13, 14, 15
MAX_ITEMS: dict[int, int] = {MISSION: 10000, FENCE: 256, RALLY: 32}
_GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}  # MAV_FRAME_GLOBAL*, x/y are lat/lon


class MissionStore(Protocol):
    """What the protocol needs of the vehicle (the Autopilot provides it)."""

    def check_item(self, mission_type: int, item: SimMissionItem) -> int: ...
    def validate_items(self, mission_type: int, items: list[SimMissionItem]) -> int: ...
    def set_items(self, mission_type: int, items: list[SimMissionItem]) -> int: ...
    def get_items(self, mission_type: int) -> list[SimMissionItem]: ...
    def clear_items(self, mission_type: int) -> int: ...
    def set_mission_current(self, seq: int) -> int: ...


@dataclass
class _Upload:
    mission_type: int
    count: int
    partner: tuple[int, int]
    items: list[SimMissionItem] = field(default_factory=list)
    last_request_s: float = 0.0
    last_progress_s: float = 0.0


def _item_from_msg(msg: Any) -> SimMissionItem:
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":  # float lat/lon in degrees
        scale = 1e7 if msg.frame in _GLOBAL_FRAMES else 1.0
        x = math.floor(x * scale + 0.5) if math.isfinite(x) else 0
        y = math.floor(y * scale + 0.5) if math.isfinite(y) else 0
    return SimMissionItem(
        seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
        autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
        param3=msg.param3, param4=msg.param4, x=int(x), y=int(y), z=msg.z,
        mission_type=getattr(msg, "mission_type", MISSION),
    )


class MissionServer:
    """Runs the mission protocol of one vehicle. Call `handle(msg)` per message, `tick()` often.

    `mav` is the vehicle's pymavlink codec, `send(msg)` puts a built message on the link.
    `reject` (fault injection) ends every upload in MAV_MISSION_DENIED.
    """

    def __init__(
        self,
        mav: Any,
        store: MissionStore,
        send: Callable[[Any], None],
        clock_s: Callable[[], float],
        *,
        retry_s: float = 0.25,
        timeout_s: float = 5.0,
        reject: bool = False,
    ) -> None:
        self._mav = mav
        self._store = store
        self._send = send
        self._clock_s = clock_s
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self.reject = reject
        self._upload: _Upload | None = None
        self._last_done: tuple[int, int, int, tuple[int, int]] | None = None  # type, count, result
        self._download: dict[int, list[SimMissionItem]] = {}
        self.rerequests = 0
        self.uploads_completed = 0

    @property
    def receiving(self) -> bool:
        return self._upload is not None

    # --- message entry point ------------------------------------------------------------
    def handle(self, msg: Any) -> bool:
        """Handle one mission-protocol message; False if `msg` is not one."""
        kind = msg.get_type()
        handler = {
            "MISSION_COUNT": self._on_count,
            "MISSION_ITEM_INT": self._on_item,
            "MISSION_ITEM": self._on_item,
            "MISSION_REQUEST_LIST": self._on_request_list,
            "MISSION_REQUEST_INT": self._on_request,
            "MISSION_REQUEST": self._on_request,
            "MISSION_ACK": self._on_ack,
            "MISSION_CLEAR_ALL": self._on_clear_all,
            "MISSION_SET_CURRENT": self._on_set_current,
        }.get(kind)
        if handler is None:
            return False
        handler(msg)
        return True

    def tick(self) -> None:
        """Re-request a missing item after `retry_s`; abandon a stalled upload after `timeout_s`."""
        up = self._upload
        if up is None:
            return
        now = self._clock_s()
        if now - up.last_progress_s > self.timeout_s:
            self._upload = None
            self._ack(up.partner, up.mission_type, CANCELLED)
            return
        if now - up.last_request_s >= self.retry_s:
            self.rerequests += 1
            self._request(up)

    # --- helpers --------------------------------------------------------------------------
    @staticmethod
    def _partner(msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, partner: tuple[int, int], mission_type: int, result: int) -> None:
        self._send(self._mav.mission_ack_encode(partner[0], partner[1], result, mission_type))

    def _request(self, up: _Upload) -> None:
        up.last_request_s = self._clock_s()
        self._send(
            self._mav.mission_request_int_encode(
                up.partner[0], up.partner[1], len(up.items), up.mission_type
            )
        )

    # --- upload ----------------------------------------------------------------------------
    def _on_count(self, msg: Any) -> None:
        partner = self._partner(msg)
        mtype = getattr(msg, "mission_type", MISSION)
        if mtype not in MAX_ITEMS:
            self._ack(partner, mtype, ERROR)
            return
        if self.reject:
            self._ack(partner, mtype, DENIED)
            return
        if msg.count > MAX_ITEMS[mtype]:
            self._ack(partner, mtype, NO_SPACE)
            return
        if msg.count == 0:
            self._upload = None
            self._ack(partner, mtype, self._store.clear_items(mtype))
            return
        now = self._clock_s()
        # A repeated COUNT (our first request was lost) or a new upload: start over.
        self._upload = _Upload(mtype, msg.count, partner, last_progress_s=now)
        self._last_done = None
        self._request(self._upload)

    def _on_item(self, msg: Any) -> None:
        up = self._upload
        mtype = getattr(msg, "mission_type", MISSION)
        partner = self._partner(msg)
        if up is None:
            done = self._last_done
            # Our final ACK got lost and the GCS re-sends the last item: repeat the ACK.
            if done is not None and done[0] == mtype and msg.seq == done[1] - 1:
                self._ack(partner, mtype, done[2])
            return
        if mtype != up.mission_type:
            self._ack(partner, mtype, ERROR)
            return
        expected = len(up.items)
        if msg.seq != expected:
            self._request(up)  # duplicate or out of order: ask again for the one we need
            return
        item = _item_from_msg(msg)
        refused = self._store.check_item(mtype, item)
        if refused != ACCEPTED:
            self._upload = None
            self._send(self._mav.statustext_encode(2, b"IGN MISSION_ITEM: Invalid item"))
            self._ack(partner, mtype, refused)
            return
        up.items.append(item)
        up.last_progress_s = self._clock_s()
        if len(up.items) < up.count:
            self._request(up)
            return
        self._upload = None
        result = self._store.validate_items(mtype, up.items)
        if result == ACCEPTED:
            result = self._store.set_items(mtype, up.items)
        self._last_done = (mtype, up.count, result, partner)
        self.uploads_completed += 1
        self._ack(partner, mtype, result)

    # --- download --------------------------------------------------------------------------
    def _on_request_list(self, msg: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        partner = self._partner(msg)
        if mtype not in MAX_ITEMS:
            self._ack(partner, mtype, ERROR)
            return
        items = list(self._store.get_items(mtype))
        self._download[mtype] = items
        self._send(self._mav.mission_count_encode(partner[0], partner[1], len(items), mtype))

    def _on_request(self, msg: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        partner = self._partner(msg)
        items = self._download.get(mtype)
        if items is None:
            items = self._download[mtype] = list(self._store.get_items(mtype))
        if not 0 <= msg.seq < len(items):
            self._ack(partner, mtype, INVALID_SEQUENCE)
            return
        it = items[msg.seq]
        if msg.get_type() == "MISSION_REQUEST_INT":
            out = self._mav.mission_item_int_encode(
                partner[0], partner[1], it.seq, it.frame, it.command, it.current,
                it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z,
                mtype,
            )
        else:
            scale = 1e-7 if it.frame in _GLOBAL_FRAMES else 1.0
            out = self._mav.mission_item_encode(
                partner[0], partner[1], it.seq, it.frame, it.command, it.current,
                it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x * scale,
                it.y * scale, it.z, mtype,
            )
        self._send(out)

    def _on_ack(self, msg: Any) -> None:
        self._download.pop(getattr(msg, "mission_type", MISSION), None)

    # --- clear / set current -------------------------------------------------------------
    def _on_clear_all(self, msg: Any) -> None:
        mtype = getattr(msg, "mission_type", MISSION)
        partner = self._partner(msg)
        types = list(MAX_ITEMS) if mtype == ALL else [mtype]
        if any(t not in MAX_ITEMS for t in types):
            self._ack(partner, mtype, ERROR)
            return
        result = ACCEPTED
        for t in types:
            r = self._store.clear_items(t)
            self._download.pop(t, None)
            result = result or r
        self._ack(partner, mtype, result)

    def _on_set_current(self, msg: Any) -> None:
        self._store.set_mission_current(msg.seq)
