"""The camera model beyond the pinhole: lens distortion, rolling shutter timing and the sensor.

Units: seconds for times, px for image quantities, electrons (e-) and digital numbers (DN) for the sensor.
Distortion follows OpenCV (k1, k2, p1, p2[, k3[, k4, k5, k6]]): `distort`/`undistort` map between the
ideal pinhole pixels that positioning uses and the raw pixels of an image.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from arclight.camera.pinhole import Camera

READOUT_DIRECTIONS = ("top-down", "bottom-up")
BAYER_PATTERNS = ("none", "RGGB", "BGGR", "GRBG", "GBRG")
# a white LED (about 4000 K) through a phone's colour filters, raw, before white balance, relative to green
WHITE_LED_RAW_RESPONSE = {"R": 0.55, "G": 1.0, "B": 0.70}


def cfa_response(pattern: str, response: dict[str, float] = WHITE_LED_RAW_RESPONSE) -> np.ndarray:
    """(2, 2) raw response of the sites of a Bayer cell (`pattern` names it row by row) to white light."""
    return np.array([[response[pattern[0]], response[pattern[1]]], [response[pattern[2]], response[pattern[3]]]],
                    dtype=np.float32)


def site_tile(cell: np.ndarray, x0: int, y0: int, h: int, w: int) -> np.ndarray:
    """A (2, 2) per-site array laid over the (h, w) pixels of a box whose top-left pixel is (x0, y0)."""
    rows = cell[(np.arange(y0, y0 + h) % 2)]
    return rows[:, (np.arange(x0, x0 + w) % 2)]


@dataclass(frozen=True)
class Shutter:
    """Rolling-shutter timing: row i starts its exposure at t0 + i*row_time_s (rows in readout order)."""

    row_time_s: float = 10e-6
    exposure_s: float = 10e-6
    readout: str = "top-down"  # image row 0 read first ("bottom-up": the last image row first)
    frame_interval_s: float = 1 / 30

    def __post_init__(self) -> None:
        if not (self.row_time_s > 0 and self.exposure_s > 0 and self.frame_interval_s > 0):
            raise ValueError("shutter row_time_s, exposure_s and frame_interval_s must be positive (s)")
        if self.readout not in READOUT_DIRECTIONS:
            raise ValueError(f"shutter readout must be one of {', '.join(READOUT_DIRECTIONS)}, got {self.readout!r}")

    def row_start_s(self, rows: np.ndarray, height_px: int, t0_s: float = 0.0) -> np.ndarray:
        """Exposure start of image rows `rows` for a capture whose first read row starts at `t0_s`."""
        r = np.asarray(rows, dtype=float)
        order = r if self.readout == "top-down" else (height_px - 1 - r)
        return t0_s + order * self.row_time_s

    def middle_start_s(self, height_px: int, t0_s: float = 0.0) -> float:
        """Exposure start of the middle read row: a capture's reference time (with half its exposure), at which
        the pose of a camera moving during the readout is the capture's pose (`capture.render.Motion`)."""
        return float(self.row_start_s(np.array([(height_px - 1) / 2]), height_px, t0_s)[0])

    def from_middle_s(self, rows: np.ndarray, height_px: int) -> np.ndarray:
        """When image rows `rows` are exposed relative to the middle read row (`middle_start_s`)."""
        return self.row_start_s(rows, height_px) - self.middle_start_s(height_px)


@dataclass(frozen=True)
class Sensor:
    """Sensor response: electrons -> DN, with shot and read noise, saturation, blur, vignetting, Bayer."""

    bit_depth: int = 8
    black_level_dn: float = 8.0
    full_well_e: float = 6000.0
    gain_dn_per_e: float = 0.04  # at the capture's base ISO (255 DN of signal ~ 6000 e- at 8 bit)
    read_noise_e: float = 3.0
    blur_sigma_px: float = 0.6  # optical blur (Gaussian, px): ~1 px full width
    vignetting: float = 0.0  # relative fall-off at the image corner (cos^4-like: 0 = none, 0.3 = 30 %)
    bayer: str = "none"
    bloom: bool = True  # charge above full well spills along the column
    transfer: str = "linear"  # "srgb": the file's values are sRGB-encoded (phone JPEGs); the receiver undoes it

    def __post_init__(self) -> None:
        if self.bit_depth not in (8, 10, 12, 14, 16):
            raise ValueError(f"sensor bit_depth must be 8, 10, 12, 14 or 16, got {self.bit_depth}")
        if self.bayer not in BAYER_PATTERNS:
            raise ValueError(f"sensor bayer must be one of {', '.join(BAYER_PATTERNS)}, got {self.bayer!r}")
        if self.transfer not in ("linear", "srgb"):
            raise ValueError(f"sensor transfer must be linear or srgb, got {self.transfer!r}")
        if not (self.full_well_e > 0 and self.gain_dn_per_e > 0 and self.read_noise_e >= 0):
            raise ValueError("sensor full_well_e and gain_dn_per_e must be positive, read_noise_e >= 0")

    @property
    def max_dn(self) -> int:
        """Largest digital number the sensor outputs."""
        return (1 << self.bit_depth) - 1


