"""Camera files users bring: OpenCV calibration (YAML/XML), ROS camera_info YAML, and arclight's own camera file.

arclight camera file (`arclight.camera/1`, JSON or YAML) adds what calibration files lack:
    schema: arclight.camera/1
    base: s2                      # optional: a preset, or a calibration file (OpenCV or ROS), relative to this file
    image_width: 4160             # or camera_matrix / distortion_coefficients inline, as OpenCV names them
    shutter: {row_time_s: 10e-6,  # or readout_skew_s (first row's exposure start to the last row's, as
              exposure_s: 1e-5,   #    Android's SENSOR_ROLLING_SHUTTER_SKEW), readout: top-down | bottom-up,
              frame_interval_s: 0.0333}
    sensor: {bit_depth: 8, black_level_dn: 8, gain_dn_per_e: 0.04, full_well_e: 6000, read_noise_e: 3,
             blur_sigma_px: 0.6, vignetting: 0.0, bayer: none | RGGB | BGGR | GRBG | GBRG}
"""

from __future__ import annotations

import json
from dataclasses import fields, replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from arclight.camera.model import CameraModel, Sensor, Shutter
from arclight.camera.pinhole import Camera
from arclight.camera.presets import PRESETS, preset
from arclight.paths import special_file_problem

SCHEMA = "arclight.camera/1"


class CameraFileError(ValueError):
    """A camera file or preset cannot be used; the message names the file, the field and the way out."""


def load_camera(spec: str | Path) -> CameraModel:
    """A preset name (s1, s2, s3, s5) or a camera file (OpenCV, ROS camera_info or arclight) -> CameraModel."""
    if isinstance(spec, str) and spec.lower() in PRESETS:
        return preset(spec)
    path = Path(spec)
    if not path.exists():
        raise CameraFileError(f"{spec}: no such camera file or preset (presets: {', '.join(PRESETS)})")
    if path.is_dir():
        raise CameraFileError(f"{spec}: is a folder; give a camera file (YAML, XML or JSON) or a preset")
    problem = special_file_problem(path, "a camera file")
    if problem:  # a pipe would block the read, a device never end it
        raise CameraFileError(problem)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise CameraFileError(f"{spec}: not a text file (expected OpenCV/ROS YAML, XML or arclight JSON)") from None
    except OSError as e:
        raise CameraFileError(f"{spec}: cannot read: {e.strerror}") from None
    head = text.lstrip()[:200]
    if head.startswith("%YAML") or "<opencv_storage>" in head:
        return _from_opencv(path)
    data = _parse_mapping(path, text)
    if data.get("schema") == SCHEMA:
        return _from_arclight(path, data)
    if "camera_matrix" in data:
        return _from_calibration_dict(path, data)
    raise CameraFileError(f"{spec}: neither an OpenCV/ROS calibration (no camera_matrix) nor an {SCHEMA} file")


def _parse_mapping(path: Path, text: str) -> dict:
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as e:
        raise CameraFileError(f"{path}: not valid {'JSON' if path.suffix.lower() == '.json' else 'YAML'}: "
                              f"{str(e).splitlines()[0]}") from None
    if not isinstance(data, dict):
        raise CameraFileError(f"{path}: expected a mapping of camera fields at the top level")
    return data


def _from_opencv(path: Path) -> CameraModel:
    """An OpenCV `cv2.FileStorage` calibration (as calibrateCamera users save it); OpenCV's own errors on a
    malformed file (cv2.error, or a SystemError around one from a node read) become a CameraFileError."""
    try:
        return _read_opencv(path)
    except (cv2.error, SystemError) as exc:
        err = exc if isinstance(exc, cv2.error) else exc.__cause__ or exc.__context__
        why = f"{err.err}: {err.func}" if isinstance(err, cv2.error) else str(exc)
        raise CameraFileError(f"{path}: not a calibration OpenCV can read ({why}); save it again with "
                              "cv2.FileStorage or give an arclight camera file") from None


