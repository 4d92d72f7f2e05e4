"""A bounded fuzzer of the `dronepaint` command line (issue 14): generated options and files.

In-process through `gcs_plugin.cli.main.main(argv)` for plan, eval, gesture eval, sim, demo and
replay: every outcome must be an exit code 0, 1 or 2 — never an exception or a traceback — and
exit 0 only for input that is not garbage (every numeric option a finite number; every number
of a drawing a JSON number, not a string, a bool or NaN). Exit 2 prints one `error:` line.

sim, demo and replay --sim would start simulated fleets when their input is good: there
`asyncio.run` (and the simulated Crazyflies' server start) is replaced, for the duration of one
example, by a function that records that the command got past every check and closes the
coroutine unstarted (`Accepted`). Everything up to that point (argparse types, option checks,
fault specs, journals) is the real code; the fleets themselves are tested elsewhere. A small
sample also runs as subprocesses of the real entry point. Each test is bounded (max_examples,
no deadline): ~20 s for the file.
"""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from gcs_plugin.cli.main import main
from tests.gcs_plugin.bad_input_cases import EXAMPLE, HAGRID512, ORIGIN

FUZZ = settings(max_examples=20, deadline=None,
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])

SPECIALS = ("nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e-9", "0", "-0", "-1", "1",
            "0.5", "2", "5", "10", "1e9", "65536", "99999", "", " ", "1,2", "0x10", "1_0", "abc")

# values a real command line could hold (drawn more often), or garbage around them
plausible = st.one_of(st.floats(min_value=0.05, max_value=5).map(lambda v: f"{v:.3g}"),
                      st.integers(min_value=1, max_value=20).map(str))
value = st.one_of(
    plausible, plausible, plausible,
    st.sampled_from(SPECIALS),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(min_value=-1e3, max_value=1e3).map(lambda v: f"{v:.4g}"),
    st.integers(min_value=-(10**6), max_value=10**6).map(str),
    st.text(alphabet="0123456789.-+eEnaif,x ", max_size=6),
)
json_scalar = st.one_of(st.none(), st.booleans(), st.integers(-10**4, 10**4),
                        st.floats(allow_nan=True, allow_infinity=True),
                        st.text(max_size=4), st.integers(-10**30, 10**30))


def options(names: list[str], values=value, max_size: int = 3) -> st.SearchStrategy:
    """Up to max_size of `names`, each with a generated value, as '--opt=value' argv items
    ('=' so that a value such as '-1' or '' reaches the option's own check)."""
    return st.lists(st.tuples(st.sampled_from(names), values), max_size=max_size,
                    unique_by=lambda t: t[0]).map(lambda kv: [f"{k}={v}" for k, v in kv])


def _finite(v: str) -> bool:
    try:
        return math.isfinite(float(v))
    except ValueError:
        return False


def _values_finite(argv: list[str]) -> bool:
    return all(_finite(a.split("=", 1)[1]) for a in argv if "=" in a)


def _check(argv: list[str], capsys) -> int:
    """main(argv) must return 0/1/2 (no exception); 2 prints an `error:` line."""
    code = main(argv)
    err = capsys.readouterr().err
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, err
    if code == 2:
        assert "error:" in err.strip().splitlines()[-1], (argv, err)
    event(f"{argv[0]}: exit {code}")
    return code


class Accepted(Exception):
    """asyncio.run was reached: the command accepted its input and would start a fleet."""


def _refuse_to_run(coro, *args, **kwargs):
    coro.close()
    raise Accepted


def _refuse_to_serve(self, *args, **kwargs):
    raise Accepted


@pytest.fixture
def no_fleets(monkeypatch):
    """PX4 fleets start through asyncio.run; simulated Crazyflies through their server."""
    from sim_harness.crazyflie.server import CrazyflieSimServer

    monkeypatch.setattr(asyncio, "run", _refuse_to_run)
    monkeypatch.setattr(CrazyflieSimServer, "start", _refuse_to_serve)


