"""Parameters (port 2): TOC v1/v2 (channel 0), read (1), write (2), set by name (3, misc).

Values live in `cf.params` by full name ("group.name"); writes to read-only entries are refused
(write: the value is answered unchanged; set by name: ENOENT). Every accepted write is recorded
as a "param" event, and a change of the LED ring's colour as a "ring" event and in
`cf.ring_history`.
"""

from __future__ import annotations

import errno
import struct
from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.ring import ring_color
from sim_harness.crazyflie.toc import PARAM_TYPES, TocEntry, toc_reply

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie


def set_param(cf: SimCrazyflie, name: str, value: float) -> None:
    before = ring_color(cf.params)
    cf.params[name] = value
    cf.event("param", name=name, value=value)
    after = ring_color(cf.params)
    if after != before:
        cf.ring_history.append((cf.t_s, after))
        cf.event("ring", color=after)


def _entry(cf: SimCrazyflie, ident: int) -> TocEntry | None:
    if not 0 <= ident < len(cf.param_toc.entries):
        return None
    return cf.param_toc.entries[ident]


def _value_bytes(cf: SimCrazyflie, e: TocEntry) -> bytes:
    fmt = PARAM_TYPES[e.type_id]
    v = cf.params[e.full_name]
    return struct.pack(fmt, v if fmt in ("<f", "<d") else int(v))


def _read(cf: SimCrazyflie, d: bytes) -> list[crtp.Packet]:
    e = _entry(cf, struct.unpack_from("<H", d, 0)[0])
    if e is None:
        return [crtp.Packet(crtp.PORT_PARAM, 1, d[:2] + bytes([errno.ENOENT]))]
    return [crtp.Packet(crtp.PORT_PARAM, 1, d[:2] + b"\0" + _value_bytes(cf, e))]


def _write(cf: SimCrazyflie, d: bytes) -> list[crtp.Packet]:
    e = _entry(cf, struct.unpack_from("<H", d, 0)[0])
    if e is None:
        return []
    if not e.read_only:
        (v,) = struct.unpack(PARAM_TYPES[e.type_id], d[2:])
        set_param(cf, e.full_name, float(v))
    return [crtp.Packet(crtp.PORT_PARAM, 2, d[:2] + _value_bytes(cf, e))]


def _set_by_name(cf: SimCrazyflie, d: bytes) -> list[crtp.Packet]:
    """Misc command 0: group\\0name\\0, type, value; answered with command 1, id and value."""
    parts = d[1:].split(b"\0", 2)
    name = f"{parts[0].decode()}.{parts[1].decode()}"
    rest = parts[2]
    ident = cf.param_toc.ids.get(name)
    if ident is None or cf.param_toc.entries[ident].read_only:
        head = d[: len(d) - len(rest)]
        return [crtp.Packet(crtp.PORT_PARAM, 3, head + bytes([errno.ENOENT]))]
    (v,) = struct.unpack(PARAM_TYPES[rest[0]], rest[1:])
    set_param(cf, name, float(v))
    e = cf.param_toc.entries[ident]
    body = bytes([1]) + struct.pack("<H", ident) + _value_bytes(cf, e)
    return [crtp.Packet(crtp.PORT_PARAM, 3, body)]


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    d = pk.data
    if pk.channel == 0:
        return toc_reply(cf.param_toc, crtp.PORT_PARAM, d)
    if pk.channel == 1:
        return _read(cf, d)
    if pk.channel == 2:
        return _write(cf, d)
    if pk.channel == 3 and d[0] == 0:
        return _set_by_name(cf, d)
    return []
