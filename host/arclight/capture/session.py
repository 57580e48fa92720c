"""Capture sessions: the captures a phone takes for one fix, rendered and written as files with sidecars.

The V-PA prototype's dual exposure is a pair per fix: a long exposure for the geometry (6.67 ms, low ISO so
the body and the strips stay below saturation) and, one frame later, a short exposure for the fringes
(10 us at full ISO, `fringe_exposure_s`). Each image gets a sidecar `NAME.json` (`arclight.capture/1`) with
its exposure and first-row time and the ground truth; the receiver reads the exposure and time from it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from arclight.camera.model import CameraModel
from arclight.camera.presets import LONG_EXPOSURE_S
from arclight.capture.render import Exposure, Motion, Rendered, Scene, Tremor, render
from arclight.receiver.image.load import LoadedImage, linear_to_srgb
from arclight.receiver.image.pipeline import Capture, ImageReceiver

SIDECAR_SCHEMA = "arclight.capture/1"


@dataclass(frozen=True)
class CapturePlan:
    """How a phone app captures one fix."""

    pairs: int = 4  # dual-exposure pairs (long + short); 0 with `singles` for fringe-only captures
    singles: int = 0  # extra short-exposure captures
    fringe_exposure_s: float = 10e-6
    fringe_iso: float = 1.0
    long_exposure_s: float = LONG_EXPOSURE_S
    long_iso: float = 1.5e-3  # body at about a quarter of the full well at dim 50, strips below saturation
    raw: bool = False  # a Bayer sensor's raw mosaic (PNG) instead of the luminance image


@dataclass(frozen=True)
class Hand:
    """A phone held in a hand: its orientation trembles (physiological tremor, TREMOR_HZ: two sinusoids an axis
    of random frequency and phase) with an rms turn rate of `rate_dps` (deg/s) about the pose it is aimed at;
    each capture's rows see it as it goes (`held_rate`: the middle read row's rate held over the readout), the
    capture's pose being its middle read row's. With `speed_mps` the phone walks: along one random horizontal
    heading per session, through the session's position at its middle capture's middle row, moving during each
    readout and between captures (3 cm a frame at 1 m/s and 30 fps), with a walker's gait about that steady
    walk (`Gait`: `bob_m` up and down and `surge` of the speed back and forth at `step_hz`, `sway_m` from side to
    side at half of it; all 0: a glide). The gyroscope reads each rate with `gyro_error_dps` per axis
    (Gaussian); on a walk the accelerometer reads the linear acceleration (gravity removed, as a phone's sensor
    fusion gives it) with `accel_noise_mps2` a sample and a session's bias of `accel_bias_mps2` per axis."""

    rate_dps: float = 0.0
    speed_mps: float = 0.0
    gyro_error_dps: float = 0.05
    held_rate: bool = False  # each capture's rate held over its readout (what a gyroscope's one reading assumes)
    # a phone held out in front while walking (assumed, not measured here: a walker's centre of mass rises and
    # falls 4-5 cm at each step, 1.6-2.2 steps a second; the arm damps it, and the speed swings by about a tenth)
    step_hz: float = 1.9
    bob_m: float = 0.01
    surge: float = 0.1
    sway_m: float = 0.01
    # a phone's accelerometer (assumed: 150-300 ug/sqrt(Hz) noise at GYRO_RATE_HZ; the gravity its fusion removes
    # off by a few tenths of a degree of tilt leaves a few cm/s^2 of bias)
    accel_noise_mps2: float = 0.04
    accel_bias_mps2: float = 0.05

    def tremor(self, rng: np.random.Generator) -> Tremor:
        """One session's tremor: its frequencies, phases and amplitudes."""
        f = rng.uniform(*TREMOR_HZ, (3, 2))
        amp = np.radians(self.rate_dps) / (np.sqrt(3.0) * 2 * np.pi * f)  # each sinusoid 1/6 of the rate's power
        return Tremor(f, rng.uniform(0, 2 * np.pi, (3, 2)), amp)

    def walk(self, rng: np.random.Generator) -> np.ndarray:
        """One session's walking velocity (m/s, world frame): `speed_mps` along a random horizontal heading."""
        heading = rng.uniform(0, 2 * np.pi)
        return self.speed_mps * np.array([np.cos(heading), np.sin(heading), 0.0])

    def gait(self, velocity: np.ndarray, rng: np.random.Generator) -> Gait | None:
        """One session's gait about walking at `velocity` (its phases drawn); None when still or gliding."""
        speed = float(np.linalg.norm(velocity))
        if speed == 0 or not (self.bob_m or self.surge or self.sway_m):
            return None
        return Gait(self.step_hz, velocity / speed, (self.surge * speed / (2 * np.pi * self.step_hz), self.bob_m,
                                                     self.sway_m), tuple(rng.uniform(0, 2 * np.pi, 3)))

    def draw(self, tremor: Tremor, velocity: np.ndarray, t_s: float, rng: np.random.Generator,
             gait: Gait | None = None) -> tuple[np.ndarray, Motion, np.ndarray]:
        """A capture whose middle read row is at `t_s`: its orientation offset there (rotation vector, camera
        frame), its motion (the tremor's orientation row by row, with `held_rate` the middle row's rate held;
        the walk's `velocity`, with the `gait`'s velocity and acceleration there) and what the gyroscope reads
        of the rate there (rad/s, camera frame)."""
        theta, omega = tremor.orientation(np.array([t_s]))[0], tremor.rate(np.array([t_s]))[0]
        gyro = omega + np.radians(self.gyro_error_dps) * rng.standard_normal(3)
        accel = np.zeros(3)
        if gait is not None:
            velocity, accel = velocity + gait.velocity(t_s), gait.acceleration(t_s)
        motion = (Motion(omega, velocity, accel_mps2=accel) if self.held_rate
                  else Motion(omega, velocity, tremor, t_s, accel))
        return theta, motion, gyro


