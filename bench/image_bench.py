"""Image-level benchmarks (issue 7): S2 end to end from rendered images, S1 rendered at 640 x 480, S5
frequency-beacon photos (JPEG), decode time per capture, and `arclight demo` over seeds.

    python bench/image_bench.py [--s2-fixes 1] [--s1-samples 200] [--s5-photos 30] [--demo-seeds 20]
    python bench/image_bench.py --only strips   # G' and M' against lamp size and obliquity (S1-image)
    python bench/image_bench.py --only hand     # S2 held by a trembling hand, and walked (30 min)

Writes bench/results/image.json. Nothing but the images, the camera and the map reach the receiver; IDs
come from the fringes. Timings on one core (OpenCV and BLAS single-threaded).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from multiprocessing import Pool
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from arclight.camera import preset  # noqa: E402
from arclight.capture.render import Exposure, Scene, SceneLuminaire, render  # noqa: E402
from arclight.capture.session import (  # noqa: E402
    CapturePlan,
    Hand,
    as_captures,
    capture_session,
    encode_image,
    receive,
    tiling_interval_for,
)
from arclight.commands.render import build_scene, pose_from_args  # noqa: E402
from arclight.light.waveform import transmission_waveform  # noqa: E402
from arclight.positioning import locate  # noqa: E402
from arclight.protocol.schedule import LONG_BURST_MIN  # noqa: E402
from arclight.receiver.codebook import Codebook  # noqa: E402
from arclight.receiver.image.load import LoadedImage, load_image  # noqa: E402
from arclight.receiver.image.pipeline import (  # noqa: E402
    Capture,
    ImageReceiver,
    ReceiverParams,
    identify_frequencies,
)
from arclight.studies.sites import S2_SCHEDULE, grid_site, map_from_settings  # noqa: E402

cv2.setNumThreads(1)
OUT = Path(__file__).resolve().parent / "results" / "image.json"
S2_POINTS = [(x, y) for x in (0.45, 0.90, 1.35, 1.80) for y in (0.30, 0.90, 1.50, 2.10)]
S2_CASES = {0: 1.27, 15: 1.30, 30: 1.33}


def _summary(errors_cm: list[float], fails: int) -> dict:
    e = np.array(errors_cm)
    n = len(e) + fails
    if not len(e):
        return {"fixes": 0, "failures": fails}
    return {"fixes": int(len(e)), "failures": int(fails), "failure_share": round(fails / n, 4),
            "mean_cm": round(float(e.mean()), 3), "p50_cm": round(float(np.percentile(e, 50)), 3),
            "p90_cm": round(float(np.percentile(e, 90)), 3), "p95_cm": round(float(np.percentile(e, 95)), 3),
            "max_cm": round(float(e.max()), 3), "share_under_10cm": round(float((e < 10).mean()), 4)}


def s2_fix(job: tuple[int, int, int]) -> dict:
    """One S2 fix: 4 dual-exposure pairs + 8 fringe captures at a test point, map given, IDs from fringes."""
    tilt, k, rep = job
    cam = preset("s2")
    rng = np.random.default_rng([2, tilt, k, rep])
    scene, lum_map = build_scene("s2", 50, None, rng)
    x, y = S2_POINTS[k]
    R, t = pose_from_args(np.array([x, y, S2_CASES[tilt]]), tilt, 0.0)
    t0 = time.perf_counter()
    caps = capture_session(cam, scene, R, t, CapturePlan(pairs=4, singles=8), rng)
    t1 = time.perf_counter()
    rx = receive(cam, caps, ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE)))  # the site's schedule
    obs, report = rx.observations()
    fix = locate("ml", obs, lum_map)
    t2 = time.perf_counter()
    in_view = sum(d["whole"] for d in caps[0].truth)
    wrong = [lo.id for lo in obs.luminaires if _nearest_in_view(caps[0].truth, lo.points_px.get(
        "G", lo.contour_px.mean(0))) != lo.id]
    return {"tilt": tilt, "point": k, "ok": bool(fix.ok), "reason": fix.reason,
            "error_cm": float(np.linalg.norm(fix.t_c_w - t) * 100) if fix.ok else None,
            "identified": len(obs.luminaires), "in_view": int(in_view), "wrong_ids": wrong,
            "render_s": t1 - t0, "receive_locate_s": t2 - t1, "captures": len(caps)}


def _nearest_in_view(truth: list[dict], uv: np.ndarray) -> str | None:
    """The luminaire in view whose image box is nearest a decoded point (0 inside it): a luminaire cut by the
    image edge has its decoded outline's mean far from its true G', but inside its box."""
    def gap(d: dict) -> float:
        x0, y0, x1, y1 = d["box_px"]
        return float(np.hypot(max(x0 - uv[0], 0, uv[0] - x1), max(y0 - uv[1], 0, uv[1] - y1)))

    seen = [d for d in truth if d["in_view"]]
    return str(min(seen, key=gap)["id"]) if seen else None


def bench_s2(fixes_per_point: int, workers: int) -> dict:
    jobs = [(tilt, k, rep) for tilt in S2_CASES for k in range(len(S2_POINTS)) for rep in range(fixes_per_point)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(s2_fix, jobs), total=len(jobs), desc="S2 images"))
    out = {"fixes_per_point": fixes_per_point, "captures_per_fix": rows[0]["captures"],
           "paper_hardware_mean_cm": {"0": 3.37, "15": 3.36, "30": 3.47}, "cases": {}}
    for tilt in S2_CASES:
        r = [x for x in rows if x["tilt"] == tilt]
        s = _summary([x["error_cm"] for x in r if x["ok"]], sum(not x["ok"] for x in r))
        s["identified_mean"] = round(float(np.mean([x["identified"] for x in r])), 2)
        s["in_view_mean"] = round(float(np.mean([x["in_view"] for x in r])), 2)
        s["wrong_ids"] = int(sum(len(x["wrong_ids"]) for x in r))
        s["reasons"] = sorted({x["reason"] for x in r if not x["ok"]})
        out["cases"][str(tilt)] = s
    out["render_s_per_capture"] = round(float(np.mean([x["render_s"] / x["captures"] for x in rows])), 4)
    out["receive_locate_s_per_fix"] = round(float(np.mean([x["receive_locate_s"] for x in rows])), 4)
    return out


HAND_RATES_DPS = (0.0, 1.0, 3.0, 10.0)  # a hand's rms turn rate: still, steady, tremor, a hand framing the shot
# the turns ignored; the gyroscope's samples over the readout; its one reading held; estimated from rims and map;
# estimated from the long exposures still with each other only (`still_captures`: what a pose took before
# `commands.imaging.receive_pose` aligned them all)
HAND_MODES = ("as received", "gyroscope samples", "gyroscope, one reading", "estimated",
              "estimated, still long exposures only")
# a walk's burst (a walker's gait, `capture.session.Gait`): a fix per long exposure (`locate --walking`,
# `positioning.walk`), each against its own position, with or without the gyroscope's and the accelerometer's samples
WALK_MODES = ("a fix per long exposure, gyroscope and accelerometer", "a fix per long exposure, gyroscope only",
              "a fix per long exposure, accelerometer only", "a fix per long exposure, neither")
WALK_SPEEDS_MPS = (0.5, 1.0, 1.5)  # a stroll, a walk, a brisk walk


def hand_fix(job: tuple[float, int, int, float]) -> list[dict]:
    """One hand-held S2 fix at a test point (level), 4 pairs + 8 fringe captures, each way of HAND_MODES: as
    received (no correction, gyroscope ignored), with the gyroscope's samples, with its one reading a capture,
    and with the turns estimated (none read) from all the captures or from the still long exposures only."""
    from dataclasses import replace

    from arclight.commands.imaging import correct_turns
    from arclight.positioning import locate_checked
    from arclight.positioning.integrity import IMAGE_PARAMS
    from arclight.receiver.image.poses import PoseParams, group_by_pose, still_captures

    rate, k, rep, speed = job
    cam = preset("s2")
    rng = np.random.default_rng([11, int(rate * 10), k, rep, int(speed * 10)])
    scene, lum_map = build_scene("s2", 50, None, rng)
    x, y = S2_POINTS[k]
    R, t = pose_from_args(np.array([x, y, S2_CASES[0]]), 0, 0.0)
    hand = Hand(rate, speed) if rate or speed else None
    t0 = time.perf_counter()
    rendered = capture_session(cam, scene, R, t, CapturePlan(pairs=4, singles=8), rng, hand=hand)
    render_s = time.perf_counter() - t0
    truth = {k: float(np.degrees(np.linalg.norm(r.motion.omega_radps))) for k, r in enumerate(rendered)}
    burst = as_captures(cam, rendered)  # how `group_by_pose` splits the burst, allowing for a hand's turn or not
    poses = (len(group_by_pose(burst)), len(group_by_pose(burst, PoseParams(max_turn_radps=0.0))))
    rows = []
    for mode in HAND_MODES:
        caps = burst  # each mode replaces captures (frozen), never changes them
        if mode == "gyroscope, one reading":
            caps = [replace(c, gyro_samples=None) for c in caps]
        elif mode != "gyroscope samples":
            caps = [replace(c, gyro_radps=None, gyro_samples=None) for c in caps]
        index = list(range(len(caps)))  # each capture's in the session (the truth's)
        if mode == "estimated, still long exposures only":
            index = still_captures(caps, index)[0]
            caps = [caps[j] for j in index]
        t1 = time.perf_counter()
        rx = ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE))
        for c in caps:
            rx.add(c)
        obs, report = rx.observations()
        if mode != "as received":
            rx, obs, report = correct_turns(rx, caps, obs, report, lum_map, IMAGE_PARAMS)
        fix = locate_checked("ml", obs, lum_map, IMAGE_PARAMS)
        err = float(np.linalg.norm(fix.t_c_w - t) * 100) if fix.ok else None
        integ = fix.integrity
        rate_err = ([abs(v - truth[index[int(q)]]) for q, v in rx.turns["rates_dps"].items()]
                    if rx.turns is not None else [])
        rows.append({"rate_dps": rate, "speed_mps": speed, "mode": mode, "point": k, "ok": bool(fix.ok),
                     "status": integ.status if integ else "no fix", "error_cm": err,
                     "hpl_cm": float(integ.hpl_m * 100) if integ and fix.ok else None,
                     "corrected": rx.turns is not None, "rate_errors_dps": rate_err,
                     "render_s": render_s, "receive_s": time.perf_counter() - t1, "poses": poses})
    if speed:
        rows += _walk_rows(cam, burst, rendered, lum_map, (rate, speed, k, render_s, poses))
    return rows


def _walk_rows(cam, burst: list, rendered: list, lum_map, job: tuple) -> list[dict]:  # noqa: ANN001
    """A walk's burst fixed per long exposure (WALK_MODES), each fix's error against its capture's position."""
    from dataclasses import replace

    from arclight.commands.imaging import accel_samples_of, long_exposure_views
    from arclight.positioning.integrity import IMAGE_PARAMS
    from arclight.positioning.walk import walk_fixes

    rate, speed, k, render_s, poses = job
    rows = []
    for mode in WALK_MODES:
        gyro = "gyroscope and" in mode or "gyroscope only" in mode
        caps = burst if gyro else [replace(c, gyro_radps=None, gyro_samples=None) for c in burst]
        samples = accel_samples_of(caps) if "accelerometer" in mode else ()
        t1 = time.perf_counter()
        rx = ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE))
        for c in caps:
            rx.add(c)
        fixes = walk_fixes(cam, long_exposure_views(rx, caps), lum_map, IMAGE_PARAMS,
                           gyro=frozenset(rx.gyro_corrected), accel_samples=samples)
        receive_s = (time.perf_counter() - t1) / max(len(fixes), 1)
        for w in fixes:
            fix, integ = w.fix, w.fix.integrity
            rows.append({"rate_dps": rate, "speed_mps": speed, "mode": mode, "point": k, "ok": bool(fix.ok),
                         "status": integ.status if integ else "no fix",
                         "error_cm": float(np.linalg.norm(fix.t_c_w - rendered[w.capture].t_c_w) * 100)
                         if fix.ok else None,
                         "hpl_cm": float(integ.hpl_m * 100) if integ and fix.ok else None,
                         "corrected": w.velocity_mps is not None, "rate_errors_dps": [],
                         "velocity_error_mps": None if w.velocity_mps is None else float(np.linalg.norm(
                             w.velocity_mps - np.array(rendered[w.capture].motion.velocity_mps))),
                         "render_s": render_s, "receive_s": receive_s, "poses": poses})
    return rows


