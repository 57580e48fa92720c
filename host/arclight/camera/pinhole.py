"""The one pinhole camera type used everywhere in arclight.

Conventions (OpenCV's): pixel (u, v) with u to the right and v down, in px; camera frame x right, y down,
z along the optical axis (forward), in metres. Normalised image coordinates are (x/z, y/z), unitless.
A pose is given as R_c_w (camera-to-world rotation) and t_c_w (camera centre in world, m), so that
P_w = R_c_w @ P_c + t_c_w as in the V-PA paper's eq. (3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics with explicit units; no distortion (undistort before building observations)."""

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    pixel_pitch_m: float | None = None  # physical pixel size (m), for the papers' d_x = d_y
    row_time_s: float | None = None  # rolling-shutter row readout time (s), for later receiver work

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0:
            raise ValueError("camera width_px and height_px must be positive")
        if not (self.fx_px > 0 and self.fy_px > 0):
            raise ValueError("camera fx_px and fy_px must be positive")

    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix in px."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    @property
    def focal_length_m(self) -> float | None:
        """Focal length in metres (needs pixel_pitch_m), the paper's f."""
        return None if self.pixel_pitch_m is None else self.fx_px * self.pixel_pitch_m

    def pixel_to_normalised(self, uv_px: np.ndarray) -> np.ndarray:
        """(N,2) pixel coordinates -> (N,2) normalised image coordinates."""
        uv = np.asarray(uv_px, dtype=float)
        return np.stack([(uv[..., 0] - self.cx_px) / self.fx_px, (uv[..., 1] - self.cy_px) / self.fy_px], -1)

    def normalised_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """(N,2) normalised image coordinates -> (N,2) pixel coordinates."""
        xy = np.asarray(xy, dtype=float)
        return np.stack([xy[..., 0] * self.fx_px + self.cx_px, xy[..., 1] * self.fy_px + self.cy_px], -1)

    def project_camera(self, P_c: np.ndarray) -> np.ndarray:
        """(N,3) points in the camera frame (m) -> (N,2) pixels; points must have z > 0."""
        P = np.asarray(P_c, dtype=float)
        return self.normalised_to_pixel(P[..., :2] / P[..., 2:3])

    def project(self, P_w: np.ndarray, R_c_w: np.ndarray, t_c_w: np.ndarray) -> np.ndarray:
        """(N,3) world points (m) seen from pose (R_c_w, t_c_w) -> (N,2) pixels."""
        return self.project_camera(self.world_to_camera(P_w, R_c_w, t_c_w))

    @staticmethod
    def world_to_camera(P_w: np.ndarray, R_c_w: np.ndarray, t_c_w: np.ndarray) -> np.ndarray:
        """(N,3) world points -> camera frame: P_c = R_c_w^T (P_w - t_c_w)."""
        return (np.asarray(P_w, dtype=float) - np.asarray(t_c_w, dtype=float)) @ np.asarray(R_c_w)

    def back_project(self, uv_px: np.ndarray) -> np.ndarray:
        """(N,2) pixels -> (N,3) unit ray directions in the camera frame."""
        xy = self.pixel_to_normalised(uv_px)
        rays = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], -1)
        return rays / np.linalg.norm(rays, axis=-1, keepdims=True)

    def inside(self, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Boolean mask of pixels inside the image with the given margin."""
        uv = np.asarray(uv_px, dtype=float)
        return (
            (uv[..., 0] >= margin_px)
            & (uv[..., 0] <= self.width_px - 1 - margin_px)
            & (uv[..., 1] >= margin_px)
            & (uv[..., 1] <= self.height_px - 1 - margin_px)
        )

    def to_dict(self) -> dict:
        """JSON-ready dict (the observations schema's `camera` object)."""
        d = {
            "width_px": self.width_px,
            "height_px": self.height_px,
            "fx_px": self.fx_px,
            "fy_px": self.fy_px,
            "cx_px": self.cx_px,
            "cy_px": self.cy_px,
        }
        if self.pixel_pitch_m is not None:
            d["pixel_pitch_m"] = self.pixel_pitch_m
        if self.row_time_s is not None:
            d["row_time_s"] = self.row_time_s
        return d


S1_CAMERA = Camera(640, 480, 500.0, 500.0, 320.0, 240.0, pixel_pitch_m=1.25e-6)
