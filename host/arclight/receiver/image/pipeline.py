"""Stage 8, pipeline: captures of one pose -> luminaires tracked over captures -> `Observations`.

A `Capture` (a loaded image, the camera, its first row's time, its exposure) goes in; per capture each region
is matched to a luminaire track by position (the pose is the same for the captures of one fix, as in the
V-PA prototype's dual exposure). Short exposures feed the fringe decoder (IDs, records) or the frequency
estimator; long exposures give the rim and the strips. `observations()` turns the tracks into the
positioning input, with a confidence and the reasons for what is missing, per luminaire.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from arclight.camera.model import CameraModel, Shutter
from arclight.geometry.conics import (
    ConicFitError,
    Ellipse,
    conic_to_ellipse,
    ellipse_centre,
    fit_conic,
    fit_conic_robust,
    sampson_distance,
)
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.protocol.record import LocationRecord
from arclight.receiver.codebook import Codebook
from arclight.receiver.folding import BeaconFold
from arclight.receiver.fringes import CaptureDecode, LuminaireTrack, decode_rows
from arclight.receiver.image.frequency import FrequencyEstimate, estimate_frequency
from arclight.receiver.image.fringe import (
    DEFAULT_CHIP_RATE,
    candidate_rows_per_chip,
    chip_matched,
    duty_balanced,
    row_signal,
)
from arclight.receiver.image.load import LoadedImage, srgb_to_linear
from arclight.receiver.image.mosaic import balance, site_gains
from arclight.receiver.image.motion import derotate, turn_of
from arclight.receiver.image.outline import rim_and_ramp, rim_from_rows
from arclight.receiver.image.patterns import PatternTrack, line_meets_conic, lit_strips
from arclight.receiver.image.regions import Region, RegionParams, find_regions
from arclight.receiver.timeline import CycleStitcher

BEACON_CHIPS = 56  # a short beacon with its delimiter (SPEC §2.2)
MIN_ROWS_PER_CHIP = 1.0  # below one row per chip the sequence detector cannot tell the chips apart
FREQ_MATCH_TOL = 0.03  # a measured frequency names the map lamp within 3 % (real lamps drift)
LONG_EXPOSURE_MIN_S = 0.5e-3  # at least this long: fringes are averaged out, the capture is for geometry
G_MAX_OFFSET = 0.25  # G' lies this close to the rim ellipse's centre (in minor semi-axes): perspective moves it less
MIN_MINOR_SEMI_AXIS_PX = 3.0  # thinner rims are not used: rendered S1 rims are within 0.04 px of the truth
# down to a minor semi-axis of 4 px (146 rims, 1 px blur), none thinner was tested
# a long exposure whose rim's ramp is wider (`rim_and_ramp`: a motion blur of about 8 px, S2's lamps walked at
# 0.6 m/s in 6.67 ms) gives no G' or M': the strips' model has no motion blur, and on walks at 1-1.5 m/s its G'
# was 0.45-1.3 px rms off along the motion (the fit claiming 0.15); the rims carry the fix
MAX_PATTERN_RAMP_PX = 4.0


@dataclass(frozen=True)
class Capture:
    """One image as the receiver takes it: pixels, camera, first read row's exposure start, exposure."""

    image: LoadedImage
    camera: CameraModel
    t0_s: float = 0.0
    exposure_s: float | None = None  # None: the camera's; decides long (geometry) or short (fringes)
    timed: bool = True  # t0_s to a row time (a sidecar's, the frame clock's); False: a photo's EXIF, ms at best
    accelerometer_mps2: np.ndarray | None = None  # the phone's reading at the capture, camera frame (GOPA tilt)
    gyro_radps: np.ndarray | None = None  # the phone's turn rate during the capture, camera frame (`motion`)
    offset_rad: np.ndarray | None = None  # its orientation about its session's mean, estimated (`motion`)
    gyro_samples: np.ndarray | None = None  # (n, 4): time (s, the t0_s clock), rates; over the readout
    turn_accel_radps2: np.ndarray | None = None  # the rate's change over the readout, estimated
    # (n, 4) a walking phone's linear acceleration (gravity removed) over its frame: time (the t0_s clock),
    # m/s^2 in the camera frame (`positioning.walk.Inertial`)
    linear_accel_samples: np.ndarray | None = None

    @property
    def exposure(self) -> float:
        """Its exposure (s): the one it was taken with, else the camera's."""
        return self.exposure_s if self.exposure_s is not None else self.camera.shutter.exposure_s

    @property
    def is_long(self) -> bool:
        """A geometry capture (long exposure) rather than a fringe capture."""
        return self.exposure >= LONG_EXPOSURE_MIN_S

    @property
    def reference_s(self) -> float:
        """Its reference time: the middle read row's mid-exposure, where a moving camera's pose is the capture's
        (`Shutter.middle_start_s`)."""
        cam = self.camera
        return cam.shutter.middle_start_s(cam.height_px, self.t0_s) + self.exposure / 2


