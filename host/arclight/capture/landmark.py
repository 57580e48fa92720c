"""GOPA landmarks in colour: M x N grids of WS2812-type RGB LEDs on the ceiling, rendered as the colour capture a
phone's front camera takes (SPEC §5.4; the GOPA paper's Section V).

Each LED is a small uniform disc in the landmark's plane (`hardware/luminaire.json` `landmark`: pitch, emitter
size, each colour's camera response), supersampled through the exact perspective and lens model, blurred by the
optics, with shot and read noise per colour channel, saturation and quantisation. A sensor without a Bayer
pattern gives a 3-channel image (BGR, OpenCV's order, as if demosaiced perfectly); a Bayer sensor gives its raw
mosaic, which the receiver demosaics. The LEDs are lit statically (the WS2812's own PWM is not modelled: at full
brightness it is steady), so the rolling shutter plays no part here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from arclight.camera.model import CameraModel
from arclight.capture.render import Exposure, Rendered, plane_homography
from arclight.capture.shape import ShapeError
from arclight.paths import repo_root
from arclight.positioning.map import Luminaire

CHANNELS = "RGB"  # camera channel order of the electron planes; files are BGR (OpenCV)
SUPERSAMPLE = 8  # sub-pixel samples per axis: an LED is one or two pixels across


@dataclass(frozen=True)
class LandmarkLeds:
    """The landmark's LED data from hardware/luminaire.json: grid pitch, emitter size, camera response."""

    pitch_m: float
    emitter_diameter_m: float
    camera_rgb: dict[str, tuple[float, float, float]]  # LED colour -> sensor (R, G, B) response
    default_grid: tuple[int, int]


@lru_cache(maxsize=2)
def landmark_leds(path: Path | None = None) -> LandmarkLeds:
    """The `landmark` entry of hardware/luminaire.json (the one place the LED pitch is given)."""
    p = path or repo_root() / "hardware" / "luminaire.json"
    try:
        d = json.loads(p.read_text())["landmark"]
        rgb = {c: tuple(float(x) for x in d["camera_rgb"][c]) for c in CHANNELS}
        m, n = (int(x) for x in str(d["default_grid"]).lower().split("x"))
        leds = LandmarkLeds(float(d["pitch_m"]), float(d["emitter_diameter_m"]), rgb, (m, n))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ShapeError(f"{p}: cannot read the landmark entry ({e})") from None
    except (KeyError, TypeError, ValueError) as e:
        raise ShapeError(f"{p}: landmark entry malformed ({e}); see protocol/SPEC.md §5.4") from None
    if not (leds.pitch_m > 0 and 0 < leds.emitter_diameter_m < leds.pitch_m) or any(len(v) != 3 for v in rgb.values()):
        raise ShapeError(f"{p}: landmark: need pitch_m > emitter_diameter_m > 0 and three responses per colour")
    return leds


@dataclass(frozen=True)
class SceneLandmark:
    """A landmark in the scene: its map entry (code and LED points `r{row}c{col}`) and its brightness."""

    geometry: Luminaire
    radiance_e_per_s: float = 1.5e7  # emitter at full brightness, red LED in the red channel (e-/px/s, ISO 1):
    # at the S3 camera's 1 ms a red LED 2.2 m away peaks near half the full well, at 1.1 m it saturates
    dim: float = 1.0  # brightness share (the controller's `dim`)


def led_colours(lum: Luminaire) -> dict[str, str]:
    """LED name `r{row}c{col}` -> its colour letter, from the map's code (row-major, header row first)."""
    if lum.code is None:
        raise ValueError(f"landmark {lum.id}: the map gives no colour code")
    names = sorted((k for k in lum.extra_points_m if k.startswith("r") and "c" in k),
                   key=lambda k: tuple(int(x) for x in k[1:].split("c")))
    if len(names) != len(lum.code):
        raise ValueError(f"landmark {lum.id}: {len(names)} LED points but a code of {len(lum.code)} letters")
    return dict(zip(names, lum.code, strict=True))


def _led_coverage(cam: CameraModel, H_inv: np.ndarray, ab: np.ndarray, r_ab: float,
                  box: tuple[int, int, int, int]) -> np.ndarray:
    """Share of each box pixel covered by the emitter disc at plane point `ab` (radius r_ab, plane units)."""
    x0, y0, x1, y1 = box
    off = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    xs = (np.arange(x0, x1)[:, None] + off).ravel()
    ys = (np.arange(y0, y1)[:, None] + off).ravel()
    X, Y = np.meshgrid(xs, ys)
    uv = np.stack([X.ravel(), Y.ravel()], 1)
    if cam.has_distortion:
        uv = cam.undistort(uv)
    p = np.concatenate([uv, np.ones((len(uv), 1))], 1) @ H_inv.T
    a, b = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    inside = ((a - ab[0]) ** 2 + (b - ab[1]) ** 2 <= r_ab**2).astype(np.float32)
    return inside.reshape(y1 - y0, SUPERSAMPLE, x1 - x0, SUPERSAMPLE).mean(axis=(1, 3))


