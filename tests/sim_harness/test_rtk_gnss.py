"""The simulated GNSS receiver (sim_harness.gnss): GPS_RTCM_DATA reassembly as the MAVLink
definition says, its own CRC-24Q against pyrtcm's, the fix stages and their errors, the fall-back
when corrections stop, the corrections_lost fault, and the error in the flown path."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from pyrtcm import calc_crc24q

from sim_harness.autopilot import Autopilot
from sim_harness.faults import format_fault_spec, parse_fault_spec
from sim_harness.fleet import Fleet
from sim_harness.gnss import (
    FIX_3D,
    FIX_RTK_FIXED,
    FIX_RTK_FLOAT,
    GnssReceiver,
    RtcmFragmentAssembler,
    RtcmFrameSplitter,
    crc24q,
)
from tests.gcs_plugin.rtk_testkit import epoch_frames, msg_1005


def mavsdk_fragments(data: bytes, seq: int) -> list[tuple[int, bytes]]:
    """What MAVSDK's RtkImpl::send_rtcm_data sends for one call (its C++ logic, here)."""
    n = math.ceil(len(data) / 180)
    return [((1 if n > 1 else 0) | (i << 1) | ((seq & 0x1F) << 3), data[180 * i:180 * (i + 1)])
            for i in range(n)]


def test_crc24q_matches_pyrtcm():
    rng = np.random.default_rng(0)
    for f in epoch_frames(0, rng):
        assert crc24q(f[:-3]) == calc_crc24q(f[:-3]) == int.from_bytes(f[-3:], "big")


def test_reassembly_of_mavsdk_style_fragments_gives_the_frames_back():
    rng = np.random.default_rng(1)
    frames = [f for k in range(3) for f in epoch_frames(k, rng)]
    asm, split = RtcmFragmentAssembler(), RtcmFrameSplitter()
    out = b""
    for seq, f in enumerate(frames):
        for i in range(0, len(f), 720):
            for flags, part in mavsdk_fragments(f[i:i + 720], seq):
                for msg in asm.feed(flags, part):
                    out += msg
                    split.feed(msg)
    assert out == b"".join(frames)
    assert split.frames == len(frames) and split.crc_errors == 0
    assert asm.dropped_fragments == 0


def test_a_lost_fragment_drops_that_message_only():
    f = epoch_frames(0, np.random.default_rng(2))[1]      # 1077, 2 fragments
    frags = mavsdk_fragments(f, 4)
    assert len(frags) == 2
    asm = RtcmFragmentAssembler()
    assert asm.feed(*frags[1]) == []                      # fragment 0 never came
    assert asm.dropped_fragments == 1
    ok = mavsdk_fragments(f, 5)
    assert asm.feed(*ok[0]) == [] and asm.feed(*ok[1]) == [f]
    # a corrupted frame fails the CRC and is not counted as a correction
    split = RtcmFrameSplitter()
    bad = f[:50] + bytes([f[50] ^ 0xFF]) + f[51:]
    assert split.feed(bad) == [] and split.crc_errors >= 1


def _feed_epoch(g: GnssReceiver, k: int, rng) -> None:
    for seq, f in enumerate(epoch_frames(k, rng)):
        for i in range(0, len(f), 720):
            for flags, part in mavsdk_fragments(f[i:i + 720], seq):
                g.on_gps_rtcm_data(flags, part)


