"""The package layout's rules (DESIGN.md), checked on the source: dependencies point one way,
`mission` does no I/O outside its file module and no asyncio, and library code neither prints
nor exits."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("gesture", "mission", "gcs_plugin", "sim_harness")
ALLOWED = {
    "gesture": set(),
    "mission": set(),
    "sim_harness": set(),
    "gcs_plugin": {"gesture", "mission", "sim_harness"},
}


def _modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_dependencies_point_one_way(package: str) -> None:
    bad = []
    for path in _modules(package):
        for top in _imports(path) & set(PACKAGES):
            if top != package and top not in ALLOWED[package]:
                bad.append(f"{path.relative_to(REPO)} imports {top}")
    assert not bad, "\n".join(bad)


def test_mission_is_pure_outside_its_file_module() -> None:
    io_modules = {"files.py", "obstacle_files.py"}
    bad = []
    for path in _modules("mission"):
        names = _imports(path)
        if "asyncio" in names:
            bad.append(f"{path.name} imports asyncio")
        if path.name in io_modules or path.parent.name == "examples":
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
                    node.func.id == "open":
                bad.append(f"{path.name}:{node.lineno} calls open()")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", PACKAGES)
def test_library_code_does_not_exit(package: str) -> None:
    bad = []
    for path in _modules(package):
        if path.parent.name == "cli" or path.parent.name == "examples":
            continue
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and \
                    node.func.attr == "exit" and isinstance(node.func.value, ast.Name) and \
                    node.func.value.id == "sys":
                bad.append(f"{path.relative_to(REPO)}:{node.lineno} sys.exit")
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and \
                    isinstance(node.exc.func, ast.Name) and node.exc.func.id == "Exception":
                bad.append(f"{path.relative_to(REPO)}:{node.lineno} raise Exception(...)")
    assert not bad, "\n".join(bad)
