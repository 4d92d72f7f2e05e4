"""Errors raised by the simulated vehicles.

    SimError (Exception)
    ├── SimConfigError       bad fleet / vehicle / fault specification
    └── DynamicsError        the dynamics backend failed (e.g. JSBSim model did not load)

`gcs_plugin.errors.DronePaintError` is registered as their common base.
"""

from __future__ import annotations


class SimError(Exception):
    """Base of all sim_harness errors."""


class SimConfigError(SimError, ValueError):
    """A fleet, vehicle or fault specification is invalid."""


class DynamicsError(SimError):
    """A dynamics backend failed."""