def bench_hand(fixes_per_point: int, workers: int) -> dict:
    """S2's 16 level test points held by a trembling hand (`capture.session.Hand`) at each rate, and walking at
    each of WALK_SPEEDS_MPS with a 3 deg/s tremor and a walker's gait: fixes available, errors, protection
    levels, the estimated turn rates' errors, each walking exposure's velocity error."""
    jobs = [(rate, k, rep, 0.0) for rate in HAND_RATES_DPS for k in range(len(S2_POINTS))
            for rep in range(fixes_per_point)]
    jobs += [(3.0, k, rep, speed) for speed in WALK_SPEEDS_MPS for k in range(len(S2_POINTS))
             for rep in range(fixes_per_point)]
    with Pool(workers) as pool:
        rows = [r for rs in tqdm(pool.imap(hand_fix, jobs), total=len(jobs), desc="hand-held S2") for r in rs]
    out: dict = {"fixes_per_point": fixes_per_point, "captures_per_fix": 16, "cases": {}, "grouping": {}}
    for rate, speed in sorted({(r["rate_dps"], r["speed_mps"]) for r in rows}):
        case = {}
        for mode in HAND_MODES + (WALK_MODES if speed else ()):
            r = [x for x in rows if x["rate_dps"] == rate and x["speed_mps"] == speed and x["mode"] == mode]
            errs = [x["error_cm"] for x in r if x["ok"]]
            s = _summary(errs, sum(not x["ok"] for x in r))
            s["statuses"] = {st: sum(x["status"] == st for x in r) for st in sorted({x["status"] for x in r})}
            s["pl_exceeded"] = sum(1 for x in r if x["ok"] and x["hpl_cm"] is not None and x["error_cm"] > x["hpl_cm"])
            s["corrected"] = sum(x["corrected"] for x in r)
            re = [e for x in r for e in x["rate_errors_dps"]]
            if re:
                s["rate_error_dps_p50"] = round(float(np.median(re)), 3)
                s["rate_error_dps_p95"] = round(float(np.percentile(re, 95)), 3)
            ve = [x["velocity_error_mps"] for x in r if x.get("velocity_error_mps") is not None]
            if ve:
                s["velocity_error_mps_p50"] = round(float(np.median(ve)), 4)
                s["velocity_error_mps_p95"] = round(float(np.percentile(ve, 95)), 4)
            s["receive_s_mean"] = round(float(np.mean([x["receive_s"] for x in r])), 2)
            case[mode] = s
        name = f"{rate:g} deg/s" + (f", walking {speed:g} m/s" if speed else "")
        out["cases"][name] = case
        bursts = [x["poses"] for x in rows if x["rate_dps"] == rate and x["speed_mps"] == speed
                  and x["mode"] == HAND_MODES[0]]
        out["grouping"][name] = {"bursts": len(bursts), "split": sum(p[0] > 1 for p in bursts),
                                 "split_without_turn_allowance": sum(p[1] > 1 for p in bursts),
                                 "poses_max": max(p[0] for p in bursts),
                                 "poses_max_without_turn_allowance": max(p[1] for p in bursts)}
    out["render_s_per_fix_mean"] = round(float(np.mean([x["render_s"] for x in rows if x["mode"] == HAND_MODES[0]])),
                                         1)
    return out


ROW_TIME_RATIOS = (0.7, 0.85, 1.0, 1.2, 1.35, 1.5)  # a phone's true row time over the calibration's 10 us
ROW_TIME_HEIGHTS = (0.9, 1.3)  # camera heights under S2's 2.84 m ceiling: its luminaires span ~100 and ~140 rows


def row_time_case(job: tuple[float, float, int]) -> dict:
    """S2 rendered by a camera whose rows take `ratio` x the s2 calibration's, from (0.9, 0.9, height) level,
    2 dual-exposure pairs and 4 fringe captures; `receiver.row_time` measures it with the calibration's camera,
    and the image receiver names luminaires with that camera and with the measured one."""
    from arclight.receiver.row_time import measure_row_time

    ratio, height, seed = job
    nominal = preset("s2")
    true_row_s = ratio * nominal.shutter.row_time_s
    rng = np.random.default_rng([seed, int(100 * ratio), int(100 * height)])
    scene, _ = build_scene("s2", None, None, rng)
    R, t = pose_from_args(np.array([0.9, 0.9, height]), 0.0, 0.0)
    shots = capture_session(nominal.with_row_time(true_row_s), scene, R, t, CapturePlan(pairs=2, singles=4), rng)

    def named(cam) -> int:  # noqa: ANN001 - CameraModel
        return len(receive(cam, shots).observations()[0].luminaires)

    t0 = time.perf_counter()
    est = measure_row_time(as_captures(nominal, shots), 50_000.0)
    measure_s = time.perf_counter() - t0
    out = {"ratio": ratio, "height_m": height, "true_row_time_s": true_row_s, "named_nominal": named(nominal),
           "measure_s": measure_s, "measured_row_time_s": None, "rel_error": None, "decoded": 0, "tried": 0,
           "named_measured": None}
    if est is not None:
        out.update(measured_row_time_s=est.row_time_s, rel_error=est.row_time_s / true_row_s - 1,
                   spread_s=est.spread_s, decoded=est.decoded, tried=est.tried,
                   named_measured=named(nominal.with_row_time(est.row_time_s)))
    return out


