"""The mission package's only I/O: drawing JSON, QGroundControl .plan and QGC WPL 110 files.

Text is produced and parsed by pure `*_to_text` / `*_from_text` functions; `read_*` / `write_*`
wrap them with a path. Every parse error is a MissionFileError naming the file and the key or
line.

Why one module of ~430 lines: its one job is the mission files' text, and the four formats share
the validators (`_req`, `_f`, `_list_at`, `_is_number`) that make every error name the file and
the key; a geofence is also read from a .plan's polygon. Split it by format if it grows further.

Drawing JSON::

    {"image_size_px": [W, H],
     "strokes": [{"t_s": [...], "points_px": [[u, v], ...],
                  "depth_m": [...] (optional), "color_rgb": [r, g, b] (optional)}]}

QGC .plan (version 1, mission version 2, firmwareType 12 = PX4, vehicleType 2 = quadrotor):
items are `SimpleItem`s with `params` [p1, p2, p3, p4, lat°, lon°, alt]; frames are written as
QGC does, without the _INT suffix (GLOBAL 0 for our GLOBAL_INT 5, GLOBAL_RELATIVE_ALT 3 for 6;
MISSION 2 stays), and mapped back on import; lat/lon are written as degrees = x / 1e7 (exact
in float64, so x comes back as the same int). `plannedHomePosition` is [lat, lon, alt AMSL].
NaN parameters are written as null (QGC's convention) and read back as NaN.

QGC WPL 110: tab-separated lines `seq current frame command p1 p2 p3 p4 lat lon alt
autocontinue`. Line 0 is the home position (as QGC and Mission Planner write it); mission items
follow with seq = item seq + 1. Floats are written with repr() so they re-read exactly.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mission.config import Geofence
from mission.errors import MissionFileError, PlanError
from mission.model import Drawing, GeoPoint, MissionItem, Stroke

# MISSION_ITEM_INT frames ↔ the float-coordinate frames files use
_TO_FILE_FRAME = {5: 0, 6: 3, 2: 2, 10: 10, 11: 11}
_FROM_FILE_FRAME = {0: 5, 3: 6, 2: 2, 10: 10, 11: 11, 5: 5, 6: 6}
_GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}


# ----------------------------------------------------------------------------- drawings
_DRAWING_KEYS = {"image_size_px", "strokes"}
_STROKE_KEYS = {"t_s", "points_px", "depth_m", "color_rgb"}


def drawing_from_dict(d: object, source: str = "<drawing>") -> Drawing:
    """Build a Drawing from parsed JSON; unknown or missing keys raise MissionFileError."""
    if not isinstance(d, dict):
        raise MissionFileError(f"{source}: top level must be an object")
    unknown = set(d) - _DRAWING_KEYS
    if unknown:
        raise MissionFileError(f"{source}: unknown key(s) {sorted(unknown)}")
    for k in _DRAWING_KEYS:
        if k not in d:
            raise MissionFileError(f"{source}: missing key {k!r}")
    size = d["image_size_px"]
    if not (isinstance(size, list) and len(size) == 2 and all(type(x) is int for x in size)):
        raise MissionFileError(f"{source}: image_size_px must be [W, H] integers, got {size!r}")
    if not isinstance(d["strokes"], list):
        raise MissionFileError(f"{source}: strokes must be a list")
    strokes = []
    for i, s in enumerate(d["strokes"]):
        where = f"{source}: strokes[{i}]"
        if not isinstance(s, dict):
            raise MissionFileError(f"{where} must be an object")
        unknown = set(s) - _STROKE_KEYS
        if unknown:
            raise MissionFileError(f"{where}: unknown key(s) {sorted(unknown)}")
        for k in ("t_s", "points_px"):
            if k not in s:
                raise MissionFileError(f"{where}: missing key {k!r}")
        t = _numbers(s["t_s"], f"{where}.t_s")
        p = _pairs(s["points_px"], f"{where}.points_px")
        depth = None if s.get("depth_m") is None else _numbers(s["depth_m"], f"{where}.depth_m")
        color = s.get("color_rgb", [255, 255, 255])
        if not (isinstance(color, list) and len(color) == 3
                and all(type(c) is int and 0 <= c <= 255 for c in color)):
            raise MissionFileError(f"{where}: color_rgb must be 3 integers 0..255, got {color!r}")
        if t.ndim != 1 or p.ndim != 2 or p.shape[1] != 2:
            raise MissionFileError(f"{where}: t_s must be a list of numbers and points_px a list "
                                   f"of [u, v] pairs")
        strokes.append(Stroke(t_s=t, points_px=p, depth_m=depth, color_rgb=tuple(color)))
    return Drawing(image_size_px=(size[0], size[1]), strokes=tuple(strokes))


def _is_number(x: object) -> bool:
    """A JSON number: int or float, not a bool (which Python counts as an int), not a string."""
    return type(x) is int or type(x) is float


def _floats(v: list, where: str) -> np.ndarray:
    try:
        return np.asarray(v, dtype=float)
    except OverflowError:
        raise MissionFileError(f"{where}: a number is too large for a float") from None


def _numbers(v: object, where: str) -> np.ndarray:
    """A JSON list of numbers as (N,) floats; anything else names the first bad element."""
    if not isinstance(v, list):
        raise MissionFileError(f"{where}: must be a list of numbers, got {type(v).__name__}")
    for j, x in enumerate(v):
        if not _is_number(x):
            raise MissionFileError(f"{where}[{j}]: expected a number, got {x!r:.40}")
    return _floats(v, where)


def _pairs(v: object, where: str) -> np.ndarray:
    """A JSON list of [u, v] number pairs as (N, 2) floats."""
    if not isinstance(v, list):
        raise MissionFileError(f"{where}: must be a list of [u, v] pairs, got {type(v).__name__}")
    for j, x in enumerate(v):
        if not (type(x) is list and len(x) == 2 and _is_number(x[0]) and _is_number(x[1])):
            raise MissionFileError(f"{where}[{j}]: expected [u, v] (two numbers), got {x!r:.40}")
    return _floats(v, where).reshape(-1, 2)


def drawing_to_dict(drawing: Drawing) -> dict:
    out = []
    for s in drawing.strokes:
        d: dict = {"t_s": s.t_s.tolist(), "points_px": s.points_px.tolist()}
        if s.depth_m is not None:
            d["depth_m"] = s.depth_m.tolist()
        d["color_rgb"] = [int(c) for c in s.color_rgb]
        out.append(d)
    return {"image_size_px": list(drawing.image_size_px), "strokes": out}


def read_drawing(path: str | Path) -> Drawing:
    """Read a drawing JSON file (format in the module doc)."""
    return drawing_from_dict(_load_json(path), str(path))


def write_drawing(path: str | Path, drawing: Drawing) -> None:
    Path(path).write_text(json.dumps(drawing_to_dict(drawing)) + "\n")


def _load_json(path: str | Path) -> object:
    return parse_json(read_text_file(path), str(path))


def read_text_file(path: str | Path) -> str:
    """The file as UTF-8 text; MissionFileError naming the file when it cannot be read or is
    not text (a binary file)."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise MissionFileError(f"{path}: not a UTF-8 text file (byte {exc.start}: "
                               f"{exc.reason})") from None


