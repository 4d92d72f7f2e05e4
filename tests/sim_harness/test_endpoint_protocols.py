"""Mission and parameter protocol state machines, driven message by message against a real
Autopilot, with an injected protocol clock (no sockets): retries, timeouts, lost ACKs, float
items, bytewise INT32 encoding."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_harness.autopilot import Autopilot
from sim_harness.mission_protocol import MissionServer
from sim_harness.params_protocol import (
    ParamServer,
    decode_param_value,
    encode_param_value,
    param_value_message,
    raw_param_bytes,
)
from tests.sim_harness.endpoint_helpers import M

LAT0, LON0, ALT0 = 47.397742, 8.545594, 488.0


class Rig:
    """A vehicle's MissionServer/ParamServer on a real Autopilot; a GCS codec builds input."""

    def __init__(self) -> None:
        self.ap = Autopilot(system_id=1, home_lat_deg=LAT0, home_lon_deg=LON0,
                            home_alt_amsl_m=ALT0)
        self.vehicle = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.gcs = M.MAVLink(None, srcSystem=245, srcComponent=190)
        self.out: list = []
        self.now_s = 0.0
        self.missions = MissionServer(self.vehicle, self.ap, self._sent, lambda: self.now_s)
        self.params = ParamServer(self.vehicle, self.ap.params, self._sent)

    def _sent(self, msg) -> None:
        self.out.append(msg)

    def feed(self, msg) -> None:
        msg.pack(self.gcs)  # sets the header (source system/component) as on the wire
        handled = self.missions.handle(msg) or self.params.handle(msg)
        assert handled

    def take(self) -> list:
        out, self.out = self.out, []
        return out

    def item(self, seq: int, mission_type: int = 0):
        return self.gcs.mission_item_int_encode(
            1, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
            0, 0.5, 0, math.nan, int((LAT0 + 1e-5 * seq) * 1e7), int(LON0 * 1e7), 5.0,
            mission_type)


def _requests(msgs) -> list[int]:
    return [m.seq for m in msgs if m.get_type() == "MISSION_REQUEST_INT"]


def test_missing_item_is_re_requested_after_retry_time() -> None:
    rig = Rig()
    rig.feed(rig.gcs.mission_count_encode(1, 1, 3, 0))
    assert _requests(rig.take()) == [0]
    rig.feed(rig.item(0))
    assert _requests(rig.take()) == [1]
    rig.now_s += 0.2
    rig.missions.tick()
    assert rig.take() == []  # not yet: PX4 waits 250 ms
    rig.now_s += 0.1
    rig.missions.tick()
    assert _requests(rig.take()) == [1]
    rig.feed(rig.item(0))  # a duplicate: ask again for the one missing
    assert _requests(rig.take()) == [1]
    rig.feed(rig.item(1))
    rig.feed(rig.item(2))
    out = rig.take()
    assert _requests(out) == [2]
    ack = out[-1]
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_ACCEPTED
    assert ack.target_system == 245 and ack.target_component == 190
    assert [i.seq for i in rig.ap.get_items(0)] == [0, 1, 2]
    # The ACK got lost; the GCS repeats the last item and gets the same ACK again.
    rig.feed(rig.item(2))
    (again,) = rig.take()
    assert again.get_type() == "MISSION_ACK" and again.type == M.MAV_MISSION_ACCEPTED


def test_stalled_upload_is_cancelled_after_protocol_timeout() -> None:
    rig = Rig()
    rig.feed(rig.gcs.mission_count_encode(1, 1, 2, 0))
    rig.take()
    for _ in range(30):  # 6 s of silence, ticking every 200 ms
        rig.now_s += 0.2
        rig.missions.tick()
    out = rig.take()
    assert len(_requests(out)) >= 10  # it kept asking (every other 200 ms tick)
    assert out[-1].get_type() == "MISSION_ACK"
    assert out[-1].type == M.MAV_MISSION_OPERATION_CANCELLED
    assert not rig.missions.receiving
    assert rig.ap.get_items(0) == []


def test_float_mission_item_upload_and_float_download() -> None:
    rig = Rig()
    rig.feed(rig.gcs.mission_count_encode(1, 1, 1, 0))
    rig.take()
    rig.feed(rig.gcs.mission_item_encode(
        1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0.5, 0,
        math.nan, LAT0 + 1e-4, LON0 - 1e-4, 7.0, 0))
    assert rig.take()[-1].type == M.MAV_MISSION_ACCEPTED
    (stored,) = rig.ap.get_items(0)
    assert stored.x == round((LAT0 + 1e-4) * 1e7) and stored.y == round((LON0 - 1e-4) * 1e7)
    rig.feed(rig.gcs.mission_request_list_encode(1, 1, 0))
    (count,) = rig.take()
    assert count.get_type() == "MISSION_COUNT" and count.count == 1
    rig.feed(rig.gcs.mission_request_encode(1, 1, 0, 0))
    (item,) = rig.take()
    assert item.get_type() == "MISSION_ITEM"
    assert item.x == pytest.approx(LAT0 + 1e-4, abs=1e-6) and item.z == pytest.approx(7.0)
    rig.feed(rig.gcs.mission_request_int_encode(1, 1, 5, 0))
    (bad,) = rig.take()
    assert bad.get_type() == "MISSION_ACK" and bad.type == M.MAV_MISSION_INVALID_SEQUENCE


