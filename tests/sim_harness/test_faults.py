"""Fault spec parsing and the seeded link filter."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_harness.errors import SimConfigError
from sim_harness.faults import (
    LinkFaultFilter,
    VehicleFaults,
    faults_for,
    format_fault_spec,
    parse_fault_spec,
)


def test_full_spec_parses_into_per_vehicle_faults() -> None:
    spec = parse_fault_spec(
        "1:loss=20,latency=50ms;2:outage=10-20;3:gps_loss=30;*:battery=0.2@60;2:silent=40;"
        "1:reject_mission"
    )
    assert spec[1] == VehicleFaults(loss_pct=20.0, latency_s=0.05, reject_mission=True)
    assert spec[2].outages_s == ((10.0, 20.0),) and spec[2].silent_at_s == 40.0
    assert spec[3].gps_loss_at_s == 30.0
    assert spec["*"].battery_frac == 0.2 and spec["*"].battery_at_s == 60.0
    merged = faults_for(spec, 3)
    assert merged.gps_loss_at_s == 30.0 and merged.battery_frac == 0.2
    assert faults_for(spec, 7) == spec["*"]


def test_latency_units_and_outage_merge() -> None:
    spec = parse_fault_spec("*:outage=1-2;2:latency=0.2s,outage=5-6")
    assert spec[2].latency_s == pytest.approx(0.2)
    assert faults_for(spec, 2).outages_s == ((1.0, 2.0), (5.0, 6.0))
    assert parse_fault_spec("1:latency=30").get(1).latency_s == pytest.approx(0.03)
    assert parse_fault_spec("") == {}


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("1:loss=120", "above 100"),
        ("0:loss=5", "system id"),
        ("x:loss=5", "system id"),
        ("1:outage=20-10", "not after"),
        ("1:outage=20", "T0-T1"),
        ("1:battery=1.5@3", "above 1"),
        ("1:warp=9", "unknown fault 'warp'"),
        ("1", "TARGET:FAULT"),
        ("1:loss", "needs a value"),
        ("1:latency=fast", "latency"),
        ("1:reject_mission=1", "no value"),
    ],
)
def test_bad_specs_name_entry_and_problem(spec: str, needle: str) -> None:
    with pytest.raises(SimConfigError, match="entry 1") as info:
        parse_fault_spec(spec)
    assert needle in str(info.value)


def test_loss_rate_is_seeded_and_close_to_requested() -> None:
    f = VehicleFaults(loss_pct=20.0)
    a = LinkFaultFilter(f, np.random.default_rng(42))
    b = LinkFaultFilter(f, np.random.default_rng(42))
    seq_a = [a.passes(0.0) for _ in range(5000)]
    seq_b = [b.passes(0.0) for _ in range(5000)]
    assert seq_a == seq_b
    assert 0.18 < 1 - sum(seq_a) / len(seq_a) < 0.22


def test_outage_and_silence_windows() -> None:
    flt = LinkFaultFilter(VehicleFaults(outages_s=((10.0, 20.0),), silent_at_s=40.0))
    assert flt.passes(9.99) and not flt.passes(10.0) and not flt.passes(19.9)
    assert flt.passes(20.0) and flt.passes(39.9)
    assert not flt.passes(40.0) and not flt.passes(1e6)


def test_inbound_losses_do_not_depend_on_outbound_traffic() -> None:
    f = VehicleFaults(loss_pct=30.0)
    quiet = LinkFaultFilter(f, np.random.default_rng(7))
    busy = LinkFaultFilter(f, np.random.default_rng(7))
    seq_quiet, seq_busy = [], []
    for i in range(300):
        seq_quiet.append(quiet.passes(0.0, inbound=True))
        for _ in range(i % 5):  # telemetry going out in between
            busy.passes(0.0)
        seq_busy.append(busy.passes(0.0, inbound=True))
    assert seq_quiet == seq_busy


_times = st.floats(min_value=0, max_value=1e4, allow_nan=False).map(lambda x: round(x, 3))


@st.composite
def _vehicle_faults(draw) -> VehicleFaults:
    outages = []
    for _ in range(draw(st.integers(0, 2))):
        a = draw(_times)
        outages.append((a, round(a + draw(st.floats(0.001, 100)) + 0.001, 3)))
    battery = draw(st.none() | st.floats(0, 1).map(lambda x: round(x, 3)))
    return VehicleFaults(
        loss_pct=draw(st.floats(0, 100).map(lambda x: round(x, 2))),
        latency_s=draw(st.floats(0, 5).map(lambda x: round(x, 4))),
        outages_s=tuple(outages),
        gps_loss_at_s=draw(st.none() | _times),
        battery_frac=battery,
        battery_at_s=None if battery is None else draw(_times),
        battery_unknown_at_s=draw(st.none() | _times),
        silent_at_s=draw(st.none() | _times),
        reject_mission=draw(st.booleans()),
    )


@given(st.dictionaries(st.integers(1, 50) | st.just("*"), _vehicle_faults(), max_size=4))
def test_format_then_parse_round_trips(spec) -> None:
    spec = {k: v for k, v in spec.items() if v != VehicleFaults()}
    assert parse_fault_spec(format_fault_spec(spec)) == spec
