"""One vehicle of a `sim_harness.fleet.Fleet`: its parts, how they are built, its timed faults.

`SimVehicle` holds the autopilot, MAVLink endpoint, transport, link fault filter and logs of one
simulated vehicle and applies its faults at their vehicle times; `build_vehicle` wires them up
with the settings every vehicle of a fleet shares (`VehicleSettings`). The fleet owns the clock,
the ports and the stepping.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sim_harness.autopilot import Autopilot
from sim_harness.faults import LinkFaultFilter, VehicleFaults
from sim_harness.flight_log import FlightLog
from sim_harness.gnss import GnssReceiver
from sim_harness.gnss_log import GnssLog
from sim_harness.mavlink_endpoint import VehicleEndpoint
from sim_harness.transport import VehicleTransport

__all__ = ["SimVehicle", "VehicleSettings", "build_vehicle"]


@dataclass
class SimVehicle:
    """One vehicle of the fleet: its autopilot, MAVLink endpoint, transport, faults and log."""

    index: int
    system_id: int
    port: int
    autopilot: Any
    endpoint: VehicleEndpoint
    faults: VehicleFaults
    link_filter: LinkFaultFilter | None = None
    transport: VehicleTransport | None = None
    log: FlightLog | None = None
    gnss_log: GnssLog | None = None
    _gps_lost: bool = False
    _battery_done: bool = False
    _battery_unknown: bool = False

    def set_faults(self, faults: VehicleFaults) -> None:
        """Replace this vehicle's faults while it runs (times stay vehicle times since start).

        Link faults apply to the next datagram; a GPS loss that the new faults no longer
        contain ends (GPS restored), and so does an unknown charge (reported again); a battery
        drop already applied stays applied.
        """
        self.faults = faults
        if self.link_filter is not None:
            self.link_filter.faults = faults
        self.endpoint.missions.reject = faults.reject_mission
        if self._gps_lost and faults.gps_loss_at_s is None:
            self.autopilot.inject_gps_loss(False)
            self._gps_lost = False
        if faults.battery_frac is not None:
            self._battery_done = False
        if self._battery_unknown and faults.battery_unknown_at_s is None:
            self.autopilot.inject_battery_unknown(False)
            self._battery_unknown = False
        gnss = self.autopilot.gnss
        if gnss is not None and faults.corrections_lost_at_s is None:
            gnss.corrections_blocked = False

    def apply_timed_faults(self) -> None:
        t = self.autopilot.t_s
        f = self.faults
        if f.gps_loss_at_s is not None and not self._gps_lost and t >= f.gps_loss_at_s:
            self._gps_lost = True
            self.autopilot.inject_gps_loss(True)
        if f.battery_frac is not None and not self._battery_done and t >= (f.battery_at_s or 0.0):
            self._battery_done = True
            self.autopilot.inject_battery(f.battery_frac)
        if (f.battery_unknown_at_s is not None and not self._battery_unknown
                and t >= f.battery_unknown_at_s):
            self._battery_unknown = True
            self.autopilot.inject_battery_unknown(True)
        gnss = self.autopilot.gnss
        if (gnss is not None and f.corrections_lost_at_s is not None
                and not gnss.corrections_blocked and t >= f.corrections_lost_at_s):
            gnss.corrections_blocked = True


@dataclass(frozen=True)
class VehicleSettings:
    """What every vehicle of one fleet is built with (see `Fleet`'s arguments)."""

    params: dict[str, float]
    accept_servo: bool
    gps_noise_m: float
    gnss: str
    telemetry_hz: float
    log_dir: Path | None
    log_period_s: float
    wall_clock_s: Callable[[], float]
    unix_time_s: Callable[[], float]
    unix_time_at_start_s: float


def build_vehicle(i: int, sysid: int, home: tuple[float, ...], port: int, dynamics: str,
                  vf: VehicleFaults, seeds: tuple, cfg: VehicleSettings) -> SimVehicle:
    """Vehicle i: autopilot, endpoint, link fault filter and (with log_dir) its logs.

    seeds: (autopilot, link faults, GNSS receiver) seed sequences.
    """
    ap = Autopilot(
        system_id=sysid, home_lat_deg=home[0], home_lon_deg=home[1],
        home_alt_amsl_m=home[2], dynamics=dynamics, params=dict(cfg.params),
        rng=np.random.default_rng(seeds[0]), accept_servo=cfg.accept_servo,
        gps_noise_m=cfg.gps_noise_m,
        gnss=GnssReceiver(cfg.gnss, rng=np.random.default_rng(seeds[2])),
    )
    vehicle = SimVehicle(i, sysid, port, ap, None, vf)  # type: ignore[arg-type]
    vehicle.endpoint = VehicleEndpoint(
        ap, _sender(vehicle), system_id=sysid, wall_clock_s=cfg.wall_clock_s,
        unix_time_at_start_s=cfg.unix_time_at_start_s, telemetry_hz=cfg.telemetry_hz,
        reject_mission=vf.reject_mission,
    )
    vehicle.link_filter = LinkFaultFilter(vf, np.random.default_rng(seeds[1]))
    if cfg.log_dir is not None:
        vehicle.log = FlightLog(cfg.log_dir / f"vehicle_{sysid}.csv", cfg.log_period_s)
        vehicle.gnss_log = GnssLog(cfg.log_dir, sysid, ap.gnss, unix_time_s=cfg.unix_time_s)
    return vehicle


def _sender(vehicle: SimVehicle) -> Callable[[bytes], None]:
    def send(data: bytes) -> None:
        if vehicle.transport is not None:
            vehicle.transport.send(data)

    return send
