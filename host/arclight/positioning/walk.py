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
could (its bias, typically 0.05-0.2 m/s², integrated over a half-second burst is 2-10 cm/s).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from arclight.camera.model import CameraModel
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Observations

MIN_WALK_MPS = 0.05  # a slower drift is a hand's, not a walk: nothing is corrected
MAX_WALK_MPS = 3.0  # faster is no walk (or the first fixes disagree): nothing is corrected
WALK_ITERATIONS = 4  # rounds of the velocity and the poses refined in turn


@dataclass(frozen=True)
class WalkFix:
    """One long exposure's fix on a walk: its reference time (middle read row, mid-exposure), the fix, and the
    velocity its rims were corrected for (None: not corrected)."""

    capture: int
    t_s: float
    fix: object  # positioning.Fix
    velocity_mps: np.ndarray | None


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
           normal: np.ndarray) -> np.ndarray:
    """Ideal pixels `uv` (N, 2), each read from C + v dt at its row's time dt, as the middle row's C sees them."""
    uv = np.asarray(uv, dtype=float).reshape(-1, 2)
    if len(uv) == 0:
        return uv
    intr = cam.intrinsics
    dt = cam.shutter.from_middle_s(cam.distort(uv)[:, 1], intr.height_px)
    rays = np.column_stack([intr.pixel_to_normalised(uv), np.ones(len(uv))]) @ np.asarray(R_c_w).T  # world
    origins = C[None] + dt[:, None] * v[None]
    s = ((centre - origins) @ normal) / (rays @ normal)
    return intr.project(origins + s[:, None] * rays, R_c_w, C)


def walk_corrected(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, R_c_w: np.ndarray, C: np.ndarray,
                   v: np.ndarray) -> Observations:
    """The observations with every rim point and point seen where the middle read row's position C sees them,
    for a phone walking at `v` (m/s, world) with orientation R_c_w."""
    out = []
    for lo in obs.luminaires:
        lum = lum_map.luminaires.get(lo.id)
        if lum is None or lum.is_point:
            out.append(lo)
            continue
        c, n = np.asarray(lum.centre_m, dtype=float), np.asarray(lum.normal, dtype=float)
        out.append(replace(lo, contour_px=_moved(cam, lo.contour_px, R_c_w, C, v, c, n),
                           points_px={k: _moved(cam, p, R_c_w, C, v, c, n)[0] for k, p in lo.points_px.items()}))
    return replace(obs, luminaires=tuple(out))


def walk_fixes(cam: CameraModel, views: list[tuple[int, float, Observations]], lum_map: LuminaireMap,
               params, algorithm: str = "ml") -> list[WalkFix]:  # noqa: ANN001 - IntegrityParams
    """A fix per long exposure (capture, reference time, its observations) of a walk: the velocity from their
    ML positions, each one's rims corrected for it (`walk_corrected`) about its own corrected pose, the two
    refined in turn (WALK_ITERATIONS: the first positions are skewed by the walk itself), then the checked fix
    on the corrected rims."""
    from arclight.positioning import locate_checked, ml

    loose = ml.MLParams(max_rms_px=float("inf"))
    poses = {k: ml.solve(obs, lum_map, loose) for k, _, obs in views}
    v = None
    for _ in range(WALK_ITERATIONS):
        placed = [(t, poses[k].t_c_w) for k, t, _ in views if poses[k].ok]
        found = walk_velocity(np.array([t for t, _ in placed]), np.array([c for _, c in placed])) if placed else None
        if found is None:
            break  # no walk, or the last velocity stands
        v = found
        poses = {k: _refit(obs, cam, lum_map, poses[k], v, loose) for k, _, obs in views}
    out = []
    for k, t, obs in views:
        used = obs if v is None or not poses[k].ok else walk_corrected(obs, cam, lum_map, poses[k].R_c_w,
                                                                        poses[k].t_c_w, v)
        out.append(WalkFix(k, t, locate_checked(algorithm, used, lum_map, params), None if used is obs else v))
    return out



def _refit(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, pose, v: np.ndarray, loose):  # noqa: ANN001
    """The ML pose on the rims corrected for walking at `v` about `pose` (twice: about the first corrected one
    too), or `pose` as it was where it is no fix."""
    from arclight.positioning import ml

    if not pose.ok:
        return pose
    for _ in range(2):
        again = ml.solve(walk_corrected(obs, cam, lum_map, pose.R_c_w, pose.t_c_w, v), lum_map, loose)
        if not again.ok:
            break
        pose = again
    return pose
