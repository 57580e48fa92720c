"""`arclight console PORT`: an interactive console of a controller. Every line is sent with its check (SPEC
§6.1) and waits for its reply, so pasted text goes line by line and can never store a wrong value; line
editing and history (~/.arclight_history) when the terminal has them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from arclight.cli import CliError, positive_float

HISTORY = Path.home() / ".arclight_history"
MAX_LINE = 92  # 96 characters per line (SPEC §6.1) less the 3-character check and a margin of one


def register(parser: argparse.ArgumentParser) -> None:
    """Add the console options."""
    parser.add_argument("port", help="serial port URL: /dev/ttyUSB0, /dev/pts/N, sim://")
    parser.add_argument("--timeout", type=positive_float, default=2.0, metavar="S", help="wait per reply (default 2 s)")


def _line_problem(line: str) -> str | None:
    """Why a typed line cannot be sent as it is, or None."""
    if any(not 0x20 <= ord(c) <= 0x7E for c in line):
        return "printable ASCII only (SPEC §6.1): retype the line without accents, tabs or control characters"
    if len(line) > MAX_LINE:
        return f"line too long ({len(line)} characters, at most {MAX_LINE} with its check)"
    return None


def _history(enable: bool) -> object | None:
    """GNU readline with the history file, when stdin is a terminal."""
    if not enable:
        return None
    try:
        import readline
    except ImportError:
        return None
    try:
        readline.read_history_file(HISTORY)
    except OSError:
        pass
    return readline


def run(args: argparse.Namespace) -> int:
    """Read lines, send each with its check, print its reply; Ctrl-D or `exit` ends. Lines piped in: exit 1 when
    any was not applied."""
    from arclight.board.link import ConsoleLink, LinkError
    from arclight.board.ports import open_port, port_problem

    problem = port_problem(args.port)
    if problem:
        raise CliError(problem)
    try:
        port = open_port(args.port, timeout=0.05)
    except Exception as exc:
        raise CliError(f"cannot open {args.port}: {exc}") from None
    interactive = sys.stdin.isatty()
    readline = _history(interactive)
    link = ConsoleLink(port, timeout=args.timeout, name=args.port)
    try:
        try:
            link.wait_banner(1.5 if interactive else 0.5)
        except LinkError as exc:  # the port hung up as it opened (a socket:// peer gone, a pty closed)
            raise CliError(str(exc)) from None
        for banner in link.banners:
            print(banner)
        print(f"connected to {args.port}: HELP lists the commands, Ctrl-D ends", file=sys.stderr)
        shown = len(link.banners)
        sent = failed = 0
        while True:
            try:
                line = input("arclight> " if interactive else "").strip()
            except EOFError:
                break
            except KeyboardInterrupt:
                print()
                break
            if line.lower() in ("exit", "quit"):
                break
            if not line:
                continue
            problem = _line_problem(line)
            sent += 1
            if problem:
                print(f"not sent: {problem}")
                failed += 1
                continue
            try:
                reply = link.command(line)
            except LinkError as exc:
                raise CliError(str(exc)) from None
            for banner in link.banners[shown:]:
                print(f"(the controller reset) {banner}")
            shown = len(link.banners)
            print(reply)
            failed += reply.startswith("ERR")
    finally:
        port.close()
        if readline is not None:
            try:
                readline.write_history_file(HISTORY)  # type: ignore[attr-defined]
            except OSError:
                pass
    if failed and not interactive:  # a script piping lines in must see that some were not applied
        print(f"console: {failed} of {sent} lines not applied (not sent, or answered ERR): see above",
              file=sys.stderr)
        return 1
    return 0
