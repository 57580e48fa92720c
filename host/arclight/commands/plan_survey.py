"""`arclight plan-survey --map MAP`: the camera poses a commissioning survey should capture so that
`arclight audit` names any one map entry off by --resolve-cm and tells it apart from every other entry
(positioning.survey_plan), and on a map that states its accuracy what its refined map will state; with --out,
the plan as JSON (arclight.survey-plan/1).

Exit status: 0 the plan reaches the target for every entry; 1 it does not for some (the lines say which and
what would help); 2 bad input."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from arclight.cli import CliError, non_negative_int, positive_float, positive_int

IMAGE_PIXEL_SIGMA_PX = 0.06  # the image receiver's pooled rim noise (docs/positioning.md, Integrity)


def _numbers(text: str, n: int | None, what: str) -> tuple[float, ...]:
    """Comma-separated finite numbers (exactly n of them when n is given)."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if not v or (n is not None and len(v) != n) or not all(np.isfinite(v)):
        count = f"{n} " if n is not None else ""
        raise argparse.ArgumentTypeError(f"{what}: expected {count}comma-separated finite numbers, got {text!r}")
    return v


def area_arg(text: str) -> tuple[float, ...]:
    """`--area X0,Y0,X1,Y1`: where the surveyor can stand (x0 < x1, y0 < y1)."""
    v = _numbers(text, 4, "--area")
    if not (v[0] < v[2] and v[1] < v[3]):
        raise argparse.ArgumentTypeError(f"--area {text}: give X0,Y0,X1,Y1 with X0 < X1 and Y0 < Y1")
    return v


