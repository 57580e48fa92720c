"""Chips from rows by sequence detection: the exposure's inter-symbol interference modelled, Viterbi over chips.

Row i integrates the light over `[i, i + e]` (in row times, `e = t_exp / t_row`); chip k starts at
`tau0 + k·rho` (`rho` rows per chip). With SPEC §4 dimming an ON chip is lit for the first `w_on` of its length
and an OFF chip for the first `w_off`, so a row's level is linear in the chips it overlaps:

    y_i = a + b·(base_i + sum_k c_k·g_ik)

(`g_ik` = the row's overlap with chip k's ON pulse minus its OFF pulse, over `e`). Chips hold run lengths of at
most 3 (SPEC §1.1, §2.1), which the trellis enforces; its state is the last three chips, so a row may overlap
four chips (`e` up to about `2·rho`). The chip clock (`rho` within ±3 % of nominal), its phase and the
dimming's pulse width are unknown to a camera: they are hypotheses, the one whose best path leaves the least
residual wins. Gain `a`, `b` are fitted by least squares on the decided chips (decision-directed).
NaN rows carry no information and are skipped.

The search is staged so that it costs about as much as the threshold decoder's tries (a few ms per region):
every clock candidate x shape x every other of PHASES phases on at most FIRST_PASS_ROWS middle rows, then the
phases beside the best, then one pass over every row for the KEEP_HYPOTHESES likeliest. The trellis runs
compiled (numba, cached beside this file after the first call).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from scipy.signal import ZoomFFT

MEMORY = 3  # chips of trellis state: a row may overlap MEMORY + 1 chips
MAX_RUN = 3  # longest run of equal chips on the light (the delimiters' code violation)
PULSE_SHAPES = ((0.2, 0.0), (0.6, 0.0), (1.0, 0.0), (1.0, 0.4), (1.0, 0.8))  # (w_on, w_off) / chip: dim 10..90 %
PHASES = 8  # chip phases tried per shape
KEEP_COARSE = 8  # hypotheses on every other phase whose neighbours are tried too
KEEP_HYPOTHESES = 16  # ranked on the first pass's rows, then decided over every row
FIRST_PASS_ROWS = 96  # rows the hypotheses are ranked on (the middle ones)
CLOCK_TOLERANCE = 0.03  # SPEC §1.2


@dataclass(frozen=True)
class ChipEstimate:
    """Chips decided on a grid: chip k starts `first_chip_row + k·rows_per_chip` rows after row 0's start."""

    chips: tuple[int, ...]
    first_chip_row: float
    rows_per_chip: float
    residual_rms: float  # in the rows' units
    contrast: float  # b·(w_on − w_off): the ON−OFF step in the rows' units


@njit(cache=True)
def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


@njit(cache=True)
def _row_model(n: int, e: float, rho: float, tau0: float, w_on: float, w_off: float, k_last: np.ndarray,
               g: np.ndarray, base: np.ndarray) -> int:
    """Per row: the chip the row ends in, the g of it and the MEMORY chips before (oldest first), and base;
    filled into `k_last` (n,), `g` (n, MEMORY+1), `base` (n,). Returns the chip count K."""
    for i in range(n):
        kl = int(np.floor((i + e - tau0) / rho - 1e-9))
        kf = int(np.floor((i - tau0) / rho))
        k_last[i] = kl
        g[i, :] = 0.0
        level = 0.0
        for m in range(kl - kf + 1):  # chips kl - m
            s = tau0 + (kl - m) * rho
            on = _overlap(i, i + e, s, s + w_on * rho) / e
            off = _overlap(i, i + e, s, s + w_off * rho) / e
            level += off
            if m <= MEMORY:
                g[i, MEMORY - m] = on - off
            else:  # older than the trellis remembers: its expected value
                level += 0.5 * (on - off)
        base[i] = level
    return max(k_last[n - 1], 0) + 1


