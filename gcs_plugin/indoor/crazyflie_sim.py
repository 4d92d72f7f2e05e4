"""`dronepaint sim --crazyflies N [--base-port P] [--cf-host ADDR]`: simulated Crazyflies on UDP.

Crazyflie i (0-based) listens on ADDR:P+i (URI `udp://ADDR:P+i`; ADDR default 127.0.0.1, P
default 19850 as CrazySim; the PX4 default 14540 of `--base-port` is replaced by 19850), so stock
cflib's scan (`cflib.crtp.scan_interfaces()`, ports 19850…19859 of $SCAN_ADDRESS) lists the first
ten. The broadcast socket is on P-1 (`--cf-broadcast udp://ADDR:P-1` for `dronepaint fly`): outside
the scanned range, never answering. They start on the floor 0.5 m apart along x. SIGINT / SIGTERM
or `--duration` seconds stop them. Prints one line on start and one on stop to stderr.
"""

from __future__ import annotations

import signal
import sys
import threading

from gcs_plugin.errors import UsageError

DEFAULT_CF_BASE_PORT = 19850
PX4_DEFAULT_BASE_PORT = 14540


def run_crazyflie_sim(args) -> int:
    from sim_harness.crazyflie.server import CrazyflieSimServer
    from sim_harness.errors import SimConfigError

    n = int(args.crazyflies)
    base = args.base_port if args.base_port != PX4_DEFAULT_BASE_PORT else DEFAULT_CF_BASE_PORT
    if n < 1 or n > 64:
        raise UsageError(f"--crazyflies must be 1..64, got {n}")
    if base < 2 or base + n - 1 > 65535:
        raise UsageError(f"--base-port {base} with {n} Crazyflies leaves 2..65535")
    duration = getattr(args, "duration", None)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        srv = CrazyflieSimServer([base + i for i in range(n)], broadcast_port=base - 1,
                                 host=getattr(args, "cf_host", "127.0.0.1"),
                                 seed=getattr(args, "seed", 0))  # fmt: skip
        try:
            srv.start()
        except SimConfigError as exc:
            raise UsageError(str(exc)) from exc
        try:
            print(f"dronepaint sim: {n} Crazyflie(s) at {', '.join(srv.uris)}; broadcast "
                  f"{srv.broadcast_uri}", file=sys.stderr, flush=True)  # fmt: skip
            stop.wait(timeout=duration)
        finally:
            srv.close()
        print(f"dronepaint sim: stopped at t={srv.vehicles[0].t_s:.1f} s", file=sys.stderr)
        return 1 if srv.error is not None else 0
    finally:
        for s, h in old.items():
            signal.signal(s, h)
