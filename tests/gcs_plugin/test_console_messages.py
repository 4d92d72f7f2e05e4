"""Console input cannot stop the console: every message checked (parser unit tests and a
Hypothesis fuzz of the session and the server's message path with random JSON), buttons ahead of
any mouse flood, and the live loop's console pump restarted by its supervisor if it dies."""

from __future__ import annotations

import asyncio
import json
import math
from types import SimpleNamespace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs_plugin.operator.commands import COMMAND_KINDS, OperatorCommand
from gcs_plugin.operator.console import ConsoleModel, ConsoleServer
from gcs_plugin.operator.console.inbox import CommandInbox
from gcs_plugin.operator.console.messages import (
    BadMessage,
    ButtonPress,
    MouseEvent,
    TargetChoice,
    parse_message,
)
from gcs_plugin.operator.executor import SwarmExecutor
from gcs_plugin.operator.journal import Journal, read_journal
from gcs_plugin.operator.live import LiveLoop
from gcs_plugin.operator.live_config import LiveConfig
from gcs_plugin.operator.session import Session, SessionState
from gcs_plugin.operator.supervisor import RestartPolicy, Supervisor
from mission.config import PlanConfig
from mission.model import GeoPoint

SIZE = (640, 480)


def test_valid_messages_parse_to_typed_values():
    assert parse_message('{"type":"button","action":"land_all"}', SIZE) == ButtonPress("land_all")
    assert parse_message('{"type":"mouse","kind":"draw","u":0,"v":480}', SIZE) == \
        MouseEvent("draw", (0.0, 480.0))
    assert parse_message(b'{"type":"mouse","kind":"pen_up"}', SIZE) == MouseEvent("pen_up", None)
    assert parse_message('{"type":"target","shape":null}', SIZE) == TargetChoice(None)
    assert parse_message('{"type":"target","shape":"circle"}', SIZE) == TargetChoice("circle")


@pytest.mark.parametrize("raw, match", [
    ('{"type":"mouse","kind":"draw","u":-0.5,"v":1}', "outside the image"),
    ('{"type":"mouse","kind":"draw","u":1,"v":-Infinity}', "not finite"),
    ('{"type":"mouse","kind":"draw","u":1,"v":' + "9" * 400 + "}", "not finite"),
    ('{"type":"mouse","kind":"draw","u":1,"v":{}}', "v is dict"),
    ('{"type":"target","shape":1}', "unknown target shape"),
    ('{"type":1}', "unknown message type"),
    ('{"type":"button"}', "button message needs 'action'"),
    ('{"type":"mouse","kind":null}', "unknown mouse kind None"),
    ('{"action":"land_all"}', "with a 'type'"),
])
def test_bad_messages_name_the_problem(raw, match):
    with pytest.raises(BadMessage, match=match):
        parse_message(raw, SIZE)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                  max_size=4),
    max_leaves=12)
FIELDS = st.sampled_from(["kind", "t_s", "pen_px", "depth_m", "gesture", "confidence",
                          "source", "type", "action", "u", "v", "shape"])
KINDS = st.sampled_from([*sorted(COMMAND_KINDS), "button", "mouse", "draw", "wave", ""])
MESSAGE = st.dictionaries(FIELDS, JSON | KINDS, max_size=7)
STATES_SETUP = st.lists(st.sampled_from(["takeoff", "draw", "pen_up", "confirm", "land_all",
                                         "toggle_follow", "erase"]), max_size=4)


def _session_in(setup: list[str], journal) -> Session:
    s = Session(SIZE, journal=journal)
    for k, kind in enumerate(setup):
        s.handle(OperatorCommand(kind, float(k), (100.0 + k, 100.0)))
    return s


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(setup=STATES_SETUP, msg=MESSAGE, as_command=st.booleans())
def test_fuzz_session_handle_never_raises(tmp_path, setup, msg, as_command):
    """Random JSON as a duck-typed command or an OperatorCommand built from it, in random session
    states, with a real journal (a NaN reaching the journal would raise there)."""
    with Journal(tmp_path / "fuzz.jsonl", fsync=False) as journal:
        s = _session_in(setup, journal)
        state = s.state
        if as_command:
            fields = {k: msg[k] for k in ("kind", "t_s", "pen_px", "depth_m", "gesture",
                                          "confidence", "source") if k in msg}
            cmd = OperatorCommand(**{"kind": "draw", "t_s": 0.0, **fields})
        else:
            cmd = SimpleNamespace(**msg)
        effects = s.handle(cmd)
        assert isinstance(effects, list)
        if s.last_refusal is not None and s.last_refusal.reason.startswith("invalid command"):
            assert s.state is state and effects == []
    read_journal(tmp_path / "fuzz.jsonl")  # still a valid journal


