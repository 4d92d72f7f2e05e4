"""The bad-input classes of issue 14 as data: files to create and `dronepaint` argument lists.

`make_files(folder)` writes the malformed inputs; `CASES` pairs each case with the command line
(`{D}` = that folder, `{EX}` = the example drawing) and a fragment stderr must contain. Used by
tests/gcs_plugin/test_bad_input.py (subprocesses of the real entry point and in-process).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import REPO, SHARED_DATA

EXAMPLE = REPO / "mission" / "examples" / "square_circle.json"
ORIGIN = "47.397742,8.545594,488"
HAGRID512 = SHARED_DATA / "gestures" / "hagrid512_landmarks_trainval.csv"


@dataclass(frozen=True)
class Case:
    """One bad input: id, argv template, the fragment stderr must hold, and whether the issue's
    list names it (`listed`) or it is a neighbour found while fixing them."""

    id: str
    argv: tuple[str, ...]
    stderr_has: str
    listed: bool = True

    def args(self, folder: Path) -> list[str]:
        return [a.replace("{D}", str(folder)).replace("{EX}", str(EXAMPLE)) for a in self.argv]


def _plan(*extra: str, drawing: str = "{EX}") -> tuple[str, ...]:
    return ("plan", drawing, "--origin", ORIGIN, "--out", "{D}/out", *extra)


def make_files(folder: Path) -> None:
    """The malformed input files the cases read."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "binary.json").write_bytes(bytes(range(256)) * 8)
    (folder / "nested.json").write_text("[" * 100_000 + "]" * 100_000)
    (folder / "t_strings.json").write_text(json.dumps({
        "image_size_px": [640, 480],
        "strokes": [{"t_s": ["0", "0.1", "0.2"], "points_px": [[10, 10], [50, 50], [90, 10]]}]}))
    (folder / "target.json").write_text(json.dumps({"polyline_px": [["0", "1"], ["2", "3"]]}))
    zigzag = [[10.0 + 620.0 * (k % 2), 20.0 + 10.0 * k] for k in range(9)]  # 8 image widths
    (folder / "zigzag.json").write_text(json.dumps({
        "image_size_px": [640, 480],
        "strokes": [{"t_s": [float(k) for k in range(9)], "points_px": zigzag}]}))
    (folder / "binary.csv").write_bytes(b"label8,x0\n" + bytes(range(128, 256)) * 16)
    with HAGRID512.open() as f:
        header, row = f.readline(), f.readline()
    cols = header.strip().split(",")
    vals = row.strip().split(",")
    vals[cols.index("z3")] = "nan"
    (folder / "nan_z.csv").write_text(header + ",".join(vals) + "\n")
    real = [[float(vals[cols.index(f"{a}{i}")]) for a in "xyz"] for i in range(21)]
    real[3][2] = 0.0  # the row's z3 was made NaN above
    hand = {"t_s": 0.0, "image_size_px": [640, 480], "handedness": "Right", "score": 0.9,
            "landmarks_norm": real, "world_landmarks_m": None}
    (folder / "nan.jsonl").write_text(
        json.dumps({"t_s": 0.0, "frame": 0, "hands": [hand]}) + "\n"
        + json.dumps({"t_s": float("nan"), "frame": 1, "hands": [hand]}) + "\n")
    (folder / "one_hand.jsonl").write_text(
        json.dumps({"t_s": 0.0, "frame": 0, "hands": [hand]}) + "\n")
    start = {"type": "session_start", "t_s": 0.0, "image_size_px": [640, 480],
             "erase_radius_px": 25.0, "min_stroke_points": 2, "formations": ["line"],
             "color_rgb": [255, 255, 255], "meta": {"targets": 5}}
    (folder / "targets_int.jsonl").write_text(
        json.dumps({"type": "journal", "version": 1}) + "\n" + json.dumps(start) + "\n")
    start["meta"] = {"targets": [{"shape": "square", "center_px": [320, 240], "size_px": "a"}]}
    (folder / "size_str.jsonl").write_text(
        json.dumps({"type": "journal", "version": 1}) + "\n" + json.dumps(start) + "\n")


