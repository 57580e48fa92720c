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


def _rim_still_numpy(grey: np.ndarray, region: Region, saturation_dn: float | None, n_rays: int = 180) -> np.ndarray:
    """rim_from_rays of a still lamp (a sharp edge) as numpy computed it before the rays' search was compiled."""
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


def _rim_blurred_numpy(grey: np.ndarray, region: Region, saturation_dn: float | None, n_rays: int = 180
                       ) -> tuple[np.ndarray, float]:
    """rim_and_ramp written plainly, as a blurred lamp takes it: on each ray the samples from its last at 75 % of
    the step to the first below 25 % after it (none if the ray leaves the image first), the line through them
    crossing the half level; the level from the mask's median, then from its pixels clear of the widest ramps
    (none if too few are); and the ramp's width (px)."""
    from arclight.receiver.image.outline import BLURRED_RAMP_PX, MIN_BODY_PX, RAMP, _rays

    x0, y0, x1, y1 = region.box
    c = region.centroid_px
    dirs, ox, oy = _rays(n_rays, len(np.arange(0.0, 0.5 * np.hypot(x1 - x0, y1 - y0), 0.25, dtype=np.float32)), 0.25)
    prof = cv2.remap(grey, np.float32(c[0]) + ox, np.float32(c[1]) + oy, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    roi, bg = grey[y0:y1, x0:x1], region.background_dn

    def edges(body: float) -> list[tuple[int, float, int, int]]:
        lo, half, hi = (np.float32(bg + q * (body - bg)) for q in (RAMP[0], 0.5, RAMP[1]))
        out = []
        for k in range(n_rays):
            p = prof[k]
            above = np.flatnonzero(p >= hi)
            if not above.size:
                continue
            top = int(above[-1])
            below, gone = np.flatnonzero(p[top + 1:] < lo), np.flatnonzero(np.isnan(p[top + 1:]))
            if not below.size or (gone.size and gone[0] < below[0]):
                continue
            y = p[top:top + 2 + int(below[0])].astype(float)
            mid = (len(y) - 1) / 2
            coef = np.polyfit(np.arange(len(y)) - mid, y, 1)
            coef[-1] -= half
            if coef[-2] >= 0:  # the ramp does not fall at its middle
                continue
            roots = np.roots(coef)
            roots = roots[np.isreal(roots)].real
            root = roots[np.argmin(np.abs(roots))] if roots.size else np.inf
            if abs(root) <= mid:
                out.append((k, top + mid + root, len(y) - 1, top))
        return out

    def ramp(found: list) -> float:
        return 0.25 * float(np.percentile([e[2] for e in found], 90)) if found else 0.0

    body = float(np.median(roi[region.mask]))
    found = edges(body)
    width = ramp(found)
    inside = cv2.distanceTransform(np.pad(region.mask.astype(np.uint8), 1), cv2.DIST_L2, 3)[1:-1, 1:-1]
    if width > BLURRED_RAMP_PX and (inside >= 2.0 + 2 * width).sum() < MIN_BODY_PX:
        return np.zeros((0, 2)), width
    if width > BLURRED_RAMP_PX:
        clear = float(np.median(roi[inside >= 2.0 + 2 * width]))
        if clear != body:
            found = edges(clear)
            width = ramp(found)
    H, W = grey.shape
    pts = []
    for k, at, _, top in found:
        u, v = c[0] + dirs[k, 0] * at * 0.25, c[1] + dirs[k, 1] * at * 0.25
        bloom = saturation_dn is not None and not (prof[k, max(top - 8, 0):top + 1] < saturation_dn).all()
        if 2 <= u <= W - 3 and 2 <= v <= H - 3 and not bloom:
            pts.append((u, v))
    return np.array(pts, dtype=float).reshape(-1, 2), width


def test_rim_from_rays_is_the_plain_numpy_search():
    """The compiled rays' search against numpy: a still lamp's (a sharp edge) to the bit, a blurred one's (a ramp
    of pixels, `BLURRED_RAMP_PX`) to 1e-9 px; lamps of both kinds, some rays saturated, some pixels lost."""
    from arclight.receiver.image.outline import BLURRED_RAMP_PX, rim_and_ramp

    rng = np.random.default_rng(5)
    kinds = []
    for n in range(24):
        h, w = rng.integers(30, 90, size=2)
        yy, xx = np.mgrid[0:h, 0:w]
        cx, cy, a, b = w / 2 + rng.uniform(-3, 3), h / 2 + rng.uniform(-3, 3), w / 2 - 5, h / 2 - 6
        rho2 = ((xx - cx) / a) ** 2 + ((yy - cy) / b) ** 2
        if n % 2:  # a ramp to a flat top, saturated on some rays (bloom within 0-4 px of the half-level fall)
            disc = np.clip(rng.uniform(1.2, 3) - rng.uniform(1, 4) * rho2, 0, 1)
        else:  # a sharp edge: the optics' blur only
            disc = cv2.GaussianBlur((rho2 <= 1).astype(np.float32), (0, 0), rng.uniform(0.5, 0.9))
        grey = np.minimum(10 + 300 * disc + rng.normal(0, 2, (h, w)), 255.0).astype(np.float32)
        grey[rng.integers(0, h, 8), rng.integers(0, w, 8)] = np.nan if rng.random() < 0.3 else 255.0
        region = Region((0, 0, int(w), int(h)), disc > 0.02, 10.3, 2.0, False)  # 10.3: not a float32
        for sat in (None, 249.0, 255.0):  # 255: the clipped samples are at it, not below
            (got, width), (ref, ref_width) = rim_and_ramp(grey, region, saturation_dn=sat), _rim_blurred_numpy(
                grey, region, sat)
            assert np.isclose(width, ref_width, rtol=0, atol=1e-12)
            kinds.append(width > BLURRED_RAMP_PX)
            if width > BLURRED_RAMP_PX:
                assert got.shape == ref.shape and np.allclose(got, ref, rtol=0, atol=1e-9)
            else:
                assert np.array_equal(got, _rim_still_numpy(grey, region, sat))
    assert 0 < sum(kinds) < len(kinds)  # both kinds were met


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
