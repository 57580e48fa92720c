"""Fringe decoding: one luminaire's rows in one capture -> frames; records assembled across captures.

Stacked on the protocol decoder (style principle 9): rows -> chips -> frames (`decode_chips`, and
`receiver.cyclic` for beacons cut by the window) -> records (`RecordAssembler`). A luminaire is tracked across
captures by the caller (its image position); this stage never raises on bad rows, it reports what it found.

Calling it: `decode_rows(rows, rows_per_chip)` takes one luminaire's per-row signal in one capture (any
scale, e.g. 0..1 after dividing by the luminaire's brightness; NaN for rows to ignore, such as rows outside
the luminaire or saturated) and the nominal rows per chip (row time × chip rate). Without timing it thresholds
the rows (needs about 2 rows per chip and an exposure under a chip). Given the capture's timing as keywords,

    decode_rows(rows, rows_per_chip, t_exp_s=..., t_row_s=..., t_start_s=...)

it also runs the sequence detector (`receiver.sequence`: the exposure's inter-symbol interference modelled,
down to about 1.2 rows per chip) and reports where its chips lie in time (`t_first_chip_s`,
`chip_period_s`) when `t_start_s` (row 0's exposure start) is given. Feed each capture's `CaptureDecode`
to that luminaire's `LuminaireTrack().add(...)`; read `.luminaire_id` and `.record`. Where the site's luminaires
send SPEC §3.4's long bursts (`burst` 9..255, for small luminaires) pass `long_burst=True`: beacons cut by
the window are then completed from any 60 chips (about 95 % of 140-row captures at 2 rows per chip).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from arclight.protocol.decoder import SFD_LEN, DecodedFrame, chips_from_samples, decode_chips, find_delimiters
from arclight.protocol.frames import FrameType
from arclight.protocol.record import LocationRecord, RecordAssembler, fragment_id
from arclight.receiver.codebook import Codebook
from arclight.receiver.cyclic import cyclic_beacons
from arclight.receiver.folding import BeaconFold
from arclight.receiver.sequence import detect_chips
from arclight.receiver.stitch import FragmentStitcher
from arclight.receiver.timeline import CycleStitcher


@dataclass(frozen=True)
class CaptureDecode:
    """What one capture of one luminaire gave: its frames and the chip count recovered.

    With the capture's timing, the sequence detector's chips too: chip k started at
    `t_first_chip_s + k·chip_period_s` (seconds on the capture clock).
    """

    frames: tuple[DecodedFrame, ...]
    chips: int
    chip_values: tuple[int, ...] = ()
    t_first_chip_s: float | None = None
    chip_period_s: float | None = None

    @property
    def beacon_ids(self) -> set[int]:
        """IDs of the beacons decoded."""
        return {f.luminaire_id for f in self.frames if f.luminaire_id is not None}

    @property
    def record_only_ids(self) -> set[int]:
        """IDs a record-only luminaire (`burst` 0, SPEC §3.3, v1.3) gave: beacons (none are sent) and fragment 0."""
        return self.beacon_ids | {i for f in self.frames if f.frame_type == FrameType.FRAGMENT and not f.short
                                  and (i := fragment_id(f.payload)) is not None}


def chip_frames(chips: list[int], long_burst: bool = False) -> list[DecodedFrame]:
    """Frames in one chip estimate, none whose delimiter overlaps another delimiter match (SPEC §2.1).

    On the light delimiters never overlap; in a run-length receiver's chips they do where a chip was lost or
    gained next to one: a chip lost after an SFD_L turns it and the fragment's header into an SFD_B followed
    by the fragment's own Manchester bits, which crc8 then refuses only with probability 1 − 2^-8.
    """
    starts = [s for s, _ in find_delimiters(chips)]
    frames = decode_chips(chips) + cyclic_beacons(chips, long_burst=long_burst)
    return [f for f in frames if not any(s != f.start and abs(s - f.start) < SFD_LEN for s in starts)]


def _longest_finite_run(x: np.ndarray) -> np.ndarray:
    """The longest stretch of rows without NaN (the threshold decoder needs contiguous rows)."""
    ok = np.concatenate([[False], np.isfinite(x), [False]])
    edges = np.nonzero(ok[1:] != ok[:-1])[0]
    if edges.size == 0:
        return x[:0]
    starts, ends = edges[0::2], edges[1::2]
    i = int(np.argmax(ends - starts))
    return x[starts[i] : ends[i]]


def _unique(frames: list[DecodedFrame]) -> tuple[DecodedFrame, ...]:
    """One frame per content (two chip estimates of one capture find the same frames)."""
    seen: dict[tuple[int, bytes, bool], DecodedFrame] = {}
    for f in frames:
        seen.setdefault((f.frame_type, f.payload, f.short), f)
    return tuple(seen.values())


def decode_rows(rows: np.ndarray, rows_per_chip: float, *, t_exp_s: float | None = None,
                t_row_s: float | None = None, t_start_s: float | None = None,
                long_burst: bool = False) -> CaptureDecode:
    """Frames in one luminaire's fringe rows, given the nominal rows per chip (row time x chip rate).

    `t_exp_s` and `t_row_s` (the exposure and the row time) switch the sequence detector on; `t_start_s`
    (row 0's exposure start) places its chips in time. `long_burst`: the site's luminaires send SPEC §3.4's
    long bursts (`burst` ≥ 9), so a beacon the window cuts is completed without periodicity evidence.
    """
    x = np.asarray(rows, dtype=float)
    threshold = chips_from_samples(_longest_finite_run(x), rows_per_chip) if x.ndim == 1 else []
    frames = chip_frames(threshold, long_burst)
    if not (t_exp_s and t_row_s and t_exp_s > 0 and t_row_s > 0) or x.ndim != 1:
        return CaptureDecode(_unique(frames), len(threshold))
    est = detect_chips(x, rows_per_chip, t_exp_s / t_row_s)
    if est is None:
        return CaptureDecode(_unique(frames), len(threshold))
    frames += chip_frames(list(est.chips), long_burst)
    t_first = None if t_start_s is None else t_start_s + est.first_chip_row * t_row_s
    return CaptureDecode(_unique(frames), len(est.chips), est.chips, t_first, est.rows_per_chip * t_row_s)


@dataclass
class LuminaireTrack:
    """One luminaire followed over captures: beacon IDs seen, record bytes assembled.

    Fragments the windows cut are joined across captures (`receiver.stitch`) from the sequence detector's
    chips, so records complete with fewer rows than a whole fragment. With `cycle`
    (`CycleStitcher.for_schedule(burst, chunk, rate)`) the dated captures are also placed on the schedule
    cycle by their times and stitched there (`receiver.timeline`), delimiters or not; with `burst` 0 there (SPEC
    §3.3's record-only schedule, v1.3) fragment 0 gives the ID, as no beacon is sent. With `codebook` (the
    site's map, `receiver.codebook`) a capture whose chips are a stretch of one map luminaire's cycle names it
    while the track has no ID yet (SPEC §3.5).
    """

    ids: dict[int, int] = field(default_factory=dict)
    assembler: RecordAssembler = field(default_factory=RecordAssembler)
    record: LocationRecord | None = None
    captures: int = 0
    stitcher: FragmentStitcher = field(default_factory=FragmentStitcher)
    cycle: CycleStitcher | None = None  # captures placed by their times (needs the site's burst, chunk, rate)
    fold: BeaconFold | None = None  # a long-burst site's windows folded onto the beacon unit (receiver.folding)
    foreign_records: int = 0  # whole records whose ID is not the track's (refused: the tracker mixed luminaires)
    codebook: Codebook | None = None  # the site's map as light (SPEC §3.5): names a capture from any of its chips
    map_ids: int = 0  # captures the codebook named

    def add(self, decoded: CaptureDecode) -> None:
        """Fold one capture's frames in."""
        self.captures += 1
        stitched = self.stitcher.add(decoded.chip_values)
        weak: set[int] = set()  # ids of frames stitched by time over seams a slipped capture agrees with: no ID
        if self.cycle is not None:
            timed = self.cycle.add(decoded.t_first_chip_s, decoded.chip_values)
            weak = {id(f) for f in timed if (f.frame_type, f.payload, f.short) in self.cycle.weak}
            stitched += timed
        if self.fold is not None:
            stitched += self.fold.add(decoded.t_first_chip_s, decoded.chip_values)
        record_only = self.cycle is not None and self.cycle.burst == 0
        if self.codebook is not None and self.luminaire_id is None and decoded.chip_values:
            named = self.codebook.identify(decoded.chip_values)
            if named is not None:
                self.ids[named] = self.ids.get(named, 0) + 1
                self.map_ids += 1
        for frame in decoded.frames + tuple(stitched):
            luminaire_id = frame.luminaire_id
            if record_only and frame.frame_type == FrameType.FRAGMENT and id(frame) not in weak:
                luminaire_id = fragment_id(frame.payload)
            if luminaire_id is not None:
                self.ids[luminaire_id] = self.ids.get(luminaire_id, 0) + 1
            if frame.frame_type == FrameType.FRAGMENT:
                got = self.assembler.add(frame.payload)
                if got is not None and (not self.ids or got.luminaire_id == self.luminaire_id):
                    self.record = got
                elif got is not None:  # another luminaire's captures in this track gave its own whole record
                    self.foreign_records += 1

    @property
    def luminaire_id(self) -> int | None:
        """The most often seen beacon ID, or the record's."""
        if self.ids:
            return max(self.ids, key=self.ids.get)
        return self.record.luminaire_id if self.record else None