@settings(max_examples=200, deadline=None)
@given(setup=STATES_SETUP, msg=MESSAGE | JSON, as_bytes=st.booleans())
def test_fuzz_console_message_path_never_raises(setup, msg, as_bytes):
    """Random JSON through the server's message handler and on into the session."""
    session = _session_in(setup, None)
    server = ConsoleServer(ConsoleModel(session), clock=lambda: 50.0)
    raw = json.dumps(msg, allow_nan=True)
    reply = server.on_message(raw.encode() if as_bytes else raw)
    assert reply is None or reply["type"] in ("ack", "error")
    assert reply is None or json.dumps(reply, allow_nan=False)  # the reply itself is JSON
    while not server.commands.empty():
        cmd = server.commands.get_nowait()
        assert cmd.source in ("button", "mouse")
        if cmd.pen_px is not None:
            assert all(math.isfinite(x) for x in cmd.pen_px)
        session.handle(cmd)


def test_buttons_jump_a_mouse_flood_and_are_never_dropped():
    async def body():
        inbox = CommandInbox(max_pending=100)
        accepted = sum(inbox.put(OperatorCommand("draw", i, (1.0, 1.0), source="mouse"))
                       for i in range(500))
        assert accepted == 100  # the rest refused (the page is told)
        for action in ("hold_all", "land_all"):
            assert inbox.put(OperatorCommand(action, 999.0, source="button"))
        first = [await inbox.get() for _ in range(3)]
        assert [c.kind for c in first] == ["hold_all", "land_all", "draw"]
        assert first[2].t_s == 0  # mouse samples keep their order
        assert inbox.put(OperatorCommand("draw", 1000.0, (1.0, 1.0), source="mouse"))
    asyncio.run(body())


def test_supervisor_restarts_with_backoff_records_and_gives_up(tmp_path):
    async def body():
        deaths = []
        done = asyncio.Event()

        async def flaky():
            if len(deaths) < 2:
                deaths.append(1)
                raise RuntimeError(f"death {len(deaths)}")
            done.set()

        async def hopeless():
            raise KeyError("always")

        gave_up = asyncio.Event()
        with Journal(tmp_path / "j.jsonl") as journal:
            sup = Supervisor(journal, policy=RestartPolicy(base_backoff_s=0.01, max_restarts=2),
                             clock=lambda: 7.0, on_give_up=lambda n, e: gave_up.set())
            sup.spawn("flaky", flaky)
            await asyncio.wait_for(done.wait(), 10)
            sup.spawn("hopeless", hopeless)
            await asyncio.wait_for(gave_up.wait(), 10)
            await sup.stop()
        return sup

    sup = asyncio.run(body())
    events = [e for e in read_journal(tmp_path / "j.jsonl").events if e["type"] != "journal"]
    flaky = [e for e in events if e["task"] == "flaky"]
    # flaky died twice, was restarted twice (back-off doubling) and then ran to its end
    assert [e["type"] for e in flaky] == ["task_restart", "task_restart"]
    assert [e["backoff_s"] for e in flaky] == [0.01, 0.02]
    assert flaky[0]["error"] == "RuntimeError: death 1" and flaky[0]["t_s"] == 7.0
    assert "test_console_messages.py" in flaky[0]["where"]
    # hopeless: max_restarts=2 restarts, then given up on (and the owner told)
    hopeless = [e["type"] for e in events if e["task"] == "hopeless"]
    assert hopeless == ["task_restart", "task_restart", "task_gave_up"]
    assert sup.gave_up == {"hopeless"}


def test_console_pump_that_dies_is_restarted_and_land_still_lands(tmp_path):
    """A fault injected into the live loop's command path kills the console pump once; the
    supervisor journals it and restarts the pump; the next Land button is carried out."""
    async def body():
        with Journal(tmp_path / "j.jsonl") as journal:
            session = Session(SIZE, journal=journal)
            restarted = asyncio.Event()

            def log(msg: str) -> None:
                if "task console died" in msg:
                    restarted.set()

            executor = SwarmExecutor([], LiveConfig(plan=PlanConfig(origin=GeoPoint(47.0, 8.0,
                                                                                     400.0))),
                                     session, log=log)
            loop = LiveLoop(session, executor, restart_policy=RestartPolicy(base_backoff_s=0.01))
            real = loop.command
            faults = ["mouse"]

            def faulty(cmd, source="gesture"):
                if faults and cmd.source == faults[0]:
                    faults.pop()
                    raise RuntimeError("injected fault in the command path")
                real(cmd, source)

            loop.command = faulty  # type: ignore[method-assign]
            inbox = CommandInbox()
            loop.start()
            loop.serve_console(inbox)
            session.handle(OperatorCommand("takeoff", 0.0))
            inbox.put(OperatorCommand("draw", 1.0, (5.0, 5.0), source="mouse"))
            await asyncio.wait_for(restarted.wait(), 10)  # the pump died on it
            inbox.put(OperatorCommand("land_all", 2.0, source="button"))
            landed = asyncio.Event()
            real_landed = session.landed

            def on_landed(t_s):
                real_landed(t_s)
                landed.set()

            session.landed = on_landed  # type: ignore[method-assign]
            await asyncio.wait_for(landed.wait(), 10)
            await loop.stop()
            return session

    session = asyncio.run(body())
    assert session.state is SessionState.LANDED
    events = read_journal(tmp_path / "j.jsonl").events
    restarts = [e for e in events if e["type"] == "task_restart"]
    assert len(restarts) == 1 and restarts[0]["task"] == "console"
    assert "injected fault" in restarts[0]["error"]
