"""Conic fitting of luminaire contour points and conic <-> ellipse conversions.

A conic is (a, b, c, d, e, f) with a x^2 + b x y + c y^2 + d x + e y + f = 0, or its symmetric 3x3 matrix C
with [x y 1] C [x y 1]^T = 0. Fits work in any 2-D coordinates (px or normalised); they normalise the points
first (Hartley: centroid to the origin, mean distance sqrt 2), which is what keeps them well conditioned.

The V-PA paper's form (eq. 8) fixes the constant term to 1 in image coordinates centred on the principal
point. That form cannot represent a conic through the principal point (f = 0) and is ill-conditioned near
it; `fit_conic(..., method="paper")` reproduces it faithfully, and the other methods avoid the problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Ellipse:
    """Ellipse parameters: centre (x0, y0), semi-axes a >= b, angle of the major axis (rad, from +x)."""

    x0: float
    y0: float
    a: float
    b: float
    angle_rad: float


class ConicFitError(ValueError):
    """Raised when points do not determine an ellipse (too few, collinear, hyperbola...)."""


def conic_matrix(coeffs: np.ndarray) -> np.ndarray:
    """(a,b,c,d,e,f) -> symmetric 3x3 matrix."""
    a, b, c, d, e, f = np.asarray(coeffs, dtype=float)
    return np.array([[a, b / 2, d / 2], [b / 2, c, e / 2], [d / 2, e / 2, f]])


def conic_coeffs(C: np.ndarray) -> np.ndarray:
    """Symmetric 3x3 matrix -> (a,b,c,d,e,f)."""
    C = np.asarray(C, dtype=float)
    return np.array([C[0, 0], 2 * C[0, 1], C[1, 1], 2 * C[0, 2], 2 * C[1, 2], C[2, 2]])


def is_ellipse(coeffs: np.ndarray) -> bool:
    """True when the conic is a real, non-degenerate ellipse (b^2 - 4ac < 0 and points exist)."""
    a, b, c, d, e, f = coeffs
    if b * b - 4 * a * c >= 0:
        return False
    C = conic_matrix(coeffs)
    # real ellipse: det(C) has the opposite sign to a (equivalently to trace of the 2x2 part)
    return bool(np.linalg.det(C) * (a + c) < 0)


def ellipse_centre(coeffs: np.ndarray) -> np.ndarray:
    """Centre of the conic by the V-PA paper's eq. (24)."""
    a, b, c, d, e, _ = coeffs
    den = 4 * a * c - b * b
    if abs(den) < 1e-300:
        raise ConicFitError("conic has no centre (parabola)")
    return np.array([(b * e - 2 * c * d) / den, (b * d - 2 * a * e) / den])


def conic_to_ellipse(coeffs: np.ndarray) -> Ellipse:
    """Ellipse parameters of a conic; raises ConicFitError when it is not a real ellipse."""
    coeffs = np.asarray(coeffs, dtype=float)
    if not is_ellipse(coeffs):
        raise ConicFitError("conic is not a real ellipse")
    a, b, c, d, e, f = coeffs
    x0, y0 = ellipse_centre(coeffs)
    f0 = f + (d * x0 + e * y0) / 2
    w, v = np.linalg.eigh(np.array([[a, b / 2], [b / 2, c]]))
    axes = np.sqrt(-f0 / w)  # w[0] <= w[1] -> axes[0] >= axes[1] when f0 < 0 ... handle both signs
    order = np.argsort(-axes)
    axes = axes[order]
    major = v[:, order[0]]
    return Ellipse(float(x0), float(y0), float(axes[0]), float(axes[1]), float(np.arctan2(major[1], major[0])))


def ellipse_to_conic(el: Ellipse) -> np.ndarray:
    """Ellipse parameters -> conic coefficients (normalised so that f has unit scale as far as possible)."""
    ca, sa = np.cos(el.angle_rad), np.sin(el.angle_rad)
    Rm = np.array([[ca, -sa], [sa, ca]])
    A2 = Rm @ np.diag([1 / el.a**2, 1 / el.b**2]) @ Rm.T
    x0 = np.array([el.x0, el.y0])
    C = np.zeros((3, 3))
    C[:2, :2] = A2
    C[:2, 2] = C[2, :2] = -A2 @ x0
    C[2, 2] = x0 @ A2 @ x0 - 1
    return conic_coeffs(C)


def ellipse_points(el: Ellipse, angles: np.ndarray) -> np.ndarray:
    """Points on the ellipse at the given parametric angles (rad)."""
    ca, sa = np.cos(el.angle_rad), np.sin(el.angle_rad)
    x = el.a * np.cos(angles)
    y = el.b * np.sin(angles)
    return np.stack([el.x0 + ca * x - sa * y, el.y0 + sa * x + ca * y], -1)


