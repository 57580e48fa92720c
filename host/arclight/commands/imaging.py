"""The image paths of `arclight decode IMAGE...` and `arclight locate IMAGE...`: captures -> receiver -> fix."""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, replace
from itertools import pairwise
from pathlib import Path

import cv2
import numpy as np

from arclight.cli import CliError
from arclight.commands.captures import load_camera_arg, load_captures, load_map_arg


def receive(args: argparse.Namespace, paths: list[Path], caps: list | None = None):  # noqa: ANN201
    """Run the image receiver over the captures (`caps`: the paths' captures, when loaded already): (receiver,
    observations, report, map)."""
    from arclight.receiver.image.pipeline import identify_frequencies

    if caps is None:
        caps = load_captures(paths, load_camera_arg(args.camera))
    rx, lum_map = _received(args, paths, caps)
    landmarks = _has_landmarks(lum_map)
    obs, report = rx.observations()
    if lum_map is not None:
        from arclight.commands.locate import integrity_params

        rx, obs, report = correct_turns(rx, caps, obs, report, lum_map, integrity_params(args, images=True))
    acc = accelerometer_of(args, caps)
    if acc is not None:
        obs = replace(obs, accelerometer_mps2=acc)
    if lum_map is not None and any(lum.freq_hz for lum in lum_map.luminaires.values()):
        obs = identify_frequencies(report, obs, rx.tracks, lum_map)
    if landmarks:
        obs, lm_report = _add_landmarks(paths, caps, obs, lum_map)
        report = report + lm_report
        if not obs.luminaires and not rx.tracks and not lm_report:
            raise CliError(f"no luminaire or landmark found in {len(paths)} image(s): nothing stands out from the "
                           "background (blank, saturated or pure-noise capture?)")
    return rx, obs, report, lum_map


def _received(args: argparse.Namespace, paths: list[Path], caps: list):  # noqa: ANN202 - (ImageReceiver, map)
    """The image receiver fed the captures, and the map; a CliError where no luminaire (nor a map's landmark, which
    `receive` looks for in colour) stands out in them."""
    from arclight.receiver.codebook import Codebook
    from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams

    lum_map = load_map_arg(getattr(args, "map", None))
    schedule = getattr(args, "schedule", None)
    rx = ImageReceiver(ReceiverParams(schedule=schedule, codebook=Codebook.for_site(lum_map, schedule)))
    for c in caps:
        rx.add(c)
    if not rx.tracks and not _has_landmarks(lum_map):
        raise CliError(f"no luminaire found in {len(paths)} image(s): nothing stands out from the background "
                       "(blank, saturated or pure-noise capture?); point the camera at the luminaires")
    return rx, lum_map


def _has_landmarks(lum_map) -> bool:  # noqa: ANN001 - LuminaireMap | None
    """Whether the map holds GOPA's colour-coded landmarks (found in colour, not as lamps)."""
    return lum_map is not None and any(lum.code for lum in lum_map.luminaires.values())


def accel_samples_of(caps: list) -> tuple:
    """The captures' accelerometer samples, those that have them (`positioning.walk.Inertial`)."""
    return tuple(c.linear_accel_samples for c in caps if c.linear_accel_samples is not None)


def long_exposure_views(rx, caps: list) -> list[tuple]:  # noqa: ANN001 - ImageReceiver
    """Each long exposure the receiver identified a luminaire in: (its index, its reference time, its
    observations alone: `ImageReceiver.capture_view`), for a fix per exposure (`positioning.walk`)."""
    views = [(k, caps[k].reference_s, rx.capture_view(k).observations()[0]) for k in rx.long_captures()]
    return [v for v in views if v[2].luminaires]


