"""A camera's row time measured from its own fringe captures of luminaires sending at a known chip rate.

A phone's rolling-shutter row time is seldom published, and a calibration's nominal one can be off by more than
the fringe decoder's clock search (±3 %, SPEC §1.2's luminaire tolerance): then no chip is read and no luminaire
named. The light is its own ruler: Manchester chips at `rate` put a line in the rows' edge energy at one cycle
per chip, found here over a wide band around the nominal (`sequence.clock_candidates`, ±SPAN); a candidate counts
only where the sequence detector, refining it, decodes CRC-valid frames there. Row time = 1 / (rate x rows per
chip), the rows per chip the detector's. Over a pose's captures and luminaires: the median and its spread.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.receiver.fringes import chip_frames
from arclight.receiver.image.fringe import row_signal
from arclight.receiver.image.pipeline import Capture, region_crop
from arclight.receiver.image.regions import RegionParams, find_regions
from arclight.receiver.sequence import clock_candidates, detect_chips

SPAN = 0.5  # the band searched: the nominal rows per chip +-50 %
CANDIDATES = 6  # the strongest lines of the band tried
MIN_ROWS = 24  # fewer rows than about a frame's chips hold no frame to check a candidate by


@dataclass(frozen=True)
class RowTimeEstimate:
    """The measured row time over the fringe captures' luminaires that decoded."""

    row_time_s: float  # the median
    spread_s: float  # 1.4826 x their median absolute deviation (0 for one)
    decoded: int  # luminaire row signals (one luminaire in one capture) whose frames gave a row time
    tried: int  # luminaire row signals searched


def row_time_of(level: np.ndarray, rate_hz: float, nominal_row_s: float, exposure_s: float) -> float | None:
    """One luminaire's rows in one fringe capture -> the row time at which they decode into CRC-valid frames
    (the candidate with the most), or None."""
    y = np.asarray(level, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < MIN_ROWS:
        return None
    nominal = 1.0 / (rate_hz * nominal_row_s)
    best: tuple[int, float] | None = None
    for rpc in clock_candidates(np.where(ok, y, 0.0), ok, nominal, SPAN, CANDIDATES):
        t_row = 1.0 / (rate_hz * float(rpc))
        est = detect_chips(y, float(rpc), exposure_s / t_row)  # the clock's own decode (not the run lengths')
        frames = chip_frames(list(est.chips)) if est is not None else []
        if frames and (best is None or len(frames) > best[0]):
            best = (len(frames), 1.0 / (rate_hz * est.rows_per_chip))
    return None if best is None else best[1]


def measure_row_time(captures: list[Capture], rate_hz: float) -> RowTimeEstimate | None:
    """The row time over every luminaire of every fringe (short-exposure) capture; None when none decoded."""
    got, tried = [], 0
    for cap in captures:
        if cap.is_long:
            continue
        cam = cap.camera
        for region in find_regions(cap.image.grey, RegionParams()):
            crop = region_crop(cap, region)
            _, level = row_signal(crop.pixels, crop.region, cam.shutter, cam.height_px, row0=crop.y0).contiguous()
            tried += 1
            t = row_time_of(level, rate_hz, cam.shutter.row_time_s, cam.shutter.exposure_s)
            if t is not None:
                got.append(t)
    if not got:
        return None
    x = np.array(got)
    med = float(np.median(x))
    return RowTimeEstimate(med, 1.4826 * float(np.median(np.abs(x - med))), len(got), tried)
