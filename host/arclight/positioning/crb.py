"""Cramér-Rao bound of the camera pose for given observations.

Each contour point is the image of an unknown rim point plus isotropic Gaussian noise; eliminating the
unknown rim angle (a nuisance parameter) leaves only the noise component normal to the image conic, so the
Fisher information is J^T J of the whitened normal (Sampson) distances and named-point reprojection errors,
evaluated at the true pose. The bound is on (world rotation increment in rad, camera position in m)."""

from __future__ import annotations

import numpy as np

from arclight.positioning.common import usable
from arclight.positioning.map import LuminaireMap
from arclight.positioning.ml import Problem
from arclight.positioning.observations import Observations


def fisher_information(
    obs: Observations, lum_map: LuminaireMap, R_c_w: np.ndarray, t_c_w: np.ndarray, use_points: bool = True
) -> np.ndarray:
    """6x6 Fisher information of the pose at (R_c_w, t_c_w) for every luminaire in the observations."""
    ids = [lo.id for lo, _ in usable(obs, lum_map)]
    problem = Problem(obs, lum_map, ids, use_points)
    _, J = problem.jacobian(np.asarray(R_c_w, dtype=float), np.asarray(t_c_w, dtype=float), h=1e-7)
    return J.T @ J


def crb(
    obs: Observations, lum_map: LuminaireMap, R_c_w: np.ndarray, t_c_w: np.ndarray, use_points: bool = True
) -> np.ndarray:
    """6x6 covariance lower bound (inverse Fisher information)."""
    return np.linalg.inv(fisher_information(obs, lum_map, R_c_w, t_c_w, use_points))


def position_rmse_bound_m(
    obs: Observations, lum_map: LuminaireMap, R_c_w: np.ndarray, t_c_w: np.ndarray, use_points: bool = True
) -> float:
    """sqrt(trace) of the position block: the smallest RMSE of E_loc an unbiased estimator can reach (m)."""
    return float(np.sqrt(np.trace(crb(obs, lum_map, R_c_w, t_c_w, use_points)[3:, 3:])))
