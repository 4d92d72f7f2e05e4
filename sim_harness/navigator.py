"""PX4's navigator, re-implemented: what the vehicle is trying to reach right now.

It turns the active behaviour (mission, hold, takeoff, land, return, reposition) into a
position *triplet* (previous, current, next waypoint in NED metres from home, plus the waypoint
type, acceptance radius and cruise speed) that `flight_task.FlightTaskAuto` smooths into
setpoints, exactly as PX4's navigator feeds its flight tasks. Mission rules measured on PX4:

- a mission started on the ground first climbs vertically to the first waypoint's altitude
  (at least MIS_TAKEOFF_ALT): "Climb to X meters above home";
- a position item is reached when the horizontal distance is within its param2 (if > 0, else
  NAV_ACC_RAD) and the vertical distance within NAV_MC_ALT_RAD; then it holds param1 seconds;
- the next waypoint is passed to the trajectory only for NAV_WAYPOINT items without hold time
  (otherwise the vehicle stops at the item);
- DO_CHANGE_SPEED sets the horizontal cruise speed only (vertical stays MPC_Z_V_AUTO_UP/DN);
- at the end: loiter at the last item ("Mission finished, loitering") unless it ends with
  NAV_LAND or NAV_RETURN_TO_LAUNCH.

The navigator is synchronous and clock-free: `update(t_s, pos)` is called every step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from sim_harness import mission_items as mi
from sim_harness.geodesy import LocalTangentPlane
from sim_harness.mission_items import SimMissionItem
from sim_harness.params import ParamTable

Vec3 = tuple[float, float, float]

# waypoint types (PX4 position_setpoint types)
WP_POSITION = "position"
WP_LOITER = "loiter"
WP_TAKEOFF = "takeoff"
WP_LAND = "land"
WP_IDLE = "idle"


@dataclass(frozen=True)
class Triplet:
    """What the flight task flies to (NED metres from home).

    prev: the leg's start (None: from wherever the vehicle is); current: the target;
    next: the waypoint after it (None: stop at the target); cruise_speed_m_s: horizontal speed
    limit (None: MPC_XY_CRUISE); accept_radius_m: the target's horizontal acceptance radius.
    """

    prev: Vec3 | None
    current: Vec3
    next: Vec3 | None
    kind: str
    accept_radius_m: float
    cruise_speed_m_s: float | None = None
    yaw_rad: float | None = None


# behaviours
B_IDLE = "idle"
B_LOITER = "loiter"
B_TAKEOFF = "takeoff"
B_LAND = "land"
B_MISSION = "mission"
B_RTL = "rtl"


class Navigator:
    """See module docstring.

    `emit(kind, seq=None, text="", severity=6)` is the autopilot's event sink; `on_do(item)`
    runs a DO_ command of the mission (servo, actuator) and `request(kind)` asks the commander
    for a mode change ("loiter", "land", "rtl") when the mission ends or says so.
    """

    def __init__(
        self,
        params: ParamTable,
        ltp: LocalTangentPlane,
        emit: Callable[..., None],
        on_do: Callable[[SimMissionItem], None],
    ) -> None:
        self.params = params
        self.ltp = ltp
        self._emit = emit
        self._on_do = on_do
        self.items: list[SimMissionItem] = []
        self._points: list[Vec3 | None] = []
        self.current_seq = 0
        self.behaviour = B_IDLE
        self.triplet: Triplet | None = None
        self.cruise_speed_m_s: float | None = None
        # error of the vehicle's home-altitude estimate (m, + = estimated too high): items in a
        # relative-altitude frame are flown relative to the estimate, as on PX4
        self.home_alt_error_m = 0.0
        self._relative: list[bool] = []
        self.finished = False
        self.requested: str | None = (
            None  # "loiter" / "land" / "rtl", read and cleared by commander
        )
        self._reached_at: float | None = None
        self._delay_until: float | None = None
        self._jump_counts: dict[int, int] = {}
        self._mission_takeoff_alt_d: float | None = None
        self._rtl_phase = ""
        self._last_pos: Vec3 | None = None
        self._triplet_seq = -1
        self._leg_start: Vec3 = (0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ mission storage
    def set_mission(self, items: list[SimMissionItem]) -> None:
        """Store a validated mission; cache each position item's NED point."""
        self.items = list(items)
        self._points = [self._item_point(it) for it in self.items]
        self._relative = [it.frame in mi.RELATIVE_FRAMES for it in self.items]
        self.current_seq = 0
        self._jump_counts = {}
        self.finished = False

    def _item_point(self, it: SimMissionItem) -> Vec3 | None:
        if it.command not in mi.POSITION_COMMANDS:
            return None
        alt_amsl = self.ltp.alt0_amsl_m + it.z if it.frame in mi.RELATIVE_FRAMES else it.z
        if it.x == 0 and it.y == 0:
            # PX4 takes lat/lon 0 as "current position" for takeoff/land items
            return (math.nan, math.nan, self.ltp.alt0_amsl_m - alt_amsl)
        n, e, d = self.ltp.to_ned(it.lat_deg, it.lon_deg, alt_amsl)
        return (n, e, d)

    @property
    def in_mission_takeoff(self) -> bool:
        """True while a mission started on the ground is still climbing to its first altitude."""
        return self._mission_takeoff_alt_d is not None

    # ------------------------------------------------------------------ behaviours
    def _accept_radius(self, it: SimMissionItem | None) -> float:
        if it is not None and it.command in (mi.NAV_WAYPOINT,) and it.param2 > 0.0:
            return float(it.param2)
        return self.params.get("NAV_ACC_RAD")

    def idle(self) -> None:
        self.behaviour = B_IDLE
        self.triplet = None

    def loiter_at(self, point: Vec3, kind: str = WP_LOITER) -> None:
        """Hold at `point` (PX4 AUTO.LOITER / the end of a mission)."""
        self.behaviour = B_LOITER
        self.triplet = Triplet(
            None, point, None, kind, self.params.get("NAV_ACC_RAD"), self.cruise_speed_m_s
        )

    def goto(self, point: Vec3, speed_m_s: float | None, pos: Vec3) -> None:
        """DO_REPOSITION: fly to `point` and hold there."""
        self.behaviour = B_LOITER
        self.triplet = Triplet(
            pos,
            point,
            None,
            WP_LOITER,
            self.params.get("NAV_ACC_RAD"),
            speed_m_s if speed_m_s and speed_m_s > 0 else self.cruise_speed_m_s,
        )

    def takeoff(self, pos: Vec3, alt_d: float) -> None:
        """AUTO.TAKEOFF: climb vertically over the current position to `alt_d` (NED down)."""
        self.behaviour = B_TAKEOFF
        self.triplet = Triplet(
            pos, (pos[0], pos[1], alt_d), None, WP_TAKEOFF, self.params.get("NAV_ACC_RAD")
        )
        self._emit("statustext", text=f"Takeoff to {-alt_d:.1f} meters above home", severity=6)

    def land(self, pos: Vec3) -> None:
        """AUTO.LAND at the current horizontal position."""
        self.behaviour = B_LAND
        self.triplet = Triplet(
            None, (pos[0], pos[1], 0.0), None, WP_LAND, self.params.get("NAV_ACC_RAD")
        )
        self._emit("statustext", text="Landing at current position", severity=6)

    def rtl(self, pos: Vec3) -> None:
        """AUTO.RTL: climb to RTL_RETURN_ALT (if lower), fly home, descend to RTL_DESCEND_ALT,
        land. (PX4's cone/rally-point refinements are not modelled.)"""
        self.behaviour = B_RTL
        ret_d = -self.params.get("RTL_RETURN_ALT")
        self._rtl_climb_d = min(pos[2], ret_d)
        self._rtl_phase = "climb"
        self.triplet = Triplet(
            pos,
            (pos[0], pos[1], self._rtl_climb_d),
            None,
            WP_POSITION,
            self.params.get("NAV_ACC_RAD"),
            self.cruise_speed_m_s,
        )
        self._emit("statustext", text="Returning to launch", severity=6)

    def start_mission(self, first_seq: int, pos: Vec3, on_ground: bool, t_s: float) -> None:
        """Begin (or resume) the mission at `first_seq` from `pos`."""
        self.behaviour = B_MISSION
        self.finished = False
        self.cruise_speed_m_s = None
        self._jump_counts = {}
        self._set_current(first_seq)
        self._mission_takeoff_alt_d = None
        self._emit("statustext", text="Executing Mission", severity=6)
        if on_ground:
            first = self._next_position_seq(self.current_seq)
            alt_d = -self.params.get("MIS_TAKEOFF_ALT")
            if first is not None:
                p = self._points[first]
                alt_d = min(alt_d, p[2])
            self._mission_takeoff_alt_d = alt_d
            self._emit("statustext", text=f"Climb to {-alt_d:.1f} meters above home", severity=6)
        self._reached_at = None
        self._delay_until = None
        self._leg_start = pos
        self._build_mission_triplet(pos, t_s)

    def set_current(self, seq: int, pos: Vec3, t_s: float) -> None:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT."""
        self._set_current(seq)
        self.finished = False
        self._reached_at = None
        self._leg_start = pos
        if self.behaviour == B_MISSION:
            self._build_mission_triplet(pos, t_s)

    def _set_current(self, seq: int) -> None:
        if seq != self.current_seq:
            self.current_seq = seq
            self._emit("current_changed", seq=seq)

    def _next_position_seq(self, seq: int) -> int | None:
        for s in range(seq, len(self.items)):
            if self.items[s].command in mi.POSITION_COMMANDS:
                return s
            if self.items[s].command in (mi.NAV_RETURN_TO_LAUNCH, mi.DO_JUMP):
                return None
        return None

    def _resolve(self, p: Vec3, pos: Vec3, seq: int) -> Vec3:
        n, e, d = p
        if math.isnan(n):
            n, e = pos[0], pos[1]
        if self._relative[seq]:
            d -= self.home_alt_error_m
        return (n, e, d)

    def _build_mission_triplet(self, pos: Vec3, t_s: float) -> None:
        seq = self.current_seq
        self._triplet_seq = -1
        if self._mission_takeoff_alt_d is not None:
            self.triplet = Triplet(
                pos,
                (pos[0], pos[1], self._mission_takeoff_alt_d),
                None,
                WP_TAKEOFF,
                self.params.get("NAV_ACC_RAD"),
            )
            return
        if not (0 <= seq < len(self.items)):
            return
        it = self.items[seq]
        if it.command not in mi.POSITION_COMMANDS:
            return
        cur = self._resolve(self._points[seq], pos, seq)
        if it.command == mi.NAV_TAKEOFF:
            cur = (pos[0], pos[1], cur[2])
        nxt: Vec3 | None = None
        if it.command == mi.NAV_WAYPOINT and it.param1 <= 0.0 and it.autocontinue:
            ns = self._next_position_seq(seq + 1)
            if ns is not None and self.items[ns].command == mi.NAV_WAYPOINT:
                nxt = self._resolve(self._points[ns], cur, ns)
        kind = WP_POSITION
        if it.command == mi.NAV_LOITER_UNLIM:
            kind = WP_LOITER
        elif it.command == mi.NAV_TAKEOFF:
            kind = WP_TAKEOFF
        self.triplet = Triplet(
            self._leg_start, cur, nxt, kind, self._accept_radius(it), self.cruise_speed_m_s
        )
        self._triplet_seq = seq

    # ------------------------------------------------------------------ per step
    def update(self, t_s: float, pos: Vec3) -> None:
        """Advance the active behaviour with the vehicle's estimated position `pos`."""
        self._last_pos = pos
        if self.behaviour == B_MISSION and not self.finished:
            self._update_mission(t_s, pos)
        elif self.behaviour == B_TAKEOFF and self.triplet is not None:
            if abs(pos[2] - self.triplet.current[2]) <= self.params.get("NAV_MC_ALT_RAD"):
                self.loiter_at(self.triplet.current)
                self.requested = "loiter"
        elif self.behaviour == B_RTL:
            self._update_rtl(pos)

    def _update_rtl(self, pos: Vec3) -> None:
        tr = self.triplet
        if tr is None:
            return
        alt_rad = self.params.get("NAV_MC_ALT_RAD")
        if self._rtl_phase == "climb" and abs(pos[2] - tr.current[2]) <= alt_rad:
            self._rtl_phase = "return"
            self.triplet = Triplet(
                tr.current,
                (0.0, 0.0, self._rtl_climb_d),
                None,
                WP_POSITION,
                self.params.get("NAV_ACC_RAD"),
                self.cruise_speed_m_s,
            )
        elif self._rtl_phase == "return" and math.hypot(pos[0], pos[1]) <= tr.accept_radius_m:
            self._rtl_phase = "descend"
            desc_d = max(self._rtl_climb_d, -self.params.get("RTL_DESCEND_ALT"))
            self.triplet = Triplet(
                tr.current,
                (0.0, 0.0, desc_d),
                None,
                WP_POSITION,
                self.params.get("NAV_ACC_RAD"),
                self.cruise_speed_m_s,
            )
        elif self._rtl_phase == "descend" and abs(pos[2] - tr.current[2]) <= alt_rad:
            self._rtl_phase = "land"
            self.behaviour = B_LAND
            self.triplet = Triplet(
                None, (0.0, 0.0, 0.0), None, WP_LAND, self.params.get("NAV_ACC_RAD")
            )
            self._emit("statustext", text="RTL: land at home", severity=6)

    def _update_mission(self, t_s: float, pos: Vec3) -> None:
        p = self.params
        # run non-position items immediately (bounded so a DO_JUMP loop cannot hang a step)
        for _ in range(len(self.items) + 2):
            if self.current_seq >= len(self.items):
                self._finish(pos)
                return
            it = self.items[self.current_seq]
            if it.command in mi.POSITION_COMMANDS:
                break
            if not self._run_command_item(it, t_s, pos):
                return
        else:
            return
        if self._mission_takeoff_alt_d is not None:
            if abs(pos[2] - self._mission_takeoff_alt_d) <= p.get("NAV_MC_ALT_RAD"):
                self._mission_takeoff_alt_d = None
                self._leg_start = pos
                self._build_mission_triplet(pos, t_s)
            return
        it = self.items[self.current_seq]
        if self._triplet_seq != self.current_seq:
            self._build_mission_triplet(pos, t_s)
        tr = self.triplet
        if tr is None:
            return
        if it.command == mi.NAV_LOITER_UNLIM:
            return
        if self._reached_at is None:
            cur = tr.current
            d_xy = math.hypot(pos[0] - cur[0], pos[1] - cur[1])
            d_z = abs(pos[2] - cur[2])
            if it.command == mi.NAV_TAKEOFF:
                d_xy = 0.0
            if d_xy <= tr.accept_radius_m and d_z <= p.get("NAV_MC_ALT_RAD"):
                self._reached_at = t_s
        if self._reached_at is not None:
            hold = it.param1 if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME) else 0.0
            if it.command == mi.NAV_LAND:
                self._emit("item_reached", seq=self.current_seq)
                self.finished = True
                self.requested = "mission_land"
                self.behaviour = B_LAND
                self.triplet = Triplet(
                    None, (tr.current[0], tr.current[1], 0.0), None, WP_LAND, p.get("NAV_ACC_RAD")
                )
                return
            if t_s - self._reached_at >= hold:
                self._emit("item_reached", seq=self.current_seq)
                self._leg_start = tr.current
                self._reached_at = None
                self._advance(self.current_seq + 1, pos, t_s)

    def _advance(self, seq: int, pos: Vec3, t_s: float) -> None:
        if seq >= len(self.items):
            self.current_seq = seq  # past the end: finish on the next update
            self._finish(pos)
            return
        self._set_current(seq)
        self._build_mission_triplet(pos, t_s)

    def _run_command_item(self, it: SimMissionItem, t_s: float, pos: Vec3) -> bool:
        """Execute a non-position item; False while it is still waiting (delays)."""
        cmd = it.command
        seq = self.current_seq
        if cmd in (mi.NAV_DELAY, mi.CONDITION_DELAY):
            if self._delay_until is None:
                self._delay_until = t_s + max(it.param1, 0.0)
            if t_s < self._delay_until:
                return False
            self._delay_until = None
        elif cmd == mi.DO_CHANGE_SPEED:
            if it.param2 > 0.0:
                self.cruise_speed_m_s = float(it.param2)
            elif it.param2 < 0.0 or it.param2 == 0.0:
                self.cruise_speed_m_s = None
        elif cmd == mi.DO_JUMP:
            target, repeat = int(it.param1), int(it.param2)
            done = self._jump_counts.get(seq, 0)
            if repeat < 0 or done < repeat:
                self._jump_counts[seq] = done + 1
                self._emit("item_reached", seq=seq)
                self._set_current(target)
                return True
        elif cmd == mi.NAV_RETURN_TO_LAUNCH:
            self._emit("item_reached", seq=seq)
            self.finished = True
            self.requested = "rtl"
            return False
        elif cmd in (mi.DO_SET_SERVO, mi.DO_SET_ACTUATOR):
            self._on_do(it)
        self._emit("item_reached", seq=seq)
        if seq + 1 >= len(self.items):
            self.current_seq = seq + 1
            return True
        self._set_current(seq + 1)
        return True

    def _finish(self, pos: Vec3) -> None:
        self.finished = True
        self.current_seq = max(len(self.items) - 1, 0)
        tr = self.triplet
        hold_pt = tr.current if tr is not None else pos
        self._emit("statustext", text="Mission finished, loitering", severity=6)
        self.loiter_at(hold_pt)
        self.requested = "mission_done"
