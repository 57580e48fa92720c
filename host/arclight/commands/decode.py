"""`arclight decode`: images (captures) -> luminaires, IDs, records and observations; or a chip stream -> frames."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from arclight.cli import CliError, refuse_special_file


def register(parser: argparse.ArgumentParser) -> None:
    """Add the decode options."""
    from arclight.commands.captures import add_receiver_arguments

    parser.add_argument("images", nargs="*", type=Path, help="captures (PNG/JPEG, 8/16-bit); sidecars NAME.json "
                        "give exposure and time, else the photo's EXIF (ExposureTime, DateTimeOriginal)")
    add_receiver_arguments(parser)
    parser.add_argument("--map", default=None, help="luminaire map (JSON, a site layout, or s1/s2/s5) to name the "
                        "luminaires "
                        "and identify frequency beacons by freq_hz")
    parser.add_argument("--observations-out", type=Path, default=None, help="write the observations JSON here (with "
                        "--per-pose: a folder, one pose-NN.json per pose, what `arclight audit` takes)")
    parser.add_argument("--per-pose", action="store_true", help="the images are a survey walk's: grouped by camera "
                        "pose (docs/receiver.md, Survey walks), a report per pose")
    src = parser.add_mutually_exclusive_group(required=False)
    src.add_argument("--chips", help="chips as a string of 0 and 1 (other characters are ignored)")
    src.add_argument("--file", type=Path, help="text file of chips ('-' for standard input)")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def run(args: argparse.Namespace) -> int:
    """Decode and print; exit 1 when nothing valid was found."""
    if args.images:
        if args.chips is not None or args.file is not None:
            raise CliError("give images or --chips/--file, not both")
        from arclight.commands.imaging import decode_images

        return decode_images(args)
    if args.chips is None and args.file is None:
        raise CliError("nothing to decode: give images, --chips BITS or --file FILE")
    if args.per_pose:
        raise CliError("--per-pose groups images by camera pose: give the images (PNG/JPEG), not chips")
    from arclight.protocol.decoder import decode_chips
    from arclight.protocol.manchester import str_to_chips
    from arclight.protocol.record import RecordAssembler

    if args.file is not None:
        if str(args.file) != "-":
            refuse_special_file(args.file, "a chips text file")  # a pipe goes in through `--file -`
        try:
            text = sys.stdin.read() if str(args.file) == "-" else args.file.read_text()
        except UnicodeDecodeError:
            raise CliError(f"{args.file}: not a text file of chips; images are given without --file") from None
        except OSError as exc:
            raise CliError(f"cannot read {args.file}: {exc.strerror or exc}; give a text file of chips") from None
    else:
        text = args.chips
    if any(ch not in "01 \n\r\t" for ch in text):
        raise CliError("chips must be 0 and 1 only (whitespace allowed)")
    frames = decode_chips(str_to_chips(text))
    assembler = RecordAssembler()
    record = None
    for f in frames:
        if f.frame_type == 1:
            record = assembler.add(f.payload) or record
    ids = sorted({f.luminaire_id for f in frames if f.luminaire_id is not None})
    out = {"frames": [f.as_dict() for f in frames],
           "beacon_ids": ids, "record": record.__dict__ if record else None,
           "record_missing_bytes": assembler.missing() if record is None else []}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for f in out["frames"]:
            print(f"chips {f['start']:>6}-{f['end']:<6} {'short' if f['short'] else 'long '} "
                  f"type {f['type']} payload {f['payload_hex']}")
        print(f"beacon IDs: {ids or 'none'}")
        print(f"record: {out['record'] or 'incomplete'}")
    return 0 if frames else 1
