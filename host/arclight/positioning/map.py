"""Luminaire map: luminaire ID -> world geometry (metres).

JSON form (`arclight.map/1`):
    {"schema": "arclight.map/1",
     "luminaires": [{"id": "L1", "centre_m": [x, y, z],  # id: a string or an integer (layout IDs)
                     "radius_m": 0.15,                # optional: leave out for a point lamp (AoA only)
                     "normal": [0, 0, -1],            # optional, unit, facing the room (default down)
                     "mark_m": [x, y, z],             # optional, default centre + radius * (0, 1, 0)
                     "points_m": {"name": [x, y, z]},  # optional named points, e.g. GOPA LEDs
                     "code": "RRRGBB...",             # optional GOPA colour code (row-major)
                     "freq_hz": 2500                  # optional: frequency-beacon lamp (SPEC 5.3)
                    }]}
Every circular luminaire also gets the named points G (centre), M (mark) and N, P, Q (rim at 90, 180, 270
degrees from M, counter-clockwise seen from the room), which observations may refer to; a point lamp
(no radius) has only G.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np


class MapError(ValueError):
    """A map file is malformed; the message names the field."""


@dataclass(frozen=True)
class Luminaire:
    """One luminaire: centre G, mark M (on the rim), radius and normal, in world metres; radius 0 is a point
    lamp (seen as a centroid only)."""

    id: str
    centre_m: np.ndarray
    radius_m: float = 0.0
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -1.0]))
    mark_m: np.ndarray | None = None
    extra_points_m: dict[str, np.ndarray] = field(default_factory=dict)
    code: str | None = None  # GOPA colour code, row-major, e.g. "RRRGBG..." (first row = red header)
    freq_hz: float | None = None  # frequency-beacon lamp: its square-wave frequency (SPEC 5.3)

    @property
    def is_point(self) -> bool:
        """A point lamp: no radius, so no outline to fit (AoA from its centroid only)."""
        return not self.radius_m > 0

    @property
    def mark(self) -> np.ndarray:
        """Mark point M (world, m)."""
        if self.mark_m is not None:
            return np.asarray(self.mark_m, dtype=float)
        u = self.axes[0]
        return self.centre_m + self.radius_m * u

    @cached_property
    def axes(self) -> np.ndarray:
        """Rows: u (centre->mark), v = n x u, n; rim(a) = G + R (cos a u + sin a v)."""
        n = np.asarray(self.normal, dtype=float)
        n = n / np.linalg.norm(n)
        if self.mark_m is not None:
            u = np.asarray(self.mark_m, dtype=float) - self.centre_m
        else:
            u = np.array([0.0, 1.0, 0.0])
        u = u - (u @ n) * n
        u = u / np.linalg.norm(u)
        return np.stack([u, np.cross(n, u), n])

    def rim(self, angles_rad: np.ndarray) -> np.ndarray:
        """World points on the rim at the given angles from M (rad)."""
        u, v, _ = self.axes
        a = np.asarray(angles_rad, dtype=float)[..., None]
        return self.centre_m + self.radius_m * (np.cos(a) * u + np.sin(a) * v)

    def points(self) -> dict[str, np.ndarray]:
        """All named points of this luminaire (world, m)."""
        return dict(self._points)

    @cached_property
    def _points(self) -> dict[str, np.ndarray]:
        """The named points, computed once (every fix and its integrity check ask for them)."""
        p = {"G": np.asarray(self.centre_m, dtype=float)}
        for name, ang in () if self.is_point else (("M", 0.0), ("N", np.pi / 2), ("P", np.pi), ("Q", 1.5 * np.pi)):
            p[name] = self.rim(np.array(ang))
        p.update(self.extra_points_m)
        return p


def _key(key: object) -> str:
    """Luminaire IDs are strings here; integer IDs (as in layouts and records) are accepted."""
    return str(key) if isinstance(key, int) and not isinstance(key, bool) else key  # type: ignore[return-value]


@dataclass(frozen=True)
class LuminaireMap:
    """The luminaires by ID."""

    luminaires: dict[str, Luminaire]

    def __getitem__(self, key: str | int) -> Luminaire:
        return self.luminaires[_key(key)]

    def __contains__(self, key: object) -> bool:
        return _key(key) in self.luminaires

    def frequency_matches(self, freq_hz: float, rel_tol: float = 0.01) -> list[Luminaire]:
        """The frequency-beacon lamps whose `freq_hz` is within rel_tol of a measured frequency, nearest first."""
        lamps = [lum for lum in self.luminaires.values()
                 if lum.freq_hz is not None and abs(lum.freq_hz - freq_hz) <= rel_tol * lum.freq_hz]
        return sorted(lamps, key=lambda lum: abs(lum.freq_hz - freq_hz))

    def by_frequency(self, freq_hz: float, rel_tol: float = 0.01) -> Luminaire | None:
        """The one frequency-beacon lamp within rel_tol of a measured frequency; None when there is none, or
        when the frequency lies between two lamps' that both match (the nearer one would be a guess)."""
        lamps = self.frequency_matches(freq_hz, rel_tol)
        return lamps[0] if len(lamps) == 1 else None

    def to_dict(self) -> dict:
        """JSON-ready dict (`arclight.map/1`)."""
        out = []
        for lum in self.luminaires.values():
            d = {
                "id": lum.id,
                "centre_m": list(map(float, lum.centre_m)),
                "normal": list(map(float, lum.normal)),
            }
            if not lum.is_point:
                d["radius_m"] = float(lum.radius_m)
            if lum.freq_hz is not None:
                d["freq_hz"] = float(lum.freq_hz)
            if lum.mark_m is not None:
                d["mark_m"] = list(map(float, lum.mark_m))
            if lum.code is not None:
                d["code"] = lum.code
            if lum.extra_points_m:
                d["points_m"] = {k: list(map(float, v)) for k, v in lum.extra_points_m.items()}
            out.append(d)
        return {"schema": "arclight.map/1", "luminaires": out}


