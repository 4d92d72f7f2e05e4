"""Simulated Crazyflies speaking CRTP over UDP (see server.py for the URI scheme)."""

from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.crazyflie.vehicle import SimCrazyflie, SimEvent

__all__ = ["CrazyflieSimServer", "SimCrazyflie", "SimEvent"]
