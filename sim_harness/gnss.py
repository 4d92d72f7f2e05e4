"""A simulated GNSS receiver with RTK: the fix a PX4 vehicle reports and the position error its
estimate carries, driven by the RTCM3 corrections the vehicle receives over MAVLink.

Independent of the ground station (no `gcs_plugin` / `mission` import, no shared RTCM library):
GPS_RTCM_DATA fragments are reassembled here as the MAVLink definition says (flags: bit 0
fragmented, bits 1-2 fragment id, bits 3-7 sequence id; a message is complete when all four
fragments are in, or every fragment before the first one that is not full), and the byte stream
is cut into RTCM3 frames (0xD3, 6 reserved bits, 10-bit length, payload, CRC-24Q) with a CRC
written here from the standard (polynomial 0x1864CFB), so a test cannot pass because both ends
share a library's bug. PX4 itself writes every fragment in order to the receiver
(`mavlink_receiver.cpp` `handle_message_gps_rtcm_data`, no reassembly); the concatenated stream
is the same when the sender fragments correctly.

Models (`GnssReceiver(model=...)`):
- `rtk-fixed`: RTK fixed from the start (GPS_FIX_TYPE 6), no added error: the vehicle's RTK
  comes from elsewhere. The default of `Fleet` / `dronepaint sim`, whose calibration against
  PX4 SITL is for RTK-level noise.
- `corrections`: a u-blox-F9P-like rover. It starts with a 3-D fix (3) and a slowly wandering
  metre-level error (first-order Gauss-Markov, 1 m horizontal 1-sigma, 1.5 m vertical, 60 s
  correlation); after `float_after_s` of valid corrections it reports RTK float (5, 0.25 m,
  20 s), after `fixed_after_s` RTK fixed (6, 1.5 cm, 10 s). Valid = CRC-good frames with a
  reference-station message (1005/1006) and observations (MSM 1071-1137 or legacy 1001-1012)
  both younger than `max_age_s`; when they age beyond it the receiver falls back to a 3-D fix
  and the error grows back to metres. A real F9P keeps RTK up to 60 s (CFG-NAVHPG-DGNSSTIMEOUT);
  the sim waits 10 s (a short test can still see the fall-back).
On a better fix the error is rescaled to the new level at once (a receiver jumps to its RTK
solution); on a fall-back it grows from where it was (about 0.2 m in the first second, back to
metres within a minute), so a ground station has a moment to react.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FIX_3D",
    "FIX_RTK_FIXED",
    "FIX_RTK_FLOAT",
    "GNSS_MODELS",
    "GnssReceiver",
    "RtcmFragmentAssembler",
    "RtcmFrameSplitter",
    "crc24q",
]

FIX_3D = 3
FIX_RTK_FLOAT = 5
FIX_RTK_FIXED = 6
GNSS_MODELS = ("rtk-fixed", "corrections")
_FRAG_LEN = 180


@dataclass(frozen=True)
class _Level:
    sigma_h_m: float
    tau_s: float


_LEVELS = {FIX_3D: _Level(1.0, 60.0), FIX_RTK_FLOAT: _Level(0.25, 20.0),
           FIX_RTK_FIXED: _Level(0.015, 10.0)}


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        c = i << 16
        for _ in range(8):
            c <<= 1
            if c & 0x1000000:
                c ^= 0x1864CFB
        table.append(c & 0xFFFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc24q(data: bytes) -> int:
    """CRC-24Q (RTCM 10403.3 section 4: polynomial 0x1864CFB, initial 0, no reflection)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) & 0xFFFFFF) ^ _CRC_TABLE[((crc >> 16) ^ b) & 0xFF]
    return crc


class RtcmFragmentAssembler:
    """GPS_RTCM_DATA payloads → whole messages (MAVLink common.xml, GPS_RTCM_DATA.flags)."""

    def __init__(self) -> None:
        self._seq: int | None = None
        self._parts: dict[int, bytes] = {}
        self.fragments = 0
        self.messages = 0
        self.dropped_fragments = 0   # of a message that never completed

    def feed(self, flags: int, data: bytes) -> list[bytes]:
        """One GPS_RTCM_DATA (flags, data[:len]); the messages completed by it."""
        self.fragments += 1
        if not flags & 1:
            out = self._flush_full()
            self.messages += 1
            return [*out, bytes(data)]
        frag, seq = (flags >> 1) & 3, (flags >> 3) & 0x1F
        out: list[bytes] = []
        if self._seq is not None and seq != self._seq:
            out += self._flush_full()
        self._seq = seq
        self._parts[frag] = bytes(data)
        if len(data) < _FRAG_LEN or len(self._parts) == 4:
            done = self._complete()
            if done is not None:
                out.append(done)
        return out

    def _complete(self) -> bytes | None:
        parts, self._parts, self._seq = self._parts, {}, None
        ids = sorted(parts)
        if ids != list(range(len(ids))):
            self.dropped_fragments += len(parts)
            return None
        self.messages += 1
        return b"".join(parts[i] for i in ids)

    def _flush_full(self) -> list[bytes]:
        """A new sequence began: an earlier one of only full fragments 0..k was complete (a
        multiple of 180 bytes), anything else is lost."""
        if not self._parts:
            return []
        ids = sorted(self._parts)
        if ids == list(range(len(ids))) and all(len(p) == _FRAG_LEN for p in self._parts.values()):
            return [self._complete() or b""]
        self.dropped_fragments += len(self._parts)
        self._parts, self._seq = {}, None
        return []


