"""Captures placed on the schedule cycle by their times, stitched, and checked by the frame CRCs.

Every capture of a luminaire is a window onto one periodic cycle of `C` chips (SPEC §3.3, §3.4; `C` follows
from `burst`, `chunk` and the record's length). The sequence detector dates each capture's chips
(`CaptureDecode.t_first_chip_s`, from the readout start a phone reports), so capture k's first chip is chip
`x_k = (t_k − t_0) / T` of the luminaire's clock, T its chip period. The capture clock and the luminaire's
oscillator agree only within `clock_ppm` (±0.6 %: a ceramic resonator's, as on the Arduino Uno R3; a crystal
keeps within ±50 ppm), so T is a hypothesis, on a grid fine enough for MAX_SPAN_S (0.1 chip across it): the one
under which the captures' chip grids coincide (every `x_k` near a whole number) and the chips that captures
share agree wins. Placed on the cycle (`x_k mod C`), the chips are voted position by position, and frames are
decoded from runs of decided chips with every check of the protocol decoder (delimiters, Manchester, CRC8). A
frame is given only when at least two captures made it and every seam between them is confirmed by
`MIN_OVERLAP` chips that both sides saw alike; the record is still accepted only with its CRC16 (`RecordAssembler`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit

from arclight.protocol import F_CPU
from arclight.protocol.decoder import DecodedFrame, decode_chips
from arclight.protocol.schedule import LONG_BURST_MIN, chip_period, cycle_chips
from arclight.protocol.settings import Settings

MIN_OVERLAP = 16  # chips (8 Manchester bits) both captures saw at a seam
EDGE = 2  # chips dropped at each end of a capture (partly exposed; in images the rim rows too: their chords are short)
KEEP = 200  # captures remembered
MAX_SPAN_S = 4.0  # captures older than this before the newest are dropped (the clock search grows with it)
CLOCK_PPM = 200.0  # capture clock against a luminaire's crystal (not the row time: SPEC §1.2's ±3 %)
# ... and against a ceramic resonator, which clocks the Arduino Uno R3's ATmega328P: ±0.5 % from the factory and
# its drift with temperature; the stitcher (but for long bursts) and the beacon folder search this wide
RESONATOR_PPM = 6000.0
PHASE_TOLERANCE = 0.3  # chips: a capture whose grid misses the hypothesis's by more is left out
SLIP_CHIPS = (2, 4, 6, 8)  # misplacements by 1-4 Manchester bits that a seam must rule out (_seam_decides)
MISMATCH_COST = 4  # a shared chip that disagrees outweighs this many that agree


@lru_cache(maxsize=64)
def cycle_length(burst: int, chunk: int, record: str = "full") -> int:
    """Chips of one schedule cycle; frame lengths depend on `burst`, `chunk` and the record's length (25 bytes,
    or 18 compact: SPEC §3.1), not on its values. Remembered: a planner asks it of one schedule hundreds of
    times, and a long burst's cycle is thousands of frames to encode."""
    return len(cycle_chips(Settings(burst=burst, chunk=chunk, record=record)))


@dataclass(frozen=True)
class _Capture:
    serial: int  # order of arrival (keys the cached pair scores)
    t_first_s: float  # the first kept chip's start on the capture clock
    chips: np.ndarray  # int8


