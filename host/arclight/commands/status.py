"""`arclight status PORT...`: the live state of one or more controllers, read-only (IDENT, GET id, STATUS).
Opening a port resets an Uno or Nano (its DTR auto-reset), as any serial program does."""

from __future__ import annotations

import argparse
import contextlib
import json
import time

from arclight.cli import CliError, positive_float

COLUMNS = ("port", "serial", "fw", "id", "mode", "pattern", "saved", "frames", "errors", "last", "lost", "refused")


def register(parser: argparse.ArgumentParser) -> None:
    """Add the status options."""
    parser.add_argument("ports", nargs="+", metavar="PORT", help="serial port URLs (/dev/ttyUSB0, sim://, ...)")
    parser.add_argument("--watch", type=positive_float, default=None, metavar="S",
                        help="repeat every S seconds until Ctrl-C")
    parser.add_argument("--json", action="store_true", help="one JSON object per controller and round")


def read_status(link: object, name: str) -> dict[str, str]:
    """One controller's state: IDENT, GET id and STATUS fields."""
    ident = link.fields("IDENT")  # type: ignore[attr-defined]
    state = {"port": name, "serial": ident.get("serial", "?"), "fw": ident.get("fw", "?")}
    state["id"] = link.fields("GET id").get("id", "?")  # type: ignore[attr-defined]
    state.update(link.fields("STATUS"))  # type: ignore[attr-defined]
    return state


def run(args: argparse.Namespace) -> int:
    """Print every controller's state (again every --watch seconds); exit 1 when one did not answer."""
    from arclight.board.link import ConsoleLink, LinkError, PortGoneError
    from arclight.board.ports import open_port, port_problem

    links, gone, failed = [], [], 0
    for url in args.ports:
        problem = port_problem(url)
        if problem:
            print(problem)
            failed += 1
            continue
        try:
            links.append((url, open_port(url, timeout=0.05)))
        except Exception as exc:
            print(f"{url}: cannot open: {exc}")
            failed += 1
    if not links:
        raise CliError("no port could be opened (see `arclight ports`)")
    try:
        for url, port in links:
            with contextlib.suppress(LinkError):  # a port failing here fails its first command too, and is said there
                ConsoleLink(port, name=url).wait_banner(0.3)
        if not args.json:
            print("  ".join(f"{c:<8}" for c in COLUMNS))
        while True:
            for url, port in links:
                try:
                    state = read_status(ConsoleLink(port, name=url), url)
                except PortGoneError as exc:
                    print(f"{exc}; {url} is no longer watched")
                    gone.append((url, port))
                    failed += 1
                    continue
                except LinkError as exc:
                    print(exc)
                    failed += 1
                    continue
                print(json.dumps(state) if args.json else "  ".join(f"{state.get(c, '-'):<8}" for c in COLUMNS))
            for url, port in gone:
                links.remove((url, port))
                with contextlib.suppress(OSError):  # a port that failed may be closed already
                    port.close()
            gone.clear()
            if args.watch is None or not links:
                break
            try:
                time.sleep(args.watch)
            except KeyboardInterrupt:
                break
    finally:
        for _, port in links:
            port.close()
    return 1 if failed else 0