def parse_json(text: str, source: str) -> object:
    """json.loads with every failure a MissionFileError naming `source`: syntax errors (line,
    column), numbers Python refuses (over 4300 digits) and nesting deeper than the parser's
    recursion limit (a file of 100,000 brackets)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{source}: invalid JSON at line {exc.lineno} column "
                               f"{exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise MissionFileError(f"{source}: invalid JSON: nested too deeply") from None
    except ValueError as exc:
        raise MissionFileError(f"{source}: invalid JSON: {exc}") from None


# ----------------------------------------------------------------------------- QGC .plan
@dataclass(frozen=True)
class PlanFile:
    """What a .plan file holds: mission items, home, speeds, fence polygons and rally points."""

    items: tuple[MissionItem, ...]
    home: GeoPoint
    cruise_speed_m_s: float
    hover_speed_m_s: float
    fence_polygons: tuple[tuple[tuple[float, float], ...], ...] = ()
    rally_points: tuple[tuple[float, float, float], ...] = ()
    # the vehicle's MAVLink address (`mission.networks`): (network, system id); None in files
    # written before networks (network 0, the vehicle id as system id)
    mavlink: tuple[int, int] | None = None


def _num(v: float) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else v


def _item_to_plan(it: MissionItem) -> dict:
    if it.frame not in _TO_FILE_FRAME:
        raise MissionFileError(f"item {it.seq}: frame {it.frame} cannot be written to a .plan")
    glob = it.frame in _GLOBAL_FRAMES
    lat = it.x / 1e7 if glob else float(it.x)
    lon = it.y / 1e7 if glob else float(it.y)
    return {"type": "SimpleItem", "autoContinue": bool(it.autocontinue), "command": it.command,
            "doJumpId": it.seq + 1, "frame": _TO_FILE_FRAME[it.frame],
            "params": [_num(it.param1), _num(it.param2), _num(it.param3), _num(it.param4),
                       lat, lon, _num(it.z)]}


def plan_to_text(items: tuple[MissionItem, ...] | list[MissionItem], home: GeoPoint,
                 cruise_speed_m_s: float, hover_speed_m_s: float,
                 fence_polygons: tuple = (), rally_points: tuple = (),
                 mavlink: tuple[int, int] | None = None) -> str:
    """A QGroundControl .plan JSON document for the items (see module doc); `mavlink` =
    (network, system id) adds the vehicle's address (`"mavlink": {"network", "systemId"}`,
    a key QGroundControl ignores)."""
    doc = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "DronePaint",
        "mission": {
            "version": 2,
            "firmwareType": 12,
            "vehicleType": 2,
            "cruiseSpeed": cruise_speed_m_s,
            "hoverSpeed": hover_speed_m_s,
            "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_amsl_m],
            "items": "@ITEMS@",
        },
        "geoFence": {"version": 2, "circles": [],
                     "polygons": [{"inclusion": True, "version": 1,
                                   "polygon": [[float(a), float(b)] for a, b in poly]}
                                  for poly in fence_polygons]},
        "rallyPoints": {"version": 2, "points": [[float(v) for v in p] for p in rally_points]},
    }
    if mavlink is not None:
        doc["mavlink"] = {"network": int(mavlink[0]), "systemId": int(mavlink[1])}
    # one item per line: json's fast C encoder runs only without `indent`
    body = json.dumps([_item_to_plan(it) for it in items], allow_nan=False)[1:-1]
    body = body.replace("}, {", "},\n        {")  # items hold no nested objects
    head = json.dumps(doc, indent=2, allow_nan=False)
    return head.replace('"@ITEMS@"', f"[\n        {body}\n      ]" if body else "[]") + "\n"


def _req(d: dict, key: str, where: str, kind: type | tuple[type, ...]) -> object:
    if not isinstance(d, dict) or key not in d:
        raise MissionFileError(f"{where}: missing key {key!r}")
    v = d[key]
    if not isinstance(v, kind) or (isinstance(v, bool) and kind in (int, float, (int, float))):
        raise MissionFileError(f"{where}.{key}: unexpected value {v!r}")
    return v


def _f(v: object, where: str) -> float:
    if v is None:
        return float("nan")
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise MissionFileError(f"{where}: expected a number, got {v!r:.40}")
    try:
        return float(v)
    except OverflowError:
        raise MissionFileError(f"{where}: number too large for a float") from None


def _xy_int(a: float, b: float, frame: int, where: str) -> tuple[int, int]:
    """MISSION_ITEM_INT x, y of a file's (lat°, lon°) or local (x, y): degE7 for global frames.
    A global coordinate must be a finite latitude/longitude; a local one, finite or NaN (0)."""
    if frame in _GLOBAL_FRAMES:
        if not (math.isfinite(a) and math.isfinite(b) and abs(a) <= 90 and abs(b) <= 180):
            raise MissionFileError(f"{where}: latitude/longitude ({a!r}, {b!r}) is not a "
                                   f"position")
        return round(a * 1e7), round(b * 1e7)
    if not all(math.isfinite(v) or math.isnan(v) for v in (a, b)) or max(abs(a), abs(b)) > 2**31:
        raise MissionFileError(f"{where}: x, y ({a!r}, {b!r}) out of range")
    return (0 if math.isnan(a) else round(a)), (0 if math.isnan(b) else round(b))


def _list_at(d: object, key: str, where: str) -> list:
    """d[key] if it is a list, [] when absent; MissionFileError otherwise."""
    v = d.get(key, []) if isinstance(d, dict) else []
    if not isinstance(v, list):
        raise MissionFileError(f"{where}.{key}: must be a list, got {type(v).__name__}")
    return v


def plan_from_text(text: str, source: str = "<plan>") -> PlanFile:
    """Parse a QGroundControl .plan document (SimpleItems only)."""
    doc = parse_json(text, source)
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise MissionFileError(f"{source}: fileType must be \"Plan\"")
    if doc.get("version") != 1:
        raise MissionFileError(f"{source}: version must be 1, got {doc.get('version')!r}")
    m = _req(doc, "mission", source, dict)
    if m.get("version") != 2:
        raise MissionFileError(f"{source}: mission.version must be 2, got {m.get('version')!r}")
    home = _req(m, "plannedHomePosition", f"{source}: mission", list)
    if len(home) != 3:
        raise MissionFileError(f"{source}: mission.plannedHomePosition must be [lat, lon, alt]")
    hp = [_f(v, f"{source}: mission.plannedHomePosition") for v in home]
    items = []
    for i, js in enumerate(_req(m, "items", f"{source}: mission", list)):
        where = f"{source}: mission.items[{i}]"
        if not isinstance(js, dict) or js.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: only SimpleItem is supported")
        cmd = _req(js, "command", where, int)
        frame = _req(js, "frame", where, int)
        params = _req(js, "params", where, list)
        auto = _req(js, "autoContinue", where, bool)
        if len(params) != 7:
            raise MissionFileError(f"{where}.params: needs 7 values, has {len(params)}")
        if frame not in _FROM_FILE_FRAME:
            raise MissionFileError(f"{where}.frame: unsupported frame {frame}")
        p = [_f(v, f"{where}.params") for v in params]
        f_int = _FROM_FILE_FRAME[frame]
        x, y = _xy_int(p[4], p[5], f_int, f"{where}.params")
        items.append(MissionItem(seq=i, frame=f_int, command=cmd, param1=p[0], param2=p[1],
                                 param3=p[2], param4=p[3], x=x, y=y, z=p[6],
                                 autocontinue=auto, current=(i == 0)))
    polys: list[tuple] = []
    for j, poly in enumerate(_list_at(doc.get("geoFence"), "polygons", f"{source}: geoFence")):
        where = f"{source}: geoFence.polygons[{j}]"
        pts = _req(poly, "polygon", where, list)
        try:
            polys.append(tuple((float(a), float(b)) for a, b in pts))
        except (TypeError, ValueError, OverflowError):
            raise MissionFileError(f"{where}.polygon: expected [[lat, lon], ...]") from None
    rally: list[tuple] = []
    for j, pt in enumerate(_list_at(doc.get("rallyPoints"), "points", f"{source}: rallyPoints")):
        if not (isinstance(pt, list) and len(pt) == 3):
            raise MissionFileError(f"{source}: rallyPoints.points[{j}]: expected [lat, lon, alt]")
        rally.append(tuple(_f(v, f"{source}: rallyPoints.points[{j}]") for v in pt))
    return PlanFile(items=tuple(items), home=GeoPoint(*hp),
                    cruise_speed_m_s=_f(m.get("cruiseSpeed", 0.0), f"{source}: cruiseSpeed"),
                    hover_speed_m_s=_f(m.get("hoverSpeed", 0.0), f"{source}: hoverSpeed"),
                    fence_polygons=tuple(polys), rally_points=tuple(rally),
                    mavlink=_mavlink_address(doc, source))


def _mavlink_address(doc: dict, source: str) -> tuple[int, int] | None:
    """The file's `"mavlink": {"network", "systemId"}` as (network, system id), or None."""
    if "mavlink" not in doc:
        return None
    from mission.networks import check_address

    where = f"{source}: mavlink"
    d = _req(doc, "mavlink", source, dict)
    try:
        a = check_address(d.get("network"), d.get("systemId"), where)
    except PlanError as exc:  # a file error here
        raise MissionFileError(str(exc)) from None
    return a.network, a.system_id


