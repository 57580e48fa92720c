"""The decode-time shortcuts (issue 7's 640 x 480 target) give numpy's results to the last bit: each is checked
against the numpy expression it replaced, on random inputs."""

from __future__ import annotations

import cv2
import numpy as np

from arclight.camera import preset
from arclight.protocol.decoder import percentile_sorted
from arclight.receiver.image.fringe import ROW_QUANTILE, row_signal
from arclight.receiver.image.regions import Region


def _row_signal_numpy(roi: np.ndarray, mask: np.ndarray, background: float, min_pixels: int = 3) -> np.ndarray:
    """The per-row quantile as numpy computed it before it was compiled (each run's end pixels trimmed)."""
    left = np.roll(mask, 1, axis=1)
    left[:, 0] = False
    right = np.roll(mask, -1, axis=1)
    right[:, -1] = False
    inner = mask & left & right
    counts = inner.sum(axis=1)
    srt = np.sort(np.where(inner, roi, -np.inf), axis=1)
    w = roi.shape[1]
    pos = ROW_QUANTILE * np.maximum(counts - 1, 0)
    frac = (pos - np.floor(pos)).astype(np.float32)
    lo = np.clip(w - counts + np.floor(pos).astype(int), 0, w - 1)
    hi = np.clip(w - counts + np.ceil(pos).astype(int), 0, w - 1)
    r = np.arange(len(counts))
    a = np.where(counts > 0, srt[r, lo], 0.0)
    b = np.where(counts > 0, srt[r, hi], 0.0)
    level = a + frac * (b - a) - background
    level[counts < min_pixels] = np.nan
    return level


def test_row_signal_is_numpys_row_quantile_to_the_bit():
    rng = np.random.default_rng(7)
    shutter = preset("s1").shutter
    for _ in range(60):
        h, w = rng.integers(3, 200, size=2)
        roi = rng.uniform(0, 255, (h, w)).astype(np.float32)
        roi[rng.random((h, w)) < 0.05] = np.nan  # NaN sorts last in numpy
        roi[rng.random((h, w)) < 0.2] = 100.0  # ties
        mask = rng.random((h, w)) < rng.uniform(0.3, 1.0)  # ragged runs: every trim case
        bg = float(rng.uniform(0, 30))
        got = row_signal(roi, Region((0, 0, int(w), int(h)), mask, bg, 1.0, False), shutter, 480).level
        want = _row_signal_numpy(roi, mask, bg)
        assert got.dtype == want.dtype
        assert np.array_equal(got, want, equal_nan=True)


def test_percentile_sorted_is_np_percentile_to_the_bit():
    rng = np.random.default_rng(3)
    for n in [*range(1, 40), *rng.integers(40, 2000, 60)]:
        x = rng.normal(size=n) * rng.uniform(0.1, 1000)
        x = np.round(x) if n % 3 == 0 else x  # ties
        for qs in ((5, 95), (3, 97), (0, 100), (25, 50, 75)):
            assert [percentile_sorted(np.sort(x), q) for q in qs] == [float(v) for v in np.percentile(x, qs)]


