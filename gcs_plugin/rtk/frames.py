"""One RTCM3 frame as a correction source delivers it (whole, CRC-checked by pyrtcm)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RtcmFrame", "message_number"]


@dataclass(frozen=True)
class RtcmFrame:
    """`raw`: the whole frame (0xD3 … CRC-24Q); `t_unix_s`: when the ground station got it."""

    t_unix_s: float
    msg_type: int
    raw: bytes


def message_number(raw: bytes) -> int:
    """DF002 of a frame: the 12 bits after the 3-byte header."""
    return ((raw[3] << 4) | (raw[4] >> 4)) if len(raw) >= 5 else -1
