"""Serial provisioning protocol (SPEC §6): the reference console and helpers for programs that talk to it.

`Console` is the behaviour the firmware's console must reproduce byte for byte (the console vectors are
generated from it); `parse_reply` and `set_lines` are what a provisioning program uses.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from arclight.protocol import gopa
from arclight.protocol.crc import crc8
from arclight.protocol.schedule import dimming_moved
from arclight.protocol.settings import (
    EEPROM_SIZE,
    ENUMS,
    INT_RANGES,
    SLOT_ADDR,
    SLOT_LEN,
    Settings,
    consistency_error,
    load_eeprom,
    save_eeprom,
    unpack_slot,
)

FW_VERSION = "0.1.0"
MAX_LINE = 96
ECHO_MAX = 16
COMMANDS = ("IDENT", "GET", "SET", "SAVE", "LOAD", "FACTORY", "TEST", "STATUS", "HELP")
_NUMBER = re.compile(r"-?[0-9]{1,10}")
_GRID = re.compile(r"([0-9])[xX]([0-9])")
_CHECK = re.compile(rb"\*([0-9A-Fa-f]{2})\Z")


class ConsoleError(Exception):
    """An ERR reply: its two-digit code and message."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"ERR {code:02d} {message}")
        self.code = code
        self.message = message


def _echo(token: str) -> str:
    return token[:ECHO_MAX]


def parse_value(key: str, token: str, live: Settings) -> int | str:
    """Validate one SET value; returns the normalised value or raises ConsoleError (SPEC §6.3-6.4)."""
    if key in INT_RANGES:
        if not _NUMBER.fullmatch(token):
            raise ConsoleError(4, f"bad number '{_echo(token)}' for {key}")
        value = int(token)
        lo, hi = INT_RANGES[key]
        if not lo <= value <= hi:
            raise ConsoleError(5, f"{key} out of range {lo}..{hi}")
        return value
    if key in ENUMS:
        if token.lower() not in ENUMS[key]:
            raise ConsoleError(12, f"bad value '{_echo(token)}' for {key}")
        return token.lower()
    if key == "grid":
        match = _GRID.fullmatch(token)
        if not match or gopa.grid_error(int(match[1]), int(match[2])):
            raise ConsoleError(12, f"bad value '{_echo(token)}' for {key}")
        return f"{match[1]}x{match[2]}"
    code = token.upper()
    m, n = live.grid_dims()
    if gopa.code_error(code, m, n):
        raise ConsoleError(12, f"bad value '{_echo(token)}' for {key}")
    return code


def warning(key: str, value: int | str, live: Settings | None = None) -> str:
    """The ` warn=...` suffix SPEC §6.5 asks for, or ''; with the live settings also v1.2's ` warn=dim` (a SET of
    rate or dim whose level §4's fast-chip rule moves)."""
    out = ""
    if key == "rate" and isinstance(value, int) and value < 10000:
        out = " warn=flicker"
    if key == "dim" and isinstance(value, int) and not 10 <= value <= 90:
        out = " warn=contrast"
    if key in ("rate", "dim") and live is not None and dimming_moved(live.rate, live.dim):
        out += " warn=dim"
    return out


