"""The simulator and the planner are held to PX4 separately, so they must not agree by sharing
code (issue 19): `sim_harness/` models PX4 from PX4's own behaviour and parameters, `mission/`
has its own timing model fitted to PX4 flights (mission.px4_tuning), and each is checked against
real PX4 on its own (tests/sim_harness/test_fidelity_px4.py, tests/mission/
test_px4_timing_traces.py, the px4 tier).

Checked here, on the source text (the `duplicates` tool is not available in CI, so this is our
own check in its spirit):
- no module of either package imports the other (also not inside a function);
- no run of `MIN_RUN_LINES` consecutive code lines of the same shape (names, numbers and strings
  replaced by placeholders; comments, blank lines and docstrings left out) that computes
  something (two or more lines with arithmetic) stands in both;
- no arithmetic expression of `MIN_EXPR_NODES` or more nodes with `MIN_EXPR_OPS` or more
  operations is the same in both once its names are renamed in order of appearance (a formula
  copied with other variable names; shorter ones such as v·t + a·t²/2 are everyone's).
"""

from __future__ import annotations

import ast
import io
import keyword
import tokenize
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SIM, PLANNER = "sim_harness", "mission"
MIN_RUN_LINES = 6
MIN_EXPR_NODES = 12
MIN_EXPR_OPS = 5
#: lines that say nothing on their own (closing brackets, `else:`, `return`, ...) do not count
#: towards a run
MIN_LINE_TOKENS = 3


def _sources(package: str) -> dict[str, str]:
    return {str(p.relative_to(REPO)): p.read_text(encoding="utf-8")
            for p in sorted((REPO / package).rglob("*.py"))}


def imported_packages(source: str) -> set[str]:
    """Top-level names of every module `source` imports, anywhere in it."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


def _docstring_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) \
                and isinstance(node.value.value, str):
            lines |= set(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    return lines


def shape_lines(source: str) -> list[tuple[int, str]]:
    """(line number, shape) of every code line: NAME → N (keywords kept), NUMBER → 0,
    STRING → S; comments, blank lines and docstrings dropped."""
    skip = _docstring_lines(ast.parse(source))
    by_line: dict[int, list[str]] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
                        tokenize.DEDENT, tokenize.ENDMARKER) or tok.start[0] in skip:
            continue
        if tok.type == tokenize.NAME:
            text = tok.string if keyword.iskeyword(tok.string) else "N"
        elif tok.type == tokenize.NUMBER:
            text = "0"
        elif tok.type == tokenize.STRING:
            text = "S"
        else:
            text = tok.string
        by_line.setdefault(tok.start[0], []).append(text)
    return [(n, " ".join(t)) for n, t in sorted(by_line.items()) if len(t) >= MIN_LINE_TOKENS
            and t[0] not in ("import", "from")]


_OPS = (" + ", " - ", " * ", " / ", " ** ", " // ")


def _computes(shape: str) -> bool:
    return any(op in f" {shape} " for op in _OPS)


def _windows(lines: list[tuple[int, str]], min_lines: int) -> dict[tuple[str, ...], int]:
    """Every run of `min_lines` shapes that computes something (two or more lines with
    arithmetic): declarations alone — constants, dataclass fields — are everyone's."""
    out = {}
    for i in range(len(lines) - min_lines + 1):
        run = tuple(s for _, s in lines[i:i + min_lines])
        if sum(map(_computes, run)) >= 2:
            out.setdefault(run, lines[i][0])
    return out


def shared_runs(a: str, b: str, min_lines: int = MIN_RUN_LINES) -> list[tuple[int, int]]:
    """(line in a, line in b) where `min_lines` consecutive code lines have the same shape."""
    wa, wb = _windows(shape_lines(a), min_lines), _windows(shape_lines(b), min_lines)
    return [(wa[k], wb[k]) for k in wa.keys() & wb.keys()]


