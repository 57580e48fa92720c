"""The `arclight` command: one entry point, one module per subcommand in `arclight.commands`.

Exit status: 0 done; 1 the command ran and found nothing (no fix, no luminaire, a check that differs); 2 bad
input, said in one line with the way out, existing outputs left as they were; 70 an error of arclight's own
(ARCLIGHT_TRACEBACK=1 shows where); 130 interrupted."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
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
    "audit": ("audit", "check a site's map against a survey of camera poses: which entry is off, by how much"),
    "plan-survey": ("plan_survey", "plan the camera poses of a survey that `audit` can check every map entry from"),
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
    "row-time": ("row_time", "measure a camera's rolling-shutter row time from its fringe captures"),
    "demo": ("demo", "end-to-end loopback: settings -> firmware -> light -> decoder -> record"),
}


class CliError(Exception):
    """A user-facing error: printed as `arclight: error: ...` with exit code 2."""


INTERNAL_ERROR = 70  # sysexits' EX_SOFTWARE: a bug of arclight's, not the user's input (that is 2)


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (argparse prints the whole usage first): the problem and where the
    options are listed."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Print `PROG: error: MESSAGE (see `PROG --help`)` and exit 2."""
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _number(text: str, kind: type, low: float | None, low_ok: bool) -> float:
    """`text` as a finite `kind` above `low` (or at it when `low_ok`); ArgumentTypeError naming the rule."""
    try:
        value = kind(text)
    except ValueError:
        value = math.nan
    above = "" if low is None else f" {'>=' if low_ok else '>'} {low:g}"
    if not math.isfinite(value) or (low is not None and (value < low if low_ok else value <= low)):
        raise argparse.ArgumentTypeError(f"expected {'a whole' if kind is int else 'a finite'} number{above}, "
                                         f"got {text!r}")
    return value


def finite_float(text: str) -> float:
    """argparse type: any finite number (nan passes no comparison, inf none of a calculation)."""
    return _number(text, float, None, True)


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (seconds, milliseconds)."""
    return _number(text, float, 0, False)


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0 (rates, speeds)."""
    return _number(text, float, 0, True)


def non_negative_int(text: str) -> int:
    """argparse type: a whole number >= 0 (seeds, cycles)."""
    return int(_number(text, int, 0, True))


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1 (worker processes, counts)."""
    return int(_number(text, int, 1, True))


def refuse_special_file(path: str | os.PathLike, what: str) -> None:
    """CliError when `path` is a pipe (FIFO), socket or device, not `what` ("a layout file"): reading one waits for
    a writer, or never ends (`paths.special_file_problem`). A missing or unreadable path passes."""
    from arclight.paths import special_file_problem

    problem = special_file_problem(path, what)
    if problem:
        raise CliError(problem)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser; only the module of `command` is imported (so `--help` stays fast)."""
    parser = _Parser(prog="arclight", description=__doc__)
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
    """Run the command line; returns the process exit code (tests call this directly): 2 for bad input, 70 for an
    error no check caught (one line; ARCLIGHT_TRACEBACK=1 raises it with its traceback)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in COMMANDS else None)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) and argparse's one-line errors (2): returned like the rest
        return exc.code if isinstance(exc.code, int) else 2
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    module = importlib.import_module(f"arclight.commands.{args._module}")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _notes_on_one_line(warnings.showwarning)
            code = int(module.run(args) or 0)
        sys.stdout.flush()  # a closed pipe fails here, inside the handlers below, not at the interpreter's exit
        return code
    except CliError as exc:
        print(f"arclight: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C where a command does not stop by itself: its own words, not Python's
        print("arclight: interrupted", file=sys.stderr)
        return 130  # 128 + SIGINT
    except BrokenPipeError:  # `arclight ... | head` stopped reading: stop quietly, as other command-line tools do
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 141  # 128 + SIGPIPE, what a shell reports for such a pipe
    except Exception as exc:
        if os.environ.get("ARCLIGHT_TRACEBACK"):
            raise
        what = str(exc).strip().splitlines()[:1]
        print(f"arclight: internal error: {type(exc).__name__}{': ' + what[0] if what else ''} (a bug of arclight's, "
              "not of the input: run again with ARCLIGHT_TRACEBACK=1 and report what it prints)", file=sys.stderr)
        return INTERNAL_ERROR


if __name__ == "__main__":
    # Run the package's own module object, so that CliError raised by commands is the class caught here.
    from arclight.cli import main as package_main

    sys.exit(package_main())
