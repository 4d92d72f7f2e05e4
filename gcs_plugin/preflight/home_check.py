"""Nothing moves unless each vehicle stands where the plan expects it.

Before any upload `dronepaint fly` reads where every connected vehicle reports it is standing
(its first global position) and maps vehicles to plan slots by those positions: the unique
nearest assignment (`scipy.optimize.linear_sum_assignment` on horizontal distance, ENU through
pymap3d around the first plan home). A vehicle farther than `tolerance_m` from its slot's home
refuses the whole flight (`WorldMismatch`, exit 2) with every misplaced vehicle, its nearest slot
and the distance named; so do more vehicles than slots, or fewer unless the slots to leave out
are listed. The mapping and the distances go into `fly_summary.json`.

Horizontal distance only: vehicles stand on the ground, and GPS altitude at rest wanders by
metres without RTK, which says nothing about where the vehicle stands.

Several MAVLink networks (`pair_by_network`): each network's vehicles are matched to that
network's plan slots only (`mission.networks`: a plan gives every vehicle a network); the same
system id on two networks is two vehicles. A plan network no link was given for, unless every
slot of it is skipped, or a network the plan does not have, refuses the flight.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pymap3d
from scipy.optimize import linear_sum_assignment

from gcs_plugin.errors import LinkTimeout, WorldMismatch
from gcs_plugin.links.base import VehicleLink
from mission.model import GeoPoint

#: default --home-tolerance: a vehicle set down on its RTK-surveyed spot is within centimetres;
#: 1 m leaves room for placing it by hand, far below any swarm separation (≥ 1.5 m outdoors).
DEFAULT_HOME_TOLERANCE_M = 1.0


@dataclass(frozen=True)
class SlotAssignment:
    """Which plan slot each vehicle flies: `slots` link name → plan vehicle id, `distance_m`
    link name → horizontal metres between where it stands and that slot's home."""

    slots: dict[str, int]
    distance_m: dict[str, float]
    skipped: tuple[int, ...] = ()
    networks: dict[str, int] | None = None   # link name → its MAVLink network (several)

    def to_json(self) -> dict:
        out = {"slots": dict(self.slots), "skipped": list(self.skipped),
               "distance_m": {k: round(v, 3) for k, v in self.distance_m.items()}}
        if self.networks is not None:
            out["networks"] = dict(self.networks)
        return out


def horizontal_distances_m(standing: Sequence[GeoPoint], homes: Sequence[GeoPoint]) -> np.ndarray:
    """(V, S) horizontal distances, metres, between standing points and homes."""
    ref = homes[0]

    def en(p: GeoPoint) -> tuple[float, float]:
        e, n, _ = pymap3d.geodetic2enu(p.lat_deg, p.lon_deg, p.alt_amsl_m, ref.lat_deg,
                                       ref.lon_deg, ref.alt_amsl_m)
        return float(e), float(n)

    a = np.array([en(p) for p in standing]).reshape(-1, 2)
    b = np.array([en(h) for h in homes]).reshape(-1, 2)
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def assign_slots(standing: Mapping[str, GeoPoint], homes: Mapping[int, GeoPoint],
                 tolerance_m: float = DEFAULT_HOME_TOLERANCE_M,
                 skip: Sequence[int] = ()) -> SlotAssignment:
    """Map vehicles (by where they stand) to plan slots (by their homes); see module doc."""
    skip = tuple(sorted(set(int(s) for s in skip)))
    unknown = [s for s in skip if s not in homes]
    if unknown:
        raise WorldMismatch(f"--skip-slots {unknown}: no such plan (plans: {sorted(homes)})")
    slots = [i for i in sorted(homes) if i not in skip]
    names = list(standing)
    if len(names) > len(slots):
        raise WorldMismatch(f"{len(names)} vehicles answered but the plan has {len(slots)} "
                            f"slot(s) to fly: refusing (which vehicle flies what is unknown)")
    if len(names) < len(slots):
        raise WorldMismatch(f"{len(names)} vehicle(s) answered for {len(slots)} plan slot(s) "
                            f"{slots}: refusing; to fly fewer, name the slots to leave out with "
                            f"--skip-slots")
    d = horizontal_distances_m([standing[n] for n in names], [homes[i] for i in slots])
    rows, cols = linear_sum_assignment(d)
    mapping = {names[r]: slots[c] for r, c in zip(rows, cols, strict=True)}
    dist = {names[r]: float(d[r, c]) for r, c in zip(rows, cols, strict=True)}
    bad = [n for n in names if not dist[n] <= tolerance_m]
    if bad:
        lines = [f"{n} stands {dist[n]:.2f} m from the home of plan vehicle_{mapping[n]} "
                 f"(nearest slot vehicle_{slots[int(np.argmin(d[names.index(n)]))]}: "
                 f"{float(d[names.index(n)].min()):.2f} m)" for n in bad]
        raise WorldMismatch(f"{len(bad)} vehicle(s) not where the plan expects them (tolerance "
                            f"{tolerance_m:g} m; --home-tolerance): " + "; ".join(lines)
                            + ". Nothing was uploaded or armed.")
    return SlotAssignment(mapping, dist, skip)


