"""Stock cflib (≥ 0.1.34, its own `udp://` driver) against the simulated Crazyflies (free ports)."""

import errno
import itertools
import struct
import threading

import cflib.crtp
import pytest
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.mem import MemoryElement
from cflib.crazyflie.mem.trajectory_memory import Poly4D

from sim_harness.crazyflie import crtp
from sim_harness.crazyflie.server import CrazyflieSimServer
from sim_harness.crazyflie.vehicle import SimCrazyflie
from sim_harness.ports import free_udp_ports


@pytest.fixture
def server():
    srv = CrazyflieSimServer(free_udp_ports(2), start_positions_m=[(0, 0, 0), (1, 0, 0)])
    with srv:
        yield srv
    assert srv.error is None


def open_cf(uri: str) -> Crazyflie:
    if not cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    cf = Crazyflie(rw_cache=None)
    ready = threading.Event()
    cf.fully_connected.add_callback(lambda _uri: ready.set())
    cf.open_link(uri)
    assert ready.wait(10), f"no full connection to {uri}"
    return cf


def test_connect_params_and_ring(server):
    cf = open_cf(server.uris[0])
    try:
        assert cf.platform.get_protocol_version() == 12
        assert cf.param.get_value("ring.effect") == "0"
        assert cf.param.get_value("deck.bcLedRing") == "1"
        with pytest.raises(AttributeError):
            cf.param.set_value("deck.bcLedRing", 0)  # read-only in the TOC
        updated = threading.Event()
        cf.param.add_update_callback(group="ring", name="effect", cb=lambda n, v: updated.set())
        for name, v in (("ring.solidRed", 10), ("ring.solidGreen", 20), ("ring.solidBlue", 30)):
            cf.param.set_value(name, v)
        cf.param.set_value("ring.effect", 7)
        assert updated.wait(5)
        v = server.vehicles[0]
        assert server.wait_until(lambda: v.ring_color() == (10, 20, 30), 5)
        assert server.vehicles[1].ring_color() is None  # the other drone is untouched
        cf.param.set_value("locSrv.extQuatStdDev", 0.25)
        assert server.wait_until(lambda: abs(v.params["locSrv.extQuatStdDev"] - 0.25) < 1e-6, 5)
    finally:
        cf.close_link()


def test_log_blocks_stream_state(server):
    cf = open_cf(server.uris[1])
    try:
        lc = LogConfig("t", 20)
        for a in ("x", "y", "z"):
            lc.add_variable(f"stateEstimate.{a}", "float")
        lc.add_variable("pm.vbat", "float")
        lc.add_variable("pm.batteryLevel", "uint8_t")
        got, enough = [], threading.Event()

        def on_data(ts, data, _lc):
            got.append((ts, data))
            if len(got) >= 20:
                enough.set()

        lc.data_received_cb.add_callback(on_data)
        cf.log.add_config(lc)
        lc.start()
        assert enough.wait(5)
        _ts, data = got[-1]
        assert data["stateEstimate.x"] == pytest.approx(1.0)
        assert 4.0 < data["pm.vbat"] <= 4.2 and data["pm.batteryLevel"] >= 95
        dts = [b[0] - a[0] for a, b in itertools.pairwise(got)]
        assert sorted(dts)[len(dts) // 2] == 20  # firmware timestamps in ms at the 20 ms period
        v = SimCrazyflie("raw")  # the firmware-side limit: 7 floats = 28 bytes > 26
        items = b"".join(bytes([0x77, i, 0]) for i in range(7))
        (reply,) = v.handle(crtp.Packet(crtp.PORT_LOGGING, 1, bytes([6, 9]) + items))
        assert reply.data == bytes([6, 9, errno.E2BIG])
    finally:
        cf.close_link()


def test_trajectory_memory_and_high_level_flight(server):
    cf = open_cf(server.uris[0])
    v = server.vehicles[0]
    try:
        mem = cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0]
        assert mem.size == 4096
        # one piece: x(t) = 0.25 t over 2 s at z = 0.5 (constant)
        mem.trajectory = [Poly4D(2.0, Poly4D.Poly([0, 0.25] + [0] * 6), Poly4D.Poly([0.0] * 8),
                                 Poly4D.Poly([0.5] + [0] * 7), Poly4D.Poly([0.0] * 8))]  # fmt: skip
        assert mem.write_data_sync(start_addr=132)
        assert struct.unpack_from("<f", v.memory, 132 + 4)[0] == pytest.approx(0.25)
        hlc = cf.high_level_commander
        hlc.define_trajectory(3, 132, 1)
        hlc.start_trajectory(3)  # on the ground: ignored
        assert server.wait_until(lambda: any(e.kind == "ignored" for e in v.events), 5)
        assert not cf.supervisor.is_flying and cf.supervisor.can_fly
        hlc.takeoff(0.5, 1.0)
        assert server.wait_until(lambda: abs(v.pos_m[2] - 0.5) < 0.01 and v.flying, 5)
        assert cf.supervisor.is_flying  # the supervisor port (protocol 12), not a log block
        hlc.start_trajectory(3)  # protocol ≥ 10: START_TRAJECTORY_2
        assert server.wait_until(lambda: v.pos_m[0] > 0.49, 5)
        assert v.pos_m[2] == pytest.approx(0.5, abs=0.02)
        hlc.go_to(0.0, 0.0, 0.8, 0.0, 1.0)
        assert server.wait_until(lambda: abs(v.pos_m[0]) < 0.01 and abs(v.pos_m[2] - 0.8) < 0.01, 5)
        hlc.land(0.0, 1.5)
        assert server.wait_until(lambda: not v.motors_on, 6)
        assert [e.kind for e in v.events if e.kind in ("takeoff", "start_trajectory", "go_to",
                                                       "land", "landed")] == [
            "takeoff", "start_trajectory", "go_to", "land", "landed"]  # fmt: skip
        hlc.takeoff(0.5, 1.0)
        assert server.wait_until(lambda: v.flying, 5)
        cf.supervisor.send_emergency_stop()  # no deprecation fallback: the sim speaks 12
        assert server.wait_until(lambda: v.locked and not v.motors_on, 5)
        assert cf.supervisor.is_locked
    finally:
        cf.close_link()