def bench_row_time(seeds: int, workers: int) -> dict:
    """`arclight row-time`'s measurement over true row times 0.7-1.5 x the calibration's and two heights."""
    jobs = [(r, h, k) for r in ROW_TIME_RATIOS for h in ROW_TIME_HEIGHTS for k in range(seeds)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(row_time_case, jobs), total=len(jobs), desc="row time"))
    err = [abs(r["rel_error"]) for r in rows if r["rel_error"] is not None]
    return {"seeds": seeds, "ratios": list(ROW_TIME_RATIOS), "heights_m": list(ROW_TIME_HEIGHTS), "cases": rows,
            "measured": len(err), "of": len(rows), "abs_rel_error_max": max(err) if err else None,
            "abs_rel_error_median": float(np.median(err)) if err else None}


def s1_image_sample(i: int) -> dict:
    """One S1 pose rendered at 640 x 480 and decoded (`studies.integrity.s1_image_sample`: firmware light, 10 us
    rows, 3 pairs + 9 fringe captures); IDs from the fringes where they carry one, else the true luminaire's."""
    from arclight.studies.integrity import s1_image_sample as render_and_decode
    from arclight.studies.scenes import s1_sample

    truth = s1_sample(11, i)
    sample, faults, from_fringes = render_and_decode(11, i)
    fix = locate("ml", sample.obs, sample.lum_map)
    fix_obs = locate("ml", truth.obs, truth.lum_map)
    return {"ok": bool(fix.ok), "reason": fix.reason, "identified": len(sample.obs.luminaires),
            "ids_from_fringes": from_fringes, "decode_faults": len(faults), "fault_kinds": sorted(faults.values()),
            "error_cm": float(np.linalg.norm(fix.t_c_w - truth.t_c_w) * 100) if fix.ok else None,
            "obs_level_error_cm": float(np.linalg.norm(fix_obs.t_c_w - truth.t_c_w) * 100) if fix_obs.ok else None}


def bench_s1(samples: int, workers: int) -> dict:
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(s1_image_sample, range(samples)), total=samples, desc="S1 images"))
    img = _summary([r["error_cm"] for r in rows if r["ok"]], sum(not r["ok"] for r in rows))
    img["reasons"] = sorted({r["reason"] for r in rows if not r["ok"]})
    img["luminaires_identified"] = int(sum(r["identified"] for r in rows))
    img["ids_from_fringes"] = int(sum(r["ids_from_fringes"] for r in rows))
    img["poses_with_decode_faults"] = int(sum(r["decode_faults"] > 0 for r in rows))
    img["decode_faults"] = [f"pose {i}: {k}" for i, r in enumerate(rows) for k in r["fault_kinds"]]
    img["wrong_ids_from_fringes"] = sum("the fringes gave ID" in f for f in img["decode_faults"])
    img["note"] = ("S1's luminaires on SPEC 3.4 long bursts span 25-100 rows at 640 x 480 (a beacon needs 120): IDs "
                   "from the fringes folded across the 9 fringe captures (receiver.folding); where the fringes carry "
                   "none the track takes the true luminaire's (studies.integrity.s1_image_sample); a wrong ID from "
                   "the fringes counts as a decode fault")
    both = [r for r in rows if r["ok"] and r["obs_level_error_cm"] is not None]
    return {"samples": samples, "image": img,
            "observation_level_same_poses": _summary([r["obs_level_error_cm"] for r in rows
                                                      if r["obs_level_error_cm"] is not None], 0),
            "image_vs_observation_p90_on_fixed": {
                "image": round(float(np.percentile([r["error_cm"] for r in both], 90)), 3) if both else None,
                "observation": round(float(np.percentile([r["obs_level_error_cm"] for r in both], 90)), 3)
                if both else None}}


STRIP_B_EDGES_PX = (0, 6, 8, 10, 12, 16, 24, 1000)  # minor semi-axis bins of the strips measurement
STRIP_TILT_EDGES_DEG = (0, 15, 30, 45, 60, 90)  # viewing obliquity bins (line of sight against the normal)


def strips_sample(i: int) -> list[dict]:
    """One S1-image pose (`studies.integrity.s1_image_receive`, IDs as `s1_image_sample` gives them): per
    luminaire wholly in view, its rim's semi-axes and obliquity (truth), whether G' and M' were reported, and
    their error against the render's truth (px)."""
    from arclight.geometry.conics import conic_to_ellipse, fit_conic
    from arclight.studies.integrity import name_tracks, s1_image_receive

    pose, lum_map, truth, rx = s1_image_receive(11, i)
    name_tracks(rx, truth)
    obs, _ = rx.observations()
    seen = {lo.id: lo for lo in obs.luminaires}
    rows = []
    for lid, d in truth.items():
        if not d["whole"]:
            continue
        el = conic_to_ellipse(fit_conic(np.array(d["rim_px"])))
        lum = lum_map[lid]
        sight = pose.t_c_w - lum.centre_m
        tilt = float(np.degrees(np.arccos(abs(sight @ lum.normal) / np.linalg.norm(sight))))
        lo = seen.get(lid)
        pts = {} if lo is None else lo.points_px
        err = {k: float(np.linalg.norm(np.asarray(pts[k]) - d[f"{k}_px"])) for k in ("G", "M") if k in pts}
        rows.append({"pose": i, "id": lid, "b_px": el.b, "a_px": el.a, "tilt_deg": tilt, "observed": lo is not None,
                     "G_err_px": err.get("G"), "M_err_px": err.get("M")})
    return rows


def _strip_cell(rows: list[dict]) -> dict:
    out: dict = {"luminaires": len(rows)}
    for k in ("G", "M"):
        e = np.array([r[f"{k}_err_px"] for r in rows if r[f"{k}_err_px"] is not None])
        out[f"{k}_found"] = int(len(e))
        out[f"{k}_found_share"] = round(len(e) / len(rows), 3) if rows else None
        if len(e):
            out[f"{k}_err_px"] = {"p50": round(float(np.median(e)), 3), "p90": round(float(np.percentile(e, 90)), 3),
                                  "max": round(float(e.max()), 3), "over_0.5px": int((e > 0.5).sum()),
                                  "over_1px": int((e > 1.0).sum())}
    return out


def bench_strips(samples: int, workers: int) -> dict:
    """G' and M' found, and their errors, per S1-image luminaire wholly in view, against its minor semi-axis
    and its obliquity (issue 11's unavailable fixes are the luminaires without them)."""
    with Pool(workers) as pool:
        rows = [r for rs in tqdm(pool.imap(strips_sample, range(samples)), total=samples, desc="strips") for r in rs]
    by_b = {f"{lo}-{hi}": _strip_cell([r for r in rows if lo <= r["b_px"] < hi])
            for lo, hi in zip(STRIP_B_EDGES_PX[:-1], STRIP_B_EDGES_PX[1:], strict=True)}
    by_tilt = {f"{lo}-{hi}": _strip_cell([r for r in rows if lo <= r["tilt_deg"] < hi])
               for lo, hi in zip(STRIP_TILT_EDGES_DEG[:-1], STRIP_TILT_EDGES_DEG[1:], strict=True)}
    worst = sorted((r for r in rows if max(r["G_err_px"] or 0, r["M_err_px"] or 0) > 0.5),
                   key=lambda r: -max(r["G_err_px"] or 0, r["M_err_px"] or 0))
    return {"samples": samples, "all": _strip_cell(rows), "by_minor_semi_axis_px": by_b, "by_obliquity_deg": by_tilt,
            "over_0.5px": [{k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()} for r in worst],
            "note": "luminaires wholly in view of the S1-image poses (seed 11); semi-axes from the render's true "
                    "rim, obliquity between the line of sight and the luminaire's normal; errors against the "
                    "render's true G' and M' (ideal px)"}


R15_MAX_CAPTURES = 16


# (burst, chunk, captures at most, chips/s): the demo site's; the shortest cycle of whole 8-byte chunks (also at
# v1.2's top rate); SPEC §3.4's long bursts, whose record comes from the site's map (a 4 s cycle), so only the
# first capture's ID is measured
R15_SCHEDULES = {"demo": (1, 4, R15_MAX_CAPTURES, 50_000), "chunk_8": (1, 8, R15_MAX_CAPTURES, 50_000),
                 "long_burst": (255, 2, 1, 50_000), "fast_chunk_8": (1, 8, R15_MAX_CAPTURES, 72_727),
                 "fast_burst0_chunk9": (0, 9, R15_MAX_CAPTURES, 72_727),  # v1.3's record-only schedule (SPEC §3.3)
                 "fast_burst0_chunk9_compact": (0, 9, R15_MAX_CAPTURES, 72_727)}
R15_SCHEDULES.update({"fast_burst1_chunk9_compact": (1, 9, R15_MAX_CAPTURES, 72_727),
                      "fast_burst0_chunk9_compact_map": R15_SCHEDULES["fast_burst0_chunk9_compact"],
                      "fast_burst1_chunk9_compact_map": (1, 9, R15_MAX_CAPTURES, 72_727),
                      "fast_burst1_chunk4_compact": (1, 4, R15_MAX_CAPTURES, 72_727),
                      "fast_burst1_chunk6_compact": (1, 6, R15_MAX_CAPTURES, 72_727),
                      "fast_burst1_chunk6_compact_map": (1, 6, R15_MAX_CAPTURES, 72_727)})
