"""sim_harness: simulated PX4-like vehicles on real MAVLink over UDP (PX4 SITL ports), their
dynamics (point-mass and JSBSim), fault injection, simulated Crazyflies (CRTP over UDP) and a
simulated motion-capture feed. Imports neither `mission` nor `gcs_plugin`.

Exports load lazily (PEP 562): `gcs_plugin.errors` imports `sim_harness.errors`, and every CLI
run would otherwise pay for pymavlink and numpy.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Autopilot": "sim_harness.autopilot",
    "AutopilotEvent": "sim_harness.autopilot",
    "CrazyflieSimServer": "sim_harness.crazyflie.server",
    "DynamicsError": "sim_harness.errors",
    "Fleet": "sim_harness.fleet",
    "PX4Mode": "sim_harness.autopilot",
    "SimConfigError": "sim_harness.errors",
    "SimError": "sim_harness.errors",
    "SimMocapFeed": "sim_harness.mocap_feed",
    "SimVehicle": "sim_harness.sim_vehicle",
    "VehicleFaults": "sim_harness.faults",
    "grid_homes": "sim_harness.fleet",
    "parse_fault_spec": "sim_harness.faults",
}

__all__ = sorted(_EXPORTS, key=lambda n: (0 if n.isupper() else 1 if n[0].isupper() else 2, n))


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sim_harness' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return __all__