@njit(cache=True)
def _viterbi(cost: np.ndarray, k_count: int, chips: np.ndarray) -> None:
    """Best chip path through costs (K, 16) of combos (oldest chip the high bit) into `chips` (K,)."""
    states = 1 << MEMORY
    path = np.zeros(states)
    new = np.empty(states)
    back = np.empty((k_count, states), dtype=np.int8)
    for k in range(k_count):
        for s in range(states):
            c0 = path[s >> 1] + cost[k, s]
            c1 = path[(s >> 1) + (states >> 1)] + cost[k, s + states]
            back[k, s] = c1 < c0
            new[s] = min(c0, c1)
        path[:] = new
    state = int(np.argmin(path))
    for k in range(k_count - 1, -1, -1):
        chips[k] = state & 1
        state = (state >> 1) + back[k, state] * (states >> 1)


@njit(cache=True)
def _level(chips: np.ndarray, kl: int, g: np.ndarray, base: float) -> float:
    """Model light level of a row ending in chip `kl` for decided chips (before chip 0: their mean)."""
    level = base
    for j in range(MEMORY + 1):
        k = kl - MEMORY + j
        level += g[j] * (chips[k] if k >= 0 else 0.5)
    return level


@njit(cache=True)
def _fit_gain(y: np.ndarray, ok: np.ndarray, k_last: np.ndarray, g: np.ndarray, base: np.ndarray,
              chips: np.ndarray) -> tuple[float, float, float]:
    """Least-squares a, b of y = a + b·L over the usable rows, and the residual sum of squares."""
    n = sl = sy = sll = sly = 0.0
    for i in range(y.size):
        if ok[i]:
            lv = _level(chips, k_last[i], g[i], base[i])
            n += 1.0
            sl += lv
            sy += y[i]
            sll += lv * lv
            sly += lv * y[i]
    den = n * sll - sl * sl
    b = (n * sly - sl * sy) / den if den > 1e-12 else 0.0
    a = (sy - b * sl) / n
    res = 0.0
    for i in range(y.size):
        if ok[i]:
            r = y[i] - a - b * _level(chips, k_last[i], g[i], base[i])
            res += r * r
    return a, b, res


@njit(cache=True)
def _detect(y: np.ndarray, ok: np.ndarray, e: float, rho: np.ndarray, tau0: np.ndarray, w_on: np.ndarray,
            w_off: np.ndarray, a: np.ndarray, b: np.ndarray, init: bool, chips: np.ndarray) -> np.ndarray:
    """One decision-directed pass per hypothesis: chip costs under gains `a`, `b` (fitted to the rows' spread
    first when `init`), Viterbi, gains refitted. Updates a, b and chips (H, K) in place; returns residuals."""
    n = y.size
    mean = y[ok].mean()
    spread = np.sqrt(((y[ok] - mean) ** 2).mean())
    k_last = np.empty(n, dtype=np.int64)
    g = np.empty((n, MEMORY + 1))
    base = np.empty(n)
    res = np.empty(rho.size)
    cost = np.empty((chips.shape[1], 1 << (MEMORY + 1)))
    pred = np.empty(1 << (MEMORY + 1))
    for h in range(rho.size):
        k_count = _row_model(n, e, rho[h], tau0[h], w_on[h], w_off[h], k_last, g, base)
        if init:
            m = sm = sv = 0.0
            for i in range(n):
                if ok[i]:
                    m += 1.0
                    sm += base[i] + 0.5 * g[i].sum()
                    gg = 0.0  # (g[i] * g[i]).sum() without a temporary array per row (the same sum, in order)
                    for j in range(MEMORY + 1):
                        gg += g[i, j] * g[i, j]
                    sv += 0.25 * gg
            b[h] = spread / np.sqrt(max(sv / m, 1e-12))
            a[h] = mean - b[h] * sm / m
        cost[:k_count] = 0.0
        for i in range(n):
            if ok[i]:
                k = max(k_last[i], 0)
                pred[0] = y[i] - a[h] - b[h] * base[i]  # the row's residual under each combo of its chips
                for bit in range(MEMORY + 1):  # combo bit `bit` is chip k - bit, g column MEMORY - bit
                    step = b[h] * g[i, MEMORY - bit]
                    for c in range(1 << bit):
                        pred[c + (1 << bit)] = pred[c] - step
                for c in range(1 << (MEMORY + 1)):
                    cost[k, c] += pred[c] * pred[c]
        cost[:k_count, 0] = np.inf  # a run of MEMORY + 1 equal chips: longer than MAX_RUN
        cost[:k_count, (1 << (MEMORY + 1)) - 1] = np.inf
        _viterbi(cost, k_count, chips[h])
        a[h], b[h], res[h] = _fit_gain(y, ok, k_last, g, base, chips[h])
    return res


