"""Baseline: Luxapose-style angle of arrival. Each lamp is a point (its projected centre G' when given,
else its blob centroid, else the ellipse centre of its outline, eq. 24), so point lamps with a centroid
only (no outline, no radius in the map) work; the pose is the least-squares fit of those directions to the lamps' map
positions (SQPnP start, Levenberg-Marquardt refinement). Needs three lamps, as Luxapose does.

Three lamps are the P3P case: up to four poses fit their centres exactly. The one returned must be the only
one (poses within SAME_POSE_M are one) that keeps every lamp in front of the camera on its lit side, agrees
with the tilt prior when the observations carry one (accelerometer or IMU orientation), and reproduces the
lamps' outlines (their size says the range, their ellipse the view angle) within OUTLINE_RMS_PX; otherwise
no fix, with the reason: a wrong pose is worse than none."""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import brentq, least_squares, minimize_scalar

from arclight.geometry.conics import ConicFitError, ellipse_centre, fit_conic
from arclight.geometry.rotations import rotvec_to_matrix
from arclight.positioning.common import NoFixError, check_fix, residuals_px
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix
from arclight.positioning.pnp import pose_from_points

NAME = "aoa"
P3P_GRID = 2000  # steps along the first distance when bracketing P3P roots
P3P_NEAR_ROOT = 0.01  # a minimum of |misfit| below this share of |X2 X3|^2 is a root that noise made complex
SAME_POSE_M = 0.05  # P3P poses nearer than this are one answer (near the danger cylinder they merge)
TILT_PRIOR_DEG = 10.0  # a pose's up direction within this of the accelerometer's or the IMU's
OUTLINE_RMS_PX = 4.0  # a pose that reproduces the lamps' outlines: Sampson rms at most this (px) ...
OUTLINE_RMS_SIGMAS = 5.0  # ... or this many of the observations' pixel sigma, whichever is larger
CENTRE_RMS_PX = 2.0  # four or more lamps: their centres agree with the pose within this rms (px), or 2 sigma
OUTLINE_RATIO = 0.5  # of two consistent poses, the outlines pick one only if its rms is under this share of the other's


def solve(obs: Observations, lum_map: LuminaireMap) -> Fix:
    """AoA fix from three or more lamp centres."""
    t0 = time.perf_counter()
    world, pix, ids = [], [], []
    for lo in obs.luminaires:
        if lo.id not in lum_map or lo.id in ids:
            continue  # unknown, or an ID seen twice (which of the two is it?)
        lum = lum_map[lo.id]
        c = lo.centre_px()
        if c is None:
            if len(lo.contour_px) < 5:
                continue
            try:
                c = ellipse_centre(fit_conic(lo.contour_px))
            except ConicFitError:
                continue
        world.append(lum.centre_m)
        pix.append(c)
        ids.append(lo.id)
    if len(world) < 3:
        return no_fix(
            NAME, f"angle of arrival needs three lamps with a centre (G', a centroid or an outline), got {len(world)}"
        )
    try:
        R, t, details, ids = _pose(obs, lum_map, np.array(world), np.array(pix), ids)
        rms = check_fix(obs, lum_map, R, t, ids, max_rms_px=1e9)
    except NoFixError as exc:
        return no_fix(NAME, str(exc), tuple(ids))
    return Fix(NAME, R, t, None, tuple(ids), rms_px=rms, elapsed_ms=1e3 * (time.perf_counter() - t0),
               details=details)


