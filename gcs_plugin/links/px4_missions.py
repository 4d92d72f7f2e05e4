"""PX4 missions and geofences over MAVLink's mission protocol (MAVSDK's mission_raw): the part of
`PX4Link` (`PX4MissionTransfer`, a mixin) that uploads — then downloads and compares item by item,
starting a transfer MAVSDK gave up on again from scratch — and downloads, and the conversion
between `mission.model.MissionItem` and MAVSDK's raw items. Uses the link's `_mission` plugin,
`name`, `_require`, `upload_attempts`, `transfer_retries` and `_mission_total`."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Sequence

from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.mission_raw import MissionRawResult

from gcs_plugin.errors import LinkError, LinkTimeout, MissionRejected
from gcs_plugin.links.mavsdk_bridge import call_native
from mission.model import MissionItem

# what MAVSDK answers when the vehicle refuses a mission (final; a lost transfer is retried)
REJECTED_MISSION = {
    MissionRawResult.ERROR,
    MissionRawResult.TOO_MANY_MISSION_ITEMS,
    MissionRawResult.UNSUPPORTED,
    MissionRawResult.DENIED,
    MissionRawResult.INVALID_ARGUMENT,
    MissionRawResult.MISSION_TYPE_NOT_CONSISTENT,
    MissionRawResult.INVALID_SEQUENCE,
    MissionRawResult.CURRENT_INVALID,
    MissionRawResult.INT_MESSAGES_NOT_SUPPORTED,
}


class PX4MissionTransfer:
    """`PX4Link`'s mission transfers (a mixin): upload (verified), geofence, download."""

    async def upload_mission(self, items: Sequence[MissionItem], timeout_s: float = 60.0) -> None:
        """Upload through mission_raw, then download and compare item by item."""
        await self._upload("upload_mission", items, 0, timeout_s)

    async def upload_geofence(self, items: Sequence[MissionItem], timeout_s: float = 30.0) -> None:
        await self._upload("upload_geofence", items, 1, timeout_s)

    async def _upload(self, step: str, items: Sequence[MissionItem], mission_type: int,
                      timeout_s: float) -> None:
        """Upload, download, compare. A transfer that MAVSDK gives up on (its per-message
        retries exhausted, e.g. on a lossy radio) is started again from scratch, up to
        `upload_attempts` times within `timeout_s`; a refusal by the vehicle is final."""
        self._require(step)
        if not items:
            raise MissionRejected(self.name, step, "no items to upload")
        raw = [_to_raw(it, mission_type) for it in items]
        mr = self._mission
        upload = mr.upload_mission_async if mission_type == 0 else mr.upload_geofence_async
        download = mr.download_mission_async if mission_type == 0 else mr.download_geofence_async
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        retryable = (MissionRawResult.TIMEOUT, MissionRawResult.PROTOCOL_ERROR,
                     MissionRawResult.BUSY)
        for attempt in range(1, self.upload_attempts + 1):
            last = attempt == self.upload_attempts
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise LinkTimeout(self.name, step, timeout_s)
            try:
                (result,) = await call_native(lambda cb: upload(raw, cb), remaining)
            except TimeoutError:
                with contextlib.suppress(Exception):
                    mr.cancel_mission_upload()
                raise LinkTimeout(self.name, step, timeout_s) from None
            if result in retryable and not last:
                self.transfer_retries += 1
                continue
            self._check_mission_result(step, result, len(raw))
            remaining = max(1.0, deadline - loop.time())
            try:
                result, got = await call_native(download, remaining)
            except TimeoutError:
                with contextlib.suppress(Exception):
                    mr.cancel_mission_download()
                raise LinkTimeout(self.name, f"{step} (verify download)", timeout_s) from None
            if result in retryable and not last:
                self.transfer_retries += 1
                continue
            self._check_mission_result(f"{step} (verify download)", result, len(raw))
            mismatch = _first_mismatch(raw, got)
            if mismatch is not None:
                raise MissionRejected(self.name, f"{step} (verify)", mismatch)
            break
        if mission_type == 0:
            self._mission_total = len(raw)

    def _check_mission_result(self, step: str, result: MissionRawResult, n: int) -> None:
        if result == MissionRawResult.SUCCESS:
            return
        if result == MissionRawResult.TIMEOUT:
            raise LinkError(self.name, step, f"MAVLink mission transfer of {n} items timed out")
        if result in REJECTED_MISSION:
            raise MissionRejected(self.name, step, f"vehicle refused {n} items ({result.name})")
        raise LinkError(self.name, step, f"{result.name} ({n} items)")

    async def download_mission(self, timeout_s: float = 60.0) -> list[MissionItem]:
        self._require("download_mission")
        try:
            result, got = await call_native(self._mission.download_mission_async, timeout_s)
        except TimeoutError:
            raise LinkTimeout(self.name, "download_mission", timeout_s) from None
        self._check_mission_result("download_mission", result, 0)
        return [_from_raw(r) for r in got]


def _to_raw(it: MissionItem, mission_type: int) -> RawItem:
    return RawItem(seq=it.seq, frame=it.frame, command=it.command, current=int(it.current),
                   autocontinue=int(it.autocontinue), param1=it.param1, param2=it.param2,
                   param3=it.param3, param4=it.param4, x=int(it.x), y=int(it.y), z=float(it.z),
                   mission_type=mission_type)


def _from_raw(r: RawItem) -> MissionItem:
    return MissionItem(seq=r.seq, frame=r.frame, command=r.command, param1=r.param1,
                       param2=r.param2, param3=r.param3, param4=r.param4, x=r.x, y=r.y, z=r.z,
                       autocontinue=bool(r.autocontinue), current=bool(r.current),
                       mission_type=r.mission_type)


def _close_f32(a: float, b: float) -> bool:
    """Equal as MAVLink float32 fields (NaN equals NaN: PX4 uses NaN for 'unchanged')."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


def _first_mismatch(sent: list[RawItem], got: list[RawItem]) -> str | None:
    """Describe the first difference between sent and downloaded items, or None."""
    if len(sent) != len(got):
        return f"sent {len(sent)} items, downloaded {len(got)}"
    for a, b in zip(sent, got, strict=True):
        for f in ("seq", "frame", "command", "x", "y", "autocontinue"):
            if int(getattr(a, f)) != int(getattr(b, f)):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
        for f in ("param1", "param2", "param3", "param4", "z"):
            if not _close_f32(float(getattr(a, f)), float(getattr(b, f))):
                return f"item {a.seq}: {f} sent {getattr(a, f)}, downloaded {getattr(b, f)}"
    return None