async def standing_position(link: VehicleLink, timeout_s: float = 30.0) -> GeoPoint:
    """Where the vehicle reports it is: its first position with a finite latitude/longitude."""
    try:
        async with asyncio.timeout(timeout_s):
            async for p in link.positions():
                if p.lat_deg is not None and math.isfinite(p.lat_deg) and \
                        p.lon_deg is not None and math.isfinite(p.lon_deg):
                    alt = p.alt_amsl_m if p.alt_amsl_m is not None else math.nan
                    return GeoPoint(float(p.lat_deg), float(p.lon_deg), float(alt))
    except TimeoutError:
        pass
    raise LinkTimeout(link.name, "where it stands (position)", timeout_s)


async def pair_by_position(links: Sequence[VehicleLink], plans: Mapping[int, object], *,
                           tolerance_m: float = DEFAULT_HOME_TOLERANCE_M,
                           skip: Sequence[int] = (), connect_timeout_s: float = 30.0,
                           position_timeout_s: float = 30.0
                           ) -> tuple[list[tuple[object, VehicleLink]], SlotAssignment]:
    """Connect every link, read where each stands, and pair it with its plan slot (`plans`:
    plan vehicle id → VehiclePlan with `.home`). A vehicle that does not answer counts as
    missing. On any refusal every link is closed and `WorldMismatch` raised: nothing has been
    uploaded or armed."""
    results = await asyncio.gather(*(link.connect(connect_timeout_s) for link in links),
                                   return_exceptions=True)
    silent = [f"{link.name}: {r}" for link, r in zip(links, results, strict=True)
              if isinstance(r, Exception)]
    up = [link for link, r in zip(links, results, strict=True) if not isinstance(r, Exception)]
    try:
        missing_home = [i for i, p in plans.items() if getattr(p, "home", None) is None]
        if missing_home:
            raise WorldMismatch(f"plans {missing_home} have no planned home position: "
                                f"cannot check where the vehicles stand")
        here = await asyncio.gather(*(standing_position(link, position_timeout_s)
                                      for link in up), return_exceptions=True)
        silent += [f"{link.name}: {r}" for link, r in zip(up, here, strict=True)
                   if isinstance(r, Exception)]
        standing = {link.name: r for link, r in zip(up, here, strict=True)
                    if not isinstance(r, Exception)}
        try:
            assignment = assign_slots(standing, {i: p.home for i, p in plans.items()},
                                      tolerance_m, skip)
        except WorldMismatch as exc:
            if silent:
                raise WorldMismatch(f"{exc} Not answering: {'; '.join(silent)}") from None
            raise
    except BaseException:
        await asyncio.gather(*(link.close() for link in links), return_exceptions=True)
        raise
    by_name = {link.name: link for link in up}
    return [(plans[i], by_name[n]) for n, i in assignment.slots.items()], assignment


async def pair_by_network(links_by_network: Mapping[int, Sequence[VehicleLink]],
                          plans: Mapping[int, object], *, skip: Sequence[int] = (), **kw
                          ) -> tuple[list[tuple[object, VehicleLink]], SlotAssignment]:
    """`pair_by_position` in each network, on that network's plan slots (`plans`: plan vehicle
    id → VehiclePlan with `.home` and `.network`); see the module docstring. Any refusal
    closes every link and raises one `WorldMismatch` naming each network's problem."""
    every = [link for links in links_by_network.values() for link in links]
    wanted = {getattr(p, "network", 0) for p in plans.values()}
    skip = set(int(s) for s in skip)
    problems = [f"--skip-slots {sorted(skip - set(plans))}: no such plan (plans: "
                f"{min(plans)}..{max(plans)})"] if skip - set(plans) else []
    problems += [f"network {n}: the plan has no vehicle on it" for n in links_by_network
                 if n not in wanted]
    problems += [f"network {n}: the plan's vehicles {sorted(_ids_on(plans, n))[:5]}… have "
                 f"no link (give --network {n}=PORTS, or --skip-slots them)"
                 for n in sorted(wanted - set(links_by_network))
                 if not _ids_on(plans, n) <= skip]
    results: list = []
    if not problems:
        results = await asyncio.gather(*(
            pair_by_position(links, {i: plans[i] for i in _ids_on(plans, n)},
                             skip=sorted(skip & _ids_on(plans, n)), **kw)
            for n, links in links_by_network.items()), return_exceptions=True)
        for n, r in zip(links_by_network, results, strict=True):
            if isinstance(r, BaseException):
                if not isinstance(r, WorldMismatch):
                    raise r
                problems.append(f"network {n}: {r}" if len(links_by_network) > 1 else str(r))
    if problems:
        await asyncio.gather(*(link.close() for link in every), return_exceptions=True)
        raise WorldMismatch("; ".join(problems))
    pairs = [pair for r in results for pair in r[0]]
    merged = SlotAssignment(
        {k: v for r in results for k, v in r[1].slots.items()},
        {k: v for r in results for k, v in r[1].distance_m.items()},
        tuple(sorted(skip)),
        {link.name: n for n, r in zip(links_by_network, results, strict=True)
         for _, link in r[0]} if len(links_by_network) > 1 else None)
    return pairs, merged


def _ids_on(plans: Mapping[int, object], network: int) -> set[int]:
    return {i for i, p in plans.items() if getattr(p, "network", 0) == network}