def _run_or_accepted(argv: list[str], capsys) -> int | None:
    try:
        return _check(argv, capsys)
    except Accepted:
        capsys.readouterr()
        event(f"{argv[0]}: accepted")
        return None


# ----------------------------------------------------------------------------- drawings
numbers = st.one_of(st.integers(0, 700), st.floats(-10, 700, allow_nan=False), json_scalar)
stroke = st.fixed_dictionaries(
    {"t_s": st.lists(st.one_of(st.floats(0, 100), json_scalar), min_size=0, max_size=6),
     "points_px": st.lists(st.one_of(st.lists(numbers, min_size=2, max_size=2), json_scalar),
                           min_size=0, max_size=6)},
    optional={"depth_m": st.lists(st.one_of(st.floats(0.2, 1.0), json_scalar), max_size=6),
              "color_rgb": st.one_of(st.lists(st.integers(-1, 300), min_size=3, max_size=3),
                                     json_scalar),
              "extra": json_scalar})
drawing_doc = st.one_of(
    st.fixed_dictionaries({"image_size_px": st.one_of(
        st.lists(st.integers(-1, 2000), min_size=2, max_size=2), json_scalar),
        "strokes": st.lists(stroke, max_size=3)}),
    st.recursive(json_scalar, lambda c: st.lists(c, max_size=3)
                 | st.dictionaries(st.text(max_size=3), c, max_size=3), max_leaves=8),
)
drawing_file = st.one_of(drawing_doc.map(lambda d: json.dumps(d).encode()),
                         st.binary(max_size=64), st.just(Path(EXAMPLE).read_bytes()))


def _real_numbers(doc: object) -> bool:
    """Every number in the drawing's arrays is a finite JSON number (not str/bool/None)."""
    if isinstance(doc, bool) or doc is None or isinstance(doc, str):
        return False
    if isinstance(doc, int | float):
        return math.isfinite(doc)
    if isinstance(doc, list):
        return all(_real_numbers(x) for x in doc)
    return False


def _drawing_numbers_real(raw: bytes) -> bool:
    d = json.loads(raw)
    return all(_real_numbers(s.get(k, [])) for s in d["strokes"]
               for k in ("t_s", "points_px", "depth_m") if s.get(k) is not None)


PLAN_OPTIONS = ["--heading", "--canvas-width", "--base-alt", "--speed", "--spacing",
                "--max-acc", "--acceptance-radius", "--max-deviation", "--transition-speed",
                "--pen-hold", "--depth-span", "--endurance-s", "--battery-reserve",
                "--light-output", "--light-set", "--pwm-on", "--pwm-off",
                "--formation-spacing", "--min-separation", "--home-spacing"]


@FUZZ
@given(raw=drawing_file, opts=options(PLAN_OPTIONS, max_size=2),
       vehicles=st.sampled_from(["1", "1", "1", "2", "0", "-1", "nan", "100000", "x"]))
def test_fuzz_plan(raw, opts, vehicles, capsys):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "drawing.json"
        path.write_bytes(raw)
        out = Path(d) / "out"
        code = _check(["plan", str(path), "--origin", ORIGIN, "--out", str(out),
                       f"--vehicles={vehicles}", *opts], capsys)
        if code == 0:
            assert _values_finite(opts) and _drawing_numbers_real(raw)
            assert (out / "vehicle_1.plan").is_file() and (out / "summary.json").is_file()
        else:
            assert not out.exists()


@FUZZ
@given(raw=drawing_file, width=value,
       target=st.sampled_from(["square", "circle", "triangle", "hexagon", "FILE"]),
       target_doc=drawing_doc, fit=st.booleans())
def test_fuzz_eval(raw, width, target, target_doc, fit, capsys):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "strokes.json"
        path.write_bytes(raw)
        if target == "FILE":
            target = str(Path(d) / "target.json")
            Path(target).write_text(json.dumps({"polyline_px": target_doc}))
        code = _check(["eval", "--strokes", str(path), "--target", target,
                       f"--canvas-width={width}", *(["--fit"] if fit else [])], capsys)
        if code == 0:
            assert _finite(width) and _drawing_numbers_real(raw)


