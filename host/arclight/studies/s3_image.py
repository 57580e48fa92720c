"""S3 at image level: the GOPA paper's cases rendered as colour captures (capture/landmark.py), decoded by the
colour receiver (receiver/image/colours.py), located by published GOPA and gopa-ml, beside the observation-level
S3 on the same poses (../shared/notes/benchmarks.md, S3).

Only the images, the camera and the map reach the receiver; the accelerometer reading (0.5 deg per axis) and, in
the 2-D case, the height below the landmark come from the observation-level sample as they would from a phone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from functools import partial

import cv2
import numpy as np

from arclight.camera import CameraModel, preset
from arclight.capture.landmark import SceneLandmark, render_landmarks
from arclight.capture.render import Exposure, Rendered
from arclight.positioning.map import LuminaireMap
from arclight.receiver.image.colours import add_landmarks, to_colour
from arclight.studies.metrics import summarise
from arclight.studies.runner import run_parallel
from arclight.studies.s3 import PAPER_MEAN_CM, S3Params, s3_sample, solve_sample


@dataclass(frozen=True)
class ImageCase:
    """One bench case: the S3 case, the sensor's Bayer pattern, the LED pitch (None: the hardware's) and the
    JPEG quality the capture is saved at (None: lossless)."""

    name: str
    case: str
    bayer: str = "none"
    pitch_m: float | None = None
    jpeg_quality: int | None = None

    def params(self) -> S3Params:
        """The S3 scene parameters of this case."""
        p = S3Params(case=self.case)
        return p if self.pitch_m is None else replace(p, pitch_m=self.pitch_m)

    def camera(self) -> CameraModel:
        """The S3 front camera, with this case's Bayer pattern."""
        cam = preset("s3")
        return cam if self.bayer == "none" else replace(cam, sensor=replace(cam.sensor, bayer=self.bayer))


CASES = tuple(ImageCase(c, c) for c in ("2d", "3d-level", "3d-azimuth", "3d-azimuth-tilt35")) + (
    ImageCase("3d-azimuth-tilt35-bayer", "3d-azimuth-tilt35", bayer="RGGB"),
    ImageCase("3d-azimuth-tilt35-jpeg90", "3d-azimuth-tilt35", jpeg_quality=90),
    ImageCase("3d-level-30mm", "3d-level", pitch_m=0.03),
)


def render_sample(seed: int, index: int, params: S3Params, cam: CameraModel,
                  scene_map: LuminaireMap | None = None) -> tuple:
    """(colour capture, observation-level obs, R_c_w, t_c_w, map, height below) of one S3 sample; the ceiling
    shows `scene_map`'s landmarks when given (codes other than the map's, for the tests of wrong codes)."""
    obs, R, t, lum_map, dz = s3_sample(seed, index, params)
    lms = tuple(SceneLandmark(g) for g in (scene_map or lum_map).luminaires.values())
    r = render_landmarks(cam, lms, R, t, Exposure(0.0, cam.shutter.exposure_s), np.random.default_rng([seed, index]))
    return r, obs, R, t, lum_map, dz


def jpeg_roundtrip(image: np.ndarray, quality: int) -> np.ndarray:
    """The capture as a phone saves it (OpenCV's JPEG, 4:2:0 chroma) and reads it back."""
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise OSError("OpenCV could not encode the JPEG")
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


def wrong_ids(points: dict[str, dict[str, np.ndarray]], r: Rendered, tolerance_px: float = 2.0) -> list[str]:
    """Identified landmarks that are not where the decoded LEDs are: not in view, or a point off its LED."""
    truth = {d["id"]: d["points_px"] for d in r.truth}
    return sorted(lid for lid, pts in points.items()
                  if not truth.get(lid) or any(k not in truth[lid] or np.linalg.norm(p - truth[lid][k]) > tolerance_px
                                               for k, p in pts.items()))


def led_errors(points: dict[str, dict[str, np.ndarray]], r: Rendered) -> list[float]:
    """Decoded LED points against the renderer's truth (px), for the identified landmarks."""
    truth = {d["id"]: d["points_px"] for d in r.truth}
    return [float(np.linalg.norm(p - truth[lid][k])) for lid, pts in points.items() for k, p in pts.items()
            if k in truth.get(lid, {})]


def evaluate(index: int, seed: int, case: ImageCase) -> dict:
    """One sample: decode the capture, then both algorithms on the decoded and on the observation-level obs."""
    params, cam = case.params(), case.camera()
    t0 = time.perf_counter()
    r, obs, R, t, lum_map, dz = render_sample(seed, index, params, cam)
    pixels = r.image if case.jpeg_quality is None else jpeg_roundtrip(r.image, case.jpeg_quality)
    t1 = time.perf_counter()
    obs_img, _ = add_landmarks(replace(obs, luminaires=()), to_colour(pixels, cam, cam.sensor.max_dn), cam, lum_map)
    t2 = time.perf_counter()
    wanted = obs.luminaires[0].id
    got = {lo.id: lo.points_px for lo in obs_img.luminaires}
    out = {"render_ms": 1e3 * (t1 - t0), "decode_ms": 1e3 * (t2 - t1), "identified": wanted in got,
           "wrong_ids": wrong_ids(got, r),
           "led_err_px": led_errors(got, r), "observation": solve_sample(obs, R, t, lum_map, dz, params)}
    out["image"] = solve_sample(obs_img, R, t, lum_map, dz, params) if got else {}
    return out


def _summary(rows: list[dict], level: str, alg: str) -> dict:
    res = [r[level].get(alg) for r in rows]
    e = [x[0] for x in res if x is not None and x[0] is not None]
    p = [x[1] for x in res if x is not None and x[0] is not None]
    ms = [x[2] for x in res if x is not None]
    return summarise(e, p, ms, len(res) - len(e))


def run_study(samples: int, seed: int, jobs: int | None, progress: bool,
              cases: tuple[ImageCase, ...] = CASES) -> dict:
    """Every case: image- and observation-level summaries of both algorithms, decode rate, LED point errors."""
    results = {}
    for case in cases:
        t0 = time.perf_counter()
        rows = run_parallel(partial(evaluate, seed=seed, case=case), range(samples), jobs, desc=case.name,
                            progress=progress)
        err = np.concatenate([r["led_err_px"] for r in rows]) if rows else np.zeros(0)
        entry = {"case": case.case, "bayer": case.bayer, "pitch_m": case.params().pitch_m, "jpeg": case.jpeg_quality,
                 "paper_hardware_mean_cm": PAPER_MEAN_CM[case.case],
                 "identified_share": float(np.mean([r["identified"] for r in rows])),
                 "wrong_ids": int(sum(len(r["wrong_ids"]) for r in rows)),
                 "led_err_px": {"mean": float(err.mean()), "p95": float(np.percentile(err, 95)),
                                "max": float(err.max())} if len(err) else None,
                 "render_ms_median": float(np.median([r["render_ms"] for r in rows])),
                 "decode_ms_median": float(np.median([r["decode_ms"] for r in rows])),
                 "wall_s": time.perf_counter() - t0}
        for level in ("image", "observation"):
            for alg in ("gopa", "gopa-ml"):
                entry[f"{level}:{alg}"] = _summary(rows, level, alg)
        results[case.name] = entry
    return results
