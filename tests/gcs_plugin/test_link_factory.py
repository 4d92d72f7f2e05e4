"""Every command that flies PX4 vehicles makes its links in one place (`links.px4.px4_links`,
issue 17): MAVSDK per vehicle up to 12 vehicles, pymavlink beyond; checked on the source (no
other module constructs a link) and on what the factory returns."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from gcs_plugin.links.mavlink_link import MavlinkLink
from gcs_plugin.links.px4 import PER_VEHICLE_LIMIT, PX4Link, link_kind, px4_links
from tests.gcs_plugin.sim_helpers import async_test

REPO = Path(__file__).resolve().parents[2]
LINK_CLASSES = {"PX4Link", "MavlinkLink"}


def _constructions(path: Path) -> list[int]:
    tree = ast.parse(path.read_text())
    return [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call) and (
        (isinstance(n.func, ast.Name) and n.func.id in LINK_CLASSES)
        or (isinstance(n.func, ast.Attribute) and n.func.attr in LINK_CLASSES))]


def test_no_command_constructs_a_px4_link_itself():
    outside = {f"{p.relative_to(REPO)}:{line}" for p in (REPO / "gcs_plugin").rglob("*.py")
               if p.parent.name != "links" for line in _constructions(p)}
    assert not outside, outside
    for cmd in ("cli/fly_cmd.py", "cli/run_cmd.py", "cli/replay_cmd.py", "demo/show.py"):
        assert "px4_links" in (REPO / "gcs_plugin" / cmd).read_text(), cmd


def test_auto_is_mavsdk_per_vehicle_up_to_the_limit_then_pymavlink():
    assert link_kind("auto", PER_VEHICLE_LIMIT) == "per_vehicle"
    assert link_kind("auto", PER_VEHICLE_LIMIT + 1) == "pymavlink"
    assert link_kind("pooled", 3) == "pooled"
    with pytest.raises(ValueError, match="mavsdk must be one of"):
        link_kind("threads", 3)


@async_test
async def test_links_are_named_by_network_and_share_one_network_object():
    urls = [f"udpin://127.0.0.1:{47100 + i}" for i in range(PER_VEHICLE_LIMIT + 1)]
    links, net = px4_links(urls, list(range(1, len(urls) + 1)), network=2)
    try:
        assert all(isinstance(link, MavlinkLink) for link in links)
        assert links[0].name == "px4:net2:1" and links[0].network == 2
        assert net is not None and net.members == set(links)
    finally:
        for link in links:
            await link.close()
    assert not net.members and not net.ports   # closed with its last link
    few, pool = px4_links(urls[:2], [3, 4], network=1)
    assert pool is None and all(isinstance(link, PX4Link) for link in few)
    assert [link.name for link in few] == ["px4:net1:3", "px4:net1:4"]
    assert [link.name for link in px4_links(urls[:1], [5])[0]] == ["px4:5"]
