"""Issue 14, bad input: every listed class through the real `dronepaint` entry point.

Each case must exit 2 with a message naming the problem and no Python traceback, and leave no
output behind. The listed cases run as subprocesses of `.venv/bin/dronepaint` (two at a time:
each costs ~2 s of interpreter start-up), every case also in-process
through `gcs_plugin.cli.main.main` (fast, and it proves no SystemExit or exception escapes).
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from gcs_plugin.cli.main import main
from tests.gcs_plugin.bad_input_cases import CASES, Case, make_files

DRONEPAINT = Path(sys.executable).parent / "dronepaint"
LISTED = [c for c in CASES if c.listed]


@pytest.fixture(scope="module")
def bad_dir(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bad_input")
    make_files(d)
    return d


@pytest.fixture(scope="module")
def runs(bad_dir):
    """Every listed case started as a subprocess up front, two at a time; {id: Future}."""
    def run(case: Case) -> subprocess.CompletedProcess:
        return subprocess.run([str(DRONEPAINT), *case.args(bad_dir)], capture_output=True,
                              text=True, timeout=120, cwd=bad_dir)

    with ThreadPoolExecutor(max_workers=2) as pool:
        futures: dict[str, Future] = {c.id: pool.submit(run, c) for c in LISTED}
        yield futures


@pytest.mark.parametrize("case", LISTED, ids=[c.id for c in LISTED])
def test_listed_bad_input_exits_2_naming_the_problem(case, runs, bad_dir):
    proc = runs[case.id].result()
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    last = proc.stderr.strip().splitlines()[-1]  # one line says it (argparse adds usage)
    assert last.startswith("dronepaint ") and " error: " in last, proc.stderr
    assert case.stderr_has in last, proc.stderr
    assert not (bad_dir / "out").exists()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_in_process_returns_2(case, bad_dir, capsys):
    assert main(case.args(bad_dir)) == 2
    err = capsys.readouterr().err
    assert case.stderr_has in err, err
    assert not (bad_dir / "out").exists()


def test_defaults_lie_inside_their_ranges():
    """Argparse never runs `type=` on a non-string default: each default must pass its own check
    (the value `--help` documents is one the command accepts)."""
    from gcs_plugin.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    checked = 0
    for name, p in sub.choices.items():
        parsers = [p] + [q for a in p._actions if a.dest == "gesture_command"
                         for q in a.choices.values()]
        for q in parsers:
            for a in q._actions:
                if getattr(a.type, "__name__", "") in ("float_in", "int_in") \
                        and a.default is not None:
                    assert a.type(str(a.default)) == a.default, (name, a.dest)
                    checked += 1
    assert checked >= 30
