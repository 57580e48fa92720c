"""Published V-PCA (V-PA paper, Section III): one complete luminaire with G' and M', a second to choose the
normal (eq. 16), plane by eq. (18)-(19), G and M in camera coordinates (eq. 20), Euler angles (eq. 21-22),
translation (eq. 23).

Errata followed (documented in docs/positioning.md): Euler composition R_Z R_Y R_X (the one eq. 21-22 hold
for); the G->M direction is M - G in both frames (the paper writes G - M in camera coordinates against
(0, 1, 0) = G->M in world); candidate normals of the two luminaires are compared in camera coordinates.
"""

from __future__ import annotations

import time

import numpy as np

from arclight.geometry.cone import ConeError, disambiguate
from arclight.geometry.rotations import euler_from_normal, rotation_from_euler, yaw_from_direction
from arclight.positioning.common import (
    NoFixError,
    check_fix,
    extent_px,
    fit_luminaire,
    luminaire_frame,
    ray,
    usable,
)
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix

NAME = "vpca"


def applicable(obs: Observations, lum_map: LuminaireMap) -> str:
    """'' when V-PCA can run on these observations, else the reason it cannot."""
    lums = usable(obs, lum_map)
    if len(lums) < 2:
        return f"V-PCA needs two luminaires with contours, got {len(lums)}"
    if not any(lo.is_complete() and "G" in lo.points_px and "M" in lo.points_px for lo, _ in lums):
        return "V-PCA needs one complete luminaire with its projected centre G' and mark M'"
    return ""


def solve(obs: Observations, lum_map: LuminaireMap, fit_method: str = "auto") -> Fix:
    """Run V-PCA; 'no fix' with the reason when it does not apply or the geometry is degenerate."""
    t0 = time.perf_counter()
    why = applicable(obs, lum_map)
    if why:
        return no_fix(NAME, why)
    lums = usable(obs, lum_map)
    # the largest complete luminaire with G' and M' (best conditioned); the paper leaves the choice open
    complete = [(lo, lum) for lo, lum in lums if lo.is_complete() and {"G", "M"} <= lo.points_px.keys()]
    e_lo, e_lum = max(complete, key=lambda p: extent_px(p[0]))
    f_lo, f_lum = next((lo, lum) for lo, lum in lums if lo.id != e_lo.id)
    ids = [e_lo.id, f_lo.id]
    try:
        fe = fit_luminaire(e_lo, e_lum, obs.camera, fit_method)
        ff = fit_luminaire(f_lo, f_lum, obs.camera, fit_method)
        i, _, _ = disambiguate(fe.solutions, ff.solutions)  # eq. (16)
        sol = fe.solutions[i]
        P_G = sol.intersect_ray(ray(obs.camera, e_lo.points_px["G"]))  # eq. (19)-(20)
        P_M = sol.intersect_ray(ray(obs.camera, e_lo.points_px["M"]))
        R_L = luminaire_frame(e_lum)
        phi, theta = euler_from_normal(sol.normal_c)  # eq. (21), in the luminaire frame
        psi = yaw_from_direction(phi, theta, P_M - P_G, np.array([0.0, 1.0, 0.0]))  # eq. (22)
        R = R_L @ rotation_from_euler(phi, theta, psi)
        t = 0.5 * ((e_lum.centre_m - R @ P_G) + (e_lum.mark - R @ P_M))  # eq. (23)
        rms = check_fix(obs, lum_map, R, t, ids)
    except (NoFixError, ConeError) as exc:
        return no_fix(NAME, str(exc), tuple(ids))
    return Fix(NAME, R, t, None, tuple(ids), rms_px=rms, elapsed_ms=1e3 * (time.perf_counter() - t0))
