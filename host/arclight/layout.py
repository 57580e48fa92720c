"""Site layouts: which luminaire (integer ID) hangs where, with which settings; TOML, JSON or CSV, one schema.

The vocabulary (docs/site-layout.md): `id` (1..65534, an integer everywhere), `centre_mm` and `mark_mm`
(world x, y, z in mm, z up: the console's gx gy gz and mx my mz), `radius_mm` (the console's `radius`),
`room` (free text, for the report and the floor plan), `settings` (console keys of SPEC §6.4 other than
those five), `sigma_mm` (optional: how well the position was measured, 1-sigma, one number or [horizontal,
vertical]; at the top level for every luminaire without its own; it goes into the map for the integrity
monitor). A layout's `defaults` are settings for every luminaire. Anything else is refused with its line,
so a typo (`setings`, `defualts`) can never pass as "all valid".
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from arclight.paths import special_file_problem
from arclight.protocol.provision import checked, settings_from_pairs
from arclight.protocol.schedule import dimming_moved
from arclight.protocol.settings import Settings

SCHEMA = "arclight.layout/1"
TOP_KEYS = ("schema", "defaults", "sigma_mm", "luminaires")
ENTRY_KEYS = ("id", "centre_mm", "mark_mm", "radius_mm", "room", "sigma_mm", "settings")
REQUIRED = ("id", "centre_mm", "mark_mm", "radius_mm")
GEOMETRY_SETTINGS = ("id", "gx", "gy", "gz", "mx", "my", "mz", "radius")  # given by the entry's own fields
CSV_GEOMETRY = ("centre_x_mm", "centre_y_mm", "centre_z_mm", "mark_x_mm", "mark_y_mm", "mark_z_mm")
FLICKER_SAFE_RATE = 10000  # chips/s, SPEC §1.4
DECODABLE_DIM = (10, 90)  # %, SPEC §4


class LayoutError(ValueError):
    """A layout file is malformed; the message names the file, the line where known, the field and the rule."""


@dataclass(frozen=True)
class Planned:
    """One luminaire of a layout: its settings (as the console holds them) and where it is."""

    settings: Settings
    room: str = ""
    line: int | None = None
    sigma_m: tuple[float, float] | None = None  # how well its position was measured (m, horizontal, vertical)

    @property
    def id(self) -> int:
        """The luminaire ID."""
        return self.settings.id


@dataclass
class Layout:
    """A checked layout: its luminaires in file order and the warnings it earned."""

    luminaires: list[Planned]
    warnings: list[str] = field(default_factory=list)
    source: str = ""

    def by_id(self, lum_id: int) -> Planned | None:
        """The luminaire with this ID, or None."""
        return next((p for p in self.luminaires if p.id == lum_id), None)


class _Where:
    """Finds the line a key appears on (tomllib and json give no positions; the first match is enough)."""

    def __init__(self, path: str, text: str) -> None:
        self.path, self.lines = path, text.splitlines()

    def line_of(self, key: str, after: int = 0) -> int | None:
        pat = re.compile(rf'(^|[{{,\s"\[.]){re.escape(key)}"?\s*[=:\]]')
        for i in range(after, len(self.lines)):
            if pat.search(self.lines[i]):
                return i + 1
        return None

    def entry_line(self, index: int, after: int) -> int | None:
        """The line luminaire `index` starts on, searching from line `after` on."""
        return self.line_of("id", after) or self.line_of("centre_mm", after)

    def error(self, message: str, key: str | None = None, after: int = 0) -> LayoutError:
        line = self.line_of(key, after) if key else None
        return LayoutError(f"{self.path}:{line}: {message}" if line else f"{self.path}: {message}")


def _triple(obj: object, what: str, where: _Where, line: int) -> tuple[int, int, int]:
    if not (isinstance(obj, list) and len(obj) == 3 and all(isinstance(v, int) and not isinstance(v, bool)
                                                            for v in obj)):
        raise where.error(f"{what}: expected a list of 3 integers (mm), got {obj!r}", what, line)
    return obj[0], obj[1], obj[2]


def _accuracy(obj: object, what: str, where: _Where, line: int) -> tuple[float, float] | None:
    """A `sigma_mm` (the map's accuracy field, `map.accuracy_m`) in metres, or None; LayoutError with the line."""
    from arclight.positioning.map import MapError, accuracy_m

    try:
        return accuracy_m(obj, what)
    except MapError as exc:
        raise where.error(f"{exc}; got {obj!r}", "sigma_mm", line) from None


def _settings_table(obj: object, what: str, where: _Where, line: int) -> dict[str, object]:
    if not isinstance(obj, dict):
        raise where.error(f"{what}: expected a table of settings", what, line)
    known = Settings().keys()
    for key in obj:
        k = str(key).lower()
        if k in GEOMETRY_SETTINGS:
            raise where.error(f"{what}.{key}: give it as the luminaire's id / centre_mm / mark_mm / radius_mm",
                              str(key), line)
        if k not in known:
            raise where.error(f"{what}: unknown setting '{key}' (known: {', '.join(known)})", str(key), line)
    return dict(obj)


def parse_layout(data: object, where: _Where | None = None) -> Layout:
    """Check a layout document (the dict a JSON or TOML file holds); LayoutError names the first problem."""
    where = where or _Where("layout", "")
    if not isinstance(data, dict):
        raise where.error("expected a table with schema, defaults and luminaires")
    for key in data:
        if key not in TOP_KEYS:
            raise where.error(f"unknown key '{key}' (known: {', '.join(TOP_KEYS)})", str(key))
    if data.get("schema") != SCHEMA:
        raise where.error(f"schema: expected {SCHEMA!r}, got {data.get('schema')!r}", "schema")
    defaults = _settings_table(data.get("defaults", {}), "defaults", where, 0)
    sigma = _accuracy(data.get("sigma_mm"), "sigma_mm", where, 0)
    entries = data.get("luminaires")
    if not isinstance(entries, list) or not entries:
        raise where.error("luminaires: expected a non-empty list", "luminaires")
    planned, cursor = [], 0
    for i, item in enumerate(entries):
        what = f"luminaires[{i}]"
        line = where.entry_line(i, cursor)
        cursor = line or cursor
        if not isinstance(item, dict):
            raise where.error(f"{what}: expected a table", None)
        planned.append(_entry(item, what, defaults, sigma, where, (line or 1) - 1))
    layout = Layout(planned, source=where.path)
    _cross_checks(layout, where)
    return layout


def _entry(item: dict, what: str, defaults: dict, sigma: tuple[float, float] | None, where: _Where,
           line: int) -> Planned:
    """One luminaire entry checked: its settings, room and accuracy (its own `sigma_mm`, else the layout's)."""
    for key in item:
        if key not in ENTRY_KEYS:
            raise where.error(f"{what}: unknown key '{key}' (known: {', '.join(ENTRY_KEYS)})", str(key), line)
    missing = [k for k in REQUIRED if k not in item]
    if missing:
        raise where.error(f"{what}: missing {', '.join(missing)}", None)
    lum_id = item["id"]
    if not isinstance(lum_id, int) or isinstance(lum_id, bool):
        raise where.error(f"{what}.id: expected an integer 1..65534, got {lum_id!r}", "id", line)
    radius = item["radius_mm"]
    if not isinstance(radius, int) or isinstance(radius, bool):
        raise where.error(f"{what}.radius_mm: expected an integer (mm), got {radius!r}", "radius_mm", line)
    g = _triple(item["centre_mm"], "centre_mm", where, line)
    m = _triple(item["mark_mm"], "mark_mm", where, line)
    extra = _settings_table(item.get("settings", {}), f"{what}.settings", where, line)
    room = item.get("room", "")
    if not isinstance(room, str):
        raise where.error(f"{what}.room: expected text, got {room!r}", "room", line)
    pairs = {**defaults, **extra, "id": lum_id, "radius": radius,
             "gx": g[0], "gy": g[1], "gz": g[2], "mx": m[0], "my": m[1], "mz": m[2]}
    try:
        s = checked(settings_from_pairs(pairs))
    except ValueError as exc:
        raise where.error(f"luminaire {lum_id} ({what}): {exc}", None) from None
    own = _accuracy(item.get("sigma_mm"), f"{what}.sigma_mm", where, line)
    return Planned(s, room, line + 1 if line >= 0 else None, sigma if own is None else own)


def _cross_checks(layout: Layout, where: _Where) -> None:
    """Duplicate IDs and positions, overlapping discs (errors); flicker and contrast (warnings)."""
    seen: dict[int, Planned] = {}
    for p in layout.luminaires:
        if p.id in seen:
            raise LayoutError(f"{where.path}:{p.line}: duplicate luminaire id {p.id} (also on line "
                              f"{seen[p.id].line})")
        seen[p.id] = p
    items = layout.luminaires
    for i, a in enumerate(items):
        for b in items[i + 1 :]:
            d = math.dist((a.settings.gx, a.settings.gy, a.settings.gz), (b.settings.gx, b.settings.gy, b.settings.gz))
            if d == 0:
                raise LayoutError(f"{where.path}:{b.line}: luminaires {a.id} and {b.id} have the same centre")
            if d < a.settings.radius + b.settings.radius:
                raise LayoutError(f"{where.path}:{b.line}: luminaires {a.id} and {b.id} overlap (centres "
                                  f"{d:.0f} mm apart, radii {a.settings.radius} + {b.settings.radius} mm)")
    for p in items:
        s = p.settings
        if s.rate < FLICKER_SAFE_RATE:
            layout.warnings.append(f"luminaire {p.id}: rate {s.rate} chips/s is below {FLICKER_SAFE_RATE}: "
                                   "visible flicker is possible (SPEC §1.4); for diagnosis only")
        if not DECODABLE_DIM[0] <= s.dim <= DECODABLE_DIM[1]:
            layout.warnings.append(f"luminaire {p.id}: dim {s.dim} % is outside {DECODABLE_DIM[0]}..{DECODABLE_DIM[1]}:"
                                   " receivers may not decode it (SPEC §4)")
        if dimming_moved(s.rate, s.dim):  # what the console answers with ` warn=dim` (SPEC §6.5)
            layout.warnings.append(f"luminaire {p.id}: at {s.rate} chips/s dim {s.dim} % needs a cut the fast-chip "
                                   "rule moves, so the light's level differs from it (SPEC §4); a dim of 20..45, 50, "
                                   "70..95 or 100 keeps it")


def _csv_value(text: str) -> object:
    text = text.strip()
    return int(text) if re.fullmatch(r"-?\d+", text) else text


def _csv_number(value: object) -> object:
    """A cell that may hold a decimal (`sigma_mm`: 2.5) as a number; other text as it is (refused later)."""
    try:
        return float(value) if isinstance(value, str) else value
    except ValueError:
        return value


def parse_csv(text: str, path: str = "layout.csv") -> Layout:
    """A spreadsheet layout: one row per luminaire; columns id, centre_x_mm ... mark_z_mm, radius_mm, optional
    room, sigma_mm (one number: both axes) and setting columns (dim, rate, ...); empty cells take the
    defaults."""
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    need = ("id", *CSV_GEOMETRY, "radius_mm")
    missing = [c for c in need if c not in header]
    if missing:
        raise LayoutError(f"{path}:1: missing column(s) {', '.join(missing)} (the header must have {', '.join(need)})")
    known = set(Settings().keys()) - set(GEOMETRY_SETTINGS)
    for col in header:
        if col not in need and col not in ("room", "sigma_mm") and col not in known:
            raise LayoutError(f"{path}:1: unknown column '{col}' (known: {', '.join(need)}, room, sigma_mm, "
                              f"{', '.join(sorted(known))})")
    entries = []
    for row in reader:
        line = reader.line_num
        if any(v is None for v in row.values()) or None in row:
            raise LayoutError(f"{path}:{line}: expected {len(header)} cells")
        values = {k: _csv_value(v) for k, v in row.items()}
        entry = {"id": values["id"], "radius_mm": values["radius_mm"],
                 "centre_mm": [values[c] for c in CSV_GEOMETRY[:3]], "mark_mm": [values[c] for c in CSV_GEOMETRY[3:]],
                 "settings": {k: v for k, v in values.items() if k in known and v != ""}}
        if values.get("room"):
            entry["room"] = str(values["room"])
        if values.get("sigma_mm", "") != "":
            entry["sigma_mm"] = _csv_number(values["sigma_mm"])
        entries.append(entry)
    return parse_layout({"schema": SCHEMA, "luminaires": entries}, _CsvWhere(path, text))


class _CsvWhere(_Where):
    """Rows are lines: luminaire i is on line i + 2."""

    def entry_line(self, index: int, after: int) -> int | None:
        return index + 2

    def line_of(self, key: str, after: int = 0) -> int | None:
        return after + 1 if after else None


def load_layout(path: Path | str) -> Layout:
    """Read and check a layout file (.toml, .json or .csv)."""
    path = Path(path)
    problem = special_file_problem(path, "a layout file")
    if problem:  # a pipe would block the read
        raise LayoutError(problem)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise LayoutError(f"{path}: is a folder, not a layout file") from None
    except OSError as exc:
        raise LayoutError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise LayoutError(f"{path}: not a text file (a layout is TOML, JSON or CSV in UTF-8)") from None
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return parse_csv(text, str(path))
    where = _Where(str(path), text)
    try:
        data = tomllib.loads(text) if suffix == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LayoutError(f"{path}: not valid TOML ({exc})") from None
    except json.JSONDecodeError as exc:
        raise LayoutError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg}); layouts are .toml, .json or .csv"
                          ) from None
    except RecursionError:  # both parsers recurse per nesting level
        raise LayoutError(f"{path}: nested too deeply to be a layout (see docs/site-layout.md)") from None
    return parse_layout(data, where)


def geometry(s: Settings) -> dict:
    """A luminaire's ID and geometry in the files' vocabulary (layouts, maps, reports; SPEC §6.4's table)."""
    return {"id": s.id, "centre_mm": [s.gx, s.gy, s.gz], "mark_mm": [s.mx, s.my, s.mz], "radius_mm": s.radius}


def file_settings(s: Settings) -> dict:
    """All of a luminaire's settings as files name them: geometry() first, then the other console keys."""
    return {**geometry(s), **{k: v for k, v in s.as_dict().items() if k not in GEOMETRY_SETTINGS}}


def layout_map(luminaires: list[Planned]) -> dict:
    """The positioning map (`arclight.map/1`) of a layout's luminaires, for `arclight locate --map`, with the
    accuracy each position was measured to where the layout states it."""
    from arclight.positioning.map import _mm

    return {"schema": "arclight.map/1",
            "luminaires": [{**geometry(p.settings), **({} if p.sigma_m is None else {"sigma_mm": _mm(p.sigma_m)})}
                           for p in luminaires]}