def correct_turns(rx, caps: list, obs, report: list[dict], lum_map, params) -> tuple:  # noqa: ANN001
    """(receiver, observations, report), run again with each long capture's orientation and turn where the
    captures' rims say the phone turned (`positioning.turns`) and the fix is the better for it; else as given.

    The turns are estimated unless the long exposures' rims stayed still between captures (`rim_spread_px` within
    STILL_RIM_PX: a phone that turned during a readout moves its lamps between frames too, and a wrong map entry
    stays the monitor's) or moved further than a hand's jitter (MAX_ALIGNED_DEG: two poses), and taken only
    when significant and a hand's (`positioning.turns`). The refit replaces the first fix when its monitor
    passes (or excludes one luminaire where the first refused), so a map entry that is wrong stays the
    monitor's to name; `again.turns` says what was done."""
    from arclight.positioning import locate_checked, ml
    from arclight.positioning.turns import MAX_ALIGNED_DEG, STILL_RIM_PX, plausible_turns, rim_spread_px
    from arclight.receiver.image.motion import capture_rims, with_turns
    from arclight.receiver.image.pipeline import ImageReceiver

    rims = capture_rims(rx)
    spread = rim_spread_px(rims)
    if not rims or (spread is not None and spread <= STILL_RIM_PX):
        return rx, obs, report  # no rims, or still captures: no turn to estimate
    if spread is not None and spread > np.radians(MAX_ALIGNED_DEG) * obs.camera.K[0, 0]:
        return rx, obs, report  # captures of two poses (a walk's given as one): no hand's turn aligns them
    first = locate_checked("ml", obs, lum_map, params)
    if first.integrity is None or first.integrity.status == "unchecked":
        return rx, obs, report
    start = first if first.ok else ml.solve(obs, lum_map, ml.MLParams(max_rms_px=float("inf")))
    if not start.ok:
        return rx, obs, report
    est, left_out = plausible_turns(rims, obs.camera, lum_map, start.R_c_w, start.t_c_w,
                                    tuple(first.integrity.excluded))
    if est is None:
        return rx, obs, report
    again = ImageReceiver(rx.params)
    for c in with_turns(caps, est):
        again.add(c)
    obs2, report2 = again.observations()
    second = locate_checked("ml", obs2, lum_map, params)
    if not (second.integrity is not None and (second.integrity.status == "ok" or (second.ok and not first.ok))):
        return rx, obs, report
    again.turns = {"captures": len(est.offset_rad), "left_out_of_estimate": left_out,
                   "rates_dps": {str(k): round(v, 2) for k, v in est.rates_dps().items()},
                   "offsets_deg": {str(k): round(float(np.degrees(np.linalg.norm(o))), 3)
                                   for k, o in est.offset_rad.items()}}
    return again, obs2, report2


def turns_line(turns: dict) -> str:
    """What the turn correction did, in a line."""
    rates, offsets = turns["rates_dps"], turns["offsets_deg"]
    parts = []
    if len(offsets) > 1:
        parts.append(f"{len(offsets)} long exposures aligned (up to {max(offsets.values()):.2f} deg apart)")
    if rates:
        lo, hi = min(rates.values()), max(rates.values())
        span = f"{lo:.1f}" if len(rates) == 1 else f"{lo:.1f}-{hi:.1f}"
        parts.append(f"{len(rates)} long exposure{'s' if len(rates) > 1 else ''} turning at {span} deg/s corrected")
    out = "captures turning: " + ", ".join(parts) + " (estimated from the rims and the map"
    if turns["left_out_of_estimate"] is not None:
        out += f", without luminaire {turns['left_out_of_estimate']}"
    return out + ("; a gyroscope reading, gyro_radps in each capture's sidecar, would be better)" if rates else ")")


def accelerometer_of(args: argparse.Namespace, caps: list) -> np.ndarray | None:
    """The pose's accelerometer reading: --accelerometer, else the mean of the captures' (their sidecars'
    `accelerometer_mps2`), else None."""
    given = getattr(args, "accelerometer", None)
    if given is not None:
        return given
    readings = [c.accelerometer_mps2 for c in caps if c.accelerometer_mps2 is not None]
    return np.mean(readings, axis=0) if readings else None


def _add_landmarks(paths: list[Path], caps: list, obs, lum_map):  # noqa: ANN001, ANN202
    """GOPA landmarks (colour LED grids whose codes the map holds), from each capture's colours."""
    from arclight.receiver.image.colours import add_landmarks, load_colour
    from arclight.receiver.image.load import ImageError

    report: list[dict] = []
    for p, cap in zip(paths, caps, strict=True):
        try:
            colour = load_colour(p, cap.camera)
        except (ImageError, ValueError) as exc:
            raise CliError(str(exc)) from None
        obs, rep = add_landmarks(obs, colour, cap.camera, lum_map)
        report += [{"landmark": True, **e} for e in rep]
        seen = {lo.id for lo in obs.luminaires}
        if any(e.get("id") in seen for e in rep):
            break  # one capture of a static pose is enough: later ones would add the same points twice
    return obs, report