@dataclass
class Track:
    """One luminaire followed over the captures of a fix."""

    centroid_px: np.ndarray  # where it was first seen (its report's)
    radius_px: float
    last_px: np.ndarray | None = None  # where it was seen last: a walk moves a lamp by most of a radius a frame
    last_t: float | None = None  # ... and when (its capture's first-row time)
    fringe: LuminaireTrack = field(default_factory=LuminaireTrack)
    patterns: PatternTrack = field(default_factory=PatternTrack)
    rim_long: list[np.ndarray] = field(default_factory=list)
    rim_long_capture: list[int] = field(default_factory=list)  # each rim's capture (the receiver's count)
    # every long capture's rim and strips, for a fix per capture (`capture_view`: a walk's)
    seen_long: dict[int, tuple[np.ndarray, list]] = field(default_factory=dict)
    rim_short: list[np.ndarray] = field(default_factory=list)
    freqs: list[FrequencyEstimate] = field(default_factory=list)
    fringe_crops: list = field(default_factory=list)  # (crop, level per crop row, contiguous level, camera)
    finished: bool = False
    rows_per_chip: float = 2.0
    chip_rate_hz: float = DEFAULT_CHIP_RATE  # the rate its fringes are read at first (the site's, if told)
    rows: int = 0
    short_captures: int = 0
    long_captures: int = 0
    touches_edge: bool = False

    def __post_init__(self) -> None:
        if self.last_px is None:
            self.last_px = self.centroid_px

    @property
    def record(self) -> LocationRecord | None:
        """The whole location record, once assembled."""
        return self.fringe.record

    @property
    def beacon_id(self) -> int | None:
        """The ID the fringes carry (beacons or the record)."""
        return self.fringe.luminaire_id

    def static_fringes(self) -> bool:
        """Its rows the same in every fringe capture (median correlation over STATIC_CORRELATION): a pattern on
        the lamp (strips, a diffuser's texture), not light that changes in time, which differs from capture to
        capture (chips) or moves along the rows (a tone asynchronous to the frames)."""
        signals = [(crop.y0 + np.arange(len(full)), full) for crop, full, _l, _c in self.fringe_crops]
        corr = []
        for i in range(len(signals)):
            for j in range(i + 1, len(signals)):
                (ra, a), (rb, b) = signals[i], signals[j]
                common, ia, ib = np.intersect1d(ra, rb, return_indices=True)
                x, y = a[ia], b[ib]
                ok = np.isfinite(x) & np.isfinite(y)
                if ok.sum() < MIN_STATIC_ROWS:
                    continue
                x, y = x[ok] - x[ok].mean(), y[ok] - y[ok].mean()
                den = float(np.sqrt((x @ x) * (y @ y)))
                corr.append(float(x @ y) / den if den > 0 else 1.0)
        return bool(corr) and float(np.median(corr)) > STATIC_CORRELATION

    def frequency(self) -> float | None:
        """Median frequency over the captures (Hz) when it is a steady tone (a frequency beacon), else None:
        one capture needs a clean peak (> 25 dB), several must agree within 1 % and differ as a tone's rows do
        (`static_fringes`: a lamp's pattern gives the same peak in every capture)."""
        if not self.freqs or self.static_fringes():
            return None
        f = np.array([e.freq_hz for e in self.freqs])
        med = float(np.median(f))
        if len(f) == 1:
            return med if self.freqs[0].snr_db > 25 else None
        return med if np.ptp(f) / med < 0.01 else None


