"""`dronepaint sim`: bad input exits 2, a run serves heartbeats on P+i, SIGINT/SIGTERM stop it
cleanly with flight logs flushed."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_plugin.cli.main import main
from sim_harness.flight_log import read_flight_log
from sim_harness.ports import consecutive_free_udp_ports
from tests.conftest import REPO
from tests.sim_harness.endpoint_helpers import MavutilGcs

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--vehicles", "0"], "--vehicles"),
        (["--faults", "1:warp=3"], "unknown fault"),
        (["--speedup", "-2"], "--speedup"),
        (["--base-port", "65535", "--vehicles", "3"], "--base-port"),
    ],
)
def test_bad_input_exits_2_with_a_message(argv: list[str], needle: str, capsys) -> None:
    assert main(["sim", *argv]) == 2
    assert needle in capsys.readouterr().err


def test_duration_run_writes_logs(tmp_path: Path, capsys) -> None:
    base = consecutive_free_udp_ports(2)
    code = main(["sim", "--vehicles", "2", "--base-port", str(base), "--speedup", "5",
                 "--duration", "0.6", "--log", str(tmp_path), "--spacing", "2"])
    assert code == 0
    assert "stopped at vehicle time" in capsys.readouterr().err
    for sysid in (1, 2):
        rows = read_flight_log(tmp_path / f"vehicle_{sysid}.csv")
        assert len(rows) > 10


@pytest.mark.parametrize(
    "sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)]
)
def test_signal_stops_cleanly_and_flushes_logs(tmp_path: Path, sig: signal.Signals) -> None:
    base = consecutive_free_udp_ports(2)
    clients = [MavutilGcs(base), MavutilGcs(base + 1)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs_plugin.cli.main", "sim", "--vehicles", "2", "--base-port",
         str(base), "--speedup", "4", "--log", str(tmp_path), "--faults", "2:loss=10"],
        cwd=REPO, stderr=subprocess.PIPE, text=True,
    )
    try:
        for i, c in enumerate(clients):
            hb = c.wait_heartbeat(timeout_s=20.0)
            assert hb.get_srcSystem() == i + 1
        # Let it fly a few vehicle seconds: 1 Hz heartbeats, vehicle time since boot in ms.
        assert clients[0].recv("SYSTEM_TIME", 10.0, lambda m: m.time_boot_ms > 3000)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
        for c in clients:
            c.close()
    assert proc.returncode == 0, err
    assert "stopped at vehicle time" in err
    for sysid in (1, 2):
        rows = read_flight_log(tmp_path / f"vehicle_{sysid}.csv")
        assert float(rows[-1]["t_s"]) > 3.0  # buffered rows reached the file on shutdown