def _read_opencv(path: Path) -> CameraModel:
    """`_from_opencv` without the error mapping."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise CameraFileError(f"{path}: OpenCV cannot open it as a FileStorage file")
        K = fs.getNode("camera_matrix").mat()
        if K is None:
            K = fs.getNode("cameraMatrix").mat()
        D = fs.getNode("distortion_coefficients").mat()
        if D is None:
            D = fs.getNode("dist_coeffs").mat()
        d = {"camera_matrix": K, "distortion_coefficients": D,
             "image_width": fs.getNode("image_width").real(), "image_height": fs.getNode("image_height").real()}
    finally:
        fs.release()
    return _from_calibration_dict(path, d)


def _matrix(path: Path, name: str, v: object, shape: tuple[int, ...] | None) -> np.ndarray:
    """A matrix given as an array, a nested list or ROS/OpenCV `{rows, cols, data}`."""
    if isinstance(v, dict):
        v = v.get("data")
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise CameraFileError(f"{path}: {name}: expected numbers") from None
    if a.dtype == object or a.size == 0 or not np.all(np.isfinite(a)):
        raise CameraFileError(f"{path}: {name}: expected finite numbers")
    if shape is not None:
        if a.size != int(np.prod(shape)):
            raise CameraFileError(f"{path}: {name}: expected {int(np.prod(shape))} numbers, got {a.size}")
        a = a.reshape(shape)
    return a


def _from_calibration_dict(path: Path, d: dict) -> CameraModel:
    """camera_matrix, distortion_coefficients, image_width/height (OpenCV names, also ROS camera_info)."""
    if d.get("camera_matrix") is None:
        raise CameraFileError(f"{path}: camera_matrix is missing")
    K = _matrix(path, "camera_matrix", d["camera_matrix"], (3, 3))
    D = d.get("distortion_coefficients")
    dist = () if D is None else tuple(float(x) for x in _matrix(path, "distortion_coefficients", D, None).ravel())
    if len(dist) not in (0, 4, 5, 8):
        raise CameraFileError(f"{path}: distortion_coefficients: expected 4, 5 or 8 numbers, got {len(dist)}")
    w, h = d.get("image_width"), d.get("image_height")
    for name, v in (("image_width", w), ("image_height", h)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not v >= 1 or v != int(v):
            raise CameraFileError(f"{path}: {name}: expected a positive whole number of px")
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise CameraFileError(f"{path}: camera_matrix: fx and fy must be positive")
    cam = Camera(int(w), int(h), float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))
    return CameraModel(cam, dist, name=path.stem)


def _section(path: Path, cls: type, base: object, d: object, name: str) -> object:
    if d is None:
        return base
    if not isinstance(d, dict):
        raise CameraFileError(f"{path}: {name}: expected a mapping")
    known = {f.name for f in fields(cls)}
    extra = set(d) - known - ({"readout_skew_s"} if cls is Shutter else set())
    if extra:
        raise CameraFileError(f"{path}: {name}: unknown field(s) {', '.join(sorted(extra))}; "
                              f"known: {', '.join(sorted(known))}")
    try:
        return replace(base, **{k: v for k, v in d.items() if k in known})
    except (TypeError, ValueError) as e:
        raise CameraFileError(f"{path}: {name}: {e}") from None


def _from_arclight(path: Path, d: dict) -> CameraModel:
    base_spec = d.get("base")
    if base_spec is not None:
        if not isinstance(base_spec, str):
            raise CameraFileError(f"{path}: base: expected a preset name or a calibration file path")
        base_path = base_spec if base_spec.lower() in PRESETS else str(path.parent / base_spec)
        model = load_camera(base_path)
    elif "camera_matrix" in d:
        model = _from_calibration_dict(path, d)
    else:
        raise CameraFileError(f"{path}: give `base` (a preset or calibration file) or camera_matrix inline")
    if base_spec is not None and "camera_matrix" in d:
        model = replace(model, intrinsics=_from_calibration_dict(path, d).intrinsics,
                        distortion=_from_calibration_dict(path, d).distortion)
    shutter_d = d.get("shutter")
    if isinstance(shutter_d, dict) and "readout_skew_s" in shutter_d:
        skew = shutter_d["readout_skew_s"]
        if not isinstance(skew, (int, float)) or not skew > 0:
            raise CameraFileError(f"{path}: shutter.readout_skew_s: expected a positive number (s)")
        shutter_d = {**shutter_d, "row_time_s": skew / max(model.height_px - 1, 1)}
    shutter = _section(path, Shutter, model.shutter, shutter_d, "shutter")
    sensor = _section(path, Sensor, model.sensor, d.get("sensor"), "sensor")
    model = replace(model, shutter=shutter, sensor=sensor, name=str(d.get("name", path.stem)))
    return model.with_row_time(shutter.row_time_s)