def add_jobs_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--jobs N`: processes evaluating the candidate poses (the plan is the same for any)."""
    parser.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                        help=f"{what}processes evaluating the candidate poses, the same plan for any (default: "
                        "every core)")


def add_min_rows_argument(parser: argparse.ArgumentParser, what: str, more: str = "") -> None:
    """`--min-rows N`: luminaires count only when their image spans N rows (what their IDs are read from)."""
    parser.add_argument("--min-rows", type=non_negative_int, default=None, metavar="N",
                        help=f"{what}luminaires count only when their image spans N rows or more: the rows the "
                        "receiver reads their IDs from (a whole beacon is 56 chips; default with --schedule: "
                        f"the fewest at which it names them within the captures' ceiling, else 0: any whole one{more})")


def min_rows_for(args: argparse.Namespace, lum_map, model) -> tuple[int, str | None]:  # noqa: ANN001
    """The plan's --min-rows: as given; else with --schedule the fewest rows at which the site's luminaires are
    named within MAX_CAPTURES (`survey_plan.schedule_min_rows`), with a line saying so; else 0. A schedule that
    names none at any rows is a CliError."""
    from arclight.positioning.survey_plan import MAX_ROWS, schedule_min_rows
    from arclight.receiver.codebook import has_controllers
    from arclight.receiver.naming import MAX_CAPTURES, PAIRS

    if args.min_rows is not None or args.schedule is None or not has_controllers(lum_map, args.schedule):
        return args.min_rows or 0, None  # (a map of no controller's luminaire: no schedule sends its light)
    pairs = getattr(args, "pairs", None) or PAIRS
    rows = schedule_min_rows(lum_map, model, args.schedule, pairs)
    sched = ",".join(map(str, args.schedule))
    if rows is None:
        raise CliError(f"--schedule {sched}: the receiver names no luminaire of the map within {MAX_CAPTURES} "
                       f"fringe captures even at {MAX_ROWS} rows; check the schedule as provisioned (SPEC §3.4)")
    return rows, (f"--min-rows {rows}: on schedule {sched} a luminaire spanning fewer rows is not named within "
                  f"{MAX_CAPTURES} fringe captures (give --min-rows to choose)")


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight plan-survey`."""
    from arclight.commands.captures import add_camera_argument, schedule_arg
    from arclight.positioning.survey_plan import PlanParams
    from arclight.receiver.naming import PAIRS

    d = PlanParams()
    parser.add_argument("--map", required=True,
                        help="the site's luminaire map (arclight.map/1, or its layout), or s1, s2, s5")
    add_camera_argument(parser, default="s1")
    parser.add_argument("--area", type=area_arg, default=None, metavar="X0,Y0,X1,Y1",
                        help="where the surveyor can stand, in map metres (default: the luminaires' extent grown "
                        "by 1 m)")
    parser.add_argument("--heights", type=lambda s: _numbers(s, None, "--heights"), default=d.heights_m,
                        metavar="Z,...", help="camera heights offered, map z in m (0: the phone lies on the floor, "
                        f"level; default {','.join(f'{h:g}' for h in d.heights_m)})")
    parser.add_argument("--resolve-cm", type=positive_float, default=100 * d.resolve_m,
                        help=f"the map error to find, cm (default {100 * d.resolve_m:g})")
    parser.add_argument("--pixel-sigma", type=positive_float, default=None,
                        help=f"the receiver's contour noise, px (default {d.pixel_sigma_px:g}: S1's; with "
                        f"--model-error image the image receiver's {IMAGE_PIXEL_SIGMA_PX:g})")
    parser.add_argument("--model-error", default=None, metavar="OUTLINE,POINT",
                        help="as for `arclight audit`: px beside the noise, or 'image' (the image receiver's, with "
                        "its noise of 0.06 px unless --pixel-sigma is given)")
    parser.add_argument("--margin-px", type=positive_float, default=d.margin_px,
                        help=f"luminaires count only when whole with this margin (default {d.margin_px:g})")
    add_min_rows_argument(parser, "", "; the plan says which span fewer rows than a beacon")
    parser.add_argument("--schedule", type=schedule_arg, default=None, metavar="BURST,CHUNK[,RATE[,RECORD]]",
                        help="the luminaires' schedule as provisioned, which the audit is given too: each pose then "
                        "says how many fringe captures name its luminaires (the fringe receiver on simulated "
                        "captures at the rows they span, receiver.naming)")
    parser.add_argument("--pairs", type=positive_int, default=PAIRS,
                        help=f"with --schedule: dual-exposure pairs a pose (default {PAIRS}), its first fringe "
                        "captures")
    parser.add_argument("--map-sigma", default=None, metavar="H[,V]",
                        help="how well every entry was measured (1-sigma, cm or with a unit: 5mm; over the map "
                        "file's sigma_mm): the audit allows for it, so the survey must show more (default: the "
                        "file's; exact where it states none)")
    parser.add_argument("--max-poses", type=int, default=d.max_poses, help=f"at most this many (default {d.max_poses})")
    add_jobs_argument(parser, "")
    parser.add_argument("--out", type=Path, default=None, help="write the plan as JSON (arclight.survey-plan/1)")
    parser.add_argument("--json", action="store_true", help="print the plan as JSON")


def _params(args: argparse.Namespace, lum_map, min_rows: int):  # noqa: ANN001, ANN202 - LuminaireMap, PlanParams
    """The plan's parameters from the command line, or a CliError naming the one that cannot be used."""
    from arclight.commands.locate import model_error_params
    from arclight.positioning.audit import AuditParams
    from arclight.positioning.survey_plan import PlanParams

    integ = model_error_params(args, images=False)
    sigma = args.pixel_sigma
    if sigma is None:
        image = (args.model_error or "").strip().lower() == "image"
        sigma = IMAGE_PIXEL_SIGMA_PX if image else PlanParams().pixel_sigma_px
    if args.max_poses < 1:
        raise CliError(f"--max-poses {args.max_poses}: give at least 1")
    try:
        return PlanParams(heights_m=tuple(args.heights), area_m=args.area, resolve_m=args.resolve_cm / 100,
                          pixel_sigma_px=sigma, margin_px=args.margin_px, min_rows=min_rows,
                          max_poses=args.max_poses,
                          audit=AuditParams(integrity=integ))
    except ValueError as exc:
        raise CliError(f"{exc}: see arclight plan-survey --help") from None


