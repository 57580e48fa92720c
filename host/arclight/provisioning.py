"""Provision luminaire controllers over any port: a real `/dev/ttyUSB0`, a pty, or `sim://` (the simulated
board), all opened the same way (`arclight.board.ports.open_port`).

Layouts (TOML, JSON, CSV) are read and checked by `arclight.layout` (docs/site-layout.md); every entry is
checked with the console's own rules before anything is sent, so a bad file writes nothing. Every console line
goes out with its check and waits for its reply (`arclight.board.link`, SPEC §6.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from arclight.board.link import ConsoleLink, LinkError
from arclight.layout import LayoutError, layout_map
from arclight.layout import load_layout as _load
from arclight.layout import parse_layout as _parse
from arclight.protocol.console import parse_reply, set_lines
from arclight.protocol.provision import settings_from_pairs
from arclight.protocol.settings import Settings

__all__ = ["LayoutError", "ProvisionError", "Provisioner", "Controller", "layout_map", "load_layout",
           "parse_layout"]


def parse_layout(data: object) -> list[Settings]:
    """Settings of every luminaire in a layout document (see `arclight.layout.parse_layout`)."""
    return [p.settings for p in _parse(data).luminaires]


def load_layout(path: Path) -> list[Settings]:
    """Settings of every luminaire in a layout file (.toml, .json, .csv)."""
    return [p.settings for p in _load(path).luminaires]


class ProvisionError(RuntimeError):
    """The board refused or did not answer; the message says what happened and what was left."""


@dataclass(frozen=True)
class Controller:
    """What a controller says about itself (IDENT) and what it holds (GET, TEST)."""

    serial: str
    firmware: str
    board: str
    settings: Settings
    saved_slots: int  # valid EEPROM slots: 0 for a controller never provisioned


@dataclass
class Provisioner:
    """Talks to one controller's console over an open pyserial-like port (one line in flight, with checks)."""

    port: object
    timeout: float = 2.0
    link: ConsoleLink = field(init=False)

    def __post_init__(self) -> None:
        self.link = ConsoleLink(self.port, timeout=self.timeout)

    def command(self, line: str) -> str:
        """Send one command line (with its check); return its OK/ERR reply."""
        try:
            return self.link.command(line)
        except LinkError as exc:
            raise ProvisionError(str(exc)) from None

    def _fields(self, line: str) -> dict[str, str]:
        ok, fields, text = parse_reply(self.command(line))
        if not ok:
            raise ProvisionError(f"`{line}` failed: {text}")
        return fields

    def current(self) -> Settings:
        """The controller's live settings (GET)."""
        try:
            return settings_from_pairs(self._fields("GET"))
        except ValueError as exc:
            raise ProvisionError(f"the controller's GET reply does not parse ({exc}): is it arclight firmware?"
                                 ) from None

    def identify(self) -> Controller:
        """IDENT, GET and TEST: serial, firmware, board, live settings and how many EEPROM slots are valid."""
        ident = self._fields("IDENT")
        settings = self.current()
        reply = self.command("TEST")
        slots = int(parse_reply(reply)[1].get("slots", "0")) if reply.startswith("OK") else 0
        return Controller(ident.get("serial", "?"), ident.get("fw", "?"), ident.get("board", "?"), settings, slots)

    def apply(self, target: Settings, overwrite: bool = True, holder: Controller | None = None
              ) -> list[tuple[str, str]]:
        """SET what differs, SAVE, LOAD (what a reset loads) and check with GET; returns the transcript
        (empty when the controller already held `target`, saved). A controller that holds another luminaire
        is refused unless `overwrite`. On a refusal, LOAD restores the saved settings."""
        holder = holder or self.identify()
        live = holder.settings
        if holder.saved_slots and live.id != target.id and not overwrite:
            raise ProvisionError(f"controller {holder.serial} already holds luminaire {live.id}, not {target.id}: "
                                 "nothing written (pass --overwrite to replace it)")
        transcript: list[tuple[str, str]] = []
        changes = set_lines(target, live)
        if not changes and parse_reply(self.command("STATUS"))[1].get("saved") == "yes":
            return transcript  # already provisioned: no EEPROM write
        for line in [*changes, "SAVE"]:
            reply = self.command(line)
            transcript.append((line, reply))
            if not parse_reply(reply)[0]:
                revert = self.command("LOAD")
                raise ProvisionError(f"the controller refused `{line}`: {reply}; unsaved changes discarded "
                                     f"({revert}); its EEPROM still holds the previous settings")
            if line.startswith("SET ") and reply.split()[1] != f"{line.split()[1]}={line.split()[2]}":
                raise ProvisionError(f"the controller answered `{reply}` to `{line}`: the line was damaged on "
                                     "the way; nothing saved (rerun)")
        load = self.command("LOAD")
        transcript.append(("LOAD", load))
        if not parse_reply(load)[0] or self.current() != target:
            raise ProvisionError("after SAVE and LOAD the controller's settings differ from the layout's "
                                 "(rerun; if it persists, the controller's EEPROM may be worn)")
        return transcript
