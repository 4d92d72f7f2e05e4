"""Formations: slot counts, spacing (checked by brute force over all pairs), rotation, cycling."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.errors import MissionFileError, PlanError
from mission.formation import (
    FORMATION_ORDER,
    custom_offsets,
    formation_offsets,
    next_formation,
)
from mission.obstacle_files import load_formation_file


def _pair_distances(off: np.ndarray) -> np.ndarray:
    return np.array([np.linalg.norm(a - b) for a, b in itertools.combinations(off, 2)])


@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(FORMATION_ORDER), n=st.integers(2, 30),
       spacing=st.floats(0.3, 10.0), heading=st.floats(-360, 360))
def test_nearest_slots_are_exactly_spacing_apart(kind, n, spacing, heading):
    off = formation_offsets(kind, n, spacing, heading)
    assert off.shape == (n, 3)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-9)
    d = _pair_distances(off)
    assert d.min() == pytest.approx(spacing, rel=1e-9)
    np.testing.assert_allclose(off[:, 2], 0.0, atol=1e-12)


def test_shapes_look_like_their_names():
    line = formation_offsets("line", 5, 2.0)
    np.testing.assert_allclose(line[:, 0], [-4, -2, 0, 2, 4])
    np.testing.assert_allclose(line[:, 1], 0.0)
    grid = formation_offsets("grid", 9, 1.0)
    assert sorted(set(np.round(grid[:, 0], 9))) == [-1.0, 0.0, 1.0]
    assert sorted(set(np.round(grid[:, 1], 9))) == [-1.0, 0.0, 1.0]
    circle = formation_offsets("circle", 12, 1.0)
    radii = np.linalg.norm(circle[:, :2], axis=1)
    np.testing.assert_allclose(radii, radii[0])
    v = formation_offsets("v", 5, 1.0)
    tip = np.argmax(v[:, 1])
    assert tip == 0  # the leader is in front, the arms trail behind
    assert np.sum(v[:, 0] > 1e-9) == 2 and np.sum(v[:, 0] < -1e-9) == 2


def test_heading_turns_clockwise_seen_from_above():
    line = formation_offsets("line", 3, 1.0, heading_deg=90.0)
    # the line ran east; turned 90 degrees clockwise it runs north-south (east → south)
    np.testing.assert_allclose(line[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(line[:, 1], [1.0, 0.0, -1.0], atol=1e-12)


def test_single_vehicle_is_at_the_centre():
    for kind in FORMATION_ORDER:
        np.testing.assert_allclose(formation_offsets(kind, 1, 3.0), np.zeros((1, 3)))


def test_next_formation_cycles_through_all():
    seen = ["line"]
    for _ in range(len(FORMATION_ORDER)):
        seen.append(next_formation(seen[-1]))
    assert seen[-1] == "line" and set(seen) == set(FORMATION_ORDER)
    assert next_formation("custom") == "line"


@pytest.mark.parametrize(("args", "what"), [
    (("hexagon", 3, 1.0), "unknown kind"),
    (("line", 0, 1.0), "vehicle count"),
    (("line", 3, 0.0), "spacing_m"),
    (("line", 3, float("nan")), "spacing_m"),
])
def test_bad_formation_requests(args, what):
    with pytest.raises(PlanError, match=what):
        formation_offsets(*args)


def test_custom_offsets_are_checked():
    good = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 1.0]])
    off = custom_offsets(good, 3, min_spacing_m=1.5)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    with pytest.raises(PlanError, match="2 custom offsets for 3"):
        custom_offsets(good[:2], 3)
    with pytest.raises(PlanError, match="nearest slot"):
        custom_offsets(np.array([[0, 0, 0], [1.0, 0, 0]]), 2, min_spacing_m=1.5)
    with pytest.raises(PlanError, match="not finite"):
        custom_offsets(np.array([[0, 0, 0], [np.nan, 0, 0]]), 2)


def test_formation_file(tmp_path):
    p = tmp_path / "f.json"
    p.write_text(json.dumps({"offsets_enu_m": [[0, 0, 0], [3, 0, 0], [0, 3, 0]]}))
    np.testing.assert_allclose(load_formation_file(p)[1], [3, 0, 0])
    for doc, what in [({"offsets": []}, "only key"), ({"offsets_enu_m": []}, "non-empty"),
                      ({"offsets_enu_m": [[0, 0]]}, r"offsets_enu_m\[0\]"),
                      ({"offsets_enu_m": [[0, 0, "x"]]}, r"offsets_enu_m\[0\]")]:
        p.write_text(json.dumps(doc))
        with pytest.raises(MissionFileError, match=what):
            load_formation_file(p)
    p.write_text("{not json")
    with pytest.raises(MissionFileError, match="line 1"):
        load_formation_file(p)
    with pytest.raises(MissionFileError, match="cannot read"):
        load_formation_file(tmp_path / "missing.json")