CASES: tuple[Case, ...] = (
    # tracebacks before the fix
    Case("plan-binary-drawing", _plan(drawing="{D}/binary.json"), "not a UTF-8 text file"),
    Case("plan-nested-drawing", _plan(drawing="{D}/nested.json"), "nested too deeply"),
    Case("plan-nan-to-int-pen-hold-inf", _plan("--pen-hold", "inf"), "argument --pen-hold"),
    Case("plan-canvas-width-1e9", _plan("--canvas-width", "1e9"), "argument --canvas-width"),
    Case("plan-spacing-1e-9", _plan("--spacing", "1e-9"), "argument --spacing"),
    Case("gesture-eval-binary-csv", ("gesture", "eval", "--landmarks", "{D}/binary.csv"),
         "not a UTF-8 text CSV"),
    Case("sim-seed-negative", ("sim", "--seed", "-1", "--duration", "2"), "argument --seed"),
    Case("demo-console-port-negative",
         ("demo", "--console-port", "-1", "--out", "{D}/demo"), "argument --console-port"),
    Case("demo-shapes-empty", ("demo", "--shapes", "", "--out", "{D}/demo"), "argument --shapes"),
    # garbage accepted with exit 0 before the fix
    Case("plan-t_s-strings", _plan(drawing="{D}/t_strings.json"),
         "strokes[0].t_s[0]: expected a number, got '0'"),
    Case("plan-speed-1e9", _plan("--speed", "1e9"), "argument --speed: '1e9' is not"),
    Case("plan-heading-1e308", _plan("--heading", "1e308"), "argument --heading"),
    Case("plan-light-output-negative", _plan("--light-output", "-1"), "argument --light-output"),
    Case("plan-pwm-on-99999", _plan("--pwm-on", "99999"), "argument --pwm-on"),
    Case("plan-home-spacing-0", _plan("--vehicles", "2", "--home-spacing", "0"),
         "argument --home-spacing"),
    Case("plan-pen-hold-negative", _plan("--pen-hold=-1"), "argument --pen-hold"),
    Case("plan-pen-hold-nan", _plan("--pen-hold", "nan"), "argument --pen-hold"),
    Case("plan-depth-span-negative", _plan("--depth-span=-1"), "argument --depth-span"),
    Case("plan-depth-span-nan", _plan("--depth-span", "nan"), "argument --depth-span"),
    Case("gesture-eval-nan-landmarks", ("gesture", "eval", "--landmarks", "{D}/nan_z.csv"),
         "nan_z.csv line 2: NaN/inf landmark value"),
    Case("sim-telemetry-hz-0", ("sim", "--telemetry-hz", "0", "--duration", "2"),
         "argument --telemetry-hz"),
    Case("run-nan-recording",
         ("run", "--recording", "{D}/nan.jsonl", "--sim", "1", "--fast", "--console-port", "0",
          "--journal", "{D}/run.jsonl"), "nan.jsonl line 2: bad recording record"),
    # neighbours found while fixing the listed ones
    Case("plan-base-alt-1e308", _plan("--base-alt", "1e308"), "argument --base-alt", False),
    Case("plan-transition-speed-1e308", _plan("--transition-speed", "1e308"),
         "argument --transition-speed", False),
    Case("plan-depth-span-1e308", _plan("--depth-span", "1e308"), "argument --depth-span", False),
    Case("plan-acceptance-radius-1e308", _plan("--acceptance-radius", "1e308"),
         "argument --acceptance-radius", False),
    Case("plan-points-over-limit", _plan("--canvas-width", "1000", "--spacing", "0.001",
                                             drawing="{D}/zigzag.json"),
         "more than the limit of 1,000,000", False),
    Case("gesture-classify-nan-landmarks",
         ("gesture", "classify", "--landmarks", "{D}/nan_z.csv"), "NaN/inf landmark", False),
    Case("eval-canvas-width-nan", ("eval", "--strokes", "{EX}", "--target", "square",
                                   "--canvas-width", "nan"), "argument --canvas-width", False),
    Case("replay-sim-0", ("replay", "{D}/run.jsonl", "--sim", "0"), "argument --sim", False),
    Case("plan-origin-altitude-1e300", ("plan", "{EX}", "--origin", "47.4,8.5,1e300", "--out",
                                        "{D}/out"), "altitude 1e+300 m AMSL is outside", False),
    Case("sim-origin-altitude-nan", ("sim", "--origin", "47.4,8.5,nan", "--duration", "2"),
         "altitude must be in [-500, 9000] m AMSL", False),
    Case("eval-target-strings", ("eval", "--strokes", "{EX}", "--target", "{D}/target.json"),
         "polyline_px must be [[u, v], ...]", False),
    Case("plan-binary-obstacles", _plan("--vehicles", "2", "--obstacles", "{D}/binary.json"),
         "binary.json: not a UTF-8 text file", False),
    Case("plan-nested-formation", _plan("--vehicles", "2", "--formation", "{D}/nested.json"),
         "nested.json: invalid JSON: nested too deeply", False),
    Case("plan-binary-geofence", _plan("--geofence", "{D}/binary.json"),
         "binary.json: not a UTF-8 text file", False),
    Case("sim-speedup-nan", ("sim", "--speedup", "nan", "--duration", "2"), "argument --speedup",
         False),
    # issue 19: errors that escaped the documented exit codes (a traceback, or exit 1 for input
    # the user gave), found running the commands as subprocesses
    Case("rtk-ntrip-port-1", ("rtk", "status", "ntrip://u:p@127.0.0.1:1/M", "--seconds", "1"),
         "the port must be 2..65534"),
    Case("eval-journal-targets-not-a-list", ("eval", "{D}/targets_int.jsonl", "--target",
                                             "square"), "meta.targets must be a list"),
    Case("eval-journal-target-size-string", ("eval", "{D}/size_str.jsonl", "--target", "square"),
         "meta.targets[0].size_px must be a number > 0"),
    Case("replay-missing-journal", ("replay", "{D}/missing.jsonl"),
         "cannot read: No such file or directory"),
    Case("run-journal-below-a-file",
         ("run", "--recording", "{D}/one_hand.jsonl", "--connect", "udpin://0.0.0.0:1", "--origin",
          ORIGIN, "--console-port", "0", "--journal", "{D}/binary.csv/run.jsonl"),
         "cannot open for append"),
    Case("run-origin-altitude-inf",
         ("run", "--recording", "{D}/one_hand.jsonl", "--connect", "udpin://0.0.0.0:1", "--origin",
          "47.4,8.5,inf", "--console-port", "0", "--journal", "{D}/run.jsonl"), "--origin must be"),
    Case("run-speed-1e9",
         ("run", "--recording", "{D}/one_hand.jsonl", "--sim", "1", "--speed", "1e9"),
         "argument --speed"),
    Case("run-canvas-width-inf",
         ("run", "--recording", "{D}/one_hand.jsonl", "--sim", "1", "--canvas-width", "inf"),
         "argument --canvas-width"),
    Case("run-crazyflie-mocap-garbage",
         ("run", "--recording", "{D}/one_hand.jsonl", "--crazyflie", "udp://127.0.0.1:1", "--mocap",
          "garbage", "--console-port", "0", "--journal", "{D}/run.jsonl"),
         "--mocap 'garbage': backend must be one of"),
)
