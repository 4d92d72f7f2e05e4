"""A fleet of simulated PX4 vehicles on one asyncio event loop.

`Fleet` is the in-process API (tests, demo, `dronepaint sim`)::

    async with Fleet(3, ports="free", speedup=5) as fleet:
        ...  # MAVSDK connects to fleet.client_url(i) == udpin://127.0.0.1:<fleet.ports[i]>

Vehicle i (0-based) has system id i + 1 and sends to 127.0.0.1:ports[i] (default
`base_port + i`, base_port 14540 as PX4 SITL) and, if `gcs_port` is given, also to
127.0.0.1:gcs_port. It sends from an ephemeral local port, or from `vehicle_ports[i]` if given
(PX4 SITL binds 14580 + i), so that a client may also talk first (`udpout://`).
Homes lie on a square grid, `spacing_m` apart, east then north of `origin`
(lat, lon, alt AMSL; default PX4's 47.397742, 8.545594, 488 m), unless `homes` gives each
vehicle its own (e.g. the plannedHomePosition of each plan, `dronepaint sim --plan`);
`system_ids` replaces the default ids 1..N (e.g. the plans' vehicle ids).

Time. One task steps every vehicle with a fixed physics step `dt_s` (default 1/100 s: PX4's
position loop runs at 50-100 Hz, and the autopilot sub-steps itself) on a shared virtual clock
that runs `speedup` times wall time (`math.inf`: as fast as the CPU allows, yielding to the loop
between batches). After each step the endpoint emits the messages that fell due, so a 100 Hz
telemetry request is met exactly and a faster one at most once per step. There is no thread
per vehicle: datagrams arrive through asyncio DatagramProtocols and are handled in the loop
between steps. MAVSDK's asyncio binding runs its blocking calls in executor
threads or native callbacks, so a test can run MAVSDK and the fleet in the same loop.

With speedup K a ground station's 1 Hz heartbeat reaches the vehicle every K s of vehicle time.
The data-link-loss failsafe (COM_DL_LOSS_T, vehicle time) would then fire once K exceeds
COM_DL_LOSS_T / 1 s; `Fleet` therefore raises COM_DL_LOSS_T to at least 3·K s (at most 300)
unless the caller sets it in `params`.

Faults (see sim_harness.faults) apply per vehicle: link faults in the transport, GPS loss,
battery drops and an unknown charge at their vehicle times through the autopilot, mission
rejection in the mission protocol. `fleet.vehicles[i].set_faults(VehicleFaults(...))` changes
them while running.
Flight logs go to `log_dir/vehicle_<id>.csv` (flushed on stop), with the GNSS receiver's
record beside them (`sim_harness.gnss_log`: the RTCM bytes received, the fix and its error).

GNSS: `gnss="rtk-fixed"` (default) gives every vehicle an RTK-fixed receiver with no added
error, the level the sim is calibrated for; `gnss="corrections"` a receiver that starts at a
3-D fix with metre-level wandering error and needs RTCM3 corrections over MAVLink
(GPS_RTCM_DATA) to reach RTK float, then fixed (`sim_harness.gnss`); fault
`corrections_lost=T` cuts them off.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from sim_harness.errors import SimConfigError
from sim_harness.faults import VehicleFaults, faults_for, parse_fault_spec
from sim_harness.geodesy import ned2geodetic
from sim_harness.ports import free_udp_ports
from sim_harness.sim_vehicle import SimVehicle, VehicleSettings, build_vehicle
from sim_harness.transport import open_vehicle_transport

__all__ = ["DEFAULT_ORIGIN", "Fleet", "SimVehicle", "grid_homes"]

DEFAULT_ORIGIN = (47.397742, 8.545594, 488.0)
DEFAULT_BASE_PORT = 14540


def grid_homes(
    n: int, origin: tuple[float, float, float], spacing_m: float
) -> list[tuple[float, float, float]]:
    """Homes of n vehicles on a square grid (columns east, rows north), as (lat, lon, alt AMSL)."""
    if n < 1:
        raise SimConfigError(f"fleet needs at least one vehicle, got {n}")
    if not spacing_m > 0:
        raise SimConfigError(f"home spacing must be > 0 m, got {spacing_m}")
    cols = math.ceil(math.sqrt(n))
    return [
        ned2geodetic((i // cols) * spacing_m, (i % cols) * spacing_m, 0.0, *origin)
        for i in range(n)
    ]


def _check_clock(speedup: float, dt_s: float) -> None:
    if not (speedup > 0):
        raise SimConfigError(
            f"speedup must be > 0 (math.inf: as fast as possible), got {speedup}"
        )
    if not (0 < dt_s <= 0.05):
        raise SimConfigError(f"physics step dt_s must be in (0, 0.05] s, got {dt_s}")


def _requested_ports(ports: list[int] | str | None, n: int, host: str) -> list[int] | None:
    """The client ports asked for ('free': free ones now), or None for the default."""
    if ports == "free":
        ports = free_udp_ports(max(n, 0), host)
    elif isinstance(ports, str):
        raise SimConfigError(f"ports must be a list of ints or 'free', got {ports!r}")
    if ports is not None and len(ports) != n:
        raise SimConfigError(f"{len(ports)} ports given for {n} vehicles")
    return ports


def _fleet_homes(homes: Sequence[tuple[float, float, float]] | None, n: int,
                 origin: tuple[float, float, float], spacing_m: float
                 ) -> list[tuple[float, ...]]:
    if homes is None:
        return grid_homes(n, origin, spacing_m)
    if len(homes) != n:
        raise SimConfigError(f"{len(homes)} homes given for {n} vehicles")
    return [tuple(float(c) for c in h) for h in homes]


def _fleet_system_ids(system_ids: Sequence[int] | None, n: int) -> list[int]:
    ids = list(system_ids) if system_ids is not None else list(range(1, n + 1))
    if len(ids) != n or len(set(ids)) != n or any(not 1 <= int(i) <= 250 for i in ids):
        raise SimConfigError(f"system ids {ids}: need {n} distinct ids in 1..250")
    return [int(i) for i in ids]


def _fleet_params(params: dict[str, float] | None, speedup: float) -> dict[str, float]:
    """The caller's parameters, COM_DL_LOSS_T raised for the speedup (module docstring)."""
    base_params = dict(params or {})
    if "COM_DL_LOSS_T" not in base_params and math.isfinite(speedup):
        base_params["COM_DL_LOSS_T"] = float(min(300, max(10, math.ceil(3 * speedup))))
    return base_params


