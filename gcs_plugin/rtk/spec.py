"""Where RTK corrections come from: the `--rtk` option parsed into a source description.

    ntrip://USER:PASS@HOST:PORT/MOUNT[?version=1|2&gga=auto|on|off&gga_s=S]
    serial:DEVICE[:BAUD]                      e.g. serial:/dev/ttyACM0:115200 (default 115200)

NTRIP: version 2 by default (HTTP/1.1, `Ntrip-Version: Ntrip/2.0`), 1 for old casters.
`gga=auto` (default) sends the NMEA GGA position only when the caster's source table marks the
mountpoint as wanting it (STR field "nmea" = 1, e.g. a network/VRS mountpoint), `on` always,
`off` never; every `gga_s` seconds (default 10). Credentials may be percent-encoded.
"""

from __future__ import annotations

from dataclasses import dataclass
from urllib.parse import parse_qs, unquote, urlsplit

from gcs_plugin.errors import UsageError

__all__ = ["NtripSpec", "SerialSpec", "parse_rtk_spec"]


@dataclass(frozen=True)
class NtripSpec:
    host: str
    port: int
    mountpoint: str
    user: str
    password: str
    version: str = "2.0"            # "1.0" | "2.0"
    gga: str = "auto"               # "auto" | "on" | "off"
    gga_interval_s: int = 10

    def describe(self) -> str:
        """For messages and summaries (never the password)."""
        return f"ntrip://{self.user}@{self.host}:{self.port}/{self.mountpoint}"


@dataclass(frozen=True)
class SerialSpec:
    device: str
    baud: int = 115200

    def describe(self) -> str:
        return f"serial:{self.device}:{self.baud}"


def _ntrip(text: str) -> NtripSpec:
    u = urlsplit(text)
    try:
        port = u.port
    except ValueError:
        port = -1
    port = 2101 if port is None else port
    if not 1 < port < 65535:   # what pygnssutils' client takes (it refuses 1 and 65535)
        raise UsageError(f"--rtk {text!r}: the port must be 2..65534")
    mount = u.path.lstrip("/")
    if not u.hostname or not mount or "/" in mount:
        raise UsageError(f"--rtk {text!r}: expected ntrip://USER:PASS@HOST:PORT/MOUNTPOINT")
    q = {k: v[-1] for k, v in parse_qs(u.query).items()}
    unknown = set(q) - {"version", "gga", "gga_s"}
    if unknown:
        raise UsageError(f"--rtk {text!r}: unknown option(s) {sorted(unknown)} "
                         f"(known: version, gga, gga_s)")
    version = {"1": "1.0", "1.0": "1.0", "2": "2.0", "2.0": "2.0"}.get(q.get("version", "2"))
    if version is None:
        raise UsageError(f"--rtk {text!r}: version must be 1 or 2")
    gga = q.get("gga", "auto")
    if gga not in ("auto", "on", "off"):
        raise UsageError(f"--rtk {text!r}: gga must be auto, on or off")
    gga_s = q.get("gga_s", "10")
    if not gga_s.isdigit() or not 1 <= int(gga_s) <= 600:
        raise UsageError(f"--rtk {text!r}: gga_s must be 1..600 seconds")
    return NtripSpec(u.hostname, port, mount, unquote(u.username or "anon"),
                     unquote(u.password or ""), version, gga, int(gga_s))


def _serial(text: str) -> SerialSpec:
    body = text[len("serial:"):]
    device, sep, baud = body.rpartition(":")
    if not sep or not baud.isdigit():
        device, baud = body, "115200"
    if not device:
        raise UsageError(f"--rtk {text!r}: expected serial:DEVICE[:BAUD]")
    b = int(baud)
    if not 1200 <= b <= 4_000_000:
        raise UsageError(f"--rtk {text!r}: baud {b} is not 1200..4000000")
    return SerialSpec(device, b)


def parse_rtk_spec(text: str) -> NtripSpec | SerialSpec:
    """`--rtk` text → a source description; UsageError (exit 2) saying what is wrong."""
    t = text.strip()
    if t.startswith("ntrip://"):
        return _ntrip(t)
    if t.startswith("serial:"):
        return _serial(t)
    raise UsageError(f"--rtk {text!r}: expected ntrip://USER:PASS@HOST:PORT/MOUNT or "
                     f"serial:DEVICE[:BAUD]")
