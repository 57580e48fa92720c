"""Beacons from a window shorter than a whole beacon: back-to-back beacons are one 60-chip unit repeated.

Where beacons repeat back to back (SPEC §3.3, `burst` ≥ 2), the chips are periodic with the unit's length
(PRE + SFD_B + body = 60), so any window of that length holds every chip of the unit once, cyclically shifted:
a body cut off by the window's end is completed by the same chips one unit earlier. Whether the unit before
really is a beacon cannot be seen from the cut chips themselves (the frame before the first beacon of a burst
is a fragment, whose Manchester data align with the beacon's). When only CRC chips are borrowed, the ID bits
are all seen after the real delimiter (which data cannot imitate), so a fragment before can only make the
check fail, never give another ID. When ID chips are borrowed too, the window must show the periodicity: at
least `MIN_OVERLAP` chips seen in both units must agree, on top of the CRC8, ID range and Manchester checks.

A luminaire on a v1.1 long burst (SPEC §3.4, `burst` ≥ 9) opens each burst with a long BEACON, so every short
beacon follows a beacon body of its ID (the long BEACON's body ends with the same 48 chips): for it the unit
before is a beacon whatever the window shows, and `long_burst=True` completes any cut body (`min_overlap` 0),
checking only the body before (a window that cuts the long BEACON's SFD_L still gives the ID from its body and
the short beacon after it).
"""

from __future__ import annotations

from collections.abc import Sequence

from arclight.protocol.decoder import SFD_LEN, DecodedFrame, decode_chips, find_delimiters
from arclight.protocol.frames import ShortBeacon

UNIT = len(ShortBeacon(1).chips(preamble=True))  # 60 chips
BODY = len(ShortBeacon(1).chips(preamble=False)) - SFD_LEN  # 48 chips
PRE_LEN = UNIT - SFD_LEN - BODY
MIN_OVERLAP = 24  # chips (12 Manchester bits) of periodicity evidence when ID chips are borrowed
CRC_CHIPS = 16  # the body's last 16 chips are its CRC8


def cyclic_beacons(chips: Sequence[int], min_overlap: int = MIN_OVERLAP, *, long_burst: bool = False
                   ) -> list[DecodedFrame]:
    """Short beacons whose body the window cuts, completed from the unit before; `end` is past the window.

    `long_burst`: the luminaire sends SPEC §3.4's long bursts, so no periodicity evidence is needed.
    """
    if long_burst:
        min_overlap = 0
    n = len(chips)
    out = []
    for s, short in find_delimiters(chips):
        body_start = s + SFD_LEN
        if not short or body_start + BODY <= n:  # whole beacons are the direct decoder's
            continue
        missing = body_start + BODY - n  # body chips past the window: taken from [n - UNIT, s - PRE_LEN)
        fill_from = n - UNIT
        # the unit before, where the window sees it twice; on a long burst only its body is known to repeat
        # (the unit before a burst's first short beacon is the long BEACON: SFD_L and a header, then the body)
        check_from = max(0, s - PRE_LEN - (BODY if long_burst else UNIT))
        if fill_from < 0:
            continue
        if missing > CRC_CHIPS and fill_from - check_from < min_overlap:
            continue
        if any(chips[p] != chips[p + UNIT] for p in range(check_from, fill_from)):
            continue
        rebuilt = list(chips[s:n]) + list(chips[fill_from : fill_from + missing])
        for frame in decode_chips(rebuilt):
            if frame.start == 0 and frame.short:
                out.append(DecodedFrame(frame.frame_type, frame.payload, s, s + frame.end, True))
    return out