@dataclass
class CycleStitcher:
    """One luminaire's dated captures on its schedule cycle; `add` returns the frames newly made by stitching."""

    cycle: int  # chips of the schedule cycle
    chip_period_s: float  # nominal
    burst: int | None = None  # the site's `burst`, when known (0: SPEC §3.3's record-only schedule, v1.3)
    clock_ppm: float = RESONATOR_PPM
    captures: list[_Capture] = field(default_factory=list)
    given: set[tuple[int, bytes, bool]] = field(default_factory=set)
    # fragments given over a seam that a capture slipped by whole bits would also agree with (`_seam_decides`):
    # their bytes are for the record, whose CRC16 checks them, not for an ID (a record-only site's fragment 0)
    weak: set[tuple[int, bytes, bool]] = field(default_factory=set)
    _eps: np.ndarray = field(init=False, repr=False)  # clock hypotheses: the luminaire's chips are T·(1 + eps)
    _inv: np.ndarray = field(init=False, repr=False)  # 1 / (T·(1 + eps)): chips per second under each
    _total: np.ndarray = field(init=False, repr=False)  # score per hypothesis of every pair of kept captures

    def __post_init__(self) -> None:
        step = min(self.clock_ppm, 0.1e6 * self.chip_period_s / MAX_SPAN_S) or 1.0  # 0.1 chip across the span
        self._eps = np.arange(-self.clock_ppm, self.clock_ppm + step / 2, step) * 1e-6
        self._inv = 1.0 / (self.chip_period_s * (1.0 + self._eps))
        self._total = np.zeros(self._eps.size)

    @classmethod
    def for_schedule(cls, burst: int, chunk: int, rate: int, record: str = "full") -> CycleStitcher:
        """The stitcher for a luminaire provisioned with these settings (the site's layout gives them). A long
        burst's beacon train repeats every 60 chips, so captures 0.2 s apart (its tiling interval) fit it at
        several clock offsets within ±0.6 % and the wide search picks among them (records in 250 captures at
        300 rows: 5 of 24 against 24 of 24): long bursts keep the crystal's ±200 ppm (their record normally
        comes from the site's map; SPEC §3.4)."""
        ppm = CLOCK_PPM if burst >= LONG_BURST_MIN else RESONATOR_PPM
        return cls(cycle_length(burst, chunk, record), chip_period(rate) / F_CPU, burst=burst, clock_ppm=ppm)

    def add(self, t_first_chip_s: float | None, chips: tuple[int, ...]) -> list[DecodedFrame]:
        """Fold in one capture's dated chips; frames that two or more captures made, not given before."""
        if t_first_chip_s is None or len(chips) < 2 * EDGE + MIN_OVERLAP:
            return []
        t = t_first_chip_s + EDGE * self.chip_period_s
        serial = self.captures[-1].serial + 1 if self.captures else 0
        new = _Capture(serial, t, np.array(chips[EDGE : len(chips) - EDGE], dtype=np.int8))
        keep = [c for c in self.captures[-(KEEP - 1) :] if t - c.t_first_s <= MAX_SPAN_S]
        leaving = self.captures[: len(self.captures) - len(keep)]
        if leaving:  # the oldest leave: so does the evidence of their pairs with the captures kept
            for c in keep:
                self._total -= self._pairs_score(leaving, c)
        self._total += self._pairs_score(keep, new)
        self.captures = keep + [new]
        starts = self._place()
        if starts is None:
            return []
        out = []
        for f in self._frames(starts):
            key = (f.frame_type, f.payload, f.short)
            if key not in self.given:
                self.given.add(key)
                out.append(f)
        return out

    def _pairs_score(self, earlier: list[_Capture], new: _Capture) -> np.ndarray:
        """Score per clock hypothesis of the pairs (each earlier capture, new): chip grids that coincide, and
        the chips both saw where they meet on the cycle."""
        if not earlier:
            return np.zeros(self._eps.size)
        dt = new.t_first_s - np.array([c.t_first_s for c in earlier])
        sizes = np.array([c.chips.size for c in earlier], dtype=np.int64)
        return _pairs_kernel(dt, np.concatenate([c.chips for c in earlier]), sizes, new.chips, self._inv,
                             self.cycle)

    def _place(self) -> dict[int, int] | None:
        """Cycle position of each capture's first chip under the best clock hypothesis (captures on its grid)."""
        if len(self.captures) < 2:
            return None
        best = float(self._eps[int(np.argmax(self._total))])
        t = np.array([c.t_first_s for c in self.captures]) - self.captures[0].t_first_s
        x = t / (self.chip_period_s * (1 + best))
        x -= np.angle(np.exp(2j * np.pi * x).mean()) / (2 * np.pi)  # the captures' common chip phase
        m = np.round(x).astype(np.int64)
        placed = {k: int(m[k] % self.cycle) for k in np.flatnonzero(np.abs(x - m) < PHASE_TOLERANCE)}
        return placed if len(placed) >= 2 else None

    def _frames(self, starts: dict[int, int]) -> list[DecodedFrame]:
        """Frames decoded from the voted cycle, where two captures or more made them with confirmed seams."""
        windows = sorted((a, self.captures[k].chips) for k, s in starts.items()
                         for a in (s, s + self.cycle))  # twice, so frames across the cycle's end are whole once
        out = []
        for lo, group in _overlapping(windows):
            out += self._segment_frames(lo, group)
        return out

    def _segment_frames(self, origin: int, windows: list[tuple[int, np.ndarray]]) -> list[DecodedFrame]:
        """Frames voted from overlapping windows (cycle positions from `origin`), in their own small arrays: the
        doubled cycle is ~10^5 chips and a few captures cover a few hundred of them."""
        n = max(a + c.size for a, c in windows) - origin
        ones, zeros = np.zeros(n, dtype=np.int32), np.zeros(n, dtype=np.int32)
        local = [(a - origin, chips) for a, chips in windows]
        for a, chips in local:
            ones[a : a + chips.size] += chips
            zeros[a : a + chips.size] += 1 - chips
        decided = ones != zeros
        value = (ones > zeros).astype(np.int8)
        out = []
        edges = np.flatnonzero(np.diff(np.concatenate([[0], decided.astype(np.int8), [0]])))
        for lo, hi in zip(edges[0::2], edges[1::2], strict=True):
            for f in decode_chips(value[lo:hi].tolist()):
                a, b = lo + f.start, lo + f.end
                if origin + a >= self.cycle or (f.frame_type, f.payload, f.short) in self.given:
                    continue
                stitched, decisive = _stitched(a, b, [w for w in local if w[0] < b and w[0] + w[1].size > a],
                                               value, decided)
                if not stitched or (not decisive and f.luminaire_id is not None):
                    continue  # a beacon is only its ID: it must not rest on a seam a slip agrees with
                if not decisive:
                    self.weak.add((f.frame_type, f.payload, f.short))
                out.append(DecodedFrame(f.frame_type, f.payload, origin + a, origin + b, f.short))
        return out


