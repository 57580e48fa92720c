"""`arclight audit --map MAP POSE...`: check a site's map against a survey, one POSE per camera pose (an
observations JSON file, or a folder of that pose's captures); name the entries that are off and by how much,
and write the corrected map with --corrected-map.

Exit status: 0 every entry the survey saw is consistent; 1 an entry is off or ambiguous (the reason says
which and what to do); 2 bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight audit`."""
    from arclight.commands.captures import add_receiver_arguments

    parser.add_argument("poses", nargs="+", type=Path, help="one per camera pose: an observations JSON file "
                        "(arclight.observations/1, as `arclight decode --observations-out` writes) or a folder of "
                        "that pose's captures (PNG/JPEG with their sidecars)")
    parser.add_argument("--map", required=True, help="the luminaire map to check (arclight.map/1), or s1, s2, s5")
    add_receiver_arguments(parser)
    parser.add_argument("--corrected-map", type=Path, default=None, metavar="OUT",
                        help="write the map with the entries the survey places corrected (arclight.map/1)")
    parser.add_argument("--model-error", default=None, metavar="OUTLINE,POINT",
                        help="as for `arclight locate`: px beside the noise, or 'image' (the default for image "
                        "folders, 0,0 for observations files)")
    parser.add_argument("--json", action="store_true", help="print the audit as JSON (schema arclight.audit/1)")


def run(args: argparse.Namespace) -> int:
    """Load every pose, audit, print; see the module docstring for the exit status."""
    from arclight.commands.captures import load_map_arg
    from arclight.commands.locate import model_error_params
    from arclight.commands.provision import check_output, write_json_atomic
    from arclight.positioning.audit import AuditParams, audit_map

    if args.corrected_map is not None:
        check_output(args.corrected_map)  # before the work, not after it
    images = any(p.is_dir() for p in args.poses)
    integ = model_error_params(args, images)
    lum_map = load_map_arg(args.map)
    surveys = [_load_pose(args, p) for p in args.poses]
    audit = audit_map(surveys, lum_map, AuditParams(integrity=integ))
    if args.corrected_map is not None:
        write_json_atomic(args.corrected_map, audit.corrected_map.to_dict())
    if args.json:
        print(json.dumps(audit.to_dict(), indent=1))
    else:
        _print(audit, args.poses)
        if args.corrected_map is not None:
            placed = [lid for lid, a in audit.luminaires.items() if a.placed]
            print(f"wrote {args.corrected_map}: " + (f"luminaire {', '.join(placed)} corrected" if placed
                                                     else "no entry corrected (the map as given)"))
    return 0 if audit.consistent else 1


def _load_pose(args: argparse.Namespace, path: Path):  # noqa: ANN202 - Observations
    """One pose: an observations file, or the receiver's observations from a folder of captures."""
    from arclight.cli import CliError, refuse_special_file
    from arclight.positioning.observations import load_observations

    if path.is_dir():
        from arclight.commands.imaging import receive

        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise CliError(f"pose folder {path} holds no PNG/JPEG captures; give one folder of captures per pose")
        try:
            return receive(args, images)[1]
        except CliError as exc:
            raise CliError(f"pose folder {path}: {exc}") from None
    refuse_special_file(path, "an observations file or a folder of captures")
    if not path.is_file():
        raise CliError(f"pose {path} not found; give an observations JSON file or a folder of captures per pose")
    try:
        return load_observations(path)
    except UnicodeDecodeError:
        raise CliError(f"{path}: not a text file; give an observations JSON (or a folder of captures)") from None
    except ValueError as exc:
        raise CliError(f"{path}: {exc} (see docs/positioning.md for the schema)") from exc


def _print(audit, poses: list[Path]) -> None:  # noqa: ANN001 - Audit
    """The audit as text: one line per map entry, then the poses left out."""
    print(f"survey: {audit.poses_used} of {len(poses)} poses used; each entry tested at a false-alarm "
          f"probability of {audit.p_fa:g} for the whole map")
    for a in audit.luminaires.values():
        seen = f" ({a.poses} pose{'s' if a.poses > 1 else ''}, with {', '.join(a.partners)})"
        extra = seen if a.poses and a.verdict == "consistent" else ""
        print(f"luminaire {a.id}: {a.verdict}: {a.reason}{extra}")
        for f in a.flags:
            print(f"  {f}")
    for i, why in audit.skipped:
        print(f"pose {poses[i]}: not used: {why}")
    if not audit.consistent:
        moved = [a for a in audit.luminaires.values() if a.verdict in ("moved", "ambiguous")]
        worst = max(moved, key=lambda a: float(np.linalg.norm(a.offset_m)) if a.offset_m is not None else 0.0)
        print(f"map not consistent with the survey: {len(moved)} entr{'y' if len(moved) == 1 else 'ies'} off "
              f"(largest: luminaire {worst.id})")
