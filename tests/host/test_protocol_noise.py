"""Random chip streams and corrupted frames never yield an accepted wrong frame (SPEC §2.4)."""

from __future__ import annotations

from arclight.protocol.frames import LongFrame, ShortBeacon
from arclight.protocol.robustness import corrupted_frames, random_streams


def test_a_million_random_streams_accept_no_frame():
    result = random_streams(1_000_000, 120, seed=7)
    print("random streams:", result.as_dict())
    assert result.delimiters > 100_000  # the screen really ran over delimiters
    assert result.accepted_frames == 0


def test_corrupted_frames_decode_right_or_not_at_all():
    for frame in (ShortBeacon(17), LongFrame(1, b"\x84\x01\x02\x03\x04")):
        result = corrupted_frames(frame.chips() * 2, 5000, 0.01)
        print(result)
        assert result["wrong"] == 0
        assert result["decoded"] > 2500
