"""Pose of a circle from its elliptical image: the cone matrix Q and the V-PA paper's eq. (9)-(20).

Everything here works in normalised image coordinates (focal length 1), where the paper's Q of Lemma 4,
Q = [[A f^2, B f^2/2, D f/2], [B f^2/2, C f^2, E f/2], [D f/2, E f/2, 1]] for a conic in metric image
coordinates, is simply the conic matrix (see `cone_matrix_paper`). The auxiliary frame (ACS) has
lambda_3 < 0 < lambda_2 <= lambda_1 (z^a along the cone axis, pointing forward, y^a along the major axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.geometry.conics import conic_matrix, is_ellipse


class ConeError(ValueError):
    """The conic does not describe a circle in front of the camera (reason in the message)."""


@dataclass(frozen=True)
class CircleSolution:
    """One of the two circle poses compatible with a cone (camera frame, metres)."""

    normal_c: np.ndarray  # unit normal of the circle plane, pointing towards the camera (eq. 17)
    centre_c: np.ndarray  # exact 3-D centre of the circle (chord midpoint, Fig. 3)
    k: float  # slope k_i of eq. (14)/(15)
    b_led: float  # plane offset of eq. (19): z^a = k x^a + b_led
    R_a_c: np.ndarray  # rotation ACS -> CCS (eigenvectors of Q)

    def intersect_ray(self, ray_c: np.ndarray) -> np.ndarray:
        """Point where the ray through the camera centre meets the circle plane, eq. (19)-(20)."""
        r = self.R_a_c.T @ np.asarray(ray_c, dtype=float)
        den = r[2] - self.k * r[0]
        if den <= 1e-12:
            raise ConeError("ray does not meet the luminaire plane in front of the camera")
        return self.R_a_c @ (r * (self.b_led / den))


def cone_matrix_paper(coeffs_image_m: np.ndarray, f_m: float) -> np.ndarray:
    """The paper's Q (Lemma 4) from eq. (8) coefficients (A..E, constant 1) in metric image coordinates."""
    A, B, C, D, E = (np.asarray(coeffs_image_m, dtype=float)[:5] / coeffs_image_m[5]).tolist()
    return np.array(
        [
            [A * f_m**2, B * f_m**2 / 2, D * f_m / 2],
            [B * f_m**2 / 2, C * f_m**2, E * f_m / 2],
            [D * f_m / 2, E * f_m / 2, 1],
        ]
    )


def cone_eigen(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (l1 >= l2 > 0 > l3) and a proper rotation R_a_c whose z axis points forward."""
    Q = np.asarray(Q, dtype=float)
    Q = Q / np.abs(np.linalg.det(Q)) ** (1 / 3) if abs(np.linalg.det(Q)) > 0 else Q
    w, v = np.linalg.eigh(Q)
    npos = int((w > 0).sum())
    if npos == 1:
        Q, w, v = -Q, -w[::-1], v[:, ::-1]
        npos = 2
    if npos != 2 or np.min(np.abs(w)) < 1e-12 * np.max(np.abs(w)):
        raise ConeError("conic is not a real elliptical cone (imaginary or degenerate ellipse)")
    order = np.argsort(-w)  # l1 >= l2 > 0 > l3
    w, v = w[order], v[:, order]
    e3 = v[:, 2] if v[2, 2] > 0 else -v[:, 2]
    e2 = v[:, 1]
    e1 = np.cross(e2, e3)
    return w, np.stack([e1, e2, e3], 1)


def circle_solutions(conic_norm: np.ndarray, radius_m: float) -> list[CircleSolution]:
    """Both circle poses (k1 = +k, k2 = -k) for an ellipse in normalised image coordinates."""
    if not is_ellipse(conic_norm):
        raise ConeError("luminaire image is not an ellipse (hyperbola or degenerate conic)")
    lam, R = cone_eigen(conic_matrix(conic_norm))
    l1, l2, l3 = lam
    # the cone axis must point into the image: its image centre must be in front (z^a forward checked above)
    k = float(np.sqrt(max(l1 - l2, 0.0) / (l2 - l3)))
    s = float(np.sqrt(-l1 / l3))  # eq. (18): lines z = +-s x in the x^a z^a plane
    out = []
    for ki in (k, -k):
        xs = np.array([1 / (s - ki), 1 / (-s - ki)])  # plane z = k x + 1 meets z = s x and z = -s x
        pts = np.stack([xs, np.zeros(2), ki * xs + 1], 1)
        if np.any(pts[:, 2] <= 0):
            raise ConeError("luminaire lies (partly) behind the camera")
        diam = float(np.linalg.norm(pts[0] - pts[1]))
        b_led = 2 * radius_m / diam
        centre_a = b_led * pts.mean(axis=0)
        n_a = np.array([ki, 0.0, -1.0]) / np.sqrt(ki * ki + 1)
        out.append(CircleSolution(R @ n_a, R @ centre_a, ki, b_led, R))
    return out


def disambiguate(sols_e: list[CircleSolution], sols_f: list[CircleSolution]) -> tuple[int, int, float]:
    """Eq. (16): the pair (i, j) of candidate normals closest to each other (compared in the camera frame)."""
    best = (0, 0, np.inf)
    for i, a in enumerate(sols_e):
        for j, b in enumerate(sols_f):
            d = float(np.linalg.norm(a.normal_c - b.normal_c))
            if d < best[2]:
                best = (i, j, d)
    return best


def circle_image_conic(
    K: np.ndarray,
    R_c_w: np.ndarray,
    t_c_w: np.ndarray,
    centre_w: np.ndarray,
    axes_uv: np.ndarray,
    radius_m: float,
) -> np.ndarray:
    """Pixel conic (unit-norm coefficients) of a world circle seen from pose (R_c_w, t_c_w).

    H = K R^T [u v G-t] maps plane coordinates (a, b, 1) to pixels; the circle a^2 + b^2 = r^2 maps to
    C = H^-T diag(1, 1, -r^2) H^-1."""
    from arclight.geometry.conics import conic_coeffs

    H = K @ R_c_w.T @ np.stack([axes_uv[0], axes_uv[1], centre_w - t_c_w], 1)
    Hi = np.linalg.inv(H)
    C = Hi.T @ np.diag([1.0, 1.0, -(radius_m**2)]) @ Hi
    c = conic_coeffs(C)
    return c / np.linalg.norm(c)
