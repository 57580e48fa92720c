"""GOPA (Geometrical Optics Positioning Algorithm with spatial colour-coded LED landmarks), as published,
and arclight's improvement.

Published (GOPA paper Sections IV-VI): two reference LEDs A, B of a landmark with AB parallel to the room
x axis (here A = r0c2 and B = r0c0, the ends of the red header row, L = |AB|); 2-D with known height
(eq. 1-4), 3-D (eq. 5-8), azimuth by rotating the image points (eq. 9-11), tilt by the virtual plane with
roll and pitch from the accelerometer (eq. 12-14), calibration of U and Z_c (eq. 16-18), the number of
balanced codes (eq. 15) and global lookup of a landmark from its colours.

Conventions: a level camera with zero azimuth looks straight up with its x axis along room x (R_c_w = I),
so image u grows with room x and v with room y; Z_c / U is the focal length in px. For eq. (14) we use the
camera-frame specific force a (m/s^2, at rest +g up): roll Phi (about camera y) = -asin(a_x / g) and pitch
Theta (about camera x) = -asin(a_y / g), the signs for which eq. (13) is exact for a single-axis tilt (the
paper names phone axes, not camera axes). Eq. (11) is used with B'' (the paper prints B').

arclight's `solve_ml`: every identified LED of the landmark (the colours give the correspondences) and the
full gravity direction instead of the small-angle virtual plane, by maximum likelihood over the 6-DoF pose
(PnP start), with a covariance.
"""

from __future__ import annotations

import time
from math import factorial

import numpy as np

from arclight.geometry.rotations import rot_x, rot_y, rot_z, rotvec_to_matrix
from arclight.positioning.common import NoFixError
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import Fix, Observations, no_fix
from arclight.positioning.pnp import pose_from_points

NAME = "gopa"
G_MPS2 = 9.8  # the paper's gravity constant
A_NAME, B_NAME = "r0c2", "r0c0"
ACC_SIGMA_RAD = np.deg2rad(0.5)


# --- landmarks and codes (Section V) -------------------------------------------------------------------


def led_name(row: int, col: int) -> str:
    """Name of the LED at (row, col); row 0 is the red header (towards +y, 'north')."""
    return f"r{row}c{col}"


def landmark_points(centre_m: np.ndarray, rows: int = 6, cols: int = 3, pitch_m: float = 0.10) -> dict:
    """World positions of a landmark's LEDs: columns along +x, rows from +y (header) to -y, facing down."""
    pts = {}
    for i in range(rows):
        for j in range(cols):
            pts[led_name(i, j)] = np.asarray(centre_m, dtype=float) + pitch_m * np.array(
                [j - (cols - 1) / 2, (rows - 1) / 2 - i, 0.0]
            )
    return pts


def count_identifiers(M: int, N: int) -> int:
    """Eq. (15): number of balanced M x N codes with a red header row and no red row on the opposite side."""
    if (M * N) % 3:
        raise ValueError("M * N must be a multiple of 3 for balanced codes")
    k = M * N // 3
    first = factorial((M - 1) * N) // (factorial((M - 3) * N // 3) * factorial(k) * factorial(k))
    second = 0
    if M - 6 >= 0:
        second = factorial((M - 2) * N) // (factorial((M - 6) * N // 3) * factorial(k) * factorial(k))
    return first - second


def balanced_codes(M: int = 6, N: int = 3, count: int = 4, seed: int = 0) -> list[str]:
    """`count` distinct valid codes (row-major strings): red header row, equal colour counts, the last row
    not all red, no code equal to another's 180-degree rotation."""
    rng = np.random.default_rng(seed)
    k = M * N // 3
    rest = list("R" * (k - N) + "G" * k + "B" * k)
    out: list[str] = []
    while len(out) < count:
        body = "".join(rng.permutation(rest))
        code = "R" * N + body
        if code[-N:] == "R" * N:
            continue
        if code in out or code[::-1] in out:
            continue
        out.append(code)
    return out


def rotations(code: str, M: int, N: int) -> list[tuple[int, str]]:
    """The code seen rotated by 0 and 180 degrees (as a row-major string of the seen grid); 90/270 degree
    views of a non-square grid are handled by transposing the observed grid before the lookup."""
    g = np.array(list(code)).reshape(M, N)
    return [(0, "".join(g.ravel())), (180, "".join(np.rot90(g, 2).ravel()))]


