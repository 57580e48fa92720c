"""Baseline V-IMU (the V-PA paper's reference [26] as it evaluated it): orientation from the IMU, range
from the projected radius.

For each luminaire: the ray through the ellipse centre (eq. 24) gives the direction, the range is
f R / r with r the ellipse's semi-major axis in px (the projected-radius approximation: the major axis is
not foreshortened by tilt; exact only facing the luminaire squarely); camera = G - R_imu (range * ray),
averaged over luminaires. The IMU reading comes in `orientation_prior` (studies draw it with the paper's
error model)."""

from __future__ import annotations

import time

import numpy as np

from arclight.geometry.conics import ConicFitError, conic_to_ellipse, fit_conic
from arclight.positioning.common import usable
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix

NAME = "vimu"


def solve(obs: Observations, lum_map: LuminaireMap, radius: str = "major") -> Fix:
    """V-IMU fix; needs an orientation prior and two fitted luminaires. `radius`: 'major' (the semi-major
    axis, not foreshortened by tilt) or 'mean' (sqrt(a b))."""
    t0 = time.perf_counter()
    if obs.orientation_prior is None:
        return no_fix(NAME, "V-IMU needs an IMU orientation (orientation_prior) in the observations")
    R = obs.orientation_prior
    lums = usable(obs, lum_map)[:2]
    if len(lums) < 2:
        return no_fix(NAME, f"V-IMU (as compared in the paper) needs two luminaires, got {len(lums)}")
    cams, ids = [], []
    f = 0.5 * (obs.camera.fx_px + obs.camera.fy_px)
    for lo, lum in lums:
        try:
            el = conic_to_ellipse(fit_conic(lo.contour_px))
        except ConicFitError:
            continue
        r_px = el.a if radius == "major" else np.sqrt(el.a * el.b)
        ray = obs.camera.back_project(np.array([el.x0, el.y0]))
        cams.append(lum.centre_m - R @ (ray * f * lum.radius_m / r_px))
        ids.append(lo.id)
    if not cams:
        return no_fix(NAME, "no luminaire contour could be fitted with an ellipse")
    t = np.mean(cams, axis=0)
    return Fix(NAME, R.copy(), t, None, tuple(ids), elapsed_ms=1e3 * (time.perf_counter() - t0))
