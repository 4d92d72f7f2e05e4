"""The px4 tier's launcher wrapper itself: a missing PX4 package fails the tier (never skips),
a held fixed port is named."""

from __future__ import annotations

import os
import socket
import subprocess
import sys

import pytest

from tests.px4.px4_sitl import REPO, Px4SitlError, check_free, launch_folder

pytestmark = pytest.mark.px4


def test_missing_px4_package_fails_the_tier_with_a_clear_message(tmp_path):
    env = dict(os.environ, DRONEPAINT_PX4_SITL=str(tmp_path / "no_px4_here"))
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        # a test without an xfail mark: an xfail would also swallow the error
                        "tests/px4/test_px4_swarm.py::test_px4_away_from_plan_homes_is_refused"],
                       cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 1, r.stdout[-2000:]
    assert "real PX4 SITL missing" in r.stdout and str(tmp_path / "no_px4_here") in r.stdout
    assert "skipped" not in r.stdout.lower() and "1 error" in r.stdout, r.stdout[-2000:]


def test_a_held_fixed_port_is_named():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("0.0.0.0", 19419))  # PX4 instance 9's ground-truth port
        except OSError:
            pytest.fail("UDP 19419 is already taken on this machine (a PX4 instance 9 running?)")
        with pytest.raises(Px4SitlError, match=r"PX4|port"):
            check_free(9)


def test_launch_folder_links_every_module_to_the_shared_binary(tmp_path):
    pkg = launch_folder(tmp_path / "pkg")
    param = pkg / "bin" / "px4-param"
    assert param.is_symlink() and os.readlink(param) == "px4"
    assert (pkg / "bin" / "px4").resolve().is_file() and (pkg / "run.sh").resolve().is_file()
    assert os.access(param, os.X_OK)
