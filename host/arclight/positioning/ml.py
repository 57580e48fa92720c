"""arclight's estimator: maximum-likelihood 6-DoF pose over every contour point of every visible
luminaire, plus every named point seen (G', M', rim or colour LEDs), with a covariance.

Model: each contour point is the image of a rim point plus isotropic Gaussian noise (pixel_sigma_px); its
likelihood is carried by the distance to the luminaire's image conic, which we take to first order (Sampson
distance, exact to O(sigma^2 / radius)). Named points contribute their reprojection error. The cost is
minimised by Levenberg-Marquardt over (rotation increment in world frame, camera position) from several
closed-form starts (both normals of the best luminaire; the published V-PA fix when it exists); solutions
that put the camera behind a luminaire (the mirror solution, which fits rims as well) or a luminaire behind
the camera are rejected. Covariance: (J^T J)^-1 of the whitened residuals at the optimum, scaled by
chi2 / dof when the residual says the model is off (see `covariance_scale`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arclight.geometry.cone import ConeError
from arclight.geometry.conics import distance_along_gradient
from arclight.geometry.rotations import rotvec_to_matrix, rotvecs_to_matrices
from arclight.positioning.common import (
    Fitted,
    NoFixError,
    check_fix,
    extent_px,
    fit_luminaire,
    ray,
    unknown_ids,
    usable,
)
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix

NAME = "ml"


@dataclass(frozen=True)
class MLParams:
    """Parameters of the ML estimator (defaults in one place)."""

    loss: str = "linear"  # 'linear' = Gaussian ML; 'soft_l1' / 'huber' for contours with outliers
    f_scale_sigma: float = 3.0  # robust loss scale in sigmas
    max_nfev: int = 50  # LM iterations
    use_points: bool = True  # G', M' and other named points
    min_luminaires: int = 2
    coarse_points: int = 25  # contour points per luminaire in the plane-space stage
    fine_refinements: int = 2  # phase 1: distinct coarse optima refined with the ML residuals
    fine_cost_ratio: float = 3.0  # ... unless their ML cost is this many times the best one's
    object_space_stage: bool = True  # arcs only: converge on plane-space residuals first (wider basin)
    grid_starts: bool = True  # global normal-grid starts (needed for short arcs)
    max_refinements: int = 3  # phase 1: LM runs per start family (closed form, grid), best first
    published_start: bool = True  # also start from the published V-PA fix
    accept_sigmas: float = 5.0  # stop the multi-start once chi2/dof < 1 + accept_sigmas * sqrt(2 / dof)
    model_check_p: float = 1e-3  # covariance scaled by chi2/dof when chi2 exceeds its 1 - p quantile
    max_rms_px: float | None = None  # a fix's rms limit (default 8 sigma + 2 px); integrity sets it loose


class Problem:
    """Whitened residual function of a pose, vectorised over luminaires, points and a batch of poses."""

    def __init__(
        self,
        obs: Observations,
        lum_map: LuminaireMap,
        ids: list[str],
        use_points: bool = True,
        max_points: int | None = None,
    ):
        self.K = obs.camera.K
        self.sigma = obs.pixel_sigma_px
        U, V, N, G, r2, xs, ys, idx = [], [], [], [], [], [], [], []
        pts_w, pts_uv = [], []
        self.contour_ids: list[str] = []  # luminaire of each contour group (rows in idx order)
        self.point_keys: list[tuple[str, str]] = []  # (luminaire, point name) of each named point
        for lo in obs.luminaires:
            if lo.id not in ids:
                continue
            lum = lum_map[lo.id]
            contour = lo.contour_px if not lum.is_point else lo.contour_px[:0]
            if max_points is not None and len(contour) > max_points:
                contour = contour[:: int(np.ceil(len(contour) / max_points))]
            if len(contour):
                self.contour_ids.append(lo.id)
                u, v, _ = lum.axes
                idx.append(np.full(len(contour), len(U)))
                U.append(u)
                V.append(v)
                N.append(lum.normal)
                G.append(lum.centre_m)
                r2.append(lum.radius_m**2)
                xs.append(contour[:, 0])
                ys.append(contour[:, 1])
            if use_points:
                named = lum.points()
                seen = dict(lo.points_px)
                if not len(contour) and "G" not in seen and lo.centroid_px is not None:
                    seen["G"] = lo.centroid_px  # a lamp seen as a blob only: its centroid images the centre
                for k, uv in seen.items():
                    if k in named:
                        pts_w.append(named[k])
                        pts_uv.append(uv)
                        self.point_keys.append((lo.id, k))
        self.object_space = False
        self._os: tuple | None = None
        self._cols: np.ndarray | None = None
        self.N = np.array(N).reshape(-1, 3)
        self.R_m = np.sqrt(np.array(r2))
        self.U, self.V, self.G = (
            np.array(U).reshape(-1, 3),
            np.array(V).reshape(-1, 3),
            np.array(G).reshape(-1, 3),
        )
        self.r2 = np.array(r2)
        self.x = np.concatenate(xs) if xs else np.zeros(0)
        self.y = np.concatenate(ys) if ys else np.zeros(0)
        self.idx = np.concatenate(idx).astype(int) if idx else np.zeros(0, int)
        self.pts_w = np.array(pts_w).reshape(-1, 3)
        self.pts_uv = np.array(pts_uv).reshape(-1, 2)
        self.n_res = len(self.x) + 2 * len(self.pts_w)

    def residuals_batch(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Whitened residuals (B, n_res) for poses R (B,3,3), t (B,3)."""
        B = len(R)
        out = []
        if len(self.x) and self.object_space:
            out.append(self._object_space(R, t))
        elif len(self.x):
            out.append(self._conic_distance(R, t))
        if len(self.pts_w):
            P = np.einsum("bnj,bjk->bnk", self.pts_w[None] - t[:, None], R)
            z = np.where(P[..., 2] > 1e-9, P[..., 2], 1e-9)
            uv = (P[..., :2] / z[..., None]) * np.array([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
            out.append(((uv - self.pts_uv) / self.sigma).reshape(B, -1))
        return np.concatenate(out, axis=1)

    def _conic_distance(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Whitened distances (B, N) of the contour points to each luminaire's image conic, to second order
        (`conics.distance_along_gradient`): first-order Sampson is biased where a foreshortened outline bends
        tightly, which the integrity tests took for a fault (their false alarms 4x the chosen rate on S1)."""
        B, L = len(R), len(self.r2)
        if self._cols is None:
            self._cols = np.stack([self.U, self.V, self.G], -1)  # (L, 3, 3): columns u, v, centre
            self._D = np.stack([np.ones(L), np.ones(L), -self.r2], 1)
        KRt = self.K @ R.transpose(0, 2, 1)  # K R^T
        cols = np.repeat(self._cols[None], B, 0)
        cols[..., 2] -= t[:, None]
        H = KRt[:, None] @ cols  # (B, L, 3, 3): rim plane to image homography
        det = np.linalg.det(H)
        bad = ~(np.abs(det) > 1e-300)  # also NaN
        if bad.any():
            H = np.where(bad[..., None, None], np.eye(3), H)
        Hi = np.linalg.inv(H)
        C = Hi.transpose(0, 1, 3, 2) @ (self._D[..., None] * Hi)
        C = C / np.sqrt(np.einsum("blij,blij->bl", C, C))[..., None, None]
        Cp = np.take(C.reshape(B, L, 9), self.idx, axis=1)  # (B, N, 9)
        c00, c01, c02, c11, c12, c22 = (Cp[..., k] for k in (0, 1, 2, 4, 5, 8))
        x, y = self.x, self.y
        gx = c00 * x + c01 * y + c02
        gy = c01 * x + c11 * y + c12
        val = gx * x + gy * y + c02 * x + c12 * y + c22
        return distance_along_gradient(val, 2 * gx, 2 * gy, c00, 2 * c01, c11) / self.sigma

    def _object_space(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Contour residuals measured on the luminaire plane: each ray meets the plane, its distance from
        the centre minus the radius, scaled to px by f / depth. Smooth far from the optimum (no conic
        degeneracy), so it widens the basin of convergence; the conic-distance form then gives the ML optimum."""
        if self._os is None:
            xn = (self.x - self.K[0, 2]) / self.K[0, 0]
            yn = (self.y - self.K[1, 2]) / self.K[1, 1]
            rays = np.stack([xn, yn, np.ones_like(xn)])  # (3, N)
            n = self.N[self.idx].T.copy()  # per-point plane normal, centre, radius (3, N)
            G = self.G[self.idx].T.copy()
            self._os = (rays, n, G, np.sum(G * n, axis=0), self.R_m[self.idx])
        rays, n, G, Gn, Rm = self._os
        d = R @ rays  # world ray directions (B, 3, N)
        nd = np.einsum("bkn,kn->bn", d, n)
        num = Gn - t @ n  # (B, N)
        safe = np.abs(nd) > 1e-9
        s = num / np.where(safe, nd, 1.0)
        ok = safe & (s > 0)
        s = np.where(ok, s, 1e3)
        XG = d * s[:, None] + (t[:, :, None] - G)  # X - G, (B, 3, N)
        rad = np.sqrt(np.einsum("bkn,bkn->bn", XG, XG)) - Rm
        res = rad * self.K[0, 0] / s  # depth along the optical axis is s (ray z component is 1)
        return np.where(ok, res, 1e3) / self.sigma

    def residuals(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Whitened residuals (n_res,) at one pose (R_c_w, t_c_w)."""
        return self.residuals_batch(R[None], np.asarray(t, dtype=float)[None])[0]

    def jacobian(self, R: np.ndarray, t: np.ndarray, h: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and forward-difference Jacobian over (world rotation increment, position)."""
        Rs = np.empty((7, 3, 3))
        ts = np.tile(t, (7, 1))
        Rs[0] = R
        Rs[1:4] = _small_rotations(h) @ R
        Rs[4:] = R
        ts[4:] += h * np.eye(3)
        r = self.residuals_batch(Rs, ts)
        return r[0], (r[1:] - r[0]).T / h


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (cheaper than np.cross on small batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], -1)


def _adjugate3(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adjugate (det M times M^-1) and determinant of a batch of 3x3 matrices (..., 3, 3)."""
    r0, r1, r2 = M[..., 0, :], M[..., 1, :], M[..., 2, :]
    c0, c1, c2 = _cross(r1, r2), _cross(r2, r0), _cross(r0, r1)
    return np.stack([c0, c1, c2], -1), np.einsum("...k,...k->...", r0, c0)


_SMALL: dict[float, np.ndarray] = {}
_LM_TRIALS = 3  # damping values per batched LM trial step
_LAM_STEPS = np.array([1.0, 10.0, 100.0, 1000.0])  # refine_many: damping factors tried at once


def _small_rotations(h: float) -> np.ndarray:
    """The three rotations by h rad about x, y, z (cached: the Jacobian uses them at every step)."""
    if h not in _SMALL:
        _SMALL[h] = np.stack([rotvec_to_matrix(h * e) for e in np.eye(3)])
    return _SMALL[h]


def _wahba(pairs: list[tuple[np.ndarray, np.ndarray, float]]) -> np.ndarray | None:
    """R minimising sum w |b_w - R b_c|^2 over (b_c, b_w, w) pairs (SVD solution); pairs with a vector of no
    length (two image centres at one point: rims from captures that disagree) are left out; None when fewer
    than two remain (no rotation follows)."""
    bc = np.array([p[0] for p in pairs], dtype=float)
    bw = np.array([p[1] for p in pairs], dtype=float)
    w = np.array([p[2] for p in pairs], dtype=float)
    nc, nw = np.sqrt(np.einsum("ij,ij->i", bc, bc)), np.sqrt(np.einsum("ij,ij->i", bw, bw))
    ok = np.isfinite(nc) & np.isfinite(nw) & (nc > 0) & (nw > 0) & np.isfinite(bc).all(1) & np.isfinite(bw).all(1)
    if ok.sum() < 2:
        return None
    bc, bw, w = bc[ok] / nc[ok, None], bw[ok] * (w[ok] / nw[ok])[:, None], w[ok]
    U, _, Vt = np.linalg.svd(bw.T @ bc)
    if np.linalg.det(U @ Vt) < 0:
        U[:, 2] = -U[:, 2]
    return U @ Vt


def _quality(f: Fitted) -> tuple:
    """Complete outlines first, then the largest images with the most points."""
    return (not f.obs.is_complete(), -extent_px(f.obs) * np.sqrt(len(f.obs.contour_px)))


def initial_poses(
    obs: Observations, lum_map: LuminaireMap, ids: list[str], max_refs: int = 3
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Closed-form starts from pairs of the best luminaires: for each pair (a, b) and each of a's two circle
    solutions, b's closest solution; rotation by Wahba on normal, centre-to-centre and centre-to-mark
    directions; position from the two exact circle centres."""
    fitted = []
    for lo in obs.luminaires:
        if lo.id in ids and len(lo.contour_px) >= 5:
            try:
                fitted.append(fit_luminaire(lo, lum_map[lo.id], obs.camera))
            except NoFixError:
                continue
    fitted.sort(key=_quality)
    fitted = fitted[:max_refs]
    starts = []
    for ia in range(len(fitted)):
        for ib in range(ia + 1, len(fitted)):
            fa, fb = fitted[ia], fitted[ib]
            for sa in fa.solutions:
                sb = min(fb.solutions, key=lambda s, sa=sa: np.linalg.norm(s.normal_c - sa.normal_c))
                chosen = [(fa, sa), (fb, sb)]
                pairs = [
                    (sa.normal_c + sb.normal_c, fa.lum.normal, 8.0),
                    (sb.centre_c - sa.centre_c, fb.lum.centre_m - fa.lum.centre_m, 1.0),
                ]
                for fo, s in chosen:
                    if "M" in fo.obs.points_px and "G" in fo.obs.points_px:
                        try:
                            pm = s.intersect_ray(ray(obs.camera, fo.obs.points_px["M"]))
                            pg = s.intersect_ray(ray(obs.camera, fo.obs.points_px["G"]))
                            pairs.append((pm - pg, fo.lum.mark - fo.lum.centre_m, 2.0))
                        except ConeError:
                            pass
                R = _wahba(pairs)  # None: a degenerate circle solution (e.g. a near-line arc): no start from it
                if R is None:
                    continue
                t = np.mean([fo.lum.centre_m - R @ s.centre_c for fo, s in chosen], axis=0)
                if np.all(np.isfinite(t)):
                    starts.append((R, t))
    return starts


def _fibonacci_hemisphere(n: int) -> np.ndarray:
    """n roughly uniform unit vectors with z < 0 (ceiling normals seen from a camera looking at it)."""
    k = np.arange(n) + 0.5
    z = -k / n
    r = np.sqrt(1 - z * z)
    phi = k * np.pi * (3 - np.sqrt(5))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


_GRID: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _normal_grid(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hemisphere of candidate normals and a plane basis (e1, e2) per normal (cached)."""
    if n not in _GRID:
        normals = _fibonacci_hemisphere(n)
        a = np.where(np.abs(normals[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
        e1 = np.cross(normals, a)
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 = np.cross(normals, e1)
        for arr in (normals, e1, e2):
            arr.setflags(write=False)
        _GRID[n] = (normals, e1, e2)
    return _GRID[n]


def grid_starts(
    obs: Observations,
    lum_map: LuminaireMap,
    ids: list[str],
    n_grid: int = 400,
    keep: int = 6,
    max_points: int = 24,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Global starts that need no conic fit: for each candidate ceiling normal n (camera frame) every
    contour, back-projected onto a plane with normal n, must be a circle; its radius fixes the luminaire's
    depth. The normals whose circles fit best and whose centres are as far apart as the map says give
    starts (Wahba on n and centre differences). Robust where single-arc conic fits are not (short arcs)."""
    groups = []
    for lo in obs.luminaires:
        if lo.id in ids and len(lo.contour_px) >= 5:
            step = max(1, len(lo.contour_px) // max_points)
            xy = obs.camera.pixel_to_normalised(lo.contour_px[::step])
            groups.append((lo, lum_map[lo.id], np.c_[xy, np.ones(len(xy))], extent_px(lo)))
    if len(groups) < 2:
        return []
    groups = sorted(groups, key=lambda g: -g[3] * np.sqrt(len(g[2])))[:4]
    normals, e1, e2 = _normal_grid(n_grid)
    f = obs.camera.fx_px
    cost = np.zeros(len(normals))
    centres = []
    for _lo, lum, rays, ext in groups:
        nr = normals @ rays.T  # (G, N)
        valid = np.all(nr < -1e-6, axis=1)
        inv = -1.0 / np.where(nr < -1e-6, nr, -1e-6)  # rays scaled onto the plane at distance 1
        x = (e1 @ rays.T) * inv  # in-plane coordinates (G, N)
        y = (e2 @ rays.T) * inv
        b = x * x + y * y
        # normal equations of the circle fit [2x 2y 1] (cx, cy, c) = x^2 + y^2, summed in closed form
        sx, sy, sxx, sxy, syy = x.sum(1), y.sum(1), (x * x).sum(1), (x * y).sum(1), (y * y).sum(1)
        AtA = np.empty((len(normals), 3, 3))
        AtA[:, 0, 0], AtA[:, 1, 1], AtA[:, 2, 2] = 4 * sxx, 4 * syy, x.shape[1]
        AtA[:, 0, 1] = AtA[:, 1, 0] = 4 * sxy
        AtA[:, 0, 2] = AtA[:, 2, 0] = 2 * sx
        AtA[:, 1, 2] = AtA[:, 2, 1] = 2 * sy
        AtA = AtA + 1e-10 * np.trace(AtA, axis1=1, axis2=2)[:, None, None] * np.eye(3)  # collinear arcs
        Atb = np.stack([2 * (x * b).sum(1), 2 * (y * b).sum(1), b.sum(1)], 1)
        adj, det = _adjugate3(AtA)  # 3x3 solves by the adjugate: much cheaper than a batched LU
        sol = np.einsum("gij,gj->gi", adj, Atb) / det[:, None]
        cx, cy = sol[:, 0], sol[:, 1]
        r2 = sol[:, 2] + cx**2 + cy**2
        r = np.sqrt(np.maximum(r2, 1e-30))
        rho = np.sqrt((x - cx[:, None]) ** 2 + (y - cy[:, None]) ** 2)
        cost += np.where(valid, ext**2 * np.sum(((rho - r[:, None]) / r[:, None]) ** 2, axis=1), np.inf)
        depth = lum.radius_m / r  # plane distance
        c3 = depth[:, None] * (cx[:, None] * e1 + cy[:, None] * e2 - normals)
        centres.append(c3)
    sig = obs.pixel_sigma_px
    for i in range(len(groups)):
        for j in range(i + 1, len(groups)):
            dc = centres[j] - centres[i]
            dw = groups[j][1].centre_m - groups[i][1].centre_m
            depth = 0.5 * (np.linalg.norm(centres[i], axis=1) + np.linalg.norm(centres[j], axis=1))
            e_len = (np.linalg.norm(dc, axis=1) - np.linalg.norm(dw)) * f / depth
            e_h = (np.einsum("gk,gk->g", dc, normals) - dw @ groups[0][1].normal) * f / depth
            cost += (e_len**2 + e_h**2) / sig**2 * sig**2  # already in px^2, same units as the arc term
    order = np.argsort(cost)
    chosen: list[int] = []
    for g in order:
        if not np.isfinite(cost[g]):
            break
        if all(normals[g] @ normals[c] < np.cos(np.deg2rad(8)) for c in chosen):
            chosen.append(int(g))
        if len(chosen) >= keep:
            break
    starts = []
    for g in chosen:
        n_c = normals[g]
        pairs = [(n_c, groups[0][1].normal, 8.0)]
        for i in range(1, len(groups)):
            pairs.append((centres[i][g] - centres[0][g], groups[i][1].centre_m - groups[0][1].centre_m, 1.0))
        R = _wahba(pairs)
        if R is None:
            continue
        t = np.mean([lum.centre_m - R @ centres[i][g] for i, (_lo, lum, _r, _e) in enumerate(groups)], axis=0)
        starts.append((R, t))
    return starts


def refine(
    problem: Problem,
    R0: np.ndarray,
    t0: np.ndarray,
    params: MLParams,
    abandon_above: float | None = None,
    max_iter: int | None = None,
    rel_tol: float = 1e-7,
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Levenberg-Marquardt from (R0, t0); returns R, t, cost (sum of squared whitened residuals), Jacobian.

    With a robust loss, residuals are reweighted each iteration (IRLS)."""
    R, t = R0.copy(), np.asarray(t0, dtype=float).copy()
    lam = 1e-3
    r, J = problem.jacobian(R, t)
    cost = _cost(r, params)
    for it in range(params.max_nfev if max_iter is None else max_iter):
        if abandon_above is not None and it == 4 and cost > abandon_above:
            break  # hopeless start: a better optimum is already known
        w = _weights(r, params)
        Jw = J * w[:, None]
        A = Jw.T @ J
        g = Jw.T @ r
        improved = False
        damp = np.diag(np.diag(A) + 1e-12)
        while lam < 1e12 and not improved:
            # the next few damping values (x10 each) are tried in one batched residual evaluation; the
            # smallest that lowers the cost wins, exactly as if they were tried one after the other
            trials = []
            while lam < 1e12 and len(trials) < _LM_TRIALS:
                try:
                    dx = -np.linalg.solve(A + lam * damp, g)
                    trials.append((lam, dx, rotvec_to_matrix(dx[:3]) @ R, t + dx[3:]))
                except np.linalg.LinAlgError:
                    pass
                lam *= 10
            if not trials:
                break
            r1s = problem.residuals_batch(np.stack([q[2] for q in trials]), np.stack([q[3] for q in trials]))
            for (lam_k, dx_k, R_k, t_k), r1 in zip(trials, r1s, strict=True):
                c1 = _cost(r1, params)
                if np.isfinite(c1) and c1 < cost:
                    improved = True
                    lam, dx, R1, t1 = lam_k, dx_k, R_k, t_k
                    break
        if not improved:
            break
        rel = (cost - c1) / max(cost, 1e-300)
        R, t, cost = R1, t1, c1
        lam = max(lam / 10, 1e-9)
        r, J = problem.jacobian(R, t)
        if rel < rel_tol or np.linalg.norm(dx) < 1e-9:
            break
    return R, t, float(np.sum(r**2)), J


def refine_many(
    problem: Problem, starts: list[tuple[np.ndarray, np.ndarray]], max_iter: int = 20, rel_tol: float = 1e-4
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Levenberg-Marquardt from many starts at once (Gaussian loss): every start's residuals and Jacobian
    come from one batched evaluation, which is what makes the multi-start cheap."""
    S = len(starts)
    if S == 0:
        return []
    R = np.stack([r for r, _ in starts]).astype(float)
    t = np.stack([np.asarray(x, dtype=float) for _, x in starts])
    lam = np.full(S, 1e-3)
    active = np.ones(S, bool)
    h = 1e-7
    small = _small_rotations(h)
    cost = np.sum(problem.residuals_batch(R, t) ** 2, axis=1)
    for _ in range(max_iter):
        idx = np.nonzero(active)[0]
        if len(idx) == 0:
            break
        Ra, ta = R[idx], t[idx]
        n = len(idx)
        Rs = np.empty((n, 7, 3, 3))
        Rs[:, 0] = Ra
        Rs[:, 1:4] = small[None] @ Ra[:, None]
        Rs[:, 4:] = Ra[:, None]
        ts = np.repeat(ta[:, None], 7, 1)
        ts[:, 4:] += h * np.eye(3)
        r = problem.residuals_batch(Rs.reshape(-1, 3, 3), ts.reshape(-1, 3)).reshape(n, 7, -1)
        r0 = r[:, 0]
        J = (r[:, 1:] - r0[:, None]) / h  # (n, 6, N)
        A = J @ J.transpose(0, 2, 1)
        g = (J @ r0[..., None])[..., 0]
        c0 = np.sum(r0**2, axis=1)
        # the four damping values (x10 each) in one batched solve and residual evaluation; per start the
        # smallest that lowers the cost wins, exactly as if they were tried one after the other
        lam_t = lam[idx][:, None] * _LAM_STEPS  # (n, 4)
        dA = np.diagonal(A, axis1=1, axis2=2) + 1e-12  # (n, 6)
        M = A[:, None] + (lam_t[..., None] * dA[:, None])[..., None] * np.eye(6)  # (n, 4, 6, 6)
        dx = -np.linalg.solve(M, np.broadcast_to(g[:, None, :, None], (n, 4, 6, 1)))[..., 0]
        R1 = rotvecs_to_matrices(dx[..., :3].reshape(-1, 3)) @ np.repeat(Ra, 4, 0)
        t1 = ta[:, None] + dx[..., 3:]
        c1 = np.sum(problem.residuals_batch(R1, t1.reshape(-1, 3)) ** 2, axis=1).reshape(n, 4)
        ok = np.isfinite(c1) & (c1 < c0[:, None])
        pending = ~ok.any(axis=1)
        acc = np.nonzero(~pending)[0]
        k = np.argmax(ok[acc], axis=1)
        R[idx[acc]] = R1.reshape(n, 4, 3, 3)[acc, k]
        t[idx[acc]] = t1[acc, k]
        new_cost = c0.copy()
        new_cost[acc] = c1[acc, k]
        lam[idx[acc]] = np.maximum(lam_t[acc, k] / 10, 1e-9)
        lam[idx[pending]] = lam_t[pending, 3] * 10
        rel = (c0 - new_cost) / np.maximum(c0, 1e-300)
        cost[idx] = new_cost
        done = pending | (rel < rel_tol)
        active[idx[done]] = False
    return [(R[k], t[k], float(cost[k])) for k in range(S)]


def _weights(r: np.ndarray, params: MLParams) -> np.ndarray:
    if params.loss == "linear":
        return np.ones_like(r)
    a = np.abs(r) / params.f_scale_sigma
    if params.loss == "huber":
        return np.where(a <= 1, 1.0, 1 / np.maximum(a, 1e-12))
    return 1 / np.sqrt(1 + a * a)  # soft_l1


def _cost(r: np.ndarray, params: MLParams) -> float:
    if params.loss == "linear":
        return float(r @ r)
    a2 = (r / params.f_scale_sigma) ** 2
    if params.loss == "huber":
        a = np.sqrt(a2)
        rho = np.where(a <= 1, a2, 2 * a - 1)
    else:
        rho = 2 * (np.sqrt(1 + a2) - 1)
    return float(params.f_scale_sigma**2 * rho.sum())


def solve(
    obs: Observations,
    lum_map: LuminaireMap,
    params: MLParams = MLParams(),
    extra_starts: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> Fix:
    """Maximum-likelihood pose; 'no fix' with the reason when fewer than two luminaires or no valid start."""
    t_start = time.perf_counter()
    lums = usable(obs, lum_map)
    ids = [lo.id for lo, _ in lums]
    if len(ids) < params.min_luminaires:
        led_points = sum(
            1
            for lo in obs.luminaires
            if lo.id in lum_map and not len(lo.contour_px)
            for k in lo.points_px
            if k in lum_map[lo.id].extra_points_m
        )
        if led_points >= 4:  # colour-coded LED landmarks only: the same ML over LEDs and gravity
            from dataclasses import replace

            from arclight.positioning import gopa

            fix = gopa.solve_ml(obs, lum_map)
            return replace(fix, algorithm=NAME, details={**fix.details, "via": "gopa-ml"})
        lamps = sum(1 for lo in obs.luminaires if lo.id in lum_map and lo.centre_px() is not None)
        if lamps >= 3 and not ids:  # point lamps (centroids only): the points' ML is the AoA fit
            from dataclasses import replace

            from arclight.positioning import aoa

            fix = aoa.solve(obs, lum_map)
            return replace(fix, algorithm=NAME, details={**fix.details, "via": "aoa"})
        missing = unknown_ids(obs, lum_map)
        extra = f" (not in the map: {', '.join(missing)})" if missing else ""
        return no_fix(NAME, f"need at least {params.min_luminaires} luminaires with contours, got {len(ids)}{extra}")
    problem = Problem(obs, lum_map, ids, params.use_points)
    exhaustive = len(problem.pts_w) == 0
    starts = initial_poses(obs, lum_map, ids) + list(extra_starts or [])
    if params.published_start and not exhaustive:  # arcs only: the closed-form pairs cover OA-V-PA
        from arclight.positioning import adaptive

        pub = adaptive.solve(obs, lum_map)
        if pub.ok:
            starts.append((pub.R_c_w, pub.t_c_w))
    # refine the most plausible start first; with G'/M' (no arc ambiguity) a statistically consistent
    # optimum ends the search; arcs only: the best few starts, including the global grid, are all refined
    dof = max(problem.n_res - 6, 1)
    accept = 1 + params.accept_sigmas * np.sqrt(2 / dof)
    best = None
    reasons: list[str] = []
    tried = 0
    closed_form = starts
    # phase 0 (points seen only): closed-form starts, ML residuals directly - the fast common case;
    # phase 1: closed-form and global grid starts, each converged on plane-space residuals first
    for phase in (0, 1):
        if phase == 0 and exhaustive:
            continue
        if phase == 1:
            if best is not None and best[2] / dof < accept:
                break
            starts = closed_form + (grid_starts(obs, lum_map, ids) if params.grid_starts else [])
        if not starts:
            continue
        init_cost = np.sum(
            problem.residuals_batch(np.stack([R0 for R0, _ in starts]), np.stack([t0 for _, t0 in starts])) ** 2,
            axis=1,
        )
        order = np.argsort(init_cost)
        if phase == 1:
            n_cf = len(closed_form)
            cf = [k for k in order if k < n_cf][: params.max_refinements]
            gr = [k for k in order if k >= n_cf][: params.max_refinements]
            order = np.array(cf + gr, dtype=int)
        candidates = [starts[k] for k in order]
        if phase == 1 and params.object_space_stage:
            # converge every start on the coarse plane-space problem, merge basins, keep the best few
            coarse = Problem(obs, lum_map, ids, params.use_points, max_points=params.coarse_points)
            coarse.object_space = True
            pooled: list[tuple[float, np.ndarray, np.ndarray]] = []
            conv = refine_many(coarse, candidates, max_iter=20, rel_tol=1e-4)
            fine_cost = np.sum(
                problem.residuals_batch(np.stack([c[0] for c in conv]), np.stack([c[1] for c in conv])) ** 2, axis=1
            )
            for (Rc, tc, _), fc in zip(conv, fine_cost, strict=True):
                if any(np.linalg.norm(tc - q[2]) < 1e-3 for q in pooled):
                    continue  # same basin as a start already converged
                pooled.append((float(fc), Rc, tc))
            pooled.sort(key=lambda q: q[0])
            keep = [q for q in pooled[: params.fine_refinements] if q[0] <= params.fine_cost_ratio * pooled[0][0]]
            candidates = [(Rc, tc) for _, Rc, tc in keep]
        for R0, t0 in candidates:
            R, t, cost, J = refine(problem, R0, t0, params, None if best is None else 5 * best[2])
            tried += 1
            try:
                r_px = problem.residuals(R, t) * problem.sigma
                limit = 8 * obs.pixel_sigma_px + 2.0 if params.max_rms_px is None else params.max_rms_px
                rms = check_fix(obs, lum_map, R, t, ids, limit, r_px)
            except NoFixError as exc:
                reasons.append(str(exc))
                continue
            if best is None or cost < best[2]:
                best = (R, t, cost, J, rms)
            if not exhaustive and cost / dof < accept:
                break
    if best is None:
        return no_fix(NAME, "; ".join(sorted(set(reasons))), tuple(ids))
    R, t, cost, J, rms = best
    cov = None
    scale = max(
        covariance_scale(cost, dof, params.model_check_p),
        outline_scale(obs, lum_map, ids, cost, problem.n_res, params.model_check_p),
    )
    try:
        info = J.T @ J
        # parameters were (rotvec increment, position): same ordering as the Fix covariance
        cov = scale * np.linalg.inv(info)
    except np.linalg.LinAlgError:
        pass
    return Fix(
        NAME,
        R,
        t,
        cov,
        tuple(ids),
        rms_px=rms,
        elapsed_ms=1e3 * (time.perf_counter() - t_start),
        details={"cost": cost, "chi2_per_dof": cost / dof, "refinements": tried, "covariance_scale": scale},
    )


def covariance_scale(chi2: float, dof: int, p: float = 1e-3) -> float:
    """Factor for (J^T J)^-1: chi2 / dof when the fitted residual says the model is off (chi2 above its
    1 - p quantile: the declared noise is too small or the outlines are not the map's circles), else 1."""
    from scipy.special import chdtri

    return float(chi2 / dof) if dof > 0 and chi2 > chdtri(dof, p) else 1.0


def outline_scale(
    obs: Observations, lum_map: LuminaireMap, ids: list[str], cost: float, n_res: int, p: float = 1e-3
) -> float:
    """Factor for (J^T J)^-1 from the pose-relevant part of the residual: the joint cost minus every outline
    fitted alone (a free conic each) per degree of freedom, when an F test against the outlines' own noise
    says it is significant, else 1. A whole-outline error (rims from images: a mean offset of a few
    hundredths of a pixel over hundreds of points) hardly moves chi2 / dof but is what moves the pose."""
    from scipy.special import fdtri

    from arclight.positioning.integrity import IntegrityParams, outline_noise

    alone = outline_noise(obs, ids, lum_map, IntegrityParams())
    ss, d2 = sum(a for a, _ in alone.values()), sum(d for _, d in alone.values())
    d1 = n_res - 6 - d2
    if d2 < IntegrityParams.min_noise_dof or d1 <= 0 or ss <= 0:
        return 1.0
    excess = max(cost - ss / obs.pixel_sigma_px**2, 0.0) / d1
    f = excess / (ss / obs.pixel_sigma_px**2 / d2)
    return float(excess) if f > fdtri(d1, d2, 1 - p) else 1.0
