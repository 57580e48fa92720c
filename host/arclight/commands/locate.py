"""`arclight locate FILE --map MAP`: camera pose and location from an observations file.

Exit status: 0 with a fix, 1 when the algorithm gives no fix (the reason is printed), 2 for bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight locate`."""
    from arclight.positioning import ALGORITHMS, DEFAULT_ALGORITHM

    parser.add_argument("file", type=Path, help="observations JSON (schema arclight.observations/1)")
    parser.add_argument("--map", required=True, help="luminaire map JSON (arclight.map/1), or 's1' for the S1 room")
    parser.add_argument(
        "--algorithm",
        default=DEFAULT_ALGORITHM,
        choices=sorted(ALGORITHMS),
        help="; ".join(f"{k}: {v[2]}" for k, v in ALGORITHMS.items()),
    )
    parser.add_argument("--json", action="store_true", help="print the fix as JSON")


def run(args: argparse.Namespace) -> int:
    """Load, solve, print; see the module docstring for the exit status."""
    from arclight.cli import CliError
    from arclight.positioning import locate_checked as locate  # every fix with its integrity
    from arclight.positioning.map import MapError, load_map, s1_map
    from arclight.positioning.observations import ObservationsError, load_observations

    if not args.file.is_file():
        raise CliError(f"observations file {args.file} not found; give the path of an observations JSON file")
    try:
        obs = load_observations(args.file)
    except ObservationsError as exc:
        raise CliError(f"{args.file}: {exc} (see docs/positioning.md for the schema)") from exc
    if args.map == "s1" and not Path(args.map).exists():
        lum_map = s1_map()
    else:
        if not Path(args.map).is_file():
            raise CliError(f"map file {args.map} not found; give a luminaire map JSON or 's1'")
        try:
            lum_map = load_map(args.map)
        except MapError as exc:
            raise CliError(f"{args.map}: {exc} (see docs/positioning.md for the map format)") from exc
    fix = locate(args.algorithm, obs, lum_map)
    ignored = [lo.id for lo in obs.luminaires if lo.id not in lum_map]
    if args.json:
        d = fix.to_dict()
        if ignored:
            d["ignored_ids"] = ignored
        if fix.details:
            d["details"] = {k: v for k, v in fix.details.items() if isinstance(v, (int, float, str))}
        print(json.dumps(d, indent=1))
    elif fix.ok:
        sig = np.sqrt(np.clip(np.diag(fix.covariance)[3:], 0, None)) * 100 if fix.covariance is not None else None
        print(
            f"algorithm {fix.algorithm}: location {np.round(fix.t_c_w, 4).tolist()} m"
            + (f" (1-sigma {np.round(sig, 2).tolist()} cm)" if sig is not None else "")
        )
        print(f"R_c_w {np.round(fix.R_c_w, 6).tolist()}")
        print(f"luminaires used: {', '.join(fix.luminaires_used)}")
        print(fix.integrity.summary_line())
        if ignored:
            print(f"not in the map (ignored): {', '.join(ignored)}")
    else:
        print(f"algorithm {fix.algorithm}: no fix: {fix.reason}")
    return 0 if fix.ok else 1
