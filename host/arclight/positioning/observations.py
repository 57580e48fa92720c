"""Observations (input of every positioning algorithm) and Fix (their output), plus the JSON schema.

Observations JSON (`arclight.observations/1`), pixels in px, accelerations in m/s^2:
    {"schema": "arclight.observations/1",
     "camera": {"width_px": 640, "height_px": 480, "fx_px": 500, "fy_px": 500, "cx_px": 320, "cy_px": 240},
     "pixel_sigma_px": 0.45,                 # optional: per-point noise standard deviation (default 1)
     "luminaires": [
        {"id": 101,                          # must be in the map: an integer ID, as in layouts and maps
         "contour_px": [[u, v], ...],         # rim/arc points of the luminaire's outline (>= 5, or [])
         "complete": true,                    # optional: whole outline seen (else inferred from coverage)
         "points_px": {"G": [u, v], "M": [u, v]},  # optional: named map points seen (G', M', LEDs)
         "centroid_px": [u, v],               # optional: blob centroid (a point lamp: no outline needed)
         "record_centre_mm": [x, y, z]        # optional: the centre G its own record broadcasts (mm)
        }],                                   # an ID seen twice in one capture is flagged, not used
     "accelerometer_mps2": [ax, ay, az],      # optional: specific force in the camera frame (GOPA tilt)
     "orientation_prior": {"R_c_w": [[...], [...], [...]]}  # optional: IMU orientation (V-IMU)
    }
Still read, with a note (VocabularyWarning): string IDs ("101") and the former `record_centre_m` (metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arclight.camera import Camera
from arclight.positioning.map import file_id, finite_number, former_name, read_json

if TYPE_CHECKING:
    from arclight.positioning.integrity import Integrity

SCHEMA = "arclight.observations/1"


class ObservationsError(ValueError):
    """An observations file is malformed; the message names the field."""


@dataclass(frozen=True)
class LuminaireObservation:
    """What the receiver saw of one luminaire (pixels)."""

    id: str
    contour_px: np.ndarray  # (N, 2)
    points_px: dict[str, np.ndarray] = field(default_factory=dict)
    complete: bool | None = None
    centroid_px: np.ndarray | None = None  # blob centroid: all a point lamp gives
    record_centre_m: np.ndarray | None = None  # the centre its decoded record broadcasts (beacon check)

    def centre_px(self) -> np.ndarray | None:
        """The projected centre G' if seen, else the blob centroid (the point lamp model), else None."""
        if "G" in self.points_px:
            return np.asarray(self.points_px["G"], dtype=float)
        return None if self.centroid_px is None else np.asarray(self.centroid_px, dtype=float)

    def coverage_rad(self) -> float:
        """Angular span of the contour around its mean point (rad); 2 pi for a whole outline."""
        if len(self.contour_px) < 3:
            return 0.0
        d = self.contour_px - self.contour_px.mean(axis=0)
        ang = np.sort(np.arctan2(d[:, 1], d[:, 0]))
        gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
        return float(2 * np.pi - gaps.max())

    def is_complete(self) -> bool:
        """Whole outline seen: the flag if given, else no angular gap larger than 30 degrees."""
        if self.complete is not None:
            return self.complete
        return self.coverage_rad() > 2 * np.pi - np.deg2rad(30)


@dataclass(frozen=True)
class Observations:
    """One capture's observations."""

    camera: Camera
    luminaires: tuple[LuminaireObservation, ...]
    pixel_sigma_px: float = 1.0
    accelerometer_mps2: np.ndarray | None = None
    orientation_prior: np.ndarray | None = None  # R_c_w from an IMU

    def to_dict(self) -> dict:
        """JSON-ready dict following the schema above."""
        lums = []
        for lo in self.luminaires:
            d: dict = {"id": file_id(lo.id), "contour_px": np.asarray(lo.contour_px).round(4).tolist()}
            if lo.complete is not None:
                d["complete"] = lo.complete
            if lo.points_px:
                d["points_px"] = {k: np.asarray(v).round(4).tolist() for k, v in lo.points_px.items()}
            if lo.centroid_px is not None:
                d["centroid_px"] = np.asarray(lo.centroid_px).round(4).tolist()
            if lo.record_centre_m is not None:
                d["record_centre_mm"] = [round(float(x) * 1000.0, 6) for x in lo.record_centre_m]
            lums.append(d)
        out: dict = {"schema": SCHEMA, "camera": self.camera.to_dict(), "pixel_sigma_px": self.pixel_sigma_px}
        out["luminaires"] = lums
        if self.accelerometer_mps2 is not None:
            out["accelerometer_mps2"] = list(map(float, self.accelerometer_mps2))
        if self.orientation_prior is not None:
            out["orientation_prior"] = {"R_c_w": np.asarray(self.orientation_prior).tolist()}
        return out


