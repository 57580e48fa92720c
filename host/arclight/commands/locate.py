"""`arclight locate FILE --map MAP`: camera pose and location from an observations file.

Exit status: 0 with a fix, 1 when the algorithm gives no fix (the reason is printed), 2 for bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight locate`."""
    from arclight.commands.captures import accelerometer_arg, add_receiver_arguments
    from arclight.positioning import ALGORITHMS, DEFAULT_ALGORITHM

    parser.add_argument("files", nargs="+", type=Path, help="observations JSON (schema arclight.observations/1), "
                        "or the images (captures) of one pose (of several with --per-pose)")
    parser.add_argument("--map", required=True,
                        help="luminaire map JSON (arclight.map/1), a site layout, or s1, s2, s5")
    add_receiver_arguments(parser)
    parser.add_argument(
        "--algorithm",
        default=DEFAULT_ALGORITHM,
        choices=sorted(ALGORITHMS),
        help="; ".join(f"{k}: {v[2]}" for k, v in ALGORITHMS.items()),
    )
    parser.add_argument("--json", action="store_true", help="print the fix as JSON")
    parser.add_argument("--accelerometer", type=accelerometer_arg, default=None, metavar="AX,AY,AZ",
                        help="the phone's accelerometer at the pose, m/s^2 in the camera frame (GOPA's tilt, the "
                        "AoA tilt prior; --accelerometer=AX,... when AX is negative); over the captures' sidecars' "
                        "accelerometer_mps2 and the observations file's")
    parser.add_argument("--per-pose", action="store_true",
                        help="images of a survey walk: group them by camera pose (where the lamps move in the "
                        "image, or the capture times pause over 1 s) and fix each pose (--json: a list)")
    parser.add_argument("--walking", action="store_true",
                        help="images of a phone walking (a burst taken on the move): a fix per long exposure, its "
                        "rims corrected for the walk during its readout, the velocity from the fixes (--json: an "
                        "object with a list)")
    parser.add_argument("--model-error", default=None, metavar="OUTLINE,POINT",
                        help="the integrity monitor's model error beside the noise, px of a whole outline and of a "
                        "named point, or 'image' (the image receiver's; the default for images, 0,0 for "
                        "observations files: give 'image' for one that `arclight decode` wrote)")
    parser.add_argument("--alert-limit", default=None, metavar="H[,V]",
                        help="the largest horizontal and vertical error the use of the fix tolerates, cm (or with a "
                        "unit: 0.1m, 100mm); V defaults to H, 'none' for no limit on one axis; a fix whose "
                        "protection level exceeds one is unavailable (not ok) for it")
    parser.add_argument("--map-sigma", default=None, metavar="H[,V]",
                        help="how well the map's luminaire positions were measured: 1-sigma per axis, horizontal and "
                        "vertical, cm (or with a unit: 5mm); V defaults to H. The integrity tests and protection "
                        "levels then allow for it. It states every entry's, over the map file's own sigma_mm "
                        "(default: the file's; exact where it states none, and a few mm off flags honest fixes)")


def run(args: argparse.Namespace) -> int:
    """Load, solve, print; see the module docstring for the exit status."""
    from arclight.cli import CliError, refuse_special_file
    from arclight.commands.captures import is_image

    for path in args.files:
        refuse_special_file(path, "an observations file or an image")
    if is_image(args.files[0]):
        from arclight.commands.imaging import locate_images, locate_per_pose, locate_walking

        if args.per_pose and args.walking:
            raise CliError("--per-pose and --walking: give one (--per-pose for a survey's poses, --walking for a "
                           "burst taken on the move)")
        return locate_walking(args) if args.walking else locate_per_pose(args) if args.per_pose else locate_images(args)
    if len(args.files) > 1:
        raise CliError("give one observations file, or images only")
    args.file = args.files[0]
    from arclight.commands.audit import IMAGE_SUFFIXES

    if not args.file.is_file():
        what = "is a folder" if args.file.is_dir() else "not found"
        if args.file.suffix.lower() in IMAGE_SUFFIXES:  # named as an image: say so, not "observations file"
            raise CliError(f"image {args.file} {what}; give the paths of the captures (PNG/JPEG)")
        raise CliError(f"observations file {args.file} {what}; give the path of an observations JSON file")
    if args.per_pose or args.walking:
        if args.file.suffix.lower() in IMAGE_SUFFIXES:  # named as an image, but it does not start like one
            raise CliError(f"{args.file}: not a PNG/JPEG image (its first bytes are no image's); give the captures "
                           "as taken")
        flag = "--per-pose groups images by camera pose" if args.per_pose else "--walking fixes each long exposure"
        raise CliError(f"{flag}: give the images (PNG/JPEG), not an observations file")
    from arclight.commands.captures import load_map_arg, load_observations_arg

    obs = load_observations_arg(args.file, "or images (PNG/JPEG)")
    if args.accelerometer is not None:
        from dataclasses import replace

        obs = replace(obs, accelerometer_mps2=args.accelerometer)
    return locate_and_print(args, obs, load_map_arg(args.map))


def integrity_params(args: argparse.Namespace, images: bool):  # noqa: ANN201 - IntegrityParams
    """The monitor's parameters: the model error (`model_error_params`), --alert-limit and --map-sigma."""
    from dataclasses import replace

    hal, val = alert_limits(getattr(args, "alert_limit", None))
    return replace(model_error_params(args, images), alert_limit_h_m=hal, alert_limit_v_m=val,
                   map_sigma_m=map_sigma(getattr(args, "map_sigma", None)))


