"""Stage 6, patterns: the space-time strips (SPEC §5.2) in long exposures -> G' and M'.

In each long exposure a luminaire shows two lit strips brighter than its body (pattern A: N and E; pattern
B: N and W). Each strip is the image of a radius, a straight line through G': so one capture gives G' as the
intersection of its two lines, exactly (perspective keeps lines; the ellipse centre does not give G'). Over
captures the strip lit in both patterns is N; its line meets the rim at M' on the strip's side (the V-PA
paper: "M' is the endpoint of the overlapped line of two sequential codes").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from arclight.geometry.conics import conic_matrix
from arclight.receiver.image.regions import Region


@dataclass(frozen=True)
class StripLine:
    """A lit strip in one capture: a point on it, its unit direction pointing outwards from G', and its weight."""

    point: np.ndarray
    direction: np.ndarray
    pixels: int

    @property
    def angle(self) -> float:
        """Direction angle in the image (rad)."""
        return float(np.arctan2(self.direction[1], self.direction[0]))


def lit_strips(grey: np.ndarray, region: Region, centre_px: np.ndarray, min_pixels: int = 6,
               to_ideal: Callable[[np.ndarray], np.ndarray] | None = None) -> list[StripLine]:
    """The (at most two) strips brighter than the body in a long exposure, as lines in ideal pixels
    (`to_ideal` undoes the lens distortion first: lines are straight only there; `centre_px` is ideal)."""
    x0, y0, x1, y1 = region.box
    roi = grey[y0:y1, x0:x1]
    inner = cv2.erode(region.mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    if inner.sum() < 20:
        return []
    body = float(np.median(roi[inner]))
    lift = body - region.background_dn
    if lift <= 6 * region.noise_dn:
        return []
    bright = inner & (roi > body + 0.5 * lift)
    ys, xs = np.nonzero(bright)
    if xs.size < 2 * min_pixels:
        return []
    w = (roi[ys, xs] - body).astype(float)
    P = np.stack([xs + x0, ys + y0], 1).astype(float)
    if to_ideal is not None:
        P = to_ideal(P)
    d = P - centre_px
    r = np.hypot(d[:, 0], d[:, 1])
    keep = r > 2.0  # the crossing at G' belongs to no strip
    P, d, w = P[keep], d[keep], w[keep]
    ang = np.arctan2(d[:, 1], d[:, 0])
    hist, edges = np.histogram(ang, bins=72, range=(-np.pi, np.pi), weights=w)
    hist = hist + np.roll(hist, 1) + np.roll(hist, -1)
    lines = []
    for _ in range(2):
        k = int(np.argmax(hist))
        if hist[k] <= 0:
            break
        a0 = 0.5 * (edges[k] + edges[k + 1])
        sel = np.abs(np.angle(np.exp(1j * (ang - a0)))) < np.deg2rad(20)
        if sel.sum() >= min_pixels:
            lines.append(_fit_line(P[sel], w[sel], centre_px))
        hist[np.abs(np.angle(np.exp(1j * (0.5 * (edges[:-1] + edges[1:]) - a0)))) < np.deg2rad(25)] = 0
    return lines


def _fit_line(P: np.ndarray, w: np.ndarray, centre: np.ndarray) -> StripLine:
    """Weighted total least squares line through strip pixels, directed away from the centre."""
    m = (P * w[:, None]).sum(0) / w.sum()
    D = P - m
    C = (D * w[:, None]).T @ D
    _, vecs = np.linalg.eigh(C)
    d = vecs[:, -1]
    if np.dot(m - centre, d) < 0:
        d = -d
    return StripLine(m, d, len(P))


def intersect(a: StripLine, b: StripLine) -> np.ndarray | None:
    """Intersection of two strip lines, or None when they are near parallel."""
    A = np.stack([a.direction, -b.direction], 1)
    if abs(np.linalg.det(A)) < 0.2:
        return None
    s = np.linalg.solve(A, b.point - a.point)
    return a.point + s[0] * a.direction


def line_meets_conic(line: StripLine, conic: np.ndarray) -> np.ndarray | None:
    """Where the strip's line leaves the rim on its own side (conic coefficients in the same pixels)."""
    C = conic_matrix(conic)
    p = np.array([*line.point, 1.0])
    d = np.array([*line.direction, 0.0])
    qa, qb, qc = d @ C @ d, 2 * p @ C @ d, p @ C @ p
    disc = qb * qb - 4 * qa * qc
    if qa == 0 or disc < 0:
        return None
    roots = [(-qb + s * np.sqrt(disc)) / (2 * qa) for s in (1.0, -1.0)]
    s_out = max(roots)
    return line.point + s_out * line.direction


@dataclass
class PatternTrack:
    """Strip lines of one luminaire over captures, grouped by direction; N is the one seen in both patterns."""

    groups: list[list[StripLine]]

    def __init__(self) -> None:
        self.groups = []
        self.captures: list[tuple[int, ...]] = []

    def add(self, lines: list[StripLine]) -> None:
        """Fold one capture's strips in (each joins the group with the same direction, or a new one)."""
        seen = []
        for ln in lines:
            for gi, g in enumerate(self.groups):
                if np.dot(g[0].direction, ln.direction) > np.cos(np.deg2rad(20)):
                    g.append(ln)
                    seen.append(gi)
                    break
            else:
                self.groups.append([ln])
                seen.append(len(self.groups) - 1)
        if len(lines) == 2:
            self.captures.append(tuple(sorted(seen)))

    def _merged(self, g: list[StripLine]) -> StripLine:
        pts = np.array([ln.point for ln in g])
        ds = np.array([ln.direction for ln in g])
        d = ds.mean(0)
        return StripLine(pts.mean(0), d / np.linalg.norm(d), sum(ln.pixels for ln in g))

    def north(self) -> StripLine | None:
        """The N strip: in every two-strip capture, and at least two different pairs seen."""
        if len(set(self.captures)) < 2:
            return None
        common = set(self.captures[0])
        for c in self.captures[1:]:
            common &= set(c)
        if len(common) != 1:
            return None
        return self._merged(self.groups[common.pop()])

    def centre(self) -> np.ndarray | None:
        """G' from the strips: least-squares meeting point of every strip line seen."""
        if not self.captures:
            return None
        lines = [self._merged(g) for g in self.groups if len(g) > 0]
        if len(lines) < 2:
            return None
        A, b = np.zeros((2, 2)), np.zeros(2)
        for ln in lines:
            nrm = np.array([-ln.direction[1], ln.direction[0]])
            A += ln.pixels * np.outer(nrm, nrm)
            b += ln.pixels * nrm * (nrm @ ln.point)
        if np.linalg.cond(A) > 1e6:
            return None
        return np.linalg.solve(A, b)
