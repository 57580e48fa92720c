"""`arclight encode`: a luminaire's settings -> the frames and chips it broadcasts (SPEC §2-3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from arclight.cli import CliError, refuse_special_file


def register(parser: argparse.ArgumentParser) -> None:
    """Add the encode options."""
    parser.add_argument("pairs", nargs="*", metavar="KEY=VALUE", help="settings, e.g. id=17 gx=2000")
    parser.add_argument("--settings", type=Path, help="JSON object of settings (SPEC §6.4 keys)")
    parser.add_argument("--chips-only", action="store_true", help="print only the chips of one cycle")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def load_settings(pairs: list[str], path: Path | None) -> object:
    """Settings from a JSON file and/or key=value pairs, validated as the console does."""
    from arclight.positioning.map import read_json
    from arclight.protocol.provision import checked, parse_pairs, settings_from_pairs

    try:
        base = None
        if path is not None:
            refuse_special_file(path, "a settings file")
            try:
                data = read_json(path, ValueError, "a settings file")
            except ValueError as exc:
                raise ValueError(f"settings file {path}: {exc}; give a JSON object of SPEC §6.4 keys") from None
            if not isinstance(data, dict):
                raise ValueError(f"{path}: expected a JSON object of settings")
            base = settings_from_pairs(data)
        return checked(settings_from_pairs(parse_pairs(pairs), base))
    except ValueError as exc:
        raise CliError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    """Print the schedule cycle for the settings."""
    from arclight.protocol.frames import ShortBeacon
    from arclight.protocol.manchester import chips_to_str
    from arclight.protocol.schedule import chip_period, cycle_chips, cycle_frames, pulse_widths

    s = load_settings(args.pairs, args.settings)
    chips = cycle_chips(s)
    if args.chips_only:
        print(chips_to_str(chips))
        return 0
    frames = [{"kind": "beacon" if isinstance(f, ShortBeacon) else "fragment", "body_hex": f.body().hex()}
              for f in cycle_frames(s)]
    P = chip_period(s.rate)
    w_on, w_off = pulse_widths(s.dim, P)
    out = {"settings": s.as_dict(), "record_hex": s.location_record().pack().hex(), "frames": frames,
           "cycle_chips": len(chips), "chip_period_cycles": P, "w_on": w_on, "w_off": w_off,
           "chips": chips_to_str(chips)}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"record  {out['record_hex']}")
    for f in frames:
        print(f"{f['kind']:<9} {f['body_hex']}")
    print(f"cycle   {len(chips)} chips at {s.rate} chips/s ({len(chips) / s.rate * 1e3:.1f} ms), "
          f"P = {P} cycles, w_on = {w_on}, w_off = {w_off}")
    return 0
