"""One simulated Crazyflie: the CRTP services cflib talks to, on top of a point-mass body.

Synchronous and clock-free: `handle(packet, t_s)` answers one incoming CRTP packet, `step(dt_s)`
advances physics and returns due log packets. The UDP server (server.py) drives both.

Services (port/channel as in the firmware):
- link control (15): echo (ch 0, cflib's latency ping), source (ch 1, "Bitcraze Crazyflie").
- platform (13): protocol version 12 (ch 1), legacy arming / crash recovery requests (ch 0).
- supervisor (9): state bitfield (ch 0), arm, crash recovery, emergency stop and its watchdog
  (ch 1): what cflib ≥ 0.1.34 uses at protocol ≥ 12.
- parameters (2): TOC v1/v2 (ch 0), read (ch 1), write (ch 2), set-by-name (ch 3, misc).
- logging (5): TOC v1/v2 (ch 0), create/append (v1 and v2 ids)/delete/start/stop/reset blocks
  (ch 1), data (ch 2) with a 24-bit millisecond timestamp; period in 10 ms units.
- memory (4): one trajectory memory (type 0x12, 4096 bytes): info (ch 0), read (1), write (2).
- high-level commander (8): group mask, takeoff/land (v1 and v2), stop, go_to (v1 and v2),
  define trajectory (poly4d in memory), start trajectory v1 and v2 (relative position, relative
  yaw, reversed, time scale).
- localization (6): external position (ch 0), external pose, legacy emergency stop and its
  watchdog (ch 1, generic).
- commander (3): a legacy setpoint with zero thrust stops the motors (cflib sends one when it
  closes the link — as on the real drone, closing the link in flight drops it); generic
  commander (7): stop and position setpoints.
High-level commands that need flight (go_to, trajectories) are ignored on the ground; every
accepted or ignored command is recorded in `events`.
"""

from __future__ import annotations

import errno
import struct
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.body import Battery, PointMassBody
from sim_harness.crazyflie.planner import Hover, PiecewisePoly, Smooth, in_group, parse_poly4d
from sim_harness.crazyflie.toc import LOG_TYPES, LOGS, PARAM_TYPES, PARAMS, Toc

# CRTP protocol 12: cflib ≥ 0.1.34 then uses the supervisor port for arming and emergency stops
# (and start_trajectory v2, go_to v2), as current firmware does.
PROTOCOL_VERSION = 12
TRAJ_MEMORY_BYTES = 4096
MEM_TYPE_TRAJ = 0x12
LOG_MAX_BLOCKS = 16
LOG_MAX_PAYLOAD = 26
SOLID_EFFECT = 7  # ring.effect value of the solid-colour effect

# supervisor bits (supervisor.info log variable and the supervisor port's state bitfield)
SUP_CAN_BE_ARMED = 1 << 0
SUP_IS_ARMED = 1 << 1
SUP_IS_AUTO_ARMED = 1 << 2
SUP_CAN_FLY = 1 << 3
SUP_IS_FLYING = 1 << 4
SUP_IS_LOCKED = 1 << 6
SUP_HL_CONTROL_ACTIVE = 1 << 8
SUP_HL_TRAJ_FINISHED = 1 << 9
SUPERVISOR_GET_STATE = 0x0C


@dataclass(frozen=True)
class SimEvent:
    """Something the drone did: kind e.g. "takeoff", "land", "start_trajectory", "ring",
    "emergency_stop", "ignored"; `detail` holds values."""

    t_s: float
    kind: str
    detail: dict = field(default_factory=dict)


@dataclass
class _LogBlock:
    items: list[tuple[int, int]]  # (log var id, fetch type id)
    period_s: float = 0.0
    started: bool = False
    next_s: float = 0.0


@dataclass
class _TrajDef:
    kind: int
    offset: int
    n_pieces: int


