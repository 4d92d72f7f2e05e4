"""What one live painting was: the plan's summary and base trajectory, and per vehicle what it
was sent and when it flew it (`SwarmExecutor.paintings`; the demo's and replay's reports read
them)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.model import Trajectory
from mission.setpoints import SetpointSchedule


@dataclass
class VehicleFlight:
    """One vehicle's part of one painting: what it was sent and when it flew it."""

    name: str
    trajectory: Trajectory              # the deconflicted plan (ENU, from plan_swarm)
    schedule: SetpointSchedule | None   # what was streamed, incl. the lead-in (offboard only)
    lead_in_s: float                    # schedule time at which `trajectory` begins
    started_unix_s: float | None = None
    finished_unix_s: float | None = None
    error: str = ""

    def light_runs(self) -> list[tuple[float, float, np.ndarray]]:
        """Painted runs of the streamed schedule: (t0 unix, t1 unix, positions (M, 3) ENU).

        Offboard only: in mission mode PX4 sets its own timing, so there is no schedule."""
        if self.started_unix_s is None or self.schedule is None:
            return []
        lo = np.asarray(self.schedule.light_on, dtype=bool)
        t = self.schedule.t_s - self.schedule.t_s[0]
        runs, i = [], 0
        while i < len(lo):
            if not lo[i]:
                i += 1
                continue
            j = i
            while j + 1 < len(lo) and lo[j + 1]:
                j += 1
            if j > i:
                runs.append((self.started_unix_s + float(t[i]), self.started_unix_s + float(t[j]),
                             self.schedule.pos_enu_m[i:j + 1]))
            i = j + 1
        return runs


@dataclass
class PaintingRecord:
    drawing_strokes: int
    formation: str
    summary: dict
    base_trajectory: Trajectory          # the drawing's single, undisturbed trajectory
    vehicles: dict[str, VehicleFlight]
    ok: bool = False