def read_plan(path: str | Path) -> PlanFile:
    return plan_from_text(read_text_file(path), str(path))


# ----------------------------------------------------------------------------- QGC WPL 110
def wpl_to_text(items: tuple[MissionItem, ...] | list[MissionItem], home: GeoPoint) -> str:
    """A `QGC WPL 110` file: line 0 the home position, then the items (seq + 1)."""
    lines = ["QGC WPL 110",
             "\t".join(["0", "1", "0", "16", "0.0", "0.0", "0.0", "0.0", repr(home.lat_deg),
                        repr(home.lon_deg), repr(float(home.alt_amsl_m)), "1"])]
    for it in items:
        if it.frame not in _TO_FILE_FRAME:
            raise MissionFileError(f"item {it.seq}: frame {it.frame} cannot be written to WPL")
        glob = it.frame in _GLOBAL_FRAMES
        lat = it.x / 1e7 if glob else float(it.x)
        lon = it.y / 1e7 if glob else float(it.y)
        lines.append(f"{it.seq + 1}\t0\t{_TO_FILE_FRAME[it.frame]}\t{it.command}\t"
                     f"{float(it.param1)!r}\t{float(it.param2)!r}\t{float(it.param3)!r}\t"
                     f"{float(it.param4)!r}\t{lat!r}\t{lon!r}\t{float(it.z)!r}\t"
                     f"{1 if it.autocontinue else 0}")
    return "\n".join(lines) + "\n"