def _overlapping(windows: list[tuple[int, np.ndarray]]) -> list[tuple[int, list[tuple[int, np.ndarray]]]]:
    """Windows sorted by start, gathered into runs that overlap or touch: (the run's start, its windows)."""
    runs: list[tuple[int, list[tuple[int, np.ndarray]]]] = []
    end = None
    for a, chips in windows:
        if end is None or a > end:
            runs.append((a, []))
        runs[-1][1].append((a, chips))
        end = a + chips.size if end is None or a > end else max(end, a + chips.size)
    return runs


@njit(cache=True)
def _pairs_kernel(dt: np.ndarray, chips: np.ndarray, sizes: np.ndarray, new: np.ndarray, inv: np.ndarray,
                  cycle: int) -> np.ndarray:
    """Score per hypothesis (`inv`: chips per second, decreasing) of the pairs (earlier capture k, new), the
    earlier ones' chips end to end in `chips`: `MIN_OVERLAP` for each pair whose chip grids coincide (new's first
    chip within PHASE_TOLERANCE of a whole number m of chips after k's) plus the chips both saw where they meet,
    placed m mod C apart. Hypotheses on one m form a run, whose ends are found from the last run's, so a pair
    costs its runs, not the whole (wide) search; the runs go into a difference array."""
    diff = np.zeros(inv.size + 1)
    start = 0
    for k in range(dt.size):
        a = chips[start : start + sizes[k]]
        start += sizes[k]
        sign, span = (1, dt[k]) if dt[k] >= 0 else (-1, -dt[k])  # x = span * inv falls with the index
        m_lo = int(math.floor(span * inv[-1] - PHASE_TOLERANCE)) + 1
        m_hi = int(math.ceil(span * inv[0] + PHASE_TOLERANCE))
        lo = hi = inv.size  # the runs move towards index 0 as m grows
        for m in range(m_lo, m_hi):
            lo = _first_below(span, inv, m + PHASE_TOLERANCE, lo)
            hi = _first_below(span, inv, m - PHASE_TOLERANCE, hi, strict=False)
            if hi > lo:
                value = MIN_OVERLAP + _pair_score(a, new, (sign * m) % cycle, cycle)
                diff[lo] += value
                diff[hi] -= value
    return np.cumsum(diff)[:-1]


