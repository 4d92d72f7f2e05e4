"""Malformed journals given to `dronepaint eval` and `dronepaint replay` (as a user runs them):
no traceback, exit 2, and the message names the file and the line of the bad event."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from gcs_plugin.operator.journal import (
    JournalEvents,
    MalformedJournal,
    confirmed_drawings,
    read_journal,
    replay,
)
from tests.conftest import REPO
from tests.gcs_plugin.test_journal_cli import write_session

DRONEPAINT = str(REPO / ".venv" / "bin" / "dronepaint")


@pytest.fixture(scope="module")
def good_lines(tmp_path_factory) -> list[str]:
    """A real session journal (two traced shapes, confirmed) plus the live loop's first
    feedback, as lines."""
    path = tmp_path_factory.mktemp("journal") / "good.jsonl"
    write_session(path, 0.0, np.random.default_rng(5))
    lines = path.read_text().splitlines()
    t = json.loads(lines[-1])["t_s"]
    lines.append(json.dumps({"type": "feedback", "t_s": t + 0.1, "what": "planning_started"}))
    replay(JournalEvents([json.loads(x) for x in lines]))  # valid as it is
    return lines


def _line_of(lines: list[str], type_: str, **match) -> int:
    for i, raw in enumerate(lines):
        ev = json.loads(raw)
        if ev["type"] == type_ and all(ev.get(k) == v for k, v in match.items()):
            return i
    raise AssertionError(f"no {type_} {match} line")


def _edit(ev: dict, change: dict) -> dict:
    ev = dict(ev)
    for k, v in change.items():
        if v is KeyError:
            ev.pop(k, None)
        else:
            ev[k] = v
    return ev


CASES = [  # (event type to damage, its match, the change, what the message must say)
    ("session_start", {}, {"image_size_px": KeyError}, "missing field 'image_size_px'"),
    ("session_start", {}, {"image_size_px": "wide"}, "malformed 'session_start'"),
    ("session_start", {}, {"erase_radius_px": -3}, "erase_radius_px must be > 0"),
    ("session_start", {}, {"formations": 5}, "formations must be a list"),
    ("session_start", {}, {"meta": [1]}, "meta must be an object"),
    ("command", {"kind": "draw"}, {"t_s": "0.5"}, "t_s must be a number"),
    ("command", {"kind": "draw"}, {"t_s": KeyError}, "missing field 't_s'"),
    ("command", {"kind": "draw"}, {"pen_px": [1]}, "pen_px must be [u, v]"),
    ("command", {"kind": "draw"}, {"pen_px": ["a", 2]}, "u must be a number"),
    ("command", {"kind": "draw"}, {"kind": "wave"}, "unknown command kind 'wave'"),
    ("command", {"kind": "draw"}, {"depth_m": "deep"}, "depth_m deep is not finite"),
    ("feedback", {}, {"what": KeyError}, "missing field 'what'"),
    ("feedback", {}, {"what": "teleported"}, "unknown feedback event"),
    ("feedback", {}, {"t_s": None}, "t_s must be a number"),
    ("confirm", {}, {"drawing": {"strokes": []}}, "KeyError('image_size_px')"),
    ("confirm", {}, {"drawing": "x"}, "drawing must be an object"),
]


@pytest.mark.parametrize("type_, match, change, expected", CASES)
def test_malformed_event_is_named_by_file_and_line(tmp_path, good_lines, type_, match, change,
                                                   expected):
    lines = list(good_lines)
    i = _line_of(lines, type_, **match)
    lines[i] = json.dumps(_edit(json.loads(lines[i]), change))
    path = tmp_path / "bad.jsonl"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(MalformedJournal) as exc:
        events = read_journal(path).events
        confirmed_drawings(events)
        replay(events)
    msg = str(exc.value)
    assert f"journal {path}: line {i + 1}" in msg and expected in msg, msg


def test_cli_exits_2_naming_the_line_without_traceback(tmp_path, good_lines):
    """`dronepaint replay` and `dronepaint eval` as a user runs them on bad journals (two runs:
    each start of the CLI costs seconds; the other kinds are covered in-process above)."""
    draw = _line_of(good_lines, "command", kind="draw")
    runs = [
        ("replay", draw, _edit(json.loads(good_lines[draw]), {"t_s": KeyError}), "'t_s'"),
        ("eval", 0, b"[" * 100_000, "is not valid JSON"),
    ]
    for k, (command, i, damaged, expected) in enumerate(runs):
        path = tmp_path / f"bad{k}.jsonl"
        if isinstance(damaged, bytes):
            path.write_bytes(damaged + b"\n")
        else:
            lines = list(good_lines)
            lines[i] = json.dumps(damaged)
            path.write_text("\n".join(lines) + "\n")
        extra = ["--target", "square"] if command == "eval" else []
        r = subprocess.run([DRONEPAINT, command, str(path), *extra], capture_output=True,
                           text=True, timeout=120, cwd=tmp_path)
        assert r.returncode == 2, (command, r.stderr)
        assert "Traceback" not in r.stderr, r.stderr
        assert f"journal {path}: line {i + 1}" in r.stderr and expected in r.stderr, r.stderr


def test_binary_and_nested_lines_are_malformed_json(tmp_path):
    for name, data in {"binary": b"\xff\xfe\x00\x01\n", "nested": b"[" * 100_000 + b"\n",
                       "not_event": b'{"no_type": 1}\n', "type_not_name": b'{"type": 3}\n'}.items():
        path = tmp_path / f"{name}.jsonl"
        path.write_bytes(data)
        with pytest.raises(MalformedJournal, match=f"journal {path}: line 1 "):
            read_journal(path)
