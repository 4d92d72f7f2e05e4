"""Small builders shared by the mission tests (real pipeline pieces, no stand-ins)."""

from __future__ import annotations

import numpy as np

from mission.model import GeoPoint, Trajectory
from mission.resample import resample_equidistant
from mission.timing import time_path

ORIGIN = GeoPoint(47.397742, 8.545594, 488.0)

# the measured PX4 square: east-up plane 10 m north of home, (east, up) corners
SQUARE_ENU = np.array([[-3, 10, 8], [3, 10, 8], [3, 10, 14], [-3, 10, 14], [-3, 10, 8]], float)


def timed(poly: np.ndarray, speed=1.0, acc=1.5, spacing=0.05, light=True) -> Trajectory:
    p, _ = resample_equidistant(np.asarray(poly, float), spacing)
    t = time_path(p, speed, acc)
    return Trajectory(t_s=t, pos_enu_m=p, light_on=np.full(len(t), light))


def circle_enu(radius=2.0, n=2000, center=(0.0, 10.0, 10.0)) -> np.ndarray:
    th = np.linspace(0, 2 * np.pi, n)
    c = np.array(center)
    return np.column_stack([c[0] + radius * np.cos(th), np.full(n, c[1]),
                            c[2] + radius * np.sin(th)])
