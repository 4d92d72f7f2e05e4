"""The operator session's transitions, refusals and effects (no vehicles needed)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from gcs_plugin.errors import SessionError
from gcs_plugin.operator.commands import OperatorCommand
from gcs_plugin.operator.effects import (
    FollowTarget,
    Hold,
    Land,
    PlanAndFly,
    ReturnHome,
    StartFollow,
    StopFollow,
    TakeOff,
)
from gcs_plugin.operator.journal import Journal, read_journal
from gcs_plugin.operator.session import Session, SessionState

S = SessionState


def cmd(kind, t, pen=None, depth=None):
    return OperatorCommand(kind=kind, t_s=t, pen_px=pen, depth_m=depth)


def draw_line(s: Session, t0: float, p0, p1, n=10):
    for i in range(n):
        f = i / (n - 1)
        s.handle(cmd("draw", t0 + i * 0.033, (p0[0] + f * (p1[0] - p0[0]),
                                                p0[1] + f * (p1[1] - p0[1])), 0.5))
    s.handle(cmd("pen_up", t0 + n * 0.033))


def airborne() -> Session:
    s = Session((640, 480))
    assert s.handle(cmd("takeoff", 0.0)) == [TakeOff()]
    return s


def test_full_show_cycle():
    s = airborne()
    assert s.state is S.AIRBORNE
    draw_line(s, 1.0, (100, 100), (300, 100))
    assert s.state is S.DRAWING and len(s.strokes) == 1
    eff = s.handle(cmd("confirm", 2.0))
    assert s.state is S.CONFIRMED
    assert len(eff) == 1 and isinstance(eff[0], PlanAndFly)
    assert len(eff[0].drawing.strokes) == 1 and eff[0].formation == "line"
    s.planning_started(2.1)
    assert s.state is S.PLANNING
    s.plan_ready(2.5, {"vehicles": 2})
    assert s.state is S.FLYING
    s.flight_finished(10.0, ok=True)
    assert s.state is S.DRAWING
    assert s.strokes == [] and len(s.flown) == 1
    assert s.handle(cmd("land", 11.0)) == [Land()]
    assert s.state is S.LANDING
    s.landed(20.0)
    assert s.state is S.LANDED
    assert s.handle(cmd("takeoff", 21.0)) == [TakeOff()]


@pytest.mark.parametrize(
    "setup, kind, reason_part",
    [
        ("idle", "confirm", "on the ground"),
        ("idle", "land", "on the ground"),
        ("airborne", "takeoff", "already airborne"),
        ("airborne", "confirm", "nothing drawn"),
        ("flying", "takeoff", "already flying"),
        ("flying", "confirm", "while flying"),
        ("landing", "land", "already landing"),
        ("flying", "next_formation", "while flying"),
        ("flying", "toggle_follow", "while flying"),
    ],
)
def test_refusals_keep_state_and_say_why(setup, kind, reason_part):
    s = Session((640, 480))
    if setup != "idle":
        s.handle(cmd("takeoff", 0.0))
    if setup == "flying":
        draw_line(s, 1.0, (10, 10), (200, 200))
        s.handle(cmd("confirm", 2.0))
        s.planning_started(2.0)
        s.plan_ready(2.1, {})
    if setup == "landing":
        s.handle(cmd("land", 3.0))
    before = s.state
    assert s.handle(cmd(kind, 5.0)) == []
    assert s.state is before
    assert s.last_refusal is not None and s.last_refusal.kind == kind
    assert reason_part in s.last_refusal.reason
    assert s.snapshot()["last_refusal"]["reason"] == s.last_refusal.reason


def test_drawing_refused_on_ground_and_while_flying():
    s = Session((640, 480))
    assert s.handle(cmd("draw", 0.1, (10, 10))) == []
    assert "take off first" in s.last_refusal.reason
    s.handle(cmd("takeoff", 0.2))
    draw_line(s, 1.0, (10, 10), (100, 10))
    s.handle(cmd("confirm", 2.0))
    s.handle(cmd("draw", 2.1, (50, 50)))
    assert "wait for the swarm" in s.last_refusal.reason
    assert s.drawing(include_open_stroke=True).strokes[0].points_px.shape == (10, 2)


def test_pen_outside_image_refused():
    s = airborne()
    s.handle(cmd("draw", 1.0, (700, 10)))
    assert "outside the 640x480 image" in s.last_refusal.reason
    assert not s.pen_down


def test_erase_splits_stroke_and_removes_points():
    s = airborne()
    draw_line(s, 1.0, (100, 100), (400, 100), n=31)  # 10 px spacing
    s.handle(cmd("erase", 3.0, (250, 100)))
    assert s.state is S.ERASING
    # radius 25 px removes u in [225, 275]: 5 points, leaving two strokes
    assert len(s.strokes) == 2
    left, right = s.strokes
    assert left.points_px[:, 0].max() < 225 and right.points_px[:, 0].min() > 275
    assert len(left) + len(right) == 26
    # depth and time were cut with the points
    assert left.depth_m is not None and len(left.depth_m) == len(left)
    draw_line(s, 4.0, (100, 200), (200, 200))
    assert s.state is S.DRAWING and len(s.strokes) == 3


def test_erase_everything_then_confirm_is_refused():
    s = airborne()
    draw_line(s, 1.0, (100, 100), (110, 100), n=3)
    s.handle(cmd("erase", 2.0, (105, 100)))
    assert s.strokes == []
    s.handle(cmd("confirm", 3.0))
    assert s.state is S.ERASING and "nothing drawn" in s.last_refusal.reason


def test_confirm_closes_open_stroke_and_taps_are_dropped():
    s = airborne()
    s.handle(cmd("draw", 1.0, (10, 10)))  # a single-point tap
    s.handle(cmd("pen_up", 1.1))
    assert s.strokes == []
    for i in range(5):
        s.handle(cmd("draw", 2.0 + i / 30, (10 + i, 10)))
    eff = s.handle(cmd("confirm", 3.0))
    assert isinstance(eff[0], PlanAndFly) and len(eff[0].drawing.strokes[0]) == 5


def test_hand_lost_ends_stroke():
    s = airborne()
    for i in range(4):
        s.handle(cmd("draw", 1.0 + i / 30, (10 + i, 10)))
    assert s.pen_down
    s.handle(cmd("hand_lost", 1.5))
    assert not s.pen_down and len(s.strokes) == 1


def test_follow_mode_streams_pen_and_holds_on_hand_loss():
    s = airborne()
    eff = s.handle(cmd("toggle_follow", 1.0))
    assert s.state is S.FOLLOWING and eff == [StartFollow("line")]
    eff = s.handle(cmd("draw", 1.1, (320, 240), 0.6))
    assert eff == [FollowTarget(1.1, (320.0, 240.0), 0.6)]
    assert s.strokes == [] and not s.pen_down
    assert s.handle(cmd("hand_lost", 1.2)) == [Hold()]
    assert s.handle(cmd("toggle_follow", 2.0)) == [StopFollow()]
    assert s.state is S.AIRBORNE


def test_plan_failure_keeps_drawing_and_reports():
    s = airborne()
    draw_line(s, 1.0, (10, 10), (200, 10))
    s.handle(cmd("confirm", 2.0))
    s.planning_started(2.0)
    s.plan_failed(2.2, "separation 0.9 m < 1.5 m between 1 and 2 at t=3.0 s")
    assert s.state is S.DRAWING and len(s.strokes) == 1
    assert "plan rejected: separation" in s.last_refusal.reason


def test_land_and_return_abort_a_flight():
    s = airborne()
    draw_line(s, 1.0, (10, 10), (200, 10))
    s.handle(cmd("confirm", 2.0))
    s.planning_started(2.0)
    s.plan_ready(2.1, {})
    assert s.handle(cmd("return_all", 3.0, None)) == [ReturnHome()]
    assert s.state is S.LANDING
    s.flight_finished(4.0, ok=False, detail="aborted")  # stale report: ignored
    assert s.state is S.LANDING
    s.landed(9.0)
    assert s.state is S.LANDED


def test_hold_all_during_flight_returns_to_airborne_and_keeps_strokes():
    s = airborne()
    draw_line(s, 1.0, (10, 10), (200, 10))
    s.handle(cmd("confirm", 2.0))
    s.planning_started(2.0)
    s.plan_ready(2.1, {})
    assert s.handle(cmd("hold_all", 3.0)) == [Hold()]
    assert s.state is S.AIRBORNE and len(s.strokes) == 1


def test_next_formation_cycles():
    s = airborne()
    names = [s.handle(cmd("next_formation", i))[0].formation for i in range(5)]
    assert names == ["grid", "circle", "v", "line", "grid"]


def test_feedback_in_wrong_state_is_an_error():
    s = airborne()
    with pytest.raises(SessionError, match="expected confirmed"):
        s.planning_started(1.0)


@pytest.mark.parametrize(
    "bad, match",
    [
        (OperatorCommand("wave", 0.0), "unknown command kind 'wave'"),
        (OperatorCommand("draw", 0.0), "has no pen position"),
        (OperatorCommand("draw", 0.0, (float("nan"), 1.0)), "not two finite numbers"),
        (OperatorCommand("draw", float("inf"), (1.0, 1.0)), "t_s inf is not a finite number"),
        (OperatorCommand("draw", 0.0, ("12", 1.0)), "not two finite numbers"),
        (OperatorCommand("draw", 0.0, (1.0, 2.0), depth_m=float("nan")), "depth_m nan"),
        (OperatorCommand(["draw"], 0.0, (1.0, 2.0)), "unknown command kind"),  # type: ignore
        (OperatorCommand("land", 0.0, gesture=object()), "gesture must be a name"),  # type: ignore
        (object(), "not a command: AttributeError"),
    ],
)
def test_bad_commands_are_refused_never_raised(bad, match, tmp_path):
    """A malformed command changes nothing, is refused with the reason, and is journaled as a
    refusal that is itself valid JSON (a NaN in the journal would raise instead)."""
    with Journal(tmp_path / "j.jsonl") as journal:
        s = Session((640, 480), journal=journal)
        s.handle(cmd("takeoff", 0.0))
        before = (s.state, len(s.strokes), s.pen_down, s.last_command)
        assert s.handle(bad) == []
        assert (s.state, len(s.strokes), s.pen_down, s.last_command) == before
        assert s.last_refusal is not None and "invalid command" in s.last_refusal.reason
        assert re.search(match, s.last_refusal.reason), s.last_refusal.reason
    refusals = [e for e in read_journal(tmp_path / "j.jsonl").events if e["type"] == "refusal"]
    assert refusals[-1]["reason"] == s.last_refusal.reason


def test_adopts_recognizer_commands_by_duck_typing():
    class Command:  # the shape of gesture.commands.Command
        def __init__(self):
            self.kind, self.t_s, self.pen_px = "draw", 1.0, np.array([5.0, 6.0])
            self.depth_m, self.gesture, self.confidence = 0.4, "one", 0.97

    s = airborne()
    s.handle(Command())
    assert s.last_command.pen_px == (5.0, 6.0) and s.last_command.gesture == "one"
    assert s.drawing(include_open_stroke=True).strokes[0].depth_m.tolist() == [0.4]


def test_bad_constructor_arguments():
    with pytest.raises(SessionError, match="image size"):
        Session((0, 480))
    with pytest.raises(SessionError, match="erase_radius_px"):
        Session((640, 480), erase_radius_px=0)


def test_pen_samples_follow_the_stroke_kind_the_recognizer_opened():
    """The recognizer sends "erase" then "pen" samples: those erase, they do not draw."""
    s = airborne()
    s.handle(cmd("draw", 1.0, (100, 100)))
    for i in range(1, 31):
        s.handle(cmd("pen", 1.0 + i / 30, (100 + 10 * i, 100)))
    s.handle(cmd("pen_up", 2.1))
    assert len(s.strokes) == 1 and len(s.strokes[0]) == 31
    s.handle(cmd("erase", 3.0, (100, 100)))
    s.handle(cmd("pen", 3.1, (140, 100)))
    s.handle(cmd("pen", 3.2, (180, 100)))
    assert s.state is S.ERASING and not s.pen_down
    assert s.strokes[0].points_px[:, 0].min() > 205  # erased from 100 up to 180 + 25 px
    s.handle(cmd("pen_up", 3.3))
    s.handle(cmd("pen", 3.4, (50, 300)))  # a sample without an open stroke draws
    assert s.pen_down and s.state is S.DRAWING
