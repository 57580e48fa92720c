"""Stage 6, patterns: the space-time strips (SPEC §5.2) in long exposures -> G' and M'.

In each long exposure a luminaire shows two lit strips brighter than its body (pattern A: N and E; pattern
B: N and W). Each strip is the image of a radius, a straight line through G': so one capture gives G' as the
intersection of its two lines, exactly (perspective keeps lines; the ellipse centre does not give G'). Over
captures the strip lit in both patterns is N; its line meets the rim at M' on the strip's side (the V-PA
paper: "M' is the endpoint of the overlapped line of two sequential codes").

The lines come from a model fit of every pixel inside the rim (body level + two blurred bands through a
common G'), not from thresholded pixels: a lamp 12 px across its minor axis has strips only 0.3-0.6 of the
body above it, spread by the blur. A fit that is not confident (a faint strip, G' uncertain by more than
0.15 px, strips not 90 deg apart on the luminaire through the rim conic) gives no lines: a wrong G' is worse
than none.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from arclight.capture.shape import load_shape
from arclight.geometry.conics import ConicFitError, Ellipse, conic_matrix, conic_to_ellipse
from arclight.receiver.image.regions import Region, median
from arclight.receiver.image.strip_model import StripSolution, residuals, solve_strips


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


FIT_MARGIN_PX = 1.8  # pixels this close to the rim are left out: the blurred rim edge is not part of the model
MIN_STRIP_SNR = 8.0  # each strip's fitted amplitude over its standard error
MAX_G_SIGMA_PX = 0.15  # G' from one capture is refused when its standard error exceeds this (wrong G' is worse
# than none: the integrity monitor would flag an honest map)
MAX_FRAME_ANGLE_ERR_DEG = 6.0  # the two strips are radii 90 deg apart on the luminaire (SPEC §5.1 layout 1)
MAX_FIT_BOX_PX = 40_000  # larger lamps are sampled every few pixels (their strips are many pixels wide)
ANGLE_BINS = 90  # the coarse search: body-normalised excess summed in 4-degree sectors around the rim's centre
BLUR_RANGE_PX = (0.2, 3.0)  # the strips' blur the fit may take (sigma, px): beyond it the model is not a strip
STRIP_LO = np.array([0.0, -np.inf, -np.inf, -np.inf, -np.inf, 0.0, 0.0, BLUR_RANGE_PX[0]])  # the fit's bounds: body
STRIP_HI = np.array([np.inf] * 7 + [BLUR_RANGE_PX[1]])  # and amplitudes >= 0, the blur within BLUR_RANGE_PX
MAX_FIT_EVALUATIONS = 100  # a fit not converged by then is refused (a good one takes 3-5)
XTOL_PX = 1e-3  # converged when a step moves G', the strips' ends and the blur by less than this (G' is known to
# 0.01-0.1 px)


@dataclass(frozen=True)
class StripFit:
    """One capture's two-strip model fit: G' (ideal px), the two strip angles, and the fit's confidence."""

    g: np.ndarray
    angles: tuple[float, float]
    g_sigma_px: float  # largest standard error of G' (covariance scaled by the residual)
    snr: tuple[float, float]  # each strip's amplitude over its standard error
    frame_angle_deg: float  # the strips' angle on the luminaire, from the rim conic (90 for layout 1)
    pixels: int
    blur_px: float

    def refusal(self) -> str | None:
        """Why this fit's G' is not to be used, or None when it is confident."""
        if min(self.snr) < MIN_STRIP_SNR:
            return f"a strip too faint (SNR {min(self.snr):.1f} < {MIN_STRIP_SNR:g})"
        if self.g_sigma_px > MAX_G_SIGMA_PX:
            return f"G' uncertain ({self.g_sigma_px:.2f} px > {MAX_G_SIGMA_PX:g} px)"
        if abs(self.frame_angle_deg - 90.0) > MAX_FRAME_ANGLE_ERR_DEG:
            return f"strips {self.frame_angle_deg:.0f} deg apart on the luminaire, not 90"
        return None

    def lines(self) -> list[StripLine]:
        """The two strips as lines through G'."""
        return [StripLine(self.g.copy(), np.array([np.cos(t), np.sin(t)]), self.pixels) for t in self.angles]


