"""A walking phone: a fix per long exposure, each one's rims corrected for the walk during its readout.

A phone walked at 1 m/s moves 3 cm while S2's camera reads its 3120 rows (31 ms): the lamps read at the top
of the frame are seen from 1.5 cm behind the middle read row's position, those at the bottom from 1.5 cm
ahead, 29 px at 1.6 m below the ceiling, and a still model refuses the fix by thousands of sigma. Between
long exposures it moves a frame's walk, so their rims do not pool either: each long exposure is a fix of
its own (`ImageReceiver.capture_view`, the IDs from every capture).

The velocity is the slope of the long exposures' first positions against their times (their bias is
common: the same walk skews each alike); each rim point, and G' and M', is moved to where the middle read
row's position sees it (the ray from its own row's position meets its luminaire's plane, projected from the
middle row's), and the fix runs again. The captures give the velocity better than a phone's accelerometer
could (its bias, typically 0.05-0.2 m/s², integrated over a half-second burst is 2-10 cm/s). Without a
gyroscope the hand's turn during each readout is estimated across the walk (`_estimated_turns`): one exposure
alone cannot tell it from the walk, which skews a frame of lamps at one height alike.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from arclight.camera.model import CameraModel
from arclight.geometry.rotations import rotate_by_rotvecs
from arclight.positioning import locate_checked, ml
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Observations

MIN_WALK_MPS = 0.05  # a slower drift is a hand's, not a walk: nothing is corrected
MAX_WALK_MPS = 3.0  # faster is no walk (or the first fixes disagree): nothing is corrected
WALK_ITERATIONS = 4  # rounds of the velocity and the poses refined in turn
TURN_ROUNDS = 2  # rounds of the hand's turns estimated about the walk's poses (no gyroscope)


@dataclass(frozen=True)
class WalkFix:
    """One long exposure's fix on a walk: its reference time (middle read row, mid-exposure), the fix, and the
    velocity its rims were corrected for (None: not corrected)."""

    capture: int
    t_s: float
    fix: object  # positioning.Fix
    velocity_mps: np.ndarray | None
    turn_dps: float | None = None  # the hand's turn estimated during its readout (no gyroscope read it)


def walk_velocity(times_s: np.ndarray, positions_m: np.ndarray) -> np.ndarray | None:
    """The least-squares velocity (m/s, world) of positions against times; None from fewer than two, or one
    outside MIN_WALK_MPS..MAX_WALK_MPS."""
    t = np.asarray(times_s, dtype=float)
    if len(t) < 2 or np.ptp(t) <= 0:
        return None
    tc = t - t.mean()
    v = tc @ (np.asarray(positions_m, dtype=float) - np.mean(positions_m, axis=0)) / (tc @ tc)
    speed = float(np.linalg.norm(v))
    return v if MIN_WALK_MPS <= speed <= MAX_WALK_MPS else None


def _moved(cam: CameraModel, uv: np.ndarray, R_c_w: np.ndarray, C: np.ndarray, v: np.ndarray, centre: np.ndarray,
           normal: np.ndarray, dt0_s: float = 0.0, turn: tuple | None = None) -> np.ndarray:
    """Ideal pixels `uv` (N, 2), each read from C + v (dt0 + dt) at its row's time dt from the middle row, as C
    sees them with orientation R_c_w; `turn` (rate rad/s, its change rad/s^2 or None, camera frame): the
    camera turned so during the readout, undone first."""
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    if len(uv) == 0:
        return uv
    intr = cam.intrinsics
    dt = cam.shutter.from_middle_s(cam.distort(uv)[:, 1], intr.height_px)
    rays = np.column_stack([intr.pixel_to_normalised(uv), np.ones(len(uv))])
    if turn is not None:
        w, a = turn
        rotvecs = np.outer(dt, w) + (0.0 if a is None else 0.5 * np.outer(dt * dt, a))
        rays = rotate_by_rotvecs(rotvecs, rays)
    rays = rays @ np.asarray(R_c_w).T  # world
    origins = C[None] + (dt0_s + dt)[:, None] * v[None]
    s = ((centre - origins) @ normal) / (rays @ normal)
    return intr.project(origins + s[:, None] * rays, R_c_w, C)


def walk_corrected(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, R_c_w: np.ndarray, C: np.ndarray,
                   v: np.ndarray, dt0_s: float = 0.0, turn: tuple | None = None) -> Observations:
    """The observations with every rim point and point seen where position C sees them (the middle read row's;
    with `dt0_s`, the position dt0 earlier), for a phone walking at `v` (m/s, world) with orientation R_c_w
    (and turning by `turn` during the readout: `_moved`)."""
    out = []
    for lo in obs.luminaires:
        lum = lum_map.luminaires.get(lo.id)
        if lum is None or lum.is_point:
            out.append(lo)
            continue
        c, n = np.asarray(lum.centre_m, dtype=float), np.asarray(lum.normal, dtype=float)

        def moved(uv: np.ndarray) -> np.ndarray:
            return _moved(cam, uv, R_c_w, C, v, c, n, dt0_s, turn)  # noqa: B023 - used at once

        out.append(replace(lo, contour_px=moved(lo.contour_px),
                           points_px={k: moved(p)[0] for k, p in lo.points_px.items()}))
    return replace(obs, luminaires=tuple(out))


def walk_fixes(cam: CameraModel, views: list[tuple[int, float, Observations]], lum_map: LuminaireMap,
               params, algorithm: str = "ml", gyro: frozenset[int] = frozenset()) -> list[WalkFix]:  # noqa: ANN001
    """A fix per long exposure (capture, reference time, its observations) of a walk: the velocity from their
    ML positions, each one's rims corrected for it (`walk_corrected`) about its own corrected pose, the two
    refined in turn (WALK_ITERATIONS: the first positions are skewed by the walk itself), then the checked fix
    on the corrected rims. Exposures no gyroscope corrected (not in `gyro`) get the hand's turns estimated
    across the walk (`_estimated_turns`) where they are significant and a hand's."""
    loose = ml.MLParams(max_rms_px=float("inf"))
    turns: dict[int, tuple] = {}
    poses, v = _walk(cam, views, lum_map, loose, turns)
    for _ in range(TURN_ROUNDS if any(k not in gyro for k, _, _ in views) else 0):
        found = _estimated_turns(cam, views, lum_map, poses, v, gyro) if v is not None else {}
        if not found:
            break
        turns = found
        poses, v = _walk(cam, views, lum_map, loose, turns)
    out = []
    for k, t, obs in views:
        used = obs if v is None or not poses[k].ok else walk_corrected(obs, cam, lum_map, poses[k].R_c_w,
                                                                        poses[k].t_c_w, v, turn=turns.get(k))
        rate = None if k not in turns else float(np.degrees(np.linalg.norm(turns[k][0])))
        out.append(WalkFix(k, t, locate_checked(algorithm, used, lum_map, params), None if used is obs else v,
                           rate))
    return out


