"""README's data-flow diagram names the module that owns each stage: every path it names exists,
so every stage is one hop from the README (issue 19)."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _diagram() -> list[str]:
    text = (REPO / "README.md").read_text()
    block = text.split("camera / video / recording", 1)[1].split("```", 1)[0]
    return [ln for ln in block.splitlines() if ln.strip().startswith("→")]


def test_every_stage_names_an_existing_module() -> None:
    stages = _diagram()
    assert len(stages) >= 17, f"data-flow diagram has {len(stages)} stages"
    missing = []
    for line in stages[:-1]:  # the last stage is the vehicles themselves
        paths = re.findall(r"\b((?:gesture|mission|gcs_plugin|sim_harness)/[\w/]*(?:\.py|/))", line)
        assert paths, f"stage without a module path: {line.strip()}"
        missing += [p for p in paths if not (REPO / p).exists()]
    assert not missing, f"README data flow names modules that do not exist: {missing}"