@dataclass(frozen=True)
class Gait:
    """A walker's gait: the phone's offset (m, world frame) from walking steadily along `heading` (a horizontal
    unit vector), a sinusoid each of the forward surge and the vertical bob at the step frequency and of the
    sideways sway at half of it (a stride is two steps); `amplitude_m` (surge, bob, sway), `phase` (rad)."""

    step_hz: float
    heading: np.ndarray
    amplitude_m: tuple[float, float, float]
    phase: tuple[float, float, float]

    def _axes(self) -> np.ndarray:
        """(3, 3) the directions of surge, bob and sway, as rows."""
        h = np.asarray(self.heading, dtype=float)
        return np.array([h, [0.0, 0.0, 1.0], [-h[1], h[0], 0.0]])

    def _derivative(self, t_s: float, order: int) -> np.ndarray:
        """The offset's `order`-th time derivative at `t_s` (world frame)."""
        w = 2 * np.pi * self.step_hz * np.array([1.0, 1.0, 0.5])
        arg = w * t_s + np.asarray(self.phase) + order * np.pi / 2  # d/dt sin(x) = sin(x + pi/2)
        return (np.asarray(self.amplitude_m) * w**order * np.sin(arg)) @ self._axes()

    def offset(self, t_s: float) -> np.ndarray:
        """The offset from the steady walk at `t_s` (m)."""
        return self._derivative(t_s, 0)

    def velocity(self, t_s: float) -> np.ndarray:
        """The gait's velocity beside the steady walk's at `t_s` (m/s)."""
        return self._derivative(t_s, 1)

    def acceleration(self, t_s: float) -> np.ndarray:
        """Its acceleration at `t_s` (m/s^2)."""
        return self._derivative(t_s, 2)


TREMOR_HZ = (4.0, 12.0)  # physiological hand tremor's band
GYRO_RATE_HZ = 400.0  # a phone gyroscope's sample rate (Android's SENSOR_DELAY_FASTEST: 200-500 Hz)
GYRO_MARGIN_S = 0.01  # samples from before the first row to after the last


