"""CRTP framing on the UDP link of the simulated Crazyflies.

One datagram is one CRTP packet: the header byte (port << 4 | 0b1100 | channel, as on the radio),
the payload (≤ 30 bytes) and a checksum byte (sum of all previous bytes modulo 256). A client opens
the link with the 4 bytes FF 01 01 01 and closes it with FF 01 02 02 — the control bytes of cflib's
`udp://` driver. The simulator also accepts these two control messages in the UTF-8 form that
cflib 0.1.28's driver actually puts on the wire (it encodes a `str`, so 0xFF becomes C3 BF).
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_PAYLOAD = 30

PORT_CONSOLE = 0x0
PORT_PARAM = 0x2
PORT_COMMANDER = 0x3
PORT_MEM = 0x4
PORT_LOGGING = 0x5
PORT_LOCALIZATION = 0x6
PORT_COMMANDER_GENERIC = 0x7
PORT_SETPOINT_HL = 0x8
PORT_PLATFORM = 0xD
PORT_LINKCTRL = 0xF

CONNECT = b"\xff\x01\x01\x01"
DISCONNECT = b"\xff\x01\x02\x02"
_CONNECT_UTF8 = b"\xc3\xbf\x01\x01\x01"
_DISCONNECT_UTF8 = b"\xc3\xbf\x01\x02\x02"


@dataclass(frozen=True)
class Packet:
    port: int
    channel: int
    data: bytes


def checksum(raw: bytes) -> int:
    return sum(raw) % 256


def encode(pk: Packet) -> bytes:
    if len(pk.data) > MAX_PAYLOAD:
        raise ValueError(f"CRTP payload of {len(pk.data)} bytes exceeds {MAX_PAYLOAD}")
    raw = bytes([((pk.port & 0xF) << 4) | 0x0C | (pk.channel & 0x3)]) + bytes(pk.data)
    return raw + bytes([checksum(raw)])


def control_message(datagram: bytes) -> str | None:
    """ "connect" / "disconnect" for the link control datagrams, else None."""
    if datagram in (CONNECT, _CONNECT_UTF8):
        return "connect"
    if datagram in (DISCONNECT, _DISCONNECT_UTF8):
        return "disconnect"
    return None


def decode(datagram: bytes) -> Packet | None:
    """The packet in `datagram`, or None when it is too short or its checksum is wrong."""
    if len(datagram) < 2 or checksum(datagram[:-1]) != datagram[-1]:
        return None
    header = datagram[0]
    return Packet(port=(header >> 4) & 0xF, channel=header & 0x3, data=bytes(datagram[1:-1]))
