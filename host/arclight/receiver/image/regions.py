"""Stage 2, regions: bright luminaire blobs in an image, found on a subsampled view, refined at full resolution.

A short-exposure luminaire is a stack of bright fringes with dark rows between them: the mask is closed
along the readout axis (columns) by a few chips' worth of rows, so that one luminaire is one region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RegionParams:
    """Region search settings; defaults in one place."""

    max_side_px: int = 1024  # the search view's longest side (every k-th pixel of the image)
    k_sigma: float = 8.0  # threshold above the background, in background noise sigmas
    min_fraction: float = 0.12  # ... and at least this fraction of the way from background to the brightest
    close_rows: int = 24  # full-resolution rows bridged along the readout axis (dark fringes)
    min_area_px: int = 40  # full-resolution area below which a blob is not a luminaire
    margin_px: int = 6  # around each region's box at full resolution


@dataclass(frozen=True)
class Region:
    """One luminaire's pixels: box (x0, y0, x1, y1), its mask inside the box, and image-level facts."""

    box: tuple[int, int, int, int]
    mask: np.ndarray  # bool (y1-y0, x1-x0)
    background_dn: float
    noise_dn: float
    touches_edge: bool

    @property
    def centroid_px(self) -> np.ndarray:
        """Mask centroid (u, v) in image pixels."""
        m = cv2.moments(self.mask.view(np.uint8))  # 0 / 1 already (binaryImage=True costs 4 x)
        return np.array([m["m10"] / m["m00"] + self.box[0], m["m01"] / m["m00"] + self.box[1]])

    @property
    def area_px(self) -> int:
        """Pixels in the mask."""
        return int(self.mask.sum())


