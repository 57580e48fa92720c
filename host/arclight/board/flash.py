"""Flashing a controller: the right avrdude programmer and baud per board, then the firmware banner read back.

Boards (the Arduino IDE's own settings): `uno` optiboot at 115200 baud; `nano` the new (optiboot) Nano
bootloader, 115200; `nano-old` the ATmegaBOOT of Nanos sold before 2018, 57600. avrdude resets the board
through DTR, writes, and verifies every byte it wrote (its default); we then open the port (another DTR
reset) and wait for `ARCLIGHT BOOT fw=...`.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from arclight.paths import firmware_build, repo_root

BOARDS = {"uno": ("uno", 115200), "nano": ("nano", 115200), "nano-old": ("nano", 57600)}  # build, baud
AVRDUDE_TIMEOUT_S = 120.0
BANNER = re.compile(r"ARCLIGHT BOOT fw=(\S+)")


class FlashError(RuntimeError):
    """Flashing failed; the message names the cause and the way out."""


@dataclass(frozen=True)
class FlashResult:
    """What was written where, and what the board said afterwards."""

    port: str
    hex_path: Path
    bytes_verified: int
    banner: str
    seconds: float


def firmware_hex(board: str, build: bool = True) -> Path:
    """The board's HEX, built first when the firmware sources are here (`make -C firmware all`)."""
    if board not in BOARDS:
        raise FlashError(f"unknown board {board!r}: choose one of {', '.join(BOARDS)}")
    hex_path = firmware_build() / BOARDS[board][0] / "arclight_luminaire.hex"
    makefile = repo_root() / "firmware" / "Makefile"
    if build and makefile.is_file() and shutil.which("make"):
        proc = subprocess.run(["make", "-s", "-C", str(makefile.parent), "all"], capture_output=True, text=True,
                              timeout=600)
        if proc.returncode != 0:
            raise FlashError(f"building the firmware failed (make -C firmware all):\n{proc.stdout[-800:]}"
                             f"{proc.stderr[-800:]}")
    if not hex_path.is_file():
        raise FlashError(f"no firmware image {hex_path}: run `make firmware`")
    return hex_path


def _avrdude_problem(log: str, port: str) -> str:
    """One line for avrdude's failure, with the way out."""
    if re.search(r"can't open device|No such file|cannot open port", log, re.I):
        if "://" in port:  # a network or pyserial URL: there is a name, nothing listens on it
            return f"cannot open {port}: nothing answers there (is the serial bridge running, the address right?)"
        return f"cannot open {port}: no such port (see `arclight ports`)"
    if re.search(r"busy|Permission denied|in use", log, re.I):
        return (f"{port} is busy or not permitted: close the program using it (serial monitor, `arclight console`)"
                " or add yourself to the dialout group")
    if re.search(r"not in sync|not responding|programmer is not responding|timeout", log, re.I):
        return (f"the board on {port} does not answer its bootloader: check --board (nano-old for Nanos with the "
                "old bootloader), the cable, and press reset just before flashing if its auto-reset is broken")
    if re.search(r"verification error|content mismatch", log, re.I):
        return f"verification failed on {port}: the flash does not hold what was written; flash again"
    tail = [line for line in log.strip().splitlines() if line.strip()][-2:]
    return "avrdude failed: " + " / ".join(tail)


def run_avrdude(port: str, board: str, hex_path: Path, attempts: int = 3, timeout: float = AVRDUDE_TIMEOUT_S
                ) -> int:
    """Write and verify `hex_path` (`attempts` bootloader syncs, ~6 s each); returns the bytes verified."""
    avrdude = shutil.which("avrdude")
    if avrdude is None:
        raise FlashError("avrdude is not installed: `make setup` (Debian package avrdude)")
    baud = BOARDS[board][1]
    cmd = [avrdude, "-c", "arduino", "-p", "m328p", "-P", port, "-b", str(baud), "-x", f"attempts={attempts}",
           "-D", "-U", f"flash:w:{hex_path}:i"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise FlashError(f"avrdude did not finish within {timeout:.0f} s on {port}: is it the right port and board?"
                         ) from None
    log = proc.stdout + proc.stderr
    m = re.search(r"(\d+) bytes of flash verified", log)
    if proc.returncode != 0 or not m:
        raise FlashError(_avrdude_problem(log, port))
    return int(m.group(1))


def read_banner(port: str, timeout: float = 6.0) -> str:
    """Open the port (a DTR reset on an Uno or Nano) and return the firmware's boot banner."""
    from arclight.board.link import ConsoleLink, LinkError
    from arclight.board.ports import open_port

    try:
        ser = open_port(port, timeout=0.2)
    except Exception as exc:
        raise FlashError(f"flashed, but cannot open {port} again to read the banner: {exc}") from None
    try:
        link = ConsoleLink(ser, timeout=timeout, name=port)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not link.banners:
            link.reply("", timeout=0.3)
        if link.banners:
            return link.banners[-1]
        fields = link.fields("IDENT")  # no reset on open (some adapters): ask instead
        return f"ARCLIGHT BOOT fw={fields.get('fw', '?')} (IDENT; no reset on open)"
    except LinkError as exc:
        raise FlashError(f"flashed and verified, but the board does not answer on {port}: {exc}") from None
    finally:
        ser.close()


def flash(port: str, board: str, build: bool = True, attempts: int = 3) -> FlashResult:
    """Build if needed, write and verify with avrdude, read the banner back."""
    t0 = time.monotonic()
    hex_path = firmware_hex(board, build)
    verified = run_avrdude(port, board, hex_path, attempts)
    banner = read_banner(port)
    return FlashResult(port, hex_path, verified, banner, time.monotonic() - t0)
