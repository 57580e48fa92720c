"""`arclight render`: rolling-shutter captures of a site from a camera pose, with ground-truth sidecars."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arclight.cli import CliError, finite_float, non_negative_float, non_negative_int, refuse_special_file
from arclight.commands.captures import add_camera_argument, load_camera_arg

if TYPE_CHECKING:
    from arclight.capture.session import CapturePlan


def _floats(text: str, n: int, what: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if v.size != n or not np.all(np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{what}: expected {n} comma-separated finite numbers, got {text!r}")
    return v


PAIRS = 4  # dual-exposure pairs a pose by default


def register(parser: argparse.ArgumentParser) -> None:
    """Options of `arclight render`."""
    parser.add_argument("--site", default="s2",
                        help="s2: the V-PA prototype's 12 luminaires (firmware light); s5: six frequency beacons; "
                        "or a site layout (.toml, .json, .csv: docs/site-layout.md), each luminaire's light as its "
                        "settings give it (default s2)")
    add_camera_argument(parser, default=None)
    parser.add_argument("--plan", type=Path, default=None, metavar="PLAN.json",
                        help="render every pose of a survey plan (`arclight plan-survey --out`) instead of --pose, "
                        "each into OUT/pose-K (K as the plan numbers them), for `arclight audit --map MAP OUT/pose-*`")
    parser.add_argument("--pose", type=lambda s: _floats(s, 3, "--pose"), default=None,
                        help="camera centre x,y,z in m (default: S2's test point 0.90,0.90,1.27)")
    parser.add_argument("--tilt", type=finite_float, default=0.0, help="tilt about world y in degrees (S2: 0, 15, 30)")
    parser.add_argument("--yaw", type=finite_float, default=0.0, help="rotation about the optical axis in degrees")
    parser.add_argument("--pairs", type=int, default=None,
                        help=f"dual-exposure pairs (long + short), default {PAIRS} (with --plan: the plan's, when it "
                        "gives the captures a pose)")
    parser.add_argument("--singles", type=int, default=None,
                        help="extra fringe-only captures, default 0 (with --plan: each pose's from the plan, when it "
                        "gives them: `plan-survey --schedule`)")
    parser.add_argument("--dim", type=int, default=None,
                        help="dimming level of the site's luminaires (1..100; default 50, a layout's own)")
    parser.add_argument("--jpeg", type=int, default=None, metavar="QUALITY", help="write JPEG at this quality")
    parser.add_argument("--raw", action="store_true",
                        help="write the raw Bayer mosaic (PNG; the camera's sensor must name its bayer pattern)")
    parser.add_argument("--occluder", type=lambda s: _floats(s, 4, "--occluder"), default=None,
                        metavar="X0,Y0,X1,Y1", help="a dark rectangle (px) in front of the luminaires")
    parser.add_argument("--turn", type=non_negative_float, default=0.0, metavar="DEG_PER_S",
                        help="a hand-held phone: each capture turns at this rate about a random axis during its "
                        "readout (tremor: a few deg/s; framing a shot: 10-30); the sidecar gets its gyroscope's "
                        "reading and samples (gyro_radps, gyro_samples) for the receiver's rolling-shutter correction")
    parser.add_argument("--walk", type=non_negative_float, default=0.0, metavar="M_PER_S",
                        help="the phone walks at this speed along a random horizontal heading, during each "
                        "readout and between captures, passing the pose at the middle capture (walking: 1-1.5), "
                        "with a walker's gait (bobbing 1 cm and surging a tenth of the speed at 1.9 steps a "
                        "second); the sidecar gets its accelerometer's samples (linear_accel_samples)")
    parser.add_argument("--no-gyro", action="store_true",
                        help="with --turn, write no gyroscope reading (as an app that logs none)")
    parser.add_argument("--no-accel", action="store_true",
                        help="with --walk, write no accelerometer samples (as an app that logs none)")
    parser.add_argument("--seed", type=non_negative_int, default=1, help="noise and capture times")
    parser.add_argument("--out", type=Path, required=True, help="folder for the images and sidecars (created)")


def build_scene(site: str, dim: int | None, occluder: np.ndarray | None, rng: np.random.Generator):  # noqa: ANN201
    """The site's Scene (luminaires with their light) and its map: firmware light (reference) or frequency beacons;
    a layout file's luminaires with their own settings (`dim` None: each its own dimming)."""
    from arclight.capture.render import Scene, SceneLuminaire
    from arclight.capture.shape import plain_disc
    from arclight.light.waveform import square_wave
    from arclight.studies.sites import map_from_settings, s2_settings, s5_map

    occ = None if occluder is None else np.array([[occluder[0], occluder[1]], [occluder[2], occluder[1]],
                                                   [occluder[2], occluder[3]], [occluder[0], occluder[3]]])
    if site == "s5":
        lum_map = s5_map()
        lums = tuple(SceneLuminaire(g, square_wave(g.freq_hz), plain_disc(), 1.2e8, rng.uniform(0, 1))
                     for g in lum_map.luminaires.values())
        return Scene(lums, ambient_e_per_s=2.0e6, occluder_px=occ), lum_map
    settings = s2_settings(50 if dim is None else dim) if site == "s2" else _layout_settings(site, dim)
    lum_map = map_from_settings(settings)
    return Scene.of_settings(settings, lum_map, rng, occ), lum_map