def _walk(cam: CameraModel, views: list, lum_map: LuminaireMap, loose, turns: dict) -> tuple[dict, np.ndarray | None]:  # noqa: ANN001
    """Each exposure's ML pose and the walk's velocity, refined in turn (the rims corrected for both, and for
    `turns`); the velocity None where the poses give none (`walk_velocity`)."""
    poses = {k: ml.solve(obs, lum_map, loose) for k, _, obs in views}
    v = None
    for _ in range(WALK_ITERATIONS):
        placed = [(t, poses[k].t_c_w) for k, t, _ in views if poses[k].ok]
        found = walk_velocity(np.array([t for t, _ in placed]), np.array([c for _, c in placed])) if placed else None
        if found is None:
            break  # no walk, or the last velocity stands
        v = found
        poses = {k: _refit(obs, cam, lum_map, poses[k], v, loose, turns.get(k)) for k, _, obs in views}
    return poses, v


def _refit(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, pose, v: np.ndarray, loose,  # noqa: ANN001
           turn: tuple | None):
    """The ML pose on the rims corrected for walking at `v` (and `turn`) about `pose` (twice: about the first
    corrected one too), or `pose` as it was where it is no fix."""
    if not pose.ok:
        return pose
    for _ in range(2):
        again = ml.solve(walk_corrected(obs, cam, lum_map, pose.R_c_w, pose.t_c_w, v, turn=turn), lum_map, loose)
        if not again.ok:
            break
        pose = again
    return pose


def _estimated_turns(cam: CameraModel, views: list, lum_map: LuminaireMap, poses: dict, v: np.ndarray,
                     gyro: frozenset[int]) -> dict[int, tuple]:
    """The hand's turn during each exposure's readout (rate, change of rate), estimated from the rims and the
    map (`positioning.turns`) with every exposure seen from one position: its rims moved there along the walk
    (exact for points on a luminaire's plane), so that they differ by the hand's turns alone. Empty where they
    are not significant or not a hand's."""
    from arclight.positioning.turns import CaptureRim, plausible_turns

    ok = [(k, t) for k, t, _ in views if poses[k].ok]
    if len(ok) < 2:
        return {}
    t_ref = float(np.mean([t for _, t in ok]))
    C_ref = np.mean([poses[k].t_c_w - v * (t - t_ref) for k, t in ok], axis=0)
    rims = []
    for k, t, obs in views:
        if not poses[k].ok:
            continue
        for raw, lo in zip(obs.luminaires, walk_corrected(obs, cam, lum_map, poses[k].R_c_w, C_ref, v,
                                                          dt0_s=t - t_ref).luminaires, strict=True):
            rim = _capture_rim(cam, raw.contour_px, lo.contour_px)
            if rim is not None:
                rims.append(CaptureRim(lo.id, k, rim[0], rim[1], rim[2], k in gyro, t, rim[3]))
    mid = ok[len(ok) // 2][0]
    est, _ = plausible_turns(rims, cam.intrinsics, lum_map, poses[mid].R_c_w, C_ref)
    if est is None:
        return {}
    return {k: (w, est.accel_radps2.get(k)) for k, w in est.omega_radps.items()}


def _capture_rim(cam: CameraModel, raw: np.ndarray, moved: np.ndarray) -> tuple | None:
    """A rim as `positioning.turns` takes it: the moved points its robust ellipse keeps, their times (from the
    rows they were read on), their scatter about it and its centre; None for too few points."""
    from arclight.geometry.conics import robust_rim

    fitted = robust_rim(moved) if len(moved) >= 8 else None
    if fitted is None:
        return None
    kept, inliers, rms, centre = fitted
    dt = cam.shutter.from_middle_s(cam.distort(np.asarray(raw)[inliers])[:, 1], cam.intrinsics.height_px)
    return kept, dt, rms, centre
