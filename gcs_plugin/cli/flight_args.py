"""Command-line options shared by the commands that fly PX4 vehicles (`fly`, `run`): the vehicles'
MAVLink URLs per network (`parse_networks`, `parse_urls`), RTK corrections and the required GPS
fix (`add_rtk_arguments`, `rtk_session`), and the battery checks before arming
(`add_battery_check_arguments`, `battery_check_options`). Their defaults are
`gcs_plugin.flight_defaults`'.
"""

from __future__ import annotations

import argparse
import re

from gcs_plugin.errors import UsageError
from gcs_plugin.flight_defaults import BATTERY_RESERVE_FRAC, ENDURANCE_S, FIX_WAIT_S, REQUIRE_FIX


def parse_networks(connect: str | None, ports: str | None,
                   networks: list[str] | None = None) -> dict[int, list[str]]:
    """{network: its URLs}: --connect / --ports are network 0, each `--network N=PORTS|URLS`
    (e.g. `1=15540-15689`, `2=udpin://0.0.0.0:16540,udpin://0.0.0.0:16541`) network N. A
    network given twice, or none at all, is a UsageError (exit 2)."""
    out: dict[int, list[str]] = {}
    if connect or ports:
        out[0] = parse_urls(connect, ports)
    for text in networks or ():
        key, sep, value = text.partition("=")
        if not sep or not key.strip().isdigit() or not 0 <= int(key) <= 255:
            raise UsageError(f"--network: expected N=PORTS or N=URL[,URL…] with N in 0..255, "
                             f"got {text!r}")
        net = int(key)
        if net in out:
            raise UsageError(f"--network {net} given twice (--ports / --connect are network 0)")
        value = value.strip()
        out[net] = parse_urls(value, None) if "://" in value else parse_urls(None, value)
    if not out:
        raise UsageError("no vehicles to connect to: give --connect, --ports or --network")
    urls = [u for us in out.values() for u in us]
    dup = sorted({u for u in urls if urls.count(u) > 1})
    if dup:
        raise UsageError(f"{dup[0]} is given for more than one vehicle")
    return dict(sorted(out.items()))


def parse_urls(connect: str | None, ports: str | None) -> list[str]:
    if connect:
        urls = [u.strip() for u in connect.split(",") if u.strip()]
        for u in urls:
            if "://" not in u:
                raise UsageError(f"--connect: {u!r} is not a URL like udpin://0.0.0.0:14540")
        if not urls:
            raise UsageError("--connect: no URL given")
        return urls
    m = re.fullmatch(r"(\d+)(?:-(\d+))?", (ports or "").strip())
    if not m:
        raise UsageError(f"--ports: expected A or A-B (e.g. 14540-14542), got {ports!r}")
    a, b = int(m.group(1)), int(m.group(2) or m.group(1))
    if not (0 < a <= b < 65536):
        raise UsageError(f"--ports: {ports!r} is not an increasing range of UDP ports")
    if b - a >= 256:
        raise UsageError(f"--ports: {b - a + 1} ports is more than this tool flies (256)")
    return [f"udpin://0.0.0.0:{p}" for p in range(a, b + 1)]


def add_rtk_arguments(p: argparse.ArgumentParser) -> None:
    """--rtk / --require-fix / --fix-wait, shared by fly and run (gcs_plugin.rtk)."""
    p.add_argument("--rtk", metavar="SOURCE",
                   help="RTK corrections for every vehicle: ntrip://USER:PASS@HOST:PORT/MOUNT"
                        "[?version=1|2&gga=auto|on|off] or serial:DEVICE[:BAUD] "
                        "(forwarded as GPS_RTCM_DATA while the show flies)")
    p.add_argument("--require-fix", choices=("rtk-fixed", "rtk-float", "3d"),
                   default=REQUIRE_FIX,
                   help="GPS fix every vehicle must report before anything is armed, and keep "
                        "during the show (default rtk-fixed, for outdoor shows); below it: "
                        "exit 2 before the flight, the swarm held during it")
    p.add_argument("--fix-wait", type=float, default=FIX_WAIT_S, metavar="S",
                   help="wait up to S seconds for the required fix while corrections converge "
                        f"(default {FIX_WAIT_S:g})")


def rtk_session(args, links, gga_position, report, every_s: float = 5.0):
    """The RtkSession for --rtk (None without it); `report(line)` every `every_s` seconds."""
    if not getattr(args, "rtk", None):
        return None
    from gcs_plugin.rtk.session import RtkSession
    from gcs_plugin.rtk.spec import parse_rtk_spec

    return RtkSession(parse_rtk_spec(args.rtk), links, gga_position=gga_position,
                      report_every_s=every_s, report=report)


def add_battery_check_arguments(p: argparse.ArgumentParser, what: str) -> None:
    """--endurance-s / --battery-reserve of the fly-time battery checks (`preflight.battery`),
    shared by `dronepaint fly` and `dronepaint run`; `what`: when the check refuses."""
    p.add_argument("--endurance-s", type=float, default=ENDURANCE_S, metavar="S",
                   help=f"flight time of a full battery (default {ENDURANCE_S:g}); {what} "
                        f"(0: no battery check)")
    p.add_argument("--battery-reserve", type=float, default=BATTERY_RESERVE_FRAC, metavar="FRAC",
                   help="fraction of a full battery left at touchdown "
                        f"(default {BATTERY_RESERVE_FRAC:g})")


def battery_check_options(args: argparse.Namespace) -> tuple[float | None, float]:
    """(endurance_s or None = no check, reserve fraction) from the flags; UsageError if bad."""
    if not (0.0 <= args.endurance_s < float("inf")):
        raise UsageError(f"--endurance-s must be >= 0 s (0: no battery check), got "
                         f"{args.endurance_s}")
    if not 0.0 <= args.battery_reserve < 1.0:
        raise UsageError(f"--battery-reserve must be a fraction in [0, 1), got "
                         f"{args.battery_reserve}")
    return (args.endurance_s if args.endurance_s > 0 else None), args.battery_reserve
