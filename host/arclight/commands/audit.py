"""`arclight audit --map MAP POSE...`: check a site's map against a survey, one POSE per camera pose (an
observations JSON file, or a folder of that pose's captures; a folder or a list of a walk's captures is grouped
into its poses); name the entries that are off and by how much,
and write the corrected map with --corrected-map; on a map that states its accuracy, --refined-map writes it with
every entry at the survey's estimate as well.

Exit status: 0 every entry the survey saw is consistent; 1 an entry is off or ambiguous (the reason says
which and what to do), or no pose could be used (each one's reason is printed); 2 bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight audit`."""
    from arclight.commands.captures import add_receiver_arguments
    from arclight.commands.plan_survey import add_jobs_argument, add_min_rows_argument, area_arg

    parser.add_argument("poses", nargs="+", type=Path, help="an observations JSON file per camera pose "
                        "(arclight.observations/1, as `arclight decode --observations-out` writes), or captures "
                        "(PNG/JPEG, their sidecars or EXIF): a folder, or images, of one pose or of a survey walk's "
                        "several in time order (grouped by pose: docs/receiver.md, Survey walks)")
    parser.add_argument("--map", required=True,
                        help="the luminaire map to check (arclight.map/1, or a site layout), or s1, s2, s5")
    add_receiver_arguments(parser)
    parser.add_argument("--corrected-map", type=Path, default=None, metavar="OUT",
                        help="write the map with the entries the survey places corrected, moved or their radius "
                        "set (arclight.map/1)")
    parser.add_argument("--refined-map", type=Path, default=None, metavar="OUT",
                        help="on a map that states its accuracy (sigma_mm, or --map-sigma): write the corrected map "
                        "with every stated entry also at its estimate from the survey and that accuracy together, "
                        "stating the accuracy they give (only when the survey settles every entry)")
    parser.add_argument("--model-error", default=None, metavar="OUTLINE,POINT",
                        help="as for `arclight locate`: px beside the noise, or 'image' (the default for image "
                        "folders, 0,0 for observations files)")
    parser.add_argument("--map-sigma", default=None, metavar="H[,V]",
                        help="how well every entry was measured (1-sigma, cm or with a unit: 5mm; over the map "
                        "file's sigma_mm): an entry is then called off only when the survey puts it further off "
                        "than that allows (default: the file's; exact where it states none)")
    parser.add_argument("--json", action="store_true", help="print the audit as JSON (schema arclight.audit/1)")
    parser.add_argument("--plan", action="store_true",
                        help="also plan the poses to add until every entry is named and told apart at 5 cm "
                        "(as `arclight plan-survey` plans, on top of this survey; with --json under 'next_poses')")
    parser.add_argument("--area", type=area_arg, default=None, metavar="X0,Y0,X1,Y1",
                        help="with --plan: where the surveyor can stand (default: the luminaires' extent grown by 1 m)")
    add_min_rows_argument(parser, "with --plan: ")
    add_jobs_argument(parser, "with --plan: ")


def run(args: argparse.Namespace) -> int:
    """Load every pose, audit, print; see the module docstring for the exit status."""
    from arclight.cli import CliError
    from arclight.commands.captures import is_image, load_map_arg
    from arclight.commands.locate import map_sigma, model_error_params
    from arclight.commands.plan_survey import captures_lines, plan_dict
    from arclight.commands.provision import check_output, write_json_atomic
    from arclight.positioning.audit import AuditParams, audit_map
    from arclight.receiver.naming import PAIRS

    for out in (args.corrected_map, args.refined_map):
        if out is not None:
            check_output(out)  # before the work, not after it
    flat = [p for p in args.poses if is_image(p)]  # a flat list of a walk's captures: grouped into poses
    images = bool(flat) or any(p.is_dir() for p in args.poses)
    integ = model_error_params(args, images)
    lum_map, sigma = load_map_arg(args.map), map_sigma(args.map_sigma)
    lum_map = lum_map if sigma is None else lum_map.with_accuracy(sigma)
    if args.refined_map is not None and not any(lum.sigma_m for lum in lum_map.luminaires.values()):
        raise CliError(f"--refined-map {args.refined_map}: {args.map} states no accuracy (sigma_mm) and no "
                       "--map-sigma is given, so there is nothing to refine; give how well it was measured, or "
                       "use --corrected-map")
    loaded = [x for p in args.poses if p not in flat for x in _load_pose(args, p)]
    loaded += _image_poses(args, flat, None) if flat else []
    labels = [label for label, obs, _ in loaded if obs is not None]
    unused = [(label, why) for label, obs, why in loaded if obs is None]
    audit = audit_map([obs for _, obs, _ in loaded if obs is not None], lum_map, AuditParams(integrity=integ))
    if args.corrected_map is not None:
        write_json_atomic(args.corrected_map, audit.corrected_map.to_dict())
    if args.refined_map is not None and audit.refined_map is not None:
        write_json_atomic(args.refined_map, audit.refined_map.to_dict())
    plan = _next_poses(args, audit, lum_map, loaded, integ) if args.plan else None
    captures = _next_captures(args, plan, lum_map) if plan is not None and images else None
    if args.json:
        d = audit.to_dict()
        if unused:
            d["poses_not_audited"] = [{"pose": label, "why": why} for label, why in unused]
        if plan is not None:
            d["next_poses"] = plan_dict(plan, captures, args.schedule, PAIRS)
        print(json.dumps(d, indent=1))
    else:
        _print(audit, labels, len(loaded))
        for label, why in unused:
            print(f"pose {label}: not audited: {why}")
        if plan is not None:
            _print_next(plan)
            for line in captures_lines(captures, args.schedule, PAIRS, "next pose", "  ") if captures else []:
                print(line)
        if args.corrected_map is not None:
            print(f"wrote {args.corrected_map}: {_corrections(audit)}")
        if args.refined_map is not None:
            print(_refinement(audit, args.refined_map))
    return 0 if audit.consistent and audit.poses_used else 1


