"""Three real PX4 SIH quads (RTK noise): homes checked, synchronized start, separation kept, and
a vehicle killed mid-show — judged from PX4's ground truth and its own GCS-link heartbeats."""

from __future__ import annotations

import subprocess
import threading
import time

import numpy as np
import pymap3d
import pytest

from tests.px4 import helpers as h

pytestmark = [pytest.mark.px4, pytest.mark.timeout(420)]
N = 3
CLIMB_M = 0.3           # a vehicle has taken off once it is this far above where it stood
HOME_OFFSET_M = 4.0     # PX4 started this far east of every plan home for the refusal test


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    """The 5 m square painted together by 3 vehicles (`--share split`: short flights)."""
    return h.plan_square(tmp_path_factory.mktemp("plan") / "plan", "--vehicles", str(N),
                         "--share", "split")


def _homes(plan_dir, east_m: float = 0.0) -> str:
    out = []
    for i in range(1, N + 1):
        lat, lon, alt = h.json.loads((plan_dir / f"vehicle_{i}.plan").read_text())[
            "mission"]["plannedHomePosition"][:3]
        lat2, lon2, _ = pymap3d.enu2geodetic(east_m, 0.0, 0.0, lat, lon, alt)
        out.append(f"{lat2:.9f},{lon2:.9f},{alt}")
    return ";".join(out)


def test_px4_away_from_plan_homes_is_refused(px4_rig, plan_dir, tmp_path):
    px4_rig.start(N, homes=_homes(plan_dir, HOME_OFFSET_M), params=h.PX4_LIGHT_PARAMS)
    flight = h.fly(px4_rig, plan_dir, tmp_path / "log", timeout_s=120)
    armed = [w.instance.instance for w in px4_rig.watches
             if any(m.armed for m in w.peer.modes if m.t_wall_s >= flight.t0_wall_s)]
    moved = [k + 1 for k, tr in enumerate(flight.truth) if _climb_time(tr) is not None]
    h.write_artifact("px4_tier.json", "homes_refused", {
        "fly_rc": flight.proc.returncode, "stderr": flight.proc.stderr[-600:],
        "armed": armed, "moved": moved})
    assert flight.proc.returncode == 2, flight.describe()
    assert "home" in flight.proc.stderr.lower(), flight.describe()
    assert not armed and not moved, (armed, moved)


def _climb_time(truth) -> float | None:
    """When a vehicle's true position first rose CLIMB_M above where it stood."""
    s = np.asarray(truth).reshape(-1, 4)
    if not len(s):
        return None
    up = s[:, 3] - s[0, 3]
    k = np.nonzero(up > CLIMB_M)[0]
    return float(s[k[0], 0]) if len(k) else None


def _min_separation(truths, t0: float, t1: float) -> tuple[float, float]:
    """(minimum pairwise true distance, at t) on a 10 Hz grid while all are airborne."""
    grid = np.arange(t0, t1, 0.1)
    tracks = []
    for truth in truths:
        t, p = h.truth_enu(truth, h.ORIGIN)
        tracks.append(np.column_stack([np.interp(grid, t, p[:, k]) for k in range(3)]))
    best = (np.inf, np.nan)
    for a in range(len(tracks)):
        for b in range(a + 1, len(tracks)):
            d = np.linalg.norm(tracks[a] - tracks[b], axis=1)
            k = int(np.argmin(d))
            best = min(best, (float(d[k]), float(grid[k])))
    return best


@pytest.fixture(scope="module")
def swarm_flight(px4_rig, plan_dir, tmp_path_factory):
    px4_rig.start(N, plan_dir=plan_dir, params=h.PX4_LIGHT_PARAMS)
    return h.fly(px4_rig, plan_dir, tmp_path_factory.mktemp("fly3"), "--land-at-end")


