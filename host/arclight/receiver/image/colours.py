"""Stage: colours, GOPA landmarks in a colour capture -> named LED points `r{row}c{col}` (SPEC §5.4).

LED blobs are found on the background-subtracted sum of the three channels, each one's centre by its weighted
centroid and its colour classified R, G or B by hue (OpenCV's HSV of the blob's summed colour; too little
saturation leaves it unknown). Blobs are grouped into landmarks by nearest-neighbour links; a group with as
many blobs as a map landmark has LEDs is fitted as a projective M x N grid from its four hull corners (every
corner assignment that keeps the side of the landmark the camera can see: mirrored views are never read),
the red header row gives the orientation, and the code read row by row must equal the map's `code`. A Bayer
raw capture is demosaiced with cv2.cvtColor first. Points are given as ideal pinhole pixels (undistorted).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from pathlib import Path

import cv2
import numpy as np

from arclight.camera.model import CameraModel
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.receiver.image.load import ImageError, load_image, srgb_to_linear
from arclight.receiver.image.regions import background_level


@dataclass(frozen=True)
class ColourParams:
    """Landmark search settings; defaults in one place."""

    k_sigma: float = 6.0  # blob threshold above the background, in noise sigmas of the channel sum
    min_fraction: float = 0.03  # ... and at least this share of the brightest blob's peak
    min_saturation: float = 0.15  # HSV saturation below which a blob's colour is unknown (JPEG's 4:2:0 chroma
    # leaves a 1-2 px LED about a third of its saturation; a clipped white core has none)
    min_flux: float = 5.0  # a blob's flux must reach this many pixel thresholds (JPEG blips are a pixel or two)
    artefact_ratio: float = 0.25  # a blob this much fainter than a neighbour within artefact_px is its ringing
    artefact_px: float = 16.0  # (two JPEG blocks)
    link: float = 2.5  # blobs closer than this many times their nearest-neighbour distance are one landmark
    max_residual: float = 0.25  # grid node to blob, as a share of the smallest node spacing
    max_blobs: int = 2000  # more than this is not a ceiling of landmarks (noise, a lit scene)


@dataclass(frozen=True)
class Blob:
    """One LED image: centre (raw px), colour letter (R, G, B, or ? when unsure), hue (deg), saturation; `cut`
    when it touches the image edge (its colour counts, its centre is biased and is not given)."""

    centre_px: np.ndarray
    colour: str
    hue_deg: float
    saturation: float
    flux_dn: float
    cut: bool = False


@dataclass(frozen=True)
class LandmarkReading:
    """One group of blobs as read: the map landmark it is (or None and why), the code seen and the points."""

    id: str | None
    code_seen: str | None
    rotation_deg: int | None  # the image's turn of the grid, multiples of 90
    points_px: dict[str, np.ndarray]  # r{row}c{col} -> ideal pinhole px
    residual_px: float | None  # rms of the blobs about the fitted projective grid
    blobs: int
    why: str | None = None


MIN_GROUP = 4  # blobs a group needs to be reported as a landmark-like thing
BAYER_TO_BGR = {p: getattr(cv2, f"COLOR_Bayer{p}2BGR") for p in ("RGGB", "BGGR", "GRBG", "GBRG")}


def to_colour(pixels: np.ndarray, cam: CameraModel, max_dn: float) -> np.ndarray:
    """Pixels of a capture -> (H, W, 3) float32 BGR in linear DN: a Bayer raw (one channel, the camera has a
    pattern) is demosaiced; a grey image without a pattern has no colours and raises ImageError."""
    img = np.asarray(pixels)
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[:, :, :3]
    if img.ndim == 2:
        if cam.sensor.bayer == "none":
            raise ImageError("a grey image has no colours: GOPA landmarks need a colour capture, or a Bayer raw "
                             "with a camera whose sensor names its bayer pattern")
        raw = img if img.dtype in (np.uint8, np.uint16) else np.clip(np.rint(img), 0, max_dn).astype(np.uint16)
        img = cv2.cvtColor(raw, BAYER_TO_BGR[cam.sensor.bayer])
    out = img.astype(np.float32)
    if cam.sensor.transfer == "srgb":
        out = srgb_to_linear(out, max_dn)
    return out


def load_colour(path: str | Path, cam: CameraModel) -> np.ndarray:
    """A capture file -> (H, W, 3) float32 BGR linear DN (the checks of `load_image`, then the colours)."""
    img = load_image(path)  # missing, not an image, truncated, too big: one clear ImageError
    pixels = cv2.imread(str(path), cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)
    return to_colour(pixels, cam, img.max_dn)


def classify(bgr: np.ndarray, min_saturation: float) -> tuple[str, float, float]:
    """(colour letter, hue deg, saturation) of a summed blob colour (B, G, R, background removed)."""
    c = np.clip(np.asarray(bgr, dtype=np.float32), 0, None)
    top = float(c.max())
    if top <= 0:
        return "?", 0.0, 0.0
    h, s, _ = cv2.cvtColor((c / top).reshape(1, 1, 3), cv2.COLOR_BGR2HSV)[0, 0]
    if s < min_saturation:
        return "?", float(h), float(s)
    letter = "R" if (h < 60 or h >= 300) else ("G" if h < 180 else "B")
    return letter, float(h), float(s)


def find_leds(colour: np.ndarray, params: ColourParams = ColourParams()) -> list[Blob]:
    """LED blobs of a (H, W, 3) BGR linear image, with their centres and colours."""
    bg = [background_level(np.ascontiguousarray(colour[::2, ::2, k])) for k in range(3)]  # a flat ceiling
    sub = colour - np.array([b[0] for b in bg], dtype=np.float32)
    total = sub.sum(axis=2)
    sigma = float(np.sqrt(sum(b[1] ** 2 for b in bg)))
    peak = float(cv2.blur(total, (3, 3)).max())
    thr = max(params.k_sigma * sigma, params.min_fraction * peak)
    if peak <= params.k_sigma * sigma:
        return []
    mask = (total > thr).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n - 1 > params.max_blobs:
        return []
    blobs = []
    for i in range(1, n):
        x0, y0, w, h, _ = stats[i]
        x1, y1 = x0 + w, y0 + h
        lab = labels[y0:y1, x0:x1]
        # the blob's box, other blobs' pixels out; the sub-threshold pixels stay in (zero-mean noise, no bias)
        win = np.where((lab != i) & (lab != 0), 0.0, total[y0:y1, x0:x1])
        flux = float(win.sum())
        if flux <= 0:
            continue
        ys, xs = np.mgrid[y0:y1, x0:x1]
        centre = np.array([(win * xs).sum() / flux, (win * ys).sum() / flux])
        keep = (lab == i) | (lab == 0)  # the blob and the faint pixels beside it, where JPEG spreads its chroma
        letter, hue, sat = classify(sub[y0:y1, x0:x1][keep].sum(axis=0), params.min_saturation)
        cut = x0 == 0 or y0 == 0 or x1 == total.shape[1] or y1 == total.shape[0]
        blobs.append(Blob(centre, letter, hue, sat, flux, cut))
    return _drop_artefacts(blobs, thr, params)


def _drop_artefacts(blobs: list[Blob], thr: float, params: ColourParams) -> list[Blob]:
    """Blobs much fainter than a neighbour a few px away are ringing (JPEG) or glare, and blobs of a pixel or
    two just over the threshold are noise (JPEG blips): not LEDs."""
    blobs = [b for b in blobs if b.flux_dn >= params.min_flux * thr]
    if len(blobs) < 2:
        return blobs
    c = np.array([b.centre_px for b in blobs])
    f = np.array([b.flux_dn for b in blobs])
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    fainter = (d < params.artefact_px) & (f[:, None] < params.artefact_ratio * f[None, :])
    return [b for b, bad in zip(blobs, fainter.any(axis=1), strict=True) if not bad]


def group_blobs(points: np.ndarray, link: float) -> list[np.ndarray]:
    """Indices of the blobs of each landmark: single linkage, two blobs linked when closer than `link` times
    the smaller of their nearest-neighbour distances (a lone noise blob far away joins nothing)."""
    from scipy.sparse.csgraph import connected_components

    n = len(points)
    if n == 0:
        return []
    if n == 1:
        return [np.array([0])]
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    np.fill_diagonal(d, np.inf)
    nn = d.min(axis=1)
    adj = d < link * np.minimum(nn[:, None], nn[None, :])
    k, lab = connected_components(adj, directed=False)
    return [np.flatnonzero(lab == j) for j in range(k)]


def grid_shape(lum: Luminaire) -> tuple[int, int] | None:
    """(M rows, N columns) of a map landmark from its LED point names, when they form a full grid."""
    rc = [tuple(int(x) for x in k[1:].split("c")) for k in lum.extra_points_m
          if k.startswith("r") and "c" in k and k[1:].replace("c", "", 1).isdigit()]
    if not rc:
        return None
    m, n = max(r for r, _ in rc) + 1, max(c for _, c in rc) + 1
    return (m, n) if len(set(rc)) == m * n else None


def visible_handedness(lum: Luminaire, shape: tuple[int, int]) -> float:
    """Sign of det d(u, v)/d(col, row) in an image taken from the lit side: -sign((e_col x e_row) . n)."""
    p = lum.extra_points_m
    e_col = p["r0c1"] - p["r0c0"] if shape[1] > 1 else np.zeros(3)
    e_row = p["r1c0"] - p["r0c0"] if shape[0] > 1 else np.zeros(3)
    return -float(np.sign(np.cross(e_col, e_row) @ lum.normal))


def _corners(pts: np.ndarray) -> np.ndarray | None:
    """The four hull points that span the largest quadrilateral, in hull order."""
    hull = cv2.convexHull(pts.astype(np.float32), returnPoints=False).ravel()
    if len(hull) < 4:
        return None
    best, best_area = None, 0.0
    for q in combinations(hull, 4):
        x, y = pts[list(q), 0], pts[list(q), 1]
        area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if area > best_area:
            best, best_area = np.array(q), area
    return best


def fit_grids(pts: np.ndarray, m: int, n: int, handedness: float,
              max_residual: float) -> list[tuple[int, np.ndarray, float]]:
    """Every placement of an m x n grid on the points that a camera on the lit side can see: (rotation step,
    node -> point index (row-major), rms residual px)."""
    if len(pts) != m * n:
        return []
    corners = _corners(pts)
    if corners is None:
        return []
    grid = np.array([[c, r] for r in range(m) for c in range(n)], dtype=np.float64)
    ideal = np.array([[0, 0], [n - 1, 0], [n - 1, m - 1], [0, m - 1]], dtype=np.float32)
    out = []
    for step in range(4):
        for direction in (1, -1):
            img = pts[corners[[(step + direction * k) % 4 for k in range(4)]]].astype(np.float32)
            Hg = cv2.getPerspectiveTransform(ideal, img)
            if _handedness(Hg, (n - 1) / 2, (m - 1) / 2) != handedness:
                continue  # a mirror view: never read
            nodes = cv2.perspectiveTransform(grid[None].astype(np.float32), Hg)[0].astype(np.float64)
            d = np.linalg.norm(nodes[:, None] - pts[None], axis=2)
            idx = d.argmin(axis=1)
            if len(set(idx.tolist())) != len(idx):
                continue
            spacing = _min_spacing(nodes, m, n)
            H2, _ = cv2.findHomography(grid, pts[idx], 0)
            if H2 is None:
                continue
            fit = cv2.perspectiveTransform(grid[None], H2)[0]
            res = np.linalg.norm(fit - pts[idx], axis=1)
            if res.max() > max_residual * spacing:
                continue
            out.append((step, idx, float(np.sqrt(np.mean(res**2)))))
    return out


def _handedness(Hg: np.ndarray, c: float, r: float) -> float:
    p = cv2.perspectiveTransform(np.array([[[c, r], [c + 1e-3, r], [c, r + 1e-3]]], dtype=np.float64), Hg)[0]
    a, b = p[1] - p[0], p[2] - p[0]
    return float(np.sign(a[0] * b[1] - a[1] * b[0]))


def _min_spacing(nodes: np.ndarray, m: int, n: int) -> float:
    g = nodes.reshape(m, n, 2)
    steps = []
    if n > 1:
        steps.append(np.linalg.norm(np.diff(g, axis=1), axis=2).min())
    if m > 1:
        steps.append(np.linalg.norm(np.diff(g, axis=0), axis=2).min())
    return float(min(steps))


def read_landmarks(colour: np.ndarray, cam: CameraModel, lum_map: LuminaireMap,
                   params: ColourParams = ColourParams()) -> list[LandmarkReading]:
    """Every landmark-like group of LED blobs in a colour capture, matched to the map's landmarks by code."""
    candidates = {lid: (lum, grid_shape(lum)) for lid, lum in lum_map.luminaires.items() if lum.code is not None}
    candidates = {k: v for k, v in candidates.items() if v[1] is not None and v[1][0] * v[1][1] == len(v[0].code)}
    blobs = find_leds(colour, params)
    if not blobs:
        return []
    raw = np.array([b.centre_px for b in blobs])
    ideal = cam.undistort(raw)
    readings = []
    for group in group_blobs(ideal, params.link):
        if len(group) < MIN_GROUP:
            continue  # a stray blob or two (noise, a reflection) is not a landmark
        readings.append(_read_group(group, ideal, blobs, candidates, params))
    return readings


