"""The end of every `fly_swarm`, whatever ended it (the normal end, failed or dropped vehicles,
an exception, a cancellation): the end action for the vehicles this run armed that are still in
the air (`swarm.end_action`), the parameters restored (and their saved file removed), the
records, the summary writer and the links closed, the final summary written. A failed step is
recorded in the summary's `cleanup_errors`, never skips the next one."""

from __future__ import annotations

import asyncio
import contextlib

from gcs_plugin.errors import DRONEPAINT_ERRORS, LinkError
from gcs_plugin.swarm.end_action import EndAction, secure_airborne
from gcs_plugin.swarm.execution import restore_params
from gcs_plugin.swarm.fly_run import FlyRun, FlyVehicle


async def wrap_up(run: FlyRun, writer: asyncio.Task | None) -> None:
    """Every exit path: end action for the vehicles still in the air, parameters restored,
    records closed, links closed, the final summary. A failed step is recorded, never skips
    the next one."""
    vs, opts = run.vs, run.opts
    mine = [v.link for v in vs.values() if v.armed_by_us]
    clean = run.aborted is None
    action = EndAction.LAND if (opts.land_at_end and clean) else opts.on_abort
    if mine:
        ends = await secure_airborne(mine, action, hold_s=opts.abort_hold_s,
                                     immediate=opts.land_at_end and clean,
                                     wait_s=opts.land_wait_s, clock=run.clock)
        for name, rep in ends.items():
            vs[name].end = rep
    for v in vs.values():
        if v.params_restored is False:
            await _restore(v, run)
    for t in run.rec_tasks:
        t.cancel()
    for t in run.rec_tasks:
        with contextlib.suppress(asyncio.CancelledError, *DRONEPAINT_ERRORS):
            await t
    if writer is not None:
        writer.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await writer
    try:
        await run.swarm.close_all()
    except DRONEPAINT_ERRORS as exc:
        run.cleanup_errors.append(f"close: {exc}")
    run.write_summary(complete=True)


async def _restore(v: FlyVehicle, run: FlyRun) -> None:
    """The vehicle's own parameter values back; its saved file removed once they are."""
    from gcs_plugin.preflight.param_store import forget_saved

    try:
        await restore_params(v.link, v.previous_params)
    except LinkError as exc:
        run.cleanup_errors.append(f"restore parameters of {v.link.name}: {exc}"
                                  + (f" (saved in {v.params_file})" if v.params_file else ""))
        return
    v.params_restored = True
    if v.params_file is not None:
        forget_saved(v.params_file)