def finite_number(x: object) -> bool:
    """A finite JSON number (not a bool, not NaN or Infinity)."""
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer beyond the float range
        return False


def _vec(obj: object, where: str, n: int = 3) -> np.ndarray:
    if not isinstance(obj, list) or len(obj) != n or not all(finite_number(x) for x in obj):
        raise MapError(f"{where}: expected a list of {n} finite numbers")
    return np.asarray(obj, dtype=float)


def map_from_dict(d: object) -> LuminaireMap:
    """Parse and validate a map dict; MapError names the bad field."""
    if not isinstance(d, dict):
        raise MapError("map: expected a JSON object")
    if d.get("schema", "arclight.map/1") != "arclight.map/1":
        raise MapError(f"schema: expected 'arclight.map/1', got {d.get('schema')!r}")
    lums = d.get("luminaires")
    if not isinstance(lums, list) or not lums:
        raise MapError("luminaires: expected a non-empty list")
    out: dict[str, Luminaire] = {}
    for i, item in enumerate(lums):
        w = f"luminaires[{i}]"
        if not isinstance(item, dict):
            raise MapError(f"{w}: expected an object")
        lid = _key(item.get("id"))
        if not isinstance(lid, str) or not lid:
            raise MapError(f"{w}.id: expected a non-empty string or an integer")
        if lid in out:
            raise MapError(f"{w}.id: duplicate id {lid!r}")
        centre = _vec(item.get("centre_m"), f"{w}.centre_m")
        r = item.get("radius_m", 0.0)
        if not finite_number(r) or ("radius_m" in item and not r > 0):
            raise MapError(f"{w}.radius_m: expected a positive number (metres), or leave it out for a point lamp")
        freq = item.get("freq_hz")
        if freq is not None and not (finite_number(freq) and freq > 0):
            raise MapError(f"{w}.freq_hz: expected a positive number (Hz)")
        normal = _vec(item.get("normal", [0, 0, -1]), f"{w}.normal")
        if np.linalg.norm(normal) < 1e-9:
            raise MapError(f"{w}.normal: must not be zero")
        mark = _vec(item["mark_m"], f"{w}.mark_m") if "mark_m" in item else None
        pts = item.get("points_m", {})
        if not isinstance(pts, dict):
            raise MapError(f"{w}.points_m: expected an object name -> [x, y, z]")
        extra = {k: _vec(v, f"{w}.points_m.{k}") for k, v in pts.items()}
        code = item.get("code")
        if code is not None and (not isinstance(code, str) or set(code) - set("RGB")):
            raise MapError(f"{w}.code: expected a string of R, G, B")
        if mark is not None and r > 0 and np.linalg.norm(np.cross(mark - centre, normal)) < 1e-9:
            raise MapError(f"{w}.mark_m: must be off the centre and not along the normal")
        freq = float(freq) if freq is not None else None
        out[lid] = Luminaire(lid, centre, float(r), normal / np.linalg.norm(normal), mark, extra, code, freq)
    return LuminaireMap(out)


def load_map(path: str | Path) -> LuminaireMap:
    """Load a map JSON file; MapError names the bad field (or the JSON problem)."""
    return map_from_dict(read_json(path, MapError))


def read_json(path: str | Path, error: type[ValueError]) -> object:
    """A JSON file's content; `error` with one line for an unreadable, binary or non-UTF-8 file or bad JSON
    (the message leaves the path to the caller, which names the file)."""
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"not a JSON text file (binary or not UTF-8 at byte {exc.start})") from None
    except OSError as exc:
        raise error(f"cannot read it ({exc.strerror})") from None
    if "\x00" in text:
        raise error("not a JSON text file (binary: contains NUL bytes)")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"not valid JSON ({exc})") from None
    except RecursionError:
        raise error("JSON nested too deeply") from None


def s1_map(radius_m: float = 0.15) -> LuminaireMap:
    """The V-PA paper's Table III room: four downward luminaires at z = 3 m, marks towards +y."""
    centres = [(2, 2, 3), (6, 2, 3), (2, 4, 3), (6, 4, 3)]
    return LuminaireMap(
        {f"L{i + 1}": Luminaire(f"L{i + 1}", np.array(c, dtype=float), radius_m) for i, c in enumerate(centres)}
    )