def identify(seen: list[str], lum_map: LuminaireMap) -> tuple[str, int]:
    """Global lookup: a seen colour grid (list of row strings, image order) -> (landmark id, rotation deg).

    Raises KeyError when no landmark's code matches in any orientation."""
    grid = np.array([list(r) for r in seen])
    for k in range(4):
        g = np.rot90(grid, k)
        s = "".join(g.ravel())
        for lum in lum_map.luminaires.values():
            if lum.code is None or len(lum.code) != g.size:
                continue
            M = len(lum.code) // g.shape[1] if g.shape[1] else 0
            if M != g.shape[0]:
                continue
            if s == lum.code:
                return lum.id, 90 * k
    raise KeyError("no landmark matches the colour code seen")


def s3_map(pitch_m: float = 0.10, seed: int = 0) -> LuminaireMap:
    """S3: four 6 x 3 landmarks on the 3 m ceiling of a 5 x 5 m room, balanced codes with a red header."""
    codes = balanced_codes(6, 3, 4, seed)
    lums = {}
    for k, c in enumerate([(1.25, 1.25), (3.75, 1.25), (1.25, 3.75), (3.75, 3.75)]):
        centre = np.array([c[0], c[1], 3.0])
        lid = f"LM{k + 1}"
        lums[lid] = Luminaire(
            lid, centre, 0.5 * pitch_m * 5, extra_points_m=landmark_points(centre, 6, 3, pitch_m), code=codes[k]
        )
    return LuminaireMap(lums)


# --- published local positioning (Section IV) -----------------------------------------------------------


def calibrate(Z: float, X1: float, X2: float, x1: float, x2: float) -> tuple[float, float]:
    """Eq. (16)-(18): U (length per px) and Z_c (length) from one image at known Z, X1, X2 (any length
    unit) with image distances x1, x2 (px)."""
    U = (X2 * x1 - X1 * x2) / x2**2
    Zc = Z * (X2 * x1 - X1 * x2) / (X2 * x2)
    return U, Zc


def position_2d(p_px: np.ndarray, Z: float, f_px: float) -> np.ndarray:
    """Eq. (4): horizontal offset (X, Y) of a point source from the camera at known height Z (Z_c/U = f)."""
    return Z * np.asarray(p_px, dtype=float) / f_px


def position_3d(a_px: np.ndarray, b_px: np.ndarray, L: float, f_px: float) -> np.ndarray:
    """Eq. (8): (X, Y, Z) of A from the camera, A and B at distance L along x, image offsets from H (px)."""
    d = a_px[0] - b_px[0]
    if abs(d) < 1e-9:
        raise NoFixError("reference LEDs A and B coincide in the image")
    return np.array([L * a_px[0] / d, L * a_px[1] / d, L * f_px / d])