def _pose(obs: Observations, lum_map: LuminaireMap, world: np.ndarray, pix: np.ndarray,
          ids: list[str]) -> tuple[np.ndarray, np.ndarray, dict, list[str]]:
    """Pose, details and the lamps used. Four or more lamps whose centres disagree (rms over CENTRE_RMS_PX:
    a lamp cut by the image edge has its centre off) lose one: of the poses without one lamp each, the one
    whose lamps' outlines (and named points) it reproduces best; then the same again on the lamps left, if
    they still disagree. One branch is followed (every subset was, before: 6,070 poses for eight lamps)."""
    R, t, details = _direct_pose(obs, lum_map, world, pix, ids)
    if len(world) == 3:
        return R, t, details, ids
    rms = _centre_rms(obs.camera.K, world, pix, R, t)
    limit = max(CENTRE_RMS_PX, 2 * obs.pixel_sigma_px)
    if rms <= limit:
        return R, t, {}, ids
    best = None
    for k in range(len(ids)):
        keep = [i for i in range(len(ids)) if i != k]
        used = [ids[i] for i in keep]
        try:
            Rk, tk, _ = _direct_pose(obs, lum_map, world[keep], pix[keep], used)
            # the lamps left must agree on their centres; among those that do, the rest's outlines (and named
            # points) judge: the pose from the agreeing lamps fits them best
            ck = _centre_rms(obs.camera.K, world[keep], pix[keep], Rk, tk)
            rk = (max(ck, limit), check_fix(obs, lum_map, Rk, tk, used, max_rms_px=1e9))
        except NoFixError:
            continue
        if best is None or rk < best[0]:
            best = (rk, keep)
    if best is None:
        raise NoFixError(f"the {len(ids)} lamps' centres disagree (rms {rms:.1f} px over {limit:.1f}) and leaving out "
                         "any one lamp does not mend it")
    keep = best[1]
    Rk, tk, dk, used = _pose(obs, lum_map, world[keep], pix[keep], [ids[i] for i in keep])
    dropped = next(ids[i] for i in range(len(ids)) if i not in keep)
    return Rk, tk, {**dk, "dropped": dropped if "dropped" not in dk else f"{dropped}, {dk['dropped']}",
                    "centre_rms_px_all": dk.get("centre_rms_px_all", round(rms, 2))}, used


def _direct_pose(obs: Observations, lum_map: LuminaireMap, world: np.ndarray, pix: np.ndarray,
                 ids: list[str]) -> tuple[np.ndarray, np.ndarray, dict]:
    """The pose on these lamps' centres with none left out: P3P for three (`three_lamp_pose`), else IPPE."""
    if np.linalg.matrix_rank(world[1:] - world[0], tol=1e-6) < 2:
        raise NoFixError("lamps are collinear: angle of arrival is ambiguous")
    if len(world) == 3:
        return three_lamp_pose(obs, lum_map, world, pix, ids)
    lum = lum_map[ids[0]]
    u, v, n = lum.axes
    try:
        R, t = pose_from_points(obs.camera.K, world, pix, np.stack([u, v, n], 1), lum.centre_m)
    except NoFixError:  # IPPE fails on some layouts (three of four lamps in a row)
        R, t = pose_from_widest_triple(obs, lum_map, world, pix, ids)
    return R, t, {}


def p3p_poses(K: np.ndarray, world: np.ndarray, pix: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every pose (R_c_w, t_c_w) that puts three world points on their pixels, exactly or, where noise has
    turned a double root complex, as nearly as can be (then refined on the three pixels).

    Grunert's distance form: with unit rays b_i and d_1 given, the side |X1 X2| fixes d_2 and |X1 X3| fixes
    d_3 (two roots each); along d_1 = d1_max sin(theta) the third side's misfit is bracketed on a grid and its
    roots found by Brent's method, its near-roots (a minimum of |misfit| that does not cross zero: a camera
    near the danger cylinder, common under a grid of lamps) by a bounded search; each set of distances is
    aligned to the map points (Kabsch). OpenCV's solveP3P (Gao) missed the true pose in 45 of 200 S5-like
    trials (opencv#27736) and has no near-roots."""
    rays = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(K).T
    b = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    c12, c13, c23 = b[0] @ b[1], b[0] @ b[2], b[1] @ b[2]
    d12, d13, d23 = (np.linalg.norm(world[i] - world[j]) for i, j in ((0, 1), (0, 2), (1, 2)))
    s12, s13 = np.sqrt(max(1 - c12**2, 1e-15)), np.sqrt(max(1 - c13**2, 1e-15))
    d1_max = min(d12 / s12, d13 / s13)

    def distances(theta: np.ndarray | float, s2: int, s3: int) -> np.ndarray:
        d1 = d1_max * np.sin(theta)
        return np.array([d1, d1 * c12 + s2 * np.sqrt(np.maximum(d12**2 - (d1 * s12) ** 2, 0.0)),
                         d1 * c13 + s3 * np.sqrt(np.maximum(d13**2 - (d1 * s13) ** 2, 0.0))])

    def misfit(theta: np.ndarray | float, s2: int, s3: int) -> np.ndarray:
        _, a, e = distances(theta, s2, s3)
        return a**2 + e**2 - 2 * a * e * c23 - d23**2

    grid = np.linspace(0.0, np.pi / 2, P3P_GRID + 1)[1:]
    out = []
    for s2 in (1, -1):
        for s3 in (1, -1):
            f = misfit(grid, s2, s3)
            roots = [brentq(lambda th, s2=s2, s3=s3: float(misfit(th, s2, s3)), grid[k], grid[k + 1], xtol=1e-14)
                     for k in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)]
            g = np.abs(f)
            for k in np.flatnonzero((g[1:-1] < g[:-2]) & (g[1:-1] < g[2:])) + 1:
                if np.sign(f[k - 1]) == np.sign(f[k]) == np.sign(f[k + 1]) and g[k] < P3P_NEAR_ROOT * d23**2:
                    roots.append(minimize_scalar(lambda th, s2=s2, s3=s3: abs(float(misfit(th, s2, s3))),
                                                 bounds=(grid[k - 1], grid[k + 1]), method="bounded").x)
            for th in roots:
                d = distances(th, s2, s3)
                if np.all(d > 0):
                    out.append(_refine_on_centres(K, world, pix, *_align(world, d[:, None] * b)))
    return out


