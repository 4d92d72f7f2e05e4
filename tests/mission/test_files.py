import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp

from mission.config import PlanConfig
from mission.errors import MissionFileError
from mission.files import (
    drawing_from_dict,
    plan_from_text,
    plan_to_text,
    read_drawing,
    read_geofence,
    read_plan,
    read_wpl,
    wpl_from_text,
    wpl_to_text,
    write_drawing,
)
from mission.model import GeoPoint, MissionItem
from mission.pipeline import plan_drawing
from tests.mission.helpers import ORIGIN

EXAMPLE = "mission/examples/square_circle.json"


@pytest.fixture(scope="module")
def planned():
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / EXAMPLE
    d = read_drawing(path)
    return d, plan_drawing(d, PlanConfig(origin=ORIGIN, altitude_frame=6)).missions[0]


def test_plan_round_trip_is_exact(planned, tmp_path):
    _, vm = planned
    fence = (((47.3970, 8.5440), (47.3990, 8.5440), (47.3990, 8.5470), (47.3970, 8.5470)),)
    text = plan_to_text(vm.items, vm.home, 1.0, 0.5, fence, ((47.398, 8.545, 20.0),))
    doc = json.loads(text)
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 12, 2)
    assert m["plannedHomePosition"] == [vm.home.lat_deg, vm.home.lon_deg, vm.home.alt_amsl_m]
    assert all(i["type"] == "SimpleItem" and len(i["params"]) == 7 for i in m["items"])
    assert [i["doJumpId"] for i in m["items"]] == list(range(1, len(vm.items) + 1))
    p = tmp_path / "v.plan"
    p.write_text(text)
    back = read_plan(p)
    assert back.items == vm.items
    assert back.home == vm.home
    assert back.fence_polygons == fence
    assert back.rally_points == ((47.398, 8.545, 20.0),)
    assert plan_to_text(back.items, back.home, 1.0, 0.5, fence,
                        back.rally_points) == text


def test_nan_params_round_trip_as_null():
    it = MissionItem(seq=0, frame=5, command=16, param4=float("nan"), x=1, y=2, z=3.0,
                     current=True)
    text = plan_to_text([it], ORIGIN, 1, 1)
    assert json.loads(text)["mission"]["items"][0]["params"][3] is None
    assert np.isnan(plan_from_text(text).items[0].param4)


def test_wpl_round_trip_and_pymavlink_loader_agree(planned, tmp_path):
    _, vm = planned
    text = wpl_to_text(vm.items, vm.home)
    assert text.startswith("QGC WPL 110\n")
    p = tmp_path / "v.waypoints"
    p.write_text(text)
    home, items = read_wpl(p)
    assert items == vm.items and home == vm.home
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(p)) == len(vm.items) + 1
    w0 = loader.wp(0)
    assert (w0.x, w0.y, w0.z) == (vm.home.lat_deg, vm.home.lon_deg, vm.home.alt_amsl_m)
    to_int = {0: 5, 3: 6, 2: 2}
    for it in vm.items:
        w = loader.wp(it.seq + 1)
        assert w.seq == it.seq + 1 and w.command == it.command
        assert to_int[w.frame] == it.frame
        # NaN (DO_SET_ACTUATOR: set unchanged) must come back as NaN in pymavlink too
        np.testing.assert_array_equal([w.param1, w.param2, w.param3, w.param4],
                                      [it.param1, it.param2, it.param3, it.param4])
        if it.frame in (5, 6):
            assert round(w.x * 1e7) == it.x and round(w.y * 1e7) == it.y
        assert w.z == it.z and w.autocontinue == int(it.autocontinue)


@pytest.mark.parametrize("text, match", [
    ("", "header"),
    ("QGC WPL 100\n", "header"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\n", "12 fields"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\tx\t1\n", "line 2"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\t1\n2\t0\t3\t16\t0\t0\t0\t0\t47\t8\t4\t1\n",
     "sequence number 2, expected 1"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8\t400\t1\n1\t0\t9\t16\t0\t0\t0\t0\t47\t8\t4\t1\n",
     "unsupported frame 9"),
])
def test_malformed_wpl(text, match):
    with pytest.raises(MissionFileError, match=match):
        wpl_from_text(text, "f.waypoints")


def _plan_doc():
    it = MissionItem(seq=0, frame=5, command=16, x=473977420, y=85455940, z=500.0, current=True)
    return json.loads(plan_to_text([it], ORIGIN, 1, 1))


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(fileType="Mission"), "fileType"),
    (lambda d: d.update(version=2), "version must be 1"),
    (lambda d: d["mission"].update(version=1), "mission.version must be 2"),
    (lambda d: d["mission"].pop("items"), "missing key 'items'"),
    (lambda d: d["mission"]["items"][0].update(type="ComplexItem"), r"items\[0\]: only Simple"),
    (lambda d: d["mission"]["items"][0]["params"].pop(), "needs 7 values"),
    (lambda d: d["mission"]["items"][0].update(command="16"), "command"),
    (lambda d: d["mission"]["items"][0]["params"].__setitem__(0, "x"), "expected a number"),
    (lambda d: d["mission"].update(plannedHomePosition=[1, 2]), "plannedHomePosition"),
])
def test_malformed_plan(mutate, match):
    d = _plan_doc()
    mutate(d)
    with pytest.raises(MissionFileError, match=match):
        plan_from_text(json.dumps(d), "x.plan")
    with pytest.raises(MissionFileError, match="invalid JSON at line 1"):
        plan_from_text("{", "x.plan")


