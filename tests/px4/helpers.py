"""The px4 tier's shared steps: the README's commands as subprocesses, a short square stroke,
PX4 vehicles observed from their own streams, measured numbers written to tests/artifacts/."""

from __future__ import annotations

import contextlib
import itertools
import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from tests.px4.px4_observe import MavPeer, TruthRecorder
from tests.px4.px4_paths import StrokeScore, read_stroke, score_stroke, truth_enu
from tests.px4.px4_sitl import REPO, Px4Instance

DRONEPAINT = Path(sys.executable).parent / "dronepaint"
ARTIFACTS = REPO / "tests" / "artifacts"
ORIGIN = (47.397742, 8.545594, 488.0)
ORIGIN_ARG = ",".join(str(v) for v in ORIGIN)
LIGHT_OUTPUT = 9          # the plan's default light output; PWM_MAIN_FUNC9 = 301 (set 1)
PX4_LIGHT_PARAMS = {"PWM_MAIN_FUNC9": 301}


def dronepaint(*args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    """Run `dronepaint ARGS` as a user does; stdout/stderr captured as text."""
    return subprocess.run([str(DRONEPAINT), *args], capture_output=True, text=True,
                          timeout=timeout_s, cwd=REPO)


def write_square(path: Path, side_px: float = 300.0, image_px: int = 600) -> Path:
    """A hand-drawn-like square stroke (dense samples, 50 Hz), centred in the image. With
    `--canvas-width 10` on a 600 px image a 300 px side is a 5 m square."""
    lo, hi = (image_px - side_px) / 2, (image_px + side_px) / 2
    corners = [(lo, hi), (hi, hi), (hi, lo), (lo, lo), (lo, hi)]
    pts: list[list[float]] = []
    for (u0, v0), (u1, v1) in itertools.pairwise(corners):
        for f in np.linspace(0.0, 1.0, 61)[:-1]:
            pts.append([u0 + (u1 - u0) * f, v0 + (v1 - v0) * f])
    pts.append(list(corners[-1]))
    path.write_text(json.dumps({"image_size_px": [image_px, image_px], "strokes": [
        {"t_s": [round(0.02 * k, 3) for k in range(len(pts))], "points_px": pts}]}))
    return path


def plan_square(out: Path, *extra: str, speed_m_s: float = 1.0) -> Path:
    """`dronepaint plan` of the 5 m square at `speed_m_s`; the plan folder."""
    drawing = write_square(out.parent / f"{out.name}_square.json")
    r = dronepaint("plan", str(drawing), "--origin", ORIGIN_ARG, "--out", str(out), "--speed",
                   str(speed_m_s), "--canvas-width", "10", "--base-alt", "5", *extra,
                   timeout_s=120)
    assert r.returncode == 0, f"dronepaint plan failed ({r.returncode}):\n{r.stderr}"
    return out


#: PX4 SITL's SIH GPS reports a 3-D fix (fix_type 3), never RTK, even with `--noise rtk`; fly's
#: default (--require-fix rtk-fixed, for outdoor shows) would refuse it
SITL_FIX = ("--require-fix", "3d")


def fly_args(plan_dir: Path, instances: list[Px4Instance], log: Path, *extra: str) -> list[str]:
    urls = ",".join(f"udpin://0.0.0.0:{i.api_port}" for i in instances)
    return ["fly", str(plan_dir), "--connect", urls, "--log", str(log), *SITL_FIX, *extra]


@dataclass
class Watch:
    """PX4's own streams of one instance: ground truth and its GCS link."""

    instance: Px4Instance
    truth: TruthRecorder
    peer: MavPeer


@contextlib.contextmanager
def watching(instances: list[Px4Instance]) -> Iterator[list[Watch]]:
    """Ground truth + GCS-link peer for each instance, ready (first heartbeat and truth seen)."""
    watches: list[Watch] = []
    try:
        for inst in instances:
            w = Watch(inst, TruthRecorder(inst.truth_port),
                      MavPeer(f"udpout:127.0.0.1:{inst.gcs_port}", inst.system_id))
            watches.append(w)
            assert w.peer.wait_heartbeat(10.0), f"no heartbeat from PX4 instance {inst.instance}"
            assert w.truth.wait_samples(5, 10.0), f"no ground truth from PX4 {inst.instance}"
        yield watches
    finally:
        for w in watches:
            w.peer.close()
            w.truth.close()


def wait_until(pred, timeout_s: float, poll_s: float = 0.2) -> bool:
    """Poll a condition on PX4's streams (an event we cannot subscribe to) up to timeout_s."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if pred():
            return True
        time.sleep(poll_s)
    return bool(pred())


def write_artifact(name: str, key: str, record: dict) -> Path:
    """Merge `record` under `key` into tests/artifacts/NAME (JSON), so measured numbers are kept
    even when a target is missed."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / name
    data = json.loads(path.read_text()) if path.exists() else {}
    data[key] = {**record, "t_unix_s": round(time.time(), 1)}
    path.write_text(json.dumps(data, indent=2, sort_keys=True))
    print(f"{name} {key}: {json.dumps(record)}")
    return path


def fly_summary(log: Path) -> dict:
    return json.loads((log / "fly_summary.json").read_text())


class Rig:
    """The PX4 instances a test module runs, observed from PX4's side. `start` replaces the
    previous set (PX4's fixed ports allow one per machine). One observer per instance lifetime:
    PX4's GCS link answers only its first partner."""

    def __init__(self, start_sitl) -> None:
        self._start_sitl = start_sitl
        self.sitl = None
        self.watches: list[Watch] = []
        self._ctx = None

    def start(self, n: int, **kw) -> list[Watch]:
        self.close()
        self.sitl = self._start_sitl(n, **kw)
        self._ctx = watching(self.sitl.instances)
        self.watches = self._ctx.__enter__()
        return self.watches

    @property
    def instances(self) -> list[Px4Instance]:
        return self.sitl.instances

    def close(self) -> None:
        if self._ctx is not None:
            self._ctx.__exit__(None, None, None)
            self._ctx, self.watches = None, []
        if self.sitl is not None:
            self.sitl.stop()


@dataclass
class Flight:
    """One `dronepaint fly` run against the rig: its wall-clock window and what PX4 itself
    reported meanwhile (kept with the flight, since the rig may be restarted afterwards)."""

    proc: subprocess.CompletedProcess
    log: Path
    t0_wall_s: float
    t1_wall_s: float
    truth: list[list[tuple[float, float, float, float]]]
    estimate: list[list[tuple[float, float, float, float]]]
    lights: list[list[tuple[float, int]]]

    @property
    def summary(self) -> dict | None:
        path = self.log / "fly_summary.json"
        return json.loads(path.read_text()) if path.exists() else None

    def describe(self) -> str:
        return (f"dronepaint fly rc {self.proc.returncode}\nstdout: {self.proc.stdout[-2000:]}"
                f"\nstderr: {self.proc.stderr[-3000:]}")


def fly(rig: Rig, plan_dir: Path, log: Path, *extra: str, timeout_s: float = 280.0) -> Flight:
    t0 = time.time()
    proc = dronepaint(*fly_args(plan_dir, rig.instances, log, *extra), timeout_s=timeout_s)
    t1 = time.time()
    truth = [w.truth.between(t0, t1) for w in rig.watches]
    estimate = [[e for e in list(w.peer.estimates) if t0 <= e[0] <= t1] for w in rig.watches]
    lights = [[(t, v) for t, v in w.peer.servo_changes(LIGHT_OUTPUT) if t0 <= t <= t1]
              for w in rig.watches]
    return Flight(proc, log, t0, t1, truth, estimate, lights)


def score(flight: Flight, plan_dir: Path, vehicle_id: int,
          source: str = "truth") -> StrokeScore:
    """The path of vehicle `vehicle_id` (= PX4 instance `vehicle_id`) during `flight` against
    that plan vehicle's lit stroke: SIH's true position (`truth`, what the audience sees) or
    PX4's own estimate (`estimate`, GLOBAL_POSITION_INT: the frame the targets and the recorded
    PX4 flights in ../shared/data/px4_sitl are stated in)."""
    samples = flight.truth if source == "truth" else flight.estimate
    t, pos = truth_enu(samples[vehicle_id - 1], ORIGIN)
    return score_stroke(t, pos, read_stroke(plan_dir / f"vehicle_{vehicle_id}.trajectory.csv"))


class SimVehicles:
    """`dronepaint sim --plan PLAN_DIR` on free ports as a subprocess (the project's simulator,
    flown the same way as PX4 for the comparison); SIGTERM at exit flushes its flight logs."""

    def __init__(self, plan_dir: Path, log: Path, *extra: str) -> None:
        from sim_harness.ports import free_udp_ports

        n = len(list(plan_dir.glob("vehicle_*.plan")))
        self.ports = free_udp_ports(n)
        self.log = log
        self.args = ["sim", "--plan", str(plan_dir), "--base-port", str(self.ports[0]),
                     "--log", str(log), "--speedup", "1", "--param", "PWM_MAIN_FUNC9=301",
                     # the same sensor noise as the PX4 it is compared with (run.sh --noise rtk:
                     # GPS 2 cm): a noiseless sim is kinder than PX4 by construction
                     "--noise", "rtk", *extra]
        self.stderr: list[str] = []
        self._up = threading.Event()
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> SimVehicles:
        self.proc = subprocess.Popen([str(DRONEPAINT), *self.args], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, cwd=REPO)
        threading.Thread(target=self._read, daemon=True).start()
        if not self._up.wait(60.0) or self.proc.poll() is not None:
            self.__exit__()
            raise AssertionError(f"dronepaint sim did not come up: {self.stderr[-10:]}")
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line.rstrip())
            if "sending to udp ports" in line:
                self._up.set()
        self._up.set()

    @property
    def urls(self) -> str:
        """`dronepaint fly --connect` URLs for the first n simulated vehicles."""
        return ",".join(f"udpin://0.0.0.0:{p}" for p in self.ports)

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)


