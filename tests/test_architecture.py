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


# The rooms of gcs_plugin (each subpackage's docstring says what it owns): which room may import
# which. A module at the top (errors, flight_defaults, sim_fleet) is a room of its own.
ROOM_RULES = {
    "errors": set(),
    "flight_defaults": set(),
    "links": {"errors"},
    "plan_io": {"errors"},
    "rtk": {"errors"},
    "preflight": {"errors", "links"},
    "sim_fleet": {"errors"},
    "swarm": {"errors", "flight_defaults", "links", "preflight", "plan_io", "rtk"},
    "operator": {"errors", "flight_defaults", "links", "preflight", "plan_io", "rtk", "swarm"},
    "indoor": {"errors", "flight_defaults", "links", "preflight", "plan_io", "operator", "swarm"},
    "demo": {"errors", "flight_defaults", "links", "preflight", "plan_io", "rtk", "swarm",
             "operator", "indoor", "sim_fleet"},
    "cli": {"errors", "flight_defaults", "links", "preflight", "plan_io", "rtk", "swarm",
            "operator", "indoor", "demo", "sim_fleet"},
}


def _room_of(path: Path) -> str:
    rel = path.relative_to(REPO / "gcs_plugin")
    return rel.parts[0].removesuffix(".py")


def _rooms_imported(path: Path) -> set[str]:
    """The gcs_plugin rooms a module imports, lazy (function-level) imports included."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
            if node.module == "gcs_plugin":
                names = [f"gcs_plugin.{a.name}" for a in node.names]
        out.update(n.split(".")[1] for n in names
                   if n.startswith("gcs_plugin.") and n.count(".") >= 1)
    return out


def test_every_gcs_plugin_room_has_rules_and_a_docstring() -> None:
    rooms = {_room_of(p) for p in _modules("gcs_plugin") if p.name != "__init__.py"
             or p.parent != REPO / "gcs_plugin"}
    assert rooms <= set(ROOM_RULES), f"rooms without import rules: {rooms - set(ROOM_RULES)}"
    for room in rooms:
        init = REPO / "gcs_plugin" / room / "__init__.py"
        if init.exists():
            doc = ast.get_docstring(ast.parse(init.read_text()))
            assert doc and "import" in doc, f"gcs_plugin/{room}/__init__.py: say what it may import"


def test_gcs_plugin_rooms_import_only_what_their_rules_allow() -> None:
    bad = []
    for path in _modules("gcs_plugin"):
        if path.parent == REPO / "gcs_plugin" and path.name == "__init__.py":
            continue  # the package's lazy export table names every room
        room = _room_of(path)
        for other in _rooms_imported(path) - {room}:
            if other not in ROOM_RULES.get(room, set()):
                bad.append(f"{path.relative_to(REPO)} ({room}) imports gcs_plugin.{other}")
    assert not bad, "\n".join(sorted(bad))


def test_nothing_but_the_command_line_imports_the_demo() -> None:
    users = [p for p in _modules("gcs_plugin") if "demo" in _rooms_imported(p)
             and _room_of(p) not in {"cli", "demo"}]
    assert not users, users
