"""Euler angles of eq. (4)-(7)/(21)-(22), quaternions and E_pos."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from arclight.geometry.rotations import (
    euler_from_normal,
    matrix_to_rotvec,
    pose_error,
    rotation_eq4,
    rotation_from_euler,
    rotvec_to_matrix,
    yaw_from_direction,
)

angles = st.floats(-1.4, 1.4)


@settings(max_examples=60, deadline=None)
@given(angles, angles, st.floats(-3.1, 3.1))
def test_eq21_22_recover_the_angles(phi, theta, psi):
    R = rotation_from_euler(phi, theta, psi)
    n_c = R.T @ np.array([0, 0, -1.0])  # eq. (21)
    p, t = euler_from_normal(n_c)
    assert np.allclose([p, t], [phi, theta], atol=1e-9)
    s = R.T @ np.array([0, 1.0, 0])  # eq. (22)
    assert np.isclose(np.cos(yaw_from_direction(p, t, s, np.array([0, 1.0, 0])) - psi), 1.0)
    g = np.array([0.6, -0.8, 0.0])
    assert np.isclose(np.cos(yaw_from_direction(p, t, R.T @ g, g) - psi), 1.0)  # eq. (25)


def test_eq4_literal_product_differs():
    # the paper's eq. (4) order does not satisfy eq. (21); documented erratum
    R = rotation_eq4(0.3, 0.2, 0.5)
    n = R.T @ np.array([0, 0, -1.0])
    assert not np.isclose(n[0], np.sin(0.2))


def test_pose_error_and_rotvec():
    rng = np.random.default_rng(0)
    for _ in range(10):
        w = rng.normal(0, 1, 3)
        R = rotvec_to_matrix(w)
        assert np.allclose(rotvec_to_matrix(matrix_to_rotvec(R)), R)
        assert pose_error(R, R) < 1e-12
        assert pose_error(R, R.copy()) < 1e-12
        small = rotvec_to_matrix(np.array([0, 0, 0.01])) @ R
        assert 0.004 < pose_error(R, small) < 0.006  # |dq| ~ angle / 2


def test_vectorised_rodrigues_agrees_with_scipy_and_with_itself() -> None:
    """rotvecs_to_matrices and rotate_by_rotvecs (a rotation a point, the turn estimate's) against scipy's
    Rotation, a zero rotation vector included (the identity, not a division by zero)."""
    from scipy.spatial.transform import Rotation

    from arclight.geometry.rotations import rotate_by_rotvecs, rotvecs_to_matrices

    rng = np.random.default_rng(5)
    w = np.vstack([np.zeros(3), rng.normal(0, 0.01, (20, 3)), rng.normal(0, 1.0, (20, 3))])
    v = rng.normal(size=(len(w), 3))
    want = Rotation.from_rotvec(w).apply(v)
    assert np.abs(rotate_by_rotvecs(w, v) - want).max() < 1e-12
    assert np.abs(np.einsum("nij,nj->ni", rotvecs_to_matrices(w), v) - want).max() < 1e-12
