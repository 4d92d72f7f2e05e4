"""Fault injection for simulated vehicles: the spec, its parser and the seeded link filter.

Spec syntax (CLI `--faults`, or `parse_fault_spec` from Python)::

    SPEC    := ENTRY (";" ENTRY)*
    ENTRY   := TARGET ":" FAULT ("," FAULT)*
    TARGET  := system id (1-based, as in MAVLink) | "*" (every vehicle)
    FAULT   := loss=PCT            drop PCT % of datagrams, each direction, independently
             | latency=DUR         delay every datagram by DUR (wall time: it is the network)
             | outage=T0-T1        no datagram in or out while T0 <= t < T1 (vehicle time, s)
             | gps_loss=T          GPS fix lost from vehicle time T on
             | battery=FRAC@T      battery drops to FRAC (0..1) of capacity at vehicle time T
             | battery_unknown[=T] charge reported as unknown from vehicle time T (default 0) on,
                                   as by an airframe without a calibrated battery monitor:
                                   SYS_STATUS / BATTERY_STATUS battery_remaining -1 and current
                                   -1, voltage still reported; the vehicle still arms
             | silent=T            the vehicle stops answering (sends and hears nothing) from T
             | reject_mission      every mission/fence/rally upload ends in MISSION_ACK DENIED
             | corrections_lost=T  RTK corrections (GPS_RTCM_DATA) no longer reach the GNSS
                                   receiver from T on (e.g. its radio failed): the fix falls
                                   back once they age (sim_harness.gnss)

    DUR     := number with unit "ms" or "s" (bare number: milliseconds)
    T       := seconds of vehicle (virtual) time since the fleet started

Example: ``1:loss=20,latency=50ms;2:outage=10-20;3:gps_loss=30;*:battery=0.2@60;2:silent=40``,
``2:battery_unknown`` (vehicle 2 never reports a charge), ``1:battery_unknown=30``.
Entries for one vehicle merge with the ``*`` entry; a vehicle's own value wins.
Randomness (packet loss) comes from a seeded `numpy.random.Generator` per vehicle.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace

import numpy as np

from sim_harness.errors import SimConfigError

__all__ = [
    "LinkFaultFilter", "VehicleFaults", "faults_for", "format_fault_spec", "parse_fault_spec",
]


@dataclass(frozen=True)
class VehicleFaults:
    """Faults of one vehicle. Times are vehicle (virtual) seconds since the fleet started."""

    loss_pct: float = 0.0
    latency_s: float = 0.0
    outages_s: tuple[tuple[float, float], ...] = ()
    gps_loss_at_s: float | None = None
    battery_frac: float | None = None
    battery_at_s: float | None = None
    battery_unknown_at_s: float | None = None
    silent_at_s: float | None = None
    reject_mission: bool = False
    corrections_lost_at_s: float | None = None   # RTK corrections no longer reach the GNSS

    def merged_over(self, base: VehicleFaults) -> VehicleFaults:
        """This vehicle's own faults on top of `base` (the "*" entry)."""
        default = VehicleFaults()
        kw = {}
        for name in self.__dataclass_fields__:
            mine = getattr(self, name)
            kw[name] = mine if mine != getattr(default, name) else getattr(base, name)
        if self.outages_s and base.outages_s:
            kw["outages_s"] = tuple(sorted(set(self.outages_s) | set(base.outages_s)))
        return VehicleFaults(**kw)


_NUM = r"[0-9]+(?:\.[0-9]*)?"


def _num(text: str, what: str, where: str) -> float:
    if not re.fullmatch(_NUM, text.strip()):
        raise SimConfigError(
            f"fault spec {where}: {what} must be a non-negative number, got {text!r}"
        )
    return float(text)


def _duration_s(text: str, where: str) -> float:
    m = re.fullmatch(rf"\s*({_NUM})\s*(ms|s)?\s*", text)
    if not m:
        raise SimConfigError(
            f"fault spec {where}: latency must look like 50ms or 0.05s, got {text!r}"
        )
    value = float(m.group(1))
    return value if m.group(2) == "s" else value / 1000.0


def _parse_fault(token: str, faults: VehicleFaults, where: str) -> VehicleFaults:
    key, _, value = token.partition("=")
    key = key.strip()
    if key == "reject_mission":
        if value:
            raise SimConfigError(f"fault spec {where}: reject_mission takes no value")
        return replace(faults, reject_mission=True)
    if key == "battery_unknown":
        t = _num(value, "battery_unknown", where) if value else 0.0
        return replace(faults, battery_unknown_at_s=t)
    if not value:
        raise SimConfigError(f"fault spec {where}: {key!r} needs a value (key=value)")
    if key == "loss":
        pct = _num(value.rstrip("%"), "loss", where)
        if pct > 100:
            raise SimConfigError(f"fault spec {where}: loss {pct} % is above 100 %")
        return replace(faults, loss_pct=pct)
    if key == "latency":
        return replace(faults, latency_s=_duration_s(value, where))
    if key == "outage":
        a, sep, b = value.partition("-")
        if not sep:
            raise SimConfigError(f"fault spec {where}: outage must be T0-T1, got {value!r}")
        t0, t1 = _num(a, "outage start", where), _num(b, "outage end", where)
        if t1 <= t0:
            raise SimConfigError(f"fault spec {where}: outage end {t1} is not after start {t0}")
        return replace(faults, outages_s=(*faults.outages_s, (t0, t1)))
    if key == "gps_loss":
        return replace(faults, gps_loss_at_s=_num(value, "gps_loss", where))
    if key == "battery":
        frac_text, at, t_text = value.partition("@")
        frac = _num(frac_text, "battery fraction", where)
        if frac > 1:
            raise SimConfigError(f"fault spec {where}: battery fraction {frac} is above 1")
        t = _num(t_text, "battery time", where) if at else 0.0
        return replace(faults, battery_frac=frac, battery_at_s=t)
    if key == "silent":
        return replace(faults, silent_at_s=_num(value, "silent", where))
    if key == "corrections_lost":
        return replace(faults, corrections_lost_at_s=_num(value, "corrections_lost", where))
    raise SimConfigError(
        f"fault spec {where}: unknown fault {key!r} (known: loss, latency, outage, gps_loss, "
        "battery, battery_unknown, silent, reject_mission, corrections_lost)"
    )


