"""The README's flow as a user runs it: `dronepaint plan` → `dronepaint sim --plan` (vehicles at
the plans' homes, read from their own telemetry) → `dronepaint fly --mode offboard`, judged from
the sim's own flight log (path error and stroke time of what the vehicle flew, the light it put
out)."""

from __future__ import annotations

import csv
import itertools
import json
import math
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sim_harness.geodesy import geodetic2ned
from sim_harness.ports import free_udp_ports
from tests.conftest import REPO
from tests.geometry_oracle import distance_to_polyline

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
ORIGIN = "47.397742,8.545594,488"


def _square_drawing(path: Path) -> Path:
    """A hand-drawn-like square (45 samples per side at 30 FPS) in a 640x480 image."""
    corners = np.array([[170, 370], [370, 370], [370, 170], [170, 170], [170, 370]], float)
    s = np.linspace(0, 1, 45)[1:, None]
    bell = s - np.sin(2 * np.pi * s) / (2 * np.pi)
    pts = np.concatenate([corners[:1]] + [a + bell * (b - a)
                                          for a, b in itertools.pairwise(corners)])
    t = np.arange(len(pts)) / 30.0
    path.write_text(json.dumps({"image_size_px": [640, 480], "strokes": [
        {"t_s": t.round(4).tolist(), "points_px": pts.round(2).tolist()}]}))
    return path


def _plan(tmp_path: Path, *extra: str) -> Path:
    out = tmp_path / "plan"
    subprocess.run([DRONEPAINT, "plan", str(_square_drawing(tmp_path / "square.json")),
                    "--origin", ORIGIN, "--out", str(out), "--canvas-width", "19.2",
                    "--speed", "1", *extra], check=True, capture_output=True, timeout=120)
    return out


def _homes(plan_dir: Path) -> dict[int, tuple[float, float, float]]:
    out = {}
    for f in sorted(plan_dir.glob("vehicle_*.plan")):
        out[int(f.stem.split("_")[1])] = tuple(
            json.loads(f.read_text())["mission"]["plannedHomePosition"])
    return out


def _sim(plan_dir: Path, base_port: int, *extra: str) -> subprocess.Popen:
    proc = subprocess.Popen([DRONEPAINT, "sim", "--plan", str(plan_dir), "--base-port",
                             str(base_port), *extra], stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()  # the status line: the fleet is up
    assert "vehicle(s)" in line, line
    return proc


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


@pytest.mark.timeout(180)
def test_sim_plan_spawns_each_vehicle_at_its_plan_home(tmp_path: Path) -> None:
    plan_dir = _plan(tmp_path, "--vehicles", "3", "--formation", "line",
                     "--home-spacing", "7")
    homes = _homes(plan_dir)
    assert sorted(homes) == [1, 2, 3]
    base = min(free_udp_ports(3))
    ports = [base + i for i in range(3)]
    conns = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{p}", source_system=245)
             for p in ports]
    proc = _sim(plan_dir, base)
    try:
        for (vid, home), conn in zip(sorted(homes.items()), conns, strict=True):
            deadline = time.monotonic() + 20
            msg = None
            while time.monotonic() < deadline:
                msg = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1)
                if msg is not None:
                    break
            assert msg is not None, f"no position from vehicle {vid}"
            assert msg.get_srcSystem() == vid
            n, e, d = geodetic2ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, *home)
            assert math.hypot(n, e) < 0.05 and abs(d) < 0.05, (vid, n, e, d)
    finally:
        _stop(proc)
        for c in conns:
            c.close()


@pytest.mark.timeout(240)
def test_offboard_fly_from_the_cli_completes_at_the_planned_speed(tmp_path: Path) -> None:
    """Key proof of issue 13's offboard failure, at --speedup 1 (PX4 SITL runs in real time):
    the 6 m square flies at its 1 m/s schedule; path error and stroke time from the sim's log."""
    plan_dir = _plan(tmp_path)
    (port,) = free_udp_ports(1)
    log = tmp_path / "simlog"
    proc = _sim(plan_dir, port, "--speedup", "1", "--log", str(log), "--light-output", "9")
    try:
        fly = subprocess.run([DRONEPAINT, "fly", str(plan_dir), "--ports", f"{port}-{port}",
                              "--mode", "offboard", "--log", str(tmp_path / "fly"),
                              "--timeout", "150"], capture_output=True, text=True, timeout=200)
    finally:
        _stop(proc)
    assert fly.returncode == 0, fly.stdout + fly.stderr
    summary = json.loads((tmp_path / "fly" / "fly_summary.json").read_text())
    schedule_s = summary["vehicles"][0]["planned_duration_s"]
    traj = list(csv.DictReader((plan_dir / "vehicle_1.trajectory.csv").open()))
    path = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in traj])
    rows = list(csv.DictReader((log / "vehicle_1.csv").open()))
    t = np.array([float(r["t_s"]) for r in rows])
    p = np.array([[float(r["east_m"]), float(r["north_m"]), float(r["up_m"])] for r in rows])
    off = np.array([r["mode"] == "OFFBOARD" for r in rows])
    # The stroke: from leaving its first point to reaching its last (closed square: the last
    # arrival after half the schedule), both in OFFBOARD.
    # (the last sample at the start before the vehicle gets 0.5 m away: a vehicle settling
    # onto the first point after its transit passes in and out of 5 cm first, as PX4 does)
    d0 = np.linalg.norm(p - path[0], axis=1)
    near0 = off & (d0 < 0.05)
    first = int(np.flatnonzero(near0)[0])
    gone = first + int(np.argmax(d0[first:] > 0.5))
    i0 = int(np.flatnonzero(near0[:gone])[-1])
    end = np.flatnonzero(off & (t > t[i0] + schedule_s / 2)
                         & (np.linalg.norm(p - path[-1], axis=1) < 0.05))
    assert len(end), "the vehicle never reached the stroke's end"
    i1 = int(end[0])
    err = distance_to_polyline(p[i0:i1 + 1], path)
    stroke_s = t[i1] - t[i0]
    print(f"offboard stroke {stroke_s:.1f} s (schedule {schedule_s:.1f} s), path error "
          f"mean {err.mean() * 100:.1f} cm max {err.max() * 100:.1f} cm")
    assert abs(stroke_s / schedule_s - 1.0) < 0.1
    assert err.mean() < 0.04 and err.max() < 0.15
    v = np.linalg.norm(np.diff(p[i0:i1 + 1], axis=0), axis=1) / np.diff(t[i0:i1 + 1])
    # every leg reaches the 1 m/s cruise; catching up after a corner goes faster for a moment
    # (fly's offboard MPC_XY_P 1.8: PX4 SITL's own 99th percentile 1.21-1.23 m/s on the px4
    # tier's square, 1.13-1.17 with PX4's default 0.95)
    assert 0.9 < np.percentile(v, 99) < 1.3
    # The light the vehicle put out (output 9 > 1500 us, fly's DO_SET_ACTUATOR commands).
    lit = np.array([r["light_on"] == "1" for r in rows])
    print(f"light on {lit[i0:i1 + 1].mean() * 100:.1f} % of the stroke, "
          f"{lit[:i0].sum() + lit[i1 + 1:].sum()} samples outside it")
    assert lit[i0:i1 + 1].mean() > 0.95
    assert all("9:" in r["light_pwm"] for r in rows[i0:i1 + 1])
