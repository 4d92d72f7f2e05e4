"""Vehicle side of the MAVLink parameter protocol (PARAM_REQUEST_LIST / _READ / PARAM_SET).

Values travel as PX4 sends them: REAL32 parameters as the float itself, INT32 parameters
*bytewise* — the four bytes of the int32 reinterpreted as the float field of PARAM_VALUE
(`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`, announced in AUTOPILOT_VERSION). MAVSDK
decodes bytewise for every autopilot except ArduPilot, so `get_param_int` / `set_param_int`
work against this. A PARAM_SET whose type does not match the parameter's is refused like PX4
does: the current value is echoed back unchanged.

Parameter index = position in `ParamTable.names()` (sorted), count = number of parameters.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import Any

from sim_harness.params import PARAM_TYPE_INT32, PARAM_TYPE_REAL32, ParamTable

__all__ = ["ParamServer", "decode_param_value", "encode_param_value"]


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
        raw = encode_param_value(self._params.get(name), ptype)
        self._send(
            self._mav.param_value_encode(
                name.encode("ascii"), raw, ptype, len(names), names.index(name)
            )
        )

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
            if msg.param_type in (PARAM_TYPE_INT32, PARAM_TYPE_REAL32) and msg.param_type == ptype:
                self._params.set(name, decode_param_value(msg.param_value, ptype))
            self._send_value(name)
            return True
        return False