def test_new_count_restarts_and_wrong_type_items_are_refused() -> None:
    rig = Rig()
    rig.feed(rig.gcs.mission_count_encode(1, 1, 2, 0))
    rig.feed(rig.item(0))
    rig.take()
    rig.feed(rig.gcs.mission_count_encode(1, 1, 1, 0))  # start over
    assert _requests(rig.take()) == [0]
    rig.feed(rig.item(0, mission_type=M.MAV_MISSION_TYPE_RALLY))
    (ack,) = rig.take()
    assert ack.type == M.MAV_MISSION_ERROR
    rig.feed(rig.item(0))
    assert rig.take()[-1].type == M.MAV_MISSION_ACCEPTED
    assert len(rig.ap.get_items(0)) == 1
    rig.feed(rig.gcs.mission_count_encode(1, 1, 0, 0))  # count 0 clears
    assert rig.take()[-1].type == M.MAV_MISSION_ACCEPTED
    assert rig.ap.get_items(0) == []


def test_param_list_indices_and_type_mismatch_refused() -> None:
    rig = Rig()
    rig.feed(rig.gcs.param_request_list_encode(1, 1))
    values = rig.take()
    names = rig.ap.params.names()
    assert [v.param_index for v in values] == list(range(len(names)))
    assert {v.param_count for v in values} == {len(names)}
    assert [v.param_id for v in values] == names
    # A REAL32 write to an INT32 parameter is refused: the old value is echoed.
    before = rig.ap.params.get("NAV_DLL_ACT")
    rig.feed(rig.gcs.param_set_encode(1, 1, b"NAV_DLL_ACT", 2.0, M.MAV_PARAM_TYPE_REAL32))
    (echo,) = rig.take()
    assert rig.ap.params.get("NAV_DLL_ACT") == before
    assert decode_param_value(echo.param_value, echo.param_type) == before
    rig.feed(rig.gcs.param_request_read_encode(1, 1, b"", names.index("NAV_ACC_RAD")))
    (by_index,) = rig.take()
    assert by_index.param_id == "NAV_ACC_RAD"
    rig.feed(rig.gcs.param_set_encode(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32))
    assert rig.take() == []  # like PX4: silence, the client times out


@given(st.integers(min_value=-(2**31), max_value=2**31 - 1))
def test_int32_bytewise_encoding_survives_the_wire(value: int) -> None:
    """Also ints whose bytes form a signalling NaN (a Python float would quiet them)."""
    mav = M.MAVLink(None, 1, 1)
    msg = param_value_message(mav, "X", value, M.MAV_PARAM_TYPE_INT32, 1, 0)
    (wire,) = M.MAVLink(None, 2, 1).parse_buffer(msg.pack(mav))
    assert struct.unpack("<i", raw_param_bytes(wire))[0] == value
    if not math.isnan(encode_param_value(value, M.MAV_PARAM_TYPE_INT32)):
        assert decode_param_value(wire.param_value, M.MAV_PARAM_TYPE_INT32) == value


def test_attitude_quaternion_matches_euler_angles() -> None:
    from scipy.spatial.transform import Rotation

    from sim_harness.mavlink_endpoint import VehicleEndpoint

    rig = Rig()
    ap = rig.ap
    ap.arm(True)
    ap.takeoff(5.0)
    for _ in range(600):
        ap.step(0.01)
    ap.reposition(LAT0 + 2e-4, LON0 + 3e-4, ALT0 + 8.0)
    for _ in range(80):  # accelerating: tilted and turning
        ap.step(0.01)
    assert abs(ap.roll_rad) + abs(ap.pitch_rad) > 0.02
    ep = VehicleEndpoint(ap, lambda _b: None, system_id=1, wall_clock_s=lambda: 0.0,
                         unix_time_at_start_s=0.0)
    q = ep.messages.attitude_quaternion()
    expect = Rotation.from_euler("ZYX", [ap.yaw_rad, ap.pitch_rad, ap.roll_rad]).as_quat()
    got = np.array([q.q2, q.q3, q.q4, q.q1])  # scipy order x, y, z, w
    assert min(np.abs(got - expect).max(), np.abs(got + expect).max()) < 1e-6
