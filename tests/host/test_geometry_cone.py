"""Circle pose from its image: Q, eigen ordering, the two normals (eq. 14-17) and plane (eq. 18-20)."""

import numpy as np
import pytest

from arclight.camera import S1_CAMERA
from arclight.geometry.cone import ConeError, circle_image_conic, circle_solutions, cone_matrix_paper
from arclight.geometry.conics import conic_matrix, fit_conic, transform_conic
from arclight.positioning.map import Luminaire
from arclight.studies.scenes import random_pose


def test_true_circle_is_one_of_the_two_solutions():
    rng = np.random.default_rng(5)
    lum = Luminaire("X", np.array([2.0, 2.0, 3.0]), 0.15)
    n_ok = 0
    for _ in range(50):
        R, t = random_pose(rng, 45, (1, 1, 0.5), (3, 3, 2.0))
        P_c = (lum.rim(np.linspace(0, 2 * np.pi, 40, endpoint=False)) - t) @ R
        if np.any(P_c[:, 2] <= 0):
            continue
        n_ok += 1
        uv = S1_CAMERA.project_camera(P_c)
        conic_n = transform_conic(fit_conic(uv), np.linalg.inv(S1_CAMERA.K))
        sols = circle_solutions(conic_n, lum.radius_m)
        n_true = R.T @ lum.normal
        c_true = R.T @ (lum.centre_m - t)
        err = min(np.linalg.norm(s.normal_c - n_true) + np.linalg.norm(s.centre_c - c_true) for s in sols)
        assert err < 1e-8
        for s in sols:  # both candidates reproduce the image exactly (the ambiguity is real)
            assert s.normal_c @ s.centre_c < 0 and s.centre_c[2] > 0  # faces the camera, in front
    assert n_ok > 20


def test_image_conic_matches_projection():
    rng = np.random.default_rng(2)
    lum = Luminaire("X", np.array([2.0, 2.0, 3.0]), 0.15)
    R, t = random_pose(rng, 30, (1.5, 1.5, 1.0), (2.5, 2.5, 1.5))
    uv = S1_CAMERA.project(lum.rim(np.linspace(0, 6, 30)), R, t)
    c = circle_image_conic(S1_CAMERA.K, R, t, lum.centre_m, lum.axes[:2], lum.radius_m)
    x, y = uv.T
    vals = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], 1) @ c
    assert np.abs(vals).max() < 1e-9


def test_paper_q_equals_normalised_conic_up_to_scale():
    f = 0.625e-3
    conic_n = np.array([1.0, 0.2, 1.5, 0.1, -0.2, -0.05])
    # image coordinates in metres x_i = f x_n: coefficients scale by 1/f^2, 1/f^2, 1/f^2, 1/f, 1/f, 1
    ci = conic_n * np.array([1 / f**2, 1 / f**2, 1 / f**2, 1 / f, 1 / f, 1])
    Q = cone_matrix_paper(ci, f)
    M = conic_matrix(conic_n)
    assert np.allclose(Q / Q[2, 2], M / M[2, 2])


def test_not_an_ellipse_raises():
    with pytest.raises(ConeError, match="not an ellipse"):
        circle_solutions(np.array([1.0, 0, -1.0, 0, 0, -0.1]), 0.15)  # hyperbola
    with pytest.raises(ConeError):
        circle_solutions(np.array([1.0, 0, 1.0, 0, 0, 0.1]), 0.15)  # imaginary ellipse