def _report_lines(report: list[dict]) -> list[str]:
    lines = []
    for e in report:
        if e.get("landmark"):
            what = f"landmark {e['id']}" if e["id"] is not None else "landmark-like LED group"
            lines.append(f"{what}: {e['leds']} LEDs, code seen {e.get('code_seen')}"
                         + (f", grid residual {e['residual_px']} px" if e.get("residual_px") is not None else "")
                         + (f"; not identified: {e['why']}" if e.get("why") else ""))
            continue
        where = f"at ({e['centroid_px'][0]:.0f}, {e['centroid_px'][1]:.0f}) px, {e['rows']} rows"
        if e["id"] is None:
            lines.append(f"luminaire {where}: no ID: {e['why']}")
            continue
        if e.get("why_not_used"):
            lines.append(f"luminaire {e['id']} {where}: not used: {e['why_not_used']}")
            continue
        got = ", ".join(e.get("points", [])) or "no G'/M'"
        rec = "record complete" if e["record"] else "record incomplete"
        freq = f", {e['freq_hz']:.1f} Hz" if e.get("id_from") == "frequency" else ""
        lines.append(f"luminaire {e['id']} {where}: {rec}{freq}; rim {e.get('rim_points', 0)} points "
                     f"(rms {e.get('rim_rms_px') or 0:.2f} px); points {got}; confidence {e.get('confidence', 0)}")
    return lines


def observations_dict(obs, report: list[dict]) -> dict:  # noqa: ANN001
    """The observations file (docs/positioning.md), each luminaire with the receiver's `confidence` (0..1)."""
    d = obs.to_dict()
    conf = {str(e["id"]): e.get("confidence") for e in report if e["id"] is not None}
    for lum in d["luminaires"]:
        if conf.get(lum["id"]) is not None:
            lum["confidence"] = conf[lum["id"]]
    return d


def decode_images(args: argparse.Namespace) -> int:
    """`arclight decode IMAGE...`: what each luminaire gave; exit 1 when no luminaire was identified."""
    from arclight.commands.provision import check_output, write_json_atomic

    if getattr(args, "per_pose", False):
        return decode_per_pose(args)
    if args.observations_out is not None:
        check_output(args.observations_out)  # before the receiver's work, not after it
    rx, obs, report, _ = receive(args, args.images)
    if args.observations_out is not None:
        write_json_atomic(args.observations_out, observations_dict(obs, report))
    if args.json:
        print(json.dumps({"luminaires": report, "observations": observations_dict(obs, report),
                          "timing_ms": {k: round(v, 2) for k, v in rx.timing_ms.items()},
                          **({"turns": rx.turns} if rx.turns is not None else {})}, indent=1, default=str))
    else:
        for line in _report_lines(report):
            print(line)
        if rx.turns is not None:
            print(turns_line(rx.turns))
    return 0 if obs.luminaires else 1


def decode_per_pose(args: argparse.Namespace) -> int:
    """`arclight decode IMAGE... --per-pose`: the captures grouped by camera pose, what each pose's luminaires
    gave; with --observations-out a folder of pose-NN.json, written whole or not at all (`paths.staged_folder`).
    Exit 1 when a pose identified no luminaire (the summary names it)."""
    from arclight.paths import staged_folder

    out_dir = args.observations_out
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise CliError(f"--observations-out {out_dir}: with --per-pose it names a folder (one pose-NN.json per pose), "
                       "and this is a file; give a folder")
    if out_dir is not None and not out_dir.exists() and not out_dir.parent.is_dir():
        raise CliError(f"cannot write {out_dir}: folder {out_dir.parent} does not exist (create it or choose another)")
    groups = captures_by_pose(args, args.images)
    entries, files, failed = [], {}, []
    for n, group in enumerate(groups, 1):
        entry: dict = {"pose": n, "captures": [str(p) for p in group.paths]}
        try:
            _, obs, report, _, group = receive_pose(args, group)
        except CliError as exc:
            entry["why"], obs, report = str(exc), None, []
        if obs is not None and obs.luminaires:
            files[f"pose-{n:02d}.json"] = observations_dict(obs, report)
            entry.update(luminaires=report, observations=files[f"pose-{n:02d}.json"])
        else:
            failed.append(n)
            entry.setdefault("why", "no luminaire identified in the images")
        entries.append(entry)
        if not args.json:
            print(f"pose {n}: {group.label}")
            for line in _report_lines(report) if "why" not in entry else [f"nothing decoded: {entry['why']}"]:
                print(f"  {line}")
    if out_dir is not None and files:
        try:
            with staged_folder(out_dir) as stage:
                for name, d in files.items():
                    (stage / name).write_text(json.dumps(d, indent=1) + "\n")
        except OSError as exc:
            raise CliError(f"cannot write the observations into {out_dir}: {exc.strerror or exc}") from None
    if args.json:
        print(json.dumps(entries, indent=1, default=str))
    else:
        print(f"{len(groups) - len(failed)} of {len(groups)} poses decoded"
              + (f"; nothing for pose {', '.join(map(str, failed))}" if failed else "")
              + (f"; wrote {len(files)} observations file{'s' if len(files) != 1 else ''} into {out_dir} (audit them "
                 "with --model-error image: the image receiver's)" if out_dir is not None and files else ""))
    return 1 if failed else 0


