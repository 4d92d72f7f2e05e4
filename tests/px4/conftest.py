"""The px4 tier: real PX4 SITL (../shared/px4_sitl) started through the shared launcher.

The tier is part of the default run and never skips: without the shared PX4 package, or with its
fixed ports held by another program, every test of the tier fails with a message saying why.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from tests.px4.helpers import Rig
from tests.px4.px4_sitl import Px4Sitl, Px4SitlError, require_shared_px4


@pytest.fixture(scope="module")
def px4_sitl(tmp_path_factory) -> Iterator[Callable[..., Px4Sitl]]:
    """start(n, **Px4Sitl options) -> a running Px4Sitl; one at a time per machine (PX4's fixed
    ports), so starting a new one stops the module's previous one. All are stopped (SIGTERM) at
    the end of the module, also after a failed test."""
    try:
        require_shared_px4()
    except Px4SitlError as exc:
        pytest.fail(str(exc), pytrace=False)
    started: list[Px4Sitl] = []

    def start(n: int, **kw) -> Px4Sitl:
        for s in started:
            s.stop()
        sitl = Px4Sitl(n, tmp_path_factory.mktemp("px4_sitl"), **kw)
        started.append(sitl)
        try:
            sitl.start()
        except Px4SitlError as exc:
            pytest.fail(str(exc), pytrace=False)
        return sitl

    yield start
    for s in started:
        s.stop()


@pytest.fixture(scope="module")
def px4_rig(px4_sitl) -> Iterator[Rig]:
    """The module's PX4 instances with their observers (ground truth + GCS-link peer)."""
    rig = Rig(px4_sitl)
    yield rig
    rig.close()
