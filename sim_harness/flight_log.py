"""Per-vehicle flight log: one CSV row per sample of the vehicle's true state.

Columns (header line first)::

    t_s, lat_deg, lon_deg, alt_amsl_m, alt_rel_home_m, east_m, north_m, up_m,
    vel_east_m_s, vel_north_m_s, vel_up_m_s, mode, armed, light_on, light_pwm, outputs_us,
    est_east_m, est_north_m, est_up_m

`t_s` is vehicle time since the fleet started; position, altitude and velocity are the true
state (what an observer sees; with `--noise` the vehicle flies on its estimate, which PX4 would
report in telemetry: `est_*` are its ENU metres); ENU is metres from the vehicle's own home
(PX4 reports NED: the log uses the project's ENU convention); `mode` is the PX4Mode name
(e.g. AUTO_MISSION); `armed` and `light_on` are 0/1. The light is what the vehicle puts out, as
PX4 would: `light_pwm` is "output:µs" pairs joined by "|" of the light outputs (PWM_MAIN_FUNCn
301..306, "Peripheral via Actuator Set", or a servo an accepting vehicle drives), `light_on` 1
when one of them reads above 1500 µs; `outputs_us` the 16 MAIN outputs (SERVO_OUTPUT_RAW
servo1..16, 0 = disabled) joined by "|". Rows are buffered and written in blocks; `close()`
flushes the rest (the fleet calls it on shutdown, also after SIGINT/SIGTERM).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, TextIO

__all__ = ["COLUMNS", "FlightLog", "read_flight_log"]

COLUMNS = (
    "t_s", "lat_deg", "lon_deg", "alt_amsl_m", "alt_rel_home_m", "east_m", "north_m", "up_m",
    "vel_east_m_s", "vel_north_m_s", "vel_up_m_s", "mode", "armed", "light_on", "light_pwm",
    "outputs_us", "est_east_m", "est_north_m", "est_up_m",
)


class FlightLog:
    """Samples an autopilot's state every `period_s` of vehicle time into `path` (CSV)."""

    def __init__(self, path: Path, period_s: float = 0.05, flush_rows: int = 200) -> None:
        self.path = Path(path)
        self.period_s = period_s
        self._flush_rows = flush_rows
        self._rows: list[list[Any]] = []
        self._next_t_s = 0.0
        self._last_t_s: float | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: TextIO | None = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._fh)
        self._writer.writerow(COLUMNS)
        self.rows_written = 0

    def sample(self, ap: Any, force: bool = False) -> None:
        """Record `ap` (an Autopilot) if a sample is due at its time (or `force`: the final
        state at shutdown, unless that very time is already logged)."""
        t = ap.t_s
        if self._fh is None or (t + 1e-9 < self._next_t_s and not force):
            return
        if force and self._last_t_s is not None and abs(t - self._last_t_s) < 1e-9:
            return
        self._last_t_s = t
        self._next_t_s = t + self.period_s
        n, e, d = (float(v) for v in ap.true_pos_ned_m)
        en, ee, ed = (float(v) for v in ap.pos_ned_m)
        lat, lon, alt = ap.true_geodetic
        vn, ve, vd = (float(v) for v in ap.vel_ned_m_s)
        lights = ap.light_pwm
        pwm = "|".join(f"{k}:{v}" for k, v in sorted(lights.items()))
        on = any(v > 1500 for v in lights.values())
        self._rows.append([
            f"{t:.4f}", f"{lat:.8f}", f"{lon:.8f}", f"{alt:.3f}",
            f"{-d:.3f}", f"{e:.3f}", f"{n:.3f}", f"{-d:.3f}", f"{ve:.3f}",
            f"{vn:.3f}", f"{-vd:.3f}", ap.mode.name, int(bool(ap.armed)), int(on), pwm,
            "|".join(str(v) for v in ap.outputs_us), f"{ee:.3f}", f"{en:.3f}", f"{-ed:.3f}",
        ])
        if len(self._rows) >= self._flush_rows:
            self.flush()

    def flush(self) -> None:
        if self._fh is None:
            return
        self._writer.writerows(self._rows)
        self.rows_written += len(self._rows)
        self._rows.clear()
        self._fh.flush()

    def close(self) -> None:
        if self._fh is None:
            return
        self.flush()
        self._fh.close()
        self._fh = None


def read_flight_log(path: Path) -> list[dict[str, str]]:
    """The rows of a flight log as dicts keyed by COLUMNS (values as text)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