def locate_images(args: argparse.Namespace) -> int:
    """`arclight locate IMAGE... --map MAP`: the pose from images in one command."""
    from arclight.commands.locate import integrity_params, locate_and_print

    integrity_params(args, images=True)  # a bad --model-error before the receiver's work
    rx, obs, report, lum_map = receive(args, args.files)
    if not args.json:
        for line in _report_lines(report):
            print(line)
    if not obs.luminaires:
        print("no fix: no luminaire identified in the images (see above)")
        return 1
    turns = rx.turns
    if turns is not None and not args.json:
        print(turns_line(turns))
    status = locate_and_print(args, obs, lum_map, images=True,  # with the image receiver's model error
                              extra=None if turns is None else {"turns": turns})
    if status and not args.json:
        groups = captures_by_pose(args, args.files)
        if len(groups) > 1 and _on_the_move(groups):  # a burst taken walking: each capture a pose of its own
            print(f"the captures look like {len(groups)} camera poses with no pause between them, a phone on the "
                  "move: give --walking for a fix per long exposure")
        elif len(groups) > 1:  # a survey walk's captures given as one pose
            print(f"the captures look like {len(groups)} camera poses, starting at "
                  f"{', '.join(g.paths[0].name for g in groups)}: give --per-pose for a fix per pose")
    return status


def _on_the_move(groups: list[PoseGroup]) -> bool:
    """Poses that follow each other with no pause (`PoseParams.max_gap_s`) and mostly of one or two captures:
    a burst taken walking, not a survey's poses (each held for its captures, a walk between)."""
    from arclight.receiver.image.poses import PoseParams

    gaps = [b.every[0].t0_s - a.every[-1].t0_s for a, b in pairwise(groups)]
    return all(0 <= g <= PoseParams().max_gap_s for g in gaps) and np.median([len(g.paths) for g in groups]) <= 2


@dataclass(frozen=True)
class PoseGroup:
    """One camera pose's captures (`receiver.image.poses`): all its images, those the receiver takes (the long
    exposures still with each other, every short one; all where their turns align them: `receive_pose`), and
    whether one is long (a fix needs its rims)."""

    paths: list[Path]
    used: list[Path]
    captures: list
    geometry: bool
    every: list  # the captures of all its paths (`receive_pose` tries them first)

    @property
    def label(self) -> str:
        """The pose's captures in a line: first and last file (a walk's are in time order), the long ones left out."""
        p = self.paths
        span = str(p[0]) if len(p) == 1 else f"{p[0]} .. {p[-1].name}"
        out = [q.name for q in p if q not in self.used]
        return (f"{span} ({len(p)} capture{'s' if len(p) > 1 else ''}"
                + (f"; not still with the other long exposures, left out: {', '.join(out)}" if out else "") + ")")