class SimCrazyflie:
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
        self.memory = bytearray(TRAJ_MEMORY_BYTES)
        self.group_mask = 0
        self.motors_on = False
        self.locked = False  # emergency stop: stays down until "reboot"
        self.armed = False
        self.plan: Hover | Smooth | PiecewisePoly | None = None
        self._landing = False
        self.trajectories: dict[int, _TrajDef] = {}
        self.log_blocks: dict[int, _LogBlock] = {}
        self.events: list[SimEvent] = []
        self.extpose_times_s: list[float] = []
        self.last_extpose: tuple[float, ...] | None = None
        self._watchdog_s: float | None = None
        self.ring_history: list[tuple[float, tuple[int, int, int] | None]] = [(0.0, None)]
        # (t_s, x, y, z) true position at every step while the motors run
        self.track: deque[tuple[float, float, float, float]] = deque(maxlen=200_000)
        self._handlers = {
            crtp.PORT_LINKCTRL: self._linkctrl,
            crtp.PORT_PLATFORM: self._platform,
            crtp.PORT_PARAM: self._param,
            crtp.PORT_LOGGING: self._logging,
            crtp.PORT_MEM: self._mem,
            crtp.PORT_SETPOINT_HL: self._hlc,
            crtp.PORT_LOCALIZATION: self._localization,
            crtp.PORT_COMMANDER: self._commander,
            crtp.PORT_COMMANDER_GENERIC: self._commander_generic,
            crtp.PORT_SUPERVISOR: self._supervisor,
        }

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
        if int(self.params["ring.effect"]) != SOLID_EFFECT:
            return None
        rgb = tuple(int(self.params[f"ring.solid{c}"]) for c in ("Red", "Green", "Blue"))
        return rgb if any(rgb) else None  # type: ignore[return-value]

    def _event(self, kind: str, **detail) -> None:
        self.events.append(SimEvent(self.t_s, kind, detail))

    # ----- driving -----
    def handle(self, pk: crtp.Packet) -> list[crtp.Packet]:
        h = self._handlers.get(pk.port)
        if h is None or (not pk.data and pk.port != crtp.PORT_LINKCTRL):
            return []
        try:
            return h(pk) or []
        except (struct.error, IndexError, ValueError) as exc:
            self._event("bad_packet", port=pk.port, channel=pk.channel, error=str(exc))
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
        if self._landing and plan_done and self.body.pos_m[2] < 0.05:
            self._landing = False
            self.motors_on = False
            self.plan = None
            self._event("landed")
        if self._watchdog_s is not None and self.t_s > self._watchdog_s:
            self._emergency_stop("watchdog")
        self.battery.step(dt_s, self.flying)
        return self._due_logs()

    # ----- link control / platform -----
    def _linkctrl(self, pk):
        if pk.channel == 0:
            return [pk]
        if pk.channel == 1:
            return [crtp.Packet(crtp.PORT_LINKCTRL, 1, b"Bitcraze Crazyflie")]
        return []

    def _platform(self, pk):
        if pk.channel == 1 and pk.data[0] == 0:
            return [crtp.Packet(crtp.PORT_PLATFORM, 1, bytes([0, PROTOCOL_VERSION]))]
        if pk.channel == 1 and pk.data[0] == 1:
            return [crtp.Packet(crtp.PORT_PLATFORM, 1, b"\x01dronepaint-sim")]
        if pk.channel == 0 and pk.data[0] == 1 and len(pk.data) > 1:
            self.armed = bool(pk.data[1])
            self._event("arming", armed=self.armed)
            return [crtp.Packet(crtp.PORT_PLATFORM, 0, bytes([1, int(self.armed)]))]
        if pk.channel == 0 and pk.data[0] == 2:
            self.locked = False
            self._event("crash_recovery")
        return []

    # ----- TOCs -----
    @staticmethod
    def _toc(toc: Toc, port: int, data: bytes) -> list[crtp.Packet]:
        cmd = data[0]
        if cmd == 3:
            return [crtp.Packet(port, 0, bytes([3]) + toc.info_v2())]
        if cmd == 1:
            return [crtp.Packet(port, 0, bytes([1]) + toc.info_v1())]
        if cmd == 2:
            item = toc.item_v2(struct.unpack_from("<H", data, 1)[0])
            return [] if item is None else [crtp.Packet(port, 0, bytes([2]) + item)]
        if cmd == 0:
            item = toc.item_v1(data[1])
            return [] if item is None else [crtp.Packet(port, 0, bytes([0]) + item)]
        return []

    # ----- parameters -----
    def _param_entry(self, ident: int):
        if not 0 <= ident < len(self.param_toc.entries):
            return None
        return self.param_toc.entries[ident]

    def _param_bytes(self, e) -> bytes:
        fmt = PARAM_TYPES[e.type_id]
        v = self.params[e.full_name]
        return struct.pack(fmt, v if fmt in ("<f", "<d") else int(v))

    def _set_param(self, name: str, value: float) -> None:
        before = self.ring_color()
        self.params[name] = value
        self._event("param", name=name, value=value)
        after = self.ring_color()
        if after != before:
            self.ring_history.append((self.t_s, after))
            self._event("ring", color=after)

    def _param(self, pk):
        d = pk.data
        if pk.channel == 0:
            return self._toc(self.param_toc, crtp.PORT_PARAM, d)
        if pk.channel == 1:
            ident = struct.unpack_from("<H", d, 0)[0]
            e = self._param_entry(ident)
            if e is None:
                return [crtp.Packet(crtp.PORT_PARAM, 1, d[:2] + bytes([errno.ENOENT]))]
            return [crtp.Packet(crtp.PORT_PARAM, 1, d[:2] + b"\0" + self._param_bytes(e))]
        if pk.channel == 2:
            ident = struct.unpack_from("<H", d, 0)[0]
            e = self._param_entry(ident)
            if e is None:
                return []
            if not e.read_only:
                (v,) = struct.unpack(PARAM_TYPES[e.type_id], d[2:])
                self._set_param(e.full_name, float(v))
            return [crtp.Packet(crtp.PORT_PARAM, 2, d[:2] + self._param_bytes(e))]
        if pk.channel == 3 and d[0] == 0:  # set by name: 0, group\0name\0, type, value
            parts = d[1:].split(b"\0", 2)
            name = f"{parts[0].decode()}.{parts[1].decode()}"
            rest = parts[2]
            ident = self.param_toc.ids.get(name)
            if ident is None or self.param_toc.entries[ident].read_only:
                head = d[: len(d) - len(rest)]
                return [crtp.Packet(crtp.PORT_PARAM, 3, head + bytes([errno.ENOENT]))]
            (v,) = struct.unpack(PARAM_TYPES[rest[0]], rest[1:])
            self._set_param(name, float(v))
            e = self.param_toc.entries[ident]
            body = bytes([1]) + struct.pack("<H", ident) + self._param_bytes(e)
            return [crtp.Packet(crtp.PORT_PARAM, 3, body)]
        return []

    # ----- logging -----
    def _logging(self, pk):
        d = pk.data
        if pk.channel == 0:
            return self._toc(self.log_toc, crtp.PORT_LOGGING, d)
        if pk.channel != 1:
            return []
        cmd = d[0]

        def reply(block_id: int, status: int) -> list[crtp.Packet]:
            return [crtp.Packet(crtp.PORT_LOGGING, 1, bytes([cmd, block_id, status]))]

        if cmd == 5:  # reset
            self.log_blocks.clear()
            return reply(0, 0)
        block_id = d[1]
        if cmd in (0, 1, 6, 7):  # create / append, v1 (8-bit ids) or v2 (16-bit ids)
            v2 = cmd in (6, 7)
            if cmd in (0, 6) and block_id in self.log_blocks:
                return reply(block_id, errno.EEXIST)
            if cmd in (0, 6) and len(self.log_blocks) >= LOG_MAX_BLOCKS:
                return reply(block_id, errno.ENOMEM)
            if cmd in (1, 7) and block_id not in self.log_blocks:
                return reply(block_id, errno.ENOENT)
            items, i, step = [], 2, 3 if v2 else 2
            while i + step <= len(d):
                fetch = d[i] & 0x0F
                ident = struct.unpack_from("<H", d, i + 1)[0] if v2 else d[i + 1]
                if not 0 <= ident < len(self.log_toc.entries) or fetch not in LOG_TYPES:
                    return reply(block_id, errno.ENOENT)
                items.append((ident, fetch))
                i += step
            old = self.log_blocks[block_id].items if cmd in (1, 7) else []
            size = sum(struct.calcsize(LOG_TYPES[f]) for _, f in old + items)
            if size > LOG_MAX_PAYLOAD:
                return reply(block_id, errno.E2BIG)
            if cmd in (1, 7):
                self.log_blocks[block_id].items.extend(items)
            else:
                self.log_blocks[block_id] = _LogBlock(items=items)
            return reply(block_id, 0)
        block = self.log_blocks.get(block_id)
        if cmd == 2:  # delete
            self.log_blocks.pop(block_id, None)
            return reply(block_id, 0 if block else errno.ENOENT)
        if block is None:
            return reply(block_id, errno.ENOENT)
        if cmd == 3:  # start, period in 10 ms
            block.period_s = max(d[2], 1) * 0.01
            block.started = True
            block.next_s = self.t_s
            return reply(block_id, 0)
        if cmd == 4:
            block.started = False
            return reply(block_id, 0)
        return reply(block_id, errno.ENOEXEC)

    def _log_value(self, ident: int) -> float:
        name = self.log_toc.entries[ident].full_name
        p, v = self.body.pos_m, self.body.vel_m_s
        values = {
            "stateEstimate.x": p[0], "stateEstimate.y": p[1], "stateEstimate.z": p[2],
            "stateEstimate.vx": v[0], "stateEstimate.vy": v[1], "stateEstimate.vz": v[2],
            "stateEstimate.yaw": np.degrees(self.body.yaw_rad),
            "pm.vbat": self.battery.voltage_v, "pm.batteryLevel": self.battery.level_percent,
            "pm.state": 3 if self.battery.voltage_v < self.params["pm.lowVoltage"] else 0,
        }  # fmt: skip
        if name == "supervisor.info":
            return self.supervisor_bits()
        return float(values[name])

    def supervisor_bits(self) -> int:
        """The supervisor's state bitfield (auto-armed, as a Crazyflie 2.1 by default)."""
        bits = SUP_IS_AUTO_ARMED
        if self.locked:
            return bits | SUP_IS_LOCKED
        bits |= SUP_CAN_BE_ARMED | SUP_CAN_FLY | SUP_IS_ARMED
        bits |= SUP_IS_FLYING if self.flying else 0
        if self.motors_on and self.plan is not None:
            done = self.plan.finished(self.t_s)
            bits |= SUP_HL_TRAJ_FINISHED if done else SUP_HL_CONTROL_ACTIVE
        return bits

    def _due_logs(self) -> list[crtp.Packet]:
        out = []
        ts = int(self.t_s * 1000) & 0xFFFFFF
        for block_id, b in self.log_blocks.items():
            if not b.started or self.t_s + 1e-9 < b.next_s:
                continue
            b.next_s += b.period_s
            if b.next_s < self.t_s:
                b.next_s = self.t_s + b.period_s
            payload = bytes([block_id]) + struct.pack("<I", ts)[:3]
            for ident, fetch in b.items:
                fmt = LOG_TYPES[fetch]
                v = self._log_value(ident)
                payload += struct.pack(fmt, v if fmt in ("<f", "<e") else round(v))
            out.append(crtp.Packet(crtp.PORT_LOGGING, 2, payload))
        return out

    # ----- memory -----
    def _mem(self, pk):
        d = pk.data
        if pk.channel == 0:
            if d[0] == 1:
                return [crtp.Packet(crtp.PORT_MEM, 0, bytes([1, 1]))]
            if d[0] == 2 and d[1] == 0:
                info = bytes([2, 0, MEM_TYPE_TRAJ]) + struct.pack("<I", TRAJ_MEMORY_BYTES)
                return [crtp.Packet(crtp.PORT_MEM, 0, info + bytes(8))]
            return []
        mem_id, addr = struct.unpack_from("<BI", d, 0)
        if pk.channel == 2:  # write
            chunk = d[5:]
            ok = mem_id == 0 and addr + len(chunk) <= TRAJ_MEMORY_BYTES
            if ok:
                self.memory[addr : addr + len(chunk)] = chunk
            status = 0 if ok else errno.EIO
            return [crtp.Packet(crtp.PORT_MEM, 2, d[:5] + bytes([status]))]
        if pk.channel == 1:  # read
            n = d[5]
            ok = mem_id == 0 and addr + n <= TRAJ_MEMORY_BYTES
            data = bytes(self.memory[addr : addr + n]) if ok else b""
            return [crtp.Packet(crtp.PORT_MEM, 1, d[:5] + bytes([0 if ok else errno.EIO]) + data)]
        return []

    # ----- high-level commander -----
    def _current_setpoint_pos(self) -> np.ndarray:
        if self.plan is not None and self.motors_on:
            return self.plan.at(self.t_s).pos_m
        return self.body.pos_m.copy()

    def _hlc(self, pk):
        d = pk.data
        cmd = d[0]
        if cmd == 0:
            self.group_mask = d[1]
            self._event("group_mask", mask=self.group_mask)
            return []
        if cmd == 6:  # define trajectory
            traj_id, location, kind, offset, n = struct.unpack_from("<BBBIB", d, 1)
            if location != 1 or kind != 0:
                self._event("ignored", command="define_trajectory", reason="only poly4d in memory")
                return []
            self.trajectories[traj_id] = _TrajDef(kind, offset, n)
            self._event("define_trajectory", id=traj_id, offset=offset, n_pieces=n)
            return []
        group = d[1]
        if not in_group(group, self.group_mask):
            return []
        if self.locked:
            self._event("ignored", command=cmd, reason="emergency stopped")
            return []
        if cmd in (1, 2, 7, 8):
            self._hlc_takeoff_land(cmd, d)
        elif cmd == 3:  # stop
            self.motors_on = False
            self.plan = None
            self._landing = False
            self._event("stop")
        elif not self.flying or self._landing:
            self._event("ignored", command=cmd, reason="not flying")
        elif cmd in (4, 12):
            self._hlc_go_to(cmd, d)
        elif cmd in (5, 13):
            self._hlc_start_trajectory(cmd, d)
        else:
            self._event("ignored", command=cmd, reason="not simulated")
        return []

    def _hlc_takeoff_land(self, cmd: int, d: bytes) -> None:
        """Takeoff/land v1 (height, duration) or v2 (height, yaw, use current yaw, duration)."""
        if cmd in (1, 2):
            height, duration = struct.unpack_from("<ff", d, 2)
            yaw, use_current = 0.0, True
        else:
            height, yaw, use_current, duration = struct.unpack_from("<ff?f", d, 2)
        yaw = self.body.yaw_rad if use_current else yaw
        takeoff = cmd in (1, 7)
        if takeoff and self.flying and not self._landing:
            self._event("ignored", command="takeoff", reason="already flying")
            return
        if not takeoff and not self.motors_on:
            return
        start = self._current_setpoint_pos()
        goal = np.array([start[0], start[1], height])
        self.motors_on = True
        self._landing = not takeoff
        self.plan = Smooth(self.t_s, start, goal, self.body.yaw_rad, yaw, duration)
        self._event("takeoff" if takeoff else "land", height_m=height, duration_s=duration)

    def _hlc_go_to(self, cmd: int, d: bytes) -> None:
        """go_to v1 (relative, x, y, z, yaw, duration) or v2 (relative, linear, ...)."""
        if cmd == 4:
            relative, x, y, z, yaw, duration = struct.unpack_from("<Bfffff", d, 2)
        else:
            relative, _linear, x, y, z, yaw, duration = struct.unpack_from("<BBfffff", d, 2)
        start = self._current_setpoint_pos()
        goal = np.array([x, y, z]) + (start if relative else 0.0)
        self.plan = Smooth(self.t_s, start, goal, self.body.yaw_rad, yaw, duration)
        self._event("go_to", goal_m=tuple(float(v) for v in goal), duration_s=duration)

    def _hlc_start_trajectory(self, cmd: int, d: bytes) -> None:
        """Start trajectory v1 (relative, reversed, id, time scale) or v2 (protocol ≥ 10:
        relative position, relative yaw, reversed, id, time scale); the yaw is not simulated."""
        if cmd == 5:
            relative, reversed_, traj_id, time_scale = struct.unpack_from("<BBBf", d, 2)
            relative_yaw = 0
        else:
            relative, relative_yaw, reversed_, traj_id, time_scale = struct.unpack_from(
                "<BBBBf", d, 2)
        tdef = self.trajectories.get(traj_id)
        if tdef is None:
            self._event("ignored", command="start_trajectory", reason=f"no trajectory {traj_id}")
            return
        pieces = parse_poly4d(bytes(self.memory), tdef.offset, tdef.n_pieces)
        plan = PiecewisePoly(self.t_s, pieces, time_scale=time_scale, reversed_=bool(reversed_))
        if relative:
            plan.shift_m = self._current_setpoint_pos() - plan.start_position()
        self.plan = plan
        self._event("start_trajectory", id=traj_id, group=d[1], duration_s=plan.total_s,
                    relative_yaw=bool(relative_yaw))

    # ----- localization / low-level commander -----
    def _emergency_stop(self, why: str) -> None:
        self.motors_on = False
        self.plan = None
        self._landing = False
        self.locked = True
        self._watchdog_s = None
        self._event("emergency_stop", reason=why)

    def _supervisor(self, pk):
        """Port 9: ch 0 state bitfield request; ch 1 arm / recover / emergency stop / watchdog.
        Answers carry the command with its high bit set."""
        cmd = pk.data[0]
        if pk.channel == 0 and cmd == SUPERVISOR_GET_STATE:
            body = bytes([cmd | 0x80]) + struct.pack("<H", self.supervisor_bits())
            return [crtp.Packet(crtp.PORT_SUPERVISOR, 0, body)]
        if pk.channel != 1:
            return []
        if cmd == 1 and len(pk.data) > 1:
            self.armed = bool(pk.data[1])
            self._event("arming", armed=self.armed)
            return [crtp.Packet(crtp.PORT_SUPERVISOR, 1, bytes([0x81, 1, int(self.armed)]))]
        if cmd == 2:
            self.locked = False
            self._event("crash_recovery")
            return [crtp.Packet(crtp.PORT_SUPERVISOR, 1, bytes([0x82, 1, 1]))]
        if cmd == 3:
            self._emergency_stop("command")
        elif cmd == 4:
            self._watchdog_s = self.t_s + 1.0
        return []

    def _localization(self, pk):
        d = pk.data
        if pk.channel == 0 and len(d) >= 12:
            self.extpose_times_s.append(self.t_s)
            self.last_extpose = struct.unpack_from("<fff", d, 0)
            return []
        if pk.channel == 1:
            kind = d[0]
            if kind == 8:
                self.extpose_times_s.append(self.t_s)
                self.last_extpose = struct.unpack_from("<7f", d, 1)
            elif kind == 3:
                self._emergency_stop("command")
            elif kind == 4:
                self._watchdog_s = self.t_s + 1.0
        return []

    def _commander(self, pk):
        if len(pk.data) >= 14:
            _r, _p, _y, thrust = struct.unpack_from("<fffH", pk.data, 0)
            if thrust == 0 and self.motors_on:
                self.motors_on = False
                self.plan = None
                self._event("motors_off", reason="zero-thrust setpoint")
        return []

    def _commander_generic(self, pk):
        if pk.channel != 0:
            return []  # channel 1: meta commands (notify setpoint stop): the plan just continues
        kind = pk.data[0]
        if kind == 0 and self.motors_on:  # stop setpoint
            self.motors_on = False
            self.plan = None
            self._event("motors_off", reason="stop setpoint")
        elif kind == 7 and self.motors_on and not self.locked:  # position setpoint (yaw in deg)
            x, y, z, yaw_deg = struct.unpack_from("<ffff", pk.data, 1)
            self.plan = Hover(np.array([x, y, z]), float(np.radians(yaw_deg)))
            self._landing = False
        return []
