"""The recorded light against the reference: edge matching, lit fraction and flux per window, pauses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.board.simboard import PinWaveform, transmission
from arclight.protocol.schedule import freq_edges, vpa_edges
from arclight.protocol.settings import Settings


@dataclass(frozen=True)
class EdgeMatch:
    """Recorded edges against the reference: how many, whether the levels agree, timing errors."""

    n: int  # edges compared
    masks_equal: bool
    first_mismatch: int | None  # index of the first edge whose mask differs
    errors: np.ndarray  # recorded - reference - offset, cycles, edges 1..n-1 (edge 0 is the direct write)
    offset: int  # median recorded - reference


def reference_edges(s: Settings, n: int) -> list[tuple[int, int]]:
    """The reference's port edges for `s` from the start of transmission: at least n edges."""
    if s.mode == "freq":
        return freq_edges(s, n // 2 + 2)
    chips = n + 16
    while True:
        edges = vpa_edges(s, chips)
        if len(edges) >= n:
            return edges
        chips *= 2


def match_reference(wave: PinWaveform, s: Settings, after_cycle: int = 0, drop_tail: int = 2) -> EdgeMatch:
    """Compare the recorded transmission (started after `after_cycle`) with the reference for `s`."""
    cyc, ch = transmission(wave, after_cycle)
    n = max(0, cyc.size - drop_tail)  # the last edges may be cut off by the end of the recording
    ref = reference_edges(s, n)[:n]
    rc = np.array([c for c, _ in ref], dtype=np.int64)
    rm = np.array([m for _, m in ref], dtype=np.int64)
    n = min(n, rc.size)
    bad = np.nonzero(ch[:n] != rm[:n])[0]
    first_bad = int(bad[0]) if bad.size else None
    upto = first_bad if first_bad is not None else n
    diff = cyc[1:upto] - rc[1:upto]
    offset = int(np.median(diff)) if diff.size else 0
    return EdgeMatch(n=n, masks_equal=first_bad is None, first_mismatch=first_bad, errors=diff - offset,
                     offset=offset)


def lit_fraction_windows(wave: PinWaveform, start: int, end: int, window: int, channel_mask: int) -> np.ndarray:
    """Mean lit fraction of the channels in channel_mask (any lit = lit) in consecutive windows."""
    cyc = wave.cycle.astype(np.int64)
    lit = (wave.channels.astype(np.int64) & channel_mask) != 0
    bounds = np.arange(start, end - window + 1, window, dtype=np.int64)
    bounds = np.append(bounds, bounds[-1] + window) if bounds.size else bounds
    cum = np.zeros(cyc.size, dtype=np.int64)
    cum[1:] = np.cumsum(lit[:-1] * np.diff(cyc))
    pos = np.searchsorted(cyc, bounds, side="right") - 1
    at = cum[pos] + lit[pos] * (bounds - cyc[pos])
    return np.diff(at) / window


def flux_windows(wave: PinWaveform, start: int, end: int, window: int) -> np.ndarray:
    """Mean number of lit channels (the luminous flux in strip units) in consecutive windows."""
    cyc = wave.cycle.astype(np.int64)
    nlit = np.array([bin(int(m)).count("1") for m in wave.channels], dtype=np.int64)
    bounds = np.arange(start, end + 1, window, dtype=np.int64)
    cum = np.zeros(cyc.size, dtype=np.int64)
    cum[1:] = np.cumsum(nlit[:-1] * np.diff(cyc))
    pos = np.searchsorted(cyc, bounds, side="right") - 1
    at = cum[pos] + nlit[pos] * (bounds - cyc[pos])
    return np.diff(at) / window


def max_gap(wave: PinWaveform, start: int, end: int) -> int:
    """Longest time in cycles without a channel change between start and end (the light stopping)."""
    cyc = wave.cycle.astype(np.int64)
    ch = wave.channels.astype(np.int64)
    keep = np.ones(cyc.size, dtype=bool)
    keep[1:] = ch[1:] != ch[:-1]
    cyc = cyc[keep]
    cyc = cyc[(cyc >= start) & (cyc <= end)]
    points = np.concatenate([[start], cyc, [end]])
    return int(np.diff(points).max())