def clock_candidates(y: np.ndarray, ok: np.ndarray, nominal: float, tolerance: float = CLOCK_TOLERANCE,
                     count: int = 3) -> np.ndarray:
    """Rows per chip worth trying: the strongest lines of the rows' edge energy within `tolerance` of `nominal`.

    A frame repeating every n chips puts lines 1/n beside the chip rate, and at about one row per chip the line
    aliases near DC, so the few strongest local maxima are returned (the sequence detector's residual decides).
    """
    d = np.abs(np.diff(y))
    good = ok[1:] & ok[:-1]
    d = np.where(good, d - d[good].mean(), 0.0)
    grid, zoom = _band(d.size, nominal, tolerance)
    power = np.abs(zoom(d))[::-1]  # the DFT on that band
    peak = np.nonzero((power[1:-1] >= power[:-2]) & (power[1:-1] >= power[2:]))[0] + 1
    best = peak[np.argsort(power[peak])[::-1][:count]]
    return grid[best] if best.size else np.array([nominal])


@lru_cache(maxsize=64)
def _band(n: int, nominal: float, tolerance: float) -> tuple[np.ndarray, ZoomFFT]:
    """The rows-per-chip grid (ascending) within `tolerance` of `nominal` for n edge samples, and scipy's zoom_fft
    on its frequencies, its chirps made once per size (a region spans the same rows capture after capture;
    building them cost as much as the transform). The grid is read-only."""
    n_steps = max(17, int(np.ceil(16 * tolerance * n / nominal)) * 2 + 1)
    f = np.linspace(1 - tolerance, 1 + tolerance, n_steps) / nominal  # cycles per row, the nominal in the middle
    grid = 1 / f[::-1]  # rows per chip, ascending
    grid.flags.writeable = False
    return grid, ZoomFFT(n, [float(f[0]), float(f[-1])], n_steps, fs=1.0, endpoint=True)


def _chip_count(n: int, e: float, rho: np.ndarray, tau0: np.ndarray) -> int:
    """Chips any row of n can touch under any of the hypotheses."""
    return int(np.floor((n - 1 + e - tau0.min()) / rho.min())) + 2


def _first_pass_rows(ok: np.ndarray) -> tuple[int, int]:
    """The rows the hypotheses are ranked on: at most FIRST_PASS_ROWS around the middle of the usable ones."""
    seen = np.flatnonzero(ok)
    lo, hi = int(seen[0]), int(seen[-1]) + 1
    if hi - lo <= FIRST_PASS_ROWS:
        return lo, hi
    mid = (lo + hi) // 2
    return mid - FIRST_PASS_ROWS // 2, mid + FIRST_PASS_ROWS // 2