def background_level(grey: np.ndarray) -> tuple[float, float]:
    """Median and robust sigma (MAD) of an image's background (lamps are a small part of it)."""
    sample = grey[:: max(grey.shape[0] // 128, 1), :: max(grey.shape[1] // 128, 1)]
    if sample.dtype in (np.uint8, np.uint16):  # exactly np.median's, from counts (a fifth of the cost)
        counts = np.bincount(sample.ravel())
        med = _median_of_counts(counts)
        # the deviations' counts from the values' (one pass over the pixels, not two)
        deviation = np.abs(2 * np.arange(counts.size) - int(2 * med))
        mad = 0.5 * _median_of_counts(np.bincount(deviation, weights=counts))
    else:
        sample = sample.astype(np.float32)
        med = float(np.median(sample))
        mad = float(np.median(np.abs(sample - med)))
    return med, max(mad * 1.4826, 0.5)


def median(x: np.ndarray) -> float:
    """np.median of a 1-D array to the last bit (the middle value, or the middle two's mean in the array's
    precision; NaN where any is NaN) from one partition, without np.median's per-call cost (a long exposure's
    lamp takes three)."""
    n = x.size
    if n == 0:
        return math.nan
    k = n // 2
    part = np.partition(x, (k - 1, k, n - 1) if n % 2 == 0 else (k, n - 1))
    if np.isnan(part[-1]):
        return math.nan
    return float(part[k]) if n % 2 else float((part[k - 1] + part[k]) / 2)


def _median_of_counts(counts: np.ndarray) -> float:
    """The median of integers given by their counts (value i counted counts[i] times); the middle two's mean
    for an even count, as np.median."""
    c = np.cumsum(counts)
    n = int(c[-1])
    lo, hi = np.searchsorted(c, [(n - 1) // 2, n // 2], side="right")
    return 0.5 * (float(lo) + float(hi))


def find_regions(grey: np.ndarray, params: RegionParams = RegionParams()) -> list[Region]:
    """Luminaire regions, largest first; merges a luminaire's fringes into one region."""
    H, W = grey.shape
    step = max(int(np.ceil(max(H, W) / params.max_side_px)), 1)
    small = grey[::step, ::step]  # every step-th pixel: no averaging (the threshold is per pixel); copied
    small = np.ascontiguousarray(small) if step > 1 else small  # once, for OpenCV (a third of numpy's strided cost)
    scale = 1.0 / step
    bg, sigma = background_level(grey)
    floor = bg + params.k_sigma * sigma
    # every pixel above the floor, so above the threshold too, lies in this box: the rest is searched in it
    lx, ly, lw, lh = cv2.boundingRect(_above(small, floor))
    lit = small[ly:ly + lh, lx:lx + lw]
    peak = _peak(lit, floor, small.size)
    thr = max(floor, bg + params.min_fraction * (peak - bg))
    if peak <= floor:
        return []
    k = max(int(round(params.close_rows * scale)), 1) | 1
    regions = []
    for x, y, w, h, area in _merge_stacked(_closed_blobs(_above(lit, thr), k, (lx, ly), small.shape)):
        if area * step**2 < params.min_area_px:
            continue
        x0 = max(x * step - step - params.margin_px, 0)
        y0 = max(y * step - step - params.margin_px, 0)
        x1 = min((x + w) * step + step + params.margin_px, W)
        y1 = min((y + h) * step + step + params.margin_px, H)
        region = _refine(grey, (x0, y0, x1, y1), thr, bg, sigma, params)
        if region is not None:
            regions.append(region)
    regions.sort(key=lambda r: -r.area_px)
    return regions


def _above(img: np.ndarray, thr: float) -> np.ndarray:
    """uint8 0 / 1 mask of img > thr: OpenCV's threshold where it takes the array (8-bit, rows contiguous; it
    compares with floor(thr), the same for integers), a tenth of numpy's cost; else numpy's."""
    if img.dtype == np.uint8 and img.strides[1] == 1:
        return cv2.threshold(img, thr, 1, cv2.THRESH_BINARY)[1]
    return (img > thr).astype(np.uint8)


def _peak(small: np.ndarray, floor: float, size: int, share: float = 1e-4) -> float:
    """The 99.99th percentile of a view of `size` pixels (a few hot pixels do not set it), from its pixels above
    `floor` only (all in `small`): the same value as over the whole view, at a fraction of the cost (lamps are
    a small part of a frame)."""
    k = max(int(size * share), 1)
    if small.dtype.kind == "u":  # x > floor is x > floor's integer part for integers: no float comparison
        below = min(max(math.floor(floor), -1), np.iinfo(small.dtype).max)
        above = small[small > below] if below >= 0 else small.ravel()
    else:
        above = small[small > floor]
    if above.size < k:
        return floor
    return float(np.partition(above, above.size - k)[above.size - k])


def _blob_area(contour: np.ndarray) -> float:
    """Pixels enclosed by an external contour: its polygon (through the boundary pixels' centres) plus the half
    pixel outside it all round."""
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True)


def _closed_blobs(mask: np.ndarray, k: int, origin: tuple[int, int] = (0, 0),
                  frame: tuple[int, int] | None = None) -> list[tuple[int, int, int, int, int]]:
    """Outer blobs of a 0 / 1 mask closed along columns by k rows (a (3, k) rectangle), as (x, y, w, h, area) in
    the frame's pixels (`mask` is the frame's (H, W) `frame` part at `origin`, zero all round it): closed and
    traced on the lit pixels' box only, grown by twice the kernel's reach (beyond that the closing is 0
    whatever lies outside, so the result is the whole frame's; a lamp is a small part of a frame)."""
    x, y, w, h = cv2.boundingRect(mask)  # of the nonzero pixels (an 8-bit array is a mask to OpenCV)
    if w == 0:
        return []
    H, W = frame or mask.shape
    ox, oy = origin
    x0, y0 = max(ox + x - 2, 0), max(oy + y - 2 * (k // 2), 0)
    x1, y1 = min(ox + x + w + 2, W), min(oy + y + h + 2 * (k // 2), H)
    roi = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)  # the frame's mask there
    mx0, my0 = max(x0 - ox, 0), max(y0 - oy, 0)
    mx1, my1 = min(x1 - ox, mask.shape[1]), min(y1 - oy, mask.shape[0])
    roi[my0 + oy - y0:my1 + oy - y0, mx0 + ox - x0:mx1 + ox - x0] = mask[my0:my1, mx0:mx1]
    closed = cv2.morphologyEx(roi, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (3, k)))
    return _blobs(closed, (x0, y0))


def _blobs(mask: np.ndarray, offset: tuple[int, int] = (0, 0)) -> list[tuple[int, int, int, int, int]]:
    """Outer blobs of a binary mask as (x, y, w, h, area), `offset` added: external contours (cheaper than
    labelling every pixel on a mostly empty frame)."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE, offset=offset)
    out = []
    for c in contours:
        x, y, w, h = cv2.boundingRect(c)
        out.append((x, y, w, h, max(int(round(_blob_area(c))), 1)))
    return out


def _merge_stacked(boxes: list[tuple[int, int, int, int, int]]) -> list[tuple[int, int, int, int, int]]:
    """Join blobs stacked along the readout axis (a luminaire's fringes split by a long dark run): boxes that
    share most of their columns and are closer than half the taller one's height."""
    boxes = sorted(boxes, key=lambda b: b[1])
    merged = True
    while merged:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                xa, ya, wa, ha, aa = boxes[i]
                xb, yb, wb, hb, ab = boxes[j]
                overlap = min(xa + wa, xb + wb) - max(xa, xb)
                gap = max(yb - (ya + ha), ya - (yb + hb))
                if overlap > 0.6 * min(wa, wb) and gap < 0.5 * max(ha, hb):
                    x0, y0 = min(xa, xb), min(ya, yb)
                    x1, y1 = max(xa + wa, xb + wb), max(ya + ha, yb + hb)
                    boxes[i] = (x0, y0, x1 - x0, y1 - y0, aa + ab)
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    return boxes


def _refine(grey: np.ndarray, box: tuple[int, int, int, int], thr: float, bg: float, sigma: float,
            params: RegionParams) -> Region | None:
    """The full-resolution mask of the largest blob in a box, closed along columns and filled."""
    x0, y0, x1, y1 = box
    roi = grey[y0:y1, x0:x1]
    m = _above(roi, thr)
    k = params.close_rows | 1
    # closed inside a zero border as tall as the kernel: OpenCV's default border lets the dilation's growth
    # survive the erosion where the box ends, which filled the mask out to the box's top and bottom
    pad = k // 2 + 1
    m = cv2.copyMakeBorder(m, pad, pad, 2, 2, cv2.BORDER_CONSTANT, value=0)
    m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (3, k)))[pad:-pad, 2:-2]
    contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    areas = np.array([_blob_area(c) for c in contours])
    if areas.max() < params.min_area_px:
        return None
    keep = [c for c, a in zip(contours, areas, strict=True) if a >= 0.05 * areas.max()]
    # a luminaire's image is convex (an ellipse, or one cut by a straight image edge or occluder edge)
    hull = cv2.convexHull(np.concatenate(keep))
    filled = np.zeros_like(m)
    cv2.fillConvexPoly(filled, hull, 1)
    H, W = grey.shape
    bx, by, bw, bh = cv2.boundingRect(filled)  # the filled pixels' extent
    touches = bool(bx + x0 <= 0 or by + y0 <= 0 or bx + bw - 1 + x0 >= W - 1 or by + bh - 1 + y0 >= H - 1)
    return Region(box, filled.astype(bool), bg, sigma, touches)
