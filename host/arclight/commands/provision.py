"""`arclight provision`: write one luminaire of a site layout into a controller over a serial port."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from arclight.cli import CliError

if TYPE_CHECKING:
    from arclight.layout import Layout


def register(parser: argparse.ArgumentParser) -> None:
    """Add the provision options."""
    parser.add_argument("layout", type=Path, help="site layout (.toml, .json or .csv; see docs/site-layout.md)")
    parser.add_argument("--id", type=int, help="the luminaire of the layout to write into the controller")
    parser.add_argument("--port", help="serial port URL: /dev/ttyUSB0, /dev/pts/N, sim://, loop://")
    parser.add_argument("--check", action="store_true", help="only check the layout file")
    parser.add_argument("--map-out", type=Path, help="also write the positioning map (arclight.map/1) here")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the settings of a controller that already holds another luminaire")


def check_output(path: Path) -> None:
    """CliError when `path` cannot be an output file (its folder missing, or a folder itself): said before any work."""
    if not path.parent.is_dir():
        raise CliError(f"cannot write {path}: folder {path.parent} does not exist (create it or choose another)")
    if path.is_dir():
        raise CliError(f"cannot write {path}: it is a folder; give a file name")


def write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """`paths.write_atomic` for a command: a reader never sees half a file and a failed write leaves an existing
    `path` as it was; CliError when it cannot."""
    from arclight import paths

    check_output(path)
    try:
        paths.write_atomic(path, write)
    except OSError as exc:
        raise CliError(f"cannot write {path}: {exc.strerror or exc}") from None


def write_json_atomic(path: Path, data: object) -> None:
    """Write JSON through a temporary file (`write_atomic`)."""
    write_atomic(path, lambda tmp: tmp.write_text(json.dumps(data, indent=1) + "\n"))


def refuse_layout_as_output(out: Path, layout: Path) -> None:
    """CliError when an output file would overwrite the layout it is made from."""
    if out.resolve() == layout.resolve():
        raise CliError(f"{out} is the layout itself: give another file name (the layout is not overwritten)")


def checked_layout(path: Path, option: str = "", lost: str = " (nothing was sent)") -> Layout:
    """Load and check a layout for a command: CliError for a bad one (after `option`, the command's name for the
    file, and before `lost`, what the refusal spared), its warnings printed."""
    from arclight.layout import LayoutError, load_layout

    try:  # load_layout refuses a pipe or device itself
        layout = load_layout(path)
    except LayoutError as exc:
        raise CliError(f"{option}{exc}{lost}") from None
    for warning in layout.warnings:
        print(f"warning: {warning}")
    return layout


def run(args: argparse.Namespace) -> int:
    """Check the layout; optionally write the map; provision one luminaire."""
    from arclight.layout import layout_map
    from arclight.provisioning import Provisioner, ProvisionError

    site = checked_layout(args.layout)
    settings = [p.settings for p in site.luminaires]
    if args.map_out:
        refuse_layout_as_output(args.map_out, args.layout)
        write_json_atomic(args.map_out, layout_map(site.luminaires))
        print(f"wrote {args.map_out} ({len(settings)} luminaires)")
    if args.check:
        print(f"{args.layout}: {len(settings)} luminaires, all valid")
        return 0
    if args.id is None or args.port is None:
        raise CliError("give --id N and --port URL to provision a controller (or --check / --map-out)")
    planned = site.by_id(args.id)
    if planned is None:
        raise CliError(f"luminaire {args.id} is not in {args.layout} (ids: {', '.join(str(s.id) for s in settings)})")
    from arclight.board.ports import open_port, port_problem

    problem = port_problem(args.port)
    if problem:
        raise CliError(problem)
    try:
        port = open_port(args.port, timeout=0.05)  # polls: the link bounds each reply (as commission)
    except Exception as exc:  # pyserial and the simulated board raise several types
        raise CliError(f"cannot open {args.port}: {exc}") from None
    try:
        transcript = Provisioner(port).apply(planned.settings, overwrite=args.overwrite)
    except ProvisionError as exc:
        raise CliError(str(exc)) from None
    finally:
        port.close()
    for line, reply in transcript:
        print(f"> {line}\n< {reply}")
    if transcript:
        print(f"luminaire {planned.id} provisioned, saved and read back")
    else:
        print(f"luminaire {planned.id} already provisioned: nothing written")
    return 0