def wpl_from_text(text: str, source: str = "<wpl>") -> tuple[GeoPoint, tuple[MissionItem, ...]]:
    """Parse a `QGC WPL 110` file into (home, items); line 0 is home."""
    rows = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1)
            if ln.strip() and not ln.startswith("#")]
    if not rows or rows[0][1].strip() != "QGC WPL 110":
        raise MissionFileError(f"{source}, line 1: expected the header 'QGC WPL 110'")
    home: GeoPoint | None = None
    items: list[MissionItem] = []
    for n, ln in rows[1:]:
        a = ln.split()
        if len(a) != 12:
            raise MissionFileError(f"{source}, line {n}: expected 12 fields, found {len(a)}")
        try:
            seq, _current, frame, cmd = (int(v) for v in a[:4])
            p = [float(v) for v in a[4:11]]
            auto = int(a[11])
        except ValueError as exc:
            raise MissionFileError(f"{source}, line {n}: {exc}") from None
        expected = 0 if home is None else len(items) + 1
        if seq != expected:
            raise MissionFileError(f"{source}, line {n}: sequence number {seq}, expected "
                                   f"{expected}")
        if home is None:
            home = GeoPoint(p[4], p[5], p[6])
            continue
        if frame not in _FROM_FILE_FRAME:
            raise MissionFileError(f"{source}, line {n}: unsupported frame {frame}")
        f_int = _FROM_FILE_FRAME[frame]
        x, y = _xy_int(p[4], p[5], f_int, f"{source}, line {n}")
        items.append(MissionItem(seq=seq - 1, frame=f_int, command=cmd, param1=p[0], param2=p[1],
                                 param3=p[2], param4=p[3], x=x, y=y, z=p[6],
                                 autocontinue=bool(auto), current=(seq == 1)))
    if home is None:
        raise MissionFileError(f"{source}: no home line (line 0) found")
    return home, tuple(items)


