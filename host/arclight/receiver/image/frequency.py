"""Stage 7, frequency: a frequency beacon's fringes (SPEC §5.3, Luxapose style) -> its frequency in Hz.

The rows sample the light at the row rate; the fundamental of the lamp's square wave is the periodogram's
peak. The coarse peak of a zero-padded FFT is refined by a least-squares fit of a periodic signal (offset and up
to 15 harmonics: the maximum likelihood frequency in white noise), so a window of a few periods still gives
well under 1 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar


@dataclass(frozen=True)
class FrequencyEstimate:
    """A beacon's frequency (Hz), its peak-to-floor ratio (dB), and the samples used."""

    freq_hz: float
    snr_db: float
    samples: int


def _residual(x: np.ndarray, t: np.ndarray, f: float, n_harmonics: int) -> float:
    """Least-squares residual of a periodic signal of fundamental f (offset + `n_harmonics` harmonics, each
    with a linear amplitude drift across the lamp's rows): any pulse shape the exposure and saturation give a
    square wave, and the lamp's brightness falling off towards its rim; unbiased over a few periods."""
    w = 2 * np.pi * f * t
    tc = (t - t.mean()) / max(np.ptp(t), 1e-12)
    cols = [np.ones_like(t), tc]
    for h in range(1, n_harmonics + 1):
        cols += [np.cos(h * w), np.sin(h * w), tc * np.cos(h * w), tc * np.sin(h * w)]
    A = np.stack(cols, 1)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    r = x - A @ coef
    return float(r @ r)


def estimate_frequency(level: np.ndarray, row_time_s: float, f_min_hz: float = 200.0,
                       f_max_hz: float | None = None) -> FrequencyEstimate | None:
    """The strongest tone of a row signal between f_min and f_max (default: 0.45 of the row rate)."""
    x = np.asarray(level, dtype=float)
    x = x[np.isfinite(x)]
    trim = x.size // 20  # the lamp's first and last rows (rim, glow) carry a weaker copy of the tone
    x = x[trim: x.size - trim]
    n = x.size
    if n < 16:
        return None
    x = x - x.mean()
    if not np.any(x):
        return None
    f_row = 1.0 / row_time_s
    f_max = f_max_hz or 0.45 * f_row
    pad = 1 << int(np.ceil(np.log2(n * 16)))
    spec = np.abs(np.fft.rfft(x * np.hanning(n), pad)) ** 2
    freqs = np.fft.rfftfreq(pad, row_time_s)
    band = (freqs >= f_min_hz) & (freqs <= f_max)
    if not band.any():
        return None
    k = int(np.flatnonzero(band)[np.argmax(spec[band])])
    f0 = freqs[k]
    t = np.arange(n) * row_time_s
    bin_hz = f_row / n
    harmonics = int(max(1, min(15, (0.45 * f_row) // max(f0, 1.0), (n - 3) // 8)))
    cost = lambda f: _residual(x, t, f, harmonics)  # noqa: E731
    grid = np.linspace(max(f0 - bin_hz, f_min_hz), f0 + bin_hz, 41)
    g = int(np.argmin([cost(f) for f in grid]))
    res = minimize_scalar(cost, bounds=(grid[max(g - 1, 0)], grid[min(g + 1, len(grid) - 1)]), method="bounded",
                          options={"xatol": 1e-5 * bin_hz})
    f = float(res.x)
    floor = float(np.median(spec[band])) + 1e-12
    return FrequencyEstimate(f, float(10 * np.log10(spec[k] / floor)), n)