def _read_group(group: np.ndarray, ideal: np.ndarray, blobs: list[Blob], candidates: dict,
                params: ColourParams) -> LandmarkReading:
    """One blob group -> the landmark it is, or why not."""
    pts = ideal[group]
    letters = np.array([blobs[i].colour for i in group])
    shapes = {v[1] for v in candidates.values()}
    fits = []
    for m, n in sorted(shapes):
        hand = {visible_handedness(lum, s) for lum, s in candidates.values() if s == (m, n)}
        for h in hand:
            fits += [(m, n, *f) for f in fit_grids(pts, m, n, h, params.max_residual)]
    if not fits:
        sizes = ", ".join(sorted({f"{m * n}" for m, n in shapes})) or "none"
        return LandmarkReading(None, None, None, {}, None, len(group),
                               f"{len(group)} LED blobs do not form a whole landmark grid (map landmarks have "
                               f"{sizes} LEDs)")
    header = [(m, n, step, idx, rms) for m, n, step, idx, rms in fits if "".join(letters[idx[:n]]) == "R" * n]
    if not header:
        seen = "".join(letters[fits[0][3]])
        return LandmarkReading(None, seen, None, {}, fits[0][4], len(group),
                               f"no red header row in any orientation (colours seen {seen})")
    m, n, step, idx, rms = header[0]
    code = "".join(letters[idx])
    points = {f"r{k // n}c{k % n}": pts[j] for k, j in enumerate(idx) if not blobs[group[j]].cut}
    for lid, (lum, s) in candidates.items():
        if s == (m, n) and lum.code == code:
            return LandmarkReading(lid, code, 90 * step, points, rms, len(group))
    mirror = "".join(np.array(list(code)).reshape(m, n)[:, ::-1].ravel())
    twin = [lid for lid, (lum, s) in candidates.items() if s == (m, n) and lum.code == mirror]
    why = f"code {code} matches no map landmark"
    if "?" in code:
        why += " (? = a colour that could not be told)"
    if twin:
        why += f"; it is the mirror image of {twin[0]}'s code (mounted or mapped mirrored?)"
    return LandmarkReading(None, code, 90 * step, {}, rms, len(group), why)


