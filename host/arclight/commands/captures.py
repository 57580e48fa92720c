"""Argument helpers shared by the commands that read images: `--camera`, images with their sidecars, maps."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from arclight.cli import CliError, refuse_special_file
from arclight.receiver.image.load import IMAGE_MAGIC, is_heif


def add_camera_argument(parser: argparse.ArgumentParser, default: str | None = "s2") -> None:
    """`--camera FILE|PRESET` (OpenCV or ROS calibration, arclight camera file, or s1/s2/s3/s5)."""
    parser.add_argument("--camera", default=default,
                        help="camera: a preset (s1, s2, s3, s5) or a file: OpenCV calibration YAML/XML, ROS "
                        f"camera_info YAML, or an arclight.camera/1 file (default {default})")


def schedule_arg(text: str) -> tuple[int, int, int, str]:
    """`--schedule BURST,CHUNK[,RATE[,RECORD]]`, each within the console's own range (SPEC §6.4)."""
    from arclight.protocol.settings import INT_RANGES, RECORDS, Settings

    parts = text.split(",")
    record = parts.pop().strip().lower() if len(parts) == 4 else Settings().record
    try:
        vals = [int(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) == 2:
        vals.append(Settings().rate)
    keys = ("burst", "chunk", "rate")
    if (len(vals) != 3 or record not in RECORDS
            or not all(INT_RANGES[k][0] <= v <= INT_RANGES[k][1] for k, v in zip(keys, vals, strict=True))):
        ranges = ", ".join(f"{k} {INT_RANGES[k][0]}..{INT_RANGES[k][1]}" for k in keys)
        raise argparse.ArgumentTypeError(f"--schedule {text!r}: expected BURST,CHUNK[,RATE[,RECORD]] as the "
                                         f"luminaires are provisioned ({ranges} chips/s, record "
                                         f"{' or '.join(RECORDS)}; SPEC §6.4)")
    return vals[0], vals[1], vals[2], record


def add_receiver_arguments(parser: argparse.ArgumentParser) -> None:
    """`--camera` and `--schedule`: what the image receiver needs besides the images."""
    add_camera_argument(parser)
    parser.add_argument("--schedule", type=schedule_arg, default=None, metavar="BURST,CHUNK[,RATE[,RECORD]]",
                        help="the luminaires' schedule settings as provisioned: captures are placed on the schedule "
                        "cycle by their times, and with burst >= 9 (SPEC §3.4 long bursts) cut beacons are completed; "
                        "with --map too, a luminaire is named from any stretch of its light (SPEC §3.5)")


def load_camera_arg(spec: str):  # noqa: ANN201  (CameraModel; imported lazily for a fast --help)
    """The camera named on the command line, or a CliError saying what is wrong with it."""
    from arclight.camera import CameraFileError, load_camera

    refuse_special_file(spec, "a camera file")
    try:
        return load_camera(spec)
    except (CameraFileError, KeyError) as exc:
        raise CliError(str(exc).strip("'\"")) from None
    except RecursionError:  # the YAML/JSON parsers recurse per nesting level
        raise CliError(f"{spec}: nested too deeply to be a camera file (OpenCV/ROS YAML, XML or arclight JSON)"
                       ) from None


def is_image(path: Path) -> bool:
    """True when the file starts like an image (PNG, JPEG, TIFF, BMP)."""
    if not path.is_file():  # a folder, or a pipe that would wait for a writer
        return False
    try:
        with path.open("rb") as f:
            head = f.read(12)
        return head.startswith(IMAGE_MAGIC) or is_heif(head)  # what `receiver.image.load` reads, or names
    except OSError:
        return False


def _sidecar(path: Path) -> dict:
    side = path.with_suffix(".json")
    if not side.is_file():
        return {}
    try:
        d = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        raise CliError(f"{side}: the capture sidecar is not valid JSON; fix it or remove it") from None
    if not isinstance(d, dict):
        raise CliError(f"{side}: the capture sidecar must be a JSON object")
    for k in ("exposure_s", "t0_s"):
        if k in d and (not isinstance(d[k], (int, float)) or isinstance(d[k], bool)):
            raise CliError(f"{side}: {k} must be a number (s)")
    if "accelerometer_mps2" in d:
        d["accelerometer_mps2"] = _accelerometer(d["accelerometer_mps2"], f"{side}: accelerometer_mps2")
    if "gyro_radps" in d:
        d["gyro_radps"] = _gyro(d["gyro_radps"], f"{side}: gyro_radps")
    if "gyro_samples" in d:
        d["gyro_samples"] = _gyro_samples(d["gyro_samples"], f"{side}: gyro_samples")
    if "linear_accel_samples" in d:
        d["linear_accel_samples"] = _accel_samples(d["linear_accel_samples"], f"{side}: linear_accel_samples")
    return d


def _floats_of(value: object) -> np.ndarray:
    """A sidecar field's numbers as an array; an empty one when they are not numbers (refused by the caller)."""
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        return np.zeros(0)


def _gyro_samples(value: object, where: str) -> np.ndarray:
    """A gyroscope's samples over the capture: [[t_s, wx, wy, wz], ...], times on the t0_s clock, increasing."""
    from arclight.receiver.image.motion import MAX_GYRO_RADPS

    a = _floats_of(value)
    ok = (a.ndim == 2 and a.shape[1] == 4 and len(a) >= 2 and np.all(np.isfinite(a)) and np.all(np.diff(a[:, 0]) > 0)
          and np.all(np.linalg.norm(a[:, 1:], axis=1) <= MAX_GYRO_RADPS))
    if not ok:
        raise CliError(f"{where}: expected [[t_s, wx, wy, wz], ...]: two or more samples, times increasing on the "
                       f"t0_s clock, rates in rad/s in the camera frame (at most {MAX_GYRO_RADPS:g})")
    return a


MAX_LINEAR_ACCEL_MPS2 = 160.0  # a phone accelerometer's range is about 16 g


def _accel_samples(value: object, where: str) -> np.ndarray:
    """A walking phone's linear acceleration over its frame: [[t_s, ax, ay, az], ...], times on the t0_s clock,
    increasing."""
    a = _floats_of(value)
    ok = (a.ndim == 2 and a.shape[1] == 4 and len(a) >= 2 and np.all(np.isfinite(a)) and np.all(np.diff(a[:, 0]) > 0)
          and np.all(np.linalg.norm(a[:, 1:], axis=1) <= MAX_LINEAR_ACCEL_MPS2))
    if not ok:
        raise CliError(f"{where}: expected [[t_s, ax, ay, az], ...]: two or more samples, times increasing on the "
                       "t0_s clock, the linear acceleration (gravity removed) in m/s^2 in the camera frame (at most "
                       f"{MAX_LINEAR_ACCEL_MPS2:g})")
    return a


def _gyro(value: object, where: str) -> np.ndarray:
    """A phone's turn rate during the capture in the camera frame, [wx, wy, wz] rad/s."""
    from arclight.receiver.image.motion import MAX_GYRO_RADPS

    w = _floats_of(value)
    if w.shape != (3,) or not np.all(np.isfinite(w)) or np.linalg.norm(w) > MAX_GYRO_RADPS:
        raise CliError(f"{where}: expected [wx, wy, wz] in rad/s in the camera frame (a gyroscope's reading during "
                       f"the capture, at most {MAX_GYRO_RADPS:g} rad/s)")
    return w


def _accelerometer(value: object, where: str) -> np.ndarray:
    """A phone's specific force in the camera frame, [ax, ay, az] m/s^2 (about 9.8 long at rest)."""
    a = _floats_of(value)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not 1.0 < np.linalg.norm(a) < 30.0:
        raise CliError(f"{where}: expected [ax, ay, az] in m/s^2 in the camera frame (about 9.8 long at rest)")
    return a


def accelerometer_arg(text: str) -> np.ndarray:
    """`--accelerometer AX,AY,AZ`."""
    try:
        values: object = [float(x) for x in text.split(",")]
    except ValueError:
        values = None  # refused below in the same words
    try:
        return _accelerometer(values, "--accelerometer")
    except CliError as exc:
        raise argparse.ArgumentTypeError(f"{str(exc).replace('--accelerometer: ', '')}, got {text!r}") from None


def load_captures(paths: list[Path], cam, exposure_s: float | None = None) -> list:  # noqa: ANN001
    """Images -> receiver Captures: exposure from each sidecar, else the photo's EXIF, else `exposure_s` or the
    camera's; first-row times as `_capture_times`; a wrong size is refused with the camera's size named."""
    from arclight.receiver.image.load import ImageError, load_image
    from arclight.receiver.image.pipeline import Capture

    loaded = []
    for p in paths:
        try:
            img = load_image(p)
        except ImageError as exc:
            raise CliError(str(exc)) from None
        h, w = img.grey.shape
        if (w, h) != (cam.width_px, cam.height_px):
            if (h, w) == (cam.width_px, cam.height_px):
                raise CliError(f"{p}: {w} x {h} px is the camera's {cam.width_px} x {cam.height_px} turned by 90 "
                               "degrees: its pixels were turned (by an editor, or an app that stores portrait photos "
                               "turned; an EXIF orientation tag alone is not applied): turn them back to the sensor's "
                               "rows, or give a camera file for this orientation")
            if abs(w / h - cam.width_px / cam.height_px) < 1e-3:
                cam_i = cam.scaled(w, h)
            else:
                raise CliError(f"{p}: {w} x {h} px does not match the camera ({cam.width_px} x {cam.height_px}); "
                               "give --camera for the camera that took it")
        else:
            cam_i = cam
        side = _sidecar(p)
        exp = side.get("exposure_s", img.exposure_s if img.exposure_s is not None else exposure_s)
        if exp is not None:
            cam_i = cam_i.with_exposure(float(exp))
        loaded.append((img, cam_i, side, exp))
    times = _capture_times([side for _, _, side, _ in loaded], [img.taken_s for img, *_ in loaded],
                           cam.shutter.frame_interval_s)
    return [Capture(img, cam_i, t, exp, timed, side.get("accelerometer_mps2"), side.get("gyro_radps"),
                    gyro_samples=side.get("gyro_samples"), linear_accel_samples=side.get("linear_accel_samples"))
            for (img, cam_i, side, exp), (t, timed) in zip(loaded, times, strict=True)]


def _capture_times(sides: list[dict], taken: list[float | None], frame_s: float) -> list[tuple[float, bool]]:
    """Each capture's first-row time and whether it is good to a row: a sidecar's t0_s; else, when every image
    without one has an EXIF time, that (from the earliest: a walk's pauses, never a chip's place); else the
    frame clock (the i-th image i frame intervals on)."""
    rest = [t for side, t in zip(sides, taken, strict=True) if "t0_s" not in side]
    exif = bool(rest) and all(t is not None for t in rest)
    first = min(rest) if exif else 0.0
    return [(float(side["t0_s"]), True) if "t0_s" in side else (t - first, False) if exif else (i * frame_s, True)
            for i, (side, t) in enumerate(zip(sides, taken, strict=True))]


def load_observations_arg(path: Path, instead: str):  # noqa: ANN201 - Observations
    """An observations file for a command (`locate`, `audit`): CliError for text that is not JSON or not the
    schema; `instead` names what else the command takes."""
    from arclight.positioning.observations import load_observations

    try:
        return load_observations(path)
    except UnicodeDecodeError:
        raise CliError(f"{path}: not a text file; give an observations JSON {instead}") from None
    except ValueError as exc:  # ObservationsError, and a value the camera or a luminaire refuses (fx_px = nan)
        raise CliError(f"{path}: {exc} (see docs/positioning.md for the schema)") from exc


def load_map_arg(spec: str | None):  # noqa: ANN201
    """A map file, a site layout (its map), or a built-in site (s1, s2, s5); None stays None."""
    if spec is None:
        return None
    from arclight.positioning.map import MapError, load_map, s1_map
    from arclight.studies.sites import map_from_settings, s2_settings, s5_map

    builtin = {"s1": s1_map, "s2": lambda: map_from_settings(s2_settings()), "s5": s5_map}
    if spec in builtin and not Path(spec).exists():
        return builtin[spec]()
    p = Path(spec)
    refuse_special_file(p, "a map file")
    if not p.is_file():
        what = "is a folder" if p.is_dir() else "not found"
        raise CliError(f"map file {spec} {what}; give a luminaire map JSON, a site layout or one of s1, s2, s5")
    if _is_layout(p):
        return _layout_map(p)
    try:
        return load_map(p)
    except (MapError, UnicodeDecodeError, OSError) as exc:
        raise CliError(f"{spec}: {exc} (see docs/positioning.md for the map format)") from None


def _is_layout(p: Path) -> bool:
    """A site layout rather than a map: TOML or CSV, or JSON that says `arclight.layout/1` (docs/site-layout.md)."""
    if p.suffix.lower() in (".toml", ".csv"):
        return True
    try:
        with p.open("rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return b'"arclight.layout/1"' in head


def _layout_map(p: Path):  # noqa: ANN202 - LuminaireMap
    """A layout's positioning map, as `arclight map export` writes it (its warnings are the provisioning's)."""
    from arclight.layout import LayoutError, layout_map, load_layout
    from arclight.positioning.map import MapError, map_from_dict

    try:
        return map_from_dict(layout_map(load_layout(p).luminaires))
    except (LayoutError, MapError) as exc:
        raise CliError(f"--map: {exc}") from None