@njit(cache=True)
def _below(span: float, inv: np.ndarray, i: int, bound: float, strict: bool) -> bool:
    """Whether hypothesis i puts the capture below `bound` chips after the other (at or below when not strict)."""
    x = span * inv[i]
    return x < bound if strict else x <= bound


@njit(cache=True)
def _first_below(span: float, inv: np.ndarray, bound: float, at: int, strict: bool = True) -> int:
    """First index whose x = span * inv[i] is below `bound` (at or below it when not `strict`); x falls with
    the index, and the answer is at `at` or before it (the last run's end), found by galloping back."""
    step, hi = 1, at
    while hi - step >= 0 and _below(span, inv, hi - step, bound, strict):  # [hi - step, at) is all below
        hi -= step
        step *= 2
    lo = max(hi - step, 0)  # the answer is in [lo, hi]
    while lo < hi:
        mid = (lo + hi) // 2
        if _below(span, inv, mid, bound, strict):
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True)
def _pair_score(a: np.ndarray, b: np.ndarray, offset: int, cycle: int) -> float:
    """Agreement of window b placed `offset` chips after window a on the cycle (0 where they do not meet)."""
    out = 0.0
    for shift in (offset, offset - cycle):  # b starts `offset` chips after a, or (wrapping) offset − C
        lo, hi = max(0, shift), min(a.size, shift + b.size)
        if hi - lo >= MIN_OVERLAP // 2:
            same = 0
            for i in range(lo, hi):
                same += a[i] == b[i - shift]
            out += same - MISMATCH_COST * (hi - lo - same)
    return out


def _stitched(a: int, b: int, windows: list[tuple[int, np.ndarray]], value: np.ndarray, decided: np.ndarray
              ) -> tuple[bool, bool]:
    """Whether chips a..b are covered by captures that agree with the vote, chained with MIN_OVERLAP at each seam,
    and no one capture holds them all (that capture's own decoder gives the frame); and whether they are so
    with every seam also ruling out captures slipped by whole bits (`_seam_decides`). `windows` meet a..b."""
    agree = []
    for s, chips in windows:
        e = s + chips.size
        lo, hi = max(a - MIN_OVERLAP, s), min(b + MIN_OVERLAP, e)
        if s >= b or e <= a:
            continue
        if s <= a and e >= b:
            return False, False
        mask = decided[lo:hi]
        if np.array_equal(chips[lo - s : hi - s][mask], value[lo:hi][mask]):
            agree.append((s, e))
    reach = max((e for s, e in agree if s <= a), default=None)
    if reach is None:
        return False, False
    sure = reach  # the chain whose seams also decide
    for s, e in sorted(agree):
        if a < s <= reach - MIN_OVERLAP:
            reach = max(reach, e)
        if a < s <= sure - MIN_OVERLAP and _seam_decides(value[s:sure]):
            sure = max(sure, e)
    return reach >= b, sure >= b


def _seam_decides(seam: np.ndarray) -> bool:
    """True if the chips two captures share at a seam would not also agree with one of them slipped by 1-4
    bits: a clock outside the searched tolerance misplaces captures by whole bits, and a seam over repeated
    bits (0x00, 0xFF, 0x55 bytes) agrees there just as well; a frame of bits shifted that way then passes its
    crc8 with probability 2^-8 (one fragment in 10^6 windows of `bench/protocol_bench.py` → `timeline_sessions`)."""
    return all(not np.array_equal(seam[:-k], seam[k:]) for k in SLIP_CHIPS if seam.size > k)