def landmark_observations(readings: list[LandmarkReading]) -> tuple[LuminaireObservation, ...]:
    """The identified landmarks as observation entries: no contour, the LED points by name."""
    return tuple(LuminaireObservation(r.id, np.zeros((0, 2)), dict(r.points_px), None)
                 for r in readings if r.id is not None)


def landmark_report(readings: list[LandmarkReading]) -> list[dict]:
    """One report line per landmark-like group: id (or why not), code seen, rotation, residual."""
    return [{"id": r.id, "code_seen": r.code_seen, "rotation_deg": r.rotation_deg, "leds": r.blobs,
             "residual_px": None if r.residual_px is None else round(r.residual_px, 3),
             **({"why": r.why} if r.why else {})} for r in readings]


def add_landmarks(obs: Observations, colour: np.ndarray, cam: CameraModel, lum_map: LuminaireMap,
                  params: ColourParams = ColourParams()) -> tuple[Observations, list[dict]]:
    """The receiver's hook: `obs` with the landmarks identified in one colour capture added, and their report.
    With no other luminaire in `obs`, the pixel sigma becomes the landmarks' grid residual (floor 0.05 px)."""
    readings = read_landmarks(colour, cam, lum_map, params)
    new = landmark_observations(readings)
    sig = obs.pixel_sigma_px
    if new and not obs.luminaires:
        rms = [r.residual_px for r in readings if r.id is not None and r.residual_px is not None]
        sig = max(float(np.median(rms)) * 1.6, 0.05) if rms else sig  # rms of 2N residuals about an 8-dof fit
    out = Observations(obs.camera, tuple(obs.luminaires) + new, pixel_sigma_px=sig,
                       accelerometer_mps2=obs.accelerometer_mps2, orientation_prior=obs.orientation_prior)
    return out, landmark_report(readings)
