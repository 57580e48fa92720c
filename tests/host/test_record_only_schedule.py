"""Protocol v1.3 on the host: `chunk` up to 12 (FRAGMENT LEN 13) and the record-only schedule (`burst` 0).

The encoder's cycle, the record assembler's LEN range, the ID a record-only luminaire gives (fragment 0's first
two bytes, only where the receiver is told the site sends burst 0) and the stitching of LEN-13 fragments.
"""

from __future__ import annotations

import argparse

import pytest

from arclight.commands.captures import schedule_arg
from arclight.protocol.decoder import decode_chips
from arclight.protocol.frames import PRE, FrameType, LongFrame, ShortBeacon
from arclight.protocol.record import RecordAssembler, fragment_frames, fragment_id, fragment_payloads
from arclight.protocol.schedule import chip_period, cycle_chips, cycle_frames
from arclight.protocol.settings import Settings
from arclight.receiver.fringes import CaptureDecode, LuminaireTrack
from arclight.receiver.stitch import FragmentStitcher
from arclight.receiver.timeline import CycleStitcher

SITE = Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, rate=72727, burst=0, chunk=9)


def test_record_only_cycle_is_the_fragments_back_to_back_with_one_pre():
    frames = cycle_frames(SITE)
    assert [f.frame_type for f in frames] == [FrameType.FRAGMENT] * 3
    chips = cycle_chips(SITE)
    assert len(chips) == 204 + 204 + 172  # fragments of 9, 9 and 7 bytes on air (SPEC §3.3)
    got = decode_chips(chips)
    assert [f.start for f in got] == [4, 208, 412]  # one PRE before each SFD_L
    assert all(chips[f.start - 4 : f.start] == list(PRE) for f in got)
    assembler = RecordAssembler()
    assert [assembler.add(f.payload) for f in got][-1] == SITE.location_record()


def test_assembler_takes_fragments_of_12_bytes_and_refuses_13():
    record = SITE.location_record()
    payloads = fragment_payloads(record.pack(), 12)
    assert [len(p) for p in payloads] == [13, 13, 2]  # LEN 13: the longest frame crc8 keeps HD 4 for
    assembler = RecordAssembler()
    assert [assembler.add(p) for p in payloads] == [None, None, record]
    fresh = RecordAssembler()
    too_long = payloads[0] + b"\x00"  # LEN 14: an offset-0 fragment with 13 record bytes
    assert fresh.add(too_long) is None and fresh.data == {}  # refused without touching the bytes held


def test_fragment_id_is_the_first_two_bytes_of_fragment_0_only():
    payloads = fragment_payloads(SITE.location_record().pack(), 9)
    assert [fragment_id(p) for p in payloads] == [17, None, None]
    assert fragment_id(bytes([0x20]) + payloads[0][1:]) is None  # a reserved SEQ bit
    assert fragment_id(payloads[0][:2]) is None  # one byte of the ID only
    assert fragment_id(fragment_payloads(Settings(id=1).location_record().pack(), 1)[0]) is None


def _tiled_windows(s: Settings, window: int, overlap: int, ppm: float) -> list[tuple[float, tuple[int, ...]]]:
    """Dated exact windows of `window` chips, each starting `window - overlap` chips after the last on the
    cycle (as a tiling frame interval makes them), the luminaire's clock `ppm` fast."""
    chips = cycle_chips(s)
    period = chip_period(s.rate) / 16e6 * (1 + ppm * 1e-6)
    out, start = [], 0
    for k in range(12):
        a = start + k * (window - overlap)
        n, a = divmod(a, len(chips))
        stream = chips * 2
        out.append(((3 * k + n) * len(chips) * period + a * period, tuple(stream[a : a + window])))
    return out


def test_record_only_track_takes_the_id_from_fragment_0_when_told_burst_0():
    told = LuminaireTrack(cycle=CycleStitcher.for_schedule(0, 9, SITE.rate))
    untold = LuminaireTrack()  # a v1.2 receiver's track: beacon IDs only, then the record's
    ids = []
    for t, w in _tiled_windows(SITE, 100, 30, 60.0):  # 100 chips: no fragment whole in one window
        d = CaptureDecode(tuple(decode_chips(list(w))), len(w), w, t)
        told.add(d)
        untold.add(d)
        ids.append(told.luminaire_id)
        if told.record is not None:
            break
    assert told.record == SITE.location_record() and told.captures <= 9
    first = ids.index(17)
    assert first <= 3 < told.captures and set(ids[first:]) == {17}  # from fragment 0, long before the record
    assert set(told.ids) == {17}
    whole = tuple(cycle_chips(SITE)[:210])  # fragment 0 whole in one window
    for track, ids in ((untold, {}), (LuminaireTrack(cycle=CycleStitcher.for_schedule(0, 9, SITE.rate)), {17: 1})):
        track.add(CaptureDecode(tuple(decode_chips(list(whole))), len(whole), whole))
        assert track.ids == ids  # no ID from a fragment unless the site is record-only


def test_a_chunk_12_fragment_is_joined_from_a_head_and_a_tail():
    s = SITE.with_value("burst", 1).with_value("chunk", 12)
    fragment = fragment_frames(s.location_record().pack(), 12)[1]
    beacon = ShortBeacon(s.id).chips()
    stream = beacon + fragment.chips() + beacon
    sfd_l = len(beacon) + 4  # 252 chips from there to the next beacon's PRE
    stitcher = FragmentStitcher()
    assert stitcher.add(stream[sfd_l - 20 : sfd_l + 150]) == []  # the head only
    joined = stitcher.add(stream[sfd_l + 120 : sfd_l + 290])  # the tail, then the next beacon's delimiter
    assert [f.payload for f in joined] == [LongFrame(FrameType.FRAGMENT, fragment.payload).payload]


def test_the_schedule_option_takes_burst_0_and_chunk_12():
    assert schedule_arg("0,12,72727") == (0, 12, 72727, "full") and schedule_arg("0,9") == (0, 9, 50_000, "full")
    with pytest.raises(argparse.ArgumentTypeError, match="burst 0..255, chunk 1..12"):
        schedule_arg("0,13")
