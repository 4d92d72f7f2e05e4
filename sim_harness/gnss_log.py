"""What a simulated vehicle's GNSS receiver got and did, for tests and the operator:

- `DIR/vehicle_<id>.rtcm`: every byte the vehicle reassembled from GPS_RTCM_DATA, in order
  (compare it with what the caster served);
- `DIR/vehicle_<id>.rtcm.csv`: one row per good RTCM3 frame: `unix_s` (wall clock at arrival,
  for the caster-to-vehicle latency), `t_s` (vehicle time), `msg` (message number), `bytes`;
- `DIR/vehicle_<id>.gnss.csv`: one row per `period_s` of vehicle time: `t_s, fix_type,
  err_north_m, err_east_m, err_down_m` (the receiver's position error added to the truth),
  `corrections_age_s`, `rtcm_bytes, frames, crc_errors`.
Rows are buffered and flushed every `flush_s` of vehicle time and on `close()`.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from sim_harness.gnss import GnssReceiver

__all__ = ["GnssLog"]


class GnssLog:
    """Logs one receiver (module docstring); `sample(t_s)` after each step."""

    def __init__(self, log_dir: Path, system_id: int, gnss: GnssReceiver, *,
                 unix_time_s: Callable[[], float], period_s: float = 0.5,
                 flush_s: float = 1.0) -> None:
        d = Path(log_dir)
        d.mkdir(parents=True, exist_ok=True)
        self.gnss, self._unix, self.period_s, self.flush_s = gnss, unix_time_s, period_s, flush_s
        self._raw = (d / f"vehicle_{system_id}.rtcm").open("wb")
        self._frames_fh: TextIO = (d / f"vehicle_{system_id}.rtcm.csv").open(
            "w", newline="", encoding="utf-8")
        self._state_fh: TextIO = (d / f"vehicle_{system_id}.gnss.csv").open(
            "w", newline="", encoding="utf-8")
        self._frames = csv.writer(self._frames_fh)
        self._state = csv.writer(self._state_fh)
        self._frames.writerow(("unix_s", "t_s", "msg", "bytes"))
        self._state.writerow(("t_s", "fix_type", "err_north_m", "err_east_m", "err_down_m",
                              "corrections_age_s", "rtcm_bytes", "frames", "crc_errors"))
        self._written = 0
        self._t_s = 0.0
        self._next_s = 0.0
        self._next_flush_s = flush_s
        gnss.on_frame = self._on_frame

    def _on_frame(self, number: int, frame: bytes) -> None:
        self._frames.writerow((f"{self._unix():.6f}", f"{self._t_s:.3f}", number, len(frame)))

    def sample(self, t_s: float) -> None:
        self._t_s = t_s
        g = self.gnss
        if len(g.received) > self._written:
            self._raw.write(bytes(g.received[self._written:]))
            self._written = len(g.received)
        if t_s + 1e-9 >= self._next_s:
            self._next_s = t_s + self.period_s
            age = g.corrections_age_s()
            n, e, dn = g.error_ned_m
            self._state.writerow((f"{t_s:.3f}", g.fix_type, f"{n:.4f}", f"{e:.4f}", f"{dn:.4f}",
                                  f"{age:.2f}" if math.isfinite(age) else "",
                                  len(g.received), g.splitter.frames, g.splitter.crc_errors))
        if t_s >= self._next_flush_s:
            self._next_flush_s = t_s + self.flush_s
            self.flush()

    def flush(self) -> None:
        for fh in (self._raw, self._frames_fh, self._state_fh):
            fh.flush()

    def close(self) -> None:
        self.sample(self._t_s)
        self.flush()
        for fh in (self._raw, self._frames_fh, self._state_fh):
            fh.close()
