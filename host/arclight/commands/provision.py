"""`arclight provision`: write one luminaire of a site layout into a controller over a serial port."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from arclight.cli import CliError


def register(parser: argparse.ArgumentParser) -> None:
    """Add the provision options."""
    parser.add_argument("layout", type=Path, help="site layout JSON (arclight.layout/1, see docs)")
    parser.add_argument("--id", type=int, help="the luminaire of the layout to write into the controller")
    parser.add_argument("--port", help="serial port URL: /dev/ttyUSB0, /dev/pts/N, sim://, loop://")
    parser.add_argument("--check", action="store_true", help="only check the layout file")
    parser.add_argument("--map-out", type=Path, help="also write the positioning map (arclight.map/1) here")


def run(args: argparse.Namespace) -> int:
    """Check the layout; optionally write the map; provision one luminaire."""
    from arclight.provisioning import LayoutError, Provisioner, ProvisionError, layout_map, load_layout

    try:
        site = load_layout(args.layout)
    except LayoutError as exc:
        raise CliError(f"{exc} (nothing was sent)") from None
    if args.map_out:
        tmp = args.map_out.with_suffix(args.map_out.suffix + ".tmp")
        tmp.write_text(json.dumps(layout_map(site), indent=1) + "\n")
        tmp.replace(args.map_out)  # never a half-written map
        print(f"wrote {args.map_out} ({len(site)} luminaires)")
    if args.check:
        print(f"{args.layout}: {len(site)} luminaires, all valid")
        return 0
    if args.id is None or args.port is None:
        raise CliError("give --id N and --port URL to provision a controller (or --check / --map-out)")
    target = next((s for s in site if s.id == args.id), None)
    if target is None:
        raise CliError(f"luminaire {args.id} is not in {args.layout} (ids: {', '.join(str(s.id) for s in site)})")
    from arclight.board.ports import open_port

    try:
        port = open_port(args.port, timeout=5.0)
    except Exception as exc:  # pyserial and the simulated board raise several types
        raise CliError(f"cannot open {args.port}: {exc}") from None
    try:
        transcript = Provisioner(port).apply(target)
    except ProvisionError as exc:
        raise CliError(str(exc)) from None
    finally:
        port.close()
    for line, reply in transcript:
        print(f"> {line}\n< {reply}")
    print(f"luminaire {target.id} provisioned and saved")
    return 0
