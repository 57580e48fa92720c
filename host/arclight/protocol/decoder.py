"""Receive side of the protocol: chips or sampled light back to frames and records; never raises on input.

Stacked decoders (style principle 9): samples -> chips (`chips_from_samples`, `chips_from_edges`) ->
frames (`decode_chips`) -> records (`RecordAssembler`). Each stage returns what it could decode, or nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arclight.protocol import VERSION
from arclight.protocol.crc import crc8
from arclight.protocol.frames import ID_MAX, ID_MIN, SFD_B, SFD_L, SHORT_BEACON_HEADER, FrameType
from arclight.protocol.manchester import bits_to_bytes
from arclight.protocol.manchester import decode_chips as manchester_decode

SFD_LEN = 8


@dataclass(frozen=True)
class DecodedFrame:
    """A frame that passed every check; `start`/`end` are chip indices of its delimiter and last chip."""

    frame_type: int
    payload: bytes
    start: int
    end: int
    short: bool

    def as_dict(self) -> dict[str, object]:
        """The form the `decode` vectors and `arclight decode --json` use."""
        return {"short": self.short, "type": int(self.frame_type), "payload_hex": self.payload.hex(),
                "start": self.start, "end": self.end}

    @property
    def luminaire_id(self) -> int | None:
        """The ID of a beacon (short or long), else None."""
        if self.frame_type == FrameType.BEACON and len(self.payload) == 2:
            return int.from_bytes(self.payload, "big")
        return None


def _bytes_at(chips: Sequence[int], start: int, n_bytes: int) -> bytes | None:
    end = start + 16 * n_bytes
    if end > len(chips):
        return None
    bits = manchester_decode(chips[start:end])
    return None if bits is None else bits_to_bytes(bits)


def _short_at(chips: Sequence[int], sfd: int) -> DecodedFrame | None:
    body = _bytes_at(chips, sfd + SFD_LEN, 3)
    if body is None or crc8(bytes([SHORT_BEACON_HEADER]) + body[:2]) != body[2]:
        return None
    if not ID_MIN <= int.from_bytes(body[:2], "big") <= ID_MAX:
        return None
    return DecodedFrame(FrameType.BEACON, body[:2], sfd, sfd + SFD_LEN + 48, True)


def _long_at(chips: Sequence[int], sfd: int) -> DecodedFrame | None:
    head = _bytes_at(chips, sfd + SFD_LEN, 1)
    if head is None or head[0] >> 6 != VERSION:
        return None
    length = head[0] & 0x0F
    body = _bytes_at(chips, sfd + SFD_LEN, length + 2)
    if body is None or crc8(body[:-1]) != body[-1]:
        return None
    frame_type = (head[0] >> 4) & 3
    if frame_type == FrameType.BEACON and (length != 2 or not ID_MIN <= int.from_bytes(body[1:3], "big") <= ID_MAX):
        return None
    end = sfd + SFD_LEN + 16 * (length + 2)
    return DecodedFrame(frame_type, bytes(body[1:-1]), sfd, end, False)


def find_delimiters(chips: Sequence[int]) -> list[tuple[int, bool]]:
    """(index, is_short) of every exact SFD_B / SFD_L match."""
    text = bytes(1 if c else 0 for c in chips)
    out = []
    for pattern, short in ((bytes(SFD_B), True), (bytes(SFD_L), False)):
        i = text.find(pattern)
        while i >= 0:
            out.append((i, short))
            i = text.find(pattern, i + 1)
    return sorted(out)


def decode_chips(chips: Sequence[int]) -> list[DecodedFrame]:
    """Every valid frame in a chip sequence, in order (reserved types included; callers ignore them)."""
    frames = []
    for index, short in find_delimiters(chips):
        frame = _short_at(chips, index) if short else _long_at(chips, index)
        if frame is not None:
            frames.append(frame)
    return frames


def percentile_sorted(xs: np.ndarray, q: float) -> float:
    """np.percentile(xs, q) of already sorted samples (at least one) to the last bit: its linear method's index
    and two-sided interpolation, without numpy's per-call cost (the receivers take a few percentiles of short
    signals many times per capture)."""
    virtual = (xs.size - 1) * (q / 100)
    if virtual >= xs.size - 1:
        return float(xs[-1])
    i = math.floor(virtual)
    a, b, t = float(xs[i]), float(xs[i + 1]), virtual - i
    return b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t


def _two_levels(x: np.ndarray) -> tuple[float, float]:
    """Low and high light levels by 2-means (robust to dimming and to unequal ON/OFF counts)."""
    xs = np.sort(x)
    n = xs.size
    cs = np.concatenate(([0.0], np.cumsum(xs)))  # class means from prefix sums: each step is one bisection

    lo, hi = percentile_sorted(xs, 10), percentile_sorted(xs, 90)
    for _ in range(20):
        i = int(np.searchsorted(xs, 0.5 * (lo + hi), side="left"))  # samples below the midpoint
        if i == 0 or i == n:
            break
        new = float(cs[i] / i), float((cs[n] - cs[i]) / (n - i))
        if new == (lo, hi):
            break
        lo, hi = new
    return lo, hi


def chips_from_samples(samples: Sequence[float], samples_per_chip: float, min_contrast: float = 1e-9,
                       tolerance: float = 0.03) -> list[int]:
    """Chips from a uniformly sampled light level (e.g. image rows), with noise and timing jitter.

    Threshold midway between the two levels, edges at sub-sample threshold crossings, run lengths rounded to
    whole chips with the chip length refined within `tolerance` of `samples_per_chip`. Returns [] when there
    is no contrast.
    """
    x = np.asarray(samples, dtype=float)
    if x.size < 4 or not samples_per_chip >= 0.5 or not np.all(np.isfinite(x)):  # < 0.5: chips unresolvable
        return []
    lo, hi = _two_levels(x)
    if hi - lo <= min_contrast:
        return []
    y = (x - 0.5 * (lo + hi)) / (hi - lo)  # scaled: no overflow for any finite input
    if not np.all(np.isfinite(y)):
        return []
    state = y >= 0
    idx = np.nonzero(state[1:] != state[:-1])[0]
    if idx.size < 2:
        return []
    crossings = idx + y[idx] / (y[idx] - y[idx + 1])  # linear interpolation between samples
    runs = np.diff(crossings)
    levels = state[idx[:-1] + 1].astype(int)
    unit = _refine_unit(runs, samples_per_chip, tolerance)
    counts = np.rint(np.clip(runs / unit, 0, x.size)).astype(int)
    chips: list[int] = []
    for level, count in zip(levels, counts, strict=True):
        chips.extend([int(level)] * int(count))  # a run rounding to 0 chips is a glitch: dropped
    return chips


def _refine_unit(runs: np.ndarray, nominal: float, tolerance: float) -> float:
    """Chip length in samples: the least-squares fit of run lengths to whole chips, near `nominal`."""
    unit = nominal
    for _ in range(3):
        counts = np.rint(runs / unit)
        ok = counts >= 1
        if not ok.any():
            return nominal
        fitted = float(runs[ok].sum() / counts[ok].sum())
        unit = min(max(fitted, nominal * (1 - tolerance)), nominal * (1 + tolerance))
    return unit


def chips_from_edges(edges: Sequence[tuple[int, int]], period: int, origin: int, n_chips: int,
                     channel_mask: int = 0x1F) -> list[int]:
    """Chips from recorded port edges (cycle, port value) on a known chip grid: lit time per chip, 2-means.

    This is an integrate-and-dump receiver of the light of the channels in `channel_mask`, as a photodiode
    behind the luminaire would see it; dimming's pulse widths are separated by the 2-level threshold.
    """
    if n_chips <= 0 or period <= 0 or not edges:
        return []
    times = np.array([c for c, _ in edges], dtype=np.int64)
    lit = np.array([1 if m & channel_mask else 0 for _, m in edges], dtype=np.int64)
    bounds = origin + period * np.arange(n_chips + 1, dtype=np.int64)
    # cumulative lit cycles at each chip boundary
    cum = np.zeros(len(times), dtype=np.int64)
    cum[1:] = np.cumsum(lit[:-1] * np.diff(times))
    pos = np.searchsorted(times, bounds, side="right") - 1
    valid = pos >= 0
    lit_at = np.where(valid, cum[np.clip(pos, 0, None)] + lit[np.clip(pos, 0, None)] *
                      (bounds - times[np.clip(pos, 0, None)]), 0)
    per_chip = np.diff(lit_at).astype(float)
    lo, hi = _two_levels(per_chip)
    if hi - lo < 1:
        return []
    return [1 if v >= 0.5 * (lo + hi) else 0 for v in per_chip]