# v1.4's 18-byte record (SPEC §3.1); the others send 25
R15_RECORD = {name: "compact" for name in R15_SCHEDULES if "_compact" in name}
# the receiver holds the site's map (SPEC §3.5): a 20 x 10 grid of such luminaires, 1.2 m apart, this one among them
R15_MAP = {name for name in R15_SCHEDULES if name.endswith("_map")}


def r15_trial(args: tuple[int, str]) -> dict:
    """One R = 15 cm luminaire (host reference light) 2-3 m from the S2 camera, tilt up to 15 degrees, anywhere
    in the central image, provisioned with the named schedule and the receiver told it (as the site's map
    tells a phone): fringe captures one frame apart until its record is whole (at most R15_MAX_CAPTURES);
    whether the first capture alone gave the ID."""
    from dataclasses import replace

    from arclight.geometry.rotations import rot_x, rot_y
    from arclight.loopback import site

    i, schedule = args
    burst, chunk, max_captures, rate = R15_SCHEDULES[schedule]
    record = R15_RECORD.get(schedule, "full")
    rng = np.random.default_rng([15, i])
    cam = preset("s2")
    s = replace(site()[0], burst=burst, chunk=chunk, rate=rate, record=record)
    lum_map = map_from_settings([s])
    lum = lum_map[str(s.id)]
    dist = rng.uniform(2.0, 3.0)
    R = rot_x(np.deg2rad(rng.uniform(-15, 15))) @ rot_y(np.deg2rad(rng.uniform(-15, 15)))
    # put the luminaire at a random spot within the central half of the image, `dist` along its ray
    ray = np.linalg.inv(cam.intrinsics.K) @ np.array([cam.width_px * rng.uniform(0.25, 0.75),
                                                      cam.height_px * rng.uniform(0.25, 0.75), 1.0])
    ray_w = R @ (ray / np.linalg.norm(ray))  # R_c_w: camera axes in the world (P_c = R^T (P_w - t))
    t = lum.centre_m - dist * ray_w
    scene = Scene((SceneLuminaire(lum, transmission_waveform(s), t_offset_s=rng.uniform(0, 1)),))
    plan = CapturePlan(pairs=0, singles=1)
    codebook = Codebook(grid_site(s)) if schedule in R15_MAP else None
    rx = ImageReceiver(ReceiverParams(schedule=(burst, chunk, s.rate, record), codebook=codebook))
    weights: dict = {}
    t0 = rng.uniform(0, 1)
    first_id, record_at, rows, wrong = None, None, None, 0
    for k in range(max_captures):
        cap = capture_session(cam, scene, R, t, plan, rng, t_start_s=t0, weights=weights)
        rows = cap[0].truth[0]["rows"]
        receive(cam, cap, rx)
        # the next frame when its window tiles the cycle after this one (the app sets the frame duration)
        t0 += tiling_interval_for(rx, cam) or cam.shutter.frame_interval_s
        tr = max(rx.tracks, key=lambda x: x.short_captures) if rx.tracks else None
        if k == 0:
            first_id = tr.beacon_id if tr is not None else None
        if tr is not None and tr.record is not None:
            wrong += tr.record.luminaire_id != s.id or tuple(tr.record.G_mm) != (s.gx, s.gy, s.gz)
            record_at = k + 1
            break
    wrong += first_id is not None and first_id != s.id
    return {"distance_m": dist, "rows": rows, "first_capture_id": first_id == s.id, "record_captures": record_at,
            "wrong": int(wrong)}


def bench_r15(trials: int, workers: int, names: tuple[str, ...] = tuple(R15_SCHEDULES)) -> dict:
    """R = 15 cm at 2-3 m under the named schedules of R15_SCHEDULES (the others kept from the last run)."""
    old = json.loads(OUT.read_text()).get("results", {}).get("r15_single_luminaire", {}) if OUT.exists() else {}
    kept = {k: v for k, v in old.items() if k in R15_SCHEDULES and isinstance(v, dict)}
    return {**kept, **{name: _r15_schedule(name, trials, workers) for name in names}}


def _r15_schedule(name: str, trials: int, workers: int) -> dict:
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(r15_trial, [(i, name) for i in range(trials)]), total=trials,
                         desc=f"R=15 cm at 2-3 m, {name}"))
    rec = [r["record_captures"] for r in rows]
    done = np.array([r for r in rec if r is not None])
    burst, chunk, max_captures, rate = R15_SCHEDULES[name]
    return {"trials": trials, "burst": burst, "chunk": chunk, "rate": rate, "record": R15_RECORD.get(name, "full"),
            "rows_spanned_min_max": [round(min(r["rows"] for r in rows)), round(max(r["rows"] for r in rows))],
            "id_from_one_capture_share": round(float(np.mean([r["first_capture_id"] for r in rows])), 4),
            "records_whole": int(done.size), "records_not_whole_after": max_captures,
            "record_captures_p50": float(np.percentile(done, 50)) if done.size else None,
            "record_captures_p95": float(np.percentile([99 if r is None else r for r in rec], 95)),
            "wrong_ids_or_records": int(sum(r["wrong"] for r in rows)),
            "site_map": name in R15_MAP,
            "note": f"burst {burst} chunk {chunk}, {rate} chips/s, the receiver told the schedule"
                    + (" and holding a 200-luminaire grid site's map (SPEC §3.5)" if name in R15_MAP else "")
                    + "; S2 camera 10 us "
                    f"rows and exposure, dim 50; p95 counts a record not whole after {max_captures} captures as 99; "
                    "captures a tiling frame interval apart (capture.session.tiling_interval_for)"}


S4_ROWS = (60, 100, 140, 200, 300, 600)
# (label, row time s, ambient e-/s, ISO gain, dim, tilt deg, occluder share of the lamp's width)
S4_CONDITIONS = (("S2 10us rows, dim 50", 10e-6, 2e5, 1.0, 50, 0.0, 0.0),
                 ("dim 10", 10e-6, 2e5, 1.0, 10, 0.0, 0.0),
                 ("dim 90", 10e-6, 2e5, 1.0, 90, 0.0, 0.0),
                 ("20us rows", 20e-6, 2e5, 1.0, 50, 0.0, 0.0),
                 ("ambient half the lamp", 10e-6, 1.5e8, 1.0, 50, 0.0, 0.0),
                 ("over-exposed, saturated", 10e-6, 2e5, 2.2, 50, 0.0, 0.0),
                 ("tilt 20 deg", 10e-6, 2e5, 1.0, 50, 20.0, 0.0),
                 ("occluder over a third", 10e-6, 2e5, 1.0, 50, 0.0, 0.33))
S4_SCHEDULES = {"default": (2, 4), "long_burst": (255, 2)}


def s4_image_cell(args: tuple[str, str, int, int]) -> dict:
    """Single rendered fringe captures of one luminaire spanning `rows` rows (S2 camera, radius set so at 2.5 m,
    10 us exposure) under one S4 condition and schedule, the receiver told the schedule: IDs decoded, wrong."""
    from dataclasses import replace

    from arclight.camera.model import Shutter
    from arclight.geometry.rotations import rot_y
    from arclight.positioning.map import Luminaire
    from arclight.protocol.settings import Settings

    label, schedule, rows, n = args
    _, t_row, ambient, iso, dim, tilt, occ = next(c for c in S4_CONDITIONS if c[0] == label)
    burst, chunk = S4_SCHEDULES[schedule]
    cam = preset("s2")
    cam = replace(cam, shutter=Shutter(row_time_s=t_row, exposure_s=10e-6))
    radius = rows * 2.5 / (2 * cam.intrinsics.fy_px)
    rmm = int(round(radius * 1e3))
    s = Settings(id=4321, gx=1000, gy=1000, gz=3000, mx=1000, my=1000 + rmm, mz=3000, radius=rmm, dim=dim,
                 burst=burst, chunk=chunk)
    lum = Luminaire("4321", np.array([1.0, 1.0, 3.0]), radius, mark_m=np.array([1.0, 1.0 + radius, 3.0]))
    R = rot_y(np.deg2rad(tilt))
    t = np.array([1.0, 1.0, 3.0]) - 2.5 * (R @ np.array([0.0, 0.0, 1.0]))
    occluder = None
    if occ:  # a beam across the lamp's left third
        u, v = cam.project(lum.centre_m[None], R, t)[0]
        half = rows / 2
        occluder = np.array([[u - 2 * half, v - 2 * half], [u - half + 2 * occ * half, v - 2 * half],
                             [u - half + 2 * occ * half, v + 2 * half], [u - 2 * half, v + 2 * half]])
    scene = Scene((SceneLuminaire(lum, transmission_waveform(s)),), ambient_e_per_s=ambient, occluder_px=occluder)
    rng = np.random.default_rng([4, rows, len(label), burst])
    got = wrong = 0
    for _ in range(n):
        r = render(cam, scene, R, t, Exposure(rng.uniform(0, 4.0), 10e-6, iso), rng)
        rx = ImageReceiver(ReceiverParams(schedule=(burst, chunk, s.rate)))
        rx.add(Capture(LoadedImage("s4", r.image, 8, 1), cam, r.exposure.t0_s, 10e-6))
        ids = set().union(*(tr.fringe.ids for tr in rx.tracks)) if rx.tracks else set()
        got += s.id in ids
        wrong += len(ids - {s.id})
    return {"condition": label, "schedule": schedule, "rows": rows, "captures": n, "id_share": round(got / n, 3),
            "wrong_ids": wrong}


