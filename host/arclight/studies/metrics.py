"""The benchmark metrics of ../shared/notes/benchmarks.md (errors in metres in, centimetres out)."""

from __future__ import annotations

import numpy as np


def summarise(e_loc_m: list[float], e_pos: list[float], ms: list[float], failures: int) -> dict:
    """p50/p90/p95/mean E_loc (cm), share < 10 cm and > 50 cm (of all samples, failures counted as > 50 cm),
    mean E_pos (%), failures, median and mean ms per fix."""
    e = np.asarray(e_loc_m, dtype=float)
    n = len(e) + failures
    out: dict = {"samples": n, "fixes": len(e), "failures": failures}
    if len(e):
        p50, p90, p95 = np.percentile(e, [50, 90, 95]) * 100
        out.update(
            p50_cm=float(p50),
            p90_cm=float(p90),
            p95_cm=float(p95),
            mean_cm=float(e.mean() * 100),
            rmse_cm=float(np.sqrt(np.mean(e**2)) * 100),
            share_lt_10cm=float((e < 0.10).sum() / n),
            share_gt_50cm=float(((e > 0.50).sum() + failures) / n),
            mean_e_pos_pct=float(np.mean(e_pos) * 100),
        )
    if ms:
        out.update(ms_per_fix_median=float(np.median(ms)), ms_per_fix_mean=float(np.mean(ms)))
    return out


def cdf(e_loc_m: list[float], n_total: int, grid_cm: np.ndarray) -> list[float]:
    """Empirical CDF of E_loc at the grid (cm), failures counted as never reaching it."""
    e = np.sort(np.asarray(e_loc_m, dtype=float) * 100)
    return (np.searchsorted(e, grid_cm, side="right") / max(n_total, 1)).tolist()