TRACK_MATCH_RADII = 1.5  # a region joins the nearest track within this many radii of where the track's last region
# is predicted to be now (a fringe capture's region sits apart from a long one's; lamps do not overlap, so
# another's centre is two radii away. 0.5 before tremor was rendered, 1.0 before walks, of the last region itself
# before the image's motion was predicted: a 1.5 m/s walk moves S2's lamps 1.4 radii a frame, and 6 lamps had
# split into 19 tracks)
TRACK_MAX_STEP_RADII = 3.0  # the furthest a lamp is taken to move between sightings in the image motion's vote
TRACK_VOTE_RADII = 0.5  # a region agrees with an image motion that puts a track's lamp within this of it
STATIC_CORRELATION = 0.9  # fringe captures' rows more alike than this are a pattern on the lamp, not its light
MIN_STATIC_ROWS = 20  # rows two fringe captures must share to be compared


@dataclass(frozen=True)
class ReceiverParams:
    """Image receiver settings; defaults in one place."""

    regions: RegionParams = RegionParams()
    chip_rates: tuple[float, ...] = ()  # empty: SPEC's default rate, then the run-length estimate
    rim_rays: int = 180
    max_long_captures: int = 4  # rim points pooled from at most this many long exposures
    sequence_detector: bool = True  # while a luminaire's ID or record is missing (receiver.sequence)
    max_fringe_crops: int = 3  # fringe crops kept per track for the frequency and fringe-only rims
    # the site's schedule (burst, chunk, rate) as provisioned: with burst >= 9 cut beacons are completed (SPEC
    # §3.4 long bursts); and captures are placed on the cycle by their times (receiver.timeline)
    schedule: tuple[int, int, int] | tuple[int, int, int, str] | None = None  # (..., record) v1.4
    # the site's map as light (SPEC §3.5, `Codebook.from_map` with the schedule): names a luminaire from any
    # stretch of its cycle, not only from a whole beacon or fragment 0
    codebook: Codebook | None = field(default=None, compare=False)

    @property
    def long_burst(self) -> bool:
        """The site sends SPEC §3.4 long bursts."""
        return self.schedule is not None and self.schedule[0] >= 9

    @property
    def rates(self) -> tuple[float, ...]:
        """Chip rates to try first: those given, else the site's provisioned rate, else SPEC's default."""
        return self.chip_rates or (float(self.schedule[2]) if self.schedule is not None else DEFAULT_CHIP_RATE,)


