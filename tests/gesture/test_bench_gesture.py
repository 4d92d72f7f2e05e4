"""bench/bench_gesture.py exits 1 when a speed target is missed, 0 when both are met."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "bench_gesture.py"


def _run(*extra: str) -> tuple[int, dict, str]:
    r = subprocess.run([sys.executable, str(BENCH), "--frames-per-photo", "2", "--iters", "50",
                        *extra], capture_output=True, text=True, timeout=600)
    return r.returncode, json.loads(r.stdout.strip().splitlines()[-1]), r.stdout


@pytest.mark.parametrize("extra, code", [
    (("--min-fps", "1e9"), 1),                                     # FPS target missed
    (("--min-fps", "0.01", "--max-classifier-p99-ms", "1e-6"), 1),  # p99 target missed
    (("--min-fps", "0.01", "--max-classifier-p99-ms", "1e6"), 0),   # both met
])
def test_bench_exit_code_follows_the_targets(extra, code):
    rc, res, out = _run(*extra)
    assert rc == code, out
    assert res["meets_target"] is (code == 0)
    assert res["video"]["frames"] == 20 and res["classifier_p99_ms"] > 0
    assert ("MISSED" in out) is (code == 1)
