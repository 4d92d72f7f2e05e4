"""MAVLink addresses of a plan's vehicles: a network and a system id unique within it.

A MAVLink system id is one byte (1..255; PX4 and ground stations keep 255 and the 240s for
themselves), so one MAVLink network — one link: a radio, a UDP port range — holds at most
`MAX_PER_NETWORK` (250) vehicles. A plan of more vehicles spreads them over several networks:
vehicle ids in increasing order fill network 0 with system ids 1..n, then network 1 with 1..n,
and so on (n = `per_network`). Two vehicles with the same system id on different networks are
different vehicles; a ground station tells them apart by the network they talk on.

A plan written before networks existed has no address: its vehicles are network 0 with their
vehicle id as system id (`address_of`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from mission.errors import PlanError

#: system ids a network gives its vehicles: 1..250
MAX_PER_NETWORK = 250
#: networks a plan may use (the 20,000 vehicles `dronepaint plan` takes fit in 80)
MAX_NETWORKS = 256


@dataclass(frozen=True, order=True)
class MavlinkAddress:
    """Where a vehicle is on the ground station's links: `network` (0..255) and `system_id`
    (1..250), unique within the network."""

    network: int
    system_id: int

    def to_json(self) -> dict:
        return {"network": self.network, "system_id": self.system_id}


def check_address(network: object, system_id: object, where: str) -> MavlinkAddress:
    """A MavlinkAddress from file values; PlanError naming `where` when they are not one."""
    for what, v, lo, hi in (("network", network, 0, MAX_NETWORKS - 1),
                            ("system_id", system_id, 1, 255)):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise PlanError(f"{where}: {what} must be an integer in {lo}..{hi}, got {v!r}")
    return MavlinkAddress(int(network), int(system_id))


def assign_addresses(vehicle_ids: Iterable[int], per_network: int = MAX_PER_NETWORK
                     ) -> dict[int, MavlinkAddress]:
    """{vehicle id: address}: in increasing id order, `per_network` vehicles per network with
    system ids 1..per_network (module docstring). A plan of at most `per_network` vehicles is
    all network 0; its system ids are then the vehicle ids when those are 1..255 (as every
    plan before networks), else 1..n."""
    ids = sorted(int(v) for v in vehicle_ids)
    if len(set(ids)) != len(ids):
        raise PlanError(f"vehicle ids must be unique, got {ids[:10]}…")
    if not 1 <= per_network <= MAX_PER_NETWORK:
        raise PlanError(f"vehicles per network must be 1..{MAX_PER_NETWORK}, got {per_network}")
    if -(-len(ids) // per_network) > MAX_NETWORKS:
        raise PlanError(f"{len(ids)} vehicles at {per_network} per network need more than "
                        f"{MAX_NETWORKS} networks")
    if len(ids) <= per_network and all(1 <= v <= 255 for v in ids):
        return {v: MavlinkAddress(0, v) for v in ids}
    return {v: MavlinkAddress(k // per_network, k % per_network + 1) for k, v in enumerate(ids)}


def address_of(vehicle_id: int, network: int | None, system_id: int | None) -> MavlinkAddress:
    """A vehicle's address from its file: the one written there, else (a plan from before
    networks) network 0 and the vehicle id, which must then be a system id."""
    if network is not None and system_id is not None:
        return MavlinkAddress(network, system_id)
    if not 1 <= vehicle_id <= 255:
        raise PlanError(f"vehicle_{vehicle_id}.plan has no MAVLink address (network, system "
                        f"id) and its id is not a system id (1..255): plan it again")
    return MavlinkAddress(0, vehicle_id)


def by_network(addresses: Mapping[int, MavlinkAddress]) -> dict[int, list[int]]:
    """{network: its vehicle ids in system-id order}, networks in increasing order."""
    out: dict[int, list[tuple[int, int]]] = {}
    for vid, a in addresses.items():
        out.setdefault(a.network, []).append((a.system_id, vid))
    nets = {}
    for net in sorted(out):
        pairs = sorted(out[net])
        sids = [s for s, _ in pairs]
        if len(set(sids)) != len(sids):
            dup = sorted({s for s in sids if sids.count(s) > 1})
            raise PlanError(f"network {net}: system ids {dup[:10]} are given to more than one "
                            f"vehicle")
        nets[net] = [v for _, v in pairs]
    return nets


def networks_summary(addresses: Mapping[int, MavlinkAddress]) -> list[dict]:
    """summary.json `networks`: per network its vehicle count, system ids and vehicle ids."""
    out = []
    for net, vids in by_network(addresses).items():
        sids = [addresses[v].system_id for v in vids]
        out.append({"network": net, "vehicles": len(vids), "system_ids": _ranges(sids),
                    "vehicle_ids": _ranges(sorted(vids))})
    return out


def _ranges(values: list[int]) -> str:
    """[1, 2, 3, 7] → "1-3,7"."""
    parts: list[str] = []
    start = prev = None
    for v in values:
        if start is None:
            start = prev = v
        elif v == prev + 1:
            prev = v
        else:
            parts.append(f"{start}-{prev}" if prev != start else f"{start}")
            start = prev = v
    if start is not None:
        parts.append(f"{start}-{prev}" if prev != start else f"{start}")
    return ",".join(parts)
