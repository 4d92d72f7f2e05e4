"""Correction sources on real transports: a serial base station through a pseudo-terminal pair
(os.openpty) feeding 3 simulated vehicles, NTRIP v1 and v2 against pygnssutils' caster with
GGA when the source table asks for it, bad credentials, a caster that goes down and comes back,
and the --rtk option's parsing."""

from __future__ import annotations

import asyncio
import itertools
import os
import threading
import time

import numpy as np
import pytest

from gcs_plugin.errors import UsageError
from gcs_plugin.rtk.backoff import Backoff
from gcs_plugin.rtk.session import RtkSession
from gcs_plugin.rtk.sources import NtripSource
from gcs_plugin.rtk.spec import NtripSpec, SerialSpec, parse_rtk_spec
from mission.model import GeoPoint
from sim_harness.gnss import FIX_RTK_FIXED
from tests.gcs_plugin.rtk_testkit import Caster, epoch_frames
from tests.gcs_plugin.sim_helpers import sim_links

HOME = GeoPoint(47.397742, 8.545594, 488.0)


def test_parse_rtk_spec():
    s = parse_rtk_spec("ntrip://me:p%40ss@caster.example:2102/MOUNT1?version=1&gga=on")
    assert s == NtripSpec("caster.example", 2102, "MOUNT1", "me", "p@ss", "1.0", "on", 10)
    assert "p@ss" not in s.describe()
    assert parse_rtk_spec("serial:/dev/ttyACM0:230400") == SerialSpec("/dev/ttyACM0", 230400)
    assert parse_rtk_spec("serial:/dev/ttyACM0") == SerialSpec("/dev/ttyACM0", 115200)
    for bad in ("http://x/y", "ntrip://host:2101/", "ntrip://h:2101/M?version=3",
                "ntrip://h:2101/M?foo=1", "serial:/dev/x:12", "ntrip://h:99999/M"):
        with pytest.raises(UsageError):
            parse_rtk_spec(bad)


def test_backoff_doubles_caps_and_resets():
    b = Backoff(0.5, 4.0)
    assert [b.next_delay_s() for _ in range(5)] == [0.5, 1.0, 2.0, 4.0, 4.0]
    b.reset()
    assert b.next_delay_s() == 0.5


def _writer(fd: int, frames: list[bytes], stop: threading.Event) -> None:
    """A base station on the master side: each frame in two writes with a pause between, so
    the reader sees frames split across reads."""
    for f in frames:
        if stop.is_set():
            return
        os.write(fd, f[:7])
        time.sleep(0.01)
        os.write(fd, f[7:])
        time.sleep(0.02)


@pytest.mark.timeout(120)
def test_serial_base_station_through_a_pty_reaches_rtk_fixed_on_three_vehicles():
    master, slave = os.openpty()
    rng = np.random.default_rng(11)
    frames = [f for k in range(60) for f in epoch_frames(k, rng)]
    stop = threading.Event()

    async def body():
        async with sim_links(3, speedup=5.0, gnss="corrections") as (fleet, links):
            spec = SerialSpec(os.ttyname(slave), 115200)
            async with RtkSession(spec, links) as rtk:
                # bytes before pyserial opened (and made raw) the port are flushed / cooked
                assert await fleet.run_until(lambda: rtk.source.status.connected, 10)
                th = threading.Thread(target=_writer, args=(master, frames, stop), daemon=True)
                th.start()
                ok = await fleet.run_until(
                    lambda: all(v.autopilot.gnss.fix_type == FIX_RTK_FIXED
                                for v in fleet.vehicles), timeout_s=60)
                await asyncio.to_thread(th.join, 60)
                await fleet.run_until(
                    lambda: rtk.source.status.frames == len(frames), timeout_s=10)
                await asyncio.sleep(0.5)
                return ok, rtk.to_json(), [bytes(v.autopilot.gnss.received)
                                           for v in fleet.vehicles]

    try:
        ok, stats, received = asyncio.run(body())
    finally:
        stop.set()
        os.close(master)
        os.close(slave)
    assert ok, stats
    assert stats["source_status"]["frames"] == len(frames), stats["source_status"]
    for r in received:
        assert r == b"".join(frames)       # every byte, in order, on every vehicle
    assert all(v["frames"] == len(frames) for v in stats["vehicles"].values())


async def _first_frames(src, n: int, timeout_s: float):
    """Up to n frames, or what came within timeout_s."""
    got = []
    try:
        async with asyncio.timeout(timeout_s):
            async for f in src.frames():
                got.append(f)
                if len(got) >= n:
                    break
    except TimeoutError:
        pass
    return got


def _pushing(caster: Caster, stop: threading.Event) -> threading.Thread:
    rng = np.random.default_rng(12)

    def run():
        k = 0
        while not stop.is_set():
            for f in epoch_frames(k, rng):
                caster.push(f, time.time())
            k += 1
            stop.wait(0.25)

    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


