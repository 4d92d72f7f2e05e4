"""Each package's public surface: `__all__` is sorted, free of duplicates, and every name in it
resolves (httpx-style exported-members test)."""

from __future__ import annotations

import importlib

import pytest


def isort_key(name: str) -> tuple[int, str]:
    """ruff's RUF022 order: CONSTANTS, then Classes, then functions."""
    kind = 0 if name.isupper() else 1 if name[:1].isupper() else 2
    return kind, name


@pytest.mark.parametrize("package", ["gesture", "mission", "gcs_plugin", "sim_harness"])
def test_all_is_sorted_and_resolves(package: str) -> None:
    module = importlib.import_module(package)
    names = list(module.__all__)
    assert names == sorted(names, key=isort_key), f"{package}.__all__ is not sorted"
    assert len(names) == len(set(names)), f"{package}.__all__ has duplicates"
    missing = [n for n in names if getattr(module, n, None) is None]
    assert not missing, f"{package} exports missing names: {missing}"


def test_unknown_lazy_attribute_is_an_attribute_error() -> None:
    sim = importlib.import_module("sim_harness")
    with pytest.raises(AttributeError, match="no_such_thing"):
        _ = sim.no_such_thing
