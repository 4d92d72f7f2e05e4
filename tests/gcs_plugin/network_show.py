"""A show on several MAVLink networks run as a user runs it (issue 17), for the tests and
`bench/bench_fly_scale.py`: `dronepaint plan` (copies of a short line on a horizontal grid, N per
network), one `dronepaint sim --plan --network K [--part J/M]` per network and part, one
`dronepaint fly --network K=PORTS …`, all subprocesses on free ports; judged from the sims' own
flight logs (`tests.sim_log_checks`): each vehicle's light-on samples against the lit stroke of
its own plan.
"""

from __future__ import annotations

import json
import random
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from sim_harness.ports import udp_ports_free
from tests.sim_log_checks import light_coverage, lit_stroke_points, read_rows

DRONEPAINT = str(Path(sys.executable).parent / "dronepaint")
ORIGIN = (47.397742, 8.545594, 488.0)
LINE = {"image_size_px": [640, 480], "strokes": [
    {"t_s": [0, 0.5, 1.0, 1.5], "points_px": [[220, 300], [320, 300], [420, 300], [420, 200]]}]}
_STOPPED = re.compile(r"stopped at vehicle time ([\d.]+) s \(real-time factor ([\d.]+), "
                      r"worst lag (\d+) ms\)")


def plan_show(tmp: Path, vehicles: int, per_network: int, *extra: str) -> Path:
    """`dronepaint plan` of `vehicles` copies of a 3 m line, 8 m apart on a horizontal grid."""
    drawing = tmp / "line.json"
    drawing.write_text(json.dumps(LINE))
    out = tmp / "plan"
    r = subprocess.run([DRONEPAINT, "plan", str(drawing), "--origin", ",".join(map(str, ORIGIN)),
                        "--vehicles", str(vehicles), "--vehicles-per-network", str(per_network),
                        "--formation", "grid", "--formation-plane", "horizontal", "--share",
                        "copy", "--speed", "1", "--canvas-width", "4", "--base-alt", "4",
                        "--out", str(out), *extra], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


@dataclass
class ShowRun:
    """What one run left: the fly process, its summary, each sim's stop line, the load."""

    plan_dir: Path
    sim_log: Path
    fly_dir: Path
    networks: dict[int, int]                  # network → its number of vehicles
    fly: subprocess.CompletedProcess
    fly_wall_s: float
    fly_cpu_s: float
    sims: list[dict] = field(default_factory=list)
    uptime: tuple[str, str] = ("", "")

    @property
    def summary(self) -> dict:
        return json.loads((self.fly_dir / "fly_summary.json").read_text())

    def sim_log_of(self, network: int, system_id: int) -> Path:
        sub = f"network_{network}/" if len(self.networks) > 1 else ""
        return self.sim_log / f"{sub}vehicle_{system_id}.csv"


def listen_ports(n: int, lo: int = 20000, hi: int = 32000) -> int:
    """A base port P with P..P+n-1 free, below Linux's ephemeral range (32768+): the hundreds
    of sockets the sims send from take ephemeral ports, and one of them inside fly's listen
    range took its port ("Address already in use")."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(lo, hi - n)
        if udp_ports_free(range(base, base + n)) and udp_ports_free(range(base, base + n),
                                                                    "0.0.0.0"):
            return base
    raise RuntimeError(f"no run of {n} free UDP ports in {lo}..{hi}")


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _start_sims(plan_dir: Path, networks: dict[int, int], bases: dict[int, int], log: Path,
                parts: int, speedup: float) -> list[subprocess.Popen]:
    procs = []
    for net in networks:
        for part in range(1, parts + 1):
            procs.append(subprocess.Popen(
                [DRONEPAINT, "sim", "--plan", str(plan_dir), "--network", str(net), "--part",
                 f"{part}/{parts}", "--base-port", str(bases[net]), "--speedup", str(speedup),
                 "--light-output", "9", "--log", str(log)],
                stderr=subprocess.PIPE, text=True))
    for p in procs:  # the status line: that fleet is up
        line = p.stderr.readline()
        assert "vehicle(s)" in line, line
    return procs


def _stop_sims(procs: list[subprocess.Popen]) -> list[dict]:
    out = []
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            err = p.communicate(timeout=60)[1]
        except subprocess.TimeoutExpired:
            p.kill()
            err = p.communicate()[1]
        m = _STOPPED.search(err or "")
        out.append({"vehicle_time_s": float(m.group(1)), "real_time_factor": float(m.group(2)),
                    "worst_lag_ms": int(m.group(3))} if m else {"error": err[-500:]})
    return out


def fly_show(plan_dir: Path, tmp: Path, *, parts: int = 1, speedup: float = 1.0,
             fly_args: tuple[str, ...] = (), timeout_s: float = 600.0) -> ShowRun:
    """Every network of the plan simulated (`parts` processes each, at `speedup`) on its own
    free port range, flown by one `dronepaint fly --land-at-end`."""
    nets = {n["network"]: n["vehicles"]
            for n in json.loads((plan_dir / "summary.json").read_text())["networks"]}
    base = listen_ports(sum(nets.values()))
    bases, at = {}, base
    for net, size in nets.items():
        bases[net], at = at, at + size
    log, fly_dir = tmp / "sim", tmp / "fly"
    procs = _start_sims(plan_dir, nets, bases, log, parts, speedup)
    up0 = _uptime()
    ranges = [f"--network={n}={bases[n]}-{bases[n] + size - 1}" for n, size in nets.items()]
    t0, cpu0 = time.monotonic(), _children_cpu_s()
    try:
        fly = subprocess.run([DRONEPAINT, "fly", str(plan_dir), *ranges, "--land-at-end",
                              "--log", str(fly_dir), *fly_args],
                             capture_output=True, text=True, timeout=timeout_s)
    finally:
        wall, cpu = time.monotonic() - t0, _children_cpu_s() - cpu0  # the sims: not waited yet
        up1 = _uptime()
        sims = _stop_sims(procs)
    return ShowRun(plan_dir, log, fly_dir, nets, fly, wall, cpu, sims, (up0, up1))


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def strokes_flown(run: ShowRun, vehicles: list[dict] | None = None, near_m: float = 0.3,
                  stray_m: float = 0.5) -> dict[int, dict]:
    """{plan vehicle id: `light_coverage` of its own sim log against its own lit stroke} (the
    radii suit mission mode: PX4 flies its waypoints within ~0.2 m; the copies are 8 m apart)."""
    out = {}
    plan = json.loads((run.plan_dir / "summary.json").read_text())
    for v in vehicles or plan["vehicles"]:
        rows = read_rows(run.sim_log_of(v["network"], v["system_id"]))
        stroke = lit_stroke_points(run.plan_dir / f"vehicle_{v['id']}.trajectory.csv")
        out[v["id"]] = light_coverage(rows, stroke, ORIGIN, near_m, stray_m)
    return out