@dataclass(frozen=True)
class Fix:
    """Result of one positioning run: a pose, or no fix and why.

    covariance: 6x6 over (rotation error as a world-frame rotation vector in rad, camera position in m)."""

    algorithm: str
    R_c_w: np.ndarray | None = None
    t_c_w: np.ndarray | None = None
    covariance: np.ndarray | None = None
    luminaires_used: tuple[str, ...] = ()
    reason: str = ""
    rms_px: float | None = None
    elapsed_ms: float | None = None
    details: dict = field(default_factory=dict)
    integrity: Integrity | None = None  # set by positioning.locate_checked

    @property
    def ok(self) -> bool:
        """True when the fix holds a pose."""
        return self.R_c_w is not None and self.t_c_w is not None

    def to_dict(self) -> dict:
        """JSON-ready dict (the output of `arclight locate --json`)."""
        d: dict = {"ok": self.ok, "algorithm": self.algorithm, "luminaires_used": list(self.luminaires_used)}
        if self.ok:
            d["R_c_w"] = np.asarray(self.R_c_w).tolist()
            d["t_c_w_m"] = list(map(float, self.t_c_w))
            from arclight.geometry.rotations import quaternion_from_matrix

            d["quaternion_wxyz"] = quaternion_from_matrix(self.R_c_w).tolist()
        if self.covariance is not None:
            d["covariance"] = np.asarray(self.covariance).tolist()
            d["position_sigma_m"] = np.sqrt(np.clip(np.diag(self.covariance)[3:], 0, None)).tolist()
        if self.reason:
            d["reason"] = self.reason
        if self.rms_px is not None:
            d["rms_px"] = self.rms_px
        if self.elapsed_ms is not None:
            d["elapsed_ms"] = self.elapsed_ms
        if self.integrity is not None:
            d["integrity"] = self.integrity.as_dict()
        return d


def no_fix(algorithm: str, reason: str, used: tuple[str, ...] = ()) -> Fix:
    """A Fix without a pose."""
    return Fix(algorithm=algorithm, reason=reason, luminaires_used=used)


