"""Open any luminaire port by URL: a device, a pyserial URL (loop://, spy://, socket://) or sim://.

`sim://[BOARD][?elf=PATH&bootloader=optiboot&eeprom=PATH&record=PATH&dtr_reset=1]` starts the simulated board
(arclight-simboard on the built firmware) and returns a pyserial port on its pty; closing the port stops
the harness. So a test opens `sim://` exactly as a user opens `/dev/ttyUSB0` (principle 8).
"""

from __future__ import annotations

import stat
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import serial

from arclight.board.simboard import BOARDS, SimBoard, SimBoardError

DEFAULT_BAUD = 115200
SIM_OPTIONS = ("elf", "bootloader", "eeprom", "record", "dtr_reset")


class SimSerial(serial.Serial):
    """A pyserial port on a simulated board's pty that stops the board when closed."""

    board: SimBoard | None = None

    def close(self) -> None:
        """Close the port, then stop the harness and remove its temporary folder."""
        try:
            super().close()
        finally:
            board, self.board = self.board, None
            if board is not None:
                board.close()


def parse_sim_url(url: str) -> dict[str, Any]:
    """Split a sim:// URL into SimBoard keyword arguments; raises ValueError on unknown parts."""
    parts = urlsplit(url)
    if parts.scheme != "sim":
        raise ValueError(f"not a sim:// URL: {url!r}")
    board = (parts.netloc or parts.path.strip("/") or "uno").lower()
    if board not in BOARDS:
        raise ValueError(f"sim:// board must be one of {', '.join(BOARDS)}, got {board!r}")
    kwargs: dict[str, Any] = {"board": board}
    for key, values in parse_qs(parts.query, keep_blank_values=True).items():
        if key not in SIM_OPTIONS:
            raise ValueError(f"unknown sim:// option {key!r}; known: {', '.join(SIM_OPTIONS)}")
        value = values[-1]
        if key == "bootloader":
            kwargs["bootloader"] = value
        elif key == "dtr_reset":
            kwargs["dtr_reset"] = value.lower() in ("", "1", "yes", "true")
        elif key == "record":
            kwargs["record"] = Path(value)
        else:
            kwargs[key] = Path(value)
    return kwargs


def port_problem(url: str) -> str | None:
    """Why `url` cannot name a port, found before anything is opened or written (a sim:// URL that does not
    parse, a device path that does not exist or is not a serial device), or None."""
    if url.startswith("sim:"):
        try:
            kwargs = parse_sim_url(url)
        except ValueError as exc:
            return f"cannot open {url}: {exc}"
        for key in ("elf", "bootloader"):
            path = kwargs.get(key)
            if path is not None and path != "optiboot" and not Path(path).is_file():
                return f"cannot open {url}: {key} {path} is not a file (run `make firmware`, or fix the URL)"
        return None
    if "://" in url:  # pyserial's URL handlers (loop://, spy://, socket://): the scheme now, the rest on open
        try:
            serial.serial_for_url(url, do_not_open=True)
        except (ValueError, serial.SerialException) as exc:
            return f"cannot open {url}: {exc} (use a device such as /dev/ttyUSB0, loop://, spy://DEVICE or sim://)"
        return None
    try:
        mode = Path(url).stat().st_mode
    except OSError:
        return f"cannot open {url}: no such port (see `arclight ports`)"
    if not stat.S_ISCHR(mode):
        what = "a folder" if stat.S_ISDIR(mode) else "a file"
        return f"cannot open {url}: it is {what}, not a serial device (see `arclight ports` for the controllers)"
    return None


def open_port(url: str, baudrate: int = DEFAULT_BAUD, timeout: float | None = 2.0) -> serial.SerialBase:
    """Open a port by URL or device path; sim:// starts a simulated board that lives as long as the port."""
    if url.startswith("sim:"):
        try:
            kwargs = parse_sim_url(url)
        except ValueError as exc:
            raise SimBoardError(str(exc)) from exc
        board = SimBoard(wait_client=True, **kwargs)
        board.start()
        try:
            port = SimSerial(board.pty, baudrate=baudrate, timeout=timeout)
        except Exception:
            board.close()
            raise
        port.board = board
        board.release()  # the port is open and flushed: start the CPU, nothing is lost
        return port
    try:
        if url.startswith("/"):  # a device: locked, so two programs never talk to one controller at once
            return serial.Serial(url, baudrate=baudrate, timeout=timeout, exclusive=True)
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout)
    except (serial.SerialException, ValueError) as exc:
        if "lock" in str(exc).lower():
            raise serial.SerialException(
                f"port {url} is busy: another program has it open (a serial monitor, `arclight console`); "
                "close it and try again") from exc
        raise serial.SerialException(
            f"cannot open port {url!r}: {exc} (use a device such as /dev/ttyUSB0, loop://, spy://DEVICE or sim://)"
        ) from exc


# USB serial adapters found on Arduino Unos and Nanos (VID, PID) -> what they usually are.
KNOWN_ADAPTERS = {(0x2341, 0x0043): "Arduino Uno (ATmega16U2)", (0x2341, 0x0001): "Arduino Uno (8U2)",
                  (0x2A03, 0x0043): "Arduino Uno (arduino.org)", (0x1A86, 0x7523): "CH340 (Nano clone)",
                  (0x0403, 0x6001): "FTDI FT232R (Nano, old bootloader)", (0x10C4, 0xEA60): "CP210x"}


def usb_ports() -> list[dict[str, str]]:
    """Serial ports with a USB VID:PID (pyserial's list_ports): device, vid_pid, description, serial, likely."""
    from serial.tools import list_ports

    out = []
    for p in sorted(list_ports.comports(), key=lambda p: p.device):
        if p.vid is None:
            continue
        out.append({"device": p.device, "vid_pid": f"{p.vid:04X}:{p.pid:04X}", "description": p.description or "",
                    "serial": p.serial_number or "", "likely": KNOWN_ADAPTERS.get((p.vid, p.pid), "")})
    return out
