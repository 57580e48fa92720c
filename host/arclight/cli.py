"""The `arclight` command: one entry point, one module per subcommand in `arclight.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Callable, Sequence

from arclight import __version__

# Subcommand name -> module under arclight.commands. Each module provides
# `register(parser: argparse.ArgumentParser) -> None` and `run(args: argparse.Namespace) -> int`.
# A new subcommand is one module plus one line here.
COMMANDS: dict[str, tuple[str, str]] = {
    "vectors": ("vectors", "check or regenerate the protocol test vectors"),
    "encode": ("encode", "encode a luminaire's settings into frames and chips"),
    "decode": ("decode", "decode captures (images) or a chip stream into luminaires, IDs and records"),
    "locate": ("locate", "compute the camera pose and location from images or an observations file"),
    "render": ("render", "render rolling-shutter captures of a site from a camera pose"),
    "study": ("study", "run the papers' simulation studies"),
    "provision": ("provision", "write a luminaire of a site layout into a controller over a serial port"),
    "sim": ("sim", "run the firmware on a simulated board (simavr)"),
    "ports": ("ports", "list the USB serial adapters (controllers) attached"),
    "flash": ("flash", "build, write and verify the firmware on a controller with avrdude"),
    "commission": ("commission", "provision a whole site from a layout: journal, report and map"),
    "console": ("console", "interactive console of a controller (every line sent with its check)"),
    "status": ("status", "read-only live state of one or more controllers"),
    "map": ("map", "export the positioning map of a layout as JSON and a PNG floor plan"),
    "demo": ("demo", "end-to-end loopback: settings -> firmware -> light -> decoder -> record"),
}


class CliError(Exception):
    """A user-facing error: printed as `arclight: error: ...` with exit code 2."""


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser; only the module of `command` is imported (so `--help` stays fast)."""
    parser = argparse.ArgumentParser(prog="arclight", description=__doc__)
    parser.add_argument("--version", action="version", version=f"arclight {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module_name)
        if name == command:
            importlib.import_module(f"arclight.commands.{module_name}").register(p)
    return parser


def _notes_on_one_line(show: Callable[..., None]) -> Callable[..., None]:
    """A showwarning that prints a file's former names (VocabularyWarning) as one line on stderr, and passes
    other warnings to `show`."""
    def note(message: Warning | str, category: type[Warning], *rest: object) -> None:
        if category.__name__ == "VocabularyWarning":
            print(f"arclight: note: {message}", file=sys.stderr)
        else:
            show(message, category, *rest)
    return note


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code (tests call this directly)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    module = importlib.import_module(f"arclight.commands.{args._module}")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _notes_on_one_line(warnings.showwarning)
            return int(module.run(args) or 0)
    except CliError as exc:
        print(f"arclight: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    # Run the package's own module object, so that CliError raised by commands is the class caught here.
    from arclight.cli import main as package_main

    sys.exit(package_main())
