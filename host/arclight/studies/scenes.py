"""Scene generators from a seed: the V-PA paper's S1 room (and its variants) at contour level.

See ../shared/notes/benchmarks.md, S1. Every sample is drawn from `np.random.default_rng([seed, index])`,
so results do not depend on how samples are split over processes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from arclight.camera import S1_CAMERA, Camera
from arclight.positioning.map import LuminaireMap, s1_map
from arclight.positioning.observations import LuminaireObservation, Observations

ARC_MODES = ("full", "semicircle", "superior", "circle+semicircle")


@dataclass(frozen=True)
class S1Params:
    """One parameters object for the S1 scene (defaults = the benchmark)."""

    radius_m: float = 0.15
    sigma_px: float = 2.0  # per image
    n_images: int = 20  # averaged: effective sigma = sigma_px / sqrt(n_images)
    n_rim: int = 100  # rim points per luminaire, uniform in angle
    arcs: str = "full"  # full | semicircle | superior | circle+semicircle
    margin_px: float = 2.0
    partial: bool = True  # also report luminaires only partly inside the image (their in-image arc)
    min_partial_points: int = 10
    max_tilt_deg: float = 45.0

    def __post_init__(self) -> None:
        """A misspelt arc mode would silently give full contours: refuse it."""
        if self.arcs not in ARC_MODES:
            raise ValueError(f"unknown arc mode {self.arcs!r}; one of {', '.join(ARC_MODES)}")

    @property
    def sigma_eff_px(self) -> float:
        """Per-point noise after averaging the images (px)."""
        return self.sigma_px / np.sqrt(self.n_images)


@dataclass(frozen=True)
class Sample:
    """One simulated capture with its ground truth."""

    obs: Observations
    R_c_w: np.ndarray
    t_c_w: np.ndarray
    lum_map: LuminaireMap
    index: int


def random_pose(
    rng: np.random.Generator, max_tilt_deg: float = 45.0, lo: tuple = (0, 0, 0.5), hi: tuple = (8, 6, 2.0)
) -> tuple[np.ndarray, np.ndarray]:
    """Position uniform in the box; optical axis uniform on the cap within max_tilt of +z; roll uniform."""
    t = rng.uniform(lo, hi)
    cos_a = rng.uniform(np.cos(np.deg2rad(max_tilt_deg)), 1.0)
    sin_a = np.sqrt(1 - cos_a**2)
    beta, gamma = rng.uniform(0, 2 * np.pi, 2)
    z = np.array([sin_a * np.cos(beta), sin_a * np.sin(beta), cos_a])
    a = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
    a /= np.linalg.norm(a)
    b = np.cross(z, a)
    x = np.cos(gamma) * a + np.sin(gamma) * b
    y = np.cross(z, x)
    return np.stack([x, y, z], 1), t


def _project(cam: Camera, P_w: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    P_c = cam.world_to_camera(P_w, R, t)
    front = P_c[..., 2] > 1e-6
    uv = np.full(P_c.shape[:-1] + (2,), np.nan)
    uv[front] = cam.project_camera(P_c[front])
    return uv, front


def s1_sample(
    seed: int,
    index: int,
    params: S1Params = S1Params(),
    camera: Camera = S1_CAMERA,
    max_tries: int = 10_000,
    lum_map: LuminaireMap | None = None,
    min_full: int = 2,
) -> Sample:
    """Draw one S1 capture: resample the pose until at least `min_full` luminaires (of the S1 room, or of
    `lum_map`) lie wholly in the image."""
    rng = np.random.default_rng([seed, index])
    lum_map = s1_map(params.radius_m) if lum_map is None else lum_map
    for _ in range(max_tries):
        R, t = random_pose(rng, params.max_tilt_deg)
        full, part = _in_view(rng, camera, lum_map, R, t, params)
        if len(full) >= min_full:
            break
    else:
        raise RuntimeError(f"no S1 pose with {min_full} luminaires in view found")
    return _captured(seed, index, rng, camera, lum_map, R, t, full, part, params)


def s1_sample_at(
    seed: int, index: int, R_c_w: np.ndarray, t_c_w: np.ndarray, params: S1Params = S1Params(),
    camera: Camera = S1_CAMERA, lum_map: LuminaireMap | None = None,
) -> Sample:
    """One S1 capture from a given pose (a planned survey's), drawn as `s1_sample` draws its own: whatever
    is in view, however little (the audit skips a pose with fewer than two luminaires)."""
    rng = np.random.default_rng([seed, index])
    lum_map = s1_map(params.radius_m) if lum_map is None else lum_map
    R, t = np.asarray(R_c_w, dtype=float), np.asarray(t_c_w, dtype=float)
    full, part = _in_view(rng, camera, lum_map, R, t, params)
    return _captured(seed, index, rng, camera, lum_map, R, t, full, part, params)


def _in_view(rng: np.random.Generator, camera: Camera, lum_map: LuminaireMap, R: np.ndarray, t: np.ndarray,
             params: S1Params) -> tuple[list, list]:
    """The luminaires wholly in the image (with the margin) and those partly in it, each with its rim angles
    (a random phase each) and their image points."""
    full, part = [], []
    for lum in lum_map.luminaires.values():
        phase = rng.uniform(0, 2 * np.pi)
        ang = phase + 2 * np.pi * np.arange(params.n_rim) / params.n_rim
        uv, front = _project(camera, lum.rim(ang), R, t)
        if not front.all() and not front.any():
            continue
        inside = front & camera.inside(np.nan_to_num(uv, nan=-1e9), params.margin_px)
        if inside.all():
            full.append((lum, ang, uv))
        elif params.partial and inside.sum() >= params.min_partial_points and front.all():
            part.append((lum, ang[inside], uv[inside]))
    return full, part


def _captured(seed: int, index: int, rng: np.random.Generator, camera: Camera, lum_map: LuminaireMap,
              R: np.ndarray, t: np.ndarray, full: list, part: list, params: S1Params) -> Sample:
    """The capture's observations (arcs cut as params.arcs asks, named points of whole outlines) with its
    noise."""
    sig = params.sigma_eff_px
    lobs = []
    for k, (lum, ang, uv) in enumerate(full):
        mode = params.arcs
        if mode == "circle+semicircle":
            mode = "full" if k == 0 else "semicircle"
        keep = np.ones(len(ang), bool)
        if mode in ("semicircle", "superior"):
            span = np.pi if mode == "semicircle" else 4 * np.pi / 3
            start = rng.uniform(0, 2 * np.pi)
            keep = np.mod(ang - start, 2 * np.pi) < span
        pts = {}
        if mode == "full":
            for name, P in lum.points().items():
                if name in ("G", "M", "N", "P", "Q"):
                    puv, _ = _project(camera, P[None], R, t)
                    pts[name] = puv[0]
        contour = uv[keep]
        lobs.append(LuminaireObservation(lum.id, contour, pts, complete=(mode == "full")))
    for lum, _ang, uv in part:
        lobs.append(LuminaireObservation(lum.id, uv, {}, complete=False))
    obs = Observations(camera, tuple(lobs), pixel_sigma_px=float(sig) if sig > 0 else 1e-3)
    clean = Sample(obs, R, t, lum_map, index)
    return add_noise(clean, np.random.default_rng([seed, index, 1]), sig) if sig > 0 else clean


def add_noise(sample: Sample, rng: np.random.Generator, sigma_px: float) -> Sample:
    """The same capture with independent Gaussian noise (px) on every contour and named point."""
    lobs = []
    for lo in sample.obs.luminaires:
        pts = {k: v + rng.normal(0, sigma_px, 2) for k, v in lo.points_px.items()}
        contour = lo.contour_px + rng.normal(0, sigma_px, lo.contour_px.shape)
        lobs.append(replace(lo, contour_px=contour, points_px=pts))
    obs = replace(sample.obs, luminaires=tuple(lobs), pixel_sigma_px=float(max(sigma_px, 1e-3)))
    return replace(sample, obs=obs)


def with_orientation_prior(
    sample: Sample, rng: np.random.Generator, tilt_err_deg: float = 1.5, yaw_err_deg: float = 15.0
) -> Sample:
    """Attach the V-PA paper IMU model: pitch/roll error U[0, 1.5 deg], azimuth U[0, 15 deg], random sign."""
    from arclight.geometry.rotations import rot_x, rot_y, rot_z

    e = rng.uniform(0, 1, 3) * np.deg2rad([tilt_err_deg, tilt_err_deg, yaw_err_deg]) * rng.choice([-1, 1], 3)
    R_err = rot_z(e[2]) @ rot_y(e[1]) @ rot_x(e[0])  # world-frame error: yaw about world z
    return replace(sample, obs=replace(sample.obs, orientation_prior=R_err @ sample.R_c_w))
