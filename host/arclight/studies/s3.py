"""S3: the GOPA paper's cases (its Table II) at observation level: LED centroids with 0.5 px noise and an
accelerometer with 0.5 deg per axis (../shared/notes/benchmarks.md, S3).

Published GOPA gets the accelerometer only in the tilted case (the paper's level cases assume zero tilt);
arclight's gopa-ml always gets the accelerometer. Both get the true height in the 2-D case."""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from arclight.camera.presets import S3_CAMERA  # the one definition of the S3 camera
from arclight.capture.landmark import landmark_leds
from arclight.geometry.rotations import pose_error, rot_x, rot_y, rot_z
from arclight.positioning import gopa
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.studies.metrics import summarise
from arclight.studies.runner import run_parallel

CASES = ("2d", "3d-level", "3d-azimuth", "3d-azimuth-tilt35")
PAPER_MEAN_CM = {"2d": 0.54, "3d-level": 1.24, "3d-azimuth": 1.85, "3d-azimuth-tilt35": 6.02}


@dataclass(frozen=True)
class S3Params:
    """S3 scene parameters (defaults = the benchmark)."""

    case: str = "3d-azimuth-tilt35"
    led_sigma_px: float = 0.5
    acc_sigma_deg: float = 0.5
    max_tilt_deg: float = 35.0
    margin_px: float = 2.0
    pitch_m: float = field(default_factory=lambda: landmark_leds().pitch_m)  # hardware/luminaire.json


def s3_sample(seed: int, index: int, params: S3Params = S3Params()) -> tuple:
    """(observations, R_c_w, t_c_w, map, known height below the landmark)."""
    rng = np.random.default_rng([seed, index])
    lum_map = gopa.s3_map(params.pitch_m)
    lums = list(lum_map.luminaires.values())
    for _ in range(10_000):
        lum = lums[rng.integers(len(lums))]
        if params.case == "2d":
            dz = 2.2
            off = rng.uniform([-0.6, -0.4], [0.6, 0.4])
        else:
            dz = rng.uniform(1.1, 2.2)
            r, a = np.sqrt(rng.uniform()) * 1.0, rng.uniform(0, 2 * np.pi)
            off = r * np.array([np.cos(a), np.sin(a)])
        t = lum.centre_m - np.array([off[0], off[1], dz])
        psi = rng.uniform(0, 2 * np.pi) if "azimuth" in params.case else 0.0
        R = rot_z(psi)
        if "tilt" in params.case:
            tilt = np.deg2rad(rng.uniform(0, params.max_tilt_deg))
            ax = rng.uniform(0, 2 * np.pi)
            R = R @ rot_x(tilt * np.cos(ax)) @ rot_y(tilt * np.sin(ax))
        pts = lum.extra_points_m
        P = (np.array(list(pts.values())) - t) @ R
        if np.any(P[:, 2] <= 0):
            continue
        uv = S3_CAMERA.project_camera(P)
        if S3_CAMERA.inside(uv, params.margin_px).all():
            break
    else:
        raise RuntimeError("no S3 pose with the landmark in view")
    noisy = uv + rng.normal(0, params.led_sigma_px, uv.shape)
    e = np.deg2rad(params.acc_sigma_deg) * rng.normal(0, 1, 2)
    acc = 9.8 * (rot_x(e[0]) @ rot_y(e[1]) @ (R.T @ np.array([0, 0, 1.0])))
    lo = LuminaireObservation(lum.id, np.zeros((0, 2)), dict(zip(pts, noisy, strict=True)), None)
    obs = Observations(S3_CAMERA, (lo,), max(params.led_sigma_px, 1e-3), acc, None)
    return obs, R, t, lum_map, dz


def evaluate(index: int, seed: int, params: S3Params) -> dict:
    """Published GOPA and gopa-ml on one S3 sample."""
    obs, R, t, lum_map, dz = s3_sample(seed, index, params)
    return solve_sample(obs, R, t, lum_map, dz, params)


def solve_sample(obs: Observations, R: np.ndarray, t: np.ndarray, lum_map: LuminaireMap, dz: float,
                 params: S3Params) -> dict:
    """Published GOPA and gopa-ml on one S3 sample's observations: (error m, E_pos, ms, reason) each."""
    out = {}
    pub_obs = obs if "tilt" in params.case else replace(obs, accelerometer_mps2=None)
    known = dz if params.case == "2d" else None
    for name, fn in (
        ("gopa", partial(gopa.solve, known_z_m=known)),
        ("gopa-ml", partial(gopa.solve_ml, known_z_m=known)),
    ):
        o = pub_obs if name == "gopa" else obs
        t0 = time.perf_counter()
        fix = fn(o, lum_map)
        ms = 1e3 * (time.perf_counter() - t0)
        if fix.ok:
            out[name] = (float(np.linalg.norm(fix.t_c_w - t)), pose_error(R, fix.R_c_w), ms, "")
        else:
            out[name] = (None, None, ms, fix.reason)
    return out


def run_study(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """Every S3 case: published GOPA and gopa-ml summaries, with the paper's hardware mean."""
    results = {}
    for case in CASES:
        rows = run_parallel(
            partial(evaluate, seed=seed, params=S3Params(case=case)), range(samples), jobs, desc=case, progress=progress
        )
        for alg in ("gopa", "gopa-ml"):
            e = [r[alg][0] for r in rows if r[alg][0] is not None]
            p = [r[alg][1] for r in rows if r[alg][0] is not None]
            ms = [r[alg][2] for r in rows]
            res = summarise(e, p, ms, sum(r[alg][0] is None for r in rows))
            res["paper_hardware_mean_cm"] = PAPER_MEAN_CM[case]
            results[f"{case}:{alg}"] = res
    return results
