"""Reading swarm input files: obstacles and custom formations (the only I/O of the swarm modules).

Obstacle file (JSON, ENU metres from the plan origin, up relative to the origin)::

    {"obstacles": [
        {"type": "sphere",   "center_enu_m": [e, n, u], "radius_m": r},
        {"type": "cylinder", "center_en_m": [e, n], "radius_m": r, "z_min_m": z0, "z_max_m": z1},
        {"type": "box",      "min_enu_m": [e, n, u], "max_enu_m": [e, n, u]},
        {"type": "ground",   "z_m": 0.0},
        {"type": "geofence", "polygon_en_m": [[e, n], ...], "z_min_m": z0, "z_max_m": z1}
    ]}

Custom formation file (JSON): ``{"offsets_enu_m": [[e, n, u], ...]}``, one row per slot.

Unknown keys, missing keys and wrong types raise `MissionFileError` naming the file and the
obstacle index or key.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mission.errors import MissionFileError, PlanError
from mission.files import parse_json, read_text_file
from mission.obstacles import Box, GeofenceWalls, Ground, Obstacle, Sphere, VerticalCylinder

_KINDS: dict[str, tuple[type, frozenset[str]]] = {
    "sphere": (Sphere, frozenset({"center_enu_m", "radius_m"})),
    "cylinder": (VerticalCylinder, frozenset({"center_en_m", "radius_m", "z_min_m", "z_max_m"})),
    "box": (Box, frozenset({"min_enu_m", "max_enu_m"})),
    "ground": (Ground, frozenset({"z_m"})),
    "geofence": (GeofenceWalls, frozenset({"polygon_en_m", "z_min_m", "z_max_m"})),
}


def _read_json(path: Path) -> object:
    """The file's JSON; MissionFileError naming it (unreadable, binary, syntax, nesting)."""
    return parse_json(read_text_file(path), str(path))


def obstacles_from_dict(doc: object, where: str = "obstacles") -> tuple[Obstacle, ...]:
    """Build obstacles from the parsed JSON document (see the module docstring)."""
    if not isinstance(doc, dict) or set(doc) != {"obstacles"}:
        keys = sorted(doc) if isinstance(doc, dict) else type(doc).__name__
        raise MissionFileError(f"{where}: expected an object with only key 'obstacles', got {keys}")
    items = doc["obstacles"]
    if not isinstance(items, list):
        raise MissionFileError(f"{where}: 'obstacles' must be a list")
    out: list[Obstacle] = []
    for i, item in enumerate(items):
        at = f"{where}: obstacles[{i}]"
        if not isinstance(item, dict) or "type" not in item:
            raise MissionFileError(f"{at}: expected an object with a 'type'")
        kind = item["type"]
        if kind not in _KINDS:
            raise MissionFileError(
                f"{at}: unknown type {kind!r} (expected one of {sorted(_KINDS)})"
            )
        cls, keys = _KINDS[kind]
        given = set(item) - {"type"}
        if given - keys:
            raise MissionFileError(f"{at}: unknown keys {sorted(given - keys)} for {kind}")
        required = keys - ({"z_m"} if kind == "ground" else set())
        if required - given:
            raise MissionFileError(f"{at}: missing keys {sorted(required - given)} for {kind}")
        for k in given:
            v = item[k]
            if isinstance(v, bool) or not isinstance(v, int | float | list):
                raise MissionFileError(f"{at}.{k}: expected a number or a list, got {v!r}")
        try:
            out.append(cls(**{k: item[k] for k in given}))
        except (PlanError, TypeError, ValueError) as e:
            raise MissionFileError(f"{at}: {e}") from e
    return tuple(out)


def load_obstacles(path: str | Path) -> tuple[Obstacle, ...]:
    """Read an obstacle JSON file (format in the module docstring)."""
    return obstacles_from_dict(_read_json(Path(path)), where=str(path))


def load_formation_file(path: str | Path) -> np.ndarray:
    """Read a custom formation: (k, 3) slot offsets in ENU metres."""
    doc = _read_json(Path(path))
    if not isinstance(doc, dict) or set(doc) != {"offsets_enu_m"}:
        keys = sorted(doc) if isinstance(doc, dict) else type(doc).__name__
        raise MissionFileError(
            f"{path}: expected an object with only key 'offsets_enu_m', got {keys}"
        )
    rows = doc["offsets_enu_m"]
    if not isinstance(rows, list) or not rows:
        raise MissionFileError(f"{path}: 'offsets_enu_m' must be a non-empty list")
    for i, r in enumerate(rows):
        ok = isinstance(r, list) and len(r) == 3
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in r)
        if not ok or not np.all(np.isfinite(np.asarray(r, dtype=float))):
            raise MissionFileError(
                f"{path}: offsets_enu_m[{i}]: expected 3 finite numbers, got {r!r}"
            )
    return np.asarray(rows, dtype=float)
