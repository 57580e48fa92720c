"""Stage 5, outline: sub-pixel rim points of a luminaire, from the long exposure or the fringes alone.

Long exposure: rays from the region's centre (bilinear samples every 0.25 px). A still lamp's edge is a ramp
of a pixel or two, and its rim point on each ray is the ray's last fall through the half level between the
disc's body (the mask's median) and the background. A walk blurs the edge along the motion into a ramp of many
pixels (19 px at 1.5 m/s in S2's 6.67 ms) whose noise crosses the half level many times (the last of them
pulled the rim out by 0.2 px) and whose skirt pulls the mask's median down: a blurred edge's point is where the
line fitted to its ramp crosses the half level, the body's level from the pixels clear of the ramp. (Where the
motion runs along the rim a blurred disc's half level is inside it, by 0.24 px at 19 px of blur: the shape's
own, not corrected.) Short exposure only: the left and right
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


RAMP = (0.25, 0.75)  # a ray's edge: its samples from the last at 75 % of the step to the first below 25 %
# a wider ramp is a blurred edge (a motion blur over 5 px); still lamps' are 1.5-2 px (S1 at 640 x 480 at most 2,
# S2 1.5), and their rims are the half level's last crossing, as ever
BLURRED_RAMP_PX = 2.5
MIN_BODY_PX = 30  # a blurred lamp with fewer pixels clear of its rim's ramp has no level to cross: no rim


def rim_from_rays(grey: np.ndarray, region: Region, n_rays: int = 180, saturation_dn: float | None = None,
                  edge_margin_px: float = 2.0) -> np.ndarray:
    """(N, 2) rim points (raw pixels) of a smoothly lit luminaire (long exposure): `rim_and_ramp`'s."""
    return rim_and_ramp(grey, region, n_rays, saturation_dn, edge_margin_px)[0]