class ImageReceiver:
    """Feed captures of one pose with `add`; read `tracks` and `observations()`."""

    def __init__(self, params: ReceiverParams = ReceiverParams()) -> None:
        self.params = params
        self.tracks: list[Track] = []
        self.timing_ms: dict[str, float] = {}
        self.camera: CameraModel | None = None
        self.times: list[float] = []  # each capture's first-row time (s) as added: a rim's capture is its index
        self.fringe_added = 0  # ... of them fringe (short-exposure) captures
        self.turns: dict | None = None  # what a turn correction did (`commands.imaging.correct_turns`), if any
        self.gyro_corrected: set[int] = set()  # the captures whose points a gyroscope reading corrected

    def _time(self, stage: str, t0: float) -> float:
        t1 = time.perf_counter()
        self.timing_ms[stage] = self.timing_ms.get(stage, 0.0) + 1e3 * (t1 - t0)
        return t1

    def _image_velocity(self, centres: np.ndarray, t_s: float) -> np.ndarray:
        """The lamps' common motion in the image (px/s) from their tracks' last sightings to a capture at `t_s`
        whose regions are at `centres` (n, 2): of every region's displacement from every track within
        TRACK_MAX_STEP_RADII, the one most regions agree with (TRACK_VOTE_RADII; ties: the slowest). Zero when
        fewer than two agree: a lone lamp is matched where it was."""
        tracks = [tr for tr in self.tracks if tr.last_t is not None and t_s > tr.last_t]
        if len(centres) < 2 or len(tracks) < 2:
            return np.zeros(2)
        last = np.array([tr.last_px for tr in tracks], dtype=float)
        dt = np.array([t_s - tr.last_t for tr in tracks])
        rad = np.array([tr.radius_px for tr in tracks])
        d = centres[:, None, :] - last[None]  # (regions, tracks, 2)
        cands = (d / dt[None, :, None])[np.linalg.norm(d, axis=2) <= TRACK_MAX_STEP_RADII * rad[None]]
        if not len(cands):
            return np.zeros(2)
        pred = last[None] + cands[:, None, :] * dt[None, :, None]  # (candidates, tracks, 2)
        off = np.linalg.norm(centres[None, :, None, :] - pred[:, None], axis=3)  # (candidates, regions, tracks)
        support = np.any(off < TRACK_VOTE_RADII * rad[None, None], axis=2).sum(axis=1)
        best = np.lexsort((np.linalg.norm(cands, axis=1), -support))[0]
        return cands[best] if support[best] >= 2 else np.zeros(2)

    def _track_for(self, region: Region, v_px_s: np.ndarray, t_s: float) -> Track:
        """The track of the luminaire a region shows: the nearest whose last region, moved on by the image's
        motion `v_px_s` to `t_s` (`_image_velocity`), is within TRACK_MATCH_RADII radii of it (lamps' images do
        not overlap, so their centres are two radii apart; a hand's tremor moves a lamp by tens of pixels
        between captures, a walk at 1.5 m/s by 1.4 radii), else a new one. The track then follows the region."""
        c = region.centroid_px
        r = float(np.sqrt(region.area_px / np.pi))

        def predicted(tr: Track) -> np.ndarray:
            return tr.last_px if tr.last_t is None else tr.last_px + v_px_s * (t_s - tr.last_t)

        near = [(d, i) for i, tr in enumerate(self.tracks)
                if (d := float(np.linalg.norm(predicted(tr) - c))) < TRACK_MATCH_RADII * max(tr.radius_px, r)]
        if near:
            tr = self.tracks[min(near)[1]]
            tr.last_px, tr.last_t = c, t_s
            return tr
        tr = Track(c, r, last_px=c, last_t=t_s)
        if self.params.schedule is not None:
            tr.fringe.cycle = CycleStitcher.for_schedule(*self.params.schedule)
        tr.fringe.codebook = self.params.codebook
        if self.params.long_burst:
            tr.fringe.fold = BeaconFold(tr.fringe.cycle.chip_period_s)
        self.tracks.append(tr)
        return tr

    def add(self, cap: Capture) -> None:
        """Decode one capture into the tracks (regions on the stored pixels, everything else per region crop)."""
        self.camera = self.camera or cap.camera
        self.fringe_added += not cap.is_long
        self.times.append(cap.t0_s)
        if turn_of(cap) is not None:
            self.gyro_corrected.add(len(self.times) - 1)
        t = time.perf_counter()
        regions = find_regions(cap.image.grey, self.params.regions)
        gains = None
        if cap.camera.sensor.bayer != "none" and regions:  # a raw mosaic of white lamps is balanced per site
            gains = site_gains(cap.image.grey, regions, cap.camera.sensor.bayer, cap.camera.sensor.black_level_dn,
                               0.98 * cap.image.max_dn)
        t = self._time("regions", t)
        v_img = self._image_velocity(np.array([rg.centroid_px for rg in regions], dtype=float).reshape(-1, 2),
                                     cap.t0_s)
        for region in regions:
            tr = self._track_for(region, v_img, cap.t0_s)
            tr.touches_edge |= region.touches_edge
            crop = region_crop(cap, region, gains)
            if cap.is_long:
                self._add_long(tr, crop, cap)
            else:
                self._add_short(tr, crop, cap)
        self._time("luminaires", t)

    def _add_short(self, tr: Track, crop: RegionCrop, cap: Capture) -> None:
        cam = cap.camera
        sig = row_signal(crop.pixels, crop.region, cam.shutter, cam.height_px, row0=crop.y0)
        rows, level = sig.contiguous()
        tr.short_captures += 1
        tr.rows = max(tr.rows, len(rows))
        tr.chip_rate_hz = self.params.rates[0]
        tr.rows_per_chip = 1.0 / (tr.chip_rate_hz * cam.shutter.row_time_s)
        # chips are placed on a schedule's cycle by their time (SPEC §3.4): only a time good to a chip places them
        t_start = (float(cam.shutter.row_start_s(rows[:1], cam.height_px, cap.t0_s)[0])
                   if len(rows) and cap.timed else None)
        # the sequence detector (costly) only while the luminaire still lacks its ID or record; on a long-burst
        # site only while it lacks its ID (the record comes from the site's map: SPEC §3.4's cycle is seconds)
        wants_record = tr.record is None and not self.params.long_burst
        sequence = self.params.sequence_detector and (tr.beacon_id is None or wants_record)
        tr.fringe.add(decode_fringes(level, cam.shutter, self.params.rates, t_start, sequence,
                                     self.params.long_burst))
        if len(tr.fringe_crops) < self.params.max_fringe_crops:  # for the frequency and the rim, if needed
            full = np.full(crop.pixels.shape[0], np.nan)
            full[sig.rows - crop.y0] = sig.level
            tr.fringe_crops.append((crop, full, level, cam))

    def _add_long(self, tr: Track, crop: RegionCrop, cap: Capture) -> None:
        tr.long_captures += 1
        sat = crop.saturation_dn
        t = time.perf_counter()
        rim, ramp_px = rim_and_ramp(crop.pixels, crop.region, self.params.rim_rays, saturation_dn=sat)
        rim = crop.to_ideal(rim)
        k = len(self.times) - 1
        if len(tr.rim_long) < self.params.max_long_captures:
            tr.rim_long.append(rim)
            tr.rim_long_capture.append(k)
        tr.seen_long[k] = (rim, [])
        if len(rim) >= 5:
            try:
                conic = fit_conic(rim)
            except (ConicFitError, np.linalg.LinAlgError):
                return
            t = self._time("outline", t)
            if ramp_px > MAX_PATTERN_RAMP_PX:  # blurred by a walk: no strips (MAX_PATTERN_RAMP_PX)
                return
            strips = lit_strips(crop.pixels, crop.region, conic, crop.camera.sensor.blur_sigma_px,
                                to_ideal=crop.to_ideal)
            tr.patterns.add(strips)
            tr.seen_long[k] = (rim, strips)
            self._time("patterns", t)

    def _finish_fringes(self, tr: Track) -> None:
        """Lazily, for tracks that need them: the frequency of undecoded fringes, and rims from fringe rows."""
        if tr.finished:
            return
        tr.finished = True
        for crop, full, _level, cam in tr.fringe_crops:
            if tr.beacon_id is None and tr.record is None:
                chord = np.zeros(len(full))  # the lamp's pixels per crop row: its rim's rows are left out
                y0, y1 = crop.region.box[1], crop.region.box[3]
                chord[y0:y1] = crop.region.mask.sum(1)
                f = estimate_frequency(full, cam.shutter.row_time_s, chord_px=chord)
                if f is not None and f.snr_db > 15:
                    tr.freqs.append(f)
            if not tr.rim_long:
                tr.rim_short.append(crop.to_ideal(rim_from_rows(crop.pixels, crop.region, full)))

    def long_captures(self) -> list[int]:
        """The long (geometry) captures any luminaire was seen in, in order (the receiver's count)."""
        return sorted({k for tr in self.tracks for k in tr.seen_long})

    def capture_view(self, k: int) -> ImageReceiver:
        """This receiver as if long capture k were its only geometry capture: the luminaires it shows, each with
        its rim and strips from k alone (G' from its two strips; M' needs both patterns), its ID and record as
        every capture decoded them. A walking phone's fix per long exposure: its long exposures are a frame's
        walk apart, so their rims do not pool."""
        for tr in self.tracks:
            self._finish_fringes(tr)  # on the tracks themselves: the view's copies share their lists
        view = ImageReceiver(self.params)
        view.camera, view.times, view.fringe_added = self.camera, self.times, self.fringe_added
        view.gyro_corrected = self.gyro_corrected
        for tr in self.tracks:
            if k in tr.seen_long:
                rim, strips = tr.seen_long[k]
                patterns = PatternTrack()
                if strips:
                    patterns.add(strips)
                view.tracks.append(replace(tr, rim_long=[rim], rim_long_capture=[k], rim_short=[],
                                           patterns=patterns, seen_long={k: tr.seen_long[k]}))
        return view

    def observations(self, pixel_sigma_px: float | None = None) -> tuple[Observations, list[dict]]:
        """Observations of every identified luminaire, and a report line per track (id, confidence, why)."""
        if self.camera is None:
            raise ValueError("no capture was added")
        lobs, report = [], []
        for tr in self.tracks:
            self._finish_fringes(tr)
            entry = _track_report(tr, self.fringe_added)
            report.append(entry)
            lid = entry["id"]
            if lid is None:
                continue
            contour, sigma, conic = _contour(tr)
            entry["rim_points"] = int(len(contour))
            entry["rim_rms_px"] = sigma
            points: dict[str, np.ndarray] = {}
            if len(contour) >= 5:
                conic = conic if conic is not None else fit_conic(contour)
                el = _rim_ellipse(conic)
                if el is None or el.b < MIN_MINOR_SEMI_AXIS_PX:
                    thin = 0.0 if el is None else el.b
                    entry["why_not_used"] = (f"seen nearly edge-on: its rim is {2 * thin:.0f} px across, too thin for "
                                             "an outline without bias (blur and glow move it by a pixel)")
                    continue
                g = tr.patterns.centre()
                if g is not None and not _near_centre(g, el):
                    entry["dropped"] = "G' (the strips' lines meet away from the rim's centre)"
                    g = None
                if g is not None:
                    points["G"] = g
                    n = tr.patterns.north()
                    if n is not None:
                        m = line_meets_conic(n, conic)
                        if m is not None:
                            points["M"] = m
            entry["points"] = sorted(points)
            complete = not tr.touches_edge and len(contour) >= 5
            rec = tr.record
            lobs.append(LuminaireObservation(
                str(lid), contour, points, complete=complete if complete else None,
                centroid_px=None if len(contour) >= 5 else tr.centroid_px,
                record_centre_m=None if rec is None else np.array(rec.G_mm, dtype=float) / 1e3))
            entry["confidence"] = _confidence(tr, len(contour))
        sig = pixel_sigma_px
        if sig is None:
            rms = [e["rim_rms_px"] for e in report if e.get("rim_rms_px")]
            sig = float(np.median(rms)) if rms else 1.0
        return Observations(self.camera.intrinsics, tuple(lobs), pixel_sigma_px=max(sig, 0.05)), report