def test_fix_stages_errors_and_fall_back():
    rng = np.random.default_rng(3)
    g = GnssReceiver("corrections", rng=np.random.default_rng(4))
    t, errs = 0.0, {FIX_3D: [], FIX_RTK_FLOAT: [], FIX_RTK_FIXED: []}
    seen = []
    for k in range(40):                                   # 40 s of corrections at 1 Hz
        _feed_epoch(g, k, rng)
        for _ in range(10):
            t += 0.1
            g.step(t, 0.1)
            errs[g.fix_type].append(math.hypot(*g.error_ned_m[:2]))
        seen.append(g.fix_type)
    assert seen[0] == FIX_3D and FIX_RTK_FLOAT in seen and seen[-1] == FIX_RTK_FIXED
    assert seen.index(FIX_RTK_FLOAT) < seen.index(FIX_RTK_FIXED)
    assert np.mean(errs[FIX_3D]) > 0.3                    # metres on a 3-D fix
    assert np.mean(errs[FIX_RTK_FIXED]) < 0.04            # centimetres on RTK fixed
    fell_at = None
    while t < 80.0:                                       # corrections stop
        t += 0.1
        g.step(t, 0.1)
        if fell_at is None and g.fix_type == FIX_3D:
            fell_at = t
    last = 39.0                                           # the last epoch came at t = 39 s
    assert fell_at is not None and last + g.max_age_s - 0.2 < fell_at < last + g.max_age_s + 1.5
    assert g.fix_type == FIX_3D


def test_corrections_without_a_reference_station_do_not_give_rtk():
    g = GnssReceiver("corrections", rng=np.random.default_rng(5))
    rng = np.random.default_rng(6)
    t = 0.0
    for k in range(30):
        for f in epoch_frames(k, rng)[1:]:                # MSM only, never 1005
            for flags, part in mavsdk_fragments(f[:720], k):
                g.on_gps_rtcm_data(flags, part)
        t += 1.0
        g.step(t, 1.0)
    assert g.fix_type == FIX_3D


def test_default_fleet_vehicle_is_rtk_fixed_and_corrections_lost_fault_parses():
    ap = Autopilot(system_id=1, home_lat_deg=47.4, home_lon_deg=8.5, home_alt_amsl_m=488,
                   gnss=GnssReceiver("rtk-fixed"))
    assert ap.gps_fix_type == FIX_RTK_FIXED
    spec = parse_fault_spec("2:corrections_lost=12.5")
    assert spec[2].corrections_lost_at_s == 12.5
    assert format_fault_spec(spec) == "2:corrections_lost=12.5"
    with pytest.raises(ValueError):
        GnssReceiver("dgps")


@pytest.mark.timeout(60)
def test_fleet_corrections_lost_fault_blocks_the_receiver():
    async def body():
        async with Fleet(2, ports="free", speedup=math.inf, gnss="corrections",
                         faults="2:corrections_lost=5") as fleet:
            rng = np.random.default_rng(7)
            for k in range(26):                           # 1 Hz of vehicle time
                for v in fleet.vehicles:
                    for seq, f in enumerate(epoch_frames(k, rng)):
                        for flags, part in mavsdk_fragments(f[:720], seq):
                            v.autopilot.gnss.on_gps_rtcm_data(flags, part)
                assert await fleet.run_until(lambda k=k: fleet.t_s >= k + 1, timeout_s=10)
            return [v.autopilot for v in fleet.vehicles]

    a, b = asyncio.run(body())
    assert a.gps_fix_type == FIX_RTK_FIXED
    assert b.gps_fix_type == FIX_3D
    assert b.gnss.corrections_age_s() > 15


def test_metre_error_shows_in_the_flown_hover():
    """The controller flies on the estimate: on a 3-D fix the true position wanders by the
    receiver's error, on RTK fixed it stays within centimetres."""
    def hover_spread(model: str) -> float:
        g = GnssReceiver(model, rng=np.random.default_rng(8))
        g.fix_type = FIX_3D if model == "corrections" else FIX_RTK_FIXED
        ap = Autopilot(system_id=1, home_lat_deg=47.4, home_lon_deg=8.5, home_alt_amsl_m=488,
                       gnss=g, rng=np.random.default_rng(0))
        assert ap.arm(True) == 0 and ap.takeoff(5.0) == 0
        pts = []
        while ap.t_s < 90.0:
            ap.step(0.05)
            if ap.t_s > 30.0:
                n, e, _ = ap.true_pos_ned_m
                pts.append((n, e))
        p = np.array(pts)
        return float(np.max(np.linalg.norm(p - p.mean(axis=0), axis=1)))

    assert hover_spread("rtk-fixed") < 0.05
    assert hover_spread("corrections") > 0.2
    assert msg_1005()[0] == 0xD3