class _Renamer(ast.NodeTransformer):
    """Names and attribute chains → v0, v1, ... in order of appearance; numbers as floats."""

    def __init__(self) -> None:
        self.names: dict[str, str] = {}

    def _name(self, key: str) -> ast.Name:
        return ast.Name(self.names.setdefault(key, f"v{len(self.names)}"), ast.Load())

    def visit_Name(self, node: ast.Name) -> ast.AST:
        return self._name(node.id)

    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        return self._name(ast.unparse(node))

    def visit_Constant(self, node: ast.Constant) -> ast.AST:
        if isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return ast.Constant(float(node.value))
        return node


_ARITH = (ast.BinOp, ast.UnaryOp)


def formulas(source: str) -> dict[str, int]:
    """{normalized arithmetic expression: line} for every expression whose root is arithmetic
    with at least MIN_EXPR_NODES expression nodes (names, numbers, operations, calls) and
    MIN_EXPR_OPS arithmetic operations."""
    out: dict[str, int] = {}
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, _ARITH):
            continue
        nodes = [n for n in ast.walk(node) if isinstance(n, ast.expr)]
        ops = sum(isinstance(n, _ARITH) for n in nodes)
        if len(nodes) >= MIN_EXPR_NODES and ops >= MIN_EXPR_OPS:
            out.setdefault(ast.unparse(_Renamer().visit(ast.parse(ast.unparse(node),
                                                                  mode="eval"))), node.lineno)
    return out


@pytest.mark.parametrize(("package", "other"), [(SIM, PLANNER), (PLANNER, SIM)])
def test_neither_imports_the_other(package, other):
    bad = [f for f, src in _sources(package).items() if other in imported_packages(src)]
    assert not bad, f"{package} modules importing {other}: {bad}"


def test_no_code_run_of_the_same_shape_in_both():
    sims = {f: _windows(shape_lines(src), MIN_RUN_LINES) for f, src in _sources(SIM).items()}
    hits = []
    for fp, src in _sources(PLANNER).items():
        wp = _windows(shape_lines(src), MIN_RUN_LINES)
        hits += [f"{fs}:{ws[k]} ~ {fp}:{wp[k]}" for fs, ws in sims.items()
                 for k in ws.keys() & wp.keys()]
    assert not hits, hits


def test_no_formula_in_both():
    sim = {}
    for f, src in _sources(SIM).items():
        sim.update({k: f"{f}:{n}" for k, n in formulas(src).items()})
    hits = [f"{f}:{n} ~ {sim[k]}: {k}" for f, src in _sources(PLANNER).items()
            for k, n in formulas(src).items() if k in sim]
    assert not hits, hits


COPIED = '''
import math


def cap(jerk, acc, dist, final):
    """PX4 speed cap."""
    b = 4.0 * acc * acc / jerk
    c = -2.0 * acc * max(dist, 0.0) - final * final
    v = 0.5 * (-b + math.sqrt(b * b - 4.0 * c))
    if v < final:
        v = final
    out = min(v, 10.0)
    return out
'''
RENAMED = '''
import numpy as np


def speed_cap(j_m_s3, a_m_s2, d_m, v_end):
    # the same, other names and numbers
    k = 4.0 * a_m_s2 * a_m_s2 / j_m_s3
    q = -2.0 * a_m_s2 * max(d_m, 0.0) - v_end * v_end
    speed = 0.5 * (-k + np.sqrt(k * k - 4.0 * q))
    if speed < v_end:
        speed = v_end
    res = min(speed, 12.0)
    return res
'''


def test_the_checks_find_a_renamed_copy():
    """The checks can fail: a PX4 formula copied with other names is found by both."""
    assert shared_runs(COPIED, RENAMED)
    assert set(formulas(COPIED)) & set(formulas(RENAMED))
    assert "numpy" in imported_packages("def f():\n    import numpy.linalg\n")
    unrelated = "def g(x, y):\n    return (x + 1) * (y - 2) / (x * y + 3)\n"
    assert not set(formulas(COPIED)) & set(formulas(unrelated))
