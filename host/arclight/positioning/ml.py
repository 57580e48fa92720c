"""arclight's estimator: maximum-likelihood 6-DoF pose over every contour point of every visible
luminaire, plus every named point seen (G', M', rim or colour LEDs), with a covariance.

Model: each contour point is the image of a rim point plus isotropic Gaussian noise (pixel_sigma_px); its
likelihood is carried by the distance to the luminaire's image conic, which we take to first order (Sampson
distance, exact to O(sigma^2 / radius)). Named points contribute their reprojection error. The cost is
minimised by Levenberg-Marquardt over (rotation increment in world frame, camera position) from several
closed-form starts (both normals of the best luminaire; the published V-PA fix when it exists); solutions
that put the camera behind a luminaire (the mirror solution, which fits rims as well) or a luminaire behind
the camera are rejected. Covariance: (J^T J)^-1 of the whitened residuals at the optimum.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arclight.geometry.cone import ConeError
from arclight.geometry.rotations import rotvec_to_matrix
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
    published_start: bool = True  # also start from the published V-PA fix
    accept_chi2_per_dof: float = 4.0  # stop the multi-start once an optimum is this consistent


class Problem:
    """Whitened residual function of a pose, vectorised over luminaires, points and a batch of poses."""

    def __init__(self, obs: Observations, lum_map: LuminaireMap, ids: list[str], use_points: bool = True):
        self.K = obs.camera.K
        self.sigma = obs.pixel_sigma_px
        U, V, G, r2, xs, ys, idx = [], [], [], [], [], [], []
        pts_w, pts_uv = [], []
        for lo in obs.luminaires:
            if lo.id not in ids:
                continue
            lum = lum_map[lo.id]
            if len(lo.contour_px):
                u, v, _ = lum.axes
                idx.append(np.full(len(lo.contour_px), len(U)))
                U.append(u)
                V.append(v)
                G.append(lum.centre_m)
                r2.append(lum.radius_m**2)
                xs.append(lo.contour_px[:, 0])
                ys.append(lo.contour_px[:, 1])
            if use_points:
                named = lum.points()
                for k, uv in lo.points_px.items():
                    if k in named:
                        pts_w.append(named[k])
                        pts_uv.append(uv)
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
        if len(self.x):
            KRt = np.einsum("ij,bkj->bik", self.K, R)  # K R^T
            cols = np.stack(
                [
                    np.broadcast_to(self.U, (B,) + self.U.shape),
                    np.broadcast_to(self.V, (B,) + self.V.shape),
                    self.G[None] - t[:, None],
                ],
                -1,
            )  # (B, L, 3, 3)
            H = np.einsum("bij,bljk->blik", KRt, cols)
            det = np.linalg.det(H)
            H = np.where(np.abs(det)[..., None, None] > 1e-300, H, np.eye(3))
            Hi = np.linalg.inv(H)
            D = np.ones((len(self.r2), 3))
            D[:, 2] = -self.r2
            C = np.einsum("blki,lk,blkj->blij", Hi, D, Hi)
            C = C / np.linalg.norm(C, axis=(2, 3), keepdims=True)
            Cp = C[:, self.idx]  # (B, N, 3, 3)
            x, y = self.x, self.y
            gx = Cp[..., 0, 0] * x + Cp[..., 0, 1] * y + Cp[..., 0, 2]
            gy = Cp[..., 0, 1] * x + Cp[..., 1, 1] * y + Cp[..., 1, 2]
            val = gx * x + gy * y + Cp[..., 0, 2] * x + Cp[..., 1, 2] * y + Cp[..., 2, 2]
            out.append(val / (2 * np.hypot(gx, gy) + 1e-300) / self.sigma)
        if len(self.pts_w):
            P = np.einsum("bnj,bjk->bnk", self.pts_w[None] - t[:, None], R)
            z = np.where(P[..., 2] > 1e-9, P[..., 2], 1e-9)
            uv = (P[..., :2] / z[..., None]) * np.array([self.K[0, 0], self.K[1, 1]]) + self.K[:2, 2]
            out.append(((uv - self.pts_uv) / self.sigma).reshape(B, -1))
        return np.concatenate(out, axis=1)

    def residuals(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Whitened residuals (n_res,) at one pose (R_c_w, t_c_w)."""
        return self.residuals_batch(R[None], np.asarray(t, dtype=float)[None])[0]

    def jacobian(self, R: np.ndarray, t: np.ndarray, h: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and forward-difference Jacobian over (world rotation increment, position)."""
        Rs = np.empty((7, 3, 3))
        ts = np.tile(t, (7, 1))
        Rs[0] = R
        for k in range(3):
            w = np.zeros(3)
            w[k] = h
            Rs[k + 1] = rotvec_to_matrix(w) @ R
            Rs[k + 4] = R
            ts[k + 4, k] += h
        r = self.residuals_batch(Rs, ts)
        return r[0], (r[1:] - r[0]).T / h


def _wahba(pairs: list[tuple[np.ndarray, np.ndarray, float]]) -> np.ndarray:
    """R minimising sum w |b_w - R b_c|^2 over (b_c, b_w, w) pairs (SVD solution)."""
    B = sum(w * np.outer(bw / np.linalg.norm(bw), bc / np.linalg.norm(bc)) for bc, bw, w in pairs)
    U, _, Vt = np.linalg.svd(B)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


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
                R = _wahba(pairs)
                t = np.mean([fo.lum.centre_m - R @ s.centre_c for fo, s in chosen], axis=0)
                starts.append((R, t))
    return starts


def refine(
    problem: Problem, R0: np.ndarray, t0: np.ndarray, params: MLParams
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Levenberg-Marquardt from (R0, t0); returns R, t, cost (sum of squared whitened residuals), Jacobian.

    With a robust loss, residuals are reweighted each iteration (IRLS)."""
    R, t = R0.copy(), np.asarray(t0, dtype=float).copy()
    lam = 1e-3
    r, J = problem.jacobian(R, t)
    cost = _cost(r, params)
    for _ in range(params.max_nfev):
        w = _weights(r, params)
        Jw = J * w[:, None]
        A = Jw.T @ J
        g = Jw.T @ r
        improved = False
        while lam < 1e12:
            try:
                dx = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-12), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            R1 = rotvec_to_matrix(dx[:3]) @ R
            t1 = t + dx[3:]
            r1 = problem.residuals(R1, t1)
            c1 = _cost(r1, params)
            if np.isfinite(c1) and c1 < cost:
                improved = True
                break
            lam *= 10
        if not improved:
            break
        rel = (cost - c1) / max(cost, 1e-300)
        R, t, cost = R1, t1, c1
        lam = max(lam / 10, 1e-9)
        r, J = problem.jacobian(R, t)
        if rel < 1e-7 or np.linalg.norm(dx) < 1e-9:
            break
    return R, t, float(np.sum(r**2)), J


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
        missing = unknown_ids(obs, lum_map)
        extra = f" (not in the map: {', '.join(missing)})" if missing else ""
        return no_fix(NAME, f"need at least {params.min_luminaires} luminaires with contours, got {len(ids)}{extra}")
    problem = Problem(obs, lum_map, ids, params.use_points)
    starts = initial_poses(obs, lum_map, ids) + list(extra_starts or [])
    if params.published_start:
        from arclight.positioning import adaptive

        pub = adaptive.solve(obs, lum_map)
        if pub.ok:
            starts.append((pub.R_c_w, pub.t_c_w))
    if not starts:
        return no_fix(NAME, "no luminaire contour gives an elliptical cone (all fits failed)", tuple(ids))
    # refine the most plausible start first; with G'/M' (no arc ambiguity) a statistically consistent
    # optimum ends the search, otherwise every start is refined and the lowest cost wins
    init_cost = [float(np.sum(problem.residuals(R0, t0) ** 2)) for R0, t0 in starts]
    exhaustive = len(problem.pts_w) == 0
    dof = max(problem.n_res - 6, 1)
    best = None
    reasons = []
    for k in np.argsort(init_cost):
        R, t, cost, J = refine(problem, *starts[k], params)
        try:
            rms = check_fix(obs, lum_map, R, t, ids, max_rms_px=8 * obs.pixel_sigma_px + 2.0)
        except NoFixError as exc:
            reasons.append(str(exc))
            continue
        if best is None or cost < best[2]:
            best = (R, t, cost, J, rms)
        if not exhaustive and cost / dof < params.accept_chi2_per_dof:
            break
    if best is None:
        return no_fix(NAME, "; ".join(sorted(set(reasons))), tuple(ids))
    R, t, cost, J, rms = best
    cov = None
    try:
        info = J.T @ J
        # parameters were (rotvec increment, position): same ordering as the Fix covariance
        cov = np.linalg.inv(info)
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
        details={"cost": cost, "chi2_per_dof": cost / dof, "starts": len(starts)},
    )
