"""RTK corrections for the whole swarm: a correction source (NTRIP caster or serial base
station) → RTCM3 frames → every vehicle as MAVLink GPS_RTCM_DATA, and the GPS fix a show needs
(pre-flight check and live guard). See README "RTK corrections".

May import: `gcs_plugin.errors` only; `swarm` and `cli` use it."""

from gcs_plugin.rtk.fix import FIX_LEVELS, FixGuard, FixTooLow, fix_level, require_fix
from gcs_plugin.rtk.forwarder import RtcmForwarder
from gcs_plugin.rtk.frames import RtcmFrame
from gcs_plugin.rtk.session import RtkSession
from gcs_plugin.rtk.sources import NtripSource, SerialSource, open_source
from gcs_plugin.rtk.spec import NtripSpec, SerialSpec, parse_rtk_spec

__all__ = [
    "FIX_LEVELS",
    "FixGuard",
    "FixTooLow",
    "NtripSource",
    "NtripSpec",
    "RtcmForwarder",
    "RtcmFrame",
    "RtkSession",
    "SerialSource",
    "SerialSpec",
    "fix_level",
    "open_source",
    "parse_rtk_spec",
    "require_fix",
]