def _pass(y: np.ndarray, ok: np.ndarray, e: float, rhos: np.ndarray, shapes: np.ndarray, grid: np.ndarray,
          shift: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One pass of hypotheses (clock, phase, shape indices) over rows whose first is `-shift` rows after row 0:
    residuals (inf where the gain is not positive), a, b."""
    rho = rhos[grid[:, 0]]
    tau0 = -rho * grid[:, 1] / PHASES + shift
    a, b = np.zeros(rho.size), np.zeros(rho.size)
    chips = np.zeros((rho.size, _chip_count(y.size, e, rho, tau0)), dtype=np.int8)
    res = _detect(y, ok, e, rho, tau0, shapes[grid[:, 2], 0], shapes[grid[:, 2], 1], a, b, True, chips)
    return np.where(b > 0, res, np.inf), a, b


def _likeliest(y: np.ndarray, ok: np.ndarray, e: float, rhos: np.ndarray, shapes: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The KEEP_HYPOTHESES likeliest (clock, phase, shape) on the first pass's rows, with their gains a, b: every
    other phase first, then the phases beside the KEEP_COARSE best."""
    lo, hi = _first_pass_rows(ok)
    coarse = _coarse_grid(rhos.size, len(shapes))
    res, a, b = _pass(y[lo:hi], ok[lo:hi], e, rhos, shapes, coarse, -lo)
    near = coarse[np.argsort(res)[:KEEP_COARSE]]
    fine = np.concatenate([near + [0, 1, 0], near - [0, 1, 0]]) % [rhos.size, PHASES, len(shapes)]
    fine = _unique_rows(fine, len(shapes))  # the phase wraps round the chip
    res_f, a_f, b_f = _pass(y[lo:hi], ok[lo:hi], e, rhos, shapes, fine, -lo)
    grid, res, a, b = (np.concatenate([u, v]) for u, v in ((coarse, fine), (res, res_f), (a, a_f), (b, b_f)))
    keep = np.argsort(res)[:KEEP_HYPOTHESES]
    return grid[keep], a[keep], b[keep]


@lru_cache(maxsize=16)
def _coarse_grid(clocks: int, shapes: int) -> np.ndarray:
    """Every (clock, phase, shape) index triple on every other phase, clock first (read-only: cached)."""
    grid = np.array([(r, p, s) for r in range(clocks) for p in range(0, PHASES, 2) for s in range(shapes)])
    grid.flags.writeable = False
    return grid


def _unique_rows(grid: np.ndarray, shapes: int) -> np.ndarray:
    """np.unique(grid, axis=0) of (clock, phase, shape) index triples (phase < PHASES, shape < `shapes`), from
    one integer key per row: the same sorted rows at a third of the cost."""
    key = np.unique((grid[:, 0] * PHASES + grid[:, 1]) * shapes + grid[:, 2])
    clock, rest = np.divmod(key, PHASES * shapes)
    return np.stack([clock, *np.divmod(rest, shapes)], axis=1)


def detect_chips(rows: np.ndarray, rows_per_chip: float, exposure_rows: float) -> ChipEstimate | None:
    """The most likely chip sequence under the exposure model, or None when rows carry no usable signal."""
    y = np.asarray(rows, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 8 or not rows_per_chip >= 0.5 or not 0 < exposure_rows <= (MEMORY + 1) * rows_per_chip:
        return None  # too few rows, chips unresolvable, or each row averages more chips than the trellis holds
    if np.ptp(y[ok]) <= 1e-9:
        return None
    y = np.where(ok, y, 0.0)
    rhos = np.unique(np.append(clock_candidates(y, ok, rows_per_chip), rows_per_chip))
    shapes = np.array(PULSE_SHAPES)
    grid, a, b = _likeliest(y, ok, exposure_rows, rhos, shapes)
    rho, tau0 = rhos[grid[:, 0]], -rhos[grid[:, 0]] * grid[:, 1] / PHASES
    chips = np.zeros((rho.size, _chip_count(y.size, exposure_rows, rho, tau0)), dtype=np.int8)
    res = _detect(y, ok, exposure_rows, rho, tau0, shapes[grid[:, 2], 0], shapes[grid[:, 2], 1], a, b, False, chips)
    best = int(np.argmin(np.where(b > 0, res, np.inf)))
    if not b[best] > 0:
        return None
    w_on, w_off = shapes[grid[best, 2]]
    seen = np.nonzero(ok)[0]  # chips no row saw are unconstrained: cut them
    k0 = max(0, int(np.floor((seen[0] - tau0[best]) / rho[best])))
    k1 = int(np.floor((seen[-1] + exposure_rows - tau0[best]) / rho[best] - 1e-9)) + 1
    return ChipEstimate(tuple(int(c) for c in chips[best, k0:k1]), float(tau0[best] + k0 * rho[best]),
                        float(rho[best]),
                        float(np.sqrt(res[best] / ok.sum())), float(b[best] * (w_on - w_off)))
