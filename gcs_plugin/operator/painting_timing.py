"""The painting's timing around the swarm planner (pure functions on `mission.model.Trajectory`).

- `rest_to_rest`: before the planner, the drawing re-timed as PX4 can follow it (stop at corners),
  so the times the planner verifies are the flown ones (offboard only).
- `hold_first`: before the planner, a hover at the first point so every drone has settled there.
- `lead_in`: after the planner, each drone's light-off leg from where it hovers to its start,
  the same duration for all (the verified relative timing is kept).
"""

from __future__ import annotations

import numpy as np

from mission.model import Trajectory
from mission.setpoints import offboard_setpoints


def lead_in(traj: Trajectory, start_enu_m: np.ndarray, dt: float) -> Trajectory:
    """Prepend a straight light-off leg of `dt` seconds from `start_enu_m` to the first point.

    Every drone gets the same `dt`, so the verified plan's timing (and separation) is kept.
    """
    t = np.concatenate([[traj.t_s[0] - dt], traj.t_s])
    p = np.vstack([start_enu_m, traj.pos_enu_m])
    lo = np.concatenate([[False], traj.light_on])
    lo[1] = False
    c = np.vstack([traj.color_rgb[:1], traj.color_rgb])
    return Trajectory(t_s=t - t[0], pos_enu_m=p, light_on=lo, color_rgb=c)


def rest_to_rest(traj: Trajectory, rate_hz: float, max_acc_m_s2: float) -> Trajectory:
    """The trajectory re-timed as PX4 can follow it: from rest to rest between corners.

    Done before the swarm planner, so the verified plan already has the feasible timing and
    streaming it unchanged keeps the drones' relative timing. Colour: each stroke's own.
    """
    sched = offboard_setpoints(traj, rate_hz=rate_hz, profile="rest_to_rest",
                               max_acc_m_s2=max_acc_m_s2)
    # colour of the nearest original sample
    d = np.linalg.norm(sched.pos_enu_m[:, None, :] - traj.pos_enu_m[None, ::5, :], axis=2)
    color = traj.color_rgb[::5][d.argmin(axis=1)]
    keep = np.concatenate([[True], np.diff(sched.t_s) > 1e-9])
    return Trajectory(t_s=sched.t_s[keep], pos_enu_m=sched.pos_enu_m[keep],
                      light_on=np.asarray(sched.light_on)[keep], color_rgb=color[keep])


def hold_first(traj: Trajectory, hold_s: float) -> Trajectory:
    """Hover `hold_s` at the first point (light off) so every drone has settled there, whatever
    its transit from home, before the painting starts."""
    if hold_s <= 0:
        return traj
    t = np.concatenate([[0.0], traj.t_s - traj.t_s[0] + hold_s])
    lo = np.concatenate([[False], traj.light_on])
    lo[1] = False
    return Trajectory(t_s=t, pos_enu_m=np.vstack([traj.pos_enu_m[:1], traj.pos_enu_m]),
                      light_on=lo, color_rgb=np.vstack([traj.color_rgb[:1], traj.color_rgb]))
