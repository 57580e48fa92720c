"""Baseline: OpenCV PnP on known rim points (M, N, P, Q of each luminaire seen, as the V-PA paper chose).

The points of a ceiling are coplanar; they are moved into a z = 0 frame of the luminaire plane first
(SOLVEPNP_IPPE on raw z = 3 m points gives poses metres off), then refined with SOLVEPNP_ITERATIVE."""

from __future__ import annotations

import time

import cv2
import numpy as np

from arclight.positioning.common import NoFixError, check_fix, extent_px
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix

NAME = "pnp"
RIM_POINTS = ("M", "N", "P", "Q")


def pose_from_points(
    camera_K: np.ndarray, world: np.ndarray, pixels: np.ndarray, frame: np.ndarray, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """R_c_w, t_c_w from world points lying in the plane with axes `frame` (columns u, v, n) at `origin`."""
    plane = (world - origin) @ frame
    if np.max(np.abs(plane[:, 2])) > 1e-6:
        raise NoFixError("PnP points are not coplanar")
    obj = np.ascontiguousarray(np.c_[plane[:, :2], np.zeros(len(plane))], dtype=np.float64)
    img = np.ascontiguousarray(pixels, dtype=np.float64)
    method = cv2.SOLVEPNP_IPPE if len(obj) >= 4 else cv2.SOLVEPNP_SQPNP
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, camera_K, None, flags=method)
    if not n:
        raise NoFixError("OpenCV solvePnP failed")
    # a planar target has two poses (IPPE gives both); keep the best one on the lit side of the plane: the
    # other side is the mirror solution (a camera behind the ceiling sees the layout mirrored)
    best = None
    for rvec0, tvec0 in zip(rvecs, tvecs, strict=True):
        ok, rvec, tvec = cv2.solvePnP(obj, img, camera_K, None, rvec0, tvec0, True, cv2.SOLVEPNP_ITERATIVE)
        R_pc, _ = cv2.Rodrigues(rvec)  # plane -> camera
        if (R_pc.T @ tvec.ravel())[2] >= 0 or np.any((obj @ R_pc.T + tvec.ravel())[:, 2] <= 0):
            continue  # camera behind the plane, or points behind the camera
        err = float(np.sum((cv2.projectPoints(obj, rvec, tvec, camera_K, None)[0][:, 0] - img) ** 2))
        if best is None or err < best[0]:
            best = (err, R_pc, tvec)
    if best is None:
        raise NoFixError("every PnP solution puts the camera behind the luminaire plane (mirror solution)")
    _, R_pc, tvec = best
    R_c_w = frame @ R_pc.T
    t_c_w = origin - frame @ R_pc.T @ tvec.ravel()
    return R_c_w, t_c_w


def solve(
    obs: Observations, lum_map: LuminaireMap, names: tuple[str, ...] = RIM_POINTS, max_luminaires: int = 1
) -> Fix:
    """PnP over the named rim points of the `max_luminaires` largest luminaires showing them (the paper:
    four points, M, N, P, Q); needs at least four points."""
    t0 = time.perf_counter()
    world, pix, ids = [], [], []
    ranked = sorted(obs.luminaires, key=lambda lo: -extent_px(lo) if len(lo.contour_px) else 0.0)
    for lo in ranked:
        if len(ids) >= max_luminaires:
            break
        if lo.id not in lum_map:
            continue
        pts = lum_map[lo.id].points()
        got = [k for k in names if k in lo.points_px and k in pts]
        if got:
            ids.append(lo.id)
        for k in got:
            world.append(pts[k])
            pix.append(lo.points_px[k])
    if len(world) < 4:
        return no_fix(NAME, f"PnP needs at least 4 known rim points ({', '.join(names)}), got {len(world)}")
    lum = lum_map[ids[0]]
    u, v, n = lum.axes
    try:
        R, t = pose_from_points(obs.camera.K, np.array(world), np.array(pix), np.stack([u, v, n], 1), lum.centre_m)
        rms = check_fix(obs, lum_map, R, t, ids, max_rms_px=1e9)
    except NoFixError as exc:
        return no_fix(NAME, str(exc), tuple(ids))
    return Fix(NAME, R, t, None, tuple(ids), rms_px=rms, elapsed_ms=1e3 * (time.perf_counter() - t0))