def read_wpl(path: str | Path) -> tuple[GeoPoint, tuple[MissionItem, ...]]:
    return wpl_from_text(read_text_file(path), str(path))


# ----------------------------------------------------------------------------- geofence
_FENCE_KEYS = {"polygon_latlon_deg", "min_alt_rel_home_m", "max_alt_rel_home_m"}


def read_geofence(path: str | Path) -> Geofence:
    """A geofence from JSON `{"polygon_latlon_deg": [[lat, lon], ...], "min_alt_rel_home_m": m,
    "max_alt_rel_home_m": m}` (altitudes optional) or from a QGC .plan's first inclusion polygon.
    """
    d = _load_json(path)
    if isinstance(d, dict) and d.get("fileType") == "Plan":
        plan = plan_from_text(json.dumps(d), str(path))
        if not plan.fence_polygons:
            raise MissionFileError(f"{path}: the .plan has no geofence polygon")
        return _fence(plan.fence_polygons[0], {}, str(path))
    if not isinstance(d, dict):
        raise MissionFileError(f"{path}: top level must be an object")
    unknown = set(d) - _FENCE_KEYS
    if unknown:
        raise MissionFileError(f"{path}: unknown key(s) {sorted(unknown)}")
    if "polygon_latlon_deg" not in d:
        raise MissionFileError(f"{path}: missing key 'polygon_latlon_deg'")
    return _fence(d["polygon_latlon_deg"], d, str(path))


def _fence(poly: object, d: dict, where: str) -> Geofence:
    if not (isinstance(poly, list | tuple) and all(
            isinstance(p, list | tuple) and len(p) == 2 and all(map(_is_number, p))
            for p in poly)):
        raise MissionFileError(f"{where}: polygon must be [[lat, lon], ...] (numbers)")
    try:
        pts = tuple((float(a), float(b)) for a, b in poly)
    except OverflowError:
        raise MissionFileError(f"{where}: polygon must be [[lat, lon], ...]") from None
    if len(pts) < 3 or not all(math.isfinite(v) for p in pts for v in p):
        raise MissionFileError(f"{where}: polygon needs at least 3 finite [lat, lon] vertices")
    kw = {}
    for k in ("min_alt_rel_home_m", "max_alt_rel_home_m"):
        if k in d:
            kw[k] = _f(d[k], f"{where}: {k}")
    fence = Geofence(polygon_latlon_deg=pts, **kw)
    if not fence.max_alt_rel_home_m > fence.min_alt_rel_home_m:
        raise MissionFileError(f"{where}: max_alt_rel_home_m must exceed min_alt_rel_home_m")
    return fence