def bench_s4_image(captures: int, workers: int) -> dict:
    """S4 on rendered images: the share of single captures whose ID decodes against rows spanned, per condition
    (dimming, row time, ambient light, saturation, tilt, an occluder) and schedule; wrong IDs."""
    cells = [(c[0], sch, rows, captures) for sch in S4_SCHEDULES for c in S4_CONDITIONS for rows in S4_ROWS]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(s4_image_cell, cells), total=len(cells), desc="S4 images"))
    return {"cells": rows, "wrong_ids": int(sum(r["wrong_ids"] for r in rows)),
            "note": f"{captures} single captures a cell at random times, S2 camera (4160 x 3120, f 3091 px) 2.5 m from "
                    "the luminaire, its radius set for the rows, 10 us exposure, 50 000 chips/s, the receiver told "
                    "the schedule (SPEC 3.4: long bursts are completed from any cut beacon)"}


def s5_photo(i: int) -> dict:
    """One S5 photo (JPEG q90, sRGB, colour): lamps identified by frequency, AoA position."""
    cam = preset("s5")
    rng = np.random.default_rng([5, i])
    scene, lum_map = build_scene("s5", 50, None, rng)
    from arclight.studies.sites import s5_map

    s5 = s5_map()
    freqs = {lid: g.freq_hz for lid, g in s5.luminaires.items()}
    for _ in range(1000):
        t = np.array([rng.uniform(-0.2, 2.0), rng.uniform(-0.2, 1.1), rng.uniform(0.8, 1.5)])
        tilt = rng.uniform(0, 20)
        az = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.cos(az), np.sin(az), 0.0])
        R = cv2.Rodrigues(axis * np.deg2rad(tilt))[0] @ pose_from_args(t, 0, rng.uniform(0, 360))[0]
        whole = sum(bool(np.all(cam.intrinsics.inside(cam.project(g.rim(np.linspace(0, 6.3, 32)), R, t), 2)))
                    for g in lum_map.luminaires.values())
        if whole >= 3:
            break
    r = render(cam, scene, R, t, Exposure(rng.uniform(0, 1), cam.shutter.exposure_s, 1.0), rng)
    jpg = encode_image(cam, r, 90)
    path = Path(f"/tmp/arclight-s5-{os.getpid()}.jpg")
    path.write_bytes(jpg)
    t0 = time.perf_counter()
    img = load_image(path)
    rx = ImageReceiver()
    rx.add(Capture(img, cam, 0.0, cam.shutter.exposure_s))
    obs, report = rx.observations()
    obs = identify_frequencies(report, obs, rx.tracks, s5)
    dt = time.perf_counter() - t0
    path.unlink()
    fix = locate("aoa", obs, lum_map)
    fix_ml = locate("ml", obs, lum_map)
    truth = {d["id"]: d for d in r.truth if d["in_view"]}
    right = wrong = 0
    freq = []  # (relative error, its Cramér–Rao bound relative, |error| Hz, lamp diameter px)
    for e, tr in zip(report, rx.tracks, strict=True):
        if e.get("id_from") != "frequency":
            continue
        near = min(truth.values(), key=lambda d: np.linalg.norm(np.array(d["G_px"]) - e["centroid_px"]), default=None)
        if near is not None and near["id"] == e["id"]:
            right += 1
            f_true = freqs[e["id"]]
            freq.append((abs(e["freq_hz"] / f_true - 1), float(np.median([x.crb_hz for x in tr.freqs])) / f_true,
                         abs(e["freq_hz"] - f_true), 2 * tr.radius_px))
        else:
            wrong += 1
    return {"in_view": sum(d["whole"] for d in truth.values()), "identified": right, "wrong": wrong,
            "freq_err_max": max((f[0] for f in freq), default=None), "freq": freq,
            "lamps_used": len(fix.luminaires_used), "aoa_details": fix.details,
            "ok": bool(fix.ok), "reason": fix.reason, "decode_s": dt,
            "error_cm": float(np.linalg.norm(fix.t_c_w - t) * 100) if fix.ok else None,
            "ml_error_cm": float(np.linalg.norm(fix_ml.t_c_w - t) * 100) if fix_ml.ok else None}


def bench_s5(photos: int, workers: int) -> dict:
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(s5_photo, range(photos)), total=photos, desc="S5 photos"))
    out = {"aoa": _summary([r["error_cm"] for r in rows if r["ok"]], sum(not r["ok"] for r in rows)),
           "ml_same_observations": _summary([r["ml_error_cm"] for r in rows if r["ml_error_cm"] is not None],
                                            sum(r["ml_error_cm"] is None for r in rows))}
    three = [r for r in rows if r["reason"].startswith("three lamps") or r["aoa_details"].get("p3p_poses")]
    out["aoa"]["three_lamp_photos"] = len(three)
    out["aoa"]["three_lamp"] = _summary([r["error_cm"] for r in three if r["ok"]], sum(not r["ok"] for r in three))
    out["aoa"]["three_lamp"]["decided_by_outlines"] = sum(r["aoa_details"].get("consistent", 0) == 1 and
                                                          r["aoa_details"].get("p3p_poses", 0) > 1 for r in three)
    freq = [f for r in rows for f in r["freq"]]
    worst = max(freq, key=lambda f: f[0])
    out.update({"photos": photos, "lamps_in_view": int(sum(r["in_view"] for r in rows)),
                "lamps_identified": int(sum(r["identified"] for r in rows)),
                "wrong_ids": int(sum(r["wrong"] for r in rows)),
                "freq_error_max_pct": round(100 * worst[0], 4),
                "freq_error_p99_pct": round(100 * float(np.percentile([f[0] for f in freq], 99)), 4),
                "freq_error_max_hz": round(max(f[2] for f in freq), 2),
                "freq_worst_lamp": {"error_pct": round(100 * worst[0], 4), "crb_pct": round(100 * worst[1], 4),
                                    "diameter_px": round(worst[3])},
                "freq_error_over_crb_p90": round(float(np.percentile([f[0] / f[1] for f in freq], 90)), 2),
                "smallest_lamp_identified_px": round(min(f[3] for f in freq)),
                "decode_ms_per_photo_incl_jpeg_read": round(1e3 * float(np.mean([r["decode_s"] for r in rows])), 1),
                "reasons": sorted({r["reason"] for r in rows if not r["ok"]})})
    return out


def _long_exposure_cpu_ms(cam: object, scene: Scene, R: np.ndarray, t: np.ndarray,
                          rng: np.random.Generator) -> tuple[float, dict]:
    """A long (6.67 ms, geometry) exposure's decode on one core: regions, rims and the strips' G' / M' fit
    (this process's CPU time, median of 5), at the gain a capture plan takes it with (at ISO gain 1 the lamps
    saturate and the strips are lost); and the receiver's stages (wall time, median)."""
    plan = CapturePlan()
    caps = [render(cam, scene, R, t, Exposure(k / 30, plan.long_exposure_s, plan.long_iso), rng) for k in range(6)]
    receive(cam, caps[:1])
    cpu, stages = [], []
    for r in caps[1:]:
        c = time.process_time()
        rx = receive(cam, [r])
        cpu.append(time.process_time() - c)
        stages.append(rx.timing_ms)
    split = {k: round(float(np.median([s.get(k, 0.0) for s in stages])), 2) for k in ("regions", "outline", "patterns")}
    return round(1e3 * float(np.median(cpu)), 1), split