with HAGRID512.open() as _f:
    CSV_HEADER, CSV_ROW = _f.readline(), _f.readline()


@FUZZ
@given(edits=st.lists(st.tuples(st.integers(0, CSV_HEADER.count(",")), value), max_size=4),
       raw=st.one_of(st.none(), st.binary(max_size=64)),
       header=st.booleans())
def test_fuzz_gesture_eval_csv(edits, raw, header, capsys):
    row = CSV_ROW.rstrip("\n").split(",")
    for i, v in edits:
        row[i] = v
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "hands.csv"
        text = (CSV_HEADER if header else "") + ",".join(row) + "\n"
        path.write_bytes(raw if raw is not None else text.encode())
        _check(["gesture", "eval", "--landmarks", str(path)], capsys)


SIM_OPTIONS = ["--vehicles", "--spacing", "--base-port", "--gcs-port", "--speedup", "--seed",
               "--telemetry-hz", "--duration", "--crazyflies"]
faults = st.one_of(st.sampled_from(["", "1:loss=20", "*:battery=0.2@60", "2:silent=x",
                                    "1:loss=nan", "9:gps_loss=-1", ";;", "1:"]),
                   st.text(alphabet="0123456789*:;=,.-@abcdefgilmnorstuyx", max_size=12))


@FUZZ
@given(opts=options(SIM_OPTIONS, max_size=4), spec=faults)
def test_fuzz_sim(opts, spec, no_fleets, capsys):
    code = _run_or_accepted(["sim", *opts, f"--faults={spec}"], capsys)
    if code is None or code == 0:
        assert _values_finite([o for o in opts if not o.startswith("--speedup")])


DEMO_OPTIONS = ["--vehicles", "--speed", "--seed", "--console-port"]
shapes = st.one_of(st.sampled_from(["square", "circle,triangle", "square,circle,triangle"]),
                   st.lists(st.sampled_from(["square", "circle", "triangle", "star", ""]),
                            max_size=4).map(",".join), st.text(max_size=6))


@FUZZ
@given(opts=options(DEMO_OPTIONS), shape_list=shapes)
def test_fuzz_demo(opts, shape_list, no_fleets, capsys, tmp_path):
    code = _run_or_accepted(["demo", *opts, f"--shapes={shape_list}", "--out",
                             str(tmp_path / "demo")], capsys)
    if code is None:
        assert _values_finite(opts)


journal_line = st.one_of(
    st.fixed_dictionaries({"type": st.sampled_from(["session_start", "command", "transition",
                                                    "refusal", "x"]),
                           "t_s": json_scalar, "seq": json_scalar}),
    drawing_doc).map(json.dumps)


@FUZZ
@given(lines=st.lists(journal_line, max_size=4), raw=st.one_of(st.none(), st.binary(max_size=64)),
       opts=options(["--sim", "--speed"], max_size=2))
def test_fuzz_replay(lines, raw, opts, no_fleets, capsys):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "session.jsonl"
        path.write_bytes(raw if raw is not None else ("\n".join(lines) + "\n").encode())
        _run_or_accepted(["replay", str(path), *opts], capsys)


@settings(max_examples=3, deadline=None)
@given(opts=options(PLAN_OPTIONS, max_size=2))
def test_fuzz_plan_subprocess_sample(opts):
    """The same property through the installed entry point, for a few generated lines."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        proc = subprocess.run([str(Path(sys.executable).parent / "dronepaint"), "plan",
                               str(EXAMPLE), "--origin", ORIGIN, "--out", str(out), *opts],
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode in (0, 1, 2) and "Traceback" not in proc.stderr, proc.stderr
        if proc.returncode == 0:
            assert _values_finite(opts) and (out / "summary.json").is_file()
        else:
            assert not out.exists()