def decode_fringes(level: np.ndarray, shutter: Shutter, chip_rates: tuple[float, ...] = (),
                   t_start_s: float | None = None, sequence: bool = True, long_burst: bool = False) -> CaptureDecode:
    """One region's row signal -> its frames over the chip clocks and equalisers tried: the 1-D receiver with
    the exposure's timing (threshold and, with `sequence`, the sequence detector, whose chips feed the track's
    fragment stitcher), then the chip-matched and duty-balanced signals. Every frame passed its CRC.
    `long_burst`: the site sends SPEC §3.4 long bursts (cut beacons are completed)."""
    rpcs = candidate_rows_per_chip(shutter, level, chip_rates)
    if sequence:
        timed = decode_rows(level, rpcs[0], t_exp_s=shutter.exposure_s, t_row_s=shutter.row_time_s,
                            t_start_s=t_start_s, long_burst=long_burst)
    else:
        timed = decode_rows(level, rpcs[0], long_burst=long_burst)
    frames = list(timed.frames)
    for k, rpc in enumerate(rpcs):
        tries = [(chip_matched(level, rpc, shutter), rpc), (duty_balanced(level, 4), 4 * rpc)]
        if k > 0:
            tries.insert(0, (level, rpc))
        for signal, spc in tries:
            if signal is not None:
                frames += decode_rows(signal, spc, long_burst=long_burst).frames
    seen: dict = {}
    for f in frames:
        seen.setdefault((f.frame_type, f.payload, f.short), f)
    return replace(timed, frames=tuple(seen.values()))