def _refinement(audit, out: Path) -> str:  # noqa: ANN001 - Audit
    """What --refined-map wrote (how far the survey moved the stated entries, the accuracy they state now), or
    why it wrote nothing."""
    if audit.refined_map is None:
        return (f"{out} not written: the survey leaves an entry ambiguous or not placed; capture the poses "
                "--plan gives and audit again")
    m = audit.refined_map
    moved = [lid for lid in m.luminaires if m[lid] is not audit.corrected_map[lid]]  # `_refined` replaced these
    shift = [1000 * float(np.linalg.norm(m[lid].centre_m - audit.corrected_map[lid].centre_m)) for lid in moved]
    h = max((m[lid].sigma_m[0] for lid in moved), default=0.0)
    v = max((m[lid].sigma_m[1] for lid in moved), default=0.0)
    return (f"wrote {out}: {len(moved)} entries at the survey's estimate (moved {np.median(shift):.1f} mm median, "
            f"{max(shift):.1f} mm at most), now stating at most {1000 * h:.1f} mm horizontal, {1000 * v:.1f} mm "
            "vertical" if moved else f"wrote {out}: no entry to refine")


def _next_poses(args: argparse.Namespace, audit, lum_map, loaded: list[tuple], integ):  # noqa: ANN001, ANN202
    """The plan of poses to add to this survey (`survey_plan.next_poses`), with the survey's camera (--camera's
    when no pose could be used: the plan is then made from scratch)."""
    import sys
    from dataclasses import replace

    from arclight.commands.captures import load_camera_arg
    from arclight.commands.plan_survey import min_rows_for
    from arclight.positioning.audit import AuditParams
    from arclight.positioning.survey_plan import PlanParams, next_poses
    from arclight.studies.runner import default_jobs

    model = load_camera_arg(args.camera)
    used = [obs.camera for _, obs, _ in loaded if obs is not None]
    camera = used[0] if used else model.intrinsics
    rows, _ = min_rows_for(args, lum_map, model)
    params = replace(PlanParams(), area_m=args.area, min_rows=rows, audit=AuditParams(integrity=integ))
    return next_poses(audit, lum_map, camera, params, progress=sys.stderr.isatty(), jobs=args.jobs or default_jobs())


def _next_captures(args: argparse.Namespace, plan, lum_map) -> list[int | None] | None:  # noqa: ANN001
    """With the site's schedule (--schedule) on an image survey: each next pose's fringe captures
    (`survey_plan.fringe_captures`, at --camera's rows), None without it or where no luminaire of the map is a
    controller's."""
    from arclight.commands.captures import load_camera_arg
    from arclight.positioning.survey_plan import fringe_captures
    from arclight.receiver.codebook import has_controllers
    from arclight.receiver.naming import PAIRS

    if args.schedule is None or not plan.poses or not has_controllers(lum_map, args.schedule):
        return None
    return fringe_captures(plan, lum_map, load_camera_arg(args.camera), args.schedule, PAIRS)


