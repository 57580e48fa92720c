"""`arclight flash`: build (when needed), write and verify the firmware with avrdude, read its banner back."""

from __future__ import annotations

import argparse

from arclight.cli import CliError


def register(parser: argparse.ArgumentParser) -> None:
    """Add the flash options."""
    from arclight.board.flash import BOARDS

    parser.add_argument("--board", choices=tuple(BOARDS), required=True,
                        help="uno; nano (new bootloader, 115200 baud); nano-old (old bootloader, 57600 baud)")
    parser.add_argument("--port", help="serial port (default: the only USB serial adapter, see `arclight ports`)")
    parser.add_argument("--no-build", action="store_true", help="flash the image as built, do not run make")
    parser.add_argument("--attempts", type=int, default=3, metavar="N",
                        help="bootloader sync attempts before giving up, about 6 s each (default 3)")


def pick_port(given: str | None) -> str:
    """The port to use: the given one, or the only USB serial adapter."""
    if given:
        return given
    from arclight.board.ports import usb_ports

    ports = usb_ports()
    if not ports:
        raise CliError("no USB serial adapter found: plug the controller in, or give --port (see `arclight ports`)")
    if len(ports) > 1:
        names = ", ".join(p["device"] for p in ports)
        raise CliError(f"{len(ports)} serial adapters ({names}): choose one with --port")
    return ports[0]["device"]


def run(args: argparse.Namespace) -> int:
    """Flash one controller."""
    from arclight.board.flash import FlashError, flash

    if args.attempts < 1:
        raise CliError(f"--attempts must be at least 1, got {args.attempts}")
    from arclight.board.ports import port_problem

    port = pick_port(args.port)
    problem = port_problem(port)
    if problem:
        raise CliError(problem)
    print(f"flashing {args.board} firmware on {port} ...", flush=True)
    try:
        res = flash(port, args.board, build=not args.no_build, attempts=args.attempts)
    except FlashError as exc:
        raise CliError(str(exc)) from None
    print(f"wrote and verified {res.bytes_verified} bytes of {res.hex_path.name} in {res.seconds:.1f} s")
    print(f"the board answers: {res.banner}")
    return 0
