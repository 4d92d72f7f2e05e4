"""Parameter and log tables of contents of the simulated Crazyflie, encoded as the firmware does.

TOC item payload (v2 commands, protocol ≥ 4): id (uint16 LE), type byte, "group\\0name\\0".
TOC info: item count (uint16 LE) and a CRC32 of the table (cflib caches TOCs by this CRC).
Parameter type byte: low nibble the type (0x08 uint8 … 0x06 float), 0x40 read-only.
Log type ids: 1 uint8, 2 uint16, 3 uint32, 4 int8, 5 int16, 6 int32, 7 float, 8 FP16.
`toc_reply` answers the TOC commands (channel 0 of the parameter and logging ports).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

from sim_harness.crazyflie import crtp

PARAM_TYPES: dict[int, str] = {
    0x08: "<B", 0x09: "<H", 0x0A: "<L", 0x0B: "<Q",
    0x00: "<b", 0x01: "<h", 0x02: "<i", 0x03: "<q",
    0x06: "<f", 0x07: "<d",
}  # fmt: skip
PARAM_RO = 0x40
LOG_TYPES: dict[int, str] = {1: "<B", 2: "<H", 3: "<L", 4: "<b", 5: "<h", 6: "<i", 7: "<f", 8: "<e"}

U8, U16, U32, I8, FLOAT = 0x08, 0x09, 0x0A, 0x00, 0x06
LOG_U8, LOG_U16, LOG_I8, LOG_FLOAT = 1, 2, 4, 7


@dataclass(frozen=True)
class TocEntry:
    group: str
    name: str
    type_id: int
    read_only: bool = False

    @property
    def full_name(self) -> str:
        return f"{self.group}.{self.name}"


# (entry, default value)
PARAMS: tuple[tuple[TocEntry, float], ...] = (
    (TocEntry("ring", "effect", U8), 0),
    (TocEntry("ring", "solidRed", U8), 0),
    (TocEntry("ring", "solidGreen", U8), 0),
    (TocEntry("ring", "solidBlue", U8), 0),
    (TocEntry("ring", "headlightEnable", U8), 0),
    (TocEntry("commander", "enHighLevel", U8), 1),
    (TocEntry("stabilizer", "estimator", U8), 2),
    (TocEntry("stabilizer", "controller", U8), 1),
    (TocEntry("kalman", "resetEstimation", U8), 0),
    (TocEntry("locSrv", "extPosStdDev", FLOAT), 0.01),
    (TocEntry("locSrv", "extQuatStdDev", FLOAT), 4.5e-3),
    (TocEntry("hlCommander", "vtoff", FLOAT), 0.5),
    (TocEntry("hlCommander", "vland", FLOAT), 0.2),
    (TocEntry("pm", "lowVoltage", FLOAT), 3.2),
    (TocEntry("deck", "bcLedRing", U8, read_only=True), 1),
    (TocEntry("firmware", "revision0", U32, read_only=True), 0x5EB1C0DE),
)

LOGS: tuple[TocEntry, ...] = (
    TocEntry("stateEstimate", "x", LOG_FLOAT),
    TocEntry("stateEstimate", "y", LOG_FLOAT),
    TocEntry("stateEstimate", "z", LOG_FLOAT),
    TocEntry("stateEstimate", "vx", LOG_FLOAT),
    TocEntry("stateEstimate", "vy", LOG_FLOAT),
    TocEntry("stateEstimate", "vz", LOG_FLOAT),
    TocEntry("stateEstimate", "yaw", LOG_FLOAT),
    TocEntry("pm", "vbat", LOG_FLOAT),
    TocEntry("pm", "batteryLevel", LOG_U8),
    TocEntry("pm", "state", LOG_I8),
    TocEntry("supervisor", "info", LOG_U16),
)


def _descriptor(e: TocEntry, param: bool) -> bytes:
    t = e.type_id | (PARAM_RO if (param and e.read_only) else 0)
    return bytes([t]) + e.group.encode("ascii") + b"\0" + e.name.encode("ascii") + b"\0"


class Toc:
    """One table: items by id, encoded descriptors and the CRC."""

    def __init__(self, entries: tuple[TocEntry, ...], *, param: bool) -> None:
        self.entries = entries
        self._desc = [_descriptor(e, param) for e in entries]
        self.crc = zlib.crc32(b"".join(self._desc)) & 0xFFFFFFFF
        self.ids = {e.full_name: i for i, e in enumerate(entries)}

    def info_v2(self) -> bytes:
        return struct.pack("<HI", len(self.entries), self.crc)

    def info_v1(self) -> bytes:
        return struct.pack("<BI", min(len(self.entries), 255), self.crc)

    def item_v2(self, ident: int) -> bytes | None:
        if not 0 <= ident < len(self.entries):
            return None
        return struct.pack("<H", ident) + self._desc[ident]

    def item_v1(self, ident: int) -> bytes | None:
        if not 0 <= ident < min(len(self.entries), 255):
            return None
        return bytes([ident]) + self._desc[ident]


def toc_reply(toc: Toc, port: int, data: bytes) -> list[crtp.Packet]:
    """The answer to a TOC command on channel 0 of the parameter or logging port: info v2 (3) or
    v1 (1), item v2 (2, 16-bit id) or v1 (0, 8-bit id); nothing for an unknown id or command."""
    cmd = data[0]
    if cmd == 3:
        return [crtp.Packet(port, 0, bytes([3]) + toc.info_v2())]
    if cmd == 1:
        return [crtp.Packet(port, 0, bytes([1]) + toc.info_v1())]
    if cmd == 2:
        item = toc.item_v2(struct.unpack_from("<H", data, 1)[0])
        return [] if item is None else [crtp.Packet(port, 0, bytes([2]) + item)]
    if cmd == 0:
        item = toc.item_v1(data[1])
        return [] if item is None else [crtp.Packet(port, 0, bytes([0]) + item)]
    return []
