"""Published OA-V-PA (V-PA paper, Section IV): two arcs, no G'/M'. Normals as in V-PCA, each ellipse's
centre (eq. 24) taken for the projected centre, G_e and G_f on their planes, yaw from G_e -> G_f
(eq. 25, auxiliary-angle solution) and translation by eq. (26).

The luminaire with more contour points is 'e' and gives the normal for eq. (21). The ellipse-centre
approximation leaves a small error even without noise (the paper: about 0.7 cm mean)."""

from __future__ import annotations

import time

import numpy as np

from arclight.geometry.cone import ConeError, disambiguate
from arclight.geometry.conics import ellipse_centre
from arclight.geometry.rotations import euler_from_normal, rotation_from_euler, yaw_from_direction
from arclight.positioning.common import NoFixError, check_fix, fit_luminaire, luminaire_frame, usable
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix

NAME = "oavpa"


def solve(obs: Observations, lum_map: LuminaireMap, fit_method: str = "auto") -> Fix:
    """Run OA-V-PA on the two luminaires with the most contour points."""
    t0 = time.perf_counter()
    lums = usable(obs, lum_map)
    if len(lums) < 2:
        return no_fix(NAME, f"OA-V-PA needs two luminaires with contours, got {len(lums)}")
    (e_lo, e_lum), (f_lo, f_lum) = lums[0], lums[1]
    ids = [e_lo.id, f_lo.id]
    if abs(e_lum.normal @ f_lum.normal) < 1 - 1e-6:
        return no_fix(NAME, "OA-V-PA needs parallel luminaires", tuple(ids))
    try:
        fe = fit_luminaire(e_lo, e_lum, obs.camera, fit_method)
        ff = fit_luminaire(f_lo, f_lum, obs.camera, fit_method)
        i, j, _ = disambiguate(fe.solutions, ff.solutions)
        se, sf = fe.solutions[i], ff.solutions[j]
        ce, cf = ellipse_centre(fe.conic_norm), ellipse_centre(ff.conic_norm)  # eq. (24), normalised coords
        P_e = se.intersect_ray(np.array([ce[0], ce[1], 1.0]))
        P_f = sf.intersect_ray(np.array([cf[0], cf[1], 1.0]))
        R_L = luminaire_frame(e_lum)
        g = R_L.T @ (f_lum.centre_m - e_lum.centre_m)
        if np.hypot(g[0], g[1]) < 1e-9:
            raise NoFixError("the two luminaires are on one line with the normal: yaw undefined")
        phi, theta = euler_from_normal(se.normal_c)
        psi = yaw_from_direction(phi, theta, P_f - P_e, g / np.linalg.norm(g))  # eq. (25)
        R = R_L @ rotation_from_euler(phi, theta, psi)
        t = 0.5 * ((e_lum.centre_m - R @ P_e) + (f_lum.centre_m - R @ P_f))  # eq. (26)
        rms = check_fix(obs, lum_map, R, t, ids)
    except (NoFixError, ConeError) as exc:
        return no_fix(NAME, str(exc), tuple(ids))
    return Fix(NAME, R, t, None, tuple(ids), rms_px=rms, elapsed_ms=1e3 * (time.perf_counter() - t0))
