"""Rolling-shutter image renderer: luminaires of a map, each with its own light, seen by a `CameraModel`.

Each image row integrates the light over its own exposure window (SPEC §1.3): row r starts at
`shutter.row_start_s(r)` and the row's value is the mean lit level of every channel over
`[start, start + exposure]`, times the channel's radiance at the pixel (`capture.shape`). Geometry is exact
perspective through the lens model (every pixel's ray meets the luminaire plane), supersampled at the rim;
then optical blur, vignetting, diffuser glow, ambient light, an occluder, shot and read noise, saturation
with blooming along columns, quantisation, a Bayer mosaic and JPEG where asked. Only the luminaires' regions
are rendered over a flat noisy background, so a 4160 x 3120 capture costs little more than its noise.

Radiometry: a lamp's `brightness` is its fully-lit body radiance in electrons per pixel per second at the
capture's ISO; `ambient_e_per_s` lights the ceiling. The capture's ISO (`iso_gain`) multiplies both, as a
phone app that sets a short fringe exposure raises the ISO to keep the lamps bright.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from arclight.camera.model import CameraModel, Sensor, cfa_response, site_tile
from arclight.capture.shape import LuminaireShape, load_shape
from arclight.light.waveform import Waveform
from arclight.positioning.map import Luminaire, LuminaireMap


@dataclass(frozen=True)
class SceneLuminaire:
    """A luminaire in the scene: map geometry, emitting shape, its light, brightness and clock offset."""

    geometry: Luminaire
    light: Waveform | None = None  # None: steadily lit
    shape: LuminaireShape = field(default_factory=load_shape)
    brightness_e_per_s: float = 3.0e8  # body fully lit (e-/px/s at ISO 1): 10 us -> 3000 e-
    t_offset_s: float = 0.0  # the light's time 0 on the scene clock (luminaires run unsynchronised)


@dataclass(frozen=True)
class Scene:
    """What the camera looks at: luminaires, ambient light, and an optional occluder (image polygon, px)."""

    luminaires: tuple[SceneLuminaire, ...]
    ambient_e_per_s: float = 2.0e5  # ceiling lit by the room: 10 us -> 2 e-, 6.67 ms -> 1300 e-
    occluder_px: np.ndarray | None = None  # (N,2) polygon in raw image pixels that blocks the luminaires

    @classmethod
    def of_settings(cls, settings: list, lum_map: LuminaireMap, rng: np.random.Generator,
                    occluder_px: np.ndarray | None = None) -> Scene:
        """A site's luminaires as provisioned (`settings`, each the entry of its ID in `lum_map`), each sending
        the reference's light (`transmission_waveform`) from a random point of its schedule (rng, in order)."""
        from arclight.light.waveform import transmission_waveform

        return cls(tuple(SceneLuminaire(lum_map[str(s.id)], transmission_waveform(s), t_offset_s=rng.uniform(0, 1))
                         for s in settings), occluder_px=occluder_px)


@dataclass(frozen=True)
class Exposure:
    """One capture's settings: first row's exposure start on the scene clock, exposure time and ISO gain."""

    t0_s: float
    exposure_s: float
    iso_gain: float = 1.0


