"""Stage 3, fringe: a region's rows -> the light's level per row, in readout order, and the chip clock.

Each row's value is a low quantile (ROW_QUANTILE, 0.3) of every pixel of the region in that row (every column,
not the middle one: robust to the bright strips and to the rim's blur), less the background. A row with too
few pixels is NaN. The chip clock is the nominal rate (SPEC §1.2 default) unless the run lengths say otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from arclight.camera.model import Shutter
from arclight.protocol.decoder import percentile_sorted
from arclight.receiver.image.regions import Region

DEFAULT_CHIP_RATE = 50_000.0


@dataclass(frozen=True)
class RowSignal:
    """One region's fringe signal: image rows (readout order), level per row (DN above background)."""

    rows: np.ndarray  # image row index of each sample, in readout order
    level: np.ndarray  # float, NaN where the row has too few pixels
    t_first_s: float  # exposure start of rows[0] relative to the capture's first read row

    def contiguous(self) -> tuple[np.ndarray, np.ndarray]:
        """The longest run of finite samples: (rows, levels)."""
        ok = np.isfinite(self.level)
        if not ok.any():
            return self.rows[:0], self.level[:0]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        starts, ends = edges[::2], edges[1::2]
        k = int(np.argmax(ends - starts))
        return self.rows[starts[k]:ends[k]], self.level[starts[k]:ends[k]]


# of each row's pixels: the row's level. Below the median, because a row's bright minority (a strip lit by
# the pattern, most of a row where a strip runs along it or an occluder hides the rest) must not set it: on
# rendered S4 single captures with long bursts, 0.3 against the median: an occluder over a third of the lamp
# 1.00 / 1.00 at 140 / 200 rows (0.83 / 0.75), dim 90 at 140 rows 0.42 (0.08), the other conditions alike
ROW_QUANTILE = 0.3


def row_signal(grey: np.ndarray, region: Region, shutter: Shutter, height_px: int,
               min_pixels: int = 3, row0: int = 0) -> RowSignal:
    """Per-row quantile (ROW_QUANTILE) over the region's pixels (trimmed by one pixel at each end of the row);
    `row0` is the image row of the array's row 0 (when `grey` is a crop)."""
    x0, y0, x1, y1 = region.box
    roi = np.ascontiguousarray(grey[y0:y1, x0:x1], dtype=np.float32)
    # the rows' trims compiled, their sort numpy's (vectorised: a compiled sort or selection per row costs 2-4 x)
    trimmed, counts = _trimmed_rows(roi, np.ascontiguousarray(region.mask))
    level = _row_quantiles(np.sort(trimmed, axis=1), counts, ROW_QUANTILE, np.float32(region.background_dn),
                           min_pixels)
    rows = np.arange(y0, y1) + row0
    if shutter.readout == "bottom-up":
        rows, level = rows[::-1], level[::-1]
    t_first = float(shutter.row_start_s(rows[:1], height_px)[0])
    return RowSignal(rows, level, t_first)