class Fleet:
    """N simulated PX4 vehicles sharing one virtual clock and one event loop (module docstring)."""

    def __init__(
        self,
        n_vehicles: int,
        *,
        origin: tuple[float, float, float] = DEFAULT_ORIGIN,
        spacing_m: float = 5.0,
        base_port: int = DEFAULT_BASE_PORT,
        ports: list[int] | str | None = None,
        vehicle_ports: list[int] | None = None,
        gcs_port: int | None = None,
        host: str = "127.0.0.1",
        speedup: float = 1.0,
        dt_s: float = 1.0 / 100.0,
        dynamics: str | Sequence[str] = "pointmass",
        faults: str | dict[int | str, VehicleFaults] | None = None,
        log_dir: Path | str | None = None,
        log_period_s: float = 0.05,
        telemetry_hz: float = 10.0,
        params: dict[str, float] | None = None,
        seed: int = 0,
        homes: Sequence[tuple[float, float, float]] | None = None,
        system_ids: Sequence[int] | None = None,
        accept_servo: bool = False,
        gnss: str = "rtk-fixed",
        gps_noise_m: float = 0.0,
        wall_clock_s: Callable[[], float] = time.monotonic,
        unix_time_s: Callable[[], float] = time.time,
    ) -> None:
        _check_clock(speedup, dt_s)
        requested = _requested_ports(ports, n_vehicles, host)
        self.homes = _fleet_homes(homes, n_vehicles, origin, spacing_m)
        self.system_ids = _fleet_system_ids(system_ids, n_vehicles)
        self._setup_ports(requested, base_port, vehicle_ports, gcs_port, host)
        self.speedup = float(speedup)
        self.dt_s = float(dt_s)
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self._wall = wall_clock_s
        spec = self._fault_spec(faults)
        base_params = _fleet_params(params, self.speedup)
        dyn_names = [dynamics] * n_vehicles if isinstance(dynamics, str) else list(dynamics)
        if len(dyn_names) != n_vehicles:
            raise SimConfigError(f"{len(dyn_names)} dynamics names for {n_vehicles} vehicles")
        seeds = np.random.SeedSequence(seed).spawn(3 * n_vehicles)
        self._unix0 = unix_time_s()
        settings = VehicleSettings(base_params, accept_servo, gps_noise_m, gnss, telemetry_hz,
                                   self.log_dir, log_period_s, wall_clock_s, unix_time_s,
                                   self._unix0)
        self.vehicles: list[SimVehicle] = [
            build_vehicle(i, self.system_ids[i], home, port, dyn_names[i],
                          faults_for(spec, self.system_ids[i]),
                          (seeds[2 * i], seeds[2 * i + 1], seeds[2 * n_vehicles + i]), settings)
            for i, (home, port) in enumerate(zip(self.homes, self.ports, strict=True))
        ]
        self._task: asyncio.Task | None = None
        self.steps = 0
        self.wall_elapsed_s = 0.0
        self.loop_lag_max_s = 0.0

    def _setup_ports(self, requested: list[int] | None, base_port: int,
                     vehicle_ports: list[int] | None, gcs_port: int | None, host: str) -> None:
        """Client ports (default base_port + i), the vehicles' own ports, the GCS port, host."""
        n = len(self.system_ids)
        ports = requested if requested is not None else [base_port + i for i in range(n)]
        self.ports = list(ports)
        if any(not 0 < p < 65536 for p in self.ports):
            raise SimConfigError(f"UDP ports must be in 1..65535, got {self.ports}")
        if vehicle_ports is not None and len(vehicle_ports) != n:
            raise SimConfigError(f"{len(vehicle_ports)} vehicle ports for {n} vehicles")
        self.vehicle_ports = list(vehicle_ports) if vehicle_ports is not None else None
        self.gcs_port = gcs_port
        self.host = host

    def _fault_spec(self, faults: str | dict[int | str, VehicleFaults] | None
                    ) -> dict[int | str, VehicleFaults]:
        """The fault spec by system id ('*': every vehicle); names only this fleet's ids."""
        spec = parse_fault_spec(faults) if isinstance(faults, str) else dict(faults or {})
        unknown = [k for k in spec if k != "*" and int(k) not in self.system_ids]
        if unknown:
            raise SimConfigError(f"fault spec names vehicles {unknown}, fleet has system ids "
                                 f"{self.system_ids}")
        return spec

    # --- properties ---------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Vehicle (virtual) time since start, seconds."""
        return self.vehicles[0].autopilot.t_s

    def client_url(self, index: int) -> str:
        """MAVSDK connection URL for vehicle `index` (0-based)."""
        return f"udpin://{self.host}:{self.ports[index]}"

    def real_time_factor(self) -> float:
        """Vehicle seconds simulated per wall second since start."""
        return self.t_s / self.wall_elapsed_s if self.wall_elapsed_s > 0 else 0.0

    # --- lifetime -----------------------------------------------------------------------
    async def start(self) -> None:
        if self._task is not None:
            raise SimConfigError("fleet already started")
        for v in self.vehicles:
            targets = [(self.host, v.port)]
            if self.gcs_port is not None and self.gcs_port != v.port:
                targets.append((self.host, self.gcs_port))
            bind = (self.host, self.vehicle_ports[v.index] if self.vehicle_ports else 0)
            try:
                v.transport = await open_vehicle_transport(
                    targets, self._receiver(v), lambda ap=v.autopilot: ap.t_s, v.link_filter,
                    bind=bind,
                )
            except OSError as exc:
                await self.stop()
                raise SimConfigError(
                    f"vehicle {v.system_id}: cannot open UDP socket on {bind[0]}:{bind[1]}: {exc}"
                ) from exc
        self._task = asyncio.get_running_loop().create_task(self._run(), name="sim-fleet")

    @staticmethod
    def _receiver(v: SimVehicle) -> Callable[[bytes, tuple[str, int]], None]:
        def on_datagram(data: bytes, addr: tuple[str, int]) -> None:
            v.endpoint.receive(data)

        return on_datagram

    async def stop(self) -> None:
        """Stop stepping, close sockets, flush and close the flight logs."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
        for v in self.vehicles:
            if v.transport is not None:
                v.transport.close()
                v.transport = None
            if v.log is not None:
                v.log.sample(v.autopilot, force=True)  # the state at shutdown
                v.log.close()
            if v.gnss_log is not None:
                v.gnss_log.close()
                v.gnss_log = None

    async def __aenter__(self) -> Fleet:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # --- stepping -----------------------------------------------------------------------
    def step_once(self) -> None:
        """Advance every vehicle by one physics step and emit its messages."""
        dt = self.dt_s
        for v in self.vehicles:
            v.apply_timed_faults()
            events = v.autopilot.step(dt)
            v.endpoint.after_step(events)
            if v.log is not None:
                v.log.sample(v.autopilot)
            if v.gnss_log is not None:
                v.gnss_log.sample(v.autopilot.t_s)
        self.steps += 1

    async def _run(self) -> None:
        wall0 = self._wall()
        t0 = self.t_s
        max_batch = 50  # steps between two looks at the network, at most
        while True:
            now = self._wall()
            self.wall_elapsed_s = now - wall0
            if math.isinf(self.speedup):
                for _ in range(max_batch):
                    self.step_once()
                await asyncio.sleep(0)
                continue
            target_t = t0 + (now - wall0) * self.speedup
            n = 0
            while self.t_s + self.dt_s <= target_t + 1e-9 and n < max_batch:
                self.step_once()
                n += 1
            behind_s = (target_t - self.t_s) / self.speedup
            self.loop_lag_max_s = max(self.loop_lag_max_s, behind_s)
            if n == max_batch:
                await asyncio.sleep(0)
                continue
            next_t = self.t_s + self.dt_s
            wait_s = (next_t - t0) / self.speedup - (self._wall() - wall0)
            await asyncio.sleep(max(wait_s, 0.0005))

    async def run_until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Wait (wall time) until `predicate()` holds, checking after each batch of steps."""
        deadline = self._wall() + timeout_s
        while not predicate():
            task = self._task
            if task is not None and task.done() and not task.cancelled() and task.exception():
                raise task.exception()  # the stepping task died: say why, do not wait on
            if self._wall() > deadline:
                return False
            await asyncio.sleep(0.01)
        return True
