"""`dronepaint rtk status SOURCE [--seconds S] [--position LAT,LON,ALT]`: read an RTK correction
source without any vehicle and show what it delivers.

SOURCE as for `fly --rtk`: `ntrip://USER:PASS@HOST:PORT/MOUNT[?version=1|2&gga=auto|on|off]` or
`serial:DEVICE[:BAUD]`. Prints one line a second (frames/s, bytes/s, message types, connection
state, last error) and at the end one JSON line with the totals. `--position` is the GGA
position for casters that want one (default none). Exit 0 when frames came, 1 when none did in
the time (unreachable, refused, silent), 2 on bad input.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import json
import sys
import time

from gcs_plugin.cli.arg_types import float_in
from gcs_plugin.errors import UsageError


def register(subparsers) -> None:
    p = subparsers.add_parser("rtk", help="RTK correction sources: read one and show its stream",
                              description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="rtk_command", required=True, metavar="ACTION")
    s = sub.add_parser("status", help="connect to a source and show what it delivers")
    s.add_argument("source", metavar="SOURCE", help="ntrip://… or serial:DEVICE[:BAUD]")
    s.add_argument("--seconds", type=float_in(0, 86400, unit="s", lo_open=True), default=10.0,
                   metavar="S", help="how long to listen (default 10)")
    s.add_argument("--position", metavar="LAT,LON,ALT", default=None,
                   help="GGA position for casters that ask for one")
    p.set_defaults(func=run)


def _position(text: str | None):
    if text is None:
        return None
    from mission.model import GeoPoint

    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise UsageError(f"--position must be LAT,LON,ALT, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise UsageError(f"--position {text!r}: latitude/longitude out of range")
    return GeoPoint(lat, lon, alt)


async def _listen(src, seconds: float) -> dict:
    types: collections.Counter[int] = collections.Counter()
    n_bytes, t0 = 0, time.monotonic()
    last_line = t0

    async def consume() -> None:
        nonlocal n_bytes, last_line
        async for f in src.frames():
            types[f.msg_type] += 1
            n_bytes += len(f.raw)
            now = time.monotonic()
            if now - last_line >= 1.0:
                last_line = now
                el = now - t0
                st = src.status
                print(f"{el:6.1f} s  {sum(types.values()) / el:5.1f} frames/s  "
                      f"{n_bytes / el:7.0f} B/s  types {dict(sorted(types.items()))}  "
                      f"{'connected' if st.connected else 'down: ' + str(st.last_error)}",
                      flush=True)

    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(seconds):
            await consume()
    return {"source": src.status.source, "seconds": seconds, "frames": sum(types.values()),
            "bytes": n_bytes, "bytes_per_s": round(n_bytes / seconds, 1),
            "message_types": {str(k): v for k, v in sorted(types.items())},
            "status": src.status.to_json()}


def run(args) -> int:
    from gcs_plugin.rtk.sources import open_source
    from gcs_plugin.rtk.spec import parse_rtk_spec

    src = open_source(parse_rtk_spec(args.source), gga_position=_position(args.position))
    out = asyncio.run(_listen(src, args.seconds))
    print(json.dumps(out))
    if not out["frames"]:
        print(f"dronepaint rtk: no RTCM3 frame from {out['source']} in {args.seconds:g} s "
              f"({out['status']['last_error']})", file=sys.stderr)
        return 1
    return 0