@dataclass
class Console:
    """The controller's console: live settings, EEPROM image, health counters, one reply per line."""

    eeprom: bytearray = field(default_factory=lambda: bytearray(b"\xff" * EEPROM_SIZE))
    board: str = "native"
    serial: int = 0x00000000
    frames: int = 0
    errors: int = 0
    last_error: int = 0
    lost_bytes: int = 0  # bytes the board's receiver lost (STATUS lost=); the board counts them, not the console
    refused: int = 0  # lines refused for a lost byte (ERR 13) or a failed check (ERR 14)
    live: Settings = field(default_factory=Settings)
    saved: Settings | None = None
    _buffer: bytearray = field(default_factory=bytearray)
    _overflow: bool = False
    _lost: bool = False

    def boot(self) -> str:
        """Load settings as at reset and return the banner line."""
        loaded = load_eeprom(bytes(self.eeprom))
        if loaded:
            self.live = self.saved = loaded[0]
        else:
            self.live, self.saved = Settings(), None
        source = "eeprom" if loaded else "defaults"
        return f"ARCLIGHT BOOT fw={FW_VERSION} proto=1 settings={source}"

    def mark_lost(self) -> None:
        """A byte was lost just before the next byte fed: the line it belongs to is refused (ERR 13)."""
        self._lost = True

    def feed(self, data: bytes) -> list[str]:
        """Feed received bytes; returns the reply lines (without CRLF) for every completed line."""
        replies = []
        for byte in data:
            if byte == 0x0D:
                continue
            if byte == 0x0A:
                replies.append(self._finish_line())
            elif len(self._buffer) < MAX_LINE:
                self._buffer.append(byte)
            else:
                self._overflow = True
        return replies

    def _finish_line(self) -> str:
        line, overflow, lost = bytes(self._buffer), self._overflow, self._lost
        self._buffer.clear()
        self._overflow = self._lost = False
        check = None if overflow else _CHECK.search(line)
        try:
            if lost or (check and crc8(line[:-3]) != int(check[1], 16)):
                self.refused += 1
                raise ConsoleError(13 if lost else 14, f"{'byte lost' if lost else 'check failed'}: resend")
            if overflow:
                raise ConsoleError(6, f"line too long (max {MAX_LINE} characters)")
            bad = next((b for b in line if not 0x20 <= b <= 0x7E), None)
            if bad is not None:
                raise ConsoleError(7, f"invalid byte 0x{bad:02X} (printable ASCII only)")
            return self.execute(line[:-3].decode("ascii") if check else line.decode("ascii"))
        except ConsoleError as err:
            self.errors += 1
            self.last_error = err.code
            return str(err)

    def execute(self, line: str) -> str:
        """Run one printable command line; returns the OK reply or raises ConsoleError."""
        tokens = line.split()
        if not tokens:
            return "OK"
        word, args = tokens[0].upper(), tokens[1:]
        handler = getattr(self, f"_cmd_{word.lower()}", None) if word in COMMANDS else None
        if handler is None:
            raise ConsoleError(1, f"unknown command '{_echo(tokens[0])}' (try HELP)")
        return handler(args)

    @staticmethod
    def _no_args(args: list[str]) -> None:
        if args:
            raise ConsoleError(10, "too many arguments")

    def _key(self, token: str) -> str:
        key = token.lower()
        if key not in self.live.keys():
            raise ConsoleError(3, f"unknown setting '{_echo(token)}' (try GET)")
        return key

    def _cmd_ident(self, args: list[str]) -> str:
        self._no_args(args)
        return (f"OK IDENT model=arclight-luminaire fw={FW_VERSION} proto=1 board={self.board} "
                f"serial={self.serial:08X}")

    def _cmd_get(self, args: list[str]) -> str:
        if len(args) > 1:
            raise ConsoleError(10, "too many arguments")
        if args:
            key = self._key(args[0])
            return f"OK {key}={self.live.value_text(key)}"
        return "OK GET " + " ".join(f"{k}={self.live.value_text(k)}" for k in self.live.keys())

    def _cmd_set(self, args: list[str]) -> str:
        if len(args) < 2:
            raise ConsoleError(2, "missing argument (usage: GET [key] | SET <key> <value>)")
        if len(args) > 2:
            raise ConsoleError(10, "too many arguments")
        key = self._key(args[0])
        value = parse_value(key, args[1], self.live)
        self.live = self.live.with_value(key, value)
        return f"OK {key}={value}{warning(key, value, self.live)}"

    def _save(self, word: str) -> str:
        problem = consistency_error(self.live)
        if problem:
            raise ConsoleError(11, f"inconsistent: {problem}")
        slot, seq = save_eeprom(self.eeprom, self.live)
        self.saved = self.live
        return f"OK {word} slot={slot} seq={seq}"

    def _cmd_save(self, args: list[str]) -> str:
        self._no_args(args)
        return self._save("SAVE")

    def _cmd_load(self, args: list[str]) -> str:
        self._no_args(args)
        loaded = load_eeprom(bytes(self.eeprom))
        if loaded is None:
            raise ConsoleError(8, "eeprom: no valid settings")
        self.live = self.saved = loaded[0]
        return f"OK LOAD slot={loaded[1]} seq={loaded[2]}"

    def _cmd_factory(self, args: list[str]) -> str:
        self._no_args(args)
        self.live = Settings()
        return self._save("FACTORY")

    def _cmd_test(self, args: list[str]) -> str:
        self._no_args(args)
        if consistency_error(self.live):
            raise ConsoleError(9, "self-test failed: settings")
        slots = sum(1 for addr in SLOT_ADDR if unpack_slot(bytes(self.eeprom[addr : addr + SLOT_LEN])))
        return f"OK TEST slots={slots} settings=ok"

    def _cmd_status(self, args: list[str]) -> str:
        self._no_args(args)
        saved = "yes" if self.saved == self.live else "no"
        return (f"OK STATUS mode={self.live.mode} pattern={self.live.pattern} frames={self.frames} "
                f"saved={saved} errors={self.errors} last={self.last_error:02d} lost={self.lost_bytes} "
                f"refused={self.refused}")

    def _cmd_help(self, args: list[str]) -> str:
        self._no_args(args)
        return "OK HELP " + " ".join(COMMANDS)


def parse_reply(line: str) -> tuple[bool, dict[str, str], str]:
    """Split a reply line into (ok, key=value fields, text); raises ValueError for a non-reply line."""
    if line == "OK" or line.startswith("OK "):
        fields = dict(tok.split("=", 1) for tok in line.split()[1:] if "=" in tok)
        return True, fields, line[3:]
    if line.startswith("ERR "):
        return False, {"code": line[4:6]}, line[7:]
    raise ValueError(f"not a console reply: {line!r}")


def with_check(line: str) -> str:
    """The line with its check suffix `*HH` (SPEC §6.1): crc8 of the line's bytes, two upper-case hex digits."""
    return f"{line}*{crc8(line.encode('ascii')):02X}"


def set_lines(settings: Settings, base: Settings | None = None) -> list[str]:
    """SET command lines that turn `base` (default: the factory settings) into `settings`; grid before code."""
    base = base or Settings()
    return [f"SET {k} {settings.value_text(k)}" for k in settings.keys()
            if settings.value_text(k) != base.value_text(k)]
