"""Stage 7, frequency: a frequency beacon's fringes (SPEC §5.3, Luxapose style) -> its frequency in Hz.

The rows sample the light at the row rate. On a phone photo the bias, not the noise, limits the estimate: the
lamp's core saturates, so a row's level crosses half-scale when the light is a small, brightness-dependent part
of the way up its ramp, and the rows at the rim (short chords, glow, the disc's edge cutting a pulse) move the
edges by a row or more. So only the lamp's interior rows are used (chord >= 60 % of the widest), cut between the
middles of the first and last two level runs (the first and last edges may be the rim, not the light); on those,
the coarse peak of a zero-padded periodogram is refined by the least-squares fit of a periodic signal with every
harmonic below the row Nyquist (the maximum likelihood frequency in white noise, any pulse shape), and the
interior edges' timing gives an independent estimate: when the two disagree by more than half the 1 % budget
the window holds too few clean periods and no frequency is given; nor when the Cramér–Rao bound of the fit
(its residual taken as the noise) exceeds a quarter of that budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

INTERIOR_CHORD = 0.6  # rows with a chord of at least this share of the widest one are the lamp's interior
HARMONIC_BAND = 0.48  # the periodic model's harmonics up to this share of the row rate (below its Nyquist)
AGREE_REL = 0.005  # the fit and the edge timing must agree within this (half the 1 % target)
CRB_MAX_REL = 0.0025  # and the bound must be a quarter of the 1 % target or less (1 % = 4 sigma)
MIN_SAMPLES = 16


@dataclass(frozen=True)
class FrequencyEstimate:
    """A beacon's frequency (Hz), its peak-to-floor ratio (dB), the samples used, the Cramér–Rao bound of the
    frequency (1 sigma, Hz, from the fit's own residual as the noise) and the edge-timing estimate (Hz)."""

    freq_hz: float
    snr_db: float
    samples: int
    crb_hz: float = float("nan")
    edge_hz: float | None = None


def interior_rows(level: np.ndarray, chord_px: np.ndarray | None = None, share: float = INTERIOR_CHORD) -> np.ndarray:
    """The longest run of finite samples whose chord (pixels of the lamp in that row) is at least `share` of the
    widest: the rows at the rim carry shortened, glow-dominated copies of the light with shifted edges."""
    x = np.asarray(level, dtype=float)
    ok = np.isfinite(x)
    if chord_px is not None and ok.any():
        w = np.asarray(chord_px, dtype=float)
        ok &= w >= share * w[ok].max()
    if not ok.any():
        return x[:0]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return x[starts[k]:ends[k]]


def level_crossings(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sub-row times (in rows) where the level crosses half-way between its low and high (2nd and 98th
    percentiles), and whether each one rises."""
    lo, hi = np.percentile(x, [2, 98])
    th = 0.5 * (lo + hi)
    above = x > th
    i = np.flatnonzero(above[1:] != above[:-1])
    return i + (th - x[i]) / (x[i + 1] - x[i]), x[i + 1] > x[i]


def edge_frequency(crossings: np.ndarray, rising: np.ndarray, row_time_s: float) -> float | None:
    """Frequency from interior edge times: each crossing half a period after the one before; rising and
    falling edges with their own offset (any duty, any saturation widening), one common period (LS)."""
    if len(crossings) < 3:
        return None
    m = np.arange(len(crossings), dtype=float)
    A = np.stack([np.ones_like(m), rising.astype(float), m], 1)
    coef, *_ = np.linalg.lstsq(A, crossings, rcond=None)
    return None if coef[2] <= 0 else float(1.0 / (2 * coef[2] * row_time_s))


def _design(t: np.ndarray, f: float, n_harmonics: int) -> np.ndarray:
    """Columns of a periodic signal of fundamental f on a straight baseline: offset, slope, cos/sin per harmonic."""
    w = 2 * np.pi * f * t
    h = np.arange(1, n_harmonics + 1)[None, :] * w[:, None]
    tc = (t - t.mean()) / max(np.ptp(t), 1e-12)
    return np.hstack([np.ones((t.size, 1)), tc[:, None], np.cos(h), np.sin(h)])


def _fit(x: np.ndarray, t: np.ndarray, f: float, n_harmonics: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares fit of the periodic model at f: (design, coefficients, residual)."""
    A = _design(t, f, n_harmonics)
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return A, coef, x - A @ coef


def frequency_crb(x: np.ndarray, t: np.ndarray, f: float, n_harmonics: int) -> float:
    """Cramér–Rao bound (1 sigma, Hz) of f in the periodic model, the residual taken as white noise: the
    derivative of the fitted signal with respect to f, less what the other parameters can absorb."""
    A, coef, r = _fit(x, t, f, n_harmonics)
    h = np.arange(1, n_harmonics + 1)
    a, b = coef[2:2 + n_harmonics], coef[2 + n_harmonics:]
    ph = 2 * np.pi * f * t[:, None] * h[None, :]
    d = (2 * np.pi * (t - t.mean())[:, None] * h[None, :] * (-a * np.sin(ph) + b * np.cos(ph))).sum(1)
    d_perp = d - A @ np.linalg.lstsq(A, d, rcond=None)[0]
    dof = max(x.size - A.shape[1] - 1, 1)
    info = float(d_perp @ d_perp) / max(float(r @ r) / dof, 1e-12)
    return float(1.0 / np.sqrt(info)) if info > 0 else float("inf")


def _between_runs(x: np.ndarray, crossings: np.ndarray) -> np.ndarray:
    """The samples from the middle of the first level run to the middle of the last: the first and last
    crossings may be the lamp's rim, not an edge of its light."""
    if len(crossings) < 4:
        return x
    a = int(np.floor(0.5 * (crossings[0] + crossings[1])))
    b = int(np.ceil(0.5 * (crossings[-2] + crossings[-1])))
    return x[a:b + 1]


def estimate_frequency(level: np.ndarray, row_time_s: float, f_min_hz: float = 200.0,
                       f_max_hz: float | None = None, chord_px: np.ndarray | None = None) -> FrequencyEstimate | None:
    """The strongest tone of a row signal between f_min and f_max (default: 0.45 of the row rate); `chord_px`
    (the lamp's pixels in each row, aligned with `level`) keeps the rim's rows out. None when the signal is too
    short or flat, when the fit and the edge timing disagree, or when the bound exceeds CRB_MAX_REL."""
    x = interior_rows(level, chord_px)
    if x.size < MIN_SAMPLES or not np.ptp(x) > 0:
        return None
    crossings, rising = level_crossings(x)
    x = _between_runs(x, crossings)
    n = x.size
    if n < MIN_SAMPLES:
        return None
    x = x - x.mean()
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
    harmonics = int(max(1, min(HARMONIC_BAND * f_row // max(f0, 1.0), (n - 3) // 6)))
    cost = lambda f: float(np.sum(_fit(x, t, f, harmonics)[2] ** 2))  # noqa: E731
    grid = np.linspace(max(f0 - bin_hz, f_min_hz), f0 + bin_hz, 41)
    g = int(np.argmin([cost(f) for f in grid]))
    res = minimize_scalar(cost, bounds=(grid[max(g - 1, 0)], grid[min(g + 1, len(grid) - 1)]), method="bounded",
                          options={"xatol": 1e-5 * bin_hz})
    f = float(res.x)
    inner = (crossings > crossings[0]) & (crossings < crossings[-1]) if len(crossings) else crossings.astype(bool)
    f_edge = edge_frequency(crossings[inner], rising[inner], row_time_s)
    if f_edge is not None and abs(f / f_edge - 1) > AGREE_REL:
        return None
    crb = frequency_crb(x, t, f, harmonics)
    if not crb <= CRB_MAX_REL * f:
        return None
    floor = float(np.median(spec[band])) + 1e-12
    return FrequencyEstimate(f, float(10 * np.log10(spec[k] / floor)), n, crb, f_edge)