def _rim_numpy(grey: np.ndarray, region: Region, saturation_dn: float | None, n_rays: int = 180) -> np.ndarray:
    """rim_from_rays as numpy computed it before the rays' search was compiled."""
    from arclight.receiver.image.outline import _rays

    x0, y0, x1, y1 = region.box
    c = region.centroid_px
    body = float(np.median(grey[y0:y1, x0:x1][region.mask]))
    half = region.background_dn + 0.5 * (body - region.background_dn)
    dirs, ox, oy = _rays(n_rays, len(np.arange(0.0, 0.5 * np.hypot(x1 - x0, y1 - y0), 0.25, dtype=np.float32)), 0.25)
    prof = cv2.remap(grey, np.float32(c[0]) + ox, np.float32(c[1]) + oy, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    falls = (prof[:, :-1] >= half) & (prof[:, 1:] < half)
    last = falls.shape[1] - 1 - np.argmax(falls[:, ::-1], axis=1)
    rays = np.flatnonzero(falls[np.arange(n_rays), last])
    i = last[rays]
    a, b = prof[rays, i].astype(float), prof[rays, i + 1].astype(float)
    r = (i + (a - half) / (a - b)) * 0.25
    u, v = c[0] + dirs[rays, 0] * r, c[1] + dirs[rays, 1] * r
    H, W = grey.shape
    keep = (2 <= u) & (u <= W - 3) & (2 <= v) & (v <= H - 3)
    if saturation_dn is not None:
        window = np.clip(i[:, None] + np.arange(-8, 1), 0, None)
        keep &= prof[rays[:, None], window].max(axis=1) < saturation_dn
    return np.stack([u[keep], v[keep]], 1).astype(float).reshape(-1, 2)


def test_rim_from_rays_is_the_numpy_search_to_the_bit():
    from arclight.receiver.image.outline import rim_from_rays

    rng = np.random.default_rng(5)
    for _ in range(12):
        h, w = rng.integers(30, 90, size=2)
        yy, xx = np.mgrid[0:h, 0:w]
        cx, cy, a, b = w / 2 + rng.uniform(-3, 3), h / 2 + rng.uniform(-3, 3), w / 2 - 5, h / 2 - 6
        # a ramp to a flat top, saturated on some rays (bloom within 0-4 px of the half-level fall)
        disc = np.clip(rng.uniform(1.2, 3) - rng.uniform(1, 4) * (((xx - cx) / a) ** 2 + ((yy - cy) / b) ** 2), 0, 1)
        grey = np.minimum(10 + 300 * disc + rng.normal(0, 2, (h, w)), 255.0).astype(np.float32)
        grey[rng.integers(0, h, 8), rng.integers(0, w, 8)] = np.nan if rng.random() < 0.3 else 255.0
        region = Region((0, 0, int(w), int(h)), disc > 0, 10.0, 2.0, False)
        for sat in (None, 249.0, 255.0):  # 255: the clipped samples are at it, not below
            assert np.array_equal(rim_from_rays(grey, region, saturation_dn=sat), _rim_numpy(grey, region, sat))


def test_median_is_np_median_to_the_bit():
    from arclight.receiver.image.regions import median

    rng = np.random.default_rng(11)
    for n in [*range(1, 30), *rng.integers(30, 5000, 40)]:
        for dtype in (np.float32, np.float64):
            x = (rng.normal(size=n) * rng.uniform(0.1, 1e4)).astype(dtype)
            assert median(x) == float(np.median(x))
            x[rng.integers(0, n)] = np.nan
            assert np.isnan(median(x))


def test_closing_on_the_lit_box_is_the_whole_frames():
    """The frame's mask is closed only around its lit pixels' box (grown by twice the kernel's reach): the
    blobs are those of closing the whole frame, with fringes split by dark rows, at the frame's edges too."""
    from arclight.receiver.image.regions import _blobs, _closed_blobs

    rng = np.random.default_rng(2)
    for _ in range(40):
        H, W = rng.integers(40, 200, size=2)
        mask = np.zeros((H, W), np.uint8)
        for _ in range(rng.integers(1, 4)):  # fringed lamps: bright rows with dark gaps up to the kernel's height
            x, y = rng.integers(0, W - 5), rng.integers(0, H - 5)
            for r in range(y, min(y + rng.integers(5, 60), H), int(rng.integers(2, 30))):
                mask[r:r + 2, x:min(x + rng.integers(3, 30), W)] = 1
        k = int(rng.integers(1, 13)) * 2 + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (3, k))
        whole = sorted(_blobs(cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)))
        x, y, w, h = cv2.boundingRect(mask)
        assert sorted(_closed_blobs(mask[y:y + h, x:x + w], k, (x, y), (H, W))) == whole


def test_unique_hypothesis_rows_are_np_uniques():
    from arclight.receiver.sequence import PHASES, _unique_rows

    rng = np.random.default_rng(4)
    for _ in range(50):
        clocks, shapes = int(rng.integers(1, 5)), int(rng.integers(1, 6))
        grid = np.stack([rng.integers(0, clocks, 16), rng.integers(0, PHASES, 16), rng.integers(0, shapes, 16)], 1)
        assert np.array_equal(_unique_rows(grid, shapes), np.unique(grid, axis=0))
