"""cflib's link drivers (`init_cflib_drivers`, once per process) and unanswered high-level
commands sent to every Crazyflie at once through them (`CrazyflieBroadcaster`: a synchronized
start in one packet)."""

from __future__ import annotations

import asyncio
import threading

import cflib.crtp
from cflib.crazyflie.high_level_commander import HighLevelCommander

from gcs_plugin.errors import CommandDenied, LinkError

_drivers_lock = threading.Lock()


def init_cflib_drivers() -> None:
    """cflib's link drivers, once per process (`cflib.crtp.init_drivers` appends on every call)."""
    with _drivers_lock:
        if not cflib.crtp.CLASSES:
            cflib.crtp.init_drivers()


class _BroadcastTarget:
    """What cflib's `HighLevelCommander` needs of a Crazyflie: `send_packet` and the protocol
    version (it picks the v1 or v2 packet of a command by it)."""

    def __init__(self, link, protocol_version: int) -> None:
        self._link = link
        self.platform = self
        self._version = protocol_version

    def get_protocol_version(self) -> int:
        return self._version

    def send_packet(self, pk) -> None:
        self._link.send_packet(pk)


class CrazyflieBroadcaster:
    """Unanswered high-level commands to all Crazyflies at once (the radio's broadcast address,
    or the simulator's broadcast port for `udp://`): a synchronized start costs one packet.

    The packets are cflib's own (`HighLevelCommander` on cflib's `udp://` link driver), in the
    version of `protocol_version`: give the lowest version the drones reported
    (`CrazyflieLink.protocol_version`); 12 (current firmware) by default. Nothing answers, so
    there is no connection setup. For `radio://` URIs cflib has no broadcast sender; use
    per-link starts then.
    """

    def __init__(self, uri: str, protocol_version: int = 12) -> None:
        if not uri.startswith("udp://"):
            raise CommandDenied("cf:broadcast", "open", f"broadcast needs a udp:// URI, got {uri}")
        self.uri = uri
        self.protocol_version = protocol_version
        self._link = None
        self._hlc: HighLevelCommander | None = None
        self.link_errors: list[str] = []

    def open(self) -> None:
        init_cflib_drivers()
        try:
            link = cflib.crtp.get_link_driver(self.uri, None, self.link_errors.append)
        except OSError as exc:
            raise LinkError("cf:broadcast", "open", str(exc)) from exc
        if link is None:
            raise LinkError("cf:broadcast", "open", f"no cflib driver for {self.uri}")
        self._link = link
        self._hlc = HighLevelCommander(_BroadcastTarget(link, self.protocol_version))

    def start_trajectory(self, trajectory_id: int, group_mask: int = 0, time_scale: float = 1.0,
                         relative: bool = False) -> None:  # fmt: skip
        if self._hlc is None:
            raise LinkError("cf:broadcast", "start_trajectory", "not open")
        self._hlc.start_trajectory(trajectory_id, time_scale, relative_position=relative,
                                   group_mask=group_mask)

    def close(self) -> None:
        """Blocks up to 1 s: cflib's driver joins its receive thread (1 s socket timeout)."""
        link, self._link, self._hlc = self._link, None, None
        if link is not None:
            link.close()

    async def aclose(self) -> None:
        """`close` off the event loop, so that nothing scheduled right after a start waits."""
        await asyncio.get_running_loop().run_in_executor(None, self.close)
