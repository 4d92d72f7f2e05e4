"""The issue-14 proof, as an operator meets it: `dronepaint run --connect` flies a simulated
vehicle; its console gets a volley of malformed messages (the one that used to kill the console
pump, `{"type":"mouse","kind":"draw","u":"nan","v":100}`, wrong types, unknown kinds, NaN and
infinity, deep nesting, huge payloads); each is answered with an error naming the problem, and the
Land button then still lands the vehicle. Judged from the vehicle's side: the simulator's own state
and its flight log say it flew, touched down and disarmed."""

from __future__ import annotations

import asyncio
import json
import queue
import subprocess
import threading

import aiohttp
import pytest

from sim_harness.flight_log import read_flight_log
from sim_harness.ports import free_tcp_port
from tests.conftest import REPO
from tests.gcs_plugin.sim_helpers import FleetThread
from tests.gcs_plugin.test_demo_run import Script

pytestmark = pytest.mark.timeout(180)
DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")
INPUT_S = 17.0  # the recording's length (when it ends, `run` would land the swarm itself)

#: (raw message, what the error must name)
BAD = [
    ('{"type":"mouse","kind":"draw","u":"nan","v":100}', "u is str 'nan', not a number"),
    ('{"type":"mouse","kind":"draw","u":NaN,"v":100}', "u = nan is not finite"),
    ('{"type":"mouse","kind":"draw","u":10,"v":1e999}', "v = inf is not finite"),
    ('{"type":"mouse","kind":"draw","u":[1],"v":100}', "u is list"),
    ('{"type":"mouse","kind":"draw","u":true,"v":100}', "u is bool"),
    ('{"type":"mouse","kind":"draw","u":99999,"v":100}', "outside the image"),
    ('{"type":"mouse","kind":"draw","v":100}', "'u' is missing"),
    ('{"type":"mouse","kind":"scribble"}', "unknown mouse kind 'scribble'"),
    ('{"type":"button","action":"self_destruct"}', "unknown button 'self_destruct'"),
    ('{"type":"button","action":["land_all"]}', "unknown button"),
    ('{"type":"teleport"}', "unknown message type 'teleport'"),
    ('{"type":"mouse","kind":"pen_up","u":1,"v":2,"x":1}', "unknown field(s) x"),
    ('{"type":"target","shape":"hexagon"}', "unknown target shape 'hexagon'"),
    ("[1, 2, 3]", "JSON object with a 'type'"),
    ("null", "JSON object with a 'type'"),
    ("not json", "JSON object with a 'type'"),
    ("[" * 2000 + "]" * 2000, "nested too deeply"),
    ('{"type":"mouse","kind":"draw","u":1,"v":2,"pad":"' + "x" * 9000 + '"}', "larger than 4096"),
    (b"\xff\xfe\x00garbage", "JSON object with a 'type'"),
]


def _recording(path) -> None:
    """Take off (thumbs up), then hover with the pen up until the input ends at 17 s."""
    sc = Script(path, seed=3)
    sc.show("five", 0.5)
    sc.show("thumbs up", 1.6)
    sc.show("five", INPUT_S - 2.1)
    sc.close()


def _stderr_lines(proc: subprocess.Popen, lines: queue.Queue) -> None:
    for line in proc.stderr:  # type: ignore[union-attr]
        lines.put(line)
    lines.put(None)


def _console_url(lines: queue.Queue, seen: list[str]) -> str:
    while True:
        line = lines.get(timeout=90)
        assert line is not None, "dronepaint run ended before its console started:\n" + \
            "".join(seen)
        seen.append(line)
        if "console: http://" in line:
            return line.split("console: ", 1)[1].split()[0]


def _on_fleet(ft: FleetThread, predicate, timeout_s: float) -> bool:
    """Wait, on the fleet's own loop, until the simulated vehicles satisfy `predicate`."""
    fut = asyncio.run_coroutine_threadsafe(ft.fleet.run_until(predicate, timeout_s), ft._loop)
    return fut.result(timeout_s + 10)


