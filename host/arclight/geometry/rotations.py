"""Rotations: the V-PA paper's Euler matrices (eq. 5-7), quaternions and the E_pos metric.

Erratum kept explicit: the paper writes R_c^w = R_X R_Y R_Z (eq. 4), but its closed forms (eq. 21, 22, 25)
hold only for R_c^w = R_Z R_Y R_X. We follow eq. 21-22 (`rotation_from_euler`), since those are what the
algorithm solves; `rotation_eq4` gives the literal eq. 4 product for reference.
"""

from __future__ import annotations

import math

import numpy as np


def rot_x(phi: float) -> np.ndarray:
    """R_X of eq. (5), angle in rad."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(theta: float) -> np.ndarray:
    """R_Y of eq. (6), angle in rad."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(psi: float) -> np.ndarray:
    """R_Z of eq. (7), angle in rad."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rotation_from_euler(phi: float, theta: float, psi: float) -> np.ndarray:
    """R_c^w = R_Z R_Y R_X: the composition under which eq. (21)-(22) hold."""
    return rot_z(psi) @ rot_y(theta) @ rot_x(phi)


def rotation_eq4(phi: float, theta: float, psi: float) -> np.ndarray:
    """The literal eq. (4) product R_X R_Y R_Z (not consistent with eq. 21-22; reference only)."""
    return rot_x(phi) @ rot_y(theta) @ rot_z(psi)


def euler_from_normal(n_c: np.ndarray) -> tuple[float, float]:
    """phi, theta (rad) from the luminaire normal in camera coordinates, eq. (21): n^c = R^T (0,0,-1)."""
    t1, t2, t3 = np.asarray(n_c, dtype=float) / np.linalg.norm(n_c)
    theta = float(np.arcsin(np.clip(t1, -1.0, 1.0)))
    phi = float(np.arctan2(-t2, -t3))
    return phi, theta


def yaw_from_direction(phi: float, theta: float, h_c: np.ndarray, g_w: np.ndarray) -> float:
    """psi (rad) from one direction seen in camera (h_c) and known in world (g_w), eq. (22)/(25).

    Solves h = R^T g with R = R_Z(psi) R_Y(theta) R_X(phi) by the auxiliary-angle formula:
    R_Y R_X h = R_Z^T g; only the horizontal part of g enters."""
    w = rot_y(theta) @ rot_x(phi) @ np.asarray(h_c, dtype=float)
    g1, g2 = float(g_w[0]), float(g_w[1])
    return float(np.arctan2(g2 * w[0] - g1 * w[1], g1 * w[0] + g2 * w[1]))


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def pose_error(R_true: np.ndarray, R_est: np.ndarray) -> float:
    """E_pos = |q_true - q_est| / |q_est| with unit quaternions, signs aligned (a fraction, not %)."""
    qt, qe = quaternion_from_matrix(R_true), quaternion_from_matrix(R_est)
    if qt @ qe < 0:
        qe = -qe
    return float(np.linalg.norm(qt - qe) / np.linalg.norm(qe))


def rotation_angle(R_true: np.ndarray, R_est: np.ndarray) -> float:
    """Angle (rad) of the rotation between two orientations."""
    c = (np.trace(np.asarray(R_true).T @ R_est) - 1) / 2
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def rotvec_to_matrix(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (rad) -> matrix."""
    x, y, z = (float(v) for v in w)
    th2 = x * x + y * y + z * z
    if th2 < 1e-24:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    th = math.sqrt(th2)
    s, c = math.sin(th) / th, (1 - math.cos(th)) / th2
    return np.array(
        [
            [1 - c * (y * y + z * z), c * x * y - s * z, c * x * z + s * y],
            [c * x * y + s * z, 1 - c * (x * x + z * z), c * y * z - s * x],
            [c * x * z - s * y, c * y * z + s * x, 1 - c * (x * x + y * y)],
        ]
    )


def rotvecs_to_matrices(w: np.ndarray) -> np.ndarray:
    """Vectorised Rodrigues: (S, 3) rotation vectors -> (S, 3, 3)."""
    th = np.linalg.norm(w, axis=1)
    small = th < 1e-12
    ths = np.where(small, 1.0, th)
    k = w / ths[:, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s = np.where(small, th, np.sin(th))[:, None, None]
    c = np.where(small, 0.0, 1 - np.cos(th))[:, None, None]
    return np.eye(3) + s * K + c * (K @ K)


def rotate_by_rotvecs(rotvec: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Each row of v (n, 3) turned by its own rotation vector (n, 3): Rodrigues' formula on the vectors, without
    forming the matrices (`rotvecs_to_matrices`), for a rotation a point (a rolling shutter's rows)."""
    theta = np.linalg.norm(rotvec, axis=1, keepdims=True)
    k = rotvec / np.where(theta > 0, theta, 1.0)
    c, s = np.cos(theta), np.sin(theta)
    return v * c + np.cross(k, v) * s + k * np.sum(k * v, axis=1, keepdims=True) * (1 - c)


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation matrix -> rotation vector (rad)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()
