"""One vehicle's telemetry into the console model: position, flight mode, armed, light, battery
and mission progress, pushed as a `VehicleView` on every change."""

from __future__ import annotations

import asyncio

from gcs_plugin.links.base import VehicleLink
from gcs_plugin.operator.console.model import ConsoleModel, VehicleView


async def feed_console(link: VehicleLink, model: ConsoleModel) -> None:
    """Follow `link`'s telemetry streams into `model` until cancelled."""
    state: dict = {"pos": None, "mode": "", "armed": False, "bat": None, "light": False,
                   "prog": None}

    def push() -> None:
        model.set_vehicle(VehicleView(link.name, state["pos"], state["mode"], state["armed"],
                                      state["bat"], state["light"], state["prog"]))

    async def positions() -> None:
        async for p in link.positions():
            if p.pos_enu_m is not None:
                state["pos"] = tuple(float(v) for v in p.pos_enu_m)
                push()

    async def statuses() -> None:
        async for s in link.statuses():
            state.update(mode=s.flight_mode, armed=s.armed, light=s.light_on)
            push()

    async def batteries() -> None:
        async for b in link.batteries():
            state["bat"] = b.remaining_frac
            push()

    async def progress() -> None:
        async for m in link.mission_progress():
            state["prog"] = (m.current, m.total)
            push()

    async with asyncio.TaskGroup() as tg:
        for f in (positions, statuses, batteries, progress):
            tg.create_task(f())
