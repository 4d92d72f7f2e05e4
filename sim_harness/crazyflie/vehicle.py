"""One simulated Crazyflie: its state, the CRTP services cflib talks to, a point-mass body.

Synchronous and clock-free: `handle(packet)` answers one incoming CRTP packet (at the vehicle's
time `t_s`), `step(dt_s)` advances physics and returns due log packets. The UDP server
(server.py) drives both.

This module holds the state and the physics step; each CRTP port's service is a module of
`services/` (port/channel as in the firmware):
- link control (15, `linkctrl`): echo, source. platform (13, `platform`): protocol version 12,
  legacy arming / crash recovery.
- supervisor (9, `supervisor`): state bitfield, arm, crash recovery, emergency stop, watchdog.
- parameters (2, `param`): TOC v1/v2, read, write, set by name; the LED ring (ring.py) shows
  what its parameters say.
- logging (5, `log`): TOC v1/v2, log blocks (v1 and v2 ids), data with a millisecond timestamp.
- memory (4, `mem`): one trajectory memory (type 0x12, 4096 bytes).
- high-level commander (8, `hl_commander`): group mask, takeoff/land, stop, go_to, define and
  start poly4d trajectories.
- localization (6, `localization`): external position and pose, legacy emergency stop.
- commander (3) and generic commander (7) (`commander`): zero-thrust and stop setpoints stop
  the motors (cflib sends one when it closes the link), position setpoints hold a point.
High-level commands that need flight (go_to, trajectories) are ignored on the ground; every
accepted or ignored command is recorded in `events`.
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.body import Battery, PointMassBody
from sim_harness.crazyflie.planner import Hover, PiecewisePoly, Smooth
from sim_harness.crazyflie.ring import ring_color
from sim_harness.crazyflie.services import (
    commander,
    hl_commander,
    linkctrl,
    localization,
    log,
    mem,
    param,
    platform,
    supervisor,
)
from sim_harness.crazyflie.toc import LOGS, PARAMS, Toc

Handler = Callable[["SimCrazyflie", crtp.Packet], list[crtp.Packet]]

HANDLERS: dict[int, Handler] = {
    crtp.PORT_LINKCTRL: linkctrl.handle,
    crtp.PORT_PLATFORM: platform.handle,
    crtp.PORT_PARAM: param.handle,
    crtp.PORT_LOGGING: log.handle,
    crtp.PORT_MEM: mem.handle,
    crtp.PORT_SETPOINT_HL: hl_commander.handle,
    crtp.PORT_LOCALIZATION: localization.handle,
    crtp.PORT_COMMANDER: commander.handle_legacy,
    crtp.PORT_COMMANDER_GENERIC: commander.handle_generic,
    crtp.PORT_SUPERVISOR: supervisor.handle,
}


@dataclass(frozen=True)
class SimEvent:
    """Something the drone did: kind e.g. "takeoff", "land", "start_trajectory", "ring",
    "emergency_stop", "ignored"; `detail` holds values."""

    t_s: float
    kind: str
    detail: dict = field(default_factory=dict)


class SimCrazyflie:
    """The drone's state, which the services in `services/` read and change: the body and
    battery, parameters and TOCs, log blocks, trajectory memory and definitions, the
    high-level commander's plan, motor/arming/lock flags, and the recorded events, LED ring
    colours, external poses and track."""

    def __init__(
        self,
        name: str,
        *,
        start_pos_m=(0.0, 0.0, 0.0),
        rng: np.random.Generator | None = None,
        gust_std_m_s2: float = 0.0,
        battery_frac: float = 1.0,
    ) -> None:
        self.name = name
        self.t_s = 0.0
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.body = PointMassBody(start_pos_m, gust_std_m_s2=gust_std_m_s2, rng=self.rng)
        self.battery = Battery(charge_frac=battery_frac)
        self.param_toc = Toc(tuple(e for e, _ in PARAMS), param=True)
        self.log_toc = Toc(LOGS, param=False)
        self.params: dict[str, float] = {e.full_name: v for e, v in PARAMS}
        self.memory = bytearray(mem.TRAJ_MEMORY_BYTES)
        self.group_mask = 0
        self.motors_on = False
        self.locked = False  # emergency stop: stays down until "reboot"
        self.armed = False
        self.plan: Hover | Smooth | PiecewisePoly | None = None
        self.landing = False  # the plan is a landing: motors off once down
        self.trajectories: dict[int, hl_commander.TrajDef] = {}
        self.log_blocks: dict[int, log.LogBlock] = {}
        self.events: list[SimEvent] = []
        self.extpose_times_s: list[float] = []
        self.last_extpose: tuple[float, ...] | None = None
        self.watchdog_s: float | None = None  # emergency stop at this time unless renewed
        self.ring_history: list[tuple[float, tuple[int, int, int] | None]] = [(0.0, None)]
        # (t_s, x, y, z) true position at every step while the motors run
        self.track: deque[tuple[float, float, float, float]] = deque(maxlen=200_000)

    # ----- state -----
    @property
    def pos_m(self) -> np.ndarray:
        return self.body.pos_m.copy()

    @property
    def vel_m_s(self) -> np.ndarray:
        return self.body.vel_m_s.copy()

    @property
    def flying(self) -> bool:
        return self.motors_on and self.body.pos_m[2] > 0.02

    def ring_color(self) -> tuple[int, int, int] | None:
        """The colour the LED ring shows, None when dark."""
        return ring_color(self.params)

    def supervisor_bits(self) -> int:
        """The supervisor's state bitfield (auto-armed, as a Crazyflie 2.1 by default)."""
        return supervisor.supervisor_bits(self)

    def event(self, kind: str, **detail) -> None:
        """Record what the drone did now."""
        self.events.append(SimEvent(self.t_s, kind, detail))

    def emergency_stop(self, why: str) -> None:
        """Motors off at once, locked until a crash recovery."""
        self.motors_on = False
        self.plan = None
        self.landing = False
        self.locked = True
        self.watchdog_s = None
        self.event("emergency_stop", reason=why)

    # ----- driving -----
    def handle(self, pk: crtp.Packet) -> list[crtp.Packet]:
        h = HANDLERS.get(pk.port)
        if h is None or (not pk.data and pk.port != crtp.PORT_LINKCTRL):
            return []
        try:
            return h(self, pk) or []
        except (struct.error, IndexError, ValueError) as exc:
            self.event("bad_packet", port=pk.port, channel=pk.channel, error=str(exc))
            return []

    def step(self, dt_s: float) -> list[crtp.Packet]:
        self.t_s += dt_s
        sp = None
        if self.motors_on and self.plan is not None:
            sp = self.plan.at(self.t_s)
        self.body.step(dt_s, self.motors_on, sp)
        if self.motors_on:
            self.track.append((self.t_s, *map(float, self.body.pos_m)))
        plan_done = self.plan is not None and self.plan.finished(self.t_s)
        if self.landing and plan_done and self.body.pos_m[2] < 0.05:
            self.landing = False
            self.motors_on = False
            self.plan = None
            self.event("landed")
        if self.watchdog_s is not None and self.t_s > self.watchdog_s:
            self.emergency_stop("watchdog")
        self.battery.step(dt_s, self.flying)
        return log.due_logs(self)