TILING_OVERLAP_CHIPS = 24  # chips consecutive windows share: the stitcher's 16-chip seam, 2 cut chips at each end
# and 4 for chip errors (32 until v1.3: 24 took burst 0 chunk 9's record at 300 rows from 4 to 3 captures, 0 wrong)
MIN_SEAM_CHIPS = 22  # ... at least: the 16-chip seam, a cut chip at each end, and the window's own length error


def tiling_overlap(window_chips: float) -> float:
    """Chips two consecutive windows share: TILING_OVERLAP_CHIPS, or half a short window down to the bare seam
    (a 35-chip window moving 3 chips a frame would take hundreds of frames to reach a beacon)."""
    return min(TILING_OVERLAP_CHIPS, max(MIN_SEAM_CHIPS, window_chips / 2))


def tiling_frame_interval(cycle_chips: int, chip_rate_hz: float, window_chips: float, shortest_s: float
                          ) -> float | None:
    """The shortest frame interval, at least `shortest_s`, after which a luminaire's next fringe window starts
    `window_chips − overlap` chips (`tiling_overlap`) after (or before) the last one on its schedule cycle, so that
    consecutive captures tile the cycle instead of revisiting it (at 30 fps and 50 000 chips/s a frame is 1667
    chips: with the 1240-chip cycle of `burst 1 chunk 4` every third window lands 40 chips from an earlier one).
    A phone app sets it as the sensor's frame duration. None when windows are too short to share a seam."""
    step = window_chips - tiling_overlap(window_chips)
    if step < 1 or cycle_chips < 1:
        return None
    step = min(step, cycle_chips / 2)
    n_min = int(np.floor(shortest_s * chip_rate_hz / cycle_chips))
    candidates = [n * cycle_chips + d for n in range(n_min, n_min + 3) for d in (step, -step)]
    return min(c for c in candidates if c >= shortest_s * chip_rate_hz) / chip_rate_hz


def tiling_interval_for(rx: ImageReceiver, cam: CameraModel) -> float | None:
    """The frame interval that tiles the receiver's schedule cycle (`tiling_frame_interval`) for the longest
    fringe window among the luminaires still lacking their ID, else their record, as rows spanned so far tell
    it (it completes first; then the next one's turn comes); None: keep the camera's (no schedule told)."""
    from arclight.receiver.timeline import CycleStitcher

    if rx.params.schedule is None:
        return None
    lacking = [tr for tr in rx.tracks if tr.short_captures and tr.rows / tr.rows_per_chip > MIN_SEAM_CHIPS]
    no_id = [tr for tr in lacking if tr.beacon_id is None]  # IDs first: a fix needs them, a map can give records
    windows = [tr.rows / tr.rows_per_chip for tr in (no_id or [tr for tr in lacking if tr.record is None])]
    if not windows:
        return None
    cycle = CycleStitcher.for_schedule(*rx.params.schedule)
    return tiling_frame_interval(cycle.cycle, 1 / cycle.chip_period_s, max(windows), cam.shutter.frame_interval_s)


