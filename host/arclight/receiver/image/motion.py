"""Rolling-shutter correction from a phone's gyroscope: image points moved to where the capture's reference
row would have seen them.

A phone that turns during the readout sees each row from another orientation: a lamp near the top of the
frame is seen up to half a readout (15 ms for 3120 rows at 10 us) before the middle row, and at 10 deg/s that
is 0.15 deg, 8 px at the S2 camera's 3091 px focal length. Rows differ in time only, so a point's ray at its
row's time turns back to the reference time (the middle read row's mid-exposure, `Shutter.from_middle_s`) by
the rotation the gyroscope measured: d_ref = exp([w]x dt) d. Without a gyroscope, `positioning.turns`
estimates each long capture's turn (and its orientation about the captures' mean) from the rims and the map,
and the receiver runs again with them (`capture_rims`, `with_turns`). The phone's motion along its path (m/s)
is not corrected: no phone sensor measures it well enough (`capture.render.Motion` renders both).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation

from arclight.camera.model import CameraModel
from arclight.geometry.conics import robust_rim

if TYPE_CHECKING:
    from arclight.positioning.turns import CaptureRim, TurnEstimate
    from arclight.receiver.image.pipeline import Capture, ImageReceiver

MAX_GYRO_RADPS = 35.0  # a phone gyroscope's range is about 2000 deg/s


@dataclass(frozen=True)
class HeldTurn:
    """A turn over a readout as a rate (rad/s, camera frame) and its change (rad/s^2): a gyroscope's one reading
    (no `accel`), or the estimate of `positioning.turns`."""

    rate_radps: np.ndarray
    accel_radps2: np.ndarray | None = None

    def __call__(self, dt_s: np.ndarray) -> np.ndarray:
        """(n, 3) rotation vectors `dt_s` (n,) after the middle read row."""
        dt = np.asarray(dt_s, dtype=float).reshape(-1)
        out = np.outer(dt, self.rate_radps)
        return out if self.accel_radps2 is None else out + 0.5 * np.outer(dt * dt, self.accel_radps2)


@dataclass(frozen=True)
class SampledTurn:
    """A turn from a gyroscope's samples over the readout (times on the capture's clock, rates in the camera
    frame), integrated (trapezoid; small angles add) about the middle read row's time."""

    times_s: np.ndarray
    rates_radps: np.ndarray
    t_mid_s: float

    def __call__(self, dt_s: np.ndarray) -> np.ndarray:
        """(n, 3) rotation vectors `dt_s` (n,) after the middle read row."""
        t, w = self.times_s, self.rates_radps
        theta = np.vstack([np.zeros(3), np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t)[:, None], axis=0)])
        at = np.column_stack([np.interp(self.t_mid_s + np.asarray(dt_s, dtype=float).reshape(-1), t, theta[:, a])
                              for a in range(3)])
        return at - np.array([np.interp(self.t_mid_s, t, theta[:, a]) for a in range(3)])


def derotate(cam: CameraModel, uv_ideal: np.ndarray, row_raw: np.ndarray,
             turn: Callable[[np.ndarray], np.ndarray] | None, offset_rad: np.ndarray | None = None) -> np.ndarray:
    """Ideal (undistorted) pixels seen on raw image rows `row_raw` -> where the middle read row's orientation
    would have seen them, for a camera turning during the readout by `turn` (dt from the middle row -> rotation
    vector: `HeldTurn`, `SampledTurn`); with `offset_rad` (rotation vector), then as an orientation turned by it
    sees them (a capture aligned to its session's mean orientation, `positioning.turns`)."""
    uv = np.asarray(uv_ideal, dtype=float).reshape(-1, 2)
    if not len(uv):
        return uv
    rays = np.column_stack([cam.intrinsics.pixel_to_normalised(uv), np.ones(len(uv))])
    if turn is not None:
        dt = cam.shutter.from_middle_s(np.asarray(row_raw, dtype=float).reshape(-1), cam.height_px)
        rays = Rotation.from_rotvec(turn(dt)).apply(rays)
    if offset_rad is not None:
        rays = Rotation.from_rotvec(np.asarray(offset_rad, dtype=float)).apply(rays)
    return cam.intrinsics.project_camera(rays)


def turn_of(cap: Capture) -> Callable[[np.ndarray], np.ndarray] | None:
    """A capture's turn during its readout: its gyroscope's samples, else its one reading (with an estimated
    change of rate), else None."""
    if cap.gyro_samples is not None:
        return SampledTurn(cap.gyro_samples[:, 0], cap.gyro_samples[:, 1:], cap.reference_s)
    if cap.gyro_radps is not None:
        return HeldTurn(np.asarray(cap.gyro_radps, dtype=float), cap.turn_accel_radps2)
    return None


def capture_rims(rx: ImageReceiver) -> list[CaptureRim]:
    """Each identified luminaire's rim in each long capture no gyroscope reading corrected, outliers dropped
    (an occluder's edge, a neighbour's glow), with each point's time from its capture's middle read row: what
    `positioning.turns` estimates the captures' turns from."""
    from arclight.positioning.turns import CaptureRim

    cam = rx.camera
    out = []
    for tr in rx.tracks:
        lid = tr.beacon_id if tr.beacon_id is not None else (tr.record.luminaire_id if tr.record else None)
        if lid is None or cam is None:
            continue
        for rim, k in zip(tr.rim_long, tr.rim_long_capture, strict=True):
            fitted = robust_rim(rim) if len(rim) >= 8 else None
            if fitted is None:
                continue
            kept, _, rms, centre = fitted
            rows = cam.distort(kept)[:, 1]  # the raw rows the points were read on
            out.append(CaptureRim(str(lid), k, kept, cam.shutter.from_middle_s(rows, cam.height_px), rms,
                                  k in rx.gyro_corrected, rx.times[k], centre))
    return out


def with_turns(captures: list[Capture], estimate: TurnEstimate) -> list[Capture]:
    """The captures, each whose orientation or turn was estimated carrying them (the turn as a gyroscope's
    reading would be), for the receiver to run again."""
    out = []
    for k, c in enumerate(captures):
        if k in estimate.omega_radps:
            c = replace(c, gyro_radps=np.asarray(estimate.omega_radps[k]), gyro_samples=None,
                        turn_accel_radps2=np.asarray(estimate.accel_radps2[k]))
        if k in estimate.offset_rad:
            c = replace(c, offset_rad=np.asarray(estimate.offset_rad[k]))
        out.append(c)
    return out