@njit(cache=True)
def _trimmed_rows(roi: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The masked pixels less the first and last of each run (the others -inf, which sorts first), and how
    many each row keeps."""
    h, w = roi.shape
    out = np.full((h, w), -np.inf, dtype=np.float32)
    counts = np.zeros(h, dtype=np.int64)
    for i in range(h):
        for j in range(1, w - 1):
            if mask[i, j] and mask[i, j - 1] and mask[i, j + 1]:
                out[i, j] = roi[i, j]
                counts[i] += 1
    return out, counts


@njit(cache=True)
def _row_quantiles(srt: np.ndarray, counts: np.ndarray, q: float, background: np.float32,
                   min_pixels: int) -> np.ndarray:
    """Per sorted row the q-quantile (numpy's linear one) of its last `counts` values (float32, as the pixels),
    less `background`; NaN where fewer than `min_pixels`."""
    h, w = srt.shape
    out = np.empty(h, dtype=np.float32)
    for i in range(h):
        n = counts[i]
        if n < min_pixels:
            out[i] = np.nan
            continue
        if n == 0:
            out[i] = np.float32(0.0) - background
            continue
        pos = q * (n - 1)
        frac = np.float32(pos - math.floor(pos))
        a, b = srt[i, w - n + int(math.floor(pos))], srt[i, w - n + int(math.ceil(pos))]
        out[i] = a + frac * (b - a) - background
    return out


def normalised(level: np.ndarray) -> np.ndarray:
    """Levels scaled so OFF ~ 0 and ON ~ 1 from the signal's own histogram (survives dimming and ambient)."""
    finite = level[np.isfinite(level)]
    if finite.size == 0:
        return level
    finite = np.sort(finite)
    lo, hi = percentile_sorted(finite, 3), percentile_sorted(finite, 97)
    return (level - lo) / max(hi - lo, 1e-6)


def estimate_rows_per_chip(level: np.ndarray) -> float | None:
    """Rows per chip from the run lengths of the thresholded signal (Manchester runs are 1, 2 or 3 chips)."""
    x = normalised(level)
    x = x[np.isfinite(x)]
    if x.size < 16:
        return None
    b = x > 0.5
    edges = np.flatnonzero(b[1:] != b[:-1]) + 1
    runs = np.diff(edges)
    if runs.size < 6:
        return None
    one = percentile_sorted(np.sort(runs), 25)
    near = runs[(runs > 0.6 * one) & (runs < 1.5 * one)]
    return float(near.mean()) if near.size else float(one)


def candidate_rows_per_chip(shutter: Shutter, level: np.ndarray, chip_rates: tuple[float, ...] = ()) -> list[float]:
    """Rows-per-chip values to try: the given/default chip rates, then the run-length estimate."""
    rates = chip_rates or (DEFAULT_CHIP_RATE,)
    out = [1.0 / (r * shutter.row_time_s) for r in rates]
    est = estimate_rows_per_chip(level)
    if est is not None and all(abs(est / c - 1) > 0.03 for c in out):
        out.append(est)
    return out


def chip_matched(level: np.ndarray, rows_per_chip: float, shutter: Shutter) -> np.ndarray | None:
    """The row signal through a moving sum that, with the exposure, spans one chip: dimming's short pulses
    (SPEC §4: an ON chip lit for its first w_on cycles) then cross the threshold one chip apart, whatever
    w_on is. None when the exposure already spans a chip."""
    k = int(round(rows_per_chip - shutter.exposure_s / shutter.row_time_s)) + 1
    if k < 2 or level.size < 4 * k:
        return None
    c = np.cumsum(np.concatenate([[0.0], level]))
    return (c[k:] - c[:-k]) / k


@lru_cache(maxsize=64)
def _sample_times(rows: int, oversample: int) -> np.ndarray:
    """The oversampled signal's sample times in rows (read-only: cached per size)."""
    t = (np.arange(rows * oversample) + 0.5) / oversample - 0.5
    t.flags.writeable = False
    return t


def duty_balanced(level: np.ndarray, oversample: int = 4) -> np.ndarray | None:
    """A saturation and pulse-shape equaliser: the row signal re-drawn as a clean two-level signal whose
    ON and OFF runs are corrected by the same offset, oversampled `oversample` times.

    Saturated rows, blooming and dimming's short pulses widen every ON run and narrow every OFF run by one
    amount (a threshold crossing moves the same way at each edge). Manchester is balanced (ON and OFF runs
    have the same mix of 1, 2 and 3 chips), so half the difference of the mean ON and OFF runs is that
    amount; it is taken off each edge. Decode the result with `oversample` times the rows per chip."""
    x = np.asarray(level, dtype=float)
    if x.size < 16 or not np.all(np.isfinite(x)):
        return None
    xs = np.sort(x)
    lo, hi = percentile_sorted(xs, 5), percentile_sorted(xs, 95)
    if hi - lo <= 0:
        return None
    y = x - 0.5 * (lo + hi)
    state = y >= 0
    idx = np.flatnonzero(state[1:] != state[:-1])
    if idx.size < 8:
        return None
    cross = idx + y[idx] / (y[idx] - y[idx + 1])
    runs = np.diff(cross)
    on = state[idx[:-1] + 1]
    n_on = np.count_nonzero(on)
    if n_on < 3 or on.size - n_on < 3:
        return None
    delta = 0.5 * (runs[on].mean() - runs[~on].mean())
    # move every rising edge later and every falling edge earlier by delta / 2
    rising = state[idx + 1]
    cross = cross + np.where(rising, delta / 2, -delta / 2)
    if (cross[1:] <= cross[:-1]).any():  # an edge moved past the next
        return None
    k = np.searchsorted(cross, _sample_times(x.size, oversample))
    first = bool(state[0])
    out = np.where(k % 2 == 0, first, not first).astype(float)
    return out