@dataclass(frozen=True)
class RegionCrop:
    """One region's pixels as float32 linear DN, with the region in crop coordinates and the crop's offset."""

    pixels: np.ndarray
    region: Region
    x0: int
    y0: int
    camera: CameraModel
    saturation_dn: float
    turn: Callable[[np.ndarray], np.ndarray] | None = None
    offset_rad: np.ndarray | None = None

    def to_ideal(self, uv_crop: np.ndarray) -> np.ndarray:
        """Crop pixels -> ideal (undistorted) image pixels; with a gyroscope reading, as the capture's middle
        read row's orientation would have seen them (the rolling-shutter correction, `motion.derotate`)."""
        uv = np.asarray(uv_crop, dtype=float).reshape(-1, 2) + np.array([self.x0, self.y0], dtype=float)
        ideal = self.camera.undistort(uv)
        if self.turn is None and self.offset_rad is None:
            return ideal
        return derotate(self.camera, ideal, uv[:, 1], self.turn, self.offset_rad)


def region_crop(cap: Capture, region: Region, gains: np.ndarray | None = None) -> RegionCrop:
    """The region's pixels, linearised (sRGB undone where the sensor says so; a raw mosaic, linear already,
    balanced by its site `gains`), in crop coordinates."""
    x0, y0, x1, y1 = region.box
    pix = cap.image.grey[y0:y1, x0:x1].astype(np.float32)
    bg, noise, sat = region.background_dn, region.noise_dn, 0.98 * cap.image.max_dn
    if gains is not None:
        pix = balance(pix, gains, x0, y0, cap.camera.sensor.black_level_dn)
    elif cap.camera.sensor.transfer == "srgb":
        pix = srgb_to_linear(pix, cap.image.max_dn)
        lin = srgb_to_linear(np.array([bg, bg + noise, sat], dtype=np.float32), cap.image.max_dn)
        bg, noise, sat = float(lin[0]), max(float(lin[1] - lin[0]), 1e-3), float(lin[2])
    local = Region((0, 0, x1 - x0, y1 - y0), region.mask, bg, noise, region.touches_edge)
    return RegionCrop(pix, local, x0, y0, cap.camera, sat, turn_of(cap), cap.offset_rad)