def run(args: argparse.Namespace) -> int:
    """Plan, print, write; see the module docstring for the exit status."""
    import sys
    from dataclasses import replace

    from arclight.commands.captures import load_camera_arg, load_map_arg
    from arclight.commands.locate import map_sigma
    from arclight.commands.provision import check_output, write_json_atomic
    from arclight.positioning.survey_plan import fringe_captures, plan_survey
    from arclight.studies.runner import default_jobs

    if args.out is not None:
        check_output(args.out)
    lum_map, sigma = load_map_arg(args.map), map_sigma(args.map_sigma)
    lum_map = lum_map if sigma is None else lum_map.with_accuracy(sigma)
    model = load_camera_arg(args.camera)
    camera = model.intrinsics
    params = _params(args, lum_map, args.min_rows or 0)
    low = min(float(lum.centre_m[2]) for lum in lum_map.luminaires.values())
    if max(params.heights_m) >= low - 0.1:
        raise CliError(f"--heights {max(params.heights_m):g} m: a camera must be below the luminaires "
                       f"(the lowest at {low:g} m)")
    if args.schedule is not None:
        from arclight.receiver.codebook import has_controllers

        if not has_controllers(lum_map, args.schedule):
            raise CliError(f"--schedule: no luminaire of {args.map} can be a provisioned one (IDs 1..65534, whole-mm "
                           "positions, marks on the rim), so no schedule sends its light; drop --schedule")
    rows, rows_line = min_rows_for(args, lum_map, model)
    params = replace(params, min_rows=rows)
    plan = plan_survey(lum_map, camera, params, progress=sys.stderr.isatty(), jobs=args.jobs or default_jobs())
    captures = (None if args.schedule is None
                else fringe_captures(plan, lum_map, model, args.schedule, args.pairs))
    d = plan_dict(plan, captures, args.schedule, args.pairs)
    if args.out is not None:
        write_json_atomic(args.out, d)
    if args.json:
        print(json.dumps(d, indent=1))
    else:
        _print(plan, args)
        lines = [_rows_note(plan, lum_map, model)] if captures is None else [rows_line, *captures_lines(
            captures, args.schedule, args.pairs)]
        for line in lines:
            if line:
                print(line)
    return 0 if plan.resolved else 1


def plan_dict(plan, captures: list[int | None] | None, schedule: tuple | None, pairs: int) -> dict:  # noqa: ANN001
    """The plan's JSON (`SurveyPlan.to_dict`), with the schedule, the pairs and each pose's fringe captures when
    they were asked for (`survey_plan.fringe_captures`)."""
    d = plan.to_dict()
    if captures is not None:
        d.update(schedule=list(schedule), pairs=pairs)
        for q, n in zip(d["poses"], captures, strict=True):
            q["fringe_captures"] = n
    return d


def captures_lines(captures: list[int | None], schedule: tuple, pairs: int, label: str = "pose",
                   indent: str = "") -> list[str]:
    """A line per pose: the captures to take there, or why none name its luminaires."""
    from arclight.receiver.naming import MAX_CAPTURES

    lines = []
    for k, n in enumerate(captures):
        if n is None:
            lines.append(f"{indent}{label} {k}: captures: its luminaires are not named within {MAX_CAPTURES} fringe "
                         f"captures on schedule {','.join(map(str, schedule))} at the rows they span; plan with a "
                         "larger --min-rows, or provision long bursts (SPEC §3.4)")
        else:
            lines.append(f"{indent}{label} {k}: captures: {pairs} dual-exposure pairs and {max(0, n - pairs)} fringe "
                         f"captures more ({max(n, pairs)} fringe captures name each of its luminaires in 99 % of "
                         "trials)")
    return lines


def _runs(ks: list[int]) -> str:
    """Rising pose numbers as runs: '0-3, 5, 7-9' (a 68-pose plan's note stays one short line)."""
    runs: list[list[int]] = []
    for k in ks:
        if runs and k == runs[-1][-1] + 1:
            runs[-1].append(k)
        else:
            runs.append([k])
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs)


def _rows_note(plan, lum_map, model) -> str | None:  # noqa: ANN001 - SurveyPlan, LuminaireMap, CameraModel
    """A note when planned luminaires span fewer image rows than a whole beacon at SPEC's default rate: the
    receiver then reads their IDs only from a long-burst site's folded captures (given --schedule), or not at all
    (the survey would name no entry); --min-rows plans around it."""
    from arclight.positioning.survey_plan import rows_spanned
    from arclight.protocol.settings import Settings
    from arclight.receiver.image.pipeline import BEACON_CHIPS

    rate = Settings().rate
    beacon = BEACON_CHIPS / (rate * model.shutter.row_time_s)
    short = {k: min(r.values()) for k, q in enumerate(plan.poses) if (r := rows_spanned(model.intrinsics, lum_map, q))
             and min(r.values()) < beacon}
    if not short:
        return None
    poses = _runs(list(short))
    return (f"note: pose{'s' if len(short) > 1 else ''} {poses}: luminaires span {min(short.values()):.0f} rows and "
            f"more, a whole beacon {beacon:.0f} ({BEACON_CHIPS} chips at {rate} chips/s, {model.name}'s "
            f"{1e6 * model.shutter.row_time_s:g} us rows): the receiver reads such IDs only on a long-burst site "
            "given its schedule (`arclight audit --schedule`, SPEC §3.4); plan with --min-rows "
            f"{int(np.ceil(1.25 * beacon))} for poses where every luminaire holds a beacon")


