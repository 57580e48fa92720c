"""Random chip streams and corrupted frames never yield an accepted wrong frame (SPEC §2.4)."""

from __future__ import annotations

from arclight.protocol.frames import LongFrame, ShortBeacon
from arclight.protocol.robustness import corrupted_frames, random_bodies, random_streams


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


def test_random_bytes_behind_a_delimiter_pass_the_crc_at_its_rate():
    """The CRC stage measured on its own: random bodies behind real delimiters pass the Manchester check
    every time, so only the CRC8 (and the ID rule) refuses them. A short beacon's 3 random bytes match with
    probability 2^-8 (x 65534/65536 valid IDs): 20,000 trials expect 78 (binomial sigma 8.8)."""
    short = random_bodies(20_000, long=False, n_bytes=3)
    print("random short-beacon bodies:", short)
    assert 40 <= short["accepted"] <= 120
    # Long frames: the version bits (1/4) and the CRC8 (1/256) on a random HDR + 9 payload bytes + CRC, with
    # LEN fixing where the CRC is read; expected about 20,000 / 1024 x (share of LEN values that fit) < 20.
    long = random_bodies(20_000, long=True, n_bytes=11)
    print("random long-frame bodies:", long)
    assert long["accepted"] <= 40