def _centre_residuals(x: np.ndarray, K: np.ndarray, world: np.ndarray, pix: np.ndarray, R: np.ndarray,
                      t: np.ndarray) -> np.ndarray:
    """Pixel misfits of the lamps' centres for the pose (R, t) moved by x = (rotation vector, shift in m)."""
    P = (world - t - x[3:]) @ (rotvec_to_matrix(x[:3]) @ R)
    return (P[:, :2] / P[:, 2:3] * [K[0, 0], K[1, 1]] + K[:2, 2] - pix).ravel()


def _centre_rms(K: np.ndarray, world: np.ndarray, pix: np.ndarray, R: np.ndarray, t: np.ndarray) -> float:
    """Rms pixel misfit of the lamps' centres at the pose (R, t)."""
    return float(np.sqrt(np.mean(_centre_residuals(np.zeros(6), K, world, pix, R, t) ** 2)))


def _refine_on_centres(K: np.ndarray, world: np.ndarray, pix: np.ndarray, R: np.ndarray,
                       t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose moved to the least-squares fit of the lamps' pixels (Levenberg-Marquardt from R, t)."""
    if np.any(((world - t) @ R)[:, 2] <= 0):
        return R, t
    x = least_squares(_centre_residuals, np.zeros(6), method="lm", x_scale=np.full(6, 1e-2),
                      args=(K, world, pix, R, t)).x
    return rotvec_to_matrix(x[:3]) @ R, t + x[3:]


def centre_position_sigma_m(K: np.ndarray, world: np.ndarray, pix: np.ndarray, R: np.ndarray, t: np.ndarray,
                            sigma_px: float) -> float:
    """Standard deviation (m, all three axes together) of the camera position that the lamps' centres give,
    each with `sigma_px` of noise: large near the danger cylinder, where three centres hardly fix the pose."""
    h = 1e-6
    J = np.stack([(_centre_residuals(e * h, K, world, pix, R, t) - _centre_residuals(-e * h, K, world, pix, R, t))
                  / (2 * h) for e in np.eye(6)], 1)
    try:
        cov = sigma_px**2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("inf")
    return float(np.sqrt(max(np.trace(cov[3:, 3:]), 0.0)))


def _align(world: np.ndarray, cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_c_w, t_c_w) taking camera-frame points onto their world points (Kabsch, proper rotation)."""
    wc, cc = world.mean(0), cam.mean(0)
    U, _, Vt = np.linalg.svd((cam - cc).T @ (world - wc))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R_c_w = (U @ D @ Vt).T  # camera -> world
    return R_c_w, wc - R_c_w @ cc


def tilt_prior_error_deg(obs: Observations, R: np.ndarray) -> float | None:
    """Angle (deg) between a pose's up direction in the camera frame and the accelerometer's (or the IMU
    orientation's); None when the observations carry neither."""
    up = np.array([0.0, 0.0, 1.0])
    if obs.accelerometer_mps2 is not None:
        g = np.asarray(obs.accelerometer_mps2, dtype=float)
    elif obs.orientation_prior is not None:
        g = np.asarray(obs.orientation_prior, dtype=float).T @ up
    else:
        return None
    c = float(np.clip((R.T @ up) @ g / max(np.linalg.norm(g), 1e-12), -1.0, 1.0))
    return float(np.degrees(np.arccos(c)))


def _distinct(poses: list[tuple[np.ndarray, np.ndarray, float]]) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Poses with camera centres SAME_POSE_M apart or more (the best scored of each group kept)."""
    out: list[tuple[np.ndarray, np.ndarray, float]] = []
    for p in sorted(poses, key=lambda p: p[2]):
        if all(np.linalg.norm(p[1] - q[1]) >= SAME_POSE_M for q in out):
            out.append(p)
    return out


def pose_from_widest_triple(obs: Observations, lum_map: LuminaireMap, world: np.ndarray, pix: np.ndarray,
                            ids: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Four or more lamps: the P3P poses of the three spanning the largest image triangle, each refined on
    every lamp's centre; the one on the lit side that fits them best."""
    K = obs.camera.K
    triples = [(i, j, k) for i in range(len(pix)) for j in range(i + 1, len(pix)) for k in range(j + 1, len(pix))]
    area = [abs(np.linalg.det(np.stack([pix[j] - pix[i], pix[k] - pix[i]]))) for i, j, k in triples]
    tri = list(triples[int(np.argmax(area))])
    best = None
    for R0, t0 in p3p_poses(K, world[tri], pix[tri]):
        R, t = _refine_on_centres(K, world, pix, R0, t0)
        try:
            rms = check_fix(obs, lum_map, R, t, ids, max_rms_px=1e9)
        except NoFixError:
            continue
        if best is None or rms < best[0]:
            best = (rms, R, t)
    if best is None:
        raise NoFixError("no pose fits the lamps' centres with every lamp in front of the camera, on its lit side")
    return best[1], best[2]


def three_lamp_pose(obs: Observations, lum_map: LuminaireMap, world: np.ndarray, pix: np.ndarray,
                    ids: list[str]) -> tuple[np.ndarray, np.ndarray, dict]:
    """The one P3P pose consistent with the lit side, the tilt prior and the lamps' outlines, and what
    decided it; NoFixError saying why when none is, when several still are, or when the three centres fix
    the position too loosely (near the danger cylinder)."""
    K = obs.camera.K
    found = p3p_poses(K, world, pix)
    if not found:
        raise NoFixError("three lamps: no pose puts their centres on the pixels seen (P3P has no solution)")
    outlined = [lo.id for lo in obs.luminaires
                if lo.id in ids and len(lo.contour_px) >= 5 and not lum_map[lo.id].is_point]
    limit = max(OUTLINE_RMS_PX, OUTLINE_RMS_SIGMAS * obs.pixel_sigma_px)
    kept, dropped = [], []
    for R, t in found:
        if _centre_rms(K, world, pix, R, t) > limit:
            continue  # a near-root that refined away from the centres
        try:
            check_fix(obs, lum_map, R, t, ids, max_rms_px=1e9)
        except NoFixError:
            dropped.append("behind")
            continue
        tilt = tilt_prior_error_deg(obs, R)
        if tilt is not None and tilt > TILT_PRIOR_DEG:
            dropped.append(f"tilt prior off by {tilt:.0f} deg")
            continue
        r = residuals_px(obs, lum_map, R, t, outlined) if outlined else np.zeros(0)
        rms = float(np.sqrt(np.mean(r**2))) if len(r) else 0.0
        if rms > limit:
            dropped.append(f"outlines off by {rms:.1f} px")
            continue
        kept.append((R, t, rms))
    kept = _distinct(kept)
    details = {"p3p_poses": len(found), "consistent": len(kept), "outline_rms_px": [round(k[2], 2) for k in kept]}
    seen = (f"{len(found)} poses fit the three centres ({'; '.join(dropped)})" if dropped
            else f"{len(found)} poses fit the three centres")
    if not kept:
        raise NoFixError(f"three lamps: {seen}, none is consistent with the lit side, tilt prior and outlines")
    if len(kept) > 1 and not (outlined and kept[0][2] < OUTLINE_RATIO * kept[1][2]):
        heights = ", ".join(f"{t[2]:.2f}" for _, t, _ in kept)
        tells = "their outlines fit them alike" if outlined else "point lamps have no outline to tell them apart"
        raise NoFixError(f"three lamps: {seen}; {len(kept)} remain consistent (camera at z = {heights} m) and "
                         f"{tells}: a fourth lamp or a tilt prior (accelerometer) is needed")
    R, t, _ = kept[0]
    sigma = centre_position_sigma_m(K, world, pix, R, t, obs.pixel_sigma_px)
    details["position_sigma_m"] = round(sigma, 4)
    return R, t, details
