"""Map-aided identification: a capture's chips named by the map luminaire whose schedule cycle holds them.

A receiver that has the site's map and knows its schedule knows every luminaire's light: the record is its
map entry (SPEC §3.1) and the cycle follows from `burst`, `chunk` and `record` (§3.3). A window of chips can
then name its luminaire where it holds no whole frame with the ID: a beacon or fragment 0 cut by the window's
ends (on a record-only site, `burst` 0, a 220-chip window holds fragment 0 whole in 4 % of captures, and its
ID bits in 47 %). SPEC §3.5 gives the rule this module follows:

- the window (the sequence detector's chips, `EDGES[0]` dropped at each end, and if that does not match,
  `EDGES[1]`) is compared with every cyclic position of every luminaire's cycle (bit-parallel, 64 chips a word);
- an ID is given only if one luminaire's position matches it exactly (`MAX_MISMATCH`), every other luminaire's
  best position differs in at least `MARGIN` chips, the matched stretch shows every bit of one of its ID
  fields (a beacon's, or the record's first two bytes: at least one chip of each Manchester bit), and a random
  window would match some position of the codebook with probability at most `P_FALSE` (counted on the
  window's Manchester bits).

So the name is always the ID on the light, read from the window: the map stands in for the frame's delimiter
and CRC8, not for the ID. A window of coordinates or checks alone names nobody, since light that differs from
a map luminaire's only outside the window (a luminaire reprovisioned with another ID where it stood, or one
the map does not hold: its CRC16 would match one of N map records with probability N * 2^-16) would be named
for it (measured: `bench/results/protocol.json` -> `codebook_exact_chips`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit

from arclight.positioning.map import LuminaireMap
from arclight.protocol.decoder import SFD_LEN
from arclight.protocol.frames import PRE, FrameType, LongFrame, ShortBeacon
from arclight.protocol.schedule import LONG_BURST_MIN, cycle_frames
from arclight.protocol.settings import Settings, consistency_error

EDGES = (2, 8)  # chips dropped at each end of a window (partly exposed rows), then more where those disagree
MAX_MISMATCH = 0  # chips the named luminaire's position may differ in: none
MARGIN = 8  # chips every other luminaire must differ in beyond that (four Manchester bits)
P_FALSE = 1e-9  # a random window matches some codebook position at most this likely
MAX_CYCLE_CHIPS = 8192  # longer cycles are not kept (SPEC §3.4's long bursts, not even built: their beacons
# give the ID from any 60 chips)
_HEAD = len(PRE) + SFD_LEN  # chips before a frame's body
_BYTE = 16  # chips a Manchester byte


def _frame_layout(frame: ShortBeacon | LongFrame) -> tuple[list[int], dict[int, int]]:
    """Chip offsets (within one PRE+frame) of an ID field it carries, and of each record byte by record offset."""
    if isinstance(frame, ShortBeacon):
        return [_HEAD], {}
    if frame.frame_type == FrameType.BEACON:
        return [_HEAD + _BYTE], {}
    offset = frame.payload[0] & 0x1F  # SEQ's OFFSET (SPEC §3.2); the record bytes follow it
    return [], {offset + k: _HEAD + 2 * _BYTE + k * _BYTE for k in range(len(frame.payload) - 1)}


def luminaire_cycle(s: Settings) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """One schedule cycle's chips, and the chips (start, end) that show every bit of an ID field: of each beacon's,
    and of the record's bytes 0-1 (maybe in two fragments), from the first bit's second chip to the last bit's
    first (one chip of a Manchester bit tells its value)."""
    chips: list[int] = []
    fields: list[tuple[int, int]] = []
    byte_at: dict[int, int] = {}
    for frame in cycle_frames(s):
        ids, record_bytes = _frame_layout(frame)
        fields += [(len(chips) + k + 1, len(chips) + k + 2 * _BYTE - 1) for k in ids]
        byte_at.update({o: len(chips) + k for o, k in record_bytes.items()})
        chips.extend(frame.chips(preamble=True))
    fields.append((byte_at[0] + 1, byte_at[1] + _BYTE - 1))
    return np.array(chips, dtype=np.uint8), fields


def _evidence_length(c: int, fields: list[tuple[int, int]]) -> np.ndarray:
    """need[p]: the fewest chips from cyclic position p that hold one of the fields whole (an ID's bits)."""
    p = np.arange(c)
    return np.min([(a - p) % c + (b - a) for a, b in fields], axis=0)


def settings_from_map(lum_map: LuminaireMap, burst: int, chunk: int, record: str = "full",
                      layout: int = 1) -> tuple[list[Settings], list[str]]:
    """The settings that provisioned each map luminaire (whole millimetres, SPEC §6.4), and the IDs that cannot
    be such a luminaire (a point lamp, a string ID, coordinates off whole mm, a compact one with mz ≠ gz)."""
    out, skipped = [], []
    for lid, lum in lum_map.luminaires.items():
        mm = np.concatenate([lum.centre_m, lum.mark, [lum.radius_m]]) * 1000.0
        whole = np.round(mm)
        if lum.is_point or not lid.isdigit() or np.max(np.abs(mm - whole)) > 1e-6 or not 1 <= int(lid) <= 65534:
            skipped.append(lid)
            continue
        g = [int(v) for v in whole]
        s = Settings(id=int(lid), gx=g[0], gy=g[1], gz=g[2], mx=g[3], my=g[4], mz=g[5], radius=g[6], layout=layout,
                     burst=burst, chunk=chunk, record=record)
        if consistency_error(s) is not None:
            skipped.append(lid)
            continue
        out.append(s)
    return out, skipped


def has_controllers(lum_map: LuminaireMap, schedule: tuple) -> bool:
    """Whether a luminaire of the map can be a controller's provisioned with `schedule` (BURST, CHUNK, ...):
    on a map of none, no schedule sends its light (`settings_from_map`)."""
    return bool(settings_from_map(lum_map, *schedule[:2])[0])


class Codebook:
    """Every map luminaire's schedule cycle, packed for bit-parallel comparison; `identify(chips)` names one."""

    def __init__(self, settings: Sequence[Settings], skipped: Sequence[str] = ()) -> None:
        self.ids: list[int] = []
        self.skipped = list(skipped)
        words, need, starts, lengths = [], [], [], []
        at = 0
        for s in settings:
            if s.burst >= LONG_BURST_MIN:  # cycles of 16 000-385 000 chips: not even built
                self.skipped.append(str(s.id))
                continue
            chips, fields = luminaire_cycle(s)
            if len(chips) > MAX_CYCLE_CHIPS:
                self.skipped.append(str(s.id))
                continue
            self.ids.append(s.id)
            words.append(_cycle_words(chips))
            need.append(_evidence_length(len(chips), fields))
            starts.append(at)
            lengths.append(len(chips))
            at += len(chips)
        self.words = np.concatenate(words) if words else np.zeros(0, np.uint64)
        self.need = need  # per luminaire and cycle position: chips a window needs to show an ID's every bit
        self.starts = np.array(starts, dtype=np.int64)
        self.lengths = np.array(lengths, dtype=np.int64)
        self.positions = int(self.lengths.sum())

    @classmethod
    def from_map(cls, lum_map: LuminaireMap, burst: int, chunk: int, record: str = "full",
                 layout: int = 1) -> Codebook:
        """The codebook of a site's map, all of its luminaires provisioned with one schedule."""
        return cls(*settings_from_map(lum_map, burst, chunk, record, layout))

    @classmethod
    def for_site(cls, lum_map: LuminaireMap | None, schedule: tuple | None) -> Codebook | None:
        """The codebook a receiver given the site's map and schedule (burst, chunk, rate[, record]) uses; None on a
        long-burst site (its beacons name any luminaire), without both, or where no map entry can be a
        provisioned luminaire."""
        if lum_map is None or schedule is None or schedule[0] >= LONG_BURST_MIN:
            return None
        book = cls.from_map(lum_map, schedule[0], schedule[1], *schedule[3:])
        return book if len(book) else None

    def __len__(self) -> int:
        return len(self.ids)

    def identify(self, chips: Sequence[int]) -> int | None:
        """The ID of the one map luminaire whose light these chips are (the rule of the module docstring), or None."""
        for edge in EDGES:
            named = self._identify(np.asarray(chips, dtype=np.uint8)[edge : len(chips) - edge])
            if named is not None:
                return named
        return None

    def _identify(self, w: np.ndarray) -> int | None:
        n = len(w)
        if not self.ids or n < 64 or self.false_match(n, MAX_MISMATCH) > P_FALSE:
            return None
        best, phase = _best_positions(self.words, self.starts, self.lengths, _window_words(w), n,
                                      MAX_MISMATCH + MARGIN)
        a = unique_best(best)
        if a is None or self.false_match(n, int(best[a])) > P_FALSE:
            return None
        if n < self.need[a][int(phase[a])]:  # no ID's every bit: coordinates and checks are no name
            return None
        return self.ids[a]

    def false_match(self, n: int, mismatches: int) -> float:
        """Probability that a random window of n chips lies within `mismatches` chips of some codebook position:
        counted on its n/2 Manchester bits (a detector's chips are at least that random), a flipped bit being
        two chips."""
        bits = n // 2
        near = sum(math.comb(bits, j) for j in range(math.ceil(mismatches / 2) + 1))
        return self.positions * near * 2.0 ** -bits


def unique_best(mismatches: np.ndarray) -> int | None:
    """The luminaire whose best position matches within MAX_MISMATCH chips while every other's differs in
    MARGIN chips more (counts capped above MAX_MISMATCH + MARGIN), or None."""
    if len(mismatches) == 0:
        return None
    order = np.argsort(mismatches, kind="stable")
    m_a = int(mismatches[order[0]])
    m_other = int(mismatches[order[1]]) if len(order) > 1 else MAX_MISMATCH + MARGIN + 1
    return int(order[0]) if m_a <= MAX_MISMATCH and m_other >= m_a + MARGIN else None


def _cycle_words(chips: np.ndarray) -> np.ndarray:
    """word[p] = the 64 chips from cyclic position p, chip p + i at bit i."""
    idx = (np.arange(len(chips))[:, None] + np.arange(64)[None, :]) % len(chips)
    return _pack(chips[idx])


def _window_words(w: np.ndarray) -> np.ndarray:
    """The window packed as _cycle_words packs a cycle, zero-padded to whole words."""
    padded = np.zeros(64 * -(-len(w) // 64), np.uint8)
    padded[: len(w)] = w
    return _pack(padded.reshape(-1, 64))


def _pack(bits: np.ndarray) -> np.ndarray:
    """Rows of 64 chips (0/1) -> one uint64 each, the row's chip i at bit i."""
    return (bits.astype(np.uint64) << np.arange(64, dtype=np.uint64)[None, :]).sum(axis=1, dtype=np.uint64)


@njit(cache=True)
def _popcount(x: np.uint64) -> int:
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return int((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@njit(cache=True)
def _best_positions(words: np.ndarray, starts: np.ndarray, lengths: np.ndarray, window: np.ndarray, n: int,
                    cap: int) -> tuple[np.ndarray, np.ndarray]:
    """Per luminaire, the fewest chips its cycle differs from the window in at any cyclic position (counting
    stops above `cap`), and the first position that gives it."""
    q = len(window)
    tail = n - 64 * (q - 1)
    last_mask = np.uint64(0xFFFFFFFFFFFFFFFF) if tail == 64 else (np.uint64(1) << np.uint64(tail)) - np.uint64(1)
    best = np.full(len(starts), cap + 1, np.int64)
    phase = np.zeros(len(starts), np.int64)
    for lum in range(len(starts)):
        s0, c = starts[lum], lengths[lum]
        for p in range(c):
            m = 0
            for j in range(q):
                x = words[s0 + (p + 64 * j) % c] ^ window[j]
                if j == q - 1:
                    x &= last_mask
                m += _popcount(x)
                if m >= best[lum]:
                    break
            if m < best[lum]:
                best[lum] = m
                phase[lum] = p
    return best, phase