@dataclass(frozen=True)
class CameraModel:
    """One camera as a receiver needs it: pinhole intrinsics, distortion, shutter and sensor."""

    intrinsics: Camera
    distortion: tuple[float, ...] = ()
    shutter: Shutter = field(default_factory=Shutter)
    sensor: Sensor = field(default_factory=Sensor)
    name: str = "camera"

    def __post_init__(self) -> None:
        if len(self.distortion) not in (0, 4, 5, 8):
            raise ValueError("distortion needs 4, 5 or 8 coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6]])")
        if not all(np.isfinite(self.distortion)):
            raise ValueError("distortion coefficients must be finite numbers")

    @property
    def width_px(self) -> int:
        """Image width (px)."""
        return self.intrinsics.width_px

    @property
    def height_px(self) -> int:
        """Image height (px)."""
        return self.intrinsics.height_px

    @property
    def has_distortion(self) -> bool:
        """True when any distortion coefficient is non-zero."""
        return any(c != 0 for c in self.distortion)

    def _dist(self) -> np.ndarray:
        return np.asarray(self.distortion if self.distortion else (0.0, 0.0, 0.0, 0.0), dtype=np.float64)

    def undistort(self, uv_raw_px: np.ndarray) -> np.ndarray:
        """(N,2) raw image pixels -> ideal pinhole pixels of `intrinsics` (cv2.undistortPoints)."""
        uv = np.asarray(uv_raw_px, dtype=np.float64).reshape(-1, 2)
        if not self.has_distortion or len(uv) == 0:
            return uv.copy()
        K = self.intrinsics.K
        out = cv2.undistortPoints(uv[:, None, :], K, self._dist(), P=K,
                                  criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9))
        return out[:, 0, :]

    def distort(self, uv_ideal_px: np.ndarray) -> np.ndarray:
        """(N,2) ideal pinhole pixels -> raw image pixels (the lens model applied forward)."""
        uv = np.asarray(uv_ideal_px, dtype=np.float64).reshape(-1, 2)
        if not self.has_distortion or len(uv) == 0:
            return uv.copy()
        xy = self.intrinsics.pixel_to_normalised(uv)
        P = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        raw, _ = cv2.projectPoints(P, np.zeros(3), np.zeros(3), self.intrinsics.K, self._dist())
        return raw[:, 0, :]

    def project(self, P_w: np.ndarray, R_c_w: np.ndarray, t_c_w: np.ndarray) -> np.ndarray:
        """(N,3) world points -> raw image pixels (distortion applied)."""
        return self.distort(self.intrinsics.project(P_w, R_c_w, t_c_w))

    def with_exposure(self, exposure_s: float) -> CameraModel:
        """The same camera with another exposure time (the V-PA prototype's long and short captures)."""
        return replace(self, shutter=replace(self.shutter, exposure_s=exposure_s))

    def with_row_time(self, row_time_s: float) -> CameraModel:
        """The same camera with another rolling-shutter row time (shutter and intrinsics alike: a phone's row time
        measured, `arclight row-time`, or a camera file's)."""
        return replace(self, shutter=replace(self.shutter, row_time_s=row_time_s),
                       intrinsics=replace(self.intrinsics, row_time_s=row_time_s))

    def scaled(self, width_px: int, height_px: int) -> CameraModel:
        """The same optics at another resolution (a downscaled photo): intrinsics and row time scale."""
        sx, sy = width_px / self.width_px, height_px / self.height_px
        c = self.intrinsics
        intr = Camera(width_px, height_px, c.fx_px * sx, c.fy_px * sy, c.cx_px * sx, c.cy_px * sy,
                      None if c.pixel_pitch_m is None else c.pixel_pitch_m / sx, None)
        return replace(self, intrinsics=intr, shutter=replace(self.shutter, row_time_s=self.shutter.row_time_s / sy))