def lit_strips(grey: np.ndarray, region: Region, conic: np.ndarray, blur_sigma_px: float = 0.6,
               to_ideal: Callable[[np.ndarray], np.ndarray] | None = None) -> list[StripLine]:
    """The two lit strips of a long exposure as lines through G' (ideal pixels; `to_ideal` undoes the lens
    distortion first, `conic` is the rim in ideal pixels), or none when the fit is not confident."""
    fit = fit_strips(grey, region, conic, blur_sigma_px, to_ideal)
    return [] if fit is None or fit.refusal() else fit.lines()


def fit_strips(grey: np.ndarray, region: Region, conic: np.ndarray, blur_sigma_px: float = 0.6,
               to_ideal: Callable[[np.ndarray], np.ndarray] | None = None) -> StripFit | None:
    """Least-squares fit of the intensity inside the rim: the body level plus two blurred radial strips
    through a common G' (angles, amplitudes, blur), started from a sector search of the excess over the
    body. No pixel is thresholded, so a 12 px lamp's faint strips still give G'. None: nothing to fit."""
    problem = strip_problem(grey, region, conic, blur_sigma_px, to_ideal)
    return None if problem is None else _confidence(problem, solve(problem))


@dataclass(frozen=True)
class StripProblem:
    """What the strip fit fits: pixels (ideal px) and their values, the start p0 (strip_model's parameters),
    the rim conic's matrix, the strips' widths (px), and the rim's centre with how far G' may lie from it."""

    P: np.ndarray
    I: np.ndarray
    p0: np.ndarray
    C: np.ndarray
    widths: tuple[float, float]
    centre: np.ndarray
    max_shift_px: float

    def residuals(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """model(p) - I per pixel and the Jacobian's rows (strip_model.residuals)."""
        strip = load_shape().strips[0]
        return residuals(self.P, self.I, p, self.C, strip.r0, strip.r1, self.widths)


def strip_problem(grey: np.ndarray, region: Region, conic: np.ndarray, blur_sigma_px: float = 0.6,
                  to_ideal: Callable[[np.ndarray], np.ndarray] | None = None) -> StripProblem | None:
    """The pixels the strip fit needs and its start: the body's median, the two strongest sectors of the
    excess over it, the bands around them (plus every 7th pixel), each band's line (second moments) and where
    the lines meet. None: no lamp to fit (too thin, too faint, too few pixels)."""
    try:
        el = conic_to_ellipse(conic)
    except ConicFitError:
        return None
    inner = _inner_pixels(grey, region, el, to_ideal)
    if inner is None:
        return None
    P, I = inner
    body = median(I)
    lift = body - region.background_dn
    if lift <= 6 * region.noise_dn:
        return None
    c = np.array([el.x0, el.y0])
    angles = _sector_peaks((I - body) / lift, P - c)
    s0 = max(blur_sigma_px, 0.4)
    widths = _strip_widths(el, angles, load_shape().strip_width)
    half_px = 3 * s0 + 1.0 + 0.5 * max(widths)
    P, I = _near_lines(P, I, c, angles, half_px)
    if len(I) < 30:
        return None
    g0, angles0 = _line_start(P, I, c, angles, body, half_px, 0.3 * el.b)
    p0 = np.array([body, g0[0], g0[1], angles0[0], angles0[1], 0.5 * lift, 0.5 * lift, s0])
    return StripProblem(P, I, np.clip(p0, STRIP_LO + 1e-6, STRIP_HI - 1e-6), conic_matrix(conic), widths, c,
                        0.3 * el.b)


def solve(problem: StripProblem) -> StripSolution:
    """The bounded least-squares fit from the problem's start (strip_model.solve_strips), to XTOL_PX."""
    strip = load_shape().strips[0]
    p0 = problem.p0
    reach = max(problem.max_shift_px / 0.3, 1.0)  # the rim's minor semi-axis: an angle step moves a strip's end
    # this much
    level = XTOL_PX * max(p0[5], p0[6])  # the levels to a thousandth of the strips' (a strip's SNR is >= 8)
    xtol = np.array([level, XTOL_PX, XTOL_PX, XTOL_PX / reach, XTOL_PX / reach, level, level, XTOL_PX])
    return solve_strips(problem.P, problem.I, p0, problem.C, strip.r0, strip.r1, problem.widths, STRIP_LO,
                        STRIP_HI, MAX_FIT_EVALUATIONS, xtol)


def _confidence(problem: StripProblem, sol: StripSolution) -> StripFit | None:
    """The fit's confidence from its covariance (scaled by the residual); None when it did not converge (or
    its pixels held a NaN), ends in no strips (an amplitude <= 0, a blur out of 0.2-3 px) or with G' farther
    than `max_shift_px` from the rim's centre (perspective moves G' little)."""
    p = sol.p
    at_bound = min(p[5], p[6]) <= 1e-9 or not BLUR_RANGE_PX[0] + 1e-6 < p[7] < BLUR_RANGE_PX[1] - 1e-6
    if not sol.converged or not np.isfinite(sol.cost) or at_bound or \
            np.hypot(*(p[1:3] - problem.centre)) > problem.max_shift_px:
        return None
    n = len(problem.I)
    try:
        cov = np.linalg.inv(sol.JtJ) * sol.cost / max(n - len(p), 1)
    except np.linalg.LinAlgError:
        return None
    sd = np.sqrt(np.maximum(np.diag(cov), 1e-300))
    g = p[1:3].copy()
    g_sigma = float(np.sqrt(max(np.linalg.eigvalsh(cov[1:3, 1:3]).max(), 0.0)))
    return StripFit(g, (float(p[3]), float(p[4])), g_sigma, (float(p[5] / sd[5]), float(p[6] / sd[6])),
                    frame_angle_deg(problem.C, g, p[3], p[4]), n, float(p[7]))


def _inner_pixels(grey: np.ndarray, region: Region, el: Ellipse,
                  to_ideal: Callable[[np.ndarray], np.ndarray] | None) -> tuple[np.ndarray, np.ndarray] | None:
    """Ideal coordinates and values of the box's pixels at least FIT_MARGIN_PX inside the rim ellipse."""
    a_in, b_in = el.a - FIT_MARGIN_PX, el.b - FIT_MARGIN_PX
    if b_in < 1.5:
        return None
    x0, y0, x1, y1 = region.box
    step = max(int(np.ceil(np.sqrt((x1 - x0) * (y1 - y0) / MAX_FIT_BOX_PX))), 1)  # a large lamp: every step-th
    xs, ys = np.arange(x0, x1, step, dtype=float), np.arange(y0, y1, step, dtype=float)
    P = np.empty((ys.size * xs.size, 2))  # the sampled pixels row by row, (x, y)
    P[:, 0], P[:, 1] = np.tile(xs, ys.size), np.repeat(ys, xs.size)
    if to_ideal is not None:
        P = to_ideal(P)
    values = np.ascontiguousarray(grey[y0:y1:step, x0:x1:step], dtype=float).ravel()
    P, I = _inside_ellipse(np.ascontiguousarray(P), values, el.x0, el.y0, np.cos(el.angle_rad), np.sin(el.angle_rad),
                           a_in, b_in)
    return None if len(I) < 30 else (P, I)


@njit(cache=True)
def _inside_ellipse(P: np.ndarray, values: np.ndarray, x0: float, y0: float, ca: float, sa: float, a: float,
                    b: float) -> tuple[np.ndarray, np.ndarray]:
    """The points inside the ellipse (centre, axis direction, semi-axes) and their values, in order."""
    inside = np.empty(P.shape[0], dtype=np.bool_)
    for i in range(P.shape[0]):
        dx, dy = P[i, 0] - x0, P[i, 1] - y0
        inside[i] = ((dx * ca + dy * sa) / a) ** 2 + ((-dx * sa + dy * ca) / b) ** 2 < 1.0
    return _select(P, values, inside)


@njit(cache=True)
def _select(P: np.ndarray, values: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P[keep], values[keep] in one pass."""
    n = keep.sum()
    P_out, out = np.empty((n, 2)), np.empty(n)
    k = 0
    for i in range(P.shape[0]):
        if keep[i]:
            P_out[k, 0], P_out[k, 1], out[k] = P[i, 0], P[i, 1], values[i]
            k += 1
    return P_out, out


def _sector_peaks(excess: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """The two strongest directions of the body-normalised excess around the centre (rad), >= 28 deg apart."""
    h = _sector_sums(excess, d, ANGLE_BINS)
    h = h + 0.5 * (np.concatenate((h[-1:], h[:-1])) + np.concatenate((h[1:], h[:1])))  # each with its neighbours
    peaks = []
    for _ in range(2):
        i = int(np.argmax(h))
        peaks.append((i + 0.5) / ANGLE_BINS * 2 * np.pi - np.pi)
        h[(i + np.arange(-6, 7)) % ANGLE_BINS] = -np.inf  # 24 deg either side
    return peaks[0], peaks[1]


@njit(cache=True)
def _sector_sums(excess: np.ndarray, d: np.ndarray, bins: int) -> np.ndarray:
    """The excess summed per direction sector around the centre (points within 1 px of it left out)."""
    h = np.zeros(bins)
    for i in range(d.shape[0]):
        if d[i, 0] * d[i, 0] + d[i, 1] * d[i, 1] > 1.0:
            h[int((_atan2(d[i, 1], d[i, 0]) + math.pi) / (2 * math.pi) * bins) % bins] += excess[i]
    return h


@njit(cache=True)
def _atan2(y: float, x: float) -> float:
    """atan2 to 2e-8 rad (Abramowitz & Stegun 4.4.49 on the octant), a fifth of libm's cost: the sector sums
    take one per pixel inside the rim."""
    ax, ay = abs(x), abs(y)
    if ax == 0.0 and ay == 0.0:
        return 0.0
    z = min(ax, ay) / max(ax, ay)
    z2 = z * z
    t = z * (1.0 + z2 * (-0.3333314528 + z2 * (0.1999355085 + z2 * (-0.1420889944 + z2 * (
        0.1065626393 + z2 * (-0.0752896400 + z2 * (0.0429096138 + z2 * (-0.0161657367 + z2 * 0.0028662257))))))))
    if ay > ax:
        t = 0.5 * math.pi - t
    if x < 0.0:
        t = math.pi - t
    return -t if y < 0.0 else t


def _near_lines(P: np.ndarray, I: np.ndarray, c: np.ndarray, angles: tuple[float, float],
                half_px: float) -> tuple[np.ndarray, np.ndarray]:
    """The pixels the fit needs: a band of `half_px` around each coarse strip direction (wider with the radius,
    for the sector's 4 degrees) plus every 7th pixel for the body level; a large lamp's fit stays small."""
    return _in_bands(P, I, c[0], c[1], np.array(angles), half_px)


@njit(cache=True)
def _in_bands(P: np.ndarray, values: np.ndarray, cx: float, cy: float, angles: np.ndarray,
              half_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Every 7th point, and those within half_px + 7 % of their radius of a ray from the centre at an angle,
    with their values."""
    keep = np.zeros(P.shape[0], dtype=np.bool_)
    cs, sn = np.cos(angles), np.sin(angles)
    for i in range(P.shape[0]):
        if i % 7 == 0:
            keep[i] = True
            continue
        dx, dy = P[i, 0] - cx, P[i, 1] - cy
        r = math.hypot(dx, dy)
        for k in range(len(angles)):
            if abs(-dx * sn[k] + dy * cs[k]) < half_px + 0.07 * r and dx * cs[k] + dy * sn[k] > -2.0:
                keep[i] = True
                break
    return _select(P, values, keep)


def _line_start(P: np.ndarray, I: np.ndarray, c: np.ndarray, angles: tuple[float, float], body: float,
                half_px: float, max_shift_px: float) -> tuple[np.ndarray, tuple[float, float]]:
    """A closer start than the 4-degree sectors: each strip's line from the second moments of its band's
    excess over the body (weighted principal axis), G' where the two lines meet. The rim's centre `c` and the
    sectors' angles where the lines do not meet near it."""
    d = P - c
    excess = I - body
    noise = 1.4826 * median(np.abs(excess))
    points, dirs = [], []
    for t in angles:
        weight, m, cov = _band_moments(d, excess - 3 * noise, t, half_px, 0.15 * max_shift_px)
        if weight <= 0:
            return c, angles
        v = np.linalg.eigh(cov)[1][:, 1]
        points.append(m)
        dirs.append(v if v[0] * np.cos(t) + v[1] * np.sin(t) > 0 else -v)
    A = np.array([[dirs[0][0], -dirs[1][0]], [dirs[0][1], -dirs[1][1]]])  # the directions as columns
    if abs(np.linalg.det(A)) < 0.2:
        return c, angles
    g = points[0] + np.linalg.solve(A, points[1] - points[0])[0] * dirs[0]
    if np.hypot(*g) > max_shift_px:
        return c, angles
    return c + g, (float(np.arctan2(dirs[0][1], dirs[0][0])), float(np.arctan2(dirs[1][1], dirs[1][0])))


@njit(cache=True)
def _band_moments(d: np.ndarray, excess: np.ndarray, t: float, half_px: float,
                  min_along: float) -> tuple[float, np.ndarray, np.ndarray]:
    """The positive excess's total, mean point and second central moments over the band of half_px + 7 % of
    the radius around the ray at angle t (from min_along on)."""
    c, s = math.cos(t), math.sin(t)
    sw = sx = sy = sxx = sxy = syy = 0.0
    for i in range(d.shape[0]):
        dx, dy = d[i, 0], d[i, 1]
        w = excess[i]
        if w <= 0.0 or dx * c + dy * s <= min_along or abs(-dx * s + dy * c) >= half_px + 0.07 * math.hypot(dx, dy):
            continue
        sw += w
        sx += w * dx
        sy += w * dy
        sxx += w * dx * dx
        sxy += w * dx * dy
        syy += w * dy * dy
    m = np.zeros(2)
    cov = np.zeros((2, 2))
    if sw > 0.0:
        m[0], m[1] = sx / sw, sy / sw
        cov[0, 0], cov[0, 1], cov[1, 1] = sxx / sw - m[0] ** 2, sxy / sw - m[0] * m[1], syy / sw - m[1] ** 2
        cov[1, 0] = cov[0, 1]
    return sw, m, cov


def _strip_widths(el: Ellipse, angles: tuple[float, float], width_r: float) -> tuple[float, float]:
    """Each strip's width across its image line (px): `width_r` radii on the luminaire, scaled as the rim
    ellipse scales across a radius in that direction (affine: area a*b over the radius there)."""
    out = []
    for t in angles:
        d = t - el.angle_rad
        rho = 1.0 / np.sqrt((np.cos(d) / el.a) ** 2 + (np.sin(d) / el.b) ** 2)
        out.append(max(width_r * el.a * el.b / rho, 0.1))
    return out[0], out[1]


def frame_angle_deg(C: np.ndarray, g: np.ndarray, t1: float, t2: float) -> float:
    """The angle on the luminaire between two image lines through G' (deg, 0-90), exactly, from the rim conic:
    G''s polar is the image of the line at infinity, on which the lines' vanishing points are conjugate."""
    gh = np.array([g[0], g[1], 1.0])
    l_inf = C @ gh
    v = [_cross(np.array([-np.sin(t), np.cos(t), g[0] * np.sin(t) - g[1] * np.cos(t)]), l_inf)  # line through G'
         for t in (t1, t2)]
    den = np.sqrt(abs(v[0] @ C @ v[0]) * abs(v[1] @ C @ v[1]))
    if den == 0:
        return 0.0
    return float(np.degrees(np.arccos(min(abs(v[0] @ C @ v[1]) / den, 1.0))))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of 3-vectors (np.cross costs tens of microseconds a call in its axis handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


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
