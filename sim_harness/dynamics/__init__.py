"""Vehicle dynamics backends: a synchronous `step(dt, thrust_cmd, yaw_cmd)` each.

`make_dynamics(name)` builds one by name ("pointmass" or "jsbsim").
"""

from __future__ import annotations

from sim_harness.dynamics.base import Dynamics, make_dynamics

__all__ = ["Dynamics", "make_dynamics"]