def rim_and_ramp(grey: np.ndarray, region: Region, n_rays: int = 180, saturation_dn: float | None = None,
                 edge_margin_px: float = 2.0) -> tuple[np.ndarray, float]:
    """(N, 2) rim points (raw pixels) of a smoothly lit luminaire (long exposure), and the width of its edge's
    ramp (px: the samples from 75 % of the step to 25 %, the 90th percentile of the rays'; 1.5-2 px for a still
    lamp, half the motion blur along a walk's). A sharp edge's points are each ray's last fall through the half
    level; a blurred one's (ramp over BLURRED_RAMP_PX) where the line fitted to each ray's ramp crosses it
    (`_ramps`), the level from the body clear of the ramp, and none where too little of the body is clear."""
    x0, y0, x1, y1 = region.box
    c = region.centroid_px
    r_max = 0.5 * np.hypot(x1 - x0, y1 - y0)
    step = 0.25
    dirs, ox, oy = _rays(n_rays, len(np.arange(0.0, r_max, step, dtype=np.float32)), step)
    mx, my = np.float32(c[0]) + ox, np.float32(c[1]) + oy
    prof = cv2.remap(grey, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    roi = grey[y0:y1, x0:x1]
    body = median(roi[region.mask])
    crossing, span, bloom = _edges(prof, region.background_dn, body, saturation_dn)
    ramp_px = step * _p90(span)
    if ramp_px <= BLURRED_RAMP_PX:
        crossing, bloom = _half_falls(prof, region.background_dn, body, saturation_dn)
    else:
        inner = _clear_of_ramp(region.mask, 2.0 + 2 * ramp_px)
        if inner.sum() < MIN_BODY_PX:  # no body clear of the blur: a lamp mostly outside the frame, whose
            return np.zeros((0, 2)), ramp_px  # skirt's median would put its rim pixels out (3 px on S2)
        clear = median(roi[inner])  # the blurred skirt left out: it would pull the median down
        if clear != body:
            crossing, span, bloom = _edges(prof, region.background_dn, clear, saturation_dn)
            ramp_px = step * _p90(span)
    rays = np.flatnonzero(np.isfinite(crossing))
    r = crossing[rays] * step
    u, v = c[0] + dirs[rays, 0] * r, c[1] + dirs[rays, 1] * r
    H, W = grey.shape
    keep = (edge_margin_px <= u) & (u <= W - 1 - edge_margin_px) & (edge_margin_px <= v) & (v <= H - 1 - edge_margin_px)
    keep &= ~bloom[rays]  # the edge lies in saturated bloom: its position is not the rim's
    return np.stack([u[keep], v[keep]], 1).astype(float).reshape(-1, 2), ramp_px


def _half_falls(prof: np.ndarray, background: float, body: float, saturation_dn: float | None
                ) -> tuple[np.ndarray, np.ndarray]:
    """Each ray's last fall through the half level (a fractional sample, NaN where none) and its bloom flag."""
    cast = prof.dtype.type if prof.dtype.kind == "f" else float  # compared in the samples' precision, as numpy
    half = background + 0.5 * (body - background)
    sat = np.inf if saturation_dn is None else saturation_dn
    last, bloom = _last_falls(prof, cast(half), cast(sat), saturation_dn is not None)
    crossing = np.full(len(last), np.nan)
    rays = np.flatnonzero(last >= 0)
    i = last[rays]
    a, b = prof[rays, i].astype(float), prof[rays, i + 1].astype(float)
    crossing[rays] = i + (a - half) / (a - b)
    return crossing, bloom


@njit(cache=True)
def _last_falls(prof: np.ndarray, half: float, saturation: float, check: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per ray (row of `prof`) the sample of its last fall through `half` (prof[j] >= half > prof[j + 1]), -1
    where it has none; and, with `check`, whether any of the 9 samples up to it is not below `saturation`. A
    ray leaves the image once, into NaN, and a fall into NaN is not an edge (NaN < half is false)."""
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


def _edges(prof: np.ndarray, background: float, body: float, saturation_dn: float | None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each ray's edge (`_ramps`) for the step from `background` to `body`, in the samples' precision."""
    cast = prof.dtype.type if prof.dtype.kind == "f" else float
    lo, hi = (cast(background + q * (body - background)) for q in RAMP)
    half = cast(background + 0.5 * (body - background))
    sat = np.inf if saturation_dn is None else saturation_dn
    return _ramps(prof, lo, half, hi, cast(sat), saturation_dn is not None)


def _p90(span: np.ndarray) -> float:
    """The 90th percentile of the rays' ramp spans (samples), 0 without one."""
    s = span[np.isfinite(span)]
    return float(np.percentile(s, 90)) if s.size else 0.0


def _clear_of_ramp(mask: np.ndarray, depth_px: float) -> np.ndarray:
    """The mask's pixels at least `depth_px` inside its edge: clear of the rim's ramp (a blurred edge's skirt)."""
    inside = cv2.distanceTransform(np.pad(mask.view(np.uint8), 1), cv2.DIST_L2, 3)[1:-1, 1:-1]
    return inside >= depth_px


@njit(cache=True)
def _ramps(prof: np.ndarray, lo: float, half: float, hi: float, saturation: float, check: bool
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per ray (row of `prof`): the edge, where the least-squares line through its ramp crosses `half` (the
    samples from its last one at or above `hi` to the first below `lo` after it), as a fractional sample; its
    span in samples; and, with `check`, whether any of the 9 samples up to the ramp's top is not below
    `saturation`. NaN (and span NaN) where a ray has no such ramp: none above `hi`, the image left before `lo`,
    or a ramp that does not fall. A sharp edge's ramp is a few samples; on an edge blurred by motion (a ramp
    of many pixels) the line averages the ramp's noise, which would cross `half` many times."""
    n, m = prof.shape
    cross = np.full(n, np.nan)
    span = np.full(n, np.nan)
    bloom = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        top = -1
        for j in range(m - 1, -1, -1):
            if prof[k, j] >= hi:
                top = j
                break
        if top < 0:
            continue
        end = -1
        for j in range(top + 1, m):
            x = prof[k, j]
            if x < lo:
                end = j
                break
            if not x == x:  # NaN: the ray left the image on the ramp
                break
        if end < 0:
            continue
        at = _line_crossing(prof[k], top, end, half)
        if not at == at:  # NaN: no fall through half on the ramp
            continue
        cross[k] = at
        span[k] = end - top
        for w in range(max(top - 8, 0), top + 1):
            bloom[k] |= check and not prof[k, w] < saturation
    return cross, span, bloom


@njit(cache=True)
def _line_crossing(y: np.ndarray, a: int, b: int, half: float) -> float:
    """Where the least-squares line through samples y[a..b] crosses `half` (a fractional sample); NaN where it
    does not fall or crosses outside a..b."""
    n = b - a + 1
    sx = sy = sxx = sxy = 0.0
    for j in range(a, b + 1):
        x, v = float(j), float(y[j])
        sx += x
        sy += v
        sxx += x * x
        sxy += x * v
    slope = (n * sxy - sx * sy) / (n * sxx - sx * sx)
    if not slope < 0.0:
        return np.nan
    at = (sx + (half * n - sy) / slope) / n
    return at if a <= at <= b else np.nan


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
