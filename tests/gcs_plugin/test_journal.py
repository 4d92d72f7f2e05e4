"""The journal survives a kill mid-write and replays to the same drawing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.journal import (
    Journal,
    JournalError,
    confirmed_drawings,
    read_journal,
    replay,
)
from gcs_plugin.operator.session import Session, SessionState
from tests.conftest import REPO


def cmd(kind, t, pen=None, depth=None, source="gesture"):
    return OperatorCommand(kind=kind, t_s=t, pen_px=pen, depth_m=depth, source=source)


def scripted_show(s: Session, rng: np.random.Generator) -> None:
    """Take off, draw two strokes (one with a slip), erase the slip, confirm, fly, draw, land."""
    s.handle(cmd("takeoff", 0.0))
    t = 1.0
    for k in range(2):
        for i in range(40):
            u = 100 + 5 * i + rng.normal(0, 0.5)
            v = 100 + 80 * k + rng.normal(0, 0.5)
            s.handle(cmd("draw", t, (u, v), 0.5 + 0.001 * i))
            t += 1 / 30
        s.handle(cmd("pen_up", t))
    s.handle(cmd("erase", t + 0.1, (200, 180)))
    s.handle(cmd("confirm", t + 0.2))
    s.handle(cmd("confirm", t + 0.25))  # refused: already confirmed
    s.planning_started(t + 0.3)
    s.plan_ready(t + 0.5, {"vehicles": [{"id": 1, "items": 12}]})
    s.vehicle_result(t + 5, "px4:1", {"ok": True, "mean_dev_m": 0.02})
    s.flight_finished(t + 5.1, ok=True)
    for i in range(10):
        s.handle(cmd("draw", t + 6 + i / 30, (300, 300 + 3 * i), None, source="mouse"))
    s.handle(cmd("pen_up", t + 7))
    s.handle(cmd("land", t + 8))


def test_replay_rebuilds_the_same_session(tmp_path):
    path = tmp_path / "session.jsonl"
    with Journal(path) as j:
        s = Session((640, 480), journal=j, wall_clock=lambda: 1.7e9)
        scripted_show(s, np.random.default_rng(3))
    read = read_journal(path)
    assert not read.truncated_tail
    types = {e["type"] for e in read.events}
    assert {"journal", "session_start", "command", "transition", "refusal", "stroke", "erase",
            "confirm", "feedback"} <= types
    r = replay(read.events)
    assert r.state is s.state is SessionState.LANDING
    assert len(r.flown) == len(s.flown) == 1
    for a, b in zip(r.flown[0].strokes, s.flown[0].strokes, strict=True):
        np.testing.assert_array_equal(a.points_px, b.points_px)
        np.testing.assert_array_equal(a.t_s, b.t_s)
        np.testing.assert_array_equal(a.depth_m, b.depth_m)
    assert len(s.flown[0].strokes) == 3  # the erase split the second stroke
    assert [len(x) for x in r.drawing().strokes] == [len(x) for x in s.drawing().strokes] == [10]
    assert r.vehicle_results == s.vehicle_results
    assert r.last_refusal.reason == s.last_refusal.reason
    confirmed = confirmed_drawings(read.events)
    assert len(confirmed) == 1
    np.testing.assert_array_equal(confirmed[0].strokes[1].points_px,
                                  s.flown[0].strokes[1].points_px)


@pytest.mark.parametrize("cut", [1, 7, -2, -1])
def test_truncated_last_line_is_dropped_the_rest_kept(tmp_path, cut):
    path = tmp_path / "j.jsonl"
    with Journal(path) as j:
        for i in range(20):
            j.append({"type": "tick", "seq": i, "payload": "x" * 50})
    data = path.read_bytes()
    last_start = data.rstrip(b"\n").rfind(b"\n") + 1
    cut_at = last_start + cut if cut > 0 else len(data) + cut
    path.write_bytes(data[:cut_at])
    read = read_journal(path)
    seqs = [e["seq"] for e in read.events if e["type"] == "tick"]
    if cut == -1:  # only the newline lost: the event itself is complete and kept
        assert seqs == list(range(20)) and not read.truncated_tail
    else:
        assert seqs == list(range(19)) and read.truncated_tail


def test_damaged_middle_line_is_an_error_naming_the_line(tmp_path):
    path = tmp_path / "j.jsonl"
    with Journal(path) as j:
        for i in range(3):
            j.append({"type": "tick", "seq": i})
    lines = path.read_text().splitlines(keepends=True)
    lines[2] = '{"type": "tick", "se\n'
    path.write_text("".join(lines))
    with pytest.raises(JournalError, match="line 3 is not valid JSON"):
        read_journal(path)


def test_unserialisable_event_is_refused_and_journal_stays_valid(tmp_path):
    path = tmp_path / "j.jsonl"
    with Journal(path) as j:
        j.append({"type": "ok", "v": np.float64(1.5), "a": np.arange(3)})
        with pytest.raises(JournalError, match="cannot be written as JSON"):
            j.append({"type": "bad", "v": float("nan")})
        with pytest.raises(JournalError, match="cannot be written"):
            j.append({"type": "bad", "v": object()})
    events = read_journal(path).events
    assert [e["type"] for e in events] == ["journal", "ok"]
    assert events[1]["a"] == [0, 1, 2]


WRITER = r"""
import sys
from gcs_plugin.operator.journal import Journal
j = Journal(sys.argv[1])
i = 0
while True:
    j.append({"type": "tick", "seq": i, "payload": "y" * 20000})
    if i == 50:
        print("ready", flush=True)
    i += 1
"""


def test_survives_sigkill_mid_write(tmp_path):
    path = tmp_path / "killed.jsonl"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                            env=env, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    read = read_journal(path)
    seqs = [e["seq"] for e in read.events if e["type"] == "tick"]
    assert len(seqs) >= 51 and seqs == list(range(len(seqs)))
    assert all(len(e["payload"]) == 20000 for e in read.events if e["type"] == "tick")


def test_append_after_close_and_unreadable_paths(tmp_path):
    j = Journal(tmp_path / "a" / "b.jsonl")
    j.close()
    with pytest.raises(JournalError, match="after close"):
        j.append({"type": "x"})
    with pytest.raises(JournalError, match="cannot read"):
        read_journal(tmp_path / "missing.jsonl")
    (tmp_path / "obj.jsonl").write_text(json.dumps([1, 2]) + "\n")
    with pytest.raises(JournalError, match="line 1 is not an event"):
        read_journal(tmp_path / "obj.jsonl")