def _points(obj: object, where: str, allow_empty: bool = True) -> np.ndarray:
    if not isinstance(obj, list):
        raise ObservationsError(f"{where}: expected a list of [u, v] pairs")
    if not obj:
        if allow_empty:
            return np.zeros((0, 2))
        raise ObservationsError(f"{where}: must not be empty")
    for j, p in enumerate(obj):
        if not (isinstance(p, list) and len(p) == 2 and all(finite_number(x) for x in p)):
            raise ObservationsError(f"{where}[{j}]: expected [u, v] (two numbers, px)")
    arr = np.asarray(obj, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ObservationsError(f"{where}: contains a non-finite number")
    return arr


def _camera(d: object) -> Camera:
    if not isinstance(d, dict):
        raise ObservationsError("camera: expected an object with width_px, height_px, fx_px, fy_px, cx_px, cy_px")
    vals = {}
    for k in ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px"):
        v = d.get(k)
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise ObservationsError(f"camera.{k}: expected a number")
        vals[k] = v
    for k in ("width_px", "height_px", "fx_px", "fy_px"):
        if vals[k] <= 0:
            raise ObservationsError(f"camera.{k}: must be positive")
    opt = {k: float(d[k]) for k in ("pixel_pitch_m", "row_time_s") if k in d}
    return Camera(
        int(vals["width_px"]),
        int(vals["height_px"]),
        float(vals["fx_px"]),
        float(vals["fy_px"]),
        float(vals["cx_px"]),
        float(vals["cy_px"]),
        **opt,
    )


def _record_centre(item: dict, where: str) -> np.ndarray | None:
    """The broadcast centre in metres, from `record_centre_mm` (or the former `record_centre_m`)."""
    if "record_centre_mm" in item and "record_centre_m" in item:
        raise ObservationsError(f"{where}: give record_centre_mm or the former record_centre_m, not both")
    key = "record_centre_m" if "record_centre_m" in item else "record_centre_mm"
    record = item.get(key)
    if record is None:
        return None
    unit = "metres" if key == "record_centre_m" else "mm"
    if not (isinstance(record, list) and len(record) == 3 and all(finite_number(x) for x in record)):
        raise ObservationsError(f"{where}.{key}: expected [x, y, z] in {unit}")
    if key == "record_centre_m":
        former_name(f"{where}.{key}", "'record_centre_m' (metres)", "'record_centre_mm' (millimetres)")
        return np.asarray(record, dtype=float)
    return np.asarray(record, dtype=float) / 1000.0


def observations_from_dict(d: object) -> Observations:
    """Parse and validate an observations dict; ObservationsError names the bad field."""
    if not isinstance(d, dict):
        raise ObservationsError("observations: expected a JSON object")
    if d.get("schema") != SCHEMA:
        raise ObservationsError(f"schema: expected {SCHEMA!r}, got {d.get('schema')!r}")
    cam = _camera(d.get("camera"))
    sigma = d.get("pixel_sigma_px", 1.0)
    if not isinstance(sigma, (int, float)) or not sigma > 0:
        raise ObservationsError("pixel_sigma_px: expected a positive number (px)")
    lums = d.get("luminaires")
    if not isinstance(lums, list):
        raise ObservationsError("luminaires: expected a list")
    out = []
    for i, item in enumerate(lums):
        w = f"luminaires[{i}]"
        if not isinstance(item, dict):
            raise ObservationsError(f"{w}: expected an object")
        lid = item.get("id")
        if isinstance(lid, int) and not isinstance(lid, bool):
            lid = str(lid)
        elif isinstance(lid, str) and lid:
            former_name(f"{w}.id", "a string ID", "integers 1..65534")
        if not isinstance(lid, str) or not lid:
            raise ObservationsError(f"{w}.id: expected an integer 1..65534 (or a former string ID)")
        contour = _points(item.get("contour_px", []), f"{w}.contour_px")
        pts = item.get("points_px", {})
        if not isinstance(pts, dict):
            raise ObservationsError(f"{w}.points_px: expected an object name -> [u, v]")
        named = {}
        for k, v in pts.items():
            arr = _points([v], f"{w}.points_px.{k}", allow_empty=False)
            named[k] = arr[0]
        complete = item.get("complete")
        if complete is not None and not isinstance(complete, bool):
            raise ObservationsError(f"{w}.complete: expected true or false")
        centroid = item.get("centroid_px")
        if centroid is not None:
            centroid = _points([centroid], f"{w}.centroid_px", allow_empty=False)[0]
        record = _record_centre(item, w)
        out.append(LuminaireObservation(lid, contour, named, complete, centroid, record))
    acc = d.get("accelerometer_mps2")
    if acc is not None:
        if not (isinstance(acc, list) and len(acc) == 3 and all(isinstance(x, (int, float)) for x in acc)):
            raise ObservationsError("accelerometer_mps2: expected [ax, ay, az] in m/s^2")
        acc = np.asarray(acc, dtype=float)
    prior = d.get("orientation_prior")
    R = None
    if prior is not None:
        if not isinstance(prior, dict) or "R_c_w" not in prior:
            raise ObservationsError("orientation_prior: expected an object with R_c_w (3x3)")
        R = np.asarray(prior["R_c_w"], dtype=float)
        if R.shape != (3, 3) or abs(np.linalg.det(R) - 1) > 1e-3:
            raise ObservationsError("orientation_prior.R_c_w: expected a 3x3 rotation matrix")
    return Observations(cam, tuple(out), float(sigma), acc, R)


def load_observations(path: str | Path) -> Observations:
    """Load an observations JSON file; ObservationsError names the bad field (or the JSON problem)."""
    return observations_from_dict(read_json(path, ObservationsError, "an observations file"))