def bench_timing() -> dict:
    """Decode time per capture on one core (median of 10; wall and this process's CPU time), and a 33 MP JPEG
    read + decode."""
    out = {}
    for name, cam_name, site in (("640x480", "s1", None), ("4160x3120", "s2", "s2")):
        cam = preset(cam_name)
        rng = np.random.default_rng(0)
        if site:
            scene, _ = build_scene("s2", 50, None, rng)
            R, t = pose_from_args(np.array([0.9, 0.9, 1.27]), 0, 0)
        else:
            from arclight.loopback import site as s1_site
            from arclight.studies.scenes import s1_sample

            sample = s1_sample(11, 0)
            lm = map_from_settings(s1_site())
            scene = Scene(tuple(SceneLuminaire(g, transmission_waveform(s)) for g, s in
                                zip(lm.luminaires.values(), s1_site(), strict=True)))
            R, t = sample.R_c_w, sample.t_c_w
        ts, tr, tk, cr, ck, stages = [], [], [], [], [], []
        tracked = ImageReceiver(ReceiverParams(sequence_detector=False))
        receive(cam, [render(cam, scene, R, t, Exposure(1.0, 10e-6), rng)])  # compiled code loaded once
        for k in range(10):
            t0 = time.perf_counter()
            r = render(cam, scene, R, t, Exposure(k / 30, 10e-6), rng)
            t1, c1 = time.perf_counter(), time.process_time()
            rx = receive(cam, [r])
            t2, c2 = time.perf_counter(), time.process_time()
            stages.append(rx.timing_ms)
            receive(cam, [r], tracked)
            tr.append(t2 - t1)
            tk.append(time.perf_counter() - t2)
            cr.append(c2 - c1)
            ck.append(time.process_time() - c2)
            ts.append(t1 - t0)
        long_cpu, long_split = _long_exposure_cpu_ms(cam, scene, R, t, rng)
        # the minimum too: on a shared machine it is the closest to the cost on an idle core
        out[name] = {"decode_ms_median_new_luminaires": round(1e3 * float(np.median(tr)), 2),
                     "decode_ms_median_known_luminaires": round(1e3 * float(np.median(tk)), 2),
                     "decode_ms_min_new_luminaires": round(1e3 * float(np.min(tr)), 2),
                     "decode_ms_min_known_luminaires": round(1e3 * float(np.min(tk)), 2),
                     # this process's CPU time: what one core costs, whatever else the machine runs
                     "decode_cpu_ms_median_new_luminaires": round(1e3 * float(np.median(cr)), 2),
                     "decode_cpu_ms_median_known_luminaires": round(1e3 * float(np.median(ck)), 2),
                     "render_ms_median": round(1e3 * float(np.median(ts)), 2),
                     "long_exposure_decode_cpu_ms_median": long_cpu,
                     # regions on the whole frame; outline: rims and their conic; patterns: the strip fit
                     "long_exposure_stage_wall_ms_median": long_split,
                     # a fringe capture with the sequence detector: regions on the whole frame; luminaires: the
                     # row signals and their decoders
                     "fringe_stage_wall_ms_median": {k: round(float(np.median([s[k] for s in stages])), 2)
                                                     for k in ("regions", "luminaires")},
                     "load_average_1min": round(os.getloadavg()[0], 1)}
    # a 33 MP phone JPEG (7680 x 4320) with the S5 lamps
    cam = preset("s5").scaled(7680, 4320)
    rng = np.random.default_rng(1)
    scene, _ = build_scene("s5", 50, None, rng)
    r = render(cam, scene, np.eye(3), np.array([0.9, 0.45, 1.2]), Exposure(0.1, cam.shutter.exposure_s), rng)
    path = Path("/tmp/arclight-33mp.jpg")
    path.write_bytes(encode_image(cam, r, 90))
    t0 = time.perf_counter()
    rx = ImageReceiver()
    rx.add(Capture(load_image(path), cam, 0.0, cam.shutter.exposure_s))
    rx.observations()
    out["33MP_jpeg_read_and_decode_ms"] = round(1e3 * (time.perf_counter() - t0), 1)
    path.unlink()
    return out


def bench_demo(seeds: int, rate: int = 50_000, schedule: tuple[int, int, int, str] | None = None) -> dict:
    """`arclight demo --firmware native [--rate RATE | --schedule B,C,R,REC]` over seeds 1..N: a fix or a reason
    on every seed."""
    from arclight.loopback import run_loopback

    rows = []
    for seed in tqdm(range(1, seeds + 1), desc=f"demo seeds, {schedule or rate}"):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_loopback(seed=seed, firmware="native", rate=rate, schedule=schedule)
        fix = res.fixes.get("ml")
        stages = {k: v["stage"] for k, v in res.decoded.items()}
        rows.append({"seed": seed, "fix": bool(fix and fix.ok), "s": round(time.perf_counter() - t0, 2),
                     "cpu_s": round(time.process_time() - c0, 2), "load_1min": round(os.getloadavg()[0], 1),
                     "error_cm": round(float(np.linalg.norm(fix.t_c_w - res.t_true) * 100), 3)
                     if fix and fix.ok else None, "stages": stages,
                     "records": sum(1 for v in res.decoded.values() if v.get("record") is not None)})
    return {"seeds": seeds, "rate": rate, **({"schedule": list(schedule)} if schedule else {}),
            "fixes": sum(r["fix"] for r in rows), "rows": rows,
            "max_s": max(r["s"] for r in rows), "max_cpu_s": max(r["cpu_s"] for r in rows),
            "records_whole": sum(r["records"] for r in rows),
            "note": "wall and host-process CPU seconds per seed (the native luminaires' own processes not counted)"}


def _wrong_frames(frames: tuple, s: object) -> int:
    """Frames that passed every check but do not carry what luminaire `s` sends (ID, or record bytes)."""
    from arclight.protocol.frames import FrameType

    record = s.location_record().pack()
    bad = 0
    for f in frames:
        if f.luminaire_id is not None:
            bad += f.luminaire_id != s.id
        elif f.frame_type == FrameType.FRAGMENT and len(f.payload) >= 2:
            offset = f.payload[0] & 0x1F
            bad += record[offset : offset + len(f.payload) - 1] != f.payload[1:]
        else:
            bad += 1
    return bad


def _false_signal(kind: str, rows: int, shutter: object, rng: np.random.Generator,
                  lum: tuple | None = None, bursts: tuple[int, int] = (1, 9)) -> tuple[np.ndarray, tuple | None]:
    """A region's row signal that carries no frame (noise, flicker and ambient, other lamps' square waves) or
    another luminaire's frames at low SNR, dimmed and fast (its own frames are right, anything else wrong);
    its `burst` is drawn from `bursts` (low, high + 1)."""
    t = np.arange(rows) * shutter.row_time_s + rng.uniform(0, 1)
    if kind == "luminaire":
        from arclight.light.waveform import reference_waveform
        from arclight.protocol.settings import Settings

        def coord() -> int:
            return int(rng.integers(-9999, 9999))

        if lum is None or rng.random() < 0.1:  # a new luminaire every 10 captures of this kind on average
            s = Settings(id=int(rng.integers(1, 65535)), gx=coord(), gy=coord(), mx=coord(), my=coord(),
                         dim=int(rng.integers(10, 91)), burst=int(rng.integers(*bursts)),
                         chunk=int(rng.integers(1, 9)))
            lum = (s, reference_waveform(s))
        return _low_snr_light(lum[1], float(t[0]), rows, shutter, rng), lum
    x = rng.normal(0, rng.uniform(0.5, 5), rows) + 50
    if kind == "flicker":
        x += 40 * (1 + np.sin(2 * np.pi * 100 * t)) + 20 * np.sin(2 * np.pi * rng.uniform(500, 20000) * t)
    elif kind == "square":
        x += 100 * ((t * rng.uniform(500, 20000)) % 1 < rng.uniform(0.2, 0.8))
    return x, lum


FALSE_KINDS = ("noise", "flicker", "square", "luminaire")


def _low_snr_light(w: object, t0_s: float, rows: int, shutter: object, rng: np.random.Generator) -> np.ndarray:
    """A luminaire's rows from `t0_s` at low SNR: read noise 2-12 DN with the shot noise to match, 30-200 DN
    bright (the false-frame runs' other luminaires)."""
    from arclight.capture.rolling_shutter import RollingShutter

    noise = rng.uniform(1, 6)
    rs = RollingShutter(t_row_s=shutter.row_time_s, t_exp_s=shutter.exposure_s, read_noise_dn=2 * noise,
                        photons_per_dn=20 / noise**2)
    return rs.capture(w, t0_s, rows, rng.uniform(30, 200), rng)


