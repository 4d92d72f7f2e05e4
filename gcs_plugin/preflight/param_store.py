"""The vehicle's own PX4 parameters, saved to a file before `dronepaint fly` tunes it, so that a
ground station that dies mid-show (kill -9, power cut) never loses them.

File: `DIR/params_saved_sys<SYSID>.json` (DIR = `fly --params-dir`, default the plan folder: the
folder a show is flown from again; `params_saved_net<N>_sys<SYSID>.json` on MAVLink networks other
than 0, where the same system id is another vehicle), one per vehicle, written atomically (temp
file, fsync, rename) BEFORE the first parameter is set:

    {"system_id": 1, "vehicle": "px4:1", "saved": {NAME: the vehicle's own value},
     "tuned": {NAME: the value fly set}, "t_unix_s": ...}

It is removed once every saved value was written back. A file still present at the next run
means that run was interrupted: `prepare_tuning` reads the vehicle's current values and, for
every parameter still carrying our tuned value, writes the saved value back first — so our
tuning is never taken for the vehicle's own value. A parameter whose current value differs from
our tuning was changed since by someone else: that value is kept as the vehicle's own. System
ids are the key because PX4 SITL and `dronepaint sim` report no hardware UID; a show's vehicles
have distinct ids.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from gcs_plugin.errors import LinkError


@dataclass(frozen=True)
class TuningPrep:
    """What `prepare_tuning` found and did."""

    own_values: dict[str, float]          # the vehicle's own values of the parameters to tune
    restored_from_file: dict[str, float]  # written back from an interrupted run's file
    path: Path


def saved_params_path(params_dir: Path, system_id: int, network: int = 0) -> Path:
    net = f"net{int(network)}_" if network else ""
    return Path(params_dir) / f"params_saved_{net}sys{int(system_id)}.json"


def _same(a: float, b: float) -> bool:
    return math.isclose(float(a), float(b), rel_tol=1e-5, abs_tol=1e-6)


def read_saved(path: Path) -> dict | None:
    """The saved file, or None when there is none; an unreadable one is a LinkError (never
    guessed over: the vehicle's own values may be in it)."""
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise LinkError(path.stem.removeprefix("params_saved_"), "read saved params",
                        f"{path}: {exc}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("saved"), dict):
        raise LinkError("?", "read saved params", f"{path}: no 'saved' table")
    return doc


def write_saved(path: Path, doc: Mapping) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    with tmp.open("w") as fh:
        fh.write(json.dumps(doc, indent=2, allow_nan=False))
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)


async def prepare_tuning(link, params: Mapping[str, float], params_dir: Path,
                         timeout_s: float = 10.0) -> TuningPrep:
    """Before tuning: restore what an interrupted run left, then save the vehicle's own values of
    `params` (plus any the old file held) to the file. Raises LinkError (nothing is tuned)."""
    path = saved_params_path(params_dir, link.system_id, getattr(link, "network", 0))
    old = read_saved(path)
    restored: dict[str, float] = {}
    keep_saved: dict[str, float] = {}
    if old is not None:
        tuned = old.get("tuned", {})
        for name, saved in old["saved"].items():
            current = await link.get_param(name, timeout_s)
            if name in tuned and _same(current, tuned[name]) and not _same(current, saved):
                await link.set_param(name, float(saved), timeout_s)
                restored[name] = float(saved)
            keep_saved[name] = float(saved) if name in restored else float(current)
    own = {}
    for name in params:
        own[name] = keep_saved[name] if name in keep_saved else \
            float(await link.get_param(name, timeout_s))
    # on a worker thread: an fsync can block for a second on a busy disk, and 300 vehicles'
    # files written from the event loop starved every other vehicle's parameter answers
    await asyncio.to_thread(write_saved, path, {
        "system_id": link.system_id, "network": getattr(link, "network", 0),
        "vehicle": link.name, "saved": own, "tuned": {k: float(v) for k, v in params.items()},
        "t_unix_s": time.time()})
    return TuningPrep(own, restored, path)


def forget_saved(path: Path) -> None:
    """Every saved value is back on the vehicle: the file has done its job."""
    Path(path).unlink(missing_ok=True)