def capture_session(cam: CameraModel, scene: Scene, R_c_w: np.ndarray, t_c_w: np.ndarray, plan: CapturePlan,
                    rng: np.random.Generator, t_start_s: float | None = None,
                    weights: dict | None = None, hand: Hand | None = None) -> list[Rendered]:
    """Render the plan's captures at one pose: long, short, long, short, ... then singles; one frame apart.
    `weights`: keep the radiance weights across sessions of one scene (see `render`). `hand`: each capture
    turns (and moves) as a hand-held phone does, about the pose at its middle row; its gyroscope's reading
    goes with it (`Rendered.gyro_radps`)."""
    t = rng.uniform(0.0, 1.0) if t_start_s is None else t_start_s
    dt = cam.shutter.frame_interval_s
    weights = {} if weights is None else weights
    out = []
    tremor = hand.tremor(rng) if hand is not None else None
    velocity = hand.walk(rng) if hand is not None else np.zeros(3)
    gait = hand.gait(velocity, rng) if hand is not None else None
    accel_bias = hand.accel_bias_mps2 * rng.standard_normal(3) if hand is not None and velocity.any() else None
    mid = cam.shutter.middle_start_s(cam.height_px)
    t_mid = t + mid + dt * (2 * plan.pairs + plan.singles - 1) / 2  # the walk passes t_c_w then

    def shoot(exposure_s: float, iso: float) -> None:
        nonlocal t
        if hand is None or tremor is None:
            out.append(render(cam, scene, R_c_w, t_c_w, Exposure(t, exposure_s, iso), rng, weights, plan.raw))
        else:
            t_ref = t + mid + exposure_s / 2
            theta, motion, gyro = hand.draw(tremor, velocity, t_ref, rng, gait)
            R = np.asarray(R_c_w) @ Rotation.from_rotvec(theta).as_matrix()
            C = np.asarray(t_c_w, dtype=float) + velocity * (t_ref - t_mid)
            if gait is not None:
                C = C + gait.offset(t_ref) - gait.offset(t_mid)
            r = render(cam, scene, R, C, Exposure(t, exposure_s, iso), rng, weights, plan.raw, motion)
            span = cam.height_px * cam.shutter.row_time_s + exposure_s
            times = t + np.arange(-GYRO_MARGIN_S, span + GYRO_MARGIN_S + 1e-12, 1 / GYRO_RATE_HZ)
            rates = tremor.rate(times) + np.radians(hand.gyro_error_dps) * rng.standard_normal((len(times), 3))
            accel = None
            if accel_bias is not None:  # the frame's samples: a session's captures cover the burst end to end
                ta = t + np.arange(0.0, dt, 1 / GYRO_RATE_HZ)
                a_w = np.array([gait.acceleration(x) for x in ta]) if gait is not None else np.zeros((len(ta), 3))
                a_c = a_w @ R + accel_bias + hand.accel_noise_mps2 * rng.standard_normal((len(ta), 3))
                accel = np.column_stack([ta, a_c])
            out.append(replace(r, gyro_radps=tuple(map(float, gyro)), R_c_w=R, t_c_w=C if velocity.any() else None,
                               gyro_samples=np.column_stack([times, rates]), linear_accel_samples=accel))
        t += dt

    for _ in range(plan.pairs):
        shoot(plan.long_exposure_s, plan.long_iso)
        shoot(plan.fringe_exposure_s, plan.fringe_iso)
    for _ in range(plan.singles):
        shoot(plan.fringe_exposure_s, plan.fringe_iso)
    return out


def encode_image(cam: CameraModel, r: Rendered, jpeg_quality: int | None) -> bytes:
    """PNG (lossless, 8/16 bit) or JPEG bytes of a capture; sRGB-encoded when the sensor says so."""
    img = r.image
    if r.mosaic != "none" and jpeg_quality is not None:
        raise ValueError("a raw Bayer mosaic is written as PNG (JPEG is for demosaiced images): drop --jpeg")
    if cam.sensor.transfer == "srgb" and r.mosaic == "none":
        img = np.rint(linear_to_srgb(img.astype(np.float32), cam.sensor.max_dn)).astype(img.dtype)
    if jpeg_quality is not None:
        if img.dtype != np.uint8:
            img = (img >> (cam.sensor.bit_depth - 8)).astype(np.uint8)
        if cam.sensor.bayer != "none":
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)  # white lamps: colour JPEG as phones write it
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise OSError("OpenCV could not encode the image")
    return _with_exif(buf.tobytes(), cam, r) if jpeg_quality is not None else buf.tobytes()


EXIF_EPOCH_S = datetime(2026, 1, 1, tzinfo=timezone.utc).timestamp()  # a render's t0_s 0 as a photo's clock


