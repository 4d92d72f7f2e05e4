"""Flying a drawing on a Crazyflie: the part of `CrazyflieLink` (`CrazyflieTrajectories`, a
mixin) that uploads and runs a `mission.crazyflie_trajectory.CrazyflieTrajectoryPlan`.

`upload_trajectory(plan)` writes the first two chunks of the plan into the two halves of the
4 KB trajectory memory (15 poly4d pieces each) and defines them as trajectories 1 and 2.
`start_mission(at_unix_s)` then starts chunk 0 at that time (or `mark_started(at_unix_s)` when a
broadcast already started it, see `CrazyflieBroadcaster`), starts every later chunk when the
previous one ends (uploading chunk k+1 into the half chunk k-1 used, while chunk k flies), and
drives the LED ring from the plan's light events: colour on (`ring.solidRed/Green/Blue`, then
`ring.effect` = 7 solid) while drawing, `ring.effect` = 0 between strokes. `light_lead_s` sends
each change that much earlier to cover the parameter write latency.

Uses the link's `_require`, `_clock`, `name`, `_mode`, `progress_hub`, `_set_light` and its plan
state (`_plan`, `_uploaded`, `_runner`, `_generation`, `_mem_waiters`).
"""

from __future__ import annotations

import asyncio

from cflib.crazyflie.mem import MemoryElement
from cflib.crazyflie.mem.trajectory_memory import Poly4D

from gcs_plugin.errors import CommandDenied, LinkError, LinkTimeout
from gcs_plugin.links.base import MissionProgress
from mission.crazyflie_trajectory import (
    DEFAULT_PIECES_PER_CHUNK,
    POLY4D_BYTES,
    CrazyflieTrajectoryPlan,
    PolyTrajectory,
    plan_crazyflie_trajectory,
)
from mission.model import Trajectory