def captures_by_pose(args: argparse.Namespace, paths: list[Path]) -> list[PoseGroup]:
    """The images grouped by camera pose, in their order (`group_by_pose`, `still_captures`)."""
    from arclight.receiver.image.poses import group_by_pose, has_geometry, still_captures

    caps = load_captures(paths, load_camera_arg(args.camera))
    out = []
    for g in group_by_pose(caps):
        used = still_captures(caps, g)[0]
        out.append(PoseGroup([paths[j] for j in g], [paths[j] for j in used], [caps[j] for j in used],
                             has_geometry(caps, g), [caps[j] for j in g]))
    return out


def receive_pose(args: argparse.Namespace, group: PoseGroup) -> tuple:
    """`receive` of one pose: (receiver, observations, report, map, the group as used). Long exposures not still
    with each other are all taken where a map lets their turns be estimated and those align them (`correct_turns`:
    a hand's tremor moves the lamps by pixels between frames); else only the still ones (`still_captures`)."""
    if group.used != group.paths and getattr(args, "map", None) is not None:
        got = receive(args, group.paths, group.every)
        if got[0].turns is not None:
            return (*got, replace(group, used=group.paths, captures=group.every))
    return (*receive(args, group.used, group.captures), group)


def locate_walking(args: argparse.Namespace) -> int:
    """`arclight locate IMAGE... --map MAP --walking`: a burst taken on the move, a fix per long exposure
    (`positioning.walk`); exit 0 when every long exposure has a consistent fix, 1 when one has not."""
    from arclight.commands.locate import fix_dict, integrity_params, print_fix
    from arclight.positioning.walk import walk_fixes

    params = integrity_params(args, images=True)
    caps = load_captures(args.files, load_camera_arg(args.camera))
    order = sorted(range(len(caps)), key=lambda i: caps[i].t0_s)  # in time: the tracks follow the lamps
    paths, caps = [args.files[i] for i in order], [caps[i] for i in order]
    rx, lum_map = _received(args, paths, caps)
    cam = rx.camera
    views = long_exposure_views(rx, caps)
    if not views:
        raise CliError(f"no luminaire identified in a long exposure of {len(caps)} image{'s' * (len(caps) > 1)}: a "
                       "fix on the move needs long (geometry) exposures among them, with the fringe captures that "
                       "name their lamps")
    samples = accel_samples_of(caps)
    fixes = walk_fixes(cam, views, lum_map, params, args.algorithm, gyro=frozenset(rx.gyro_corrected),
                       accel_samples=samples)
    moving = [w.velocity_mps for w in fixes if w.velocity_mps is not None]
    v = np.mean(moving, axis=0) if moving else None  # the walk's over its long exposures (a gait changes it)
    velocity = None if v is None else [round(float(x), 4) for x in v]
    obs_of = {k: obs for k, _, obs in views}
    if args.json:
        print(json.dumps({"velocity_mps": velocity, "fixes": [
            {"capture": str(paths[w.capture]), "t_s": round(w.t_s, 6),
             "turn_dps": None if w.turn_dps is None else round(w.turn_dps, 2),
             "velocity_mps": None if w.velocity_mps is None else [round(float(x), 4) for x in w.velocity_mps],
             "inertial": w.inertial, "fix": fix_dict(w.fix, obs_of[w.capture], lum_map)} for w in fixes]}, indent=1))
    else:
        print("walking: " + ("no velocity from the fixes (fewer than two, or not a walk's): rims not corrected"
                             if v is None else f"{np.linalg.norm(v[:2]):.2f} m/s, heading "
                             f"{np.degrees(np.arctan2(v[1], v[0])) % 360:.0f} deg (from +x towards +y)"
                             + ("" if v is None or any(w.inertial for w in fixes) else
                                "; taken as steady: " + _steady_reason(samples))))
        for w in fixes:
            print(f"{paths[w.capture]} (t = {w.t_s:.4f} s):")
            if w.inertial:
                print(f"its velocity (from the accelerometer's samples about the walk's): "
                      f"{', '.join(f'{x:+.3f}' for x in w.velocity_mps)} m/s")
            if w.turn_dps is not None:
                print(f"the hand's turn during its readout: {w.turn_dps:.1f} deg/s, estimated from the rims and the "
                      "map (a gyroscope's samples, gyro_samples in each capture's sidecar, would be better)")
            print_fix(args, w.fix, obs_of[w.capture], lum_map)
    failed = sum(not w.fix.ok for w in fixes)
    if not args.json:
        print(f"{len(fixes) - failed} of {len(fixes)} long exposures fixed")
        if failed and v is not None and not any(w.inertial for w in fixes):
            print("a walker's gait changes the velocity from step to step (by 0.1-0.2 m/s), and a steady walk's "
                  "correction leaves that in the rims: the refusals may be the gait's, not the map's; the "
                  "accelerometer's samples (linear_accel_samples in the sidecars) follow it")
    return 1 if failed else 0