def _rim_ellipse(conic: np.ndarray) -> Ellipse | None:
    """The rim's ellipse, None when the conic is not one."""
    try:
        return conic_to_ellipse(conic)
    except ConicFitError:
        return None


def _near_centre(g: np.ndarray, el: Ellipse) -> bool:
    """Whether G' is where a disc's projected centre can be: near the centre of its rim's ellipse."""
    return bool(np.hypot(g[0] - el.x0, g[1] - el.y0) < G_MAX_OFFSET * el.b)


def _contour(tr: Track) -> tuple[np.ndarray, float | None, np.ndarray | None]:
    """Pooled rim points (long exposures if any, else fringe rows), outliers dropped by a robust ellipse; the
    points kept, their rms distance from it (px) and the ellipse (a conic), None where too few points."""
    parts = tr.rim_long if any(len(r) for r in tr.rim_long) else tr.rim_short
    pts = np.concatenate([p for p in parts if len(p)], axis=0) if any(len(p) for p in parts) else np.zeros((0, 2))
    if len(pts) < 8:
        return pts, None, None
    try:
        conic, inl = fit_conic_robust(pts, threshold=2.0, iterations=100)
    except ConicFitError:
        return pts[:0], None, None
    kept = pts[inl]
    d = sampson_distance(conic, kept)
    # pooled captures: each point is the mean-free rim of one capture; sigma per point
    return kept, float(np.sqrt(np.mean(d**2))), conic


def _confidence(tr: Track, n_rim: int) -> float:
    """0..1: agreement of the beacons seen, and enough rim to fit."""
    ids = tr.fringe.ids
    agree = max(ids.values()) / sum(ids.values()) if ids else (1.0 if tr.record else 0.5)
    return round(float(agree * _rim_share(n_rim)), 3)


def _rim_share(n_rim: int) -> float:
    """0.5..1: enough rim points to fit an outline (60 and more count fully)."""
    return 0.5 + 0.5 * min(n_rim / 60.0, 1.0)


def _track_report(tr: Track, fringe_captures: int = 0) -> dict:
    """What one track gave and, if no ID, why (in words a user understands)."""
    entry: dict = {"centroid_px": np.round(tr.centroid_px, 1).tolist(), "rows": tr.rows,
                   "rows_per_chip": round(tr.rows_per_chip, 3),
                   "short_captures": tr.short_captures, "long_captures": tr.long_captures,
                   "beacon_id": tr.beacon_id, "record": tr.record is not None, "freq_hz": tr.frequency()}
    if tr.fringe.map_ids:
        entry["captures_named_by_map"] = tr.fringe.map_ids  # SPEC §3.5: chips matched to the map's light
    entry["id"] = tr.beacon_id if tr.beacon_id is not None else (tr.record.luminaire_id if tr.record else None)
    if entry["id"] is None:
        entry["why"] = _why_no_id(tr, fringe_captures)
    return entry


WASHED_OUT_CHIPS = 3.0  # a fringe exposure this many chips long averages Manchester's chips out (S2 at 50 kchips/s:
# all six luminaires named up to 50 us, 2.5 chips; five of six at 60 us)
NOT_OURS = "not an arclight luminaire's (Manchester chips keep one lit half the time in every capture)"


