"""Fringe decoding: one luminaire's rows in one capture -> frames; records assembled across captures.

Stacked on the protocol decoder (style principle 9): rows -> chips (`chips_from_samples`) -> frames
(`decode_chips`) -> records (`RecordAssembler`). A luminaire is tracked across captures by the caller (its
image position); this stage never raises on bad rows, it reports what it found.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from arclight.protocol.decoder import DecodedFrame, chips_from_samples, decode_chips
from arclight.protocol.frames import FrameType
from arclight.protocol.record import LocationRecord, RecordAssembler


@dataclass(frozen=True)
class CaptureDecode:
    """What one capture of one luminaire gave: its frames and the chip count recovered."""

    frames: tuple[DecodedFrame, ...]
    chips: int

    @property
    def beacon_ids(self) -> set[int]:
        """IDs of the beacons decoded."""
        return {f.luminaire_id for f in self.frames if f.luminaire_id is not None}


def decode_rows(rows: np.ndarray, rows_per_chip: float) -> CaptureDecode:
    """Frames in one luminaire's fringe rows, given the nominal rows per chip (row time x chip rate)."""
    chips = chips_from_samples(rows, rows_per_chip)
    return CaptureDecode(tuple(decode_chips(chips)), len(chips))


@dataclass
class LuminaireTrack:
    """One luminaire followed over captures: beacon IDs seen, record bytes assembled."""

    ids: dict[int, int] = field(default_factory=dict)
    assembler: RecordAssembler = field(default_factory=RecordAssembler)
    record: LocationRecord | None = None
    captures: int = 0

    def add(self, decoded: CaptureDecode) -> None:
        """Fold one capture's frames in."""
        self.captures += 1
        for frame in decoded.frames:
            if frame.luminaire_id is not None:
                self.ids[frame.luminaire_id] = self.ids.get(frame.luminaire_id, 0) + 1
            elif frame.frame_type == FrameType.FRAGMENT:
                got = self.assembler.add(frame.payload)
                if got is not None:
                    self.record = got

    @property
    def luminaire_id(self) -> int | None:
        """The most often seen beacon ID, or the record's."""
        if self.ids:
            return max(self.ids, key=self.ids.get)
        return self.record.luminaire_id if self.record else None
