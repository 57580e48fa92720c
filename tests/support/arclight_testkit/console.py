"""Console clients for tests and benches: reply matching, windowed sessions, the fuzz generator and the
paste judge (SPEC §6.1: each line applied exactly, or refused and reported)."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np

from arclight.board.link import ConsoleLink
from arclight.protocol.console import with_check


class ConsoleClient:
    """Line-oriented client of the luminaire console on a pyserial port (skips non-reply lines)."""

    def __init__(self, port: object, timeout: float = 10.0) -> None:
        """Wrap an open port; `timeout` bounds the wait for each reply line."""
        self.port = port
        self.timeout = timeout
        self._buf = b""

    def readline(self) -> bytes:
        """The next CRLF-terminated line (without CRLF); raises TimeoutError."""
        deadline = time.monotonic() + self.timeout
        while b"\r\n" not in self._buf:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply line within {self.timeout} s (pending {self._buf[-80:]!r})")
            chunk = self.port.read(self.port.in_waiting or 1)  # type: ignore[attr-defined]
            self._buf += chunk
        line, self._buf = self._buf.split(b"\r\n", 1)
        return line

    def reply(self) -> bytes:
        """The next reply line (starting with OK or ERR); banners and other lines are skipped."""
        while True:
            line = self.readline()
            if line.startswith(b"OK") or line.startswith(b"ERR"):
                return line

    def command(self, line: bytes | str) -> bytes:
        """Send one line (LF added) and return its reply."""
        data = line.encode() if isinstance(line, str) else line
        self.port.write(data + b"\n")  # type: ignore[attr-defined]
        return self.reply()


def windowed_session(port: object, lines: list[bytes], window: int = 48, timeout: float = 20.0) -> list[bytes]:
    """Send lines (LF added) keeping at most `window` unanswered input bytes; one reply line per line.

    The board's RX ring holds 64 bytes and replies are longer than most commands, so a client that only
    writes would overrun it; this is the flow control a provisioning program uses.
    """
    client = ConsoleClient(port, timeout=timeout)
    replies: list[bytes] = []
    pending: list[int] = []
    outstanding = 0
    i = 0
    while len(replies) < len(lines):
        while i < len(lines) and (not pending or outstanding + len(lines[i]) + 1 <= window):
            data = lines[i] + b"\n"
            port.write(data)  # type: ignore[attr-defined]
            pending.append(len(data))
            outstanding += len(data)
            i += 1
        replies.append(client.reply())
        outstanding -= pending.pop(0)
    return replies


FUZZ_KEYS = ("id", "gx", "gy", "gz", "mx", "my", "mz", "radius", "layout", "burst", "chunk", "grid", "code",
             "bogus", "ID", "Gx", "x" * 20, "", "rate", "dim", "mode", "freq", "pattern", "period")
FUZZ_VALUES = ("0", "1", "-1", "-0", "65534", "65535", "8388607", "-8388608", "8388608", "9999999999",
               "99999999999", "+5", "1.5", "0x10", "12a", "", "st", "ALL", "vpa", "gopa", "6x3", "9x9", "2x3",
               "RRRGBGBRBGBGBGRGBR", "rrrgbgbrbgbgbgrgbr", "RRRRRR", "x" * 40, "-", "00000000001")
FUZZ_WORDS = ("GET", "get", "SET", "set", "SeT", "IDENT", "HELP", "STATUS", "TEST", "status", "NOPE", "G3T",
              "", "GETT", "S E T")
# Keys whose successful SET changes the chip timing, the mode or the patterns: the fuzz leaves them out so
# that "the pins keep toggling at the chip rate" stays a simple check (other tests cover them).
FUZZ_TIMING_KEYS = ("rate", "dim", "mode", "freq", "pattern", "period")
FUZZ_EEPROM_WORDS = ("SAVE", "LOAD", "FACTORY")


def fuzz_line(rng: np.random.Generator) -> bytes:
    """One random or malformed console line (no LF)."""
    kind = int(rng.integers(0, 6))
    if kind == 0:  # printable junk
        return bytes(rng.integers(0x20, 0x7F, int(rng.integers(0, 90))).astype(np.uint8))
    if kind == 1:  # binary garbage (any byte but LF)
        b = rng.integers(0, 256, int(rng.integers(1, 40))).astype(np.uint8)
        b[b == 0x0A] = 0x0B
        return bytes(b)
    if kind == 2:  # overlong
        n = int(rng.integers(97, 260))
        body = bytearray(rng.integers(0x20, 0x7F, n).astype(np.uint8))
        if rng.random() < 0.3:
            body[int(rng.integers(0, n))] = int(rng.integers(0x80, 0x100))
        return bytes(body)
    words = [FUZZ_WORDS[int(rng.integers(len(FUZZ_WORDS)))]]
    for _ in range(int(rng.integers(0, 5))):
        pool = FUZZ_KEYS if rng.random() < 0.5 else FUZZ_VALUES
        words.append(pool[int(rng.integers(len(pool)))])
    sep = " " * int(rng.integers(1, 4))
    line = sep.join(words).encode()
    if kind == 4 and line:  # one byte flipped
        pos = int(rng.integers(len(line)))
        line = line[:pos] + bytes([int(rng.integers(0, 256)) or 1]) + line[pos + 1 :]
        line = line.replace(b"\n", b"\x0b")
    if kind == 5:
        line = line + b"\r" if rng.random() < 0.5 else b"  " + line
    return line


def fuzz_lines(seed: int, n: int) -> list[bytes]:
    """n fuzz lines that neither write the EEPROM nor change the chip timing, mode or patterns."""
    rng = np.random.default_rng(seed)
    out: list[bytes] = []
    while len(out) < n:
        line = fuzz_line(rng)
        words = line.replace(b"\r", b"").split()
        head = words[0].upper() if words else b""
        if head.decode(errors="replace") in FUZZ_EEPROM_WORDS:
            continue
        if head == b"SET" and len(words) > 1 and words[1].lower().decode(errors="replace") in FUZZ_TIMING_KEYS:
            continue
        out.append(line)
    return out


def normalise_reply(line: bytes) -> bytes:
    """A reply with the parts that differ between boards and runs fixed: board name and frames counter."""
    line = line.replace(b"board=uno", b"board=native").replace(b"board=nano", b"board=native")
    return re.sub(rb"frames=\d+", b"frames=0", line)


@dataclass(frozen=True)
class PasteResult:
    """A paste of `SET <key> <value>` lines at the line rate: what was acknowledged, refused, and stored."""

    sent: int  # lines sent
    applied: int  # OK replies, each naming the value of a distinct sent line, in order
    refused: int  # ERR 13/14 replies (a lost byte, a failed check): nothing applied
    other_errors: int  # other ERR replies (a line garbled into another command's error)
    wrong: int  # OK replies naming a value never sent (or out of order), plus a wrong stored value
    stored: str  # the value GET read back after the paste
    expected: str  # the value of the last applied line


def paste_values(port: object, key: str, values: list[str], checked: bool = False, settle_s: float = 2.0
                 ) -> PasteResult:
    """Write every `SET key value` line at once, as a terminal paste does (no pacing), then judge the replies
    and the value stored (SPEC §6.1: each line applied exactly, or refused and reported)."""
    lines = [f"SET {key} {v}" for v in values]
    data = "".join((with_check(line) if checked else line) + "\n" for line in lines).encode("ascii")
    port.write(data)  # type: ignore[attr-defined]
    client = ConsoleClient(port, timeout=settle_s)
    replies: list[bytes] = []
    while True:
        try:
            replies.append(client.reply())
        except TimeoutError:
            break
    index = {v: i for i, v in enumerate(values)}
    applied = refused = other = wrong = 0
    last, expected = -1, ""
    for r in replies:
        text = r.decode("ascii", errors="replace")
        if text.startswith(f"OK {key}="):
            v = text.split()[1].split("=", 1)[1]
            if index.get(v, -1) > last:
                applied, last, expected = applied + 1, index[v], v
            else:
                wrong += 1
        elif text[:6] in ("ERR 13", "ERR 14"):
            refused += 1
        else:
            other += 1
    stored = ConsoleLink(port).fields(f"GET {key}")[key]
    if expected and stored != expected:
        wrong += 1
    return PasteResult(len(lines), applied, refused, other, wrong, stored, expected)