def _steady_reason(samples: tuple) -> str:
    """Why `locate --walking` took a walk as steady: no accelerometer samples, or none it could integrate."""
    from arclight.positioning.walk import MAX_ACCEL_GAP_S

    if not samples:
        return ("without accelerometer samples (linear_accel_samples in the sidecars) a walker's gait is not "
                "followed")
    return (f"the accelerometer's samples leave a gap of more than {1e3 * MAX_ACCEL_GAP_S:g} ms or do not span the "
            "long exposures (each capture's should cover its frame), so a walker's gait is not followed")


NO_GEOMETRY = "no long (geometry) exposure among its captures: a fix needs the rims of one (retake the pose)"


def locate_per_pose(args: argparse.Namespace) -> int:
    """`arclight locate IMAGE... --map MAP --per-pose`: the captures grouped by camera pose, one fix per pose;
    exit 0 when every pose has a fix, 1 when one has not (the summary names them)."""
    from arclight.commands.locate import fix_dict, integrity_params, print_fix
    from arclight.positioning import locate_checked

    params = integrity_params(args, images=True)  # a bad --model-error before the receiver's work
    out, failed = [], []
    groups = captures_by_pose(args, args.files)
    for n, group in enumerate(groups, 1):
        entry: dict = {"pose": n, "captures": [str(p) for p in group.paths]}
        fix = why = None
        try:
            if not group.geometry:
                raise CliError(NO_GEOMETRY)
            rx, obs, report, lum_map, group = receive_pose(args, group)
        except CliError as exc:
            why = str(exc)
        entry["left_out"] = [str(p) for p in group.paths if p not in group.used]
        if not args.json:
            print(f"pose {n}: {group.label}")
        if why is None:
            if rx.turns is not None:
                entry["turns"] = rx.turns
            if not args.json:
                for line in _report_lines(report) + ([turns_line(rx.turns)] if rx.turns is not None else []):
                    print(f"  {line}")
            if obs.luminaires:
                fix = locate_checked(args.algorithm, obs, lum_map, params)
                entry["fix"] = fix_dict(fix, obs, lum_map)
            else:
                why = "no luminaire identified in the images"
        if why is not None:
            entry["no_fix"] = why
        if fix is not None and not args.json:
            print_fix(args, fix, obs, lum_map)
        elif why is not None and not args.json:
            print(f"no fix: {why}")
        if fix is None or not fix.ok:
            failed.append(n)
        out.append(entry)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{len(groups) - len(failed)} of {len(groups)} poses fixed"
              + (f"; no fix for pose {', '.join(map(str, failed))}" if failed else ""))
    return 1 if failed else 0


def overlay(image: np.ndarray, obs, report: list[dict], path: Path) -> None:  # noqa: ANN001
    """A PNG of the capture with the decoded rims, IDs, G' and M' drawn on it."""
    img = image if image.ndim == 3 else cv2.cvtColor(np.clip(image, 0, 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    for lo in obs.luminaires:
        c = np.asarray(lo.contour_px)
        if len(c):
            cv2.polylines(img, [np.round(c[np.argsort(np.arctan2(*(c - c.mean(0)).T[::-1]))]).astype(np.int32)],
                          True, (0, 255, 0), 1)
        for name, colour in (("G", (0, 0, 255)), ("M", (255, 0, 0))):
            if name in lo.points_px:
                u, v = np.round(lo.points_px[name]).astype(int)
                cv2.drawMarker(img, (int(u), int(v)), colour, cv2.MARKER_CROSS, 12, 2)
        if len(c):
            u, v = np.round(c.min(axis=0)).astype(int)
            cv2.putText(img, str(lo.id), (int(u), max(int(v) - 6, 12)), cv2.FONT_HERSHEY_SIMPLEX, 1.0,
                        (0, 255, 255), 2)
    if not cv2.imwrite(str(path), img):
        raise CliError(f"cannot write {path}")