def _hartley(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalising similarity T (3x3) and the normalised points."""
    c = points.mean(axis=0)
    d = np.sqrt(((points - c) ** 2).sum(axis=1)).mean()
    if not d > 0:
        raise ConicFitError("all contour points coincide")
    s = np.sqrt(2) / d
    T = np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])
    return T, (points - c) * s


def _denormalise(coeffs_n: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Conic fitted on T-normalised points -> conic in the original coordinates (C = T^T Cn T)."""
    C = T.T @ conic_matrix(coeffs_n) @ T
    coeffs = conic_coeffs(C)
    return coeffs / np.linalg.norm(coeffs)


def _check_points(points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ConicFitError("contour points must be an (N, 2) array")
    if len(pts) < 5:
        raise ConicFitError(f"a conic needs at least 5 contour points, got {len(pts)}")
    centred = pts - pts.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] < 1e-9 * max(sv[0], 1e-300):
        raise ConicFitError("contour points are collinear")
    return pts


def fit_algebraic(points: np.ndarray) -> np.ndarray:
    """Normalised total-least-squares conic (||theta|| = 1); may return a hyperbola for short noisy arcs."""
    pts = _check_points(points)
    T, p = _hartley(pts)
    x, y = p[:, 0], p[:, 1]
    D = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], 1)
    _, s, vt = np.linalg.svd(D, full_matrices=len(D) < 6)  # 5 points: the null vector is the 6th row
    if len(pts) > 5 and s[-2] < 1e-10 * s[0]:
        raise ConicFitError("contour points do not determine a unique conic (degenerate, e.g. collinear)")
    return _denormalise(vt[-1], T)


def fit_direct(points: np.ndarray) -> np.ndarray:
    """Direct least-squares ellipse fit (Fitzgibbon 1999, Halir-Flusser form) on normalised points."""
    pts = _check_points(points)
    T, p = _hartley(pts)
    x, y = p[:, 0], p[:, 1]
    D1 = np.stack([x * x, x * y, y * y], 1)
    D2 = np.stack([x, y, np.ones_like(x)], 1)
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        Tm = -np.linalg.solve(S3, S2.T)
    except np.linalg.LinAlgError as exc:
        raise ConicFitError("contour points are degenerate for an ellipse fit") from exc
    M = S1 + S2 @ Tm
    M = np.array([M[2] / 2, -M[1], M[0] / 2])
    w, v = np.linalg.eig(M)
    v = np.real(v)
    cond = 4 * v[0] * v[2] - v[1] ** 2
    ok = np.nonzero(cond > 0)[0]
    if len(ok) == 0:
        raise ConicFitError("direct ellipse fit found no ellipse")
    a1 = v[:, ok[0]]
    return _denormalise(np.concatenate([a1, Tm @ a1]), T)


def fit_paper(points: np.ndarray, origin: np.ndarray | None = None) -> np.ndarray:
    """The V-PA paper's eq. (8): least squares with the constant term fixed to 1, coordinates about `origin`.

    Fails (ConicFitError) when the conic passes through or very near the origin (the principal point)."""
    pts = _check_points(points)
    o = np.zeros(2) if origin is None else np.asarray(origin, dtype=float)
    x, y = (pts - o).T
    D = np.stack([x * x, x * y, y * y, x, y], 1)
    sol, *_ = np.linalg.lstsq(D, -np.ones(len(x)), rcond=None)
    coeffs = np.concatenate([sol, [1.0]])
    # back to the original coordinates: substitute x -> x - o
    Tm = np.array([[1, 0, -o[0]], [0, 1, -o[1]], [0, 0, 1.0]])
    coeffs = conic_coeffs(Tm.T @ conic_matrix(coeffs) @ Tm)
    coeffs = coeffs / np.linalg.norm(coeffs)
    rms = float(np.sqrt(np.mean(sampson_distance(coeffs, pts) ** 2)))
    scale = float(np.ptp(pts, axis=0).max())
    if not is_ellipse(coeffs) or rms > 0.05 * scale:
        raise ConicFitError("constant-term-1 conic fit failed (contour passes near the principal point)")
    return coeffs


def fit_opencv(points: np.ndarray) -> np.ndarray:
    """cv2.fitEllipse (Fitzgibbon-based) converted to conic coefficients."""
    import cv2

    pts = _check_points(points)
    (cx, cy), (w, h), ang = cv2.fitEllipse(pts.astype(np.float32))
    a, b, angle = w / 2, h / 2, np.deg2rad(ang)
    if b > a:
        a, b, angle = b, a, angle + np.pi / 2
    return ellipse_to_conic(Ellipse(cx, cy, a, b, angle))


