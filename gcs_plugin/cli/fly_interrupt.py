"""SIGINT / SIGTERM during `dronepaint fly`: the flight is cancelled once, so its wrap-up brings
the vehicles still in the air down (`gcs_plugin.swarm.end_action`) before the process exits."""

from __future__ import annotations

import asyncio
import sys

from gcs_plugin.errors import GcsError


class FlightInterrupted(GcsError):
    """SIGINT/SIGTERM stopped `fly`; the vehicles in the air got the end action (exit 1)."""


async def interruptible(coro):
    """Run `coro` with SIGTERM and SIGINT cancelling it once: fly_swarm's wrap-up then brings the
    vehicles down (gcs_plugin.swarm.end_action) before the process exits. A second signal is left to
    its default (SIGINT: KeyboardInterrupt, SIGTERM: termination)."""
    import signal

    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    caught: list[str] = []

    def on_signal(sig: signal.Signals) -> None:
        caught.append(sig.name)
        for s in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(s)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print(f"dronepaint fly: {sig.name}: ending the flight (--on-abort)…", file=sys.stderr)
        task.cancel()

    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, on_signal, sig)
    try:
        return await coro
    except asyncio.CancelledError:
        if not caught:
            raise
        task.uncancel()
        raise FlightInterrupted(f"interrupted by {caught[0]}; the vehicles still in the air "
                                f"were given the end action (see fly_summary.json)") from None
    finally:
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(sig)
