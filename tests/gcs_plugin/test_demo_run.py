"""`dronepaint run`: recordings and video through the whole live path to simulated vehicles
(the full show flies in the default mission mode)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gcs_plugin.cli.main import main
from gcs_plugin.demo.virtual_operator import points_along, shape_path_px
from gcs_plugin.operator.journal import read_journal, replay
from gcs_plugin.operator.session import SessionState
from gesture.sources import RecordingWriter
from gesture.synthetic_hands import HandSynthesizer
from tests.conftest import SHARED_DATA

pytestmark = pytest.mark.timeout(240)
FPS = 30.0


class Script:
    """Writes a landmark recording of a synthesized operator."""

    def __init__(self, path, seed: int = 0) -> None:
        self.w = RecordingWriter(path)
        self.syn = HandSynthesizer(np.random.default_rng(seed))
        self.t = 0.0
        self.at = np.array([320.0, 300.0])

    def show(self, gesture: str | None, seconds: float, path=None) -> None:
        pts = [self.at] * round(seconds * FPS) if path is None else list(path)
        for p in pts:
            hands = [] if gesture is None else [self.syn.hand(gesture, tuple(p), 0.55, self.t)]
            self.w.write(self.t, hands)
            self.t += 1 / FPS
            self.at = np.asarray(p, dtype=float)

    def close(self) -> None:
        self.w.close()


def test_run_from_a_recording_refuses_drawing_on_the_ground(tmp_path, capsys):
    rec = tmp_path / "rec.jsonl"
    sc = Script(rec)
    sc.show("five", 0.3)
    sc.show("one", 1.0)
    sc.show(None, 0.6)
    sc.close()
    journal = tmp_path / "j.jsonl"
    rc = main(["run", "--recording", str(rec), "--sim", "1", "--fast", "--console-port", "0",
               "--journal", str(journal)])
    assert rc == 0
    events = read_journal(journal).events
    refusals = [e for e in events if e["type"] == "refusal"]
    assert refusals and "take off first" in refusals[0]["reason"]
    assert any(e["type"] == "command" and e["kind"] == "hand_lost" for e in events)
    assert replay(events).state is SessionState.IDLE


def test_run_from_a_video_uses_real_mediapipe(tmp_path):
    """A video made of a real photo of the 'one' gesture: tracked, classified, refused."""
    photo = cv2.imread(str(SHARED_DATA / "gestures" / "images" / "one.png"))
    frame = cv2.copyMakeBorder(photo, 90, 90, 170, 170, cv2.BORDER_CONSTANT,
                               value=(200, 200, 200))
    video = tmp_path / "one.avi"
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), FPS,
                          (frame.shape[1], frame.shape[0]))
    for _ in range(20):
        out.write(frame)
    out.release()
    journal = tmp_path / "j.jsonl"
    rc = main(["run", "--video", str(video), "--sim", "1", "--fast", "--console-port", "0",
               "--journal", str(journal)])
    assert rc == 0
    cmds = [e for e in read_journal(journal).events if e["type"] == "command"]
    assert cmds and cmds[0]["kind"] == "draw" and cmds[0]["gesture"] == "one"


@pytest.mark.slow
def test_run_full_show_from_a_recording(tmp_path, capsys):
    rec = tmp_path / "show.jsonl"
    sc = Script(rec, seed=4)
    sc.show("five", 0.5)
    sc.show("thumbs up", 1.6)
    sc.show("five", 0.5)
    path = points_along(shape_path_px("square", (320.0, 220.0), 160.0), 170.0, FPS)
    sc.show("five", 0.3, [path[0]] * 9)
    sc.show("one", 0.5, [path[0]] * 15)
    sc.show("one", 0.0, path)
    sc.show("five", 0.5)
    sc.show("okay", 1.6)
    sc.show("five", 45.0)
    sc.show("rock", 1.6)
    sc.show("five", 1.0)
    sc.close()
    journal = tmp_path / "j.jsonl"
    rc = main(["run", "--recording", str(rec), "--sim", "1", "--console-port", "0",
               "--journal", str(journal)])
    assert rc == 0
    session = replay(read_journal(journal).events)
    assert session.state is SessionState.LANDED and len(session.flown) == 1
    results = [e for e in read_journal(journal).events
               if e["type"] == "feedback" and e["what"] == "vehicle_result"]
    assert results and all(r["result"]["ok"] for r in results)
