"""`arclight row-time`: a camera's rolling-shutter row time measured from its fringe captures of luminaires at a
known chip rate (`receiver.row_time`); `--out` writes the camera file with it. Exit 1 when no luminaire decoded."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from arclight.cli import CliError, positive_float


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight row-time`."""
    from arclight.commands.captures import add_camera_argument

    parser.add_argument("images", nargs="+", type=Path, help="fringe captures (short exposures; PNG/JPEG with their "
                        "sidecars or EXIF) of luminaires sending at --rate, each spanning a whole beacon")
    parser.add_argument("--rate", type=positive_float, required=True,
                        help="the luminaires' chip rate as provisioned, chips/s (SPEC §1.2; 50000 by default there)")
    add_camera_argument(parser)
    parser.add_argument("--out", type=Path, default=None, help="write an arclight.camera/1 file: --camera with the "
                        "measured row time")
    parser.add_argument("--json", action="store_true", help="print the measurement as JSON")


def run(args: argparse.Namespace) -> int:
    """Measure, print, and write the camera file when asked."""
    from arclight.camera.presets import PRESETS
    from arclight.commands.captures import load_camera_arg, load_captures
    from arclight.commands.provision import check_output, write_json_atomic
    from arclight.receiver.row_time import SPAN, measure_row_time

    if args.out is not None:
        check_output(args.out)
        if Path(args.camera).exists() and args.out.resolve() == Path(args.camera).resolve():
            raise CliError(f"--out {args.out} is --camera itself: write another file (it takes --camera as its base)")
    model = load_camera_arg(args.camera)
    caps = load_captures(args.images, model)
    if all(c.is_long for c in caps):
        raise CliError(f"none of the {len(caps)} image(s) is a fringe capture (a short exposure, as its sidecar, its "
                       "EXIF or the camera file says): give the fringe captures")
    est = measure_row_time(caps, args.rate)
    nominal = model.shutter.row_time_s
    if est is None:
        print(f"no luminaire decoded in the fringe captures of {len(args.images)} image(s) at {args.rate:g} chips/s "
              f"and a row time within {100 * SPAN:g} % of the camera's {1e6 * nominal:g} us: check --rate, give "
              "short exposures, and come closer (a luminaire must span a whole beacon, 56 chips)")
        return 1
    d = {"row_time_s": est.row_time_s, "spread_s": est.spread_s, "decoded": est.decoded, "tried": est.tried,
         "camera_row_time_s": nominal, "ratio": est.row_time_s / nominal, "rate_hz": args.rate}
    if args.out is not None:
        base = args.camera if args.camera.lower() in PRESETS and not Path(args.camera).exists() else os.path.relpath(
            Path(args.camera).resolve(), args.out.resolve().parent)
        write_json_atomic(args.out, {"schema": "arclight.camera/1", "base": base, "name": args.out.stem,
                                     "shutter": {"row_time_s": est.row_time_s}})
    if args.json:
        print(json.dumps(d, indent=1))
        return 0
    print(f"row time {1e6 * est.row_time_s:.4f} us (spread {1e6 * est.spread_s:.4f} us; {est.decoded} of {est.tried} "
          f"luminaire captures decoded at {args.rate:g} chips/s); the camera says {1e6 * nominal:g} us "
          f"(x{est.row_time_s / nominal:.4f})")
    if args.out is not None:
        print(f"wrote {args.out}: {args.camera} with shutter.row_time_s {est.row_time_s:.6g}")
    return 0
