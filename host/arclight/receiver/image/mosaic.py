"""Stage 1b, raw mosaics: a Bayer sensor's raw image of white lamps, balanced site by site into luminance.

Every site of a Bayer cell sees the same white light through its own colour filter, so dividing each site by
its response relative to green gives a luminance image without interpolation (demosaicing would smear the
fringes across rows). The responses come from the lamps in the image: each image row holds one green site and
one other site side by side, and their ratio over the lamp's pixels is that filter's response whatever the
fringes do along the column. An image whose sites agree is not a mosaic and is left as it is.
"""

from __future__ import annotations

import numpy as np

from arclight.camera.model import site_tile
from arclight.receiver.image.regions import Region

MOSAIC_TOLERANCE = 0.05  # sites that differ from green by less are one luminance image already
MIN_PAIRS = 50  # pixel pairs per row parity a response needs


def site_gains(grey: np.ndarray, regions: list[Region], pattern: str, black_dn: float,
               saturation_dn: float) -> np.ndarray | None:
    """(2, 2) response of each site relative to green, from side-by-side pixel pairs inside the regions (both
    lit and unsaturated); None when the image is not a raw mosaic (its sites agree) or the lamps are too few."""
    sums = np.zeros((2, 2))
    pairs = np.zeros(2, dtype=int)
    for region in regions:
        x0, y0, x1, y1 = region.box
        pix = grey[y0:y1, x0:x1].astype(np.float32)
        ok = region.mask & (pix < saturation_dn) & (pix > region.background_dn + 5 * region.noise_dn)
        c = x0 % 2  # the crop column of the first even image column
        even, odd = pix[:, c::2] - black_dn, pix[:, c + 1 :: 2] - black_dn
        n = min(even.shape[1], odd.shape[1])
        both = ok[:, c::2][:, :n] & ok[:, c + 1 :: 2][:, :n]
        row_parity = np.arange(y0, y1) % 2
        for py in (0, 1):
            sel = both & (row_parity == py)[:, None]
            sums[py] += (even[:, :n][sel].sum(), odd[:, :n][sel].sum())
            pairs[py] += int(sel.sum())
    if pairs.min() < MIN_PAIRS or (sums <= 0).any():
        return None
    gains = np.ones((2, 2), dtype=np.float32)
    for py in (0, 1):
        g = pattern[2 * py : 2 * py + 2].index("G")
        gains[py, 1 - g] = sums[py, 1 - g] / sums[py, g]
    if np.all(np.abs(gains - 1) < MOSAIC_TOLERANCE):
        return None
    return gains


def balance(pix: np.ndarray, gains: np.ndarray, x0: int, y0: int, black_dn: float) -> np.ndarray:
    """A crop of a raw mosaic (top-left pixel at image (x0, y0)) -> luminance in green's DN, black kept."""
    tile = site_tile(gains, x0, y0, pix.shape[0], pix.shape[1])
    return ((pix.astype(np.float32) - black_dn) / tile + black_dn).astype(np.float32)
