"""Logging (port 5): TOC v1/v2 (channel 0), log block control (channel 1) and the data the
blocks stream (channel 2).

Control commands: create (0; 6 with 16-bit variable ids), append (1; 7), delete (2), start (3,
period in 10 ms units), stop (4), reset (5); answered with command, block id and an errno. As the
firmware: at most 16 blocks of at most 26 payload bytes each. A started block sends its variables
every period, stamped with the simulated time in milliseconds (24 bits).
"""

from __future__ import annotations

import errno
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.services.supervisor import supervisor_bits
from sim_harness.crazyflie.toc import LOG_TYPES, toc_reply

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie

LOG_MAX_BLOCKS = 16
LOG_MAX_PAYLOAD = 26


@dataclass
class LogBlock:
    items: list[tuple[int, int]]  # (log var id, fetch type id)
    period_s: float = 0.0
    started: bool = False
    next_s: float = 0.0


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    d = pk.data
    if pk.channel == 0:
        return toc_reply(cf.log_toc, crtp.PORT_LOGGING, d)
    if pk.channel != 1:
        return []
    cmd = d[0]
    if cmd == 5:  # reset
        cf.log_blocks.clear()
        return _reply(cmd, 0, 0)
    block_id = d[1]
    if cmd in (0, 1, 6, 7):
        return _reply(cmd, block_id, _create_or_append(cf, cmd, d))
    return _reply(cmd, block_id, _control(cf, cmd, d))


def _reply(cmd: int, block_id: int, status: int) -> list[crtp.Packet]:
    return [crtp.Packet(crtp.PORT_LOGGING, 1, bytes([cmd, block_id, status]))]


def _create_or_append(cf: SimCrazyflie, cmd: int, d: bytes) -> int:
    """Create (0, 6) or append to (1, 7) a block, v1 (8-bit ids) or v2 (16-bit ids): errno."""
    block_id, blocks = d[1], cf.log_blocks
    append = cmd in (1, 7)
    if not append and block_id in blocks:
        return errno.EEXIST
    if not append and len(blocks) >= LOG_MAX_BLOCKS:
        return errno.ENOMEM
    if append and block_id not in blocks:
        return errno.ENOENT
    items = _items(cf, d, v2=cmd in (6, 7))
    if items is None:
        return errno.ENOENT
    old = blocks[block_id].items if append else []
    size = sum(struct.calcsize(LOG_TYPES[f]) for _, f in old + items)
    if size > LOG_MAX_PAYLOAD:
        return errno.E2BIG
    if append:
        blocks[block_id].items.extend(items)
    else:
        blocks[block_id] = LogBlock(items=items)
    return 0


def _items(cf: SimCrazyflie, d: bytes, *, v2: bool) -> list[tuple[int, int]] | None:
    """The (variable id, fetch type) items after the block id; None if one is unknown."""
    items, i, step = [], 2, 3 if v2 else 2
    while i + step <= len(d):
        fetch = d[i] & 0x0F
        ident = struct.unpack_from("<H", d, i + 1)[0] if v2 else d[i + 1]
        if not 0 <= ident < len(cf.log_toc.entries) or fetch not in LOG_TYPES:
            return None
        items.append((ident, fetch))
        i += step
    return items


def _control(cf: SimCrazyflie, cmd: int, d: bytes) -> int:
    """Delete (2), start (3, period in 10 ms) or stop (4) a block: errno."""
    block_id = d[1]
    block = cf.log_blocks.get(block_id)
    if cmd == 2:
        cf.log_blocks.pop(block_id, None)
        return 0 if block else errno.ENOENT
    if block is None:
        return errno.ENOENT
    if cmd == 3:
        block.period_s = max(d[2], 1) * 0.01
        block.started = True
        block.next_s = cf.t_s
        return 0
    if cmd == 4:
        block.started = False
        return 0
    return errno.ENOEXEC


def log_value(cf: SimCrazyflie, ident: int) -> float:
    """The current value of log variable `ident`."""
    name = cf.log_toc.entries[ident].full_name
    p, v = cf.body.pos_m, cf.body.vel_m_s
    values = {
        "stateEstimate.x": p[0], "stateEstimate.y": p[1], "stateEstimate.z": p[2],
        "stateEstimate.vx": v[0], "stateEstimate.vy": v[1], "stateEstimate.vz": v[2],
        "stateEstimate.yaw": np.degrees(cf.body.yaw_rad),
        "pm.vbat": cf.battery.voltage_v, "pm.batteryLevel": cf.battery.level_percent,
        "pm.state": 3 if cf.battery.voltage_v < cf.params["pm.lowVoltage"] else 0,
    }  # fmt: skip
    if name == "supervisor.info":
        return supervisor_bits(cf)
    return float(values[name])


def due_logs(cf: SimCrazyflie) -> list[crtp.Packet]:
    """The data packets of the started blocks whose period has come at `cf.t_s`."""
    out = []
    ts = int(cf.t_s * 1000) & 0xFFFFFF
    for block_id, b in cf.log_blocks.items():
        if not b.started or cf.t_s + 1e-9 < b.next_s:
            continue
        b.next_s += b.period_s
        if b.next_s < cf.t_s:
            b.next_s = cf.t_s + b.period_s
        payload = bytes([block_id]) + struct.pack("<I", ts)[:3]
        for ident, fetch in b.items:
            fmt = LOG_TYPES[fetch]
            v = log_value(cf, ident)
            payload += struct.pack(fmt, v if fmt in ("<f", "<e") else round(v))
        out.append(crtp.Packet(crtp.PORT_LOGGING, 2, payload))
    return out