def landmark_electrons(cam: CameraModel, lm: SceneLandmark, R_c_w: np.ndarray, t_c_w: np.ndarray,
                       exposure_s: float, planes: np.ndarray, leds: LandmarkLeds) -> dict:
    """Add one landmark's LED electrons (ISO 1) into `planes` (3, H, W: R, G, B); returns its ground truth."""
    g = lm.geometry
    colours = led_colours(g)
    u, v, n = g.axes
    H_inv = np.linalg.inv(plane_homography(cam, g, R_c_w, t_c_w))
    r_ab = 0.5 * leds.emitter_diameter_m / g.radius_m
    sig = cam.sensor.blur_sigma_px
    truth: dict[str, list[float]] = {}
    for name, colour in colours.items():
        P = g.extra_points_m[name]
        P_c = cam.intrinsics.world_to_camera(P[None], R_c_w, t_c_w)[0]
        if P_c[2] <= 1e-3 or (P - t_c_w) @ n >= 0:  # behind the camera, or seen from the unlit side
            continue
        uv = cam.distort(cam.intrinsics.project_camera(P_c[None]))[0]
        half = int(np.ceil(cam.intrinsics.fx_px * r_ab * g.radius_m / P_c[2] + 4 * sig + 2))
        x0, y0 = int(np.floor(uv[0])) - half, int(np.floor(uv[1])) - half
        box = (max(x0, 0), max(y0, 0), min(x0 + 2 * half + 2, cam.width_px), min(y0 + 2 * half + 2, cam.height_px))
        if box[2] <= box[0] or box[3] <= box[1]:
            continue
        d = P - g.centre_m
        cov = _led_coverage(cam, H_inv, np.array([d @ u, d @ v]) / g.radius_m, r_ab, box)
        if sig > 0:
            cov = cv2.GaussianBlur(cov, (0, 0), sig, borderType=cv2.BORDER_CONSTANT)
        e = np.float32(lm.radiance_e_per_s * lm.dim * exposure_s) * cov
        for k, w in enumerate(leds.camera_rgb[colour]):
            planes[k, box[1]:box[3], box[0]:box[2]] += np.float32(w) * e
        if cam.intrinsics.inside(uv):
            truth[name] = [float(uv[0]), float(uv[1])]
    return {"id": g.id, "code": g.code, "leds_in_view": len(truth), "whole": len(truth) == len(colours),
            "points_px": truth}


def mosaic(planes: np.ndarray, pattern: str) -> np.ndarray:
    """(3, H, W) R, G, B planes -> (H, W) raw Bayer mosaic; `pattern` names the 2 x 2 cell row by row."""
    raw = np.empty(planes.shape[1:], dtype=planes.dtype)
    for k, ch in enumerate(pattern):
        dy, dx = divmod(k, 2)
        raw[dy::2, dx::2] = planes[CHANNELS.index(ch), dy::2, dx::2]
    return raw


def render_landmarks(cam: CameraModel, landmarks: tuple[SceneLandmark, ...], R_c_w: np.ndarray, t_c_w: np.ndarray,
                     exposure: Exposure, rng: np.random.Generator, ambient_e_per_s: float = 2.0e5,
                     base: Rendered | None = None, leds: LandmarkLeds | None = None) -> Rendered:
    """One colour capture of the landmarks: BGR (H, W, 3), or the raw mosaic (H, W) for a Bayer sensor.

    `base`, a grey capture of the same camera and exposure from `capture.render.render` (the white luminaires
    of the scene, its ambient light and noise), is the white light under the landmarks in every channel; the
    landmarks add their own electrons and shot noise. Without it the background is `ambient_e_per_s`."""
    leds = leds or landmark_leds()
    sen = cam.sensor
    H, W = cam.height_px, cam.width_px
    bg = 0.0 if base is not None else ambient_e_per_s * exposure.exposure_s
    planes = np.full((3, H, W), np.float32(bg))
    truth = [landmark_electrons(cam, lm, R_c_w, t_c_w, exposure.exposure_s, planes, leds) for lm in landmarks]
    planes *= np.float32(exposure.iso_gain)
    np.minimum(planes, np.float32(sen.full_well_e), out=planes)
    read = 0.0 if base is not None else sen.read_noise_e**2  # a base capture carries the read noise already
    planes += rng.standard_normal(planes.shape, dtype=np.float32) * np.sqrt(planes + np.float32(read))
    dn = planes * np.float32(sen.gain_dn_per_e)
    dn += np.float32(sen.black_level_dn) if base is None else base.image.astype(np.float32)[None]
    np.clip(dn, 0, sen.max_dn, out=dn)
    dtype = np.uint8 if sen.bit_depth == 8 else np.uint16
    if sen.bayer != "none":
        img = np.rint(mosaic(dn, sen.bayer)).astype(dtype)
    else:
        img = np.rint(dn[::-1].transpose(1, 2, 0)).astype(dtype)  # R, G, B planes -> BGR pixels
    return Rendered(img, exposure, (base.truth if base is not None else []) + truth)