@dataclass(frozen=True)
class Motion:
    """The camera's motion during one capture: a turn in the camera frame, either a rate held over the capture
    (rad/s, as a phone's gyroscope reads it) or a hand's tremor as it goes, and a velocity in the world frame
    (m/s). Each row sees the scene from the pose at its own exposure, so a turning phone skews and blurs the
    lamps; the capture's pose (`R_c_w`, `t_c_w`) is the pose at its reference time, the middle read row's
    mid-exposure (`Shutter.from_middle_s`). `omega_radps` is the rate there either way (it sizes the blur);
    `accel_mps2` the acceleration there (a walker's gait: the velocity changes within a readout)."""

    omega_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # the orientation as a function of time instead of a held rate (a hand's tremor), and the reference time
    # (on the tremor's clock) it is taken about
    tremor: Tremor | None = None
    t_ref_s: float = 0.0
    accel_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("omega_radps", "velocity_mps", "accel_mps2"):  # plain floats: a Motion keys the weights' cache
            value = tuple(float(x) for x in np.asarray(getattr(self, name), dtype=float).reshape(-1))
            if len(value) != 3 or not np.all(np.isfinite(value)):
                raise ValueError(f"motion {name} must be three finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, value)

    @property
    def still(self) -> bool:
        """No motion at all: every row sees the capture's pose."""
        return not (np.any(self.omega_radps) or np.any(self.velocity_mps) or np.any(self.accel_mps2)
                    or self.tremor is not None)

    @property
    def key(self) -> tuple:
        """What the radiance weights depend on (the cache's key)."""
        return (self.omega_radps, self.velocity_mps, None if self.tremor is None else self.tremor.key, self.t_ref_s,
                self.accel_mps2)

    def turns(self, dt_s: np.ndarray) -> np.ndarray:
        """(n, 3) rotation vectors of the orientation `dt_s` (n,) after the reference time, about it."""
        dt = np.asarray(dt_s, dtype=float).reshape(-1)
        if self.tremor is None:
            return np.outer(dt, self.omega_radps)
        from scipy.spatial.transform import Rotation

        at = Rotation.from_rotvec(self.tremor.orientation(self.t_ref_s + dt))
        return (Rotation.from_rotvec(self.tremor.orientation(np.array([self.t_ref_s]))[0]).inv() * at).as_rotvec()

    def poses(self, R_c_w: np.ndarray, t_c_w: np.ndarray, dt_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3, 3) orientations and (n, 3) positions `dt_s` (n,) after the reference time."""
        from scipy.spatial.transform import Rotation

        dt = np.asarray(dt_s, dtype=float).reshape(-1)
        turn = Rotation.from_rotvec(self.turns(dt)).as_matrix()
        moved = np.outer(dt, self.velocity_mps) + 0.5 * np.outer(dt * dt, self.accel_mps2)
        return np.asarray(R_c_w, dtype=float) @ turn, np.asarray(t_c_w, dtype=float) + moved


@dataclass(frozen=True)
class Tremor:
    """A hand's tremor: theta(t) = sum_j a_j sin(2 pi f_j t + phi_j) per axis (rad, camera frame); arrays
    (3, n) of frequencies, phases and amplitudes."""

    freq_hz: np.ndarray
    phase: np.ndarray
    amplitude_rad: np.ndarray

    @property
    def key(self) -> tuple:
        """Its parameters as a hashable tuple."""
        return tuple(np.concatenate([self.freq_hz, self.phase, self.amplitude_rad]).ravel().tolist())

    def _phase(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3, k) the sinusoids' phases at times `t_s` (n,)."""
        return 2 * np.pi * self.freq_hz[None] * np.asarray(t_s, dtype=float).reshape(-1, 1, 1) + self.phase[None]

    def orientation(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) orientation offsets (rotation vectors) at times `t_s` (n,)."""
        return (self.amplitude_rad[None] * np.sin(self._phase(t_s))).sum(2)

    def rate(self, t_s: np.ndarray) -> np.ndarray:
        """(n, 3) turn rates (rad/s) at times `t_s` (n,)."""
        return (self.amplitude_rad[None] * 2 * np.pi * self.freq_hz[None] * np.cos(self._phase(t_s))).sum(2)


STILL = Motion()


@dataclass(frozen=True)
class Rendered:
    """A rendered capture: the image (uint8/uint16, grey or Bayer raw) and its ground truth."""

    image: np.ndarray
    exposure: Exposure
    truth: list[dict]
    mosaic: str = "none"  # the Bayer pattern when `image` is a raw mosaic of white light
    motion: Motion = STILL  # the truth of the camera's motion during the capture
    gyro_radps: tuple[float, float, float] | None = None  # what the phone's gyroscope read of it, if logged
    gyro_samples: np.ndarray | None = None  # (n, 4) its samples over the readout: time (the t0_s clock), rates
    R_c_w: np.ndarray | None = None  # its own orientation, where it differs from its session's (a hand's tremor)
    t_c_w: np.ndarray | None = None  # its own position, where it differs from its session's (a walk)
    # (n, 4) a walking phone's accelerometer over its frame: time (the t0_s clock), linear acceleration (m/s^2,
    # gravity removed, camera frame); a session's captures' frames cover it end to end
    linear_accel_samples: np.ndarray | None = None


def _roi(cam: CameraModel, lum: SceneLuminaire, R_c_w: np.ndarray, t_c_w: np.ndarray, margin_px: int,
         motion: Motion = STILL, exposure_s: float = 0.0) -> tuple[int, int, int, int] | None:
    """Pixel box (x0, y0, x1, y1) holding the luminaire's emitting extent, or None when out of view; with
    `motion`, wherever it is from the first row's exposure to the last one's."""
    g = lum.geometry
    ext = lum.shape.extent
    ang = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    u, v, _ = g.axes
    P = g.centre_m + ext * g.radius_m * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
    if motion.still:
        Rs, ts = np.asarray(R_c_w, dtype=float)[None], np.asarray(t_c_w, dtype=float)[None]
    else:
        half = (cam.height_px - 1) / 2 * cam.shutter.row_time_s + exposure_s / 2
        Rs, ts = motion.poses(R_c_w, t_c_w, np.array([-half, 0.0, half]))
    uv = []
    for R, t in zip(Rs, ts, strict=True):
        P_c = cam.intrinsics.world_to_camera(P, R, t)
        if np.any(P_c[:, 2] <= 1e-3):
            return None
        uv.append(cam.distort(cam.intrinsics.project_camera(P_c)))
    uv = np.concatenate(uv)
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - margin_px
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + margin_px + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, cam.width_px), min(y1, cam.height_px)
    if x1 <= x0 or y1 <= y0:
        return None
    return int(x0), int(y0), int(x1), int(y1)


def plane_homography(cam: CameraModel, lum: Luminaire, R_c_w: np.ndarray, t_c_w: np.ndarray) -> np.ndarray:
    """H with (u, v, 1) ~ H (a, b, 1): luminaire-frame points (units of R) -> ideal pinhole pixels; for
    (n, 3, 3) orientations and (n, 3) positions, (n, 3, 3) homographies."""
    u, v, _ = lum.axes
    R_w_c = np.swapaxes(np.asarray(R_c_w, dtype=float), -1, -2)
    arm = lum.centre_m - np.asarray(t_c_w, dtype=float)
    cols = np.stack([R_w_c @ (lum.radius_m * u), R_w_c @ (lum.radius_m * v), (R_w_c @ arm[..., None])[..., 0]], -1)
    return cam.intrinsics.K @ cols


def _plane_coords(cam: CameraModel, lum: Luminaire, R_c_w: np.ndarray, t_c_w: np.ndarray,
                  uv_raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw pixels -> luminaire-frame (a, b) in units of R where each pixel's ray meets the luminaire plane.
    One pose, or (n, 3, 3) and (n, 3): one per image row, `uv_raw` then (n, k, 2), the k samples of each row."""
    n = 1 if np.ndim(R_c_w) == 2 else len(R_c_w)
    flat = uv_raw.reshape(-1, 2)
    uv = (cam.undistort(flat) if cam.has_distortion else flat).reshape(n, -1, 2)
    H = plane_homography(cam, lum, R_c_w, t_c_w).reshape(n, 3, 3)
    Hi = np.linalg.inv(H)
    x = uv[..., 0].astype(np.float32)
    y = uv[..., 1].astype(np.float32)
    h = Hi.astype(np.float32)[..., None]  # (n, 3, 3, 1): broadcast over each row's samples
    w = h[:, 2, 0] * x + h[:, 2, 1] * y + h[:, 2, 2]
    a = (h[:, 0, 0] * x + h[:, 0, 1] * y + h[:, 0, 2]) / w
    b = (h[:, 1, 0] * x + h[:, 1, 1] * y + h[:, 1, 2]) / w
    # the ray meets the plane in front of the camera where w has the sign it has at the centre's image
    w_centre = (Hi @ H[:, :, 2:3])[:, 2]  # H's last column is the centre's image
    return a.ravel(), b.ravel(), ((w * np.sign(w_centre)) > 0).ravel()


def _supersample(h: int, w: int, x0: int, y0: int, ss: int) -> np.ndarray:
    """Sub-pixel sample centres of a box, (h*ss*w*ss, 2) raw pixels, row-major by sub-row."""
    off = (np.arange(ss) + 0.5) / ss - 0.5
    xs = x0 + (np.arange(w)[:, None] + off[None, :]).ravel()
    ys = y0 + (np.arange(h)[:, None] + off[None, :]).ravel()
    X, Y = np.meshgrid(xs, ys)
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def _blur_steps(cam: CameraModel, lum: SceneLuminaire, t_c_w: np.ndarray, motion: Motion, exposure_s: float) -> int:
    """Instants an exposure is sampled at: enough that the image moves at most half a pixel between them."""
    if motion.still:
        return 1
    dist = max(float(np.linalg.norm(lum.geometry.centre_m - t_c_w)), 0.1)
    rad_per_s = np.linalg.norm(motion.omega_radps) + np.linalg.norm(motion.velocity_mps) / dist
    speed_px_s = cam.intrinsics.fx_px * rad_per_s
    return int(np.clip(np.ceil(speed_px_s * exposure_s / 0.5), 1, MAX_BLUR_STEPS))


MAX_BLUR_STEPS = 32  # instants per exposure: 16 px of motion blur sampled every half pixel


def _box_coords(cam: CameraModel, lum: SceneLuminaire, R_c_w: np.ndarray, t_c_w: np.ndarray,
                box: tuple[int, int, int, int], ss: int, motion: Motion, dt_s: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plane coordinates of a box's ss x ss samples, each row from its pose `dt_s` after its mid-exposure."""
    x0, y0, x1, y1 = box
    h, w = y1 - y0, x1 - x0
    uv = _supersample(h, w, x0, y0, ss)
    if motion.still:
        return _plane_coords(cam, lum.geometry, R_c_w, t_c_w, uv)
    rows = np.arange(y0, y1)
    Rs, ts = motion.poses(R_c_w, t_c_w, cam.shutter.from_middle_s(rows, cam.height_px) + dt_s)
    return _plane_coords(cam, lum.geometry, Rs, ts, uv.reshape(h, ss * w * ss, 2))


def luminaire_radiance(cam: CameraModel, lum: SceneLuminaire, R_c_w: np.ndarray, t_c_w: np.ndarray,
                       box: tuple[int, int, int, int], ss: int = 3, motion: Motion = STILL,
                       exposure_s: float = 0.0) -> np.ndarray:
    """(n_channels, h, w) per-channel radiance weights of the box's pixels (area-averaged over ss x ss); with
    `motion`, each row from its own pose, averaged over its exposure (motion blur)."""
    x0, y0, x1, y1 = box
    h, w = y1 - y0, x1 - x0
    steps = _blur_steps(cam, lum, t_c_w, motion, exposure_s)
    W = np.zeros((lum.shape.n_channels, h, w), dtype=np.float32)
    for k in range(steps):
        dt = ((k + 0.5) / steps - 0.5) * exposure_s
        a, b, front = _box_coords(cam, lum, R_c_w, t_c_w, box, ss, motion, dt)
        Wk = lum.shape.radiance(a, b, glow=False) * front.astype(np.float32)
        W += Wk.reshape(lum.shape.n_channels, h, ss, w, ss).mean(axis=(2, 4))
        if lum.shape.glow > 0:  # smooth: one sample per pixel is enough
            a1, b1, front1 = _box_coords(cam, lum, R_c_w, t_c_w, box, 1, motion, dt)
            W[0] += (lum.shape.glow_radiance(np.sqrt(a1 * a1 + b1 * b1)) * front1).reshape(h, w)
    return W / steps


def row_levels(cam: CameraModel, lum: SceneLuminaire, exposure: Exposure, rows: np.ndarray) -> np.ndarray:
    """(n_channels, len(rows)) mean lit level of each channel during each image row's exposure."""
    n = lum.shape.n_channels
    if lum.light is None:
        return np.ones((n, len(rows)))
    start = cam.shutter.row_start_s(rows, cam.height_px, exposure.t0_s) - lum.t_offset_s
    end = start + exposure.exposure_s
    return np.stack([lum.light.mean_level(start, end, 1 << k) for k in range(n)])


def _vignetting(cam: CameraModel, box: tuple[int, int, int, int]) -> np.ndarray | float:
    if cam.sensor.vignetting <= 0:
        return 1.0
    x0, y0, x1, y1 = box
    c = cam.intrinsics
    X, Y = np.meshgrid(np.arange(x0, x1) - c.cx_px, np.arange(y0, y1) - c.cy_px)
    r2 = (X**2 + Y**2) / (c.cx_px**2 + c.cy_px**2)
    return (1.0 - cam.sensor.vignetting * r2).astype(np.float32)


def _occluder_mask(scene: Scene, box: tuple[int, int, int, int]) -> np.ndarray | float:
    if scene.occluder_px is None:
        return 1.0
    x0, y0, x1, y1 = box
    m = np.ones((y1 - y0, x1 - x0), dtype=np.uint8)
    poly = np.round((np.asarray(scene.occluder_px, dtype=float) - [x0, y0]) * 16).astype(np.int32)
    cv2.fillPoly(m, [poly], 0, lineType=cv2.LINE_AA, shift=4)
    return m.astype(np.float32)


def _bloom(e: np.ndarray, full_well: float) -> np.ndarray:
    """Charge above the full well spills up and down its column into the neighbouring pixels."""
    excess = np.maximum(e - full_well, 0.0)
    if not excess.any():
        return e
    out = np.minimum(e, full_well)
    spill = excess / 2
    for direction in (1, -1):
        carry = spill.copy()
        for _ in range(64):
            carry = np.roll(carry, direction, axis=0)
            carry[0 if direction == 1 else -1] = 0.0
            room = np.maximum(full_well - out, 0.0)
            take = np.minimum(room, carry)
            out += take
            carry -= take
            if not carry.any():
                break
    return out


def render(cam: CameraModel, scene: Scene, R_c_w: np.ndarray, t_c_w: np.ndarray, exposure: Exposure,
           rng: np.random.Generator, weights: dict | None = None, raw: bool = False,
           motion: Motion = STILL) -> Rendered:
    """One capture: a grey DN image (white lamps: what a demosaiced sensor gives as luminance) + truth; with
    `raw` and a Bayer sensor, the raw mosaic instead (each site's response to white light, `cfa_response`).
    `motion`: the camera turning or moving during the capture; (R_c_w, t_c_w) is then its pose at the middle
    read row's mid-exposure.

    `weights`: a dict the caller keeps across captures of one scene and camera (a capture session): each
    luminaire's radiance weights depend on the pose (and motion and exposure) only, so they are computed once
    per pose, not per capture.
    """
    sen = cam.sensor
    H, W = cam.height_px, cam.width_px
    iso = exposure.iso_gain
    bg_e = scene.ambient_e_per_s * exposure.exposure_s
    mosaic = sen.bayer if raw else "none"
    cell = cfa_response(mosaic) if mosaic != "none" else np.ones((2, 2), dtype=np.float32)
    if sen.vignetting > 0 or mosaic != "none":
        e_bg = iso * bg_e * _vignetting(cam, (0, 0, W, H)) * site_tile(cell, 0, 0, H, W)
        dn = rng.standard_normal((H, W), dtype=np.float32)
        dn *= np.float32(sen.gain_dn_per_e) * np.sqrt(e_bg + sen.read_noise_e**2).astype(np.float32)
        dn += e_bg * sen.gain_dn_per_e + sen.black_level_dn
    else:
        dn = flat_background(H, W, iso * bg_e, sen, rng)
    blur_margin = int(np.ceil(4 * sen.blur_sigma_px)) + 2
    truth = []
    pose = np.asarray(R_c_w, dtype=float).tobytes() + np.asarray(t_c_w, dtype=float).tobytes()
    moving = (motion.key, exposure.exposure_s) if not motion.still else None  # the weights then depend on both
    for i, lum in enumerate(scene.luminaires):
        box = _roi(cam, lum, R_c_w, t_c_w, blur_margin, motion, exposure.exposure_s)
        truth.append(_truth(cam, lum, R_c_w, t_c_w, exposure, box))
        if box is None:
            continue
        key = (i, box, pose, moving)
        Wt = None if weights is None else weights.get(key)
        if Wt is None:
            Wt = luminaire_radiance(cam, lum, R_c_w, t_c_w, box, motion=motion, exposure_s=exposure.exposure_s)
            if weights is not None:
                weights[key] = Wt
        _render_box(cam, scene, lum, exposure, box, Wt, dn, rng, cell)
    return Rendered(dn if dn.dtype != np.float32 else _quantise(dn, sen), exposure, truth, mosaic, motion)


def _quantise(dn: np.ndarray, sen: Sensor) -> np.ndarray:
    np.clip(dn, 0, sen.max_dn, out=dn)
    return np.rint(dn, out=dn).astype(np.uint8 if sen.bit_depth == 8 else np.uint16)


def flat_background(H: int, W: int, e_mean: float, sen: Sensor, rng: np.random.Generator) -> np.ndarray:
    """The quantised DN of a flat, noisy background, sampled exactly (to 2^-16 in probability) from its
    discrete distribution: an order of magnitude faster than drawing a normal variate per pixel of a 13 MP
    frame, with the same histogram. A 16-bit uniform u picks the level from the inverse CDF; its high byte
    alone decides it except in the few 1/256 cells that hold a step of the CDF, where the low byte is drawn."""
    sigma_dn = np.sqrt(e_mean + sen.read_noise_e**2) * sen.gain_dn_per_e
    mean_dn = e_mean * sen.gain_dn_per_e + sen.black_level_dn
    levels = np.arange(max(int(mean_dn - 8 * sigma_dn) - 1, 0), min(int(mean_dn + 8 * sigma_dn) + 2, sen.max_dn) + 1)
    from scipy.stats import norm

    cdf = norm.cdf((levels + 0.5 - mean_dn) / max(sigma_dn, 1e-9))
    cdf[-1] = 1.0
    dtype = np.uint8 if sen.bit_depth == 8 else np.uint16
    table = levels[np.searchsorted(cdf, (np.arange(65536) + 0.5) / 65536)].astype(dtype).reshape(256, 256)
    split = (table != table[:, :1]).any(axis=1)  # high-byte cells that hold a CDF step
    hi = rng.integers(0, 256, (H, W), dtype=np.uint8)
    out = cv2.LUT(hi, np.ascontiguousarray(table[:, 0]))
    where = cv2.findNonZero(cv2.LUT(hi, split.astype(np.uint8))) if split.any() else None
    if where is not None:
        x, y = where.reshape(-1, 2).T
        out[y, x] = table[hi[y, x], rng.integers(0, 256, x.size, dtype=np.uint8)]
    return out


def _render_box(cam: CameraModel, scene: Scene, lum: SceneLuminaire, exposure: Exposure,
                box: tuple[int, int, int, int], Wt: np.ndarray, dn: np.ndarray, rng: np.random.Generator,
                cell: np.ndarray) -> None:
    """Electrons of one luminaire's box from its radiance weights `Wt` (over what is there already; `cell`: the
    colour filters' response per Bayer site, ones for a luminance image), then noise, well and DN, in place."""
    sen = cam.sensor
    x0, y0, x1, y1 = box
    L = row_levels(cam, lum, exposure, np.arange(y0, y1)).astype(np.float32)
    e = np.float32(lum.brightness_e_per_s * exposure.exposure_s) * np.einsum("khw,kh->hw", Wt, L)
    if sen.blur_sigma_px > 0:
        e = cv2.GaussianBlur(e, (0, 0), sen.blur_sigma_px, borderType=cv2.BORDER_REPLICATE)
    e = e * _occluder_mask(scene, box) * _vignetting(cam, box)
    if not (cell == 1).all():  # optics first (blur), then the colour filter of each site
        e = e * site_tile(cell, x0, y0, y1 - y0, x1 - x0)
    gain = sen.gain_dn_per_e * exposure.iso_gain
    # what the box holds already (background, overlapping lamps), back in electrons at this ISO
    e += np.maximum((dn[y0:y1, x0:x1].astype(np.float32) - sen.black_level_dn) / gain, 0.0)
    e = e * np.float32(exposure.iso_gain)
    well = np.float32(sen.full_well_e)
    if sen.bloom:
        e = _bloom(e, well)
    np.minimum(e, well, out=e)
    noise = rng.standard_normal(e.shape, dtype=np.float32) * np.sqrt(e + sen.read_noise_e**2)
    box_dn = (e + noise) * np.float32(sen.gain_dn_per_e) + sen.black_level_dn
    dn[y0:y1, x0:x1] = box_dn if dn.dtype == np.float32 else _quantise(box_dn, sen)


def _truth(cam: CameraModel, lum: SceneLuminaire, R_c_w: np.ndarray, t_c_w: np.ndarray, exposure: Exposure,
           box: tuple[int, int, int, int] | None) -> dict:
    """Ground truth of one luminaire in one capture: G', M', the rim (px), rows spanned, first row time."""
    g = lum.geometry
    rim = cam.project(g.rim(np.linspace(0, 2 * np.pi, 64, endpoint=False)), R_c_w, t_c_w)
    pts = {k: cam.project(v[None], R_c_w, t_c_w)[0].tolist() for k, v in (("G", g.centre_m), ("M", g.mark))}
    inside = cam.intrinsics.inside(rim)
    return {"id": g.id, "in_view": box is not None, "whole": bool(box is not None and inside.all()),
            "box_px": list(box) if box else None, "G_px": pts["G"], "M_px": pts["M"],
            "rim_px": np.round(rim, 3).tolist(), "rows": float(np.ptp(rim[:, 1])),
            "first_row_start_s": float(cam.shutter.row_start_s(np.array([max(rim[:, 1].min(), 0)]),
                                                               cam.height_px, exposure.t0_s)[0])}