def _print(plan, args: argparse.Namespace) -> None:  # noqa: ANN001 - SurveyPlan
    """The plan as a surveyor and a commissioning engineer read it."""
    p = plan.params
    target = (f"any one entry {100 * p.resolve_m:g} cm off (in its worst direction, in {100 * p.power:g} % of "
              "surveys) named and told apart from every other")
    head = "reach" if plan.resolved else "do not reach"
    print(f"survey plan for {args.map}: {len(plan.poses)} pose{'s' if len(plan.poses) != 1 else ''} "
          f"({plan.candidates} candidates) {head} the target: {target}")
    print_plan(plan, "pose", unmet_only=False)
    limited = [e for e in plan.entries.values() if e.target_m(p.resolve_m) > p.resolve_m]
    if limited:
        print(f"to reach {100 * p.resolve_m:g} cm: measure luminaire{'s' if len(limited) > 1 else ''} "
              f"{', '.join(e.id for e in limited)} better (sigma_mm in the map) or plan for --resolve-cm "
              f"{100 * max(e.target_m(p.resolve_m) for e in limited):.1f}")
    elif not plan.resolved:
        rows = f", a smaller --min-rows (now {p.min_rows:g})" if p.min_rows else ""
        print(f"to reach {100 * p.resolve_m:g} cm: let the surveyor stand nearer the walls (--area), offer lower or "
              f"more camera heights (--heights) or a smaller --margin-px{rows}; or plan for a larger --resolve-cm")
    if args.out is not None:
        print(f"wrote {args.out}")


def print_plan(plan, label: str, unmet_only: bool, indent: str = "") -> None:  # noqa: ANN001 - SurveyPlan
    """A plan's poses, one line each ("LABEL k: ..."), then its entries' lines (only those short of the target
    when unmet_only)."""
    for k, q in enumerate(plan.poses):
        print(f"{indent}{label} {k}: {q.instruction()}")
    for e in plan.entries.values():
        if not (unmet_only and e.ok):
            print(f"{indent}luminaire {e.id}{' still' if unmet_only else ''}: {_entry_line(e, plan.params)}")


def _entry_line(e, p) -> str:  # noqa: ANN001 - EntryCheck, PlanParams
    """One entry's line: what the survey will show about it, or why it cannot."""
    if not np.isfinite(e.detectable_m):
        rows = f" or --min-rows (now {p.min_rows:g}: the rows it must span)" if p.min_rows else ""
        return ("no planned pose sees it whole with another luminaire: nothing to check it against (offer other "
                f"--heights, a larger --area or a smaller --margin-px{rows})")
    sig = ", ".join(f"{1000 * s:.1f}" for s in e.sigma_m) if np.all(np.isfinite(e.sigma_m)) else "unbounded"
    if not np.isfinite(e.resolvable_m):
        return (f"seen only with {e.alike}: an error of either cannot be told from the other's (offer poses that "
                "see one of them with a third luminaire: other --heights or a larger --area)")
    verdict = "ok" if e.ok else f"short of {100 * p.resolve_m:g} cm"
    apart = f" (least told apart from {e.alike})" if e.alike else ""
    target = e.target_m(p.resolve_m)
    limit = (f"; the accuracies the map states let no survey resolve less than {100 * e.limit_m:.1f} cm (planned "
             f"for {100 * target:.1f} cm)" if target > p.resolve_m else "")
    refined = ("" if e.refined_m is None else f"; the refined map (audit --refined-map) states 1-sigma "
               f"{1000 * e.refined_m[0]:.1f} mm horizontal, {1000 * e.refined_m[1]:.1f} mm vertical")
    return (f"{verdict}: resolves {100 * e.resolvable_m:.1f} cm{apart}, named from {100 * e.detectable_m:.1f} cm, "
            f"placed to 1-sigma {sig} mm (x, y, z){limit}{refined}")