def _layout_settings(path: str, dim: int | None) -> list:
    """A layout file's luminaires as their controllers hold them (`dim` over each one's when given)."""
    from dataclasses import replace

    from arclight.commands.provision import checked_layout

    settings = [p.settings for p in checked_layout(Path(path), "--site ", "").luminaires]
    return settings if dim is None else [replace(s, dim=dim) for s in settings]


def pose_from_args(pose: np.ndarray | None, tilt_deg: float, yaw_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """R_c_w looking straight up, tilted about world y, turned about the optical axis; and t_c_w."""
    from arclight.geometry.rotations import rot_y, rot_z

    R = rot_y(np.deg2rad(tilt_deg)) @ rot_z(np.deg2rad(yaw_deg))
    return R, (np.array([0.90, 0.90, 1.27]) if pose is None else pose)


def _site(spec: str) -> str:
    """--site: s2, s5, or a layout file that exists (a CliError otherwise)."""
    if spec in ("s2", "s5") and not Path(spec).exists():
        return spec
    refuse_special_file(Path(spec), "a layout file")
    if not Path(spec).is_file():
        what = "is a folder" if Path(spec).is_dir() else "not found"
        raise CliError(f"--site {spec}: {what}; give s2, s5 or a site layout file (docs/site-layout.md)")
    return spec


def _poses(args: argparse.Namespace) -> list[tuple[str | None, np.ndarray, np.ndarray, tuple[str, ...],
                                                    CapturePlan]]:
    """(subfolder, R_c_w, t_c_w, the luminaires planned in view, its captures) per pose: --pose's one (into --out
    itself), or every pose of --plan (pose-K, as plan-survey numbers them), each with the captures the plan gives
    it (`plan-survey --schedule`) unless --pairs or --singles say otherwise."""
    from arclight.positioning.survey_plan import PlanFileError, load_plan_poses
    from arclight.receiver.naming import MAX_CAPTURES

    pairs = PAIRS if args.pairs is None else args.pairs
    if args.plan is None:
        return [(None, *pose_from_args(args.pose, args.tilt, args.yaw), (), _captures(args, pairs, args.singles))]
    if args.pose is not None or args.tilt or args.yaw:
        raise CliError("--plan gives every pose: drop --pose, --tilt and --yaw")
    try:
        plan = load_plan_poses(args.plan)
    except PlanFileError as exc:
        raise CliError(f"--plan {args.plan}: {exc} (`arclight plan-survey --out` writes plans)") from None
    planned = plan.pairs is not None and args.pairs is None and args.singles is None
    counts = plan.fringe_captures if planned else [None] * len(plan.poses)
    pairs = plan.pairs if planned else pairs
    width = len(str(len(plan.poses) - 1))
    return [(f"pose-{k:0{width}d}", q.R_c_w, q.t_c_w, q.ids,
             _captures(args, pairs, max(0, (n or MAX_CAPTURES) - pairs) if planned else args.singles))
            for k, (q, n) in enumerate(zip(plan.poses, counts, strict=True))]


def _captures(args: argparse.Namespace, pairs: int, singles: int | None) -> CapturePlan:
    """A pose's captures: `pairs` dual-exposure pairs and `singles` fringe captures more (None: 0)."""
    from arclight.capture.session import CapturePlan

    singles = 0 if singles is None else singles
    if pairs < 0 or singles < 0 or pairs + singles == 0:
        raise CliError("--pairs and --singles must be >= 0 and give at least one capture")
    return CapturePlan(pairs=pairs, singles=singles, fringe_exposure_s=10e-6, fringe_iso=1.0, raw=args.raw)


WALK_BETWEEN_POSES_S = 3.0  # --plan: a surveyor's walk from one pose to the next (the captures keep one clock)
MAX_TURN_DPS = 360.0  # a phone swung round once a second: beyond it the rows see a blur, not lamps
MAX_WALK_MPS = 5.0  # running


def _hand(args: argparse.Namespace):  # noqa: ANN202 - capture.session.Hand | None (imported lazily)
    """The hand's motion the options ask for; None for a phone on a tripod."""
    from arclight.capture.session import Hand

    if args.turn > MAX_TURN_DPS:
        raise CliError(f"--turn {args.turn:g}: at most {MAX_TURN_DPS:g} deg/s (a phone swung round once a second)")
    if args.walk > MAX_WALK_MPS:
        raise CliError(f"--walk {args.walk:g}: at most {MAX_WALK_MPS:g} m/s")
    if args.no_gyro and not args.turn:
        raise CliError("--no-gyro: give --turn too (a phone that does not turn has no gyroscope reading to leave out)")
    if args.no_accel and not args.walk:
        raise CliError("--no-accel: give --walk too (a phone that does not walk has no accelerometer samples to leave "
                       "out)")
    return Hand(args.turn, args.walk) if args.turn or args.walk else None


def run(args: argparse.Namespace) -> int:
    """Render the captures and write them; prints one line per capture (per pose with --plan). The captures and
    sidecars are written into a temporary folder and moved into --out (`paths.staged_folder`): a failure half-way
    (a full disk, Ctrl-C) leaves no --out at all when it was new (never a folder of half the captures), and in an
    existing one every file either old or new, never partial."""
    from dataclasses import replace

    from arclight.capture.session import capture_session, write_session
    from arclight.paths import staged_folder

    if args.dim is not None and not 1 <= args.dim <= 100:
        raise CliError(f"--dim {args.dim}: the dimming level is 1..100 %")
    if args.jpeg is not None and not 1 <= args.jpeg <= 100:
        raise CliError(f"--jpeg {args.jpeg}: JPEG quality is 1..100")
    if args.out.exists() and not args.out.is_dir():
        raise CliError(f"--out {args.out}: is a file, not a folder; give a folder for the captures (it is created)")
    site = _site(args.site)
    poses = _poses(args)
    cam = load_camera_arg(args.camera or (site if site in ("s2", "s5") else "s2"))
    if args.raw and args.jpeg is not None:
        raise CliError("--raw writes the Bayer mosaic as PNG: drop --jpeg")
    if args.raw and cam.sensor.bayer == "none":
        raise CliError(f"--raw: camera {cam.name} has no Bayer pattern; give one whose sensor names it "
                       "(e.g. --camera s5, or `bayer: RGGB` in a camera file)")
    hand = _hand(args)
    rng = np.random.default_rng(args.seed)
    scene, lum_map = build_scene(site, args.dim, args.occluder, rng)
    unknown = sorted({i for *_, ids, _ in poses for i in ids} - set(lum_map.luminaires))
    if unknown:
        raise CliError(f"--plan {args.plan}: luminaires {', '.join(unknown)} are not in site {args.site}; "
                       "render the site the plan was made for (its layout as --site)")
    lines = []
    try:
        with staged_folder(args.out) as stage:
            clock = None  # the first pose starts at a random time; each later one a walk after the last capture
            for sub, R, t, planned, plan in poses:
                if site == "s5":  # frequency beacons: fringes at the camera's own exposure
                    plan = replace(plan, fringe_exposure_s=cam.shutter.exposure_s)
                caps = capture_session(cam, scene, R, t, plan, rng, t_start_s=clock, hand=hand)
                clock = caps[-1].exposure.t0_s + WALK_BETWEEN_POSES_S
                if args.no_gyro:
                    caps = [replace(c, gyro_radps=None, gyro_samples=None) for c in caps]
                if args.no_accel:
                    caps = [replace(c, linear_accel_samples=None) for c in caps]
                names = [p.name for p in write_session(stage / sub if sub else stage, cam, caps, R, t, args.jpeg)]
                lines += _lines(args.out, sub, names, caps, planned)
    except OSError as exc:
        raise CliError(f"cannot write into {args.out}: {exc.strerror or exc}") from None
    print("\n".join(lines))
    return 0


def _lines(out: Path, sub: str | None, names: list[str], caps: list, planned: tuple[str, ...]) -> list[str]:
    """What was written: a line per capture, or with a plan a line per pose (and the planned luminaires the
    renderer did not see whole)."""
    seen = [[d["id"] for d in c.truth if d["in_view"]] for c in caps]
    if sub is None:
        return [f"{out / n}  exposure {c.exposure.exposure_s * 1e3:.3f} ms  luminaires in view: "
                f"{', '.join(s) or 'none'}" for n, c, s in zip(names, caps, seen, strict=True)]
    missing = [i for i in planned if i not in seen[0]]
    return [f"{out / sub}: {len(names)} captures, luminaires in view: {', '.join(seen[0]) or 'none'}"
            + (f" (planned but not in view: {', '.join(missing)})" if missing else "")]
