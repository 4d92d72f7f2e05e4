"""The interface between the position controller and a dynamics backend.

The controller commands a specific thrust vector `thrust_cmd_ned_m_s2` (what the rotors must
produce per unit mass, NED; hovering is (0, 0, -g)) and a yaw. A backend turns it into attitude
and thrust with its own lags, integrates the motion including gravity, drag relative to the air
(wind) and ground contact, and exposes the true state as plain floats (NED from home, metres).
Ground is the plane d = 0 (home altitude).
"""

from __future__ import annotations

from typing import Protocol

from sim_harness.errors import SimConfigError


class Dynamics(Protocol):
    """A rigid body the autopilot flies. All state in NED from home (m, m/s, m/s^2, rad)."""

    pn: float
    pe: float
    pd: float
    vn: float
    ve: float
    vd: float
    roll: float
    pitch: float
    yaw: float
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    on_ground: bool

    def step(
        self,
        dt_s: float,
        thrust_cmd_ned_m_s2: tuple[float, float, float],
        yaw_cmd_rad: float,
        motors_on: bool,
    ) -> None:
        """Advance `dt_s` seconds. With `motors_on` False the rotors give no thrust."""
        ...

    def set_wind(self, wind_ned_m_s: tuple[float, float, float]) -> None:
        """Steady wind (the air's velocity, NED m/s)."""
        ...


def make_dynamics(
    name: str, *, wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> Dynamics:
    """Build a backend by name: "pointmass" or "jsbsim"."""
    if name == "pointmass":
        from sim_harness.dynamics.pointmass import PX4_THRUST_TAU_S, PX4_TILT_TAU_S, PointMass

        dyn: Dynamics = PointMass(tilt_tau_s=PX4_TILT_TAU_S, thrust_tau_s=PX4_THRUST_TAU_S)
    elif name == "jsbsim":
        from sim_harness.dynamics.jsbsim_backend import JSBSimQuad

        dyn = JSBSimQuad()
    else:
        raise SimConfigError(f"unknown dynamics {name!r}: use 'pointmass' or 'jsbsim'")
    dyn.set_wind(wind_ned_m_s)
    return dyn
