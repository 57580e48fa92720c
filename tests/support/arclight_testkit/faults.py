"""Faults on a real serial line, for commissioning tests and benchmark S6: bytes dropped or garbled on the way
to the controller, the port closing mid-command, a controller that stops answering, a reset during SAVE, and
a machine so loaded that the host and the simulated board both stop for a while.

`FaultyPort` wraps an open port (a simulated board's pty, or a real one) and changes only what is written,
each fault at a fixed rate from a seeded generator, so a run can be repeated; it counts what it did.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np
import serial


@dataclass(frozen=True)
class FaultRates:
    """Probabilities: per byte written (drop, garble), per line written (close, stall, starve; reset_on_save:
    per SAVE). A starved line's next read stops the simulated board and this process for `starve_s` and
    returns nothing, as a poll on a machine starved by other load does."""

    drop: float = 0.0
    garble: float = 0.0
    close: float = 0.0
    stall: float = 0.0
    reset_on_save: float = 0.0
    starve: float = 0.0
    starve_s: float = 1.0


class FaultyPort:
    """A pyserial-like port whose writes suffer `rates`; reads pass through."""

    def __init__(self, port: object, rates: FaultRates, seed: int, counts: Counter | None = None) -> None:
        """`counts` (shared between ports, e.g. by a benchmark) receives one count per injected fault."""
        self.port = port
        self.rates = rates
        self.rng = np.random.default_rng(seed)
        self.counts = counts if counts is not None else Counter()
        self.board = getattr(port, "board", None)
        self._closed = False
        self._starve_next_read = False

    def __getattr__(self, name: str) -> object:
        return getattr(self.port, name)

    def write(self, data: bytes) -> int:
        """Write `data` with faults; raises SerialException for an injected unplug."""
        if self._closed:
            raise serial.SerialException("write on a closed port (the controller was unplugged)")
        r = self.rates
        if r.close and self.rng.random() < r.close:
            self.counts["port closed"] += 1
            self._closed = True
            self.port.close()  # type: ignore[attr-defined]
            raise serial.SerialException("device reports readiness to read but returned no data "
                                         "(device disconnected or multiple access on port?)")
        if r.stall and self.rng.random() < r.stall:
            self.counts["line swallowed"] += 1
            return len(data)
        out = bytearray()
        for b in data:
            if r.drop and self.rng.random() < r.drop:
                self.counts["byte dropped"] += 1
                continue
            if r.garble and self.rng.random() < r.garble:
                self.counts["byte garbled"] += 1
                b ^= 1 << int(self.rng.integers(8))
            out.append(b)
        n = self.port.write(bytes(out))  # type: ignore[attr-defined]
        if r.starve and self.rng.random() < r.starve:
            self.counts["machine starved"] += 1
            self._starve_next_read = True
        if r.reset_on_save and data.startswith(b"SAVE") and self.rng.random() < r.reset_on_save:
            self.counts["reset during SAVE"] += 1
            self._reset_later(float(self.rng.uniform(0.0, 0.02)))  # a SAVE takes ~20 ms on the simulated board
        return n if n is not None else len(data)

    def _reset_later(self, delay_s: float) -> None:
        """Reset the simulated controller `delay_s` after now (during or right after its EEPROM writes)."""
        pty = self.board.pty if self.board is not None else None
        if pty is None:
            return

        def pulse() -> None:
            time.sleep(delay_s)
            try:
                os.close(os.open(pty, os.O_RDWR | os.O_NOCTTY))  # the simulated DTR
            except OSError:
                pass

        threading.Thread(target=pulse, daemon=True).start()

    def read(self, n: int = 1) -> bytes:
        """Read through (a closed port raises as pyserial does)."""
        if self._closed:
            raise serial.SerialException("read on a closed port (the controller was unplugged)")
        if self._starve_next_read:
            self._starve_next_read = False
            self._starve(self.rates.starve_s)
            return b""
        return self.port.read(n)  # type: ignore[attr-defined]

    def _starve(self, seconds: float) -> None:
        """Stop the simulated board's harness and this thread for `seconds`, then let both go on."""
        proc = getattr(self.board, "proc", None)
        if proc is not None:
            proc.send_signal(signal.SIGSTOP)
        try:
            time.sleep(seconds)
        finally:
            if proc is not None:
                proc.send_signal(signal.SIGCONT)

    @property
    def in_waiting(self) -> int:
        """Bytes waiting (a closed port raises as pyserial does)."""
        if self._closed:
            raise serial.SerialException("the controller was unplugged")
        return self.port.in_waiting  # type: ignore[attr-defined]

    def close(self) -> None:
        """Close the real port (stops a simulated board)."""
        self._closed = True
        self.port.close()  # type: ignore[attr-defined]
