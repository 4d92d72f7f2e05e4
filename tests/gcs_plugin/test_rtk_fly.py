"""RTK corrections end to end, as an operator runs them: a real NTRIP caster on loopback
(pygnssutils) serving real RTCM3 frames (pyrtcm: 1005 + MSM7 GPS/GLONASS/Galileo, one frame over
720 bytes), `dronepaint sim --plan … --gnss corrections` (3 vehicles starting at a 3-D fix with
metre-level error) and `dronepaint fly … --rtk ntrip://…` as subprocesses, judged from the
vehicles' side: the bytes each vehicle reassembled from GPS_RTCM_DATA, its fix and the flown
path in the sim's own logs.
"""

from __future__ import annotations

import contextlib
import csv
import json
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim_harness.ports import consecutive_free_udp_ports
from tests.conftest import REPO
from tests.gcs_plugin.rtk_testkit import Caster, epoch_frames
from tests.sim_log_checks import light_coverage, lit_stroke_points, read_rows

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
ORIGIN = "47.397742,8.545594,488"
ORIGIN_T = (47.397742, 8.545594, 488.0)
SQUARE = {"image_size_px": [600, 600], "strokes": [
    {"points_px": [[0, 600], [600, 600], [600, 0], [0, 0], [0, 600]], "t_s": [0, 1, 2, 3, 4]}]}
SPEEDUP = "1"   # mission swarms keep in step on the wall clock (the schedule guard)


def _plan(tmp_path: Path, speed: str = "1") -> Path:
    drawing = tmp_path / "sq.json"
    drawing.write_text(json.dumps(SQUARE))
    plan = tmp_path / "plan"
    subprocess.run([DRONEPAINT, "plan", str(drawing), "--origin", ORIGIN, "--out", str(plan),
                    "--vehicles", "3", "--depth-span", "0", "--speed", speed,
                    "--canvas-width", "4"],
                   check=True, capture_output=True, timeout=120)
    return plan


class Pusher:
    """A base station behind the caster: one epoch of frames per second of wall time."""

    def __init__(self, caster: Caster) -> None:
        self.caster, self._stop = caster, threading.Event()
        self._rng = np.random.default_rng(3)
        self._th = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            for f in epoch_frames(k, self._rng):
                self.caster.push(f, time.time())
            k += 1
            self._stop.wait(1.0)

    def __enter__(self) -> Pusher:
        self._th.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._th.join(timeout=5)


