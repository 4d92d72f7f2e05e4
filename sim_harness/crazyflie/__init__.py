"""Simulated Crazyflies speaking CRTP over UDP (see server.py for the URI scheme).

server.py: the UDP sockets and the clocked worker; crtp.py: the framing; vehicle.py: one drone's
state and physics step; services/: its CRTP ports, one module each; toc.py: parameter and log
tables; ring.py: the LED ring; planner.py: high-level commander plans; body.py: body and battery.
"""

from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.crazyflie.vehicle import SimCrazyflie, SimEvent

__all__ = ["CrazyflieSimServer", "SimCrazyflie", "SimEvent"]