def _with_exif(jpeg: bytes, cam: CameraModel, r: Rendered) -> bytes:
    """The JPEG with what a phone writes of a photo (EXIF: model, exposure time, capture time to the ms) after
    its JFIF header: read back without the sidecar, as a phone's photo is (`receiver.image.load`)."""
    from PIL import Image, TiffImagePlugin

    exif = Image.Exif()
    exif[0x0110] = cam.name  # Model
    sub = exif.get_ifd(0x8769)
    q = Fraction(r.exposure.exposure_s).limit_denominator(1_000_000)
    sub[0x829A] = TiffImagePlugin.IFDRational(q.numerator, q.denominator)  # ExposureTime
    t = datetime.fromtimestamp(EXIF_EPOCH_S + r.exposure.t0_s, timezone.utc)
    sub[0x9003] = t.strftime("%Y:%m:%d %H:%M:%S")  # DateTimeOriginal
    sub[0x9291] = f"{t.microsecond // 1000:03d}"  # SubSecTimeOriginal: ms, as phones write it
    app1 = exif.tobytes()  # b"Exif\0\0" + the TIFF structure
    at = 2 + 2 + int.from_bytes(jpeg[4:6], "big") if jpeg[2:4] == b"\xff\xe0" else 2  # after SOI and APP0
    return jpeg[:at] + b"\xff\xe1" + (len(app1) + 2).to_bytes(2, "big") + app1 + jpeg[at:]


def write_session(folder: Path, cam: CameraModel, captures: list[Rendered], R_c_w: np.ndarray, t_c_w: np.ndarray,
                  jpeg_quality: int | None = None, prefix: str = "capture") -> list[Path]:
    """Write each capture and its sidecar into `folder` (created); returns the image paths in order."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    ext = ".jpg" if jpeg_quality is not None else ".png"
    for i, r in enumerate(captures):
        kind = "long" if r.exposure.exposure_s >= 0.5e-3 else "short"
        p = folder / f"{prefix}-{i:03d}-{kind}{ext}"
        p.write_bytes(encode_image(cam, r, jpeg_quality))
        side = {"schema": SIDECAR_SCHEMA, "camera": cam.name, "mosaic": r.mosaic, "exposure_s": r.exposure.exposure_s,
                "t0_s": r.exposure.t0_s, "iso_gain": r.exposure.iso_gain,
                **({"gyro_radps": list(r.gyro_radps)} if r.gyro_radps is not None else {}),
                **({"gyro_samples": np.round(r.gyro_samples, 9).tolist()} if r.gyro_samples is not None else {}),
                **({"linear_accel_samples": np.round(r.linear_accel_samples, 9).tolist()}
                   if r.linear_accel_samples is not None else {}),
                "truth": {"R_c_w": np.asarray(R_c_w if r.R_c_w is None else r.R_c_w).tolist(),
                          "t_c_w_m": np.asarray(t_c_w if r.t_c_w is None else r.t_c_w).tolist(),
                          **({"motion": {"omega_radps": list(r.motion.omega_radps),
                                         "velocity_mps": list(r.motion.velocity_mps),
                                         "accel_mps2": list(r.motion.accel_mps2)}} if not r.motion.still else {}),
                          "luminaires": r.truth}}
        p.with_suffix(".json").write_text(json.dumps(side, indent=1))
        paths.append(p)
    return paths


def as_captures(cam: CameraModel, captures: list[Rendered]) -> list[Capture]:
    """Rendered captures as the receiver takes them, in memory, as their files with sidecars would be read by
    camera `cam` (its own exposure per capture)."""
    return [Capture(LoadedImage("render", r.image, cam.sensor.bit_depth, 1), cam.with_exposure(r.exposure.exposure_s),
                    r.exposure.t0_s, r.exposure.exposure_s,
                    gyro_radps=None if r.gyro_radps is None else np.array(r.gyro_radps),
                    gyro_samples=r.gyro_samples, linear_accel_samples=r.linear_accel_samples) for r in captures]


def receive(cam: CameraModel, captures: list[Rendered], rx: ImageReceiver | None = None) -> ImageReceiver:
    """Feed rendered captures (in memory, as they would be read from their files) to an image receiver."""
    rx = rx or ImageReceiver()
    for c in as_captures(cam, captures):
        rx.add(c)
    return rx
