"""Open any luminaire port by URL: a device, a pyserial URL (loop://, spy://, socket://) or sim://.

`sim://[BOARD][?elf=PATH&bootloader=optiboot&eeprom=PATH&record=PATH]` starts the simulated board
(arclight-simboard on the built firmware) and returns a pyserial port on its pty; closing the port stops
the harness. So a test opens `sim://` exactly as a user opens `/dev/ttyUSB0` (principle 8).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

import serial

from arclight.board.simboard import BOARDS, SimBoard, SimBoardError

DEFAULT_BAUD = 115200
SIM_OPTIONS = ("elf", "bootloader", "eeprom", "record")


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
        elif key == "record":
            kwargs["record"] = Path(value)
        else:
            kwargs[key] = Path(value)
    return kwargs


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
        return serial.serial_for_url(url, baudrate=baudrate, timeout=timeout)
    except (serial.SerialException, ValueError) as exc:
        raise serial.SerialException(
            f"cannot open port {url!r}: {exc} (use a device such as /dev/ttyUSB0, loop://, spy://DEVICE or sim://)"
        ) from exc
