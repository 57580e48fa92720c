"""Baseline: Luxapose-style angle of arrival. Each lamp is a point (its projected centre G' when given,
else its blob centroid, else the ellipse centre of its outline, eq. 24), so point lamps with a centroid
only (no outline, no radius in the map) work; the pose is the least-squares fit of those directions to the lamps' map
positions (SQPnP start, Levenberg-Marquardt refinement). Needs three lamps, as Luxapose does."""

from __future__ import annotations

import time

import numpy as np

from arclight.geometry.conics import ConicFitError, ellipse_centre, fit_conic
from arclight.positioning.common import NoFixError, check_fix
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix
from arclight.positioning.pnp import pose_from_points

NAME = "aoa"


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
    world = np.array(world)
    lum = lum_map[ids[0]]
    if np.linalg.matrix_rank(world[1:] - world[0], tol=1e-6) < 2:
        return no_fix(NAME, "lamps are collinear: angle of arrival is ambiguous")
    u, v, n = lum.axes
    try:
        R, t = pose_from_points(obs.camera.K, world, np.array(pix), np.stack([u, v, n], 1), lum.centre_m)
        rms = check_fix(obs, lum_map, R, t, ids, max_rms_px=1e9)
    except NoFixError as exc:
        return no_fix(NAME, str(exc), tuple(ids))
    return Fix(NAME, R, t, None, tuple(ids), rms_px=rms, elapsed_ms=1e3 * (time.perf_counter() - t0))
