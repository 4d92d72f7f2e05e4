"""List functions longer than a limit (default 60 lines), longest first:
`python tools/long_functions.py [LIMIT] [DIR…]`."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOTS = ("gesture", "mission", "gcs_plugin", "sim_harness", "bench", "tools")


def long_functions(limit: int, roots: tuple[str, ...] = ROOTS) -> list[tuple[int, str]]:
    """(lines, "path:line name") of every function over `limit` lines (decorators excluded)."""
    out = []
    for root in roots:
        for path in sorted(Path(root).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = node.end_lineno - node.lineno + 1
                    if n > limit:
                        out.append((n, f"{path}:{node.lineno} {node.name}"))
    return sorted(out, reverse=True)


if __name__ == "__main__":
    lim = int(sys.argv[1]) if len(sys.argv) > 1 else 60
    found = long_functions(lim, tuple(sys.argv[2:]) or ROOTS)
    for n, where in found:
        print(f"{n:4d}  {where}")
    sys.exit(1 if found else 0)
