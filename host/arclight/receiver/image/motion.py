"""Rolling-shutter correction from a phone's gyroscope: image points moved to where the capture's reference
row would have seen them.

A phone that turns during the readout sees each row from another orientation: a lamp near the top of the
frame is seen up to half a readout (15 ms for 3120 rows at 10 us) before the middle row, and at 10 deg/s that
is 0.08 deg, 4 px at the S2 camera's 3091 px focal length. Rows differ in time only, so a point's ray at its
row's time turns back to the reference time (the middle read row's mid-exposure, `Shutter.from_middle_s`) by
the rotation the gyroscope measured: d_ref = exp([w]x dt) d. The phone's motion along its path (m/s) is not
corrected: no phone sensor measures it well enough (`capture.render.Motion` renders both).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from arclight.camera.model import CameraModel

MAX_GYRO_RADPS = 35.0  # a phone gyroscope's range is about 2000 deg/s


def derotate(cam: CameraModel, uv_ideal: np.ndarray, row_raw: np.ndarray, gyro_radps: np.ndarray) -> np.ndarray:
    """Ideal (undistorted) pixels seen on raw image rows `row_raw` -> where the reference row's orientation
    would have seen them, for a camera turning at `gyro_radps` (camera frame, rad/s) during the readout."""
    uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
    if not len(uv):
        return uv
    dt = cam.shutter.from_middle_s(np.asarray(row_raw, dtype=float).reshape(-1), cam.height_px)
    rays = np.column_stack([cam.intrinsics.pixel_to_normalised(uv), np.ones(len(uv))])
    turned = Rotation.from_rotvec(np.outer(dt, np.asarray(gyro_radps, dtype=float))).apply(rays)
    return cam.intrinsics.project_camera(turned)