def azimuth(a_px: np.ndarray, b_px: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Eq. (9)-(11): azimuth Psi and the rotated points A'', B'' (offsets from H, px)."""
    psi = float(np.arctan2(b_px[1] - a_px[1], a_px[0] - b_px[0]))
    r1 = float(np.hypot(*b_px))
    omega = float(np.arctan2(b_px[1], b_px[0]))
    b2 = np.array([r1 * np.cos(psi + omega), r1 * np.sin(psi + omega)])
    r2 = float(np.hypot(b_px[1] - a_px[1], a_px[0] - b_px[0]))
    return psi, b2 + np.array([r2, 0.0]), b2


def tilt_angles(acc_mps2: np.ndarray) -> tuple[float, float]:
    """Eq. (14) in camera axes: roll Phi (about y) and pitch Theta (about x), rad."""
    ax, ay, _ = np.asarray(acc_mps2, dtype=float)
    return float(-np.arcsin(np.clip(ax / G_MPS2, -1, 1))), float(-np.arcsin(np.clip(ay / G_MPS2, -1, 1)))


def virtual_plane(p_px: np.ndarray, roll: float, pitch: float, f_px: float) -> np.ndarray:
    """Eq. (12)-(13): the point on the virtual (untilted) image plane, offsets from H in px."""
    alpha = np.arctan(p_px[1] / f_px)
    beta = np.arctan(p_px[0] / f_px)
    return np.array([f_px * np.tan(beta + roll), f_px * np.tan(alpha + pitch)])


def _landmark(obs: Observations, lum_map: LuminaireMap, need: tuple[str, ...]) -> tuple:
    for lo in obs.luminaires:
        if lo.id in lum_map and all(n in lo.points_px for n in need):
            return lo, lum_map[lo.id]
    raise NoFixError(f"GOPA needs a landmark with the LEDs {', '.join(need)} identified")


def solve(obs: Observations, lum_map: LuminaireMap, known_z_m: float | None = None) -> Fix:
    """Published GOPA: tilt (if an accelerometer reading is given), azimuth, then 3-D (or 2-D with the
    height below the landmark known)."""
    t0 = time.perf_counter()
    try:
        lo, lum = _landmark(obs, lum_map, (A_NAME, B_NAME))
        pts = lum.points()
        A_w, B_w = pts[A_NAME], pts[B_NAME]
        L = float(np.linalg.norm(A_w - B_w))
        f = obs.camera.fx_px
        H = np.array([obs.camera.cx_px, obs.camera.cy_px])
        a = lo.points_px[A_NAME] - H
        b = lo.points_px[B_NAME] - H
        roll = pitch = 0.0
        if obs.accelerometer_mps2 is not None:
            roll, pitch = tilt_angles(obs.accelerometer_mps2)
            a, b = virtual_plane(a, roll, pitch, f), virtual_plane(b, roll, pitch, f)
        psi, a2, b2 = azimuth(a, b)
        if known_z_m is not None:
            X, Y = position_2d(a2, known_z_m, f)
            off = np.array([X, Y, known_z_m])
        else:
            off = position_3d(a2, b2, L, f)
        t = A_w - off
        # camera orientation: azimuth about room z, then the tilt (pitch about x, roll about y)
        R = rot_z(psi) @ rot_y(roll) @ rot_x(-pitch)
    except NoFixError as exc:
        return no_fix(NAME, str(exc))
    return Fix(
        NAME,
        R,
        t,
        None,
        (lo.id,),
        elapsed_ms=1e3 * (time.perf_counter() - t0),
        details={"azimuth_rad": psi, "roll_rad": roll, "pitch_rad": pitch},
    )


# --- arclight: all LEDs + gravity, maximum likelihood ----------------------------------------------------


def solve_ml(
    obs: Observations, lum_map: LuminaireMap, acc_sigma_rad: float = ACC_SIGMA_RAD, known_z_m: float | None = None
) -> Fix:
    """Every identified LED of every landmark seen, plus the gravity direction, by maximum likelihood;
    `known_z_m` (height below the first landmark, the 2-D case) enters as a 1 mm prior."""
    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    world, pix, ids = [], [], []
    for lo in obs.luminaires:
        if lo.id not in lum_map:
            continue
        pts = lum_map[lo.id].points()
        got = [k for k in lo.points_px if k in pts and k not in ("G", "M", "N", "P", "Q")]
        if got:
            ids.append(lo.id)
        world += [pts[k] for k in got]
        pix += [lo.points_px[k] for k in got]
    if len(world) < 4:
        return no_fix("gopa-ml", f"need at least 4 identified LEDs, got {len(world)}")
    world, pix = np.array(world), np.array(pix)
    lum = lum_map[ids[0]]
    u, v, n = lum.axes
    try:
        R0, tt0 = pose_from_points(obs.camera.K, world, pix, np.stack([u, v, n], 1), lum.centre_m)
    except NoFixError as exc:
        return no_fix("gopa-ml", str(exc))
    K = obs.camera.K
    sig = obs.pixel_sigma_px
    g_c = None
    if obs.accelerometer_mps2 is not None:
        g_c = np.asarray(obs.accelerometer_mps2, dtype=float)
        g_c = g_c / np.linalg.norm(g_c)

    def fun(x: np.ndarray) -> np.ndarray:
        R = rotvec_to_matrix(x[:3]) @ R0
        t = tt0 + x[3:]
        P = (world - t) @ R
        uv = (P[:, :2] / P[:, 2:3]) * [K[0, 0], K[1, 1]] + K[:2, 2]
        r = [((uv - pix) / sig).ravel()]
        if g_c is not None:
            r.append((R.T @ np.array([0, 0, 1.0]) - g_c) / acc_sigma_rad)
        if known_z_m is not None:
            r.append(np.array([(lum.centre_m[2] - known_z_m - t[2]) / 1e-3]))
        return np.concatenate(r)

    sol = least_squares(fun, np.zeros(6), method="lm", x_scale=np.full(6, 1e-2))
    R = rotvec_to_matrix(sol.x[:3]) @ R0
    t = tt0 + sol.x[3:]
    for lid in ids:  # lit side: the camera below each landmark, every LED in front of the camera
        if (t - lum_map[lid].centre_m) @ lum_map[lid].normal <= 0 or np.any(((world - t) @ R)[:, 2] <= 0):
            return no_fix("gopa-ml", f"landmark {lid}: the solution puts the camera behind it (mirror solution)")
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac)
    except np.linalg.LinAlgError:
        cov = None
    return Fix(
        "gopa-ml",
        R,
        t,
        cov,
        tuple(ids),
        rms_px=float(np.sqrt(np.mean(sol.fun**2)) * sig),
        elapsed_ms=1e3 * (time.perf_counter() - t0),
    )