def _why_no_id(tr: Track, fringe_captures: int = 0) -> str:
    """Why a track has no ID, in words a user understands (`fringe_captures`: how many the receiver took)."""
    if tr.short_captures == 0:
        return "no fringe (short-exposure) capture of it: IDs come from fringes"
    if tr.short_captures < fringe_captures and tr.long_captures and not tr.touches_edge:
        return (f"lit in only {tr.short_captures} of {fringe_captures} fringe captures, though in view: a lamp "
                f"whose light pulses (PWM dimming, mains flicker), {NOT_OURS}")
    if tr.short_captures >= 2 and tr.static_fringes():
        return (f"its rows show the same pattern in all {tr.short_captures} fringe captures: no chips (a lamp lit "
                "steadily or pulsing slowly, not an arclight luminaire; or one whose controller does not send)")
    f = tr.frequency()
    manchester = f is not None and abs(f / (tr.chip_rate_hz / 2) - 1) < 0.02  # the chips' own fundamental
    if f is not None and not manchester:
        return f"frequency beacon at {f:.1f} Hz: needs a map with freq_hz to be identified"
    chip_s = 1.0 / tr.chip_rate_hz
    exposures = [cam.shutter.exposure_s for _crop, _full, _level, cam in tr.fringe_crops]
    if exposures and min(exposures) >= WASHED_OUT_CHIPS * chip_s:
        return (f"the fringe captures' exposure ({1e6 * min(exposures):.0f} us) spans {min(exposures) / chip_s:.1f} "
                f"chips of {1e6 * chip_s:.0f} us: it averages them out; set it to {0.5e6 * chip_s:.0f} us, half a chip "
                "(a camera app's manual or pro mode: auto-exposure picks milliseconds under a bright lamp)")
    if tr.rows_per_chip < MIN_ROWS_PER_CHIP:
        return (f"{tr.rows_per_chip:.1f} rows per chip: the chips ({1e6 / tr.chip_rate_hz:.0f} us) are too short "
                f"for this camera's rows; fringes need at least {MIN_ROWS_PER_CHIP} rows per chip (a lower `rate`, "
                "or a camera with shorter rows)")
    beacon_rows = BEACON_CHIPS * tr.rows_per_chip
    hint = ("" if tr.fringe.cycle is not None else "; a site on long bursts (SPEC §3.4) completes cut beacons "
            "across captures when the receiver is given its schedule as provisioned (--schedule)")
    if tr.rows >= 1.2 * beacon_rows:  # a beacon fits with room to spare: the clock, not the size, is off
        hint += ("; it spans more than a beacon, so the camera's row time or the chip rate may be off: `arclight "
                 "row-time` measures the row time from these captures")
    return (f"spans {tr.rows} rows: none of {tr.short_captures} fringe captures held a whole beacon "
            f"({BEACON_CHIPS} chips = {beacon_rows:.0f} rows at {tr.rows_per_chip:.1f} rows per chip, which must "
            f"fall between the other frames){hint}")


def identify_frequencies(report: list[dict], obs: Observations, tracks: list[Track],
                         lum_map: LuminaireMap) -> Observations:
    """Give frequency-beacon tracks the map ID whose freq_hz matches; returns the observations with them."""
    lobs = list(obs.luminaires)
    for entry, tr in zip(report, tracks, strict=True):
        if entry["id"] is not None or tr.frequency() is None:
            continue
        lamp = lum_map.by_frequency(tr.frequency(), rel_tol=FREQ_MATCH_TOL)
        lid = None if lamp is None else lamp.id
        if lid is None:
            near = [f"{m.id} ({m.freq_hz:g} Hz)" for m in lum_map.frequency_matches(tr.frequency(), FREQ_MATCH_TOL)]
            entry["why"] = (f"frequency {tr.frequency():.1f} Hz lies between {' and '.join(near)}: names neither"
                            if near else f"frequency {tr.frequency():.1f} Hz matches no map luminaire's freq_hz "
                            "within 3 %")
            continue
        entry["id"], entry["id_from"] = lid, "frequency"
        entry.pop("why", None)
        contour, _, _ = _contour(tr)
        # how far inside the match tolerance, and enough rim to fit (as _confidence for beacons)
        off = abs(tr.frequency() / lamp.freq_hz - 1) / FREQ_MATCH_TOL
        entry["confidence"] = round(float(max(0.0, 1.0 - off) * _rim_share(len(contour))), 3)
        centroid = tr.centroid_px if len(contour) < 5 else _centre_of(contour)
        lobs.append(LuminaireObservation(str(lid), contour, {}, complete=None, centroid_px=centroid))
    return Observations(obs.camera, tuple(lobs), pixel_sigma_px=obs.pixel_sigma_px)


def _centre_of(contour: np.ndarray) -> np.ndarray:
    try:
        return ellipse_centre(fit_conic(contour))
    except (ConicFitError, np.linalg.LinAlgError):
        return contour.mean(axis=0)
