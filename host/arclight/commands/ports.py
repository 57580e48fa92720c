"""`arclight ports`: the USB serial adapters attached (where controllers are), with VID:PID and description."""

from __future__ import annotations

import argparse
import json


def register(parser: argparse.ArgumentParser) -> None:
    """Add the ports options."""
    parser.add_argument("--json", action="store_true", help="print the list as JSON")


def run(args: argparse.Namespace) -> int:
    """List the ports; exit 1 when there is none."""
    from arclight.board.ports import usb_ports

    ports = usb_ports()
    if args.json:
        print(json.dumps(ports, indent=1))
    elif not ports:
        print("no USB serial adapter found: plug a controller in (a charge-only cable shows nothing); "
              "a simulated board is `arclight sim board`")
    else:
        for p in ports:
            likely = f"  [{p['likely']}]" if p["likely"] else ""
            serial = f"  serial {p['serial']}" if p["serial"] else ""
            print(f"{p['device']:<16} {p['vid_pid']}  {p['description']}{serial}{likely}")
    return 0 if ports else 1
