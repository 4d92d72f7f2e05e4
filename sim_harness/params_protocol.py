"""Vehicle side of the MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET).

Values travel as PX4 sends them: REAL32 parameters as the float itself, INT32 parameters
*bytewise* — the four bytes of the int32 reinterpreted as the float field of PARAM_VALUE
(`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`, announced in AUTOPILOT_VERSION). MAVSDK
decodes bytewise for every autopilot except ArduPilot, so `get_param_int` / `set_param_int`
work against this. A PARAM_SET whose type does not match the parameter's is refused like PX4
does: the current value is echoed back unchanged.

Parameter index = position in `ParamTable.names()` (sorted), count = number of parameters.

Bytewise INT32 values must not pass through a Python float: an int whose bit pattern is a
signalling NaN (e.g. -4194305) would come back quieted. PARAM_VALUE for INT32 parameters is
therefore packed from the int's own four bytes, and PARAM_SET is decoded from the raw payload.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from sim_harness.params import PARAM_TYPE_INT32, PARAM_TYPE_REAL32, ParamTable

__all__ = [
    "ParamServer", "decode_param_value", "encode_param_value", "param_value_message",
    "raw_param_bytes",
]


class _Int32ParamValue(mavlink.MAVLink_param_value_message):
    """PARAM_VALUE whose param_value field is packed from an int32's exact bytes."""

    def __init__(self, name: bytes, value: int, count: int, index: int) -> None:
        super().__init__(name, encode_param_value(value, PARAM_TYPE_INT32), PARAM_TYPE_INT32,
                         count, index)
        self._int_value = int(value)

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = struct.pack("<iHH16sB", self._int_value, self.param_count, self.param_index,
                              self._param_id_raw, self.param_type)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def param_value_message(mav: Any, name: str, value: float, param_type: int, count: int,
                        index: int) -> Any:
    """A PARAM_VALUE message for `value`, INT32 values packed bytewise and bit-exact."""
    if param_type == PARAM_TYPE_INT32:
        return _Int32ParamValue(name.encode("ascii"), math.floor(value + 0.5), count, index)
    return mav.param_value_encode(name.encode("ascii"), float(value), param_type, count, index)


def raw_param_bytes(msg: Any) -> bytes | None:
    """The four bytes of a received PARAM_SET/PARAM_VALUE param_value, as on the wire.

    Read from the frame itself (pymavlink's `get_payload()` assumes a MAVLink 1 header).
    """
    buf = msg.get_msgbuf() if hasattr(msg, "get_msgbuf") else None
    if not buf:
        return None
    start = 10 if buf[0] == 0xFD else 6  # MAVLink 2 / MAVLink 1 header length
    mlen = buf[1]
    return bytes(buf[start:start + min(mlen, 4)]).ljust(4, b"\0")


def encode_param_value(value: float, param_type: int) -> float:
    """The float to put in PARAM_VALUE.param_value for `value` of MAV_PARAM_TYPE `param_type`."""
    if param_type == PARAM_TYPE_INT32:
        return struct.unpack("<f", struct.pack("<i", math.floor(value + 0.5)))[0]
    return float(value)


def decode_param_value(raw: float, param_type: int) -> float:
    """Inverse of `encode_param_value` (for PARAM_SET.param_value)."""
    if param_type == PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", raw))[0])
    return float(raw)


def _param_id(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamServer:
    """Answers parameter requests for one vehicle.

    `mav` is the vehicle's pymavlink `MAVLink` codec (used to build messages); `send(msg)` hands
    a built message to the link. Pure: no sockets, no clock.
    """

    def __init__(self, mav: Any, params: ParamTable, send: Callable[[Any], None]) -> None:
        self._mav = mav
        self._params = params
        self._send = send
        self._names: list[str] = []

    def _index_names(self) -> list[str]:
        if len(self._names) != len(self._params.names()):
            self._names = self._params.names()
        return self._names

    def _send_value(self, name: str) -> None:
        names = self._index_names()
        ptype = self._params.type_of(name)
        self._send(param_value_message(self._mav, name, self._params.get(name), ptype,
                                       len(names), names.index(name)))

    def handle(self, msg: Any) -> bool:
        """Handle a parameter message addressed to this vehicle; False if it is not one."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in list(self._index_names()):
                self._send_value(name)
            return True
        if kind == "PARAM_REQUEST_READ":
            names = self._index_names()
            if msg.param_index >= 0:
                if msg.param_index < len(names):
                    self._send_value(names[msg.param_index])
                return True
            name = _param_id(msg.param_id)
            if name in names:
                self._send_value(name)
            return True
        if kind == "PARAM_SET":
            name = _param_id(msg.param_id)
            if name not in self._index_names():
                return True  # PX4 stays silent on unknown names; the client times out
            ptype = self._params.type_of(name)
            if msg.param_type == ptype == PARAM_TYPE_INT32:
                raw = raw_param_bytes(msg)
                value = (struct.unpack("<i", raw)[0] if raw is not None
                         else decode_param_value(msg.param_value, ptype))
                self._params.set(name, float(value))
            elif msg.param_type == ptype == PARAM_TYPE_REAL32:
                self._params.set(name, float(msg.param_value))
            self._send_value(name)
            return True
        return False