def test_three_vehicles_start_together_and_keep_separation(px4_rig, plan_dir, swarm_flight):
    climbs = [_climb_time(tr) for tr in swarm_flight.truth]
    summary = h.json.loads((plan_dir / "summary.json").read_text())
    limit = summary["min_separation_limit_m"]
    ok_climbs = [c for c in climbs if c is not None]
    sep = (np.nan, np.nan)
    if len(ok_climbs) == N:
        sep = _min_separation(swarm_flight.truth, max(ok_climbs) + 2.0, swarm_flight.t1_wall_s)
    scores = [h.score(swarm_flight, plan_dir, k + 1).as_dict() for k in range(N)]
    h.write_artifact("px4_tier.json", "swarm", {
        "fly_rc": swarm_flight.proc.returncode,
        "takeoff_spread_s": ok_climbs and round(max(ok_climbs) - min(ok_climbs), 3),
        "min_separation_m": round(sep[0], 3), "plan_min_separation_m":
        summary["min_separation_m"], "limit_m": limit, "strokes": scores,
        "fly_start_spread_s": (swarm_flight.summary or {}).get("start_spread_s")})
    assert swarm_flight.proc.returncode == 0, swarm_flight.describe()
    assert len(ok_climbs) == N, climbs
    assert max(ok_climbs) - min(ok_climbs) <= 0.5, climbs
    assert sep[0] >= limit, sep
    assert all(s["reached_end"] for s in scores), scores


def test_vehicle_killed_mid_show_policy_holds_the_others(px4_rig, plan_dir, tmp_path):
    """kill -9 of PX4 instance 3 while all paint: fly's default policy (hold_all) holds 1 and 2
    (PX4 reports AUTO.LOITER, the true positions stop), and fly fails naming vehicle 3."""
    px4_rig.start(N, plan_dir=plan_dir, params=h.PX4_LIGHT_PARAMS)
    log = tmp_path / "log"
    t0 = time.time()
    proc = subprocess.Popen([str(h.DRONEPAINT), *h.fly_args(plan_dir, px4_rig.instances, log,
                                                              "--timeout", "120")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out: dict = {}
    reader = threading.Thread(target=lambda: out.update(zip(("stdout", "stderr"),
                                                            proc.communicate(), strict=True)))
    reader.start()
    w1 = px4_rig.watches[0]
    lit = h.wait_until(lambda: any(v == 2000 for _, v in w1.peer.servo_changes(h.LIGHT_OUTPUT)),
                       120.0)
    t_kill = time.time()
    if lit:
        time.sleep(2.0)  # two seconds into the painting: all three are moving
        t_kill = time.time()
        px4_rig.sitl.kill_instance(3)
    reader.join(200)
    if proc.poll() is None:
        proc.kill()
        reader.join(10)
    t_end = time.time()
    holds = {w.instance.instance: _first_mode(w, "AUTO.LOITER", t_kill) for w in
             px4_rig.watches[:2]}
    drift = {k: _drift_after(px4_rig.watches[k - 1], (holds[k] or t_end) + 3.0, 5.0)
             for k in holds}
    summary = h.fly_summary(log) if (log / "fly_summary.json").exists() else {}
    h.write_artifact("px4_tier.json", "killed_vehicle", {
        "lit_before_kill": lit, "fly_rc": proc.returncode,
        "hold_after_kill_s": {k: v and round(v - t_kill, 2) for k, v in holds.items()},
        "drift_m_5s_after_hold": drift, "failed": summary.get("failed"),
        "states": {v["id"]: v["state"] for v in summary.get("vehicles", [])},
        "wall_s": round(t_end - t0, 1), "stderr": out.get("stderr", "")[-600:]})
    assert lit, "vehicle 1's light never came on: the show did not start"
    assert proc.returncode == 1, out
    by_id = {v["id"]: v for v in summary.get("vehicles", [])}
    assert by_id[3]["ok"] is False and by_id[3]["state"] == "dropped", by_id.get(3)
    assert all(by_id[k]["state"] == "held" for k in (1, 2)), by_id
    for k, t_hold in holds.items():
        assert t_hold is not None, f"vehicle {k} never held after vehicle 3 was killed"
        assert t_hold - t_kill < 10.0, (k, t_hold - t_kill)
        assert drift[k] < 0.5, drift


def _first_mode(w: h.Watch, mode: str, after: float) -> float | None:
    for m in w.peer.mode_changes():
        if m.t_wall_s > after and m.mode == mode:
            return m.t_wall_s
    return None


def _drift_after(w: h.Watch, t0: float, span_s: float) -> float:
    """Largest true displacement over span_s seconds from t0 (a held vehicle stays put)."""
    s = w.truth.between(t0, t0 + span_s)
    if len(s) < 2:
        return float("nan")
    _, p = h.truth_enu(s, h.ORIGIN)
    return round(float(np.linalg.norm(p - p[0], axis=1).max()), 3)
