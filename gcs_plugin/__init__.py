"""gcs_plugin: the ground station — vehicle links (PX4 via MAVSDK, Crazyflie via cflib + motion
capture), the swarm as one, live following, the operator session and its journal, the web console
and the `dronepaint` command line. The only package with asyncio and network I/O towards vehicles.

Exports load lazily (PEP 562) so that `dronepaint --help` does not start MAVSDK or cflib.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CommandDenied": "gcs_plugin.errors",
    "CrazyflieLink": "gcs_plugin.links.crazyflie",
    "DRONEPAINT_ERRORS": "gcs_plugin.errors",
    "DronePaintError": "gcs_plugin.errors",
    "DropoutPolicy": "gcs_plugin.swarm.fleet",
    "Journal": "gcs_plugin.operator.journal",
    "LinkError": "gcs_plugin.errors",
    "LinkTimeout": "gcs_plugin.errors",
    "LiveFollower": "gcs_plugin.operator.following",
    "MissionRejected": "gcs_plugin.errors",
    "MocapBridge": "gcs_plugin.links.mocap",
    "MocapReader": "gcs_plugin.links.mocap",
    "PX4Link": "gcs_plugin.links.px4",
    "Session": "gcs_plugin.operator.session",
    "SessionError": "gcs_plugin.errors",
    "SessionState": "gcs_plugin.operator.session",
    "SwarmController": "gcs_plugin.swarm.fleet",
    "SwarmError": "gcs_plugin.errors",
    "VehicleLink": "gcs_plugin.links.base",
    "VehicleResult": "gcs_plugin.swarm.fleet",
    "px4_links": "gcs_plugin.links.px4",
    "read_journal": "gcs_plugin.operator.journal",
    "replay": "gcs_plugin.operator.journal",
}

__all__ = sorted(_EXPORTS, key=lambda n: (0 if n.isupper() else 1 if n[0].isupper() else 2, n))


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'gcs_plugin' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return __all__
