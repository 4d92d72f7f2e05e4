"""The high-level commander's planner of the simulated Crazyflie (setpoints from plans).

Like the firmware's planner it holds one active plan at a time and yields position, velocity and
acceleration setpoints for a time:
- `Smooth`: takeoff, land and go_to: a rest-to-rest 7th-order polynomial (zero velocity,
  acceleration and jerk at both ends) from the current setpoint to the goal;
- `PiecewisePoly`: an uploaded poly4d trajectory (pieces of 8 coefficients per axis in local time),
  optionally shifted to start at the current position (relative), time-scaled or reversed;
- `Hover`: hold a point.
Group masks: a command for group mask g concerns this Crazyflie when g == 0 (all) or g & mask != 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

POLY4D_FLOATS = 33
POLY4D_BYTES = 4 * POLY4D_FLOATS


def in_group(command_mask: int, my_mask: int) -> bool:
    return command_mask == 0 or (command_mask & my_mask) != 0


@dataclass(frozen=True)
class Setpoint:
    pos_m: np.ndarray
    vel_m_s: np.ndarray
    acc_m_s2: np.ndarray
    yaw_rad: float


class Hover:
    def __init__(self, pos_m: np.ndarray, yaw_rad: float) -> None:
        self.pos_m = np.array(pos_m, float)
        self.yaw_rad = yaw_rad

    def at(self, t_s: float) -> Setpoint:
        z = np.zeros(3)
        return Setpoint(self.pos_m.copy(), z, z.copy(), self.yaw_rad)

    def finished(self, t_s: float) -> bool:
        return True


class Smooth:
    """Rest-to-rest septic blend from `p0` to `p1` over `duration_s`, starting at `t0_s`."""

    def __init__(self, t0_s, p0, p1, yaw0, yaw1, duration_s: float) -> None:
        self.t0_s, self.p0, self.p1 = t0_s, np.array(p0, float), np.array(p1, float)
        self.yaw0, self.yaw1 = yaw0, yaw1
        self.duration_s = max(duration_s, 1e-3)

    def at(self, t_s: float) -> Setpoint:
        s = min(max((t_s - self.t0_s) / self.duration_s, 0.0), 1.0)
        b = 35 * s**4 - 84 * s**5 + 70 * s**6 - 20 * s**7
        db = (140 * s**3 - 420 * s**4 + 420 * s**5 - 140 * s**6) / self.duration_s
        ddb = (420 * s**2 - 1680 * s**3 + 2100 * s**4 - 840 * s**5) / self.duration_s**2
        d = self.p1 - self.p0
        return Setpoint(self.p0 + b * d, db * d, ddb * d, self.yaw0 + b * (self.yaw1 - self.yaw0))

    def finished(self, t_s: float) -> bool:
        return t_s >= self.t0_s + self.duration_s


def parse_poly4d(memory: bytes, offset: int, n_pieces: int) -> list[tuple[np.ndarray, float]]:
    """Pieces stored in trajectory memory: ((4, 8) coefficients x, y, z, yaw; duration s)."""
    end = offset + n_pieces * POLY4D_BYTES
    if offset < 0 or n_pieces <= 0 or end > len(memory):
        raise ValueError(f"poly4d trajectory at {offset} with {n_pieces} pieces exceeds memory")
    pieces = []
    for i in range(n_pieces):
        vals = struct.unpack_from("<33f", memory, offset + i * POLY4D_BYTES)
        coeffs = np.array(vals[:32], dtype=float).reshape(4, 8)
        duration = float(vals[32])
        if not (duration > 0 and math.isfinite(duration)) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"poly4d piece {i} at offset {offset} is invalid")
        pieces.append((coeffs, duration))
    return pieces


class PiecewisePoly:
    """An uploaded poly4d trajectory started at `t0_s` (time scale > 1 is slower)."""

    def __init__(self, t0_s, pieces, *, time_scale=1.0, reversed_=False, shift_m=None) -> None:
        self.t0_s = t0_s
        self.pieces = pieces
        self.time_scale = time_scale if time_scale > 0 else 1.0
        self.reversed = reversed_
        self.shift_m = np.zeros(3) if shift_m is None else np.array(shift_m, float)
        self.starts = np.concatenate([[0.0], np.cumsum([d for _, d in pieces])])
        self.total_s = float(self.starts[-1])

    def _eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        t = min(max(t, 0.0), self.total_s)
        i = int(min(np.searchsorted(self.starts, t, side="right") - 1, len(self.pieces) - 1))
        c, _ = self.pieces[i]
        tau = t - self.starts[i]
        k = np.arange(8)
        p = c @ (tau**k)
        v = c[:, 1:] @ (k[1:] * tau ** (k[1:] - 1))
        a = c[:, 2:] @ (k[2:] * (k[2:] - 1) * tau ** (k[2:] - 2))
        return p, v, a, float(p[3])

    def at(self, t_s: float) -> Setpoint:
        t = (t_s - self.t0_s) / self.time_scale
        if self.reversed:
            p, v, a, yaw = self._eval(self.total_s - t)
            v = -v
        else:
            p, v, a, yaw = self._eval(t)
        s = self.time_scale
        return Setpoint(p[:3] + self.shift_m, v[:3] / s, a[:3] / s**2, yaw)

    def start_position(self) -> np.ndarray:
        p, _, _, _ = self._eval(self.total_s if self.reversed else 0.0)
        return p[:3]

    def finished(self, t_s: float) -> bool:
        return (t_s - self.t0_s) / self.time_scale >= self.total_s