def test_group_mask_and_emergency_stop():
    v = SimCrazyflie("cf9")
    hl = crtp.PORT_SETPOINT_HL
    v.handle(crtp.Packet(hl, 0, struct.pack("<BB", 0, 0b10)))  # group mask 2
    v.handle(crtp.Packet(hl, 0, struct.pack("<BBff?f", 7, 0b01, 1.0, 0.0, True, 1.0)))
    assert not v.motors_on  # takeoff for group 1 only
    v.handle(crtp.Packet(hl, 0, struct.pack("<BBff?f", 7, 0b10, 1.0, 0.0, True, 1.0)))
    for _ in range(150):
        v.step(0.01)
    assert v.pos_m[2] == pytest.approx(1.0, abs=0.01)
    v.handle(crtp.Packet(crtp.PORT_LOCALIZATION, 1, bytes([3])))  # emergency stop
    for _ in range(100):
        v.step(0.01)
    assert v.locked and not v.motors_on and v.pos_m[2] == 0.0
    v.handle(crtp.Packet(hl, 0, struct.pack("<BBff?f", 7, 0, 1.0, 0.0, True, 1.0)))
    assert not v.motors_on  # locked until rebooted
    (state,) = v.handle(crtp.Packet(crtp.PORT_SUPERVISOR, 0, bytes([0x0C])))
    assert state.data[0] == 0x8C and struct.unpack("<H", state.data[1:])[0] & (1 << 6)


def test_supervisor_port_arms_and_stops():
    v = SimCrazyflie("cf3")
    sup, hl = crtp.PORT_SUPERVISOR, crtp.PORT_SETPOINT_HL
    (reply,) = v.handle(crtp.Packet(sup, 1, bytes([0x01, 1])))
    assert reply.data == bytes([0x81, 1, 1]) and v.armed
    v.handle(crtp.Packet(hl, 0, struct.pack("<BBff?f", 7, 0, 0.5, 0.0, True, 0.5)))
    for _ in range(100):
        v.step(0.01)
    (state,) = v.handle(crtp.Packet(sup, 0, bytes([0x0C])))
    bits = struct.unpack("<H", state.data[1:])[0]
    assert bits & (1 << 4) and bits & (1 << 3) and not bits & (1 << 6)  # flying, can fly
    v.handle(crtp.Packet(sup, 1, bytes([0x03])))  # emergency stop
    assert v.locked and not v.motors_on
    assert [e.kind for e in v.events][-1] == "emergency_stop"


