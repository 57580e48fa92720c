"""Luminaire map: luminaire ID -> world geometry (metres in memory, millimetres in the file).

JSON form (`arclight.map/1`), in the vocabulary of layouts and records (the table of SPEC §6.4):
    {"schema": "arclight.map/1",
     "luminaires": [{"id": 101, "centre_mm": [x, y, z],  # id: an integer 1..65534, as in layouts
                     "radius_mm": 150,                 # optional: leave out for a point lamp (AoA only)
                     "normal": [0, 0, -1],             # optional, unit, facing the room (default down)
                     "mark_mm": [x, y, z],             # optional, default centre + radius * (0, 1, 0)
                     "points_mm": {"name": [x, y, z]},  # optional named points, e.g. GOPA LEDs
                     "code": "RRRGBB...",              # optional GOPA colour code (row-major)
                     "freq_hz": 2500,                  # optional: frequency-beacon lamp (SPEC 5.3)
                     "sigma_mm": [3, 5]                # optional: how well this entry was measured
                    }],
     "sigma_mm": 5}                                    # optional: the same for entries without their own
`sigma_mm` is the entry's accuracy, 1-sigma per axis (horizontal, vertical; one number for both): the
integrity monitor allows for it (`IntegrityParams.map_sigma_m`). Left out everywhere: the map is exact.
Still read, with a note (VocabularyWarning): the former metre keys `centre_m`, `mark_m`, `radius_m`,
`points_m` and string IDs ("101"; a name such as "L1" is kept as it is). Every circular luminaire also gets the
named points G (centre), M (mark) and N, P, Q (rim at 90, 180, 270 degrees from M, counter-clockwise seen from
the room), which observations may refer to; a point lamp (no radius) has only G.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from arclight.paths import special_file_problem


class MapError(ValueError):
    """A map file is malformed; the message names the field."""


class VocabularyWarning(FutureWarning):
    """A file uses a former name (or unit, or ID type) that is still read: write the current one."""


def former_name(where: str, old: str, new: str) -> None:
    """Note that `where` uses the former form `old` (read as before), so that the file can be brought up to date."""
    where = re.sub(r"\[\d+\]", "[]", where)  # one note per key and file, not one per luminaire
    warnings.warn(f"{where}: {old} is a former form, read as before; write {new} (docs/site-layout.md)",
                  VocabularyWarning, stacklevel=3)


def file_id(lid: str) -> int | str:
    """A luminaire ID as files write it: the integer of SPEC §2.2 (a name such as "L1" stays a string)."""
    return int(lid) if lid.isascii() and lid.isdigit() else lid


def _mm(v: np.ndarray | float) -> list[float] | float:
    """Metres -> millimetres for a file, integers where exact (layouts and records hold whole mm)."""
    def one(x: float) -> float:
        mm = round(float(x) * 1000.0, 6)
        return int(mm) if mm.is_integer() else mm
    return [one(x) for x in v] if np.ndim(v) else one(v)  # type: ignore[union-attr]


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
    # how well the entry was measured: 1-sigma (m) horizontal and vertical (a tape: a few mm; an entry the
    # audit placed: its placement's); None: not stated, taken as exact
    sigma_m: tuple[float, float] | None = None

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
    """Luminaire IDs are strings in memory (the receivers' keys); integer IDs (as files write them) are accepted."""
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

    def with_accuracy(self, sigma_m: tuple[float, float]) -> LuminaireMap:
        """The map with every entry stating this accuracy (1-sigma m, horizontal and vertical: `sigma_mm`)."""
        return LuminaireMap({lid: replace(lum, sigma_m=tuple(sigma_m)) for lid, lum in self.luminaires.items()})

    def to_dict(self) -> dict:
        """JSON-ready dict (`arclight.map/1`)."""
        out = []
        for lum in self.luminaires.values():
            d = {
                "id": file_id(lum.id),
                "centre_mm": _mm(lum.centre_m),
                "normal": list(map(float, lum.normal)),
            }
            if not lum.is_point:
                d["radius_mm"] = _mm(lum.radius_m)
            if lum.freq_hz is not None:
                d["freq_hz"] = float(lum.freq_hz)
            if lum.mark_m is not None:
                d["mark_mm"] = _mm(lum.mark_m)
            if lum.code is not None:
                d["code"] = lum.code
            if lum.extra_points_m:
                d["points_mm"] = {k: _mm(v) for k, v in lum.extra_points_m.items()}
            if lum.sigma_m is not None:
                d["sigma_mm"] = _mm(np.asarray(lum.sigma_m))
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


def _metres(item: dict, name: str, where: str) -> tuple[object, str] | None:
    """The raw value of `<name>_mm` (scaled to metres later) or of the former `<name>_m`, and the key used."""
    new, old = f"{name}_mm", f"{name}_m"
    if new in item and old in item:
        raise MapError(f"{where}: give {new} or the former {old}, not both")
    if old in item:
        former_name(f"{where}.{old}", f"'{old}' (metres)", f"'{new}' (millimetres)")
        return item[old], old
    return (item[new], new) if new in item else None


def _vec_m(item: dict, name: str, where: str) -> np.ndarray | None:
    """A point in metres from `<name>_mm` (or the former `<name>_m`); None when absent."""
    got = _metres(item, name, where)
    if got is None:
        return None
    v = _vec(got[0], f"{where}.{got[1]}")
    return v / 1000.0 if got[1].endswith("_mm") else v


def accuracy_m(value: object, where: str) -> tuple[float, float] | None:
    """A `sigma_mm` field (maps and layouts: one number, or [horizontal, vertical], mm, each >= 0) in metres;
    None when absent. MapError names `where`."""
    if value is None:
        return None
    hv = [value, value] if finite_number(value) else value
    if not (isinstance(hv, list) and len(hv) == 2 and all(finite_number(x) and 0 <= x <= 1000 for x in hv)):
        raise MapError(f"{where}: expected the entry's accuracy in mm, one number or [horizontal, vertical], "
                       "each from 0 to 1000 (1-sigma)")
    return float(hv[0]) / 1000.0, float(hv[1]) / 1000.0


def map_from_dict(d: object) -> LuminaireMap:
    """Parse and validate a map dict; MapError names the bad field."""
    if not isinstance(d, dict):
        raise MapError("map: expected a JSON object")
    if d.get("schema", "arclight.map/1") != "arclight.map/1":
        raise MapError(f"schema: expected 'arclight.map/1', got {d.get('schema')!r}")
    lums = d.get("luminaires")
    if not isinstance(lums, list) or not lums:
        raise MapError("luminaires: expected a non-empty list")
    default_sigma = accuracy_m(d.get("sigma_mm"), "sigma_mm")
    out: dict[str, Luminaire] = {}
    for i, item in enumerate(lums):
        w = f"luminaires[{i}]"
        if not isinstance(item, dict):
            raise MapError(f"{w}: expected an object")
        lid = _key(item.get("id"))
        if not isinstance(lid, str) or not lid:
            raise MapError(f"{w}.id: expected an integer 1..65534 (or a former string ID)")
        if isinstance(item.get("id"), str):
            former_name(f"{w}.id", "a string ID", "integers 1..65534")
        if lid in out:
            raise MapError(f"{w}.id: duplicate id {lid!r}")
        centre = _vec_m(item, "centre", w)
        if centre is None:
            raise MapError(f"{w}.centre_mm: expected a list of 3 finite numbers (mm)")
        got = _metres(item, "radius", w)
        r = 0.0 if got is None else got[0]
        if not finite_number(r) or (got is not None and not r > 0):
            key = "radius_mm" if got is None else got[1]
            raise MapError(f"{w}.{key}: expected a positive number ({'mm' if key.endswith('_mm') else 'metres'}), "
                           "or leave it out for a point lamp")
        r = float(r) / 1000.0 if got is not None and got[1] == "radius_mm" else float(r)
        freq = item.get("freq_hz")
        if freq is not None and not (finite_number(freq) and freq > 0):
            raise MapError(f"{w}.freq_hz: expected a positive number (Hz)")
        normal = _vec(item.get("normal", [0, 0, -1]), f"{w}.normal")
        if np.linalg.norm(normal) < 1e-9:
            raise MapError(f"{w}.normal: must not be zero")
        mark = _vec_m(item, "mark", w)
        got = _metres(item, "points", w)
        pts, pkey = got if got is not None else ({}, "points_mm")
        if not isinstance(pts, dict):
            raise MapError(f"{w}.{pkey}: expected an object name -> [x, y, z]")
        scale = 1000.0 if pkey == "points_mm" else 1.0
        extra = {k: _vec(v, f"{w}.{pkey}.{k}") / scale for k, v in pts.items()}
        code = item.get("code")
        if code is not None and (not isinstance(code, str) or set(code) - set("RGB")):
            raise MapError(f"{w}.code: expected a string of R, G, B")
        if mark is not None and r > 0 and np.linalg.norm(np.cross(mark - centre, normal)) < 1e-9:
            raise MapError(f"{w}.mark_mm: must be off the centre and not along the normal")
        freq = float(freq) if freq is not None else None
        sigma = default_sigma if item.get("sigma_mm") is None else accuracy_m(item["sigma_mm"], f"{w}.sigma_mm")
        out[lid] = Luminaire(lid, centre, float(r), normal / np.linalg.norm(normal), mark, extra, code, freq, sigma)
    return LuminaireMap(out)


def load_map(path: str | Path) -> LuminaireMap:
    """Load a map JSON file; MapError names the bad field (or the JSON problem)."""
    return map_from_dict(read_json(path, MapError, "a map file"))


def read_json(path: str | Path, error: type[ValueError], what: str = "a JSON file") -> object:
    """A JSON file's content; `error` with one line for an unreadable, binary or non-UTF-8 file or bad JSON
    (the message leaves the path to the caller, which names the file). A pipe, socket or device is refused before
    it is opened (the read would block or never end), in `paths.special_file_problem`'s words, which name it."""
    problem = special_file_problem(path, what)
    if problem:
        raise error(problem)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"not a JSON text file (binary or not UTF-8 at byte {exc.start})") from None
    except IsADirectoryError:
        raise error(f"is a folder, not {what}") from None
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
    """The V-PA paper's Table III room: four downward luminaires (IDs 1..4) at z = 3 m, marks towards +y."""
    centres = [(2, 2, 3), (6, 2, 3), (2, 4, 3), (6, 4, 3)]
    return LuminaireMap(
        {str(i + 1): Luminaire(str(i + 1), np.array(c, dtype=float), radius_m) for i, c in enumerate(centres)}
    )
