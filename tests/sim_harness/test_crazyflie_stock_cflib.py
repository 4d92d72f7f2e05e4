"""Stock cflib against `dronepaint sim --crazyflies 2`, as a Crazyflie user runs it.

The simulator runs as the README's command (a subprocess of this environment's `dronepaint`) on
CrazySim's ports 19850+ of a loopback address of its own (`--cf-host`), so that cflib's scan —
ports 19850…19859 of $SCAN_ADDRESS — finds it without touching anything on 127.0.0.1. Everything
is judged from the drones' side through cflib: the URIs its scan lists, the parameter table and
values they report, their state estimate log blocks and supervisor bits.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import cflib.crtp
import pytest
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.crazyflie.syncLogger import SyncLogger

from sim_harness.ports import free_loopback_address
from tests.conftest import REPO

DRONEPAINT = Path(sys.executable).parent / "dronepaint"
CRAZYSIM_BASE_PORT = 19850


@pytest.fixture
def sim_two():
    """`dronepaint sim --crazyflies 2 --cf-host ADDR`: (ADDR, the URIs it printed)."""
    addr = free_loopback_address(range(CRAZYSIM_BASE_PORT - 1, CRAZYSIM_BASE_PORT + 2))
    proc = subprocess.Popen([str(DRONEPAINT), "sim", "--crazyflies", "2", "--cf-host", addr],
                            cwd=REPO, stderr=subprocess.PIPE, text=True)
    first: list[str] = []
    got = threading.Event()

    def read() -> None:
        first.append(proc.stderr.readline())
        got.set()
        for _ in proc.stderr:  # keep draining
            pass

    threading.Thread(target=read, daemon=True).start()
    try:
        assert got.wait(30) and "Crazyflie" in first[0], first
        uris = re.findall(r"udp://[\d.]+:\d+", first[0].split(";")[0])
        yield addr, uris
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            rc = proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
    assert rc == 0


def _wait_z(scf: SyncCrazyflie, pred, timeout_samples: int = 200) -> float:
    """The first logged stateEstimate.z (every 20 ms) for which `pred` holds."""
    lc = LogConfig("z", 20)
    lc.add_variable("stateEstimate.z", "float")
    with SyncLogger(scf, lc) as logger:
        for i, (_ts, data, _lc) in enumerate(logger):
            z = data["stateEstimate.z"]
            if pred(z) or i >= timeout_samples:
                return z
    raise AssertionError("log stream ended")


def test_stock_cflib_scans_connects_sets_ring_and_flies(sim_two, monkeypatch):
    addr, uris = sim_two
    assert uris == [f"udp://{addr}:19850", f"udp://{addr}:19851"]
    if not cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    monkeypatch.setenv("SCAN_ADDRESS", addr)
    found = [u for u, _ in cflib.crtp.scan_interfaces() if u.startswith("udp://")]
    assert found == uris  # the 0xFF probe; the broadcast port 19849 is not listed

    with SyncCrazyflie(uris[0], cf=Crazyflie(rw_cache=None)) as scf:
        cf = scf.cf
        assert cf.platform.get_protocol_version() >= 12  # supervisor port, no legacy fallback
        toc = cf.param.toc.toc
        assert {"effect", "solidRed", "solidGreen", "solidBlue"} <= set(toc["ring"])
        assert cf.param.get_value("ring.effect") == "0"
        confirmed = threading.Event()
        cf.param.add_update_callback(group="ring", name="effect",
                                     cb=lambda _n, v: v == "7" and confirmed.set())
        cf.param.set_value("ring.solidRed", 255)
        cf.param.set_value("ring.effect", 7)
        assert confirmed.wait(5)  # the drone's answer to the write carries the new value

        assert _wait_z(scf, lambda z: True) == pytest.approx(0.0, abs=0.01)
        assert not cf.supervisor.is_flying
        cf.high_level_commander.takeoff(0.5, 1.5)
        assert _wait_z(scf, lambda z: abs(z - 0.5) < 0.01) == pytest.approx(0.5, abs=0.01)
        assert cf.supervisor.is_flying
        cf.high_level_commander.land(0.0, 1.5)
        assert _wait_z(scf, lambda z: z < 0.01) < 0.01
        _wait_z(scf, lambda z: not cf.supervisor.is_flying, 100)  # motors stop after the plan
        assert not cf.supervisor.is_flying

    # a new connection reads the values the drone keeps; the other drone was not touched
    with SyncCrazyflie(uris[0], cf=Crazyflie(rw_cache=None)) as scf:
        assert scf.cf.param.get_value("ring.effect") == "7"
        assert scf.cf.param.get_value("ring.solidRed") == "255"
    with SyncCrazyflie(uris[1], cf=Crazyflie(rw_cache=None)) as scf:
        assert scf.cf.param.get_value("ring.effect") == "0"