def sim_score(log: Path, plan_dir: Path, vehicle_id: int,
              source: str = "truth") -> StrokeScore:
    """The sim's own flight log (positions from its home = the plan's home) against the plan's
    stroke, scored exactly as PX4's are: its true position (`truth`: east_m/north_m/up_m) or
    the estimate it flies on (`estimate`: est_east_m/…, what PX4's telemetry reports)."""
    import csv as _csv

    rows = list(_csv.DictReader((log / f"vehicle_{vehicle_id}.csv").open()))
    home = json.loads((plan_dir / f"vehicle_{vehicle_id}.plan").read_text())[
        "mission"]["plannedHomePosition"]
    pre = "" if source == "truth" else "est_"
    t = np.array([float(r["t_s"]) for r in rows])
    enu = np.array([[float(r[f"{pre}{k}_m"]) for k in ("east", "north", "up")] for r in rows])
    e0, n0, u0 = pymap3d.geodetic2enu(*home[:3], *ORIGIN)
    return score_stroke(t, enu + np.array([e0, n0, u0]), read_stroke(
        plan_dir / f"vehicle_{vehicle_id}.trajectory.csv"))


@dataclass
class SideBySide:
    """The same plan and `dronepaint fly` command flown on PX4 and on `dronepaint sim`."""

    px4: Flight
    sim_proc: subprocess.CompletedProcess
    sim_log: Path


def fly_px4_and_sim(rig: Rig, plan_dir: Path, out: Path, *extra: str,
                    together: bool = True) -> SideBySide:
    """Fly PX4 and the sim; `together` flies them at the same time (same machine load, one
    real-time flight's wall time). Offboard is flown one after the other: two ground stations
    streaming at once on 2 loaded cores made fly's own guard stop PX4's stream ("fell 0.66 s
    behind its 20 Hz schedule")."""
    sim_log, sim_fly_log = out / "sim_log", out / "sim_fly"
    result: dict = {}
    flight = None if together else fly(rig, plan_dir, out / "px4_fly", *extra)
    with SimVehicles(plan_dir, sim_log) as sim:
        worker = threading.Thread(target=lambda: result.update(proc=dronepaint(
            "fly", str(plan_dir), "--connect", sim.urls, "--log", str(sim_fly_log), *SITL_FIX,
            *extra, timeout_s=280)))
        worker.start()
        if flight is None:
            flight = fly(rig, plan_dir, out / "px4_fly", *extra)
        worker.join(300)
    return SideBySide(flight, result["proc"], sim_log)