def _print_next(plan) -> None:  # noqa: ANN001 - SurveyPlan
    """The poses to add, or why none would help."""
    from arclight.commands.plan_survey import print_plan

    if not plan.poses:
        print("next poses: none needed" if plan.resolved else "next poses: no candidate pose helps")
        return
    head = "reach" if plan.resolved else "do not reach"
    print(f"next poses: {len(plan.poses)} more {head} the target (every entry named and told apart at "
          f"{100 * plan.params.resolve_m:g} cm):")
    print_plan(plan, "next pose", unmet_only=True, indent="  ")


def _load_pose(args: argparse.Namespace, path: Path) -> list[tuple]:
    """The poses of one argument as (label, observations or None, why not): an observations file is one pose; a
    folder of captures is grouped into its poses (one, or a walk's several: `_image_poses`)."""
    from arclight.cli import CliError, refuse_special_file
    from arclight.commands.captures import load_observations_arg

    if path.is_dir():
        images = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not images:
            raise CliError(f"pose folder {path} holds no PNG/JPEG captures; give one folder of captures per pose")
        return _image_poses(args, images, path)
    refuse_special_file(path, "an observations file or a folder of captures")
    if not path.is_file():
        raise CliError(f"pose {path} not found; give an observations JSON file or a folder of captures per pose")
    if path.suffix.lower() in IMAGE_SUFFIXES:  # named as an image, but it does not start like one (is_image)
        raise CliError(f"{path}: not a PNG/JPEG image (its first bytes are no image's); give the captures as taken, "
                       "or an observations JSON")
    return [(str(path), load_observations_arg(path, "(or a folder of captures)"), None)]


def _image_poses(args: argparse.Namespace, images: list[Path], folder: Path | None) -> list[tuple]:
    """Captures grouped by camera pose (`receiver.image.poses`), each group's observations from the receiver. A
    folder of one pose is that pose as before (its receiver error is the command's); of a walk's several, a
    group without a long exposure or without a luminaire is left out with its reason (the others are audited)."""
    from arclight.cli import CliError
    from arclight.commands.imaging import NO_GEOMETRY, captures_by_pose, receive_pose

    groups = captures_by_pose(args, images)
    out = []
    for g in groups:
        label = str(folder) if folder is not None and len(groups) == 1 else g.label
        try:
            if not g.geometry and len(groups) > 1:
                raise CliError(NO_GEOMETRY)
            _, obs, report, _, g = receive_pose(args, g)
            label = str(folder) if folder is not None and len(groups) == 1 else g.label
            unnamed = [e for e in report if e.get("id") is None and "why" in e]
            if len(obs.luminaires) < 2 <= len(obs.luminaires) + len(unnamed):  # found, but not named: say why
                out.append((label, None, f"{len(obs.luminaires) + len(unnamed)} luminaires found, "
                            f"{len(obs.luminaires)} identified; luminaire at {unnamed[0]['centroid_px']} px: "
                            f"{unnamed[0]['why']}"))
                continue
            out.append((label, obs, None))
        except CliError as exc:
            if len(groups) == 1:
                raise CliError(f"pose {'folder ' if folder is not None else ''}{label}: {exc}") from None
            out.append((label, None, str(exc)))
    return out


def _corrections(audit) -> str:  # noqa: ANN001 - Audit
    """What the corrected map changed: the entries moved, the radii set (and the rim points that move with them;
    an entry found both is in each)."""
    placed = [lid for lid, a in audit.luminaires.items() if a.placed and a.verdict == "moved"]
    parts = [f"luminaire {', '.join(placed)} corrected"] if placed else []
    parts += [f"luminaire {a.id}'s radius set to {100 * a.radius_m:.2f} cm (was {100 * a.radius_map_m:.2f}; its rim "
              f"points {', '.join(a.rim_points)} move with it)" for a in audit.luminaires.values()
              if a.placed and np.isfinite(a.radius_m)]  # a radius alone, or beside a move
    return "; ".join(parts) or "no entry corrected (the map as given)"


def _print(audit, poses: list[str], given: int) -> None:  # noqa: ANN001 - Audit
    """The audit as text (`poses`: the labels of the poses audited, of `given` poses): one line per map entry,
    then the poses left out."""
    print(f"survey: {audit.poses_used} of {given} poses used; each entry tested at a false-alarm "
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
        moved = [a for a in audit.luminaires.values() if a.verdict in ("moved", "radius", "ambiguous")]
        worst = max(moved, key=lambda a: float(np.linalg.norm(a.offset_m)) if a.offset_m is not None else 0.0)
        print(f"map not consistent with the survey: {len(moved)} entr{'y' if len(moved) == 1 else 'ies'} off "
              f"(largest: luminaire {worst.id})")
