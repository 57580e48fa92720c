"""Image-level benchmarks (issue 7): S2 end to end from rendered images, S1 rendered at 640 x 480, S5
frequency-beacon photos (JPEG), decode time per capture, and `arclight demo` over seeds.

    python bench/image_bench.py [--s2-fixes 1] [--s1-samples 200] [--s5-photos 30] [--demo-seeds 20]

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
from arclight.capture.session import CapturePlan, capture_session, encode_image, receive  # noqa: E402
from arclight.commands.render import build_scene, pose_from_args  # noqa: E402
from arclight.light.waveform import transmission_waveform  # noqa: E402
from arclight.positioning import locate  # noqa: E402
from arclight.receiver.image.load import load_image  # noqa: E402
from arclight.receiver.image.pipeline import (  # noqa: E402
    Capture,
    ImageReceiver,
    ReceiverParams,
    identify_frequencies,
)
from arclight.studies.sites import map_from_settings  # noqa: E402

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
    rx = receive(cam, caps)
    obs, report = rx.observations()
    fix = locate("ml", obs, lum_map)
    t2 = time.perf_counter()
    in_view = sum(d["whole"] for d in caps[0].truth)
    wrong = [lo.id for lo in obs.luminaires
             if np.linalg.norm(lo.points_px.get("G", lo.contour_px.mean(0)) -
                               next(d["G_px"] for d in caps[0].truth if d["id"] == lo.id)) > 20]
    return {"tilt": tilt, "point": k, "ok": bool(fix.ok), "reason": fix.reason,
            "error_cm": float(np.linalg.norm(fix.t_c_w - t) * 100) if fix.ok else None,
            "identified": len(obs.luminaires), "in_view": int(in_view), "wrong_ids": wrong,
            "render_s": t1 - t0, "receive_locate_s": t2 - t1, "captures": len(caps)}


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


def s1_image_sample(i: int) -> dict:
    """One S1 pose rendered at 640 x 480 (firmware light, 10 us rows): 3 pairs + 9 fringe captures."""
    from arclight.loopback import site
    from arclight.studies.scenes import s1_sample

    sample = s1_sample(11, i)
    cam = preset("s1")
    rng = np.random.default_rng([1, i])
    sent = site()
    lum_map = map_from_settings(sent)
    scene = Scene(tuple(SceneLuminaire(lum_map[str(s.id)], transmission_waveform(s), t_offset_s=rng.uniform(0, 1))
                        for s in sent))
    caps = capture_session(cam, scene, sample.R_c_w, sample.t_c_w, CapturePlan(pairs=3, singles=9), rng)
    rx = receive(cam, caps)
    obs, _ = rx.observations()
    fix = locate("ml", obs, lum_map)
    fix_obs = locate("ml", sample.obs, sample.lum_map)
    return {"ok": bool(fix.ok), "reason": fix.reason, "identified": len(obs.luminaires),
            "error_cm": float(np.linalg.norm(fix.t_c_w - sample.t_c_w) * 100) if fix.ok else None,
            "obs_level_error_cm": float(np.linalg.norm(fix_obs.t_c_w - sample.t_c_w) * 100) if fix_obs.ok else None}


def bench_s1(samples: int, workers: int) -> dict:
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(s1_image_sample, range(samples)), total=samples, desc="S1 images"))
    img = _summary([r["error_cm"] for r in rows if r["ok"]], sum(not r["ok"] for r in rows))
    img["reasons"] = sorted({r["reason"] for r in rows if not r["ok"]})
    both = [r for r in rows if r["ok"] and r["obs_level_error_cm"] is not None]
    return {"samples": samples, "image": img,
            "observation_level_same_poses": _summary([r["obs_level_error_cm"] for r in rows
                                                      if r["obs_level_error_cm"] is not None], 0),
            "image_vs_observation_p90_on_fixed": {
                "image": round(float(np.percentile([r["error_cm"] for r in both], 90)), 3) if both else None,
                "observation": round(float(np.percentile([r["obs_level_error_cm"] for r in both], 90)), 3)
                if both else None}}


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


def bench_timing() -> dict:
    """Decode time per capture on one core (median of 10), and a 33 MP JPEG read + decode."""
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
        ts, tr, tk = [], [], []
        tracked = ImageReceiver(ReceiverParams(sequence_detector=False))
        for k in range(10):
            t0 = time.perf_counter()
            r = render(cam, scene, R, t, Exposure(k / 30, 10e-6), rng)
            t1 = time.perf_counter()
            receive(cam, [r])
            t2 = time.perf_counter()
            receive(cam, [r], tracked)
            tr.append(t2 - t1)
            tk.append(time.perf_counter() - t2)
            ts.append(t1 - t0)
        out[name] = {"decode_ms_median_new_luminaires": round(1e3 * float(np.median(tr)), 2),
                     "decode_ms_median_known_luminaires": round(1e3 * float(np.median(tk)), 2),
                     "render_ms_median": round(1e3 * float(np.median(ts)), 2)}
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


def bench_demo(seeds: int) -> dict:
    """`arclight demo --firmware native` over seeds 1..N: a fix or a reason on every seed."""
    from arclight.loopback import run_loopback

    rows = []
    for seed in tqdm(range(1, seeds + 1), desc="demo seeds"):
        t0 = time.perf_counter()
        res = run_loopback(seed=seed, firmware="native")
        fix = res.fixes.get("ml")
        stages = {k: v["stage"] for k, v in res.decoded.items()}
        rows.append({"seed": seed, "fix": bool(fix and fix.ok), "s": round(time.perf_counter() - t0, 2),
                     "error_cm": round(float(np.linalg.norm(fix.t_c_w - res.t_true) * 100), 3)
                     if fix and fix.ok else None, "stages": stages,
                     "records": sum(1 for v in res.decoded.values() if v.get("record") is not None)})
    return {"seeds": seeds, "fixes": sum(r["fix"] for r in rows), "rows": rows,
            "max_s": max(r["s"] for r in rows)}


def _false_chunk(args: tuple[int, int]) -> dict:
    """Row signals that carry no frame of the luminaire: noise, mains flicker and ambient, other lamps'
    square waves; through the image receiver's fringe decoding (every clock and equaliser it tries)."""
    from arclight.receiver.image.pipeline import decode_fringes

    seed, n = args
    rng = np.random.default_rng([77, seed])
    shutter = preset("s2").shutter
    counts = {"noise": 0, "flicker": 0, "square": 0}
    frames = dict.fromkeys(counts, 0)
    for i in range(n):
        kind = ("noise", "flicker", "square")[i % 3]
        rows = int(rng.integers(100, 601))
        t = np.arange(rows) * shutter.row_time_s + rng.uniform(0, 1)
        x = rng.normal(0, rng.uniform(0.5, 5), rows) + 50
        if kind == "flicker":
            x += 40 * (1 + np.sin(2 * np.pi * 100 * t)) + 20 * np.sin(2 * np.pi * rng.uniform(500, 20000) * t)
        elif kind == "square":
            x += 100 * ((t * rng.uniform(500, 20000)) % 1 < rng.uniform(0.2, 0.8))
        dec = decode_fringes(x, shutter)
        counts[kind] += 1
        frames[kind] += len(dec.frames)
    return {"captures": counts, "frames_accepted": frames}


