"""Every `dronepaint` command the README documents is run as a user runs it by some test of the
default run (`make test`): the installed `dronepaint` (or `python -m gcs_plugin.cli.main`) in a
subprocess, with real inputs, its result checked independently.

SUBPROCESS_TESTS maps each documented command to that test. The check below parses the README's
code (inline `code` and code blocks) for `dronepaint <command> [<action>]`, and reads each
registered test's source: the test, or a module-level helper or fixture it uses, must start the
entry point with that command as a literal argument list, and the test must be in the default
run (not marked slow, hardware or px4). A command added to the README without such a test fails
here, naming it.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
from pathlib import Path

import pytest

from gcs_plugin.cli.main import build_parser
from tests.conftest import REPO

SUBPROCESS_TESTS = {
    "plan": "tests/sim_harness/test_cli_sim_mission.py::"
            "test_mission_fly_of_the_corner_square_follows_its_diagonal_legs",
    "sim": "tests/sim_harness/test_cli_sim_mission.py::"
           "test_mission_fly_of_the_corner_square_follows_its_diagonal_legs",
    "fly": "tests/sim_harness/test_cli_sim_mission.py::"
           "test_mission_fly_of_the_corner_square_follows_its_diagonal_legs",
    "run": "tests/gcs_plugin/test_console_land_after_bad.py::"
           "test_land_button_still_lands_the_fleet_after_malformed_messages",
    "demo": "tests/gcs_plugin/test_demo.py::test_demo_short_form",
    "eval": "tests/gcs_plugin/test_demo.py::"
            "test_eval_of_the_demo_journal_is_each_point_s_distance_to_the_shown_target",
    "replay": "tests/gcs_plugin/test_demo.py::"
              "test_replay_of_the_demo_journal_writes_the_confirmed_drawing",
    "gesture train": "tests/gesture/test_cli_gesture.py::"
                     "test_train_writes_model_and_metadata_and_eval_scores_it",
    "gesture eval": "tests/gesture/test_cli_gesture.py::"
                    "test_train_writes_model_and_metadata_and_eval_scores_it",
    "gesture classify": "tests/gesture/test_cli_gesture.py::test_classify_images",
    "gesture record": "tests/gesture/test_cli_gesture.py::test_record_a_video_then_replay",
    "rtk status": "tests/gcs_plugin/test_rtk_sources.py::"
                  "test_rtk_status_reads_a_caster_as_a_user_does",
}
NOT_DEFAULT = {"slow", "hardware", "px4"}
SUBPROCESS_CALLS = {"run", "Popen", "check_call", "check_output"}


def _cli_commands() -> dict[str, set[str]]:
    """{command: its actions (empty when it has none)} from the CLI's own parser."""
    def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                return dict(action.choices)
        return {}

    return {name: set(subcommands(p)) for name, p in subcommands(build_parser()).items()}


def _readme_code() -> list[str]:
    """The README's code: inline `spans`, fenced blocks and indented (4-space) lines."""
    text = (REPO / "README.md").read_text()
    code = re.findall(r"`([^`\n]+)`", text)
    code += re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.S | re.M)
    code += [line for line in text.splitlines() if line.startswith("    ")]
    return code


def documented_commands() -> set[str]:
    """`dronepaint <command> [<action>|<action>…]` in the README's code."""
    cli = _cli_commands()
    out: set[str] = set()
    for chunk in _readme_code():
        for cmd, rest in re.findall(r"\bdronepaint ([a-z][a-z-]*)((?: [a-z|]+)?)", chunk):
            assert cmd in cli, f"README documents `dronepaint {cmd}`, which the CLI has not"
            if not cli[cmd]:
                out.add(cmd)
                continue
            for action in rest.strip().split("|"):
                if action in cli[cmd]:
                    out.add(f"{cmd} {action}")
    return out


