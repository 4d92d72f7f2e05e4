"""Memory (port 4): one trajectory memory (type 0x12, 4096 bytes, id 0): count and info
(channel 0), read (1) and write (2) at an address; out-of-range access answers EIO.
The high-level commander reads the poly4d trajectories it defines from `cf.memory`.
"""

from __future__ import annotations

import errno
import struct
from typing import TYPE_CHECKING

from sim_harness.crazyflie import crtp

if TYPE_CHECKING:
    from sim_harness.crazyflie.vehicle import SimCrazyflie

TRAJ_MEMORY_BYTES = 4096
MEM_TYPE_TRAJ = 0x12


def handle(cf: SimCrazyflie, pk: crtp.Packet) -> list[crtp.Packet]:
    d = pk.data
    if pk.channel == 0:
        return _info(d)
    mem_id, addr = struct.unpack_from("<BI", d, 0)
    if pk.channel == 2:  # write
        chunk = d[5:]
        ok = mem_id == 0 and addr + len(chunk) <= TRAJ_MEMORY_BYTES
        if ok:
            cf.memory[addr : addr + len(chunk)] = chunk
        status = 0 if ok else errno.EIO
        return [crtp.Packet(crtp.PORT_MEM, 2, d[:5] + bytes([status]))]
    if pk.channel == 1:  # read
        n = d[5]
        ok = mem_id == 0 and addr + n <= TRAJ_MEMORY_BYTES
        data = bytes(cf.memory[addr : addr + n]) if ok else b""
        return [crtp.Packet(crtp.PORT_MEM, 1, d[:5] + bytes([0 if ok else errno.EIO]) + data)]
    return []


def _info(d: bytes) -> list[crtp.Packet]:
    """Command 1: the number of memories (1); command 2: memory 0's type and size."""
    if d[0] == 1:
        return [crtp.Packet(crtp.PORT_MEM, 0, bytes([1, 1]))]
    if d[0] == 2 and d[1] == 0:
        info = bytes([2, 0, MEM_TYPE_TRAJ]) + struct.pack("<I", TRAJ_MEMORY_BYTES)
        return [crtp.Packet(crtp.PORT_MEM, 0, info + bytes(8))]
    return []