def parse_fault_spec(spec: str) -> dict[int | str, VehicleFaults]:
    """Parse a fault SPEC (see module docstring) into {system id or "*": VehicleFaults}."""
    result: dict[int | str, VehicleFaults] = {}
    if not spec or not spec.strip():
        return result
    for n, entry in enumerate(spec.split(";"), start=1):
        entry = entry.strip()
        if not entry:
            continue
        where = f"entry {n} ({entry!r})"
        target_text, sep, body = entry.partition(":")
        if not sep or not body.strip():
            raise SimConfigError(f"fault spec {where}: expected TARGET:FAULT[,FAULT...]")
        target_text = target_text.strip()
        if target_text == "*":
            target: int | str = "*"
        elif target_text.isdigit() and int(target_text) >= 1:
            target = int(target_text)
        else:
            raise SimConfigError(
                f"fault spec {where}: target must be a system id >= 1 or '*', got {target_text!r}"
            )
        faults = result.get(target, VehicleFaults())
        for token in body.split(","):
            if token.strip():
                faults = _parse_fault(token.strip(), faults, where)
        result[target] = faults
    return result


def _fmt(x: float) -> str:
    """Plain decimal (the parser takes no exponents), up to microsecond/1e-6 resolution."""
    text = f"{float(x):.6f}".rstrip("0").rstrip(".")
    return text or "0"


def format_fault_spec(spec: dict[int | str, VehicleFaults]) -> str:
    """The SPEC text of a parsed spec (inverse of `parse_fault_spec`; "*" first, then by id)."""
    entries = []
    for target in sorted(spec, key=lambda k: (k != "*", k if k != "*" else 0)):
        f, tokens = spec[target], []
        if f.loss_pct:
            tokens.append(f"loss={_fmt(f.loss_pct)}")
        if f.latency_s:
            tokens.append(f"latency={_fmt(f.latency_s)}s")
        tokens += [f"outage={_fmt(a)}-{_fmt(b)}" for a, b in f.outages_s]
        if f.gps_loss_at_s is not None:
            tokens.append(f"gps_loss={_fmt(f.gps_loss_at_s)}")
        if f.battery_frac is not None:
            tokens.append(f"battery={_fmt(f.battery_frac)}@{_fmt(f.battery_at_s or 0.0)}")
        if f.battery_unknown_at_s is not None:
            t = f.battery_unknown_at_s
            tokens.append(f"battery_unknown={_fmt(t)}" if t else "battery_unknown")
        if f.silent_at_s is not None:
            tokens.append(f"silent={_fmt(f.silent_at_s)}")
        if f.reject_mission:
            tokens.append("reject_mission")
        if f.corrections_lost_at_s is not None:
            tokens.append(f"corrections_lost={_fmt(f.corrections_lost_at_s)}")
        if tokens:
            entries.append(f"{target}:{','.join(tokens)}")
    return ";".join(entries)


def faults_for(spec: dict[int | str, VehicleFaults], system_id: int) -> VehicleFaults:
    """The merged faults of vehicle `system_id` under a parsed spec."""
    base = spec.get("*", VehicleFaults())
    own = spec.get(system_id)
    return base if own is None else own.merged_over(base)


@dataclass
class LinkFaultFilter:
    """Decides per datagram whether it passes and how late. Seeded; vehicle time injected.

    `passes(t_s, inbound)` is asked once per datagram with the vehicle time. Inbound (from the
    ground station) and outbound datagrams draw from two independent generators spawned from
    `rng`, so the fate of a ground station's datagrams does not depend on how much telemetry the
    vehicle happened to send in between (the n-th inbound datagram always meets the same draw).
    """

    faults: VehicleFaults
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))

    def __post_init__(self) -> None:
        self._rng_in, self._rng_out = self.rng.spawn(2)

    def link_down(self, t_s: float) -> bool:
        """True while an outage window is open or after the vehicle went silent."""
        f = self.faults
        if f.silent_at_s is not None and t_s >= f.silent_at_s:
            return True
        return any(t0 <= t_s < t1 for t0, t1 in f.outages_s)

    def passes(self, t_s: float, inbound: bool = False) -> bool:
        if self.link_down(t_s):
            return False
        if self.faults.loss_pct > 0.0:
            rng = self._rng_in if inbound else self._rng_out
            return bool(rng.random() * 100.0 >= self.faults.loss_pct)
        return True

    @property
    def latency_s(self) -> float:
        return self.faults.latency_s
