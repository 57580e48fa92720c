"""Shared steps of the positioning algorithms: per-luminaire conic fits, luminaire frames, fix checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.camera import Camera
from arclight.geometry.cone import CircleSolution, ConeError, circle_image_conic, circle_solutions
from arclight.geometry.conics import ConicFitError, fit_conic, sampson_distance, transform_conic
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations


class NoFixError(Exception):
    """Raised inside an algorithm to return 'no fix' with the message as the reason."""


@dataclass(frozen=True)
class Fitted:
    """A luminaire observation with its fitted conic (normalised coordinates) and both circle poses."""

    obs: LuminaireObservation
    lum: Luminaire
    conic_norm: np.ndarray
    solutions: list[CircleSolution]


def usable(
    obs: Observations, lum_map: LuminaireMap, min_points: int = 5
) -> list[tuple[LuminaireObservation, Luminaire]]:
    """Luminaires in the map with enough contour points, best first: most points, then largest image.

    Ordering matters to the published algorithms, which use only two: nearer luminaires have larger,
    better conditioned images."""
    out = []
    for lo in obs.luminaires:
        if lo.id in lum_map and len(lo.contour_px) >= min_points and not lum_map[lo.id].is_point:
            out.append((lo, lum_map[lo.id]))
    out.sort(key=lambda p: (-len(p[0].contour_px), -_extent(p[0].contour_px)))
    return out


def _extent(points: np.ndarray) -> float:
    """Size of a contour in px (RMS distance from its mean)."""
    return float(np.sqrt(((points - points.mean(axis=0)) ** 2).sum(axis=1).mean()))


def extent_px(lo: LuminaireObservation) -> float:
    """Size of a luminaire's contour in px."""
    return _extent(lo.contour_px) if len(lo.contour_px) else 0.0


def unknown_ids(obs: Observations, lum_map: LuminaireMap) -> list[str]:
    """Observed luminaire IDs missing from the map."""
    return [lo.id for lo in obs.luminaires if lo.id not in lum_map]


def fit_normalised(lo: LuminaireObservation, camera: Camera, method: str = "auto") -> np.ndarray:
    """Fit the contour in pixels (normalised internally), return the conic in normalised coordinates."""
    if method == "paper":
        # the paper fits in image coordinates about the principal point
        xy = camera.pixel_to_normalised(lo.contour_px)
        return fit_conic(xy, "paper")
    c_px = fit_conic(lo.contour_px, method)
    # pixels x_p = K x_n: C_n = K^T C_p K, i.e. transform by K^-1
    return transform_conic(c_px, np.linalg.inv(camera.K))


def fit_luminaire(lo: LuminaireObservation, lum: Luminaire, camera: Camera, method: str = "auto") -> Fitted:
    """Conic fit and both circle solutions; NoFixError with the reason when impossible."""
    try:
        conic = fit_normalised(lo, camera, method)
        sols = circle_solutions(conic, lum.radius_m)
    except (ConicFitError, ConeError) as exc:
        raise NoFixError(f"luminaire {lo.id}: {exc}") from exc
    return Fitted(lo, lum, conic, sols)


def luminaire_frame(lum: Luminaire) -> np.ndarray:
    """R_L (columns in world) of the paper's luminaire frame: normal (0,0,-1), G->M along (0,1,0)."""
    u, _, n = lum.axes
    z = -n
    return np.stack([np.cross(u, z), u, z], 1)


def ray(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Unnormalised ray (x_n, y_n, 1) through a pixel."""
    x, y = camera.pixel_to_normalised(np.asarray(uv, dtype=float))
    return np.array([x, y, 1.0])


def residuals_px(obs: Observations, lum_map: LuminaireMap, R: np.ndarray, t: np.ndarray, ids: list[str]) -> np.ndarray:
    """Sampson distances (px) of the contours and reprojection errors of named points under a pose."""
    K = obs.camera.K
    res = []
    for lo in obs.luminaires:
        if lo.id not in ids:
            continue
        lum = lum_map[lo.id]
        if len(lo.contour_px):
            c = circle_image_conic(K, R, t, lum.centre_m, lum.axes[:2], lum.radius_m)
            res.append(sampson_distance(c, lo.contour_px))
        pts = lum.points()
        for name, uv in lo.points_px.items():
            if name in pts:
                P_c = (pts[name] - t) @ R
                if P_c[2] <= 0:
                    res.append(np.array([1e6]))
                else:
                    res.append(obs.camera.project_camera(P_c[None])[0] - uv)
    return np.concatenate(res) if res else np.zeros(0)


def check_fix(
    obs: Observations,
    lum_map: LuminaireMap,
    R: np.ndarray,
    t: np.ndarray,
    ids: list[str],
    max_rms_px: float | None = None,
    residuals: np.ndarray | None = None,
) -> float:
    """Reject poses that put a used luminaire behind the camera, the camera behind a luminaire, or that do
    not reproduce the observations; returns the RMS residual (px). Raises NoFixError with the reason."""
    for lid in ids:
        lum = lum_map[lid]
        if (t - lum.centre_m) @ lum.normal <= 0:
            raise NoFixError(f"luminaire {lid}: the solution puts the camera behind the luminaire (mirror solution)")
        rim = lum.rim(np.linspace(0, 2 * np.pi, 16, endpoint=False))
        if np.any(((rim - t) @ R)[:, 2] <= 0):
            raise NoFixError(f"luminaire {lid}: the solution puts it behind the camera")
    r = residuals_px(obs, lum_map, R, t, ids) if residuals is None else residuals
    rms = float(np.sqrt(np.mean(r**2))) if len(r) else 0.0
    limit = max_rms_px if max_rms_px is not None else 20 * obs.pixel_sigma_px + 20.0
    if not np.isfinite(rms) or rms > limit:
        raise NoFixError(
            f"observations inconsistent with the map under the solved pose (rms {rms:.1f} px > {limit:.1f})"
        )
    return rms