@contextlib.contextmanager
def sim(plan: Path, log: Path, *extra: str):
    port = consecutive_free_udp_ports(3)
    proc = subprocess.Popen([DRONEPAINT, "sim", "--plan", str(plan), "--base-port", str(port),
                             "--speedup", SPEEDUP, "--gnss", "corrections", "--log", str(log),
                             *extra], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert "vehicle(s)" in line, line
        yield port
    finally:
        proc.terminate()
        proc.wait(timeout=30)


@contextlib.contextmanager
def fly(plan: Path, port: int, log: Path, *extra: str):
    """`dronepaint fly` as a subprocess; killed if the test ends before it does."""
    proc = subprocess.Popen([DRONEPAINT, "fly", str(plan), "--ports", f"{port}-{port + 2}",
                             "--mode", "offboard", "--land-at-end", "--log", str(log), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _gnss_rows(log: Path, vid: int) -> list[dict]:
    with (log / f"vehicle_{vid}.gnss.csv").open() as fh:
        return list(csv.DictReader(fh))


def _contiguous_run(received: bytes, served: list[bytes]) -> tuple[int, int]:
    """(first index, count) of the served frames whose concatenation is `received`."""
    for i, f in enumerate(served):
        if received.startswith(f):
            k, pos = i, 0
            while k < len(served) and received.startswith(served[k], pos):
                pos += len(served[k])
                k += 1
            if pos == len(received):
                return i, k - i
    raise AssertionError(f"the {len(received)} bytes received are no run of the served frames")


@pytest.mark.timeout(400)
def test_fly_with_ntrip_forwards_every_frame_and_flies_the_stroke_rtk_fixed(tmp_path):
    """Key proof: every vehicle's reassembled bytes equal the caster's frames, each reaches RTK
    fixed before anything arms, and the flown strokes (sim log, the truth) are cm off."""
    plan = _plan(tmp_path)
    caster = Caster(version="2.0")
    caster.start()
    simlog, flylog = tmp_path / "simlog", tmp_path / "fly"
    try:
        with Pusher(caster), sim(plan, simlog) as port:
            with fly(plan, port, flylog, "--rtk", caster.url(), "--fix-wait", "60") as proc:
                out, err = proc.communicate(timeout=300)
            served = [f for _, f in caster.served]
    finally:
        caster.stop()
    assert proc.returncode == 0, out[-2000:] + err[-3000:]
    summary = json.loads((flylog / "fly_summary.json").read_text())
    rtk = summary["rtk"]
    assert rtk["source_status"]["connects"] == 1 and rtk["frames"] > 20
    assert set(rtk["message_types"]) == {"1005", "1077", "1087", "1097"}
    assert summary["gps_fix"]["fix_type"] == {"1": 6, "2": 6, "3": 6}
    assert summary["guards"]["gps_fix"]["tripped"] is None
    for vid in (1, 2, 3):
        received = (simlog / f"vehicle_{vid}.rtcm").read_bytes()
        first, n = _contiguous_run(received, served)
        # from the frame it first heard to the end of the flight, nothing lost or duplicated
        assert n >= rtk["frames"] - 8 and first + n >= len(served) - 8, (vid, first, n)
        assert any(len(f) > 720 for f in served[first:first + n])   # chunked in two calls
        rows = _gnss_rows(simlog, vid)
        assert rows[0]["fix_type"] == "3"
        assert float(rows[0]["err_north_m"]) ** 2 + float(rows[0]["err_east_m"]) ** 2 > 0.01
        assert int(rows[-1]["crc_errors"]) == 0
        flight = read_rows(simlog / f"vehicle_{vid}.csv")
        armed_t = min(float(r["t_s"]) for r in flight if r["armed"] == "1")
        fix_at_arm = [r["fix_type"] for r in rows if float(r["t_s"]) <= armed_t][-1]
        assert fix_at_arm == "6", (vid, armed_t)      # RTK fixed before it armed
        stroke = lit_stroke_points(plan / f"vehicle_{vid}.trajectory.csv")
        cov = light_coverage(flight, stroke, ORIGIN_T)
        print(f"vehicle {vid}: {({k: round(v, 4) for k, v in cov.items()})}")
        assert cov["samples_on"] > 50 and cov["error_mean_m"] < 0.08, cov
        assert cov["error_max_m"] < 0.30, cov


@pytest.mark.timeout(200)
def test_fly_without_corrections_is_refused_nothing_armed(tmp_path):
    """The same flight with no --rtk: the vehicles stay at a 3-D fix, fly waits --fix-wait and
    refuses with exit 2 naming each vehicle; the sim logs show none ever armed."""
    plan = _plan(tmp_path)
    simlog, flylog = tmp_path / "simlog", tmp_path / "fly"
    with sim(plan, simlog) as port, fly(plan, port, flylog, "--fix-wait", "4") as proc:
        out, err = proc.communicate(timeout=150)
    assert proc.returncode == 2, out[-2000:] + err[-2000:]
    assert "GPS fix below the required rtk-fixed" in err
    for vid in (1, 2, 3):
        assert f"px4:{vid}: 3-D fix" in err
        assert all(r["armed"] == "0" for r in read_rows(simlog / f"vehicle_{vid}.csv"))


def _summary(flylog: Path) -> dict | None:
    try:
        return json.loads((flylog / "fly_summary.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _painting(flylog: Path) -> bool:
    """fly's streamed flight_1.csv has a light-on sample."""
    try:
        with (flylog / "flight_1.csv").open() as fh:
            return any(r.get("light_on") in ("1", "True", "true") for r in csv.DictReader(fh))
    except FileNotFoundError:
        return False


def _poll(flylog: Path, pred, timeout_s: float, what: str) -> dict:
    """Wait for an event: fly's periodic fly_summary.json satisfying pred (timeout fails)."""
    deadline = time.monotonic() + timeout_s
    s = None
    while time.monotonic() < deadline:
        s = _summary(flylog)
        if s and pred(s):
            return s
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}: {s}")


@pytest.mark.slow
@pytest.mark.timeout(400)
def test_caster_drop_is_reconnected_and_corrections_that_stop_hold_the_swarm(tmp_path):
    """Mid-show the caster goes down for 2 s and comes back: fly reconnects and the vehicles
    keep RTK fixed. Then the base station stops sending: every vehicle falls back to a 3-D
    fix, the live fix guard holds the whole swarm (sim log: AUTO_LOITER, then landed)."""
    plan = _plan(tmp_path, speed="0.5")
    caster = Caster(version="2.0")
    caster.start()
    simlog, flylog = tmp_path / "simlog", tmp_path / "fly"
    pusher = Pusher(caster)
    try:
        with pusher, sim(plan, simlog) as port, \
                fly(plan, port, flylog, "--rtk", caster.url()) as proc:
            _poll(flylog, lambda s: _painting(flylog), 150, "vehicle 1 painting")
            caster.stop()
            time.sleep(2.0)                    # the outage itself
            caster.start()
            s = _poll(flylog, lambda s: s["rtk"]["source_status"]["reconnects"] >= 1
                      and s["rtk"]["source_status"]["connected"], 60, "the reconnect")
            back_unix = time.time()
            frames_back = s["rtk"]["frames"]
            _poll(flylog, lambda s: s["rtk"]["frames"] > frames_back + 8, 30, "frames after it")
            pusher.__exit__()                  # the base station stops for good
            stopped_unix = time.time()
            out, err = proc.communicate(timeout=200)
    finally:
        caster.stop()
    summary = json.loads((flylog / "fly_summary.json").read_text())
    guard = summary["guards"]["gps_fix"]
    assert guard["tripped"] and "lost its GPS fix" in guard["tripped"], (guard, err[-2000:])
    assert proc.returncode == 1, out[-1500:] + err[-1500:]
    assert summary["rtk"]["source_status"]["reconnects"] >= 1
    for vid in (1, 2, 3):
        rows = _gnss_rows(simlog, vid)
        frames = list(csv.DictReader((simlog / f"vehicle_{vid}.rtcm.csv").open()))
        arrivals = [float(r["unix_s"]) for r in frames]
        # corrections arrived again after the caster came back, and stopped with the base
        assert any(back_unix <= t < stopped_unix for t in arrivals)
        assert max(arrivals) < stopped_unix + 1.0
        # the vehicle kept RTK fixed through the 2 s outage (its receiver waits 10 s) ...
        flight = read_rows(simlog / f"vehicle_{vid}.csv")
        fixes = [int(r["fix_type"]) for r in rows]
        first6 = fixes.index(6)
        fell = [i for i in range(first6, len(fixes)) if fixes[i] == 3]
        assert fell, fixes
        assert all(f == 6 for f in fixes[first6:fell[0]])   # no drop before the base stopped
        # ... and after the fall-back the swarm was held (PX4's HOLD), then landed
        t_fell = float(rows[fell[0] - 1]["t_s"])        # last sample still fixed
        modes = [r["mode"] for r in flight if float(r["t_s"]) >= t_fell]
        assert "OFFBOARD" in modes and "AUTO_LOITER" in modes, (vid, sorted(set(modes)))
        held = modes.index("AUTO_LOITER")
        assert "OFFBOARD" not in modes[held:], vid      # painting ended with the hold
        assert flight[-1]["armed"] == "0", vid           # then --land-at-end landed it