def _entry_point_commands(call: ast.Call) -> tuple[str, ...] | None:
    """The command words of subprocess.X([ENTRY, "cmd", "action", …]) with ENTRY the installed
    dronepaint or `sys.executable -m gcs_plugin.cli.main`; None for any other call."""
    f = call.func
    if not (isinstance(f, ast.Attribute) and f.attr in SUBPROCESS_CALLS and call.args
            and isinstance(call.args[0], ast.List) and call.args[0].elts):
        return None
    elts = call.args[0].elts
    words = [e.value if isinstance(e, ast.Constant) and isinstance(e.value, str) else None
             for e in elts]
    if words[1:3] == ["-m", "gcs_plugin.cli.main"]:
        words = words[3:]
    elif "dronepaint" in ast.unparse(elts[0]).lower():
        words = words[1:]
    else:
        return None
    return tuple(w for w in words[:2] if w is not None)


def _reachable(tree: ast.Module, name: str) -> list[ast.AST]:
    """The test function and the module-level functions (helpers, fixtures) it calls or takes
    as arguments, transitively."""
    defs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)}
    seen, todo, out = set(), [name], []
    while todo:
        n = todo.pop()
        if n in seen or n not in defs:
            continue
        seen.add(n)
        fn = defs[n]
        out.append(fn)
        todo += [a.arg for a in fn.args.args]
        todo += [c.func.id for c in ast.walk(fn)
                 if isinstance(c, ast.Call) and isinstance(c.func, ast.Name)]
    return out


def _runs(test_id: str) -> set[tuple[str, ...]]:
    """The entry-point commands the registered test starts (see module doc)."""
    path, name = test_id.split("::")
    tree = ast.parse((REPO / path).read_text())
    found = set()
    for fn in _reachable(tree, name):
        for node in ast.walk(fn):
            if isinstance(node, ast.Call) and (words := _entry_point_commands(node)):
                found.add(words)
    return found


def _marks(test_id: str) -> set[str]:
    path, name = test_id.split("::")
    module = importlib.import_module(path.removesuffix(".py").replace("/", "."))
    fn = getattr(module, name, None)
    assert fn is not None, f"{test_id}: no such test"
    marks = []
    for owner in (module, fn):
        m = getattr(owner, "pytestmark", [])
        marks += m if isinstance(m, list) else [m]  # a module may set one MarkDecorator
    return {getattr(m, "name", None) or m.mark.name for m in marks}


def test_the_readme_documents_the_commands_the_registry_names():
    documented = documented_commands()
    assert documented >= {"plan", "sim", "fly", "run", "demo", "eval", "replay",
                          "gesture train", "rtk status"}  # the README's command table
    missing = sorted(documented - set(SUBPROCESS_TESTS))
    assert not missing, f"README commands without a subprocess test: {missing}"
    stale = sorted(set(SUBPROCESS_TESTS) - documented)
    assert not stale, f"registered commands the README does not document: {stale}"


@pytest.mark.parametrize("command", sorted(SUBPROCESS_TESTS))
def test_each_command_runs_as_a_subprocess_in_the_default_run(command):
    test_id = SUBPROCESS_TESTS[command]
    assert not _marks(test_id) & NOT_DEFAULT, f"{test_id} is not in the default run"
    words = tuple(command.split())
    runs = _runs(test_id)
    assert any(r[:len(words)] == words for r in runs), \
        f"{test_id} does not start `dronepaint {command}` in a subprocess (it starts {runs})"


def test_the_check_sees_a_missing_command_and_an_in_process_call(tmp_path):
    """The registry check itself: an in-process main([...]) is not a subprocess run."""
    src = tmp_path / "t.py"
    src.write_text("import subprocess, sys\nfrom gcs_plugin.cli.main import main\n"
                   "def _go(p):\n    subprocess.run([sys.executable, '-m', "
                   "'gcs_plugin.cli.main', 'plan', p])\n"
                   "def test_a(tmp_path):\n    _go(str(tmp_path))\n"
                   "def test_b():\n    main(['sim'])\n")
    tree = ast.parse(src.read_text())
    calls = [n for fn in _reachable(tree, "test_a") for n in ast.walk(fn)
             if isinstance(n, ast.Call)]
    assert {w for c in calls if (w := _entry_point_commands(c))} == {("plan",)}
    calls = [n for fn in _reachable(tree, "test_b") for n in ast.walk(fn)
             if isinstance(n, ast.Call)]
    assert not [w for c in calls if (w := _entry_point_commands(c))]
    assert "gesture record" in documented_commands() and Path(REPO / "README.md").is_file()
