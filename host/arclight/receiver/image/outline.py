"""Stage 5, outline: sub-pixel rim points of a luminaire, from the long exposure or the fringes alone.

Long exposure: rays from the region's centre; along each the last crossing of the half level between the
disc's body and the background (bilinear samples every 0.25 px). Short exposure only: the left and right
half-level crossings of each lit row (a row's own level, as fringes give). Points near the image edge or in
saturated bloom are dropped; an occluder's false edges are left to the robust ellipse fit.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numba import njit

from arclight.receiver.image.regions import Region, median


def _half_crossing(profile: np.ndarray, half: float) -> float | None:
    """Index (fractional) of the last fall of `profile` through `half`, or None."""
    above = profile >= half
    idx = np.flatnonzero(above[:-1] & ~above[1:])
    if idx.size == 0:
        return None
    i = int(idx[-1])
    a, b = profile[i], profile[i + 1]
    return i + (a - half) / (a - b) if a != b else float(i)


def rim_from_rays(grey: np.ndarray, region: Region, n_rays: int = 180, saturation_dn: float | None = None,
                  edge_margin_px: float = 2.0) -> np.ndarray:
    """(N, 2) rim points (raw pixels) of a smoothly lit luminaire (long exposure)."""
    x0, y0, x1, y1 = region.box
    c = region.centroid_px
    r_max = 0.5 * np.hypot(x1 - x0, y1 - y0)
    inside = grey[y0:y1, x0:x1][region.mask]
    body = median(inside)
    half = region.background_dn + 0.5 * (body - region.background_dn)
    step = 0.25
    dirs, ox, oy = _rays(n_rays, len(np.arange(0.0, r_max, step, dtype=np.float32)), step)
    mx, my = np.float32(c[0]) + ox, np.float32(c[1]) + oy
    prof = cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    # each ray's last fall through the half level; a ray leaves the image once, into NaN, and a fall into NaN
    # is not an edge (NaN < half is false); compared in the samples' precision, as numpy compares them
    cast = prof.dtype.type if prof.dtype.kind == "f" else float
    sat = np.inf if saturation_dn is None else saturation_dn
    last, bloom = _last_falls(prof, cast(half), cast(sat), saturation_dn is not None)
    rays = np.flatnonzero(last >= 0)
    i = last[rays]
    a, b = prof[rays, i].astype(float), prof[rays, i + 1].astype(float)
    r = (i + (a - half) / (a - b)) * step
    u, v = c[0] + dirs[rays, 0] * r, c[1] + dirs[rays, 1] * r
    H, W = grey.shape
    keep = (edge_margin_px <= u) & (u <= W - 1 - edge_margin_px) & (edge_margin_px <= v) & (v <= H - 1 - edge_margin_px)
    keep &= ~bloom[rays]  # the edge lies in saturated bloom: its position is not the rim's
    return np.stack([u[keep], v[keep]], 1).astype(float).reshape(-1, 2)


@njit(cache=True)
def _last_falls(prof: np.ndarray, half: float, saturation: float, check: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per ray (row of `prof`) the sample of its last fall through `half` (prof[j] >= half > prof[j + 1]), -1
    where it has none; and, with `check`, whether any of the 9 samples up to it is not below `saturation`."""
    n, m = prof.shape
    last = np.full(n, -1, dtype=np.int64)
    bloom = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        for j in range(m - 2, -1, -1):
            if prof[k, j] >= half and prof[k, j + 1] < half:
                last[k] = j
                for w in range(max(j - 8, 0), j + 1):
                    bloom[k] |= check and not prof[k, w] < saturation
                break
    return last, bloom


@lru_cache(maxsize=16)
def _rays(n_rays: int, n_samples: int, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rays' unit directions and their samples' offsets from the centre (x, y; float32), per size."""
    ang = np.linspace(0, 2 * np.pi, n_rays, endpoint=False)
    dirs = np.stack([np.cos(ang), np.sin(ang)], 1).astype(np.float32)
    radii = np.arange(n_samples, dtype=np.float32) * np.float32(step)
    return dirs, np.outer(dirs[:, 0], radii), np.outer(dirs[:, 1], radii)


def rim_from_rows(grey: np.ndarray, region: Region, row_level: np.ndarray, edge_margin_px: float = 2.0,
                  min_level: float = 0.6) -> np.ndarray:
    """(N, 2) rim points from the left and right edges of each lit row (fringe images)."""
    x0, y0, x1, y1 = region.box
    roi = grey[y0:y1, x0:x1]
    H, W = grey.shape
    finite = row_level[np.isfinite(row_level)]
    if finite.size == 0:
        return np.zeros((0, 2))
    on = np.percentile(finite, 97)
    pts = []
    for i in range(roi.shape[0]):
        lvl = row_level[i]
        if not np.isfinite(lvl) or lvl < min_level * on:
            continue
        row = roi[i]
        half = region.background_dn + 0.5 * lvl
        cols = np.flatnonzero(region.mask[i])
        if cols.size < 4:
            continue
        mid = int(np.median(cols))
        right = _half_crossing(row[mid:], half)
        left = _half_crossing(row[: mid + 1][::-1], half)
        for u in ([mid + right] if right is not None else []) + ([mid - left] if left is not None else []):
            uu, vv = u + x0, i + y0
            if edge_margin_px <= uu <= W - 1 - edge_margin_px and edge_margin_px <= vv <= H - 1 - edge_margin_px:
                pts.append((uu, vv))
    return np.array(pts, dtype=float).reshape(-1, 2)
