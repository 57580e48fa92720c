"""IDs from several short windows of one long burst: the beacon train folded by the captures' times.

In a SPEC §3.4 long burst the short beacons repeat back to back, so for most of the cycle (0.3 s a burst with
`burst 255`) the light is one 60-chip unit over and over. A luminaire spanning fewer than about 120 rows gives
windows of fewer than 60 chips, which never hold a whole unit; but the captures are dated (`t_first_chip_s`,
from the readout start a phone reports) and the luminaire's chip clock is known within ±`CLOCK_PPM` of its
nominal period, so capture k's chip j is chip `x_k + j` of the luminaire's clock and sits at `(x_k + j) mod 60`
in the unit. Folded there, a few windows cover the unit.

The fold is built from the newest capture back, one older capture at a time while it agrees, under each clock
hypothesis; windows from another burst (its train is shifted by the fragment and the long BEACON between) or
over the fragment disagree and end the fold. A unit is decoded only if every chip seen twice agrees, at least
`MIN_SHARED` chips were seen by two captures (the evidence that the windows are of one train and the clock
hypothesis right), every position is covered, and the beacon then passes its delimiter, Manchester, CRC8 and
ID-range checks. Only for luminaires whose site sends long bursts (`long_burst`): in a v1 schedule the unit
before a beacon is a fragment and nothing repeats.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from arclight.protocol.decoder import DecodedFrame, decode_chips
from arclight.receiver.cyclic import UNIT
from arclight.receiver.timeline import CLOCK_PPM, PHASE_TOLERANCE  # the same clocks, the same chip grids

PPM_STEP = 5.0  # hypotheses: 0.1 chip of drift across KEEP captures at 30 fps
MIN_SHARED = 16  # chips seen by two captures, all agreeing
EDGE = 1  # chips dropped at each end of a window (partly exposed rows)
KEEP = 12  # newest captures folded


@dataclass
class BeaconFold:
    """One luminaire's dated windows folded onto the 60-chip beacon unit; `add` returns IDs newly decoded."""

    chip_period_s: float  # nominal
    windows: list[tuple[float, np.ndarray]] = field(default_factory=list)
    given: set[bytes] = field(default_factory=set)

    def add(self, t_first_chip_s: float | None, chips: tuple[int, ...]) -> list[DecodedFrame]:
        """Fold in one capture's dated chips; the short beacons the fold decodes that it has not given before."""
        if t_first_chip_s is None or len(chips) < 2 * EDGE + 2:
            return []
        self.windows = [*self.windows[-(KEEP - 1):],
                        (t_first_chip_s + EDGE * self.chip_period_s, np.array(chips[EDGE:len(chips) - EDGE], np.int8))]
        if len(self.windows) < 2:
            return []
        units = {}
        for shifts in self._placements():
            unit = self._fold(shifts)
            if unit is not None:
                for f in decode_chips(np.concatenate([unit, unit]).tolist()):
                    if f.short and f.start < UNIT:
                        units[f.payload] = f
        if len(units) != 1:  # none, or clock hypotheses that disagree: nothing is given
            return []
        (payload, f), = units.items()
        if payload in self.given:
            return []
        self.given.add(payload)
        return [DecodedFrame(f.frame_type, payload, f.start, f.end, True)]

    def _placements(self) -> list[tuple[int, ...]]:
        """Per clock hypothesis, each window's first chip in whole chips after the newest's, newest first, as far
        back as the windows stay on the hypothesis's chip grid; each distinct placement once."""
        t = np.array([w[0] for w in reversed(self.windows)]) - self.windows[-1][0]
        x = t[None, :] / (self.chip_period_s * (1 + _EPS[:, None]))
        k = np.round(x).astype(np.int64)
        off = np.abs(x - k) > PHASE_TOLERANCE
        n_on = np.where(off.any(1), off.argmax(1), t.size)  # windows on the grid before the first that is off
        return sorted({tuple(k[h, : n_on[h]]) for h in range(k.shape[0]) if n_on[h] >= 2})

    def _fold(self, shifts: tuple[int, ...]) -> np.ndarray | None:
        """The unit folded from the newest windows back while they agree (None: no complete, confirmed unit)."""
        ones = np.zeros(UNIT, np.int32)
        seen = np.zeros(UNIT, np.int32)
        shared = 0
        for k, (_, chips) in zip(shifts, reversed(self.windows), strict=False):
            pos = (k + np.arange(chips.size)) % UNIT
            o = np.bincount(pos, chips, UNIT).astype(np.int32)
            s = np.bincount(pos, minlength=UNIT).astype(np.int32)
            both = (seen > 0) & (s > 0)
            # every chip already folded must agree with this window's, and the window with itself (wider than 60)
            if np.any(((o > 0) & (o < s)) | (both & ((ones > 0) != (o > 0)))):
                break
            shared += int(np.minimum(seen, s)[both].sum())
            ones += o
            seen += s
        if shared < MIN_SHARED or not np.all(seen > 0):
            return None
        return (ones > 0).astype(np.int8)


_EPS = np.arange(-CLOCK_PPM, CLOCK_PPM + PPM_STEP / 2, PPM_STEP) * 1e-6  # clock offsets tried