class RtcmFrameSplitter:
    """A byte stream → RTCM3 frames whose CRC-24Q is right: [(message number, frame bytes)]."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.frames = 0
        self.crc_errors = 0

    def feed(self, data: bytes) -> list[tuple[int, bytes]]:
        self._buf += data
        out: list[tuple[int, bytes]] = []
        buf = self._buf
        while True:
            start = buf.find(b"\xd3")
            if start < 0:
                buf.clear()
                break
            del buf[:start]
            if len(buf) < 3:
                break
            n = ((buf[1] & 0x03) << 8) | buf[2]
            if len(buf) < n + 6:
                break
            frame = bytes(buf[: n + 6])
            if crc24q(frame[:-3]) == int.from_bytes(frame[-3:], "big") and n >= 2:
                out.append((((frame[3] << 4) | (frame[4] >> 4)), frame))
                self.frames += 1
                del buf[: n + 6]
            else:
                self.crc_errors += 1
                del buf[:1]
        return out


def _is_observation(msg: int) -> bool:
    return 1071 <= msg <= 1137 or 1001 <= msg <= 1012


class GnssReceiver:
    """One vehicle's receiver (module docstring). `step(t_s, h)` advances it; `error_ned_m`
    is what the estimate adds to the truth; `fix_type` is GPS_RAW_INT.fix_type."""

    def __init__(self, model: str = "rtk-fixed", *, rng: np.random.Generator | None = None,
                 float_after_s: float = 3.0, fixed_after_s: float = 10.0,
                 max_age_s: float = 10.0) -> None:
        if model not in GNSS_MODELS:
            raise ValueError(f"GNSS model must be one of {GNSS_MODELS}, not {model!r}")
        self.model = model
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self.float_after_s, self.fixed_after_s, self.max_age_s = (
            float(float_after_s), float(fixed_after_s), float(max_age_s))
        self.assembler = RtcmFragmentAssembler()
        self.splitter = RtcmFrameSplitter()
        self.received = bytearray()        # the reassembled byte stream, in order
        self.corrections_blocked = False   # fault: corrections lost on the way to the receiver
        # called with (message number, frame bytes) for every good frame (e.g. a log)
        self.on_frame = None
        self._t_s = 0.0
        self._last_ref_s = -math.inf
        self._last_obs_s = -math.inf
        self._valid_since_s: float | None = None
        if model == "rtk-fixed":
            self.fix_type = FIX_RTK_FIXED
            self._err = np.zeros(3)
        else:
            self.fix_type = FIX_3D
            lv = _LEVELS[FIX_3D]
            self._err = self._rng.standard_normal(3) * lv.sigma_h_m * np.array([1, 1, 1.5])

    @property
    def error_ned_m(self) -> tuple[float, float, float]:
        return (float(self._err[0]), float(self._err[1]), float(self._err[2]))

    @property
    def eph_m(self) -> float:
        """Horizontal accuracy the receiver reports (1 sigma), metres."""
        return 0.01 if self.model == "rtk-fixed" else _LEVELS[self.fix_type].sigma_h_m

    def on_gps_rtcm_data(self, flags: int, data: bytes) -> None:
        """One GPS_RTCM_DATA the vehicle received (ignored while `corrections_blocked`)."""
        if self.corrections_blocked:
            return
        for msg in self.assembler.feed(int(flags), bytes(data)):
            self.received += msg
            for number, frame in self.splitter.feed(msg):
                if self.on_frame is not None:
                    self.on_frame(number, frame)
                if number in (1005, 1006):
                    self._last_ref_s = self._t_s
                elif _is_observation(number):
                    self._last_obs_s = self._t_s

    def corrections_age_s(self) -> float:
        """Age of the older of the last reference-station and observation message."""
        return self._t_s - min(self._last_ref_s, self._last_obs_s)

    def step(self, t_s: float, h_s: float) -> None:
        self._t_s = float(t_s)
        if self.model == "rtk-fixed":
            return
        valid = self.corrections_age_s() <= self.max_age_s
        if not valid:
            self._valid_since_s = None
        elif self._valid_since_s is None:
            self._valid_since_s = self._t_s
        held = self._t_s - self._valid_since_s if self._valid_since_s is not None else -1.0
        fix = (FIX_RTK_FIXED if held >= self.fixed_after_s else
               FIX_RTK_FLOAT if held >= self.float_after_s else FIX_3D)
        if fix != self.fix_type:
            ratio = _LEVELS[fix].sigma_h_m / _LEVELS[self.fix_type].sigma_h_m
            if ratio < 1.0:      # a better solution: the receiver jumps to it
                self._err *= ratio
            self.fix_type = fix  # a worse one: the error grows from here at its new level
        lv = _LEVELS[self.fix_type]
        a = math.exp(-h_s / lv.tau_s)
        b = math.sqrt(max(1.0 - a * a, 0.0)) * lv.sigma_h_m
        self._err = a * self._err + b * self._rng.standard_normal(3) * np.array([1, 1, 1.5])
