"""Provision luminaire controllers from a site layout file, over any port: a real `/dev/ttyUSB0`, a pty, or
`sim://` (the simulated board), all opened the same way (`arclight.board.ports.open_port`).

Layout file (`arclight.layout/1`), millimetres in the world frame (z up):
    {"schema": "arclight.layout/1",
     "defaults": {"rate": 50000, "dim": 50},          # optional: settings for every luminaire
     "luminaires": [{"id": 101, "centre_mm": [2000, 2000, 3000], "mark_mm": [2000, 2150, 3000],
                     "radius_mm": 150, "settings": {"chunk": 2}}]}   # settings: optional, per luminaire
Every entry is checked with the console's own rules before anything is sent, so a bad file writes nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from arclight.protocol.console import parse_reply, set_lines
from arclight.protocol.provision import checked, settings_from_pairs
from arclight.protocol.settings import Settings

SCHEMA = "arclight.layout/1"


class LayoutError(ValueError):
    """A layout file is malformed; the message names the field and the rule."""


class ProvisionError(RuntimeError):
    """The board refused or did not answer; the message says what happened and what was left."""


def _triple(obj: object, where: str) -> tuple[int, int, int]:
    if not (isinstance(obj, list) and len(obj) == 3 and all(isinstance(v, int) for v in obj)):
        raise LayoutError(f"{where}: expected a list of 3 integers (mm)")
    return obj[0], obj[1], obj[2]


def parse_layout(data: object) -> list[Settings]:
    """Settings of every luminaire in a layout dict; LayoutError names the first bad field."""
    if not isinstance(data, dict) or data.get("schema") != SCHEMA:
        raise LayoutError(f"schema: expected {SCHEMA!r}")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise LayoutError("defaults: expected an object of settings")
    entries = data.get("luminaires")
    if not isinstance(entries, list) or not entries:
        raise LayoutError("luminaires: expected a non-empty list")
    out, seen = [], set()
    for i, item in enumerate(entries):
        where = f"luminaires[{i}]"
        if not isinstance(item, dict):
            raise LayoutError(f"{where}: expected an object")
        g = _triple(item.get("centre_mm"), f"{where}.centre_mm")
        m = _triple(item.get("mark_mm"), f"{where}.mark_mm")
        extra = item.get("settings", {})
        if not isinstance(extra, dict):
            raise LayoutError(f"{where}.settings: expected an object of settings")
        pairs = {**defaults, **extra, "id": item.get("id"), "radius": item.get("radius_mm"),
                 "gx": g[0], "gy": g[1], "gz": g[2], "mx": m[0], "my": m[1], "mz": m[2]}
        try:
            s = checked(settings_from_pairs(pairs))
        except ValueError as exc:
            raise LayoutError(f"{where}: {exc}") from None
        if s.id in seen:
            raise LayoutError(f"{where}.id: duplicate luminaire id {s.id}")
        seen.add(s.id)
        out.append(s)
    return out


def load_layout(path: Path) -> list[Settings]:
    """Read and check a layout file."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise LayoutError(f"{path}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise LayoutError(f"{path}: not valid JSON ({exc})") from None
    return parse_layout(data)


def layout_map(luminaires: list[Settings]) -> dict:
    """The positioning map (`arclight.map/1`, metres) of a layout, for `arclight locate --map`."""
    return {"schema": "arclight.map/1",
            "luminaires": [{"id": str(s.id), "centre_m": [s.gx / 1e3, s.gy / 1e3, s.gz / 1e3],
                            "mark_m": [s.mx / 1e3, s.my / 1e3, s.mz / 1e3], "radius_m": s.radius / 1e3}
                           for s in luminaires]}


@dataclass
class Provisioner:
    """Talks to one controller's console over an open pyserial-like port (one reply per line, SPEC §6)."""

    port: object
    max_lines: int = 8

    def command(self, line: str) -> str:
        """Send one command line; return its OK/ERR reply (other lines, like a boot banner, are skipped)."""
        self.port.write((line + "\n").encode("ascii"))
        for _ in range(self.max_lines):
            got = self.port.readline().decode("ascii", errors="replace").rstrip("\r\n")
            if got.startswith(("OK", "ERR")):
                return got
            if not got:
                break
        raise ProvisionError(f"no reply to `{line}`: check the port, the baud rate (115200) and that the "
                             "controller runs arclight firmware")

    def current(self) -> Settings:
        """The controller's live settings (GET)."""
        ok, fields, text = parse_reply(self.command("GET"))
        if not ok:
            raise ProvisionError(f"GET failed: {text}")
        return settings_from_pairs(fields)

    def apply(self, target: Settings) -> list[tuple[str, str]]:
        """SET what differs, SAVE, and check with GET. On a refusal, LOAD restores the saved settings."""
        transcript = []
        changes = set_lines(target, self.current())
        if not changes and parse_reply(self.command("STATUS"))[1].get("saved") == "yes":
            return transcript  # already provisioned: no EEPROM write
        for line in [*changes, "SAVE"]:
            reply = self.command(line)
            transcript.append((line, reply))
            if not parse_reply(reply)[0]:
                revert = self.command("LOAD")
                raise ProvisionError(f"the controller refused `{line}`: {reply}; unsaved changes discarded "
                                     f"({revert}); its EEPROM still holds the previous settings")
        if self.current() != target:
            raise ProvisionError("after SAVE the controller's settings differ from the layout's")
        return transcript
