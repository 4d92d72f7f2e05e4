"""`fly_summary.json` on disk: always valid JSON, never a crash on a NaN.

`write_json_atomic(path, obj)` writes `obj` with every non-finite float (NaN, ±inf, also inside
numpy scalars and arrays) as `null`, to a temporary file that is fsync'ed and renamed over
`path`: a reader (or a ground station killed mid-write) sees the previous complete summary or
the new one, never half of one.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np


def json_safe(obj):
    """A copy of `obj` with non-finite floats as None and numpy values as Python ones."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: Path, obj) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w") as fh:
        fh.write(json.dumps(json_safe(obj), indent=2, allow_nan=False))
        fh.flush()
        os.fsync(fh.fileno())
    tmp.replace(path)
