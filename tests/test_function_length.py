"""No function over 60 lines (issue 19), measured by `tools/long_functions.py` over the packages,
bench/ and tools/ (its ROOTS): every function's lines from `def` to its last line, decorators
excluded, nested functions counted on their own too.

Files whose long functions other engineers are still shortening are listed in `BEING_SHORTENED`
and checked by an xfail (not strict) test of their own; every other file must pass now. Remove a
file from the list when its functions are short (the lead removes the list when all are).
"""

from __future__ import annotations

import functools
import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LIMIT = 60

_spec = importlib.util.spec_from_file_location("long_functions",
                                               REPO / "tools" / "long_functions.py")
assert _spec is not None and _spec.loader is not None
long_functions_tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(long_functions_tool)

# files with functions over LIMIT lines (committed tree) that engineers A, B (gcs_plugin) and D
# (sim_harness) were still shortening when this test was added
BEING_SHORTENED: frozenset[str] = frozenset()  # every file is short now


def _long_functions(roots: tuple[Path, ...]) -> list[tuple[str, str]]:
    """(repo-relative path, "path:line name (N lines)") of every function over LIMIT lines."""
    out = []
    for n, where in long_functions_tool.long_functions(LIMIT, tuple(str(r) for r in roots)):
        path, _, rest = where.partition(":")
        rel = Path(path).resolve().relative_to(REPO).as_posix()
        out.append((rel, f"{rel}:{rest} ({n} lines)"))
    return out


@functools.cache
def _in_repo() -> list[tuple[str, str]]:
    return _long_functions(tuple(REPO / r for r in long_functions_tool.ROOTS))


def test_the_measure_flags_61_lines_and_not_60(tmp_path: Path) -> None:
    body = [f"    x{i} = {i}" for i in range(58)]
    lines = ["def sixty():", '    """60 lines: def, docstring, 58 statements."""', *body, "",
             "", "@property", "def sixty_one():",
             '    """61 lines: def, docstring, 58 statements, return (not the decorator)."""',
             *body, "    return x0", ""]
    (tmp_path / "m.py").write_text("\n".join(lines))
    found = long_functions_tool.long_functions(LIMIT, (str(tmp_path),))
    assert [(n, where.rsplit(" ", 1)[1]) for n, where in found] == [(61, "sixty_one")]


def test_no_function_over_60_lines() -> None:
    over = [what for rel, what in _in_repo() if rel not in BEING_SHORTENED]
    assert not over, "functions over 60 lines:\n" + "\n".join(over)


@pytest.mark.xfail(strict=False, reason="issue 19: engineers A, B, D are still shortening these")
@pytest.mark.parametrize("rel", sorted(BEING_SHORTENED))
def test_no_function_over_60_lines_in_files_being_shortened(rel: str) -> None:
    over = [what for path, what in _in_repo() if path == rel]
    assert not over, "functions over 60 lines:\n" + "\n".join(over)