class CrazyflieTrajectories:
    """`CrazyflieLink`'s trajectories (a mixin): upload, start at an instant, follow to the end."""

    async def upload_trajectory(
        self, plan: CrazyflieTrajectoryPlan, timeout_s: float = 30.0
    ) -> None:
        """Upload chunks 0 and 1 into the memory halves and define them (ids 1 and 2)."""
        self._require("upload_trajectory")
        if any(len(c.pieces) > DEFAULT_PIECES_PER_CHUNK for c in plan.chunks):
            why = f"chunks must hold ≤ {DEFAULT_PIECES_PER_CHUNK} pieces"
            raise CommandDenied(self.name, "upload_trajectory", why)
        self._cancel_runner()
        self._plan = plan
        self._uploaded = {}
        for k in range(min(2, len(plan.chunks))):
            await self._upload_chunk(k, timeout_s)

    async def _upload_chunk(self, k: int, timeout_s: float) -> None:
        cf = self._require("upload_trajectory")
        assert self._plan is not None
        chunk: PolyTrajectory = self._plan.chunks[k]
        mems = cf.mem.get_mems(MemoryElement.TYPE_TRAJ)
        if not mems:
            raise CommandDenied(self.name, "upload_trajectory", "no trajectory memory")
        mem = mems[0]
        half = k % 2
        offset = half * DEFAULT_PIECES_PER_CHUNK * POLY4D_BYTES
        data = b"".join(
            Poly4D(p.duration_s, *(Poly4D.Poly([float(v) for v in row]) for row in p.coeffs)).pack()
            for p in chunk.pieces
        )
        fut: asyncio.Future = asyncio.get_running_loop().create_future()
        self._mem_waiters[offset] = fut
        # Not TrajectoryMemory.write_data: its done-callback is cleared *after* it is called, so a
        # next write started from that callback loses its own callback (a race, still in 0.1.34).
        cf.mem.write(mem, offset, data, flush_queue=True)
        try:
            ok = await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, f"upload_trajectory chunk {k}", timeout_s) from None
        finally:
            self._mem_waiters.pop(offset, None)
        if not ok:
            raise LinkError(self.name, f"upload_trajectory chunk {k}", "memory write failed")
        cf.high_level_commander.define_trajectory(1 + half, offset, len(chunk.pieces))
        self._uploaded[k] = half

    async def start_mission(self, at_unix_s: float | None = None, timeout_s: float = 10.0) -> None:
        """Start the uploaded trajectory at `at_unix_s` (now if None) and follow it to its end."""
        self._start(at_unix_s, send_first=True)

    def mark_started(self, at_unix_s: float) -> None:
        """Chunk 0 was started by a broadcast at `at_unix_s`: run the rest (chunks, light)."""
        self._start(at_unix_s, send_first=False)

    def _start(self, at_unix_s: float | None, send_first: bool) -> None:
        self._require("start_mission")
        if self._plan is None or 0 not in self._uploaded:
            raise CommandDenied(self.name, "start_mission", "no trajectory uploaded")
        self._cancel_runner()
        t0 = self._clock() if at_unix_s is None else at_unix_s
        gen = self._generation
        self._runner = asyncio.get_running_loop().create_task(self._run_plan(t0, send_first, gen))

    async def wait_finished(self, timeout_s: float) -> None:
        if self._runner is None:
            return
        try:
            await asyncio.wait_for(asyncio.shield(self._runner), timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "trajectory", timeout_s) from None

    def _cancel_runner(self) -> None:
        # The generation guards every command of a cancelled runner too: Python 3.11's wait_for
        # can swallow a cancellation that coincides with its future completing.
        self._generation += 1
        if self._runner is not None and not self._runner.done():
            self._runner.cancel()
        self._runner = None

    async def _sleep_until(self, t_unix_s: float) -> None:
        delay = t_unix_s - self._clock()
        if delay > 0:
            await asyncio.sleep(delay)

    async def _run_plan(self, t0_unix_s: float, send_first: bool, gen: int) -> None:
        plan = self._plan
        assert plan is not None
        lights = asyncio.get_running_loop().create_task(self._run_lights(plan, t0_unix_s, gen))
        try:
            done_pieces = 0
            for k, chunk in enumerate(plan.chunks):
                await self._sleep_until(t0_unix_s + chunk.t0_s - plan.t0_s)
                if gen != self._generation:
                    return
                if k > 0 or send_first:
                    if k not in self._uploaded:
                        raise LinkError(self.name, "trajectory", f"chunk {k} not uploaded in time")
                    cf = self._require("trajectory")
                    cf.high_level_commander.start_trajectory(1 + self._uploaded[k], 1.0, False,
                                                             group_mask=0)  # fmt: skip
                self._mode = "TRAJECTORY"
                progress = MissionProgress(self._clock(), done_pieces, plan.n_pieces)
                self.progress_hub.publish(progress)
                done_pieces += len(chunk.pieces)
                if k + 1 < len(plan.chunks) and k + 1 not in self._uploaded:
                    self._uploaded.pop(k - 1, None)
                    await self._upload_chunk(k + 1, max(chunk.duration_s - 0.1, 0.5))
            await self._sleep_until(t0_unix_s + plan.duration_s)
            self.progress_hub.publish(MissionProgress(self._clock(), plan.n_pieces, plan.n_pieces))
            self._mode = "HOVER"
            await lights
        finally:
            lights.cancel()

    async def _run_lights(self, plan: CrazyflieTrajectoryPlan, t0_unix_s: float, gen: int) -> None:
        for ev in plan.light_events:
            await self._sleep_until(t0_unix_s + ev.t_s - plan.t0_s - self.light_lead_s)
            if gen != self._generation:
                return
            await self._set_light(ev.color_rgb)

    async def fly_trajectory(self, trajectory: Trajectory, timeout_s: float = 30.0) -> None:
        """Fit, upload and start `trajectory` now (the drone should hover at its start)."""
        plan = plan_crazyflie_trajectory(trajectory, vehicle=self.name)
        await self.upload_trajectory(plan, timeout_s)
        await self.start_mission()