def test_v1_toc_and_framing():
    v = SimCrazyflie("cf1")
    (info,) = v.handle(crtp.Packet(crtp.PORT_PARAM, 0, bytes([1])))
    n, crc = struct.unpack("<BI", info.data[1:6])
    assert n == len(v.param_toc.entries) and crc == v.param_toc.crc
    (item,) = v.handle(crtp.Packet(crtp.PORT_LOGGING, 0, bytes([0, 0])))
    assert item.data[1] == 0 and item.data[3:].split(b"\0")[:2] == [b"stateEstimate", b"x"]
    raw = crtp.encode(crtp.Packet(2, 1, b"\x05\x00"))
    assert raw == b"\x2d\x05\x00"  # header + payload, no checksum (cflib's udp driver)
    assert crtp.decode(raw) == crtp.Packet(2, 1, b"\x05\x00")
    assert crtp.decode(b"") is None and crtp.decode(bytes(32)) is None
    assert crtp.is_probe(b"\xff") and not crtp.is_probe(b"\xff\x00")


def test_server_rejects_duplicate_ports():
    from sim_harness.errors import SimConfigError

    p = free_udp_ports(1)[0]
    with pytest.raises(SimConfigError):
        CrazyflieSimServer([p, p])
    with pytest.raises(SimConfigError):
        CrazyflieSimServer([p], broadcast_port=p)


class _HandClock:
    """A clock the test moves by hand (binary fractions, so every sum below is exact)."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_server_steps_with_its_clock_and_catches_up_at_most_max_lag():
    """Simulated time follows the injected clock (time.monotonic in use): one step per dt_s
    of it, none while it stands still; after a stall it catches up max_lag_s, then lags."""
    dt = 1 / 128
    clock = _HandClock()
    srv = CrazyflieSimServer(free_udp_ports(1), dt_s=dt, clock=clock, max_lag_s=0.25)
    v = srv.vehicles[0]
    with srv:
        assert srv.wait_until(lambda: v.t_s >= dt, 5)  # the step due at the start
        for k in range(1, 5):  # the clock moves 0.125 s at a time: 16 steps each
            clock.now_s = k * 0.125
            assert srv.wait_until(lambda k=k: v.t_s >= (1 + 16 * k) * dt, 5)
        assert not srv.wait_step(0.3)  # the clock stands still, and so does the simulation
        assert v.t_s == 65 * dt
        clock.now_s = 1.5  # a 1 s stall: it runs from 1.5 − 0.25 s on, 33 steps
        assert srv.wait_until(lambda: v.t_s >= 98 * dt, 5)
        assert not srv.wait_step(0.3)
        assert v.t_s == 98 * dt
    assert srv.error is None


def test_broadcast_start_respects_group_masks():
    from gcs_plugin.links.crazyflie import CrazyflieBroadcaster

    ports = free_udp_ports(3)
    srv = CrazyflieSimServer(ports[:2], broadcast_port=ports[2])
    one_piece = struct.pack("<33f", *([0.0, 0.2] + [0.0] * 6), *([0.0] * 8),
                            *([1.0] + [0.0] * 7), *([0.0] * 8), 1.0)  # fmt: skip
    hl = crtp.PORT_SETPOINT_HL
    with srv:
        with srv.lock:
            for mask, v in zip((0b01, 0b10), srv.vehicles, strict=True):
                v.memory[0:132] = one_piece
                v.handle(crtp.Packet(hl, 0, struct.pack("<BBBBIB", 6, 1, 1, 0, 0, 1)))
                v.handle(crtp.Packet(hl, 0, struct.pack("<BB", 0, mask)))
                v.handle(crtp.Packet(hl, 0, struct.pack("<BBff?f", 7, 0, 1.0, 0.0, True, 0.5)))
        assert srv.wait_until(lambda: all(v.flying and v.pos_m[2] > 0.99 for v in srv.vehicles), 5)
        bc = CrazyflieBroadcaster(srv.broadcast_uri)
        bc.open()
        bc.start_trajectory(1, group_mask=0b10)
        bc.close()
        v1, v2 = srv.vehicles
        assert srv.wait_until(lambda: any(e.kind == "start_trajectory" for e in v2.events), 5)
    assert not any(e.kind == "start_trajectory" for e in v1.events)
