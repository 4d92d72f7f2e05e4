"""Issue 14, bad input: every listed class through the real `dronepaint` entry point.

Each case must exit 2 with a message naming the problem and no Python traceback, and leave no
output behind. The listed cases run as subprocesses of `.venv/bin/dronepaint` (two at a time:
each costs ~2 s of interpreter start-up), every case also in-process
through `gcs_plugin.cli.main.main` (fast, and it proves no SystemExit or exception escapes).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path
from typing import IO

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


class Runs:
    """Runs the listed cases as subprocesses, the next one started while a test waits for its
    own (two at a time), all from the test's thread (Popen from worker threads hit EFAULT
    under load); stderr goes to a file so no pipe can fill up."""

    def __init__(self, cases: list[Case], folder: Path) -> None:
        self.cases, self.folder = cases, folder
        self.started: dict[str, tuple[subprocess.Popen, IO[str]]] = {}

    def _start(self, case: Case) -> None:
        err = tempfile.TemporaryFile(mode="w+")  # noqa: SIM115 - closed in close()
        proc = subprocess.Popen([str(DRONEPAINT), *case.args(self.folder)], cwd=self.folder,
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=err, text=True)
        self.started[case.id] = (proc, err)

    def result(self, case: Case) -> tuple[int, str]:
        i = self.cases.index(case)
        for c in self.cases[i:i + 2]:
            if c.id not in self.started:
                self._start(c)
        proc, err = self.started[case.id]
        code = proc.wait(timeout=120)
        err.seek(0)
        return code, err.read()

    def close(self) -> None:
        for proc, err in self.started.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            err.close()


@pytest.fixture(scope="module")
def runs(bad_dir):
    r = Runs(LISTED, bad_dir)
    yield r
    r.close()


@pytest.mark.parametrize("case", LISTED, ids=[c.id for c in LISTED])
def test_listed_bad_input_exits_2_naming_the_problem(case, runs, bad_dir):
    code, err = runs.result(case)
    assert "Traceback" not in err, err
    assert code == 2, (code, err[-2000:])
    last = err.strip().splitlines()[-1]  # one line says it (argparse adds usage)
    assert last.startswith("dronepaint ") and " error: " in last, err
    assert case.stderr_has in last, err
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
