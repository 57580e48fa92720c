"""Chips from rows by sequence detection: the exposure's inter-symbol interference modelled, Viterbi over chips.

Row i integrates the light over `[i, i + e]` (in row times, `e = t_exp / t_row`); chip k starts at
`tau0 + k·rho` (`rho` rows per chip). With SPEC §4 dimming an ON chip is lit for the first `w_on` of its length
and an OFF chip for the first `w_off`, so a row's level is linear in the chips it overlaps:

    y_i = a + b·(base_i + sum_k c_k·g_ik)

(`g_ik` = the row's overlap with chip k's ON pulse minus its OFF pulse, over `e`). Chips hold run lengths of at
most 3 (SPEC §1.1, §2.1), which the trellis enforces; its state is the last three chips, so a row may overlap
four chips (`e` up to about `2·rho`). The chip clock (`rho` within ±3 % of nominal), its phase and the
dimming's pulse width are unknown to a camera: they are hypotheses, the one whose best path leaves the least
residual wins. Gain `a`, `b` are fitted by least squares on the decided chips (decision-directed, twice).
NaN rows carry no information and are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MEMORY = 3  # chips of trellis state: a row may overlap MEMORY + 1 chips
MAX_RUN = 3  # longest run of equal chips on the light (the delimiters' code violation)
PULSE_SHAPES = ((0.2, 0.0), (0.6, 0.0), (1.0, 0.0), (1.0, 0.4), (1.0, 0.8))  # (w_on, w_off) / chip: dim 10..90 %
PHASES = 8  # chip phases tried per shape
KEEP_HYPOTHESES = 16  # of the first pass, refined by the second
CLOCK_TOLERANCE = 0.03  # SPEC §1.2


@dataclass(frozen=True)
class ChipEstimate:
    """Chips decided on a grid: chip k starts `first_chip_row + k·rows_per_chip` rows after row 0's start."""

    chips: tuple[int, ...]
    first_chip_row: float
    rows_per_chip: float
    residual_rms: float  # in the rows' units
    contrast: float  # b·(w_on − w_off): the ON−OFF step in the rows' units


def _overlap(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, np.minimum(a1, b1) - np.maximum(a0, b0))