def sampson_distance(coeffs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """First-order geometric (Sampson) distance of each point to the conic, in the points' units (signed)."""
    a, b, c, d, e, f = coeffs
    x, y = np.asarray(points, dtype=float).T
    val = a * x * x + b * x * y + c * y * y + d * x + e * y + f
    gx = 2 * a * x + b * y + d
    gy = b * x + 2 * c * y + e
    return val / np.maximum(np.hypot(gx, gy), 1e-300)


def distance_along_gradient(val: np.ndarray, gx: np.ndarray, gy: np.ndarray, a: np.ndarray, b: np.ndarray,
                            c: np.ndarray) -> np.ndarray:
    """Signed distance from a point to the conic f = a x^2 + b x y + c y^2 + ... = 0, given f (val) and its
    gradient there: the small root of f's second-order expansion along the gradient. Sampson's distance
    (val / |grad f|) is its first order, biased by about d^2 / (2 rho) where the conic bends tightly (rho:
    the radius of curvature, a few px at a foreshortened outline's ends)."""
    g2 = gx * gx + gy * gy
    grad = np.sqrt(g2) + 1e-300
    curv = (a * gx * gx + b * gx * gy + c * gy * gy) / (g2 + 1e-300)  # half the Hessian along the gradient
    disc = np.maximum(grad * grad - 4 * curv * val, 0.0)  # < 0 only about a radius of curvature away
    return 2 * val / (grad + np.sqrt(disc))


def conic_distance(coeffs: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Second-order geometric distance of each point to the conic (`distance_along_gradient`), signed, in the
    points' units: the outline residual the ML estimator and the integrity tests use."""
    a, b, c, d, e, f = coeffs
    x, y = np.asarray(points, dtype=float).T
    val = a * x * x + b * x * y + c * y * y + d * x + e * y + f
    return distance_along_gradient(val, 2 * a * x + b * y + d, b * x + 2 * c * y + e, a, b, c)


def fit_conic(points: np.ndarray, method: str = "auto", origin: np.ndarray | None = None) -> np.ndarray:
    """Fit an ellipse to contour points; `method` is auto | algebraic | direct | paper | opencv.

    auto: normalised algebraic fit, falling back to the direct ellipse fit when the algebraic conic is not
    an ellipse (short noisy arcs). Returns unit-norm conic coefficients; raises ConicFitError."""
    if method == "auto":
        try:
            coeffs = fit_algebraic(points)
            if is_ellipse(coeffs):
                return coeffs
        except ConicFitError:
            _check_points(points)  # re-raise the genuine problems (too few, collinear)
        return fit_direct(points)
    fits = {"algebraic": fit_algebraic, "direct": fit_direct, "opencv": fit_opencv}
    if method == "paper":
        return fit_paper(points, origin)
    if method not in fits:
        raise ValueError(f"unknown conic fit method {method!r}")
    coeffs = fits[method](points)
    if not is_ellipse(coeffs):
        raise ConicFitError("fitted conic is a hyperbola or degenerate, not an ellipse")
    return coeffs


def fit_conic_robust(
    points: np.ndarray,
    threshold: float,
    method: str = "auto",
    iterations: int = 200,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """RANSAC over 5-point conics with Sampson distance < threshold, then a refit on the inliers.

    Returns (coeffs, inlier mask). Use when contours may hold outliers (reflections, occluders)."""
    pts = _check_points(points)
    rng = np.random.default_rng(0) if rng is None else rng
    n = len(pts)
    best = np.ones(n, bool)
    best_count = -1
    for _ in range(iterations):
        idx = rng.choice(n, 5, replace=False)
        try:
            c = fit_algebraic(pts[idx])
        except ConicFitError:
            continue
        if not is_ellipse(c):
            continue
        inl = np.abs(sampson_distance(c, pts)) < threshold
        cnt = int(inl.sum())
        if cnt > best_count:
            best, best_count = inl, cnt
            if cnt == n:
                break
    if best_count < 5:
        raise ConicFitError("robust fit found no ellipse supported by 5 points")
    coeffs = fit_conic(pts[best], method)
    inl = np.abs(sampson_distance(coeffs, pts)) < threshold
    if inl.sum() >= 5 and not np.array_equal(inl, best):
        coeffs = fit_conic(pts[inl], method)
    return coeffs, inl


def transform_conic(coeffs: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Conic in coordinates x' = H x given a conic in x: C' = H^-T C H^-1 (unit-norm coefficients)."""
    Hi = np.linalg.inv(H)
    c = conic_coeffs(Hi.T @ conic_matrix(coeffs) @ Hi)
    return c / np.linalg.norm(c)


def robust_rim(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
    """A rim's points its robust ellipse keeps (2 px threshold), their indices' mask, their rms Sampson distance
    from it (the rim's noise) and its centre; None where no ellipse fits."""
    try:
        conic, inliers = fit_conic_robust(points, threshold=2.0, iterations=100)
        centre = ellipse_centre(conic)
    except ConicFitError:
        return None
    kept = points[inliers]
    return kept, inliers, float(np.sqrt(np.mean(sampson_distance(conic, kept) ** 2))), centre