LENGTH_UNITS_M = {"": 0.01, "cm": 0.01, "mm": 0.001, "m": 1.0}  # a bare number is in cm


def alert_limits(text: str | None) -> tuple[float | None, float | None]:
    """--alert-limit H[,V] in metres: (None, None) without it; V is H when not given (one number bounds the
    error in every direction), 'none' lifts the limit on one axis."""
    from arclight.cli import CliError

    if text is None:
        return None, None
    parts = [x.strip().lower() for x in text.split(",")]
    out = [None if x == "none" else _length(x) for x in (parts if len(parts) <= 2 else [])]
    if len(out) == 1:
        out.append(out[0])
    if not out or any(v is not None and not (np.isfinite(v) and v > 0) for v in out) or out == [None, None]:
        raise CliError(f"--alert-limit {text!r}: give H[,V] in cm (e.g. 10 or 10,25; or with a unit: 0.1m, 100mm), "
                       "each > 0, 'none' for no limit on one axis (e.g. 10,none)")
    return out[0], out[1]


def _length(text: str) -> float:
    """A length in metres from '10', '10cm', '0.1 m' or '100mm' (a bare number is in cm); NaN when it is none."""
    import re

    m = re.fullmatch(r"([0-9.eE+-]+)\s*(mm|cm|m)?", text.strip().lower())
    try:
        return float(m.group(1)) * LENGTH_UNITS_M[m.group(2) or ""]
    except (AttributeError, ValueError):
        return float("nan")


def map_sigma(text: str | None) -> tuple[float, float] | None:
    """--map-sigma H[,V] in metres: the map entries' 1-sigma per axis, horizontal and vertical (V is H when
    not given); None without it (each entry's own, from the map file)."""
    from arclight.cli import CliError

    if text is None:
        return None
    out = [_length(x) for x in text.split(",")]
    if len(out) == 1:
        out.append(out[0])
    if len(out) != 2 or not all(np.isfinite(v) and 0 <= v <= 1.0 for v in out):
        raise CliError(f"--map-sigma {text!r}: give H[,V], how well the map's entries were measured (1-sigma per "
                       "axis; cm, or with a unit: 5mm, 0.5cm), each from 0 to 1 m (e.g. 5mm or 5mm,10mm)")
    return out[0], out[1]


def model_error_params(args: argparse.Namespace, images: bool):  # noqa: ANN201 - IntegrityParams
    """The monitor's model error: --model-error, else the image receiver's for images, none for files."""
    from dataclasses import replace

    from arclight.cli import CliError
    from arclight.positioning.integrity import IMAGE_PARAMS, IntegrityParams

    text = getattr(args, "model_error", None)
    if text is None:
        return IMAGE_PARAMS if images else IntegrityParams()
    if text.strip().lower() == "image":
        return IMAGE_PARAMS
    try:
        outline, point = (float(x) for x in text.split(","))
    except ValueError:
        outline = point = float("nan")
    if not (np.isfinite(outline) and np.isfinite(point) and outline >= 0 and point >= 0):
        raise CliError(f"--model-error {text!r}: give OUTLINE,POINT in px (e.g. 0.05,0.15), both >= 0, or 'image'")
    return replace(IntegrityParams(), outline_model_error_px=outline, point_model_error_px=point)


def locate_and_print(args: argparse.Namespace, obs, lum_map, images: bool = False,  # noqa: ANN001
                     extra: dict | None = None) -> int:
    """The one path of both inputs (observations, images): the fix with its integrity (the monitor's
    model error: `integrity_params`), printed (`extra`: more keys of its JSON); the exit status."""
    from arclight.positioning import locate_checked

    fix = locate_checked(args.algorithm, obs, lum_map, integrity_params(args, images))
    print_fix(args, fix, obs, lum_map, extra)
    return 0 if fix.ok else 1


def fix_dict(fix, obs, lum_map) -> dict:  # noqa: ANN001
    """The fix as `--json` prints it: with the IDs the map lacks and the algorithm's scalar details."""
    d = fix.to_dict()
    ignored = [lo.id for lo in obs.luminaires if lo.id not in lum_map]
    if ignored:
        d["ignored_ids"] = ignored
    if fix.details:
        d["details"] = {k: v for k, v in fix.details.items() if isinstance(v, (int, float, str))}
    return d


def print_fix(args: argparse.Namespace, fix, obs, lum_map, extra: dict | None = None) -> None:  # noqa: ANN001
    """The fix as text or JSON (shared by the observations and the image paths; `extra`: more JSON keys)."""
    ignored = [lo.id for lo in obs.luminaires if lo.id not in lum_map]
    if args.json:
        print(json.dumps({**fix_dict(fix, obs, lum_map), **(extra or {})}, indent=1))
    elif fix.ok:
        sig = np.sqrt(np.clip(np.diag(fix.covariance)[3:], 0, None)) * 100 if fix.covariance is not None else None
        print(
            f"algorithm {fix.algorithm}: location {np.round(fix.t_c_w, 4).tolist()} m"
            + (f" (1-sigma {np.round(sig, 2).tolist()} cm)" if sig is not None else "")
        )
        print(f"R_c_w {np.round(fix.R_c_w, 6).tolist()}")
        print(f"luminaires used: {', '.join(fix.luminaires_used)}")
        if fix.integrity is not None:
            print(fix.integrity.summary_line())
        if ignored:
            print(f"not in the map (ignored): {', '.join(ignored)}")
    else:
        print(f"algorithm {fix.algorithm}: no fix: {fix.reason}")
        for flag in fix.integrity.flags if fix.integrity is not None else ():
            print(f"{flag.id}: {flag.reason}")  # why there were too few to fix