@pytest.mark.timeout(60)
@pytest.mark.parametrize("version", ["1.0", "2.0"])
def test_ntrip_v1_v2_sends_gga_when_the_source_table_asks(version):
    caster = Caster(version=version, wants_gga=True)
    caster.start()
    stop = threading.Event()
    _pushing(caster, stop)
    try:
        spec = parse_rtk_spec(caster.url(version=version[0]))
        src = NtripSource(spec, gga_position=HOME)
        got = asyncio.run(_first_frames(src, 8, 20))
    finally:
        stop.set()
        caster.stop()
    assert len(got) == 8 and all(f.raw[0] == 0xD3 for f in got)
    served = [f for _, f in caster.served]
    raws = [f.raw for f in got]
    assert any(served[i:i + 8] == raws for i in range(len(served)))   # in order, none lost
    assert src.status.gga_sent
    data_req = next(r for r in caster.requests if r.startswith(b"GET /pygnssutils"))
    if version == "2.0":
        assert b"Ntrip-Version: Ntrip/2.0" in data_req and b"Ntrip-GGA: $GPGGA" in data_req
    else:
        assert b"HTTP/1.0" in data_req and b"\r\n\r\n$GPGGA" in data_req
    assert b"4723.86" in data_req          # 47.397742 deg N as ddmm.mm


@pytest.mark.timeout(60)
def test_ntrip_without_gga_request_and_bad_credentials():
    caster = Caster(version="2.0", wants_gga=False)
    caster.start()
    stop = threading.Event()
    _pushing(caster, stop)
    try:
        src = NtripSource(parse_rtk_spec(caster.url()), gga_position=HOME)
        got = asyncio.run(_first_frames(src, 4, 20))
        assert len(got) == 4 and not src.status.gga_sent
        assert all(b"GGA" not in r for r in caster.requests)
        bad = NtripSource(parse_rtk_spec(caster.url(password="wrong")),
                          backoff=Backoff(0.2, 0.4))
        assert asyncio.run(_first_frames(bad, 1, 3)) == []
    finally:
        stop.set()
        caster.stop()
    assert bad.status.frames == 0 and bad.status.reconnects >= 1
    assert "401" in (bad.status.last_error or ""), bad.status.to_json()


@pytest.mark.timeout(90)
def test_a_caster_that_goes_down_is_reconnected_with_back_off():
    caster = Caster(version="2.0")
    caster.start()
    stop = threading.Event()
    _pushing(caster, stop)
    src = NtripSource(parse_rtk_spec(caster.url()), stall_s=2.0)
    times: list[float] = []
    before: list[int] = []

    async def body():
        async with asyncio.timeout(60):
            async for f in src.frames():
                times.append(f.t_unix_s)
                if len(times) == 8:
                    before.append(src.status.reconnects)
                    await asyncio.to_thread(caster.stop)
                    await asyncio.sleep(2.0)
                    await asyncio.to_thread(caster.start)
                if before and src.status.reconnects > before[0] and len(times) > 20:
                    return src.status.to_json()   # while still streaming

    try:
        st = asyncio.run(body())
    finally:
        stop.set()
        caster.stop()
    assert st is not None and st["connected"], st
    gap = max(b - a for a, b in itertools.pairwise(times[7:]))
    assert 2.0 <= gap < 10.0, (gap, st)


def test_bad_rtk_option_is_exit_2_before_anything_starts(tmp_path, capsys):
    from gcs_plugin.cli.main import main

    assert main(["fly", str(tmp_path / "none"), "--ports", "14540-14541",
                 "--rtk", "http://caster/MOUNT"]) == 2
    assert "--rtk" in capsys.readouterr().err
    assert main(["run", "--recording", str(tmp_path / "none.jsonl"), "--sim", "1",
                 "--rtk", "serial:"]) == 2
    assert main(["fly", str(tmp_path / "none"), "--ports", "14540-14541",
                 "--require-fix", "dgps"]) == 2


@pytest.mark.timeout(60)
def test_rtk_status_reads_a_caster_as_a_user_does(tmp_path):
    import json
    import subprocess

    from tests.conftest import REPO

    caster = Caster(version="2.0")
    caster.start()
    stop = threading.Event()
    _pushing(caster, stop)
    try:
        ok = subprocess.run([str(REPO / ".venv/bin/dronepaint"), "rtk", "status", caster.url(),
                             "--seconds", "3"], capture_output=True, text=True, timeout=40)
        bad = subprocess.run([str(REPO / ".venv/bin/dronepaint"), "rtk", "status",
                              caster.url(password="nope"), "--seconds", "2"],
                             capture_output=True, text=True, timeout=40)
    finally:
        stop.set()
        caster.stop()
    assert ok.returncode == 0, ok.stderr[-2000:]
    out = json.loads(ok.stdout.strip().splitlines()[-1])
    assert out["frames"] >= 8 and set(out["message_types"]) == {"1005", "1077", "1087", "1097"}
    assert bad.returncode == 1 and "401" in bad.stderr, bad.stderr[-1000:]