def _false_chunk(args: tuple[int, int, int, tuple[str, ...], bool]) -> dict:
    """Row signals through the image receiver's fringe decoding (every chip clock and equaliser it tries; the
    sequence detector on every `seq_every`-th capture of each kind): frames accepted that are wrong. Only the
    `kinds` named are decoded (the others are drawn all the same, so that every capture is the one of a full
    run). `long_burst`: the receiver of a SPEC §3.4 site (cut beacons completed without periodicity evidence),
    and the luminaires send long bursts (burst 9-255), as such a site's do."""
    from arclight.receiver.image.pipeline import decode_fringes

    seed, n, seq_every, kinds, long_burst = args
    bursts = (LONG_BURST_MIN, 256) if long_burst else (1, 9)
    rng = np.random.default_rng([77, seed])
    shutter = preset("s2").shutter
    counts = dict.fromkeys(kinds, 0)
    wrong = dict.fromkeys(kinds, 0)
    right = sequence = 0
    lum = None
    cases: list[dict] = []
    for i in range(n):
        kind = FALSE_KINDS[i % len(FALSE_KINDS)]
        x, lum = _false_signal(kind, int(rng.integers(100, 601)), shutter, rng, lum, bursts)
        if kind not in kinds:
            continue
        seq = (i // len(FALSE_KINDS)) % seq_every == 0  # every kind gets it (i % seq_every once fell on one)
        sequence += seq
        frames = decode_fringes(x, shutter, sequence=seq, long_burst=long_burst).frames
        counts[kind] += 1
        bad = len(frames) if kind != "luminaire" else _wrong_frames(frames, lum[0])
        wrong[kind] += bad
        right += len(frames) - bad if kind == "luminaire" else 0
        if bad and len(cases) < 10:  # what was accepted, to trace it
            cases.append({"kind": kind, "capture": i, "sequence_detector": seq, "sent_id": lum[0].id if lum else None,
                          "frames": [{"type": int(f.frame_type), "short": bool(f.short), "id": f.luminaire_id,
                                      "payload": bytes(f.payload).hex()} for f in frames]})
    return {"captures": counts, "wrong_frames_accepted": wrong, "right_frames": right,
            "with_sequence_detector": sequence, "wrong_cases": cases, "seed": seed}


def bench_false(n: int, workers: int, seq_every: int = 2, kinds: tuple[str, ...] = FALSE_KINDS,
                long_burst: bool = False) -> dict:
    """`n` captures of the false-frame kinds (100 chunks, seeds 0..99), those of `kinds` decoded; by the
    receiver of a long-burst site if `long_burst`."""
    chunks = [(k, n // 100, seq_every, kinds, long_burst) for k in range(100)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap_unordered(_false_chunk, chunks), total=len(chunks), desc="false frames"))
    out: dict = {"captures": {}, "wrong_frames_accepted": {}}
    for r in rows:
        for key in ("captures", "wrong_frames_accepted"):
            for k, v in r[key].items():
                out[key][k] = out[key].get(k, 0) + v
    out["captures_total"] = sum(out["captures"].values())
    out["wrong_cases"] = [{"chunk_seed": r["seed"], **c} for r in rows for c in r["wrong_cases"]]
    out["captures_with_sequence_detector"] = sum(r["with_sequence_detector"] for r in rows)
    out["right_frames_from_other_luminaires"] = sum(r["right_frames"] for r in rows)
    out["note"] = ("region row signals (S2 shutter, 100-600 rows): noise; 100 Hz flicker with a tone; other lamps' "
                   "square waves; random luminaires' own frames at low SNR, dimmed 10-90 % (any frame not theirs "
                   "is wrong); through every chip clock and equaliser, the sequence detector on every "
                   f"{seq_every}th capture of each kind; decoded: {', '.join(kinds)}"
                   + ("; the receiver of a long-burst site (SPEC §3.4: cut beacons completed), the luminaires "
                      "on long bursts (burst 9-255)" if long_burst else ""))
    return out


CODEBOOK_FALSE_KINDS = ("noise", "flicker", "square", "map luminaire", "luminaire outside the map")


def _codebook_signal(kind: str, site: list, rows: int, shutter: object, rng: np.random.Generator,
                     lum: tuple | None) -> tuple[np.ndarray, tuple | None]:
    """A region's row signal for the map-aided receiver: no frame (as `_false_signal`), a map luminaire's light,
    or a neighbouring site's (offset 0.6 m, IDs + 20000), at low SNR and dimmed 10-90 %; a new luminaire every
    10 captures of the kind on average."""
    if kind in FALSE_KINDS:
        return _false_signal(kind, rows, shutter, rng)
    from dataclasses import replace

    from arclight.light.waveform import reference_waveform

    if lum is None or rng.random() < 0.1:
        s = replace(site[int(rng.integers(len(site)))], dim=int(rng.integers(10, 91)))
        if kind != "map luminaire":
            s = replace(s, id=s.id + 20_000, gx=s.gx + 600, gy=s.gy + 600, mx=s.mx + 600, my=s.my + 600)
        lum = (s, reference_waveform(s))
    return _low_snr_light(lum[1], rng.uniform(0, 1), rows, shutter, rng), lum


def _codebook_chunk(args: tuple[int, int]) -> dict:
    """Row signals through the image receiver's fringe decoding with the sequence detector, then the map's
    codebook (SPEC §3.5; a 200-luminaire grid site on `burst 1 chunk 6 record compact` at 72 727 chips/s):
    captures named, and named wrong (anything but a map luminaire's own ID)."""
    from dataclasses import replace

    from arclight.loopback import site as demo_site
    from arclight.receiver.image.pipeline import decode_fringes

    seed, n = args
    rng = np.random.default_rng([79, seed])
    shutter = preset("s2").shutter
    site = grid_site(replace(demo_site()[0], burst=1, chunk=6, record="compact", rate=72_727))
    book = Codebook(site)
    counts = dict.fromkeys(CODEBOOK_FALSE_KINDS, 0)
    named = dict.fromkeys(CODEBOOK_FALSE_KINDS, 0)
    wrong = dict.fromkeys(CODEBOOK_FALSE_KINDS, 0)
    lums: dict = {}
    for i in range(n):
        kind = CODEBOOK_FALSE_KINDS[i % len(CODEBOOK_FALSE_KINDS)]
        x, lums[kind] = _codebook_signal(kind, site, int(rng.integers(100, 601)), shutter, rng, lums.get(kind))
        decoded = decode_fringes(x, shutter, (72_727.0,), sequence=True)
        got = book.identify(decoded.chip_values) if decoded.chip_values else None
        counts[kind] += 1
        named[kind] += got is not None
        wrong[kind] += got is not None and (kind != "map luminaire" or got != lums[kind][0].id)
    return {"captures": counts, "named": named, "named_wrong": wrong}


def bench_false_codebook(n: int, workers: int) -> dict:
    """`n` captures (100 chunks) of noise, flicker, square waves, map luminaires' and a neighbouring site's
    light through the sequence detector and the map-aided identification (SPEC §3.5)."""
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap_unordered(_codebook_chunk, [(k, n // 100) for k in range(100)]), total=100,
                         desc="map-aided IDs, rendered rows"))
    out: dict = {key: {k: sum(r[key][k] for r in rows) for k in CODEBOOK_FALSE_KINDS}
                 for key in ("captures", "named", "named_wrong")}
    out["captures_total"] = sum(out["captures"].values())
    out["named_wrong_total"] = sum(out["named_wrong"].values())
    out["note"] = ("region row signals (S2 shutter, 100-600 rows): noise, 100 Hz flicker with a tone, other lamps' "
                   "square waves, and luminaires' light at low SNR dimmed 10-90 % (a 200-luminaire grid site's on "
                   "burst 1 chunk 6 record compact at 72 727 chips/s, and a neighbouring site's offset 0.6 m with "
                   "IDs + 20000); every capture through the sequence detector, its chips looked up in the site "
                   "map's codebook; wrong: any name but a map luminaire's own ID")
    return out


def _slip_chunk(args: tuple[int, int]) -> dict:
    """Every single-chip slip (a chip lost, or one gained of either value) at every chip of random luminaires'
    schedule cycles, as a run-length receiver makes them: wrong frames that pass the frame checks alone
    (`decode_chips`) and those the receiver accepts (`receiver.fringes.chip_frames`, SPEC §2.1)."""
    from arclight.protocol.decoder import decode_chips
    from arclight.protocol.schedule import cycle_chips
    from arclight.receiver.fringes import chip_frames

    seed, luminaires = args
    rng = np.random.default_rng([80, seed])
    slips = frame_layer = receiver = 0
    refused_exact = 0  # frames of the exact chips the rule refuses (none: delimiters never overlap on the light)
    for _ in range(luminaires):
        s = _random_settings(rng)
        cycle = cycle_chips(s)
        stream = cycle * 3
        kept = chip_frames(stream)
        refused_exact += sum(f not in kept for f in decode_chips(stream))
        for p in range(len(cycle), 2 * len(cycle)):
            for cut in ([], [0], [1]):  # lost, or a 0 or a 1 gained
                window = stream[p - 100 : p] + cut + stream[p + (0 if cut else 1) : p + 100]
                slips += 1
                frame_layer += _wrong_frames(tuple(decode_chips(window)), s)
                receiver += _wrong_frames(tuple(chip_frames(window)), s)
    return {"slips": slips, "wrong_frame_layer": frame_layer, "wrong_receiver": receiver,
            "exact_frames_refused": refused_exact}


def bench_slips(luminaires: int, workers: int) -> dict:
    """Wrong frames from single-chip slips, with and without the receiver's overlap rule (SPEC §2.1)."""
    chunks = [(k, luminaires // 20) for k in range(20)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap_unordered(_slip_chunk, chunks), total=len(chunks), desc="chip slips"))
    keys = ("slips", "wrong_frame_layer", "wrong_receiver", "exact_frames_refused")
    out = {key: sum(r[key] for r in rows) for key in keys}
    out["luminaires"] = luminaires
    out["note"] = ("every chip of each random luminaire's schedule cycle (random ID, record, burst 1-8, chunk 1-8) "
                   "lost, or a 0 or 1 gained there, in a 200-chip window: wrong frames passing the frame checks "
                   "alone, and those the receiver accepts with delimiters that overlap another match refused")
    return out


HUNT_NOTE = ("another luminaire's own frames where the risk is highest: 100-250 rows, dim 10-20 or 80-90 %, "
             "low SNR (noise 3-6x the S4 default, peak 30-100 DN), S2 shutter; every capture through the threshold "
             "tries and the sequence detector; delimiters counted on the sequence detector's chips")


def _random_settings(rng: np.random.Generator) -> object:
    """A random luminaire: ID, G and M, burst 1-8, chunk 1-8."""
    from arclight.protocol.settings import Settings

    def coord() -> int:
        return int(rng.integers(-9999, 9999))

    return Settings(id=int(rng.integers(1, 65535)), gx=coord(), gy=coord(), mx=coord(), my=coord(),
                    burst=int(rng.integers(1, 9)), chunk=int(rng.integers(1, 9)))


def _hunt_signal(rng: np.random.Generator, shutter: object) -> tuple[np.ndarray, object]:
    """One high-risk capture of a random luminaire (its settings and record random)."""
    from arclight.capture.rolling_shutter import RollingShutter
    from arclight.light.waveform import reference_waveform

    dim = int(rng.integers(10, 21)) if rng.random() < 0.5 else int(rng.integers(80, 91))
    s = _random_settings(rng).with_value("dim", dim)
    noise = rng.uniform(3, 6)
    rs = RollingShutter(t_row_s=shutter.row_time_s, t_exp_s=shutter.exposure_s, read_noise_dn=2 * noise,
                        photons_per_dn=20 / noise**2)
    return rs.capture(reference_waveform(s), rng.uniform(0, 1), int(rng.integers(100, 251)), rng.uniform(30, 100),
                      rng), s


def _hunt_chunk(args: tuple[int, int]) -> dict:
    """`n` high-risk captures through decode_fringes with the sequence detector: wrong frames, and where from."""
    from arclight.protocol.decoder import decode_chips, find_delimiters
    from arclight.receiver.image.pipeline import decode_fringes

    seed, n = args
    rng = np.random.default_rng([78, seed])
    shutter = preset("s2").shutter
    wrong = right = delimiters = 0
    cases: list[dict] = []
    for i in range(n):
        x, s = _hunt_signal(rng, shutter)
        got = decode_fringes(x, shutter, sequence=True)
        delimiters += len(find_delimiters(got.chip_values))
        bad = _wrong_frames(got.frames, s)
        wrong += bad
        right += len(got.frames) - bad
        if bad and len(cases) < 20:
            plain = {(f.frame_type, f.payload) for f in decode_fringes(x, shutter, sequence=False).frames}
            direct = {(f.frame_type, f.payload) for f in decode_chips(list(got.chip_values))}
            cases.append({"capture": i, "sent_id": s.id, "dim": s.dim, "burst": s.burst, "chunk": s.chunk,
                          "rows": int(x.size), "frames": [
                              {"type": int(f.frame_type), "short": bool(f.short), "id": f.luminaire_id,
                               "payload": bytes(f.payload).hex(),
                               "from": "threshold" if (f.frame_type, f.payload) in plain else
                               "sequence" if (f.frame_type, f.payload) in direct else "sequence, cyclic"}
                              for f in got.frames if _wrong_frames((f,), s)]})
    return {"captures": n, "wrong_frames": wrong, "right_frames": right, "sequence_delimiters": delimiters,
            "wrong_cases": cases, "seed": seed}


def bench_false_hunt(n: int, workers: int) -> dict:
    """The false-frame hunt at the highest-risk conditions, every capture through the sequence detector; the
    rate per million candidate delimiters lets it be extrapolated to other mixes."""
    chunks = [(k, n // 50) for k in range(50)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap_unordered(_hunt_chunk, chunks), total=len(chunks), desc="false-frame hunt"))
    keys = ("captures", "wrong_frames", "right_frames", "sequence_delimiters")
    out = {key: sum(r[key] for r in rows) for key in keys}
    out["wrong_per_million_delimiters"] = round(1e6 * out["wrong_frames"] / max(out["sequence_delimiters"], 1), 3)
    out["wrong_cases"] = [{"chunk_seed": r["seed"], **c} for r in rows for c in r["wrong_cases"]]
    out["note"] = HUNT_NOTE
    return out


def main() -> None:
    """Run the image benchmarks and write bench/results/image.json."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--s2-fixes", type=int, default=1)
    p.add_argument("--s1-samples", type=int, default=200)
    p.add_argument("--strips-key", default="strips_s1_image", help="the JSON key the strips part writes")
    p.add_argument("--s5-photos", type=int, default=30)
    p.add_argument("--demo-seeds", type=int, default=20)
    p.add_argument("--false-captures", type=int, default=1_000_000)
    p.add_argument("--false-kinds", default=",".join(FALSE_KINDS), help="the kinds decoded (all are drawn)")
    p.add_argument("--false-long-burst", action="store_true",
                   help="decode as a long-burst site's receiver (JSON key false_frames_long_burst...)")
    p.add_argument("--r15-trials", type=int, default=200)
    p.add_argument("--s4-captures", type=int, default=12, help="single captures per S4-image cell")
    p.add_argument("--r15-schedules", default=",".join(R15_SCHEDULES), help="comma list of " + ",".join(R15_SCHEDULES))
    p.add_argument("--hunt-captures", type=int, default=100_000)
    p.add_argument("--codebook-captures", type=int, default=100_000,
                   help="captures through the sequence detector and the map's codebook (false_codebook)")
    p.add_argument("--slip-luminaires", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--row-time-seeds", type=int, default=2, help="renders per row-time case (ratio x height)")
    p.add_argument("--hand-fixes", type=int, default=1, help="hand-held fixes per S2 point and rate (hand)")
    p.add_argument("--only", default="", help="comma list of s2,s1,strips,s5,timing,demo,demo_fast,demo_compact,"
                   "false,hunt,"
                   "slips,false_codebook,r15,s4,row_time,hand")
    a = p.parse_args()
    if set(a.r15_schedules.split(",")) - set(R15_SCHEDULES):
        p.error(f"--r15-schedules: choose from {', '.join(R15_SCHEDULES)}")
    kinds = tuple(a.false_kinds.split(","))
    if not set(kinds) <= set(FALSE_KINDS):
        p.error(f"--false-kinds: choose from {','.join(FALSE_KINDS)}")
    only = set(a.only.split(",")) if a.only else {"s2", "s1", "strips", "s5", "timing", "demo", "demo_fast",
                                                  "demo_compact", "false", "hunt", "slips", "false_codebook",
                                                  "r15", "s4", "row_time", "hand"}
    parts = {"timing": ("timing_one_core", bench_timing),
             "s5": ("s5", lambda: bench_s5(a.s5_photos, a.workers)),
             "s2": ("s2", lambda: bench_s2(a.s2_fixes, a.workers)),
             "strips": (a.strips_key, lambda: bench_strips(a.s1_samples, a.workers)),
             "s1": ("s1_image", lambda: bench_s1(a.s1_samples, a.workers)),
             "false": ("false_frames" + ("_long_burst" if a.false_long_burst else "")
                       + ("" if set(kinds) == set(FALSE_KINDS) else "_" + "_".join(kinds)),
                       lambda: bench_false(a.false_captures, a.workers, kinds=kinds, long_burst=a.false_long_burst)),
             "hunt": ("false_frames_hunt", lambda: bench_false_hunt(a.hunt_captures, a.workers)),
             "slips": ("false_frames_chip_slips", lambda: bench_slips(a.slip_luminaires, a.workers)),
             "false_codebook": ("false_frames_codebook", lambda: bench_false_codebook(a.codebook_captures,
                                                                                      a.workers)),
             "r15": ("r15_single_luminaire", lambda: bench_r15(a.r15_trials, a.workers,
                                                               tuple(a.r15_schedules.split(",")))),
             "demo": ("demo", lambda: bench_demo(a.demo_seeds)),
             "demo_fast": ("demo_fast_chips", lambda: bench_demo(a.demo_seeds, 72_727)),
             "demo_compact": ("demo_compact", lambda: bench_demo(a.demo_seeds, 72_727, (0, 9, 72_727, "compact"))),
             "s4": ("s4_image", lambda: bench_s4_image(a.s4_captures, a.workers)),
             "row_time": ("row_time", lambda: bench_row_time(a.row_time_seeds, a.workers)),
             "hand": ("hand_held", lambda: bench_hand(a.hand_fixes, a.workers))}
    res: dict = {}
    walls: dict = {}
    for name, (key, run) in parts.items():
        if name in only:
            t0 = time.time()
            res[key] = run()
            walls[key] = round(time.time() - t0, 1)
    # read the file again now: another run (`--only` another part) may have written it meanwhile
    old = json.loads(OUT.read_text()) if OUT.exists() else {}
    wall = old.get("wall_s_by_part", {})
    wall.update(walls)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"benchmark": "image", "machine": f"{platform.machine()}, {os.cpu_count()} cores "
                               "(shared)", "wall_s_by_part": wall, "results": {**old.get("results", {}), **res}},
                              indent=1))
    print(json.dumps(res, indent=1)[:4000])


if __name__ == "__main__":
    main()
