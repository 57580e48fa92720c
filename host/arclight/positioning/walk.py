"""A walking phone: a fix per long exposure, each one's rims corrected for the walk during its readout.

A phone walked at 1 m/s moves 3 cm while S2's camera reads its 3120 rows (31 ms): the lamps read at the top
of the frame are seen from 1.5 cm behind the middle read row's position, those at the bottom from 1.5 cm
ahead, 29 px at 1.6 m below the ceiling, and a still model refuses the fix by thousands of sigma. Between
long exposures it moves a frame's walk, so their rims do not pool either: each long exposure is a fix of
its own (`ImageReceiver.capture_view`, the IDs from every capture).

The walk's mean velocity is the slope of the long exposures' positions against their times (their bias is
common: the same walk skews each alike). A walker's gait changes the velocity by 0.1-0.2 m/s from step to
step, too much for a steady walk's correction; the phone's accelerometer follows that change (`Inertial`:
its samples integrated over the burst, whose bias, 0.05-0.2 m/s^2, would give 2-10 cm/s over a half-second
burst as a velocity of its own but only about 1 cm/s as a change about the burst's middle). Each rim point,
and G' and M', is moved to where the middle read row's position sees it (the ray from its own row's
position meets its luminaire's plane, projected from the middle row's), and the fix runs again. Without a
gyroscope the hand's turn during each readout is estimated across the walk (`_estimated_turns`): one
exposure alone cannot tell it from the walk, which skews a frame of lamps at one height alike.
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
    inertial: bool = False  # its velocity its own, from the accelerometer's samples (else the walk's steady one)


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
           normal: np.ndarray, offset_m: np.ndarray | None = None, turn: tuple | None = None,
           accel: np.ndarray | None = None) -> np.ndarray:
    """Ideal pixels `uv` (N, 2), each read from C + offset + v dt (+ accel dt^2 / 2: a gait's, m/s^2, world) at
    its row's time dt from the middle row, as C sees them with orientation R_c_w; `turn` (rate rad/s, its change
    rad/s^2 or None, camera frame): the camera turned so during the readout, undone first."""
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
    origins = C[None] + dt[:, None] * v[None]
    if offset_m is not None:
        origins = origins + np.asarray(offset_m, dtype=float)[None]
    if accel is not None:
        origins = origins + 0.5 * (dt * dt)[:, None] * np.asarray(accel, dtype=float)[None]
    s = ((centre - origins) @ normal) / (rays @ normal)
    return intr.project(origins + s[:, None] * rays, R_c_w, C)


def walk_corrected(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, R_c_w: np.ndarray, C: np.ndarray,
                   v: np.ndarray, offset_m: np.ndarray | None = None, turn: tuple | None = None,
                   accel: np.ndarray | None = None) -> Observations:
    """The observations with every rim point and point seen where position C sees them (the middle read row's;
    with `offset_m`, the middle row's is C + offset), for a phone walking at `v` (m/s, world; and accelerating
    by `accel`) with orientation R_c_w (and turning by `turn` during the readout: `_moved`)."""
    out = []
    for lo in obs.luminaires:
        lum = lum_map.luminaires.get(lo.id)
        if lum is None or lum.is_point:
            out.append(lo)
            continue
        c, n = np.asarray(lum.centre_m, dtype=float), np.asarray(lum.normal, dtype=float)

        def moved(uv: np.ndarray) -> np.ndarray:
            return _moved(cam, uv, R_c_w, C, v, c, n, offset_m, turn, accel)  # noqa: B023 - used at once

        out.append(replace(lo, contour_px=moved(lo.contour_px),
                           points_px={k: moved(p)[0] for k, p in lo.points_px.items()}))
    return replace(obs, luminaires=tuple(out))


def walk_fixes(cam: CameraModel, views: list[tuple[int, float, Observations]], lum_map: LuminaireMap,
               params, algorithm: str = "ml", gyro: frozenset[int] = frozenset(),  # noqa: ANN001
               accel_samples: tuple[np.ndarray, ...] = ()) -> list[WalkFix]:
    """A fix per long exposure (capture, reference time, its observations) of a walk: the velocity from their
    ML positions, each one's rims corrected for it (`walk_corrected`) about its own corrected pose, the two
    refined in turn (WALK_ITERATIONS: the first positions are skewed by the walk itself), then the checked fix
    on the corrected rims. With the accelerometer's samples (each capture's (n, 4), `Inertial`) each exposure
    has its own velocity and acceleration (a walker's gait); without them, the walk is steady. Exposures no
    gyroscope corrected (not in `gyro`) get the hand's turns estimated across the walk (`_estimated_turns`)
    where they are significant and a hand's."""
    loose = ml.MLParams(max_rms_px=float("inf"))
    raw = {k: ml.solve(obs, lum_map, loose) for k, _, obs in views}  # uncorrected: where every round starts
    inertial = None
    if accel_samples and views:  # turned into the world by the first exposure's orientation
        first = next((f for f in raw.values() if f.ok), None)
        span = (min(t for _, t, _ in views), max(t for _, t, _ in views))
        inertial = None if first is None else Inertial.of_samples(list(accel_samples), first.R_c_w, span)
    turns: dict[int, tuple] = {}
    poses, walk = _walk(cam, views, lum_map, loose, turns, inertial, raw)
    for _ in range(TURN_ROUNDS if any(k not in gyro for k, _, _ in views) else 0):
        found = _estimated_turns(cam, views, lum_map, poses, walk, gyro) if walk is not None else {}
        if not found:
            break
        turns = found
        poses, walk = _walk(cam, views, lum_map, loose, turns, inertial, raw)
    out = []
    for k, t, obs in views:
        used = obs if walk is None or not poses[k].ok else walk.corrected(obs, cam, lum_map, poses[k], t, turns.get(k))
        rate = None if k not in turns else float(np.degrees(np.linalg.norm(turns[k][0])))
        out.append(WalkFix(k, t, locate_checked(algorithm, used, lum_map, params),
                           None if used is obs else walk.velocity(t), rate, used is not obs and inertial is not None))
    return out


@dataclass(frozen=True)
class Inertial:
    """A walking phone's accelerometer over the burst, in the world frame: its samples' times, the linear
    acceleration (m/s^2), and its first and second integrals from the first sample (the velocity gained, m/s,
    and the way gone beyond walking on at the first velocity, m). Its bias integrates to a velocity error that
    grows with time, so only the change over the burst is taken from it: the walk's mean velocity comes from
    the fixes."""

    times_s: np.ndarray
    accel_mps2: np.ndarray
    dv_mps: np.ndarray
    dp_m: np.ndarray

    @classmethod
    def of_samples(cls, samples: list[np.ndarray], R_c_w: np.ndarray,
                   span_s: tuple[float, float] | None = None) -> Inertial | None:
        """From each capture's samples ((n, 4): time, camera-frame acceleration), turned into the world by the
        burst's orientation R_c_w (a hand's tremor turns it by hundredths of a degree); None without samples,
        when they leave a gap (MAX_ACCEL_GAP_S: what is missing there cannot be integrated) or do not span
        `span_s` (the times they are wanted at)."""
        if not samples:
            return None
        a = np.concatenate(samples)
        a = a[np.argsort(a[:, 0], kind="stable")]
        a = a[np.concatenate([[True], np.diff(a[:, 0]) > 0])]
        if len(a) < 2 or np.max(np.diff(a[:, 0])) > MAX_ACCEL_GAP_S:
            return None
        if span_s is not None and not a[0, 0] <= span_s[0] <= span_s[1] <= a[-1, 0]:
            return None
        t, acc = a[:, 0], a[:, 1:] @ np.asarray(R_c_w, dtype=float).T
        step = np.diff(t)[:, None]
        dv = np.vstack([np.zeros(3), np.cumsum(0.5 * (acc[1:] + acc[:-1]) * step, axis=0)])
        dp = np.vstack([np.zeros(3), np.cumsum(0.5 * (dv[1:] + dv[:-1]) * step, axis=0)])
        return cls(t, acc, dv, dp)

    def at(self, values: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) `values` at times `t_s` (n,), interpolated."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        return np.column_stack([np.interp(t, self.times_s, values[:, a]) for a in range(3)])

    def accel(self, t_s: float) -> np.ndarray:
        """The mean acceleration over a readout about `t_s` (READOUT_MEAN_S): one sample is mostly noise."""
        near = np.abs(self.times_s - t_s) <= READOUT_MEAN_S / 2
        return self.accel_mps2[near].mean(axis=0) if near.any() else self.at(self.accel_mps2, t_s)[0]


MAX_ACCEL_GAP_S = 0.02  # accelerometer samples further apart than this are not integrated across
READOUT_MEAN_S = 0.03  # the acceleration a readout is corrected for: its samples' mean over about a readout


@dataclass(frozen=True)
class Walk:
    """A walk's velocity at any time of the burst: `v0` (m/s, world) at `t0_s`, plus what the accelerometer
    integrated since (`inertial`; without it, steady)."""

    v0: np.ndarray
    t0_s: float
    inertial: Inertial | None = None

    def velocity(self, t_s: float) -> np.ndarray:
        """The velocity at `t_s`."""
        if self.inertial is None:
            return self.v0
        i = self.inertial
        return self.v0 + i.at(i.dv_mps, t_s)[0] - i.at(i.dv_mps, self.t0_s)[0]

    def accel(self, t_s: float) -> np.ndarray | None:
        """The acceleration at `t_s` (None: steady)."""
        return None if self.inertial is None else self.inertial.accel(t_s)

    def displacement(self, t_s: float, t_from_s: float) -> np.ndarray:
        """The way gone from `t_from_s` to `t_s`."""
        steady = self.v0 * (t_s - t_from_s)
        if self.inertial is None:
            return steady
        i = self.inertial
        dp = i.at(i.dp_m, [t_s, t_from_s, self.t0_s])
        dv0 = i.at(i.dv_mps, self.t0_s)[0]
        return steady + dp[0] - dp[1] - dv0 * (t_s - t_from_s)

    def corrected(self, obs: Observations, cam: CameraModel, lum_map: LuminaireMap, pose, t_s: float,  # noqa: ANN001
                  turn: tuple | None = None) -> Observations:
        """An exposure's observations at `t_s` corrected for the walk about its `pose` (`walk_corrected`)."""
        return walk_corrected(obs, cam, lum_map, pose.R_c_w, pose.t_c_w, self.velocity(t_s), turn=turn,
                              accel=self.accel(t_s))

    @classmethod
    def fitted(cls, times_s: np.ndarray, positions_m: np.ndarray, inertial: Inertial | None) -> Walk | None:
        """The walk whose way best fits the positions at `times_s` (`walk_velocity` on them less what the
        accelerometer integrated); None where they give no walk's velocity."""
        t = np.asarray(times_s, dtype=float)
        if len(t) == 0:
            return None
        t0 = float(t.mean())
        gone = np.zeros((len(t), 3)) if inertial is None else np.array([
            cls(np.zeros(3), t0, inertial).displacement(x, t0) for x in t])
        v0 = walk_velocity(t, np.asarray(positions_m, dtype=float) - gone)
        return None if v0 is None else cls(v0, t0, inertial)


def _walk(cam: CameraModel, views: list, lum_map: LuminaireMap, loose, turns: dict,  # noqa: ANN001
          inertial: Inertial | None, raw: dict) -> tuple[dict, Walk | None]:
    """Each exposure's ML pose and the walk, refined in turn from the uncorrected poses `raw` (the rims corrected
    for both, and for `turns`); the walk None where the poses give no velocity (`walk_velocity`)."""
    poses = dict(raw)
    walk = None
    for _ in range(WALK_ITERATIONS):
        placed = [(t, poses[k].t_c_w) for k, t, _ in views if poses[k].ok]
        found = Walk.fitted(np.array([t for t, _ in placed]), np.array([c for _, c in placed]).reshape(-1, 3),
                            inertial)
        if found is None:
            break  # no walk, or the last one stands
        walk = found
        poses = {k: _refit(obs, cam, lum_map, poses[k], walk, t, loose, turns.get(k)) for k, t, obs in views}
    return poses, walk


def _refit(obs: Observations, cam: CameraModel, lum_map: LuminaireMap, pose, walk: Walk, t_s: float,  # noqa: ANN001
           loose, turn: tuple | None):  # noqa: ANN001
    """The ML pose on the rims corrected for the walk at `t_s` (and `turn`) about `pose` (twice: about the first
    corrected one too), or `pose` as it was where it is no fix."""
    if not pose.ok:
        return pose
    for _ in range(2):
        again = ml.solve(walk.corrected(obs, cam, lum_map, pose, t_s, turn), lum_map, loose)
        if not again.ok:
            break
        pose = again
    return pose


def _estimated_turns(cam: CameraModel, views: list, lum_map: LuminaireMap, poses: dict, walk: Walk,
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
    C_ref = np.mean([poses[k].t_c_w - walk.displacement(t, t_ref) for k, t in ok], axis=0)
    rims = []
    for k, t, obs in views:
        if not poses[k].ok:
            continue
        moved = walk_corrected(obs, cam, lum_map, poses[k].R_c_w, C_ref, walk.velocity(t),
                               offset_m=walk.displacement(t, t_ref), accel=walk.accel(t))
        for raw, lo in zip(obs.luminaires, moved.luminaires, strict=True):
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