def bench_false(n: int, workers: int) -> dict:
    chunks = [(k, n // 20) for k in range(20)]
    with Pool(workers) as pool:
        rows = list(tqdm(pool.imap(_false_chunk, chunks), total=len(chunks), desc="false frames"))
    out = {"captures": {}, "frames_accepted": {}}
    for r in rows:
        for key in ("captures", "frames_accepted"):
            for k, v in r[key].items():
                out[key][k] = out[key].get(k, 0) + v
    out["note"] = ("row signals of noise, 100 Hz flicker with a tone, and other lamps' square waves (100-600 rows), "
                   "through every chip clock and equaliser the image receiver tries")
    return out


def main() -> None:
    """Run the image benchmarks and write bench/results/image.json."""
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--s2-fixes", type=int, default=1)
    p.add_argument("--s1-samples", type=int, default=200)
    p.add_argument("--s5-photos", type=int, default=30)
    p.add_argument("--demo-seeds", type=int, default=20)
    p.add_argument("--false-captures", type=int, default=100_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--only", default="", help="comma list of s2,s1,s5,timing,demo,false")
    a = p.parse_args()
    only = set(a.only.split(",")) if a.only else {"s2", "s1", "s5", "timing", "demo", "false"}
    old = json.loads(OUT.read_text()) if OUT.exists() else {}
    res = old.get("results", {})
    t0 = time.time()
    if "timing" in only:
        res["timing_one_core"] = bench_timing()
    if "s5" in only:
        res["s5"] = bench_s5(a.s5_photos, a.workers)
    if "s2" in only:
        res["s2"] = bench_s2(a.s2_fixes, a.workers)
    if "s1" in only:
        res["s1_image"] = bench_s1(a.s1_samples, a.workers)
    if "false" in only:
        res["false_frames"] = bench_false(a.false_captures, a.workers)
    if "demo" in only:
        res["demo"] = bench_demo(a.demo_seeds)
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps({"benchmark": "image", "machine": f"{platform.machine()}, {os.cpu_count()} cores "
                               "(shared)", "wall_s": round(time.time() - t0, 1), "results": res}, indent=1))
    print(json.dumps(res, indent=1)[:4000])


if __name__ == "__main__":
    main()