def test_drawing_json_round_trip_and_errors(planned, tmp_path):
    d, _ = planned
    p = tmp_path / "d.json"
    write_drawing(p, d)
    back = read_drawing(p)
    assert back.image_size_px == d.image_size_px and len(back.strokes) == len(d.strokes)
    for a, b in zip(back.strokes, d.strokes, strict=True):
        assert np.array_equal(a.t_s, b.t_s) and np.array_equal(a.points_px, b.points_px)
        assert np.array_equal(a.depth_m, b.depth_m) and a.color_rgb == b.color_rgb
    good = {"image_size_px": [640, 480],
            "strokes": [{"t_s": [0, 1], "points_px": [[1, 2], [3, 4]]}]}
    assert drawing_from_dict(good).strokes[0].color_rgb == (255, 255, 255)
    for bad, match in [
        ({**good, "extra": 1}, r"unknown key\(s\) \['extra'\]"),
        ({"image_size_px": [640, 480], "strokes": [{"t_s": [0], "points_px": [[1, 2]],
                                                    "colour": [1, 2, 3]}]},
         r"strokes\[0\]: unknown key"),
        ({"strokes": []}, "missing key 'image_size_px'"),
        ({"image_size_px": [640.5, 480], "strokes": []}, "image_size_px"),
        ({"image_size_px": [640, 480], "strokes": [{"t_s": [0, "a"], "points_px": [[1, 2]] * 2}]},
         r"t_s\[1\]: expected a number"),
        ({"image_size_px": [640, 480], "strokes": [{"t_s": [0, 1], "points_px": [1, 2]}]},
         "points_px"),
        ({"image_size_px": [640, 480],
          "strokes": [{"t_s": [0, 1], "points_px": [[1, 2]] * 2, "color_rgb": [1, 2]}]},
         "color_rgb"),
    ]:
        with pytest.raises(MissionFileError, match=match):
            drawing_from_dict(bad, "d.json")
    (tmp_path / "broken.json").write_text('{"image_size_px": [1,')
    with pytest.raises(MissionFileError, match=r"broken\.json: invalid JSON"):
        read_drawing(tmp_path / "broken.json")
    with pytest.raises(MissionFileError, match="cannot read"):
        read_drawing(tmp_path / "missing.json")


def test_geofence_files(tmp_path):
    p = tmp_path / "f.json"
    p.write_text(json.dumps({"polygon_latlon_deg": [[47.39, 8.54], [47.40, 8.54], [47.40, 8.55]],
                             "max_alt_rel_home_m": 30}))
    f = read_geofence(p)
    assert len(f.polygon_latlon_deg) == 3 and f.max_alt_rel_home_m == 30.0
    plan = tmp_path / "f.plan"
    plan.write_text(plan_to_text([], GeoPoint(47.39, 8.54, 400), 1, 1,
                                 (((47.39, 8.54), (47.40, 8.54), (47.40, 8.55)),)))
    assert read_geofence(plan).polygon_latlon_deg == f.polygon_latlon_deg
    for bad, match in [({"polygon_latlon_deg": [[1, 2], [3, 4]]}, "at least 3"),
                       ({"polygon": []}, "unknown key"),
                       ({"polygon_latlon_deg": [[1, 2], [3, 4], [5, 6]],
                         "min_alt_rel_home_m": 50, "max_alt_rel_home_m": 10}, "must exceed")]:
        p.write_text(json.dumps(bad))
        with pytest.raises(MissionFileError, match=match):
            read_geofence(p)


_finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
_item = st.builds(
    MissionItem, seq=st.just(0), frame=st.sampled_from([5, 6, 2]),
    command=st.sampled_from([16, 22, 21, 20, 178, 183]), param1=_finite, param2=_finite,
    param3=_finite, param4=_finite, x=st.integers(-900_000_000, 900_000_000),
    y=st.integers(-1_800_000_000, 1_800_000_000), z=_finite, autocontinue=st.booleans())


@settings(max_examples=40, deadline=None)
@given(raw=st.lists(_item, min_size=1, max_size=20),
       home=st.tuples(st.floats(-90, 90), st.floats(-180, 180), st.floats(-400, 9000)))
def test_random_items_round_trip_exactly_through_plan_and_wpl(raw, home):
    items = tuple(MissionItem(**{**it.__dict__, "seq": i, "current": i == 0})
                  for i, it in enumerate(raw))
    h = GeoPoint(*home)
    back = plan_from_text(plan_to_text(items, h, 2.0, 1.0))
    assert back.items == items and back.home == h
    h2, items2 = wpl_from_text(wpl_to_text(items, h))
    assert items2 == items and h2 == h