def _row_model(n: int, e: float, rho: np.ndarray, tau0: np.ndarray, w_on: np.ndarray, w_off: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Per hypothesis and row: the chip the row ends in, the g of it and the MEMORY chips before, and base.

    Returns (k_last (H, n) int, g (H, n, MEMORY+1) oldest first, base (H, n), chip count K).
    """
    i = np.arange(n, dtype=float)[None, :]
    rho_, tau_ = rho[:, None], tau0[:, None]
    k_last = np.floor((i + e - tau_) / rho_ - 1e-9).astype(int)
    g = np.zeros(k_last.shape + (MEMORY + 1,))
    base = np.zeros(k_last.shape)
    k_first = np.floor((i - tau_) / rho_).astype(int)
    span = int((k_last - k_first).max()) + 1
    for m in range(span):  # chips k_last - m
        k = k_last - m
        s = tau_ + k * rho_
        on = _overlap(i, i + e, s, s + w_on[:, None] * rho_) / e
        off = _overlap(i, i + e, s, s + w_off[:, None] * rho_) / e
        base += off
        if m <= MEMORY:
            g[:, :, MEMORY - m] = on - off
        else:  # older than the trellis remembers: its expected value
            base += 0.5 * (on - off)
    return k_last, g, base, int(k_last.max()) + 1


_COMBOS = np.array([[(c >> (MEMORY - j)) & 1 for j in range(MEMORY + 1)] for c in range(1 << (MEMORY + 1))],
                   dtype=float)  # combo bits oldest first: (c_{k-3}, c_{k-2}, c_{k-1}, c_k)
_RUN_FORBIDDEN = np.array([len(set(row)) == 1 for row in _COMBOS.astype(int).tolist()])  # MAX_RUN + 1 equal


def _viterbi(chip_cost: np.ndarray) -> np.ndarray:
    """Best chip path per hypothesis through costs (H, K, 16) of combos; returns chips (H, K)."""
    h, k_count, _ = chip_cost.shape
    states = 1 << MEMORY
    cost = np.zeros((h, states))
    back = np.zeros((k_count, h, states), dtype=np.int8)
    s_new = np.arange(states)
    prev0, prev1 = s_new >> 1, (s_new >> 1) + (states >> 1)
    for k in range(k_count):
        c0 = cost[:, prev0] + chip_cost[:, k, s_new]
        c1 = cost[:, prev1] + chip_cost[:, k, s_new + states]
        back[k] = c1 < c0
        cost = np.minimum(c0, c1)
    chips = np.zeros((h, k_count), dtype=np.int8)
    state = np.argmin(cost, axis=1)
    rows = np.arange(h)
    for k in range(k_count - 1, -1, -1):
        chips[:, k] = state & 1
        x = back[k, rows, state]
        state = (state >> 1) + x * (states >> 1)
    return chips


def _levels(chips: np.ndarray, k_last: np.ndarray, g: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Model light level L (H, n) of each row for decided chips."""
    idx = k_last[:, :, None] - MEMORY + np.arange(MEMORY + 1)[None, None, :]
    c = chips[np.arange(chips.shape[0])[:, None, None], np.clip(idx, 0, chips.shape[1] - 1)]
    c = np.where(idx >= 0, c, 0.5)
    return base + (g * c).sum(axis=2)


def _fit_gain(y: np.ndarray, level: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares a, b of y = a + b·L per hypothesis, and the residual sum of squares."""
    n = ok.sum()
    lv = np.where(ok, level, 0.0)
    yv = np.where(ok, y, 0.0)
    sl, sy = lv.sum(1), yv.sum(1)
    sll, sly = (lv * lv).sum(1), (lv * yv).sum(1)
    den = n * sll - sl * sl
    b = np.where(den > 1e-12, (n * sly - sl * sy) / np.where(den > 1e-12, den, 1.0), 0.0)
    a = (sy - b * sl) / n
    res = (np.where(ok, y - a[:, None] - b[:, None] * level, 0.0) ** 2).sum(1)
    return a, b, res


def _detect(y: np.ndarray, ok: np.ndarray, e: float, rho: np.ndarray, tau0: np.ndarray, w_on: np.ndarray,
            w_off: np.ndarray, passes: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Viterbi for every hypothesis; returns chips (H, K), residual (H,), a, b."""
    k_last, g, base, k_count = _row_model(y.size, e, rho, tau0, w_on, w_off)
    h = rho.size
    mean_l = base + 0.5 * g.sum(2)
    var_l = 0.25 * (g * g).sum(2)
    yv = y[ok]
    b = np.full(h, np.std(yv) / np.sqrt(max(float(var_l[:, ok].mean()), 1e-12)))
    a = yv.mean() - b * mean_l[:, ok].mean(1)
    pred_bits = base[:, :, None] + g @ _COMBOS.T  # (H, n, 16)
    flat = (np.arange(h)[:, None] * k_count + np.clip(k_last, 0, None)).ravel()
    chips = np.zeros((h, k_count), dtype=np.int8)
    res = np.zeros(h)
    for _ in range(passes):
        err = (y[None, :, None] - a[:, None, None] - b[:, None, None] * pred_bits) ** 2
        err = np.where(ok[None, :, None], err, 0.0)
        err = err.reshape(-1, 16)
        cost = np.stack([np.bincount(flat, err[:, c], h * k_count) for c in range(16)], axis=1)
        cost = cost.reshape(h, k_count, 16)
        cost[:, :, _RUN_FORBIDDEN] = np.inf
        chips = _viterbi(cost)
        a, b, res = _fit_gain(y, _levels(chips, k_last, g, base), ok[None, :].repeat(h, 0))
    return chips, res, a, b


def clock_candidates(y: np.ndarray, ok: np.ndarray, nominal: float, tolerance: float = CLOCK_TOLERANCE,
                     count: int = 3) -> np.ndarray:
    """Rows per chip worth trying: the strongest lines of the rows' edge energy within `tolerance` of `nominal`.

    A frame repeating every n chips puts lines 1/n beside the chip rate, and at about one row per chip the line
    aliases near DC, so the few strongest local maxima are returned (the sequence detector's residual decides).
    """
    d = np.abs(np.diff(y))
    good = ok[1:] & ok[:-1]
    d = np.where(good, d - d[good].mean(), 0.0)
    i = np.arange(d.size) + 0.5
    n_steps = max(17, int(np.ceil(16 * tolerance * d.size / nominal)) * 2 + 1)
    grid = nominal * np.linspace(1 - tolerance, 1 + tolerance, n_steps)
    power = np.abs(np.exp(-2j * np.pi * i[None, :] / grid[:, None]) @ d)
    peak = np.nonzero((power[1:-1] >= power[:-2]) & (power[1:-1] >= power[2:]))[0] + 1
    best = peak[np.argsort(power[peak])[::-1][:count]]
    return grid[best] if best.size else np.array([nominal])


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
    grid = np.array([(r, p, s) for r in range(rhos.size) for p in range(PHASES) for s in range(len(shapes))])
    rho = rhos[grid[:, 0]]
    tau0 = -rho * grid[:, 1] / PHASES
    w_on_all, w_off_all = shapes[grid[:, 2], 0], shapes[grid[:, 2], 1]
    _, res, _, b = _detect(y, ok, exposure_rows, rho, tau0, w_on_all, w_off_all, passes=1)
    keep = np.argsort(np.where(b > 0, res, np.inf))[:KEEP_HYPOTHESES]  # the second pass on the likeliest only
    grid, rho, tau0 = grid[keep], rho[keep], tau0[keep]
    chips, res, a, b = _detect(y, ok, exposure_rows, rho, tau0, w_on_all[keep], w_off_all[keep])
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
