"""The web console: what the operator sees (camera, gesture, session, drawing, swarm) and a few
buttons, served by the ground station over HTTP + WebSocket (see `server.ConsoleServer`)."""

from gcs_plugin.operator.console.model import ConsoleModel, VehicleView
from gcs_plugin.operator.console.server import ConsoleServer

__all__ = ["ConsoleModel", "ConsoleServer", "VehicleView"]
