"""The host side of the console line discipline (SPEC §6.1): one line in flight, every line with its check.

`ConsoleLink.command` sends a line with its `*HH` check, waits for its reply, and sends it again when the
controller refused it for a lost byte or a failed check (ERR 13/14) or did not answer in time; an OK reply
that does not fit the command (a late reply to an earlier try) is skipped. So a host tool can never take a
wrong reply for a right one, and never leaves more than one line unanswered (the pacing rule).
"""

from __future__ import annotations

import time

from arclight.protocol.console import with_check

RESEND_CODES = ("13", "14")  # byte lost, check failed: nothing was applied, send the line again
BANNER_PREFIX = "ARCLIGHT BOOT"  # a controller's boot line (SPEC §6): it reset
POLL_SLACK_S = 0.1  # a poll may come this much later than the port's read timeout before the host counts as starved


class Deadline:
    """A wait of `seconds` that counts only the time this process was polling on schedule.

    A gap between two polls longer than `step` (the port's read timeout plus POLL_SLACK_S) means the host was
    not running (a loaded machine; a simulated board is starved with it), and counts as `step`: a loaded
    machine stretches the wait instead of failing it, while a silent controller still times out after
    `seconds` of polling."""

    def __init__(self, seconds: float, step: float) -> None:
        self.left = seconds
        self.step = step
        self._last = time.monotonic()

    def expired(self) -> bool:
        """Count the time since the last poll (at most one step); True once the wait is used up."""
        now = time.monotonic()
        self.left -= min(now - self._last, self.step)
        self._last = now
        return self.left <= 0


class LinkError(RuntimeError):
    """The controller did not answer, or the port went away; the message says which and what to do."""


class PortGoneError(LinkError):
    """The port itself failed (unplugged, closed): nothing more can be read or written on it."""


class ControllerResetError(LinkError):
    """The controller printed its boot banner while a command was in flight: unsaved changes are gone."""


def _expected_prefix(line: str) -> str:
    """The start of the OK reply this command line must get (SPEC §6.2)."""
    words = line.split()
    if not words:
        return "OK"
    word = words[0].upper()
    if word in ("SET", "GET") and len(words) > 1:
        return f"OK {words[1].lower()}="
    return f"OK {word}"


class ConsoleLink:
    """One controller's console over an open pyserial-like port."""

    def __init__(self, port: object, timeout: float = 2.0, tries: int = 4, name: str = "") -> None:
        """`timeout` bounds the wait for each reply; a line is sent at most `tries` times."""
        self.port = port
        self.timeout = timeout
        self.tries = tries
        self.name = name or str(getattr(port, "port", "") or getattr(port, "name", "") or "port")
        self._buf = b""
        self.banners: list[str] = []  # boot banners seen (a controller that reset)
        self._answered = False  # a reply came: from now on a boot banner means a reset mid-command
        self.resent = 0  # lines sent again (refused for a lost byte / failed check, or no reply in time)

    def _io_error(self, exc: Exception) -> PortGoneError:
        return PortGoneError(f"{self.name}: the port failed ({exc}); is the controller still plugged in? "
                             "Plug it in again and rerun")

    def write(self, data: bytes) -> None:
        """Write raw bytes (an OSError or SerialException becomes a LinkError)."""
        try:
            self.port.write(data)  # type: ignore[attr-defined]
        except Exception as exc:  # serial.SerialException, OSError, ValueError on a closed port
            raise self._io_error(exc) from None

    def deadline(self, seconds: float) -> Deadline:
        """A wait of `seconds` of polling this port (time the host was starved does not count)."""
        return Deadline(seconds, float(getattr(self.port, "timeout", None) or 0.0) + POLL_SLACK_S)

    def readline(self, timeout: float | Deadline) -> str | None:
        """The next CRLF- or LF-ended line, or None when none came within `timeout` s of polling."""
        deadline = timeout if isinstance(timeout, Deadline) else self.deadline(timeout)
        while b"\n" not in self._buf:
            if deadline.expired():
                return None
            try:
                waiting = self.port.in_waiting  # type: ignore[attr-defined]
                chunk = self.port.read(waiting or 1)  # type: ignore[attr-defined]
            except Exception as exc:
                raise self._io_error(exc) from None
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\n", 1)
        return raw.rstrip(b"\r").decode("ascii", errors="replace")

    def reply(self, prefix: str = "", timeout: float | None = None) -> str | None:
        """The next OK/ERR reply (an OK one must start with `prefix`); banners are recorded and skipped."""
        deadline = self.deadline(self.timeout if timeout is None else timeout)
        while True:
            line = self.readline(deadline)
            if line is None:
                return None
            if line.startswith(BANNER_PREFIX):
                self.banners.append(line)
            elif line.startswith("ERR ") or (line.startswith("OK") and line.startswith(prefix)):
                return line

    def command(self, line: str) -> str:
        """Send `line` with its check until it gets a reply that is not ERR 13/14; returns that reply."""
        prefix = _expected_prefix(line)
        for attempt in range(self.tries):
            if attempt:
                self.resent += 1
            boots = len(self.banners)
            self.write((with_check(line) + "\n").encode("ascii"))
            got = self.reply(prefix)
            if len(self.banners) > boots and self._answered:  # the first boot is the open's (DTR reset)
                raise ControllerResetError(f"{self.name}: the controller reset while answering `{line}` (its live "
                                      "settings are now the saved ones)")
            if got is None:
                self.drain()
                continue
            if got.startswith("ERR ") and got[4:6] in RESEND_CODES:
                continue
            self._answered = True
            return got
        raise LinkError(f"{self.name}: no usable reply to `{line}` after {self.tries} tries; check the port, the "
                        "baud rate (115200) and that the controller runs arclight firmware (`arclight flash`)")

    def wait_banner(self, timeout: float, after: int = 0) -> bool:
        """Wait until more than `after` boot banners have been seen (a controller reset by opening its port, or
        by a DTR pulse); False after `timeout` s of polling without one."""
        deadline = self.deadline(timeout)
        while len(self.banners) <= after:
            line = self.readline(deadline)
            if line is None:
                return False
            if line.startswith(BANNER_PREFIX):
                self.banners.append(line)  # other lines here are late replies to an earlier try: skipped
        return True

    def drain(self, quiet: float = 0.05) -> None:
        """Discard input until the line has been quiet for `quiet` s (late replies of an unanswered try)."""
        while self.readline(quiet) is not None:
            pass
        self._buf = b""

    def fields(self, line: str) -> dict[str, str]:
        """Send a command that must succeed and return its reply's key=value fields."""
        from arclight.protocol.console import parse_reply

        got = self.command(line)
        ok, fields, text = parse_reply(got)
        if not ok:
            raise LinkError(f"{self.name}: `{line}` failed: {got}")
        return fields
