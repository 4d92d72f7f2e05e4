"""Indoor flight space and safety for Crazyflie swarms (the motion-capture frame, no GPS).

Frame: the plan's local ENU is taken as the mocap world frame (x = east → mocap x, y = north →
mocap y, z up, metres from the plan origin), so a drawing planned with its origin at the mocap
origin flies where it was drawn.

`check_indoor` runs, for every drone and at every sample (and, when given, along the fitted
poly7 trajectories sampled every `poly_dt_s`, since polynomials can bulge between samples):
- the flight box: inside `FlightBox` shrunk by `margin_m` (walls, floor, ceiling);
- speed and acceleration limits (`mission.timing.discrete_kinematics`, as outdoors);
- minimum separation between all drones at all times through `mission.separation` (the same
  verification as outdoors, default 0.3 m indoors).
The first violation raises `SafetyError` / `SeparationError` naming the vehicle, the time, the
value and the limit; a pass returns a summary dict.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mission.crazyflie_trajectory import CrazyflieTrajectoryPlan
from mission.errors import PlanError, SafetyError
from mission.model import Trajectory
from mission.separation import INDOOR_MIN_SEPARATION_M, check_separation
from mission.timing import discrete_kinematics


@dataclass(frozen=True)
class FlightBox:
    """An axis-aligned box in the mocap frame: `min_m` / `max_m` corners (x, y, z) in metres."""

    min_m: tuple[float, float, float] = (-2.0, -2.0, 0.0)
    max_m: tuple[float, float, float] = (2.0, 2.0, 2.5)

    def __post_init__(self) -> None:
        if len(self.min_m) != 3 or len(self.max_m) != 3:
            raise PlanError("flight box corners need 3 coordinates each")
        if any(a >= b for a, b in zip(self.min_m, self.max_m, strict=True)):
            raise PlanError(f"flight box min {self.min_m} must be below max {self.max_m}")

    @classmethod
    def parse(cls, text: str) -> FlightBox:
        """From "xmin,ymin,zmin,xmax,ymax,zmax" (metres)."""
        try:
            v = [float(s) for s in text.split(",")]
        except ValueError:
            raise PlanError(f"flight box {text!r}: expected 6 numbers") from None
        if len(v) != 6:
            raise PlanError(f"flight box {text!r}: expected 6 numbers, got {len(v)}")
        return cls(tuple(v[:3]), tuple(v[3:]))  # type: ignore[arg-type]


@dataclass(frozen=True)
class IndoorLimits:
    box: FlightBox = FlightBox()
    margin_m: float = 0.2
    min_separation_m: float = INDOOR_MIN_SEPARATION_M
    max_speed_m_s: float = 1.5
    max_acc_m_s2: float = 4.0
    min_alt_m: float = 0.3  # above the floor while flying the drawing


def _check_box(vid: int, t: np.ndarray, p: np.ndarray, lim: IndoorLimits, what: str) -> float:
    lo = np.array(lim.box.min_m) + lim.margin_m
    hi = np.array(lim.box.max_m) - lim.margin_m
    lo[2] = max(lo[2], lim.box.min_m[2] + lim.min_alt_m)
    below, above = lo - p, p - hi
    worst = np.maximum(below, above).max(axis=1)
    k = int(np.argmax(worst))
    if worst[k] > 0:
        axis = int(np.argmax(np.maximum(below[k], above[k])))
        side, limit = ("min", lo[axis]) if below[k, axis] > above[k, axis] else ("max", hi[axis])
        raise SafetyError(
            f"flight box: vehicle {vid} {what} at t={t[k]:.2f} s has {'xyz'[axis]}="
            f"{p[k, axis]:.3f} m beyond the {side} {limit:.3f} m (box {lim.box.min_m}–"
            f"{lim.box.max_m}, margin {lim.margin_m} m)",
            check="flight_box", vehicle_id=vid, t_s=float(t[k]), value=float(p[k, axis]),
            limit=float(limit),
        )  # fmt: skip
    return float(-worst.max())


def check_indoor(
    trajectories: Sequence[Trajectory],
    limits: IndoorLimits = IndoorLimits(),
    *,
    plans: Sequence[CrazyflieTrajectoryPlan] | None = None,
    vehicle_ids: Sequence[int] | None = None,
    poly_dt_s: float = 0.02,
) -> dict:
    """Raise at the first violated indoor limit; return a summary when all pass."""
    if not trajectories:
        raise PlanError("indoor check: no trajectories")
    ids = list(vehicle_ids) if vehicle_ids is not None else list(range(1, len(trajectories) + 1))
    if len(ids) != len(trajectories) or (plans is not None and len(plans) != len(trajectories)):
        raise PlanError("indoor check: trajectories, plans and vehicle ids differ in number")
    summary: dict = {"vehicles": {}}
    for i, (vid, tr) in enumerate(zip(ids, trajectories, strict=True)):
        box_margin = _check_box(vid, tr.t_s, tr.pos_enu_m, limits, "sample")
        if plans is not None:
            pl = plans[i]
            t = np.arange(pl.t0_s, pl.t0_s + pl.duration_s + 1e-9, poly_dt_s)
            box_margin = min(box_margin, _check_box(vid, t, pl.position_m(t), limits, "poly7"))
        u, acc = discrete_kinematics(tr.t_s, tr.pos_enu_m)
        speed = np.linalg.norm(u, axis=1) if len(u) else np.zeros(1)
        acc_n = np.linalg.norm(acc, axis=1)
        for values, limit, name, unit, times in (
            (speed, limits.max_speed_m_s, "speed", "m/s", tr.t_s[:-1]),
            (acc_n, limits.max_acc_m_s2, "acceleration", "m/s²", tr.t_s),
        ):
            over = np.nonzero(values > limit * (1 + 1e-9))[0]
            if over.size:
                k = int(over[0])
                raise SafetyError(
                    f"{name}: vehicle {vid} at t={times[k]:.2f} s needs {values[k]:.3f} {unit} "
                    f"(limit {limit} {unit})",
                    check=name, vehicle_id=vid, t_s=float(times[k]), value=float(values[k]),
                    limit=limit,
                )  # fmt: skip
        summary["vehicles"][vid] = {
            "box_margin_m": round(box_margin, 4),
            "max_speed_m_s": round(float(speed.max()), 4),
            "max_acc_m_s2": round(float(acc_n.max()), 4),
        }
    if len(trajectories) > 1:
        rep = check_separation(trajectories, limits.min_separation_m, vehicle_ids=ids)
        summary["min_separation_m"] = round(float(rep.min_separation_m), 4)
    return summary