async def _volley_then_land(url: str) -> dict:
    base = url.split("?", 1)[0].rstrip("/")
    out: dict = {"errors": []}
    async with aiohttp.ClientSession() as http:
        async with http.get(base + "/") as r:
            out["no_cookie_status"] = r.status
        async with http.get(url, allow_redirects=False) as r:
            out["exchange_status"] = r.status
            cookie = r.cookies  # the session cookie the first visit sets
        [(name, morsel)] = cookie.items()
        headers = {"Cookie": f"{name}={morsel.value}", "Origin": base}
        async with http.ws_connect(base + "/ws", headers=headers) as big:
            await big.send_str("x" * 200_000)  # past the WebSocket's own limit: it closes
            while (msg := await big.receive(timeout=10)).type == aiohttp.WSMsgType.TEXT:
                pass  # state snapshots sent before the server read the huge message
            out["huge_close"] = (msg.type, big.close_code)
        async with http.ws_connect(base + "/ws", headers=headers) as ws:
            for raw, _ in BAD:
                await (ws.send_bytes(raw) if isinstance(raw, bytes) else ws.send_str(raw))
            while len(out["errors"]) < len(BAD):
                m = await ws.receive_json(timeout=10)
                if m["type"] == "error":
                    out["errors"].append(m["detail"])
            await ws.send_json({"type": "button", "action": "land_all"})
            while True:
                m = await ws.receive_json(timeout=10)
                if m["type"] == "ack":
                    out["ack"] = m
                    break
    return out


def test_land_button_still_lands_the_fleet_after_malformed_messages(tmp_path):
    rec, journal, logs = tmp_path / "rec.jsonl", tmp_path / "journal.jsonl", tmp_path / "sim"
    _recording(rec)
    with FleetThread(1, speedup=5.0, log_dir=logs) as ft:
        ap = ft.fleet.vehicles[0].autopilot
        proc = subprocess.Popen(
            [DRONEPAINT, "run", "--recording", str(rec), "--connect", ft.urls()[0],
             "--console-port", str(free_tcp_port()), "--journal", str(journal)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=_stderr_lines, args=(proc, lines), daemon=True).start()
        seen: list[str] = []
        try:
            url = _console_url(lines, seen)
            assert _on_fleet(ft, lambda: ap.in_air and ap.alt_rel_home_m > 4.0, 60), \
                "the vehicle never took off"
            out = asyncio.run(_volley_then_land(url))
            landed = _on_fleet(ft, lambda: not ap.armed and not ap.in_air, 60)
            rc = proc.wait(90)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
        while (line := lines.get(timeout=10)) is not None:
            seen.append(line)
    stderr = "".join(seen)
    assert landed, "Land did not land the vehicle after the malformed messages:\n" + stderr
    assert rc == 0, stderr
    assert out["no_cookie_status"] == 401 and out["exchange_status"] == 303
    assert out["huge_close"][1] == aiohttp.WSCloseCode.MESSAGE_TOO_BIG, out["huge_close"]
    for (raw, expected), detail in zip(BAD, out["errors"], strict=True):
        assert expected in detail, (raw[:60], detail)
    assert out["ack"] == {"type": "ack", "action": "land_all"}
    # the vehicle's own log: it flew (> 4 m) and ended on the ground, disarmed
    rows = read_flight_log(logs / "vehicle_1.csv")
    assert max(float(r["up_m"]) for r in rows) > 4.0
    assert rows[-1]["armed"] == "0" and abs(float(rows[-1]["up_m"])) < 0.3, rows[-1]
    # the session journaled the button (and none of the bad messages reached it); the token
    # was printed once on stderr and never journaled
    token = url.split("token=", 1)[1]
    text = journal.read_text()
    assert token not in text and stderr.count(token) == 1
    events = [json.loads(x) for x in text.splitlines()]
    lands = [e for e in events if e["type"] == "command" and e["kind"] == "land_all"]
    # one land: the button's, before the input ended (not `run`'s own land at the end)
    assert len(lands) == 1 and lands[0]["source"] == "button" and lands[0]["t_s"] < INPUT_S
    assert any(e["type"] == "feedback" and e["what"] == "landed" and e["t_s"] < INPUT_S
               for e in events)
    assert not [e for e in events if e["type"] == "command" and e["source"] == "mouse"]
    assert not [e for e in events if e["type"] in ("task_restart", "task_gave_up")]
