"""Integrity benchmark (make bench): the integrity study (S1 and the dense room at observation level, and S1
rendered and decoded from images, one luminaire's map entry moved 0-100 cm), the bound on detecting small
shifts in S1 (what any test could do), the monitor's added time per fix in one process, and fixes on maps as
measured (every entry a few mm off, the map error allowed for or not: part map-error), JSON to
bench/results/integrity.json."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np


def added_ms(samples: int, seed: int, repeats: int = 3) -> dict:
    """The time locate_checked adds to locate ('ml', honest scenes: S1 full circles and semicircles, the
    dense room with three to six luminaires in view) and the consistency test alone (assess), in this one
    process (run it under `taskset -c 0`), with the load average and the cores it may use. Each scene is
    timed `repeats` times, interleaved, and its minima are kept: on a shared machine another job's slice
    lands in one call or the other, and a difference of two single calls is mostly that. The outline fits'
    cache is cleared before each locate, as a new capture finds it."""
    from arclight.positioning import locate, locate_checked
    from arclight.positioning.integrity import _free_fit_of, assess
    from arclight.studies.integrity import sample as dense_or_s1
    from arclight.studies.scenes import S1Params, s1_sample

    out = {}
    for case in ("full", "semicircle", "dense"):
        n = samples if case != "dense" else max(samples // 3, 1)
        load0 = os.getloadavg()[0]
        scenes = [dense_or_s1("dense", seed, i) if case == "dense" else s1_sample(seed, i, S1Params(arcs=case))
                  for i in range(n)]
        plain, checked, alone = [], [], []
        for s in scenes:
            t = np.empty((repeats, 3))
            for k in range(repeats):
                _free_fit_of.cache_clear()
                t0 = time.perf_counter()
                fix = locate("ml", s.obs, s.lum_map)
                t1 = time.perf_counter()
                assess(fix, s.obs, s.lum_map)
                t2 = time.perf_counter()
                _free_fit_of.cache_clear()
                t3 = time.perf_counter()
                locate_checked("ml", s.obs, s.lum_map)
                t[k] = (t1 - t0, t2 - t1, time.perf_counter() - t3)
            plain.append(t[:, 0].min())
            alone.append(t[:, 1].min())
            checked.append(t[:, 2].min())
        added = 1e3 * (np.array(checked) - np.array(plain))
        out[case] = {
            "samples": n,
            "repeats": repeats,
            "locate_ms_median": float(1e3 * np.median(plain)),
            "locate_checked_ms_median": float(1e3 * np.median(checked)),
            "added_ms_median": float(np.median(added)),
            "added_ms_mean": float(np.mean(added)),
            "added_ms_p90": float(np.percentile(added, 90)),
            "assess_ms_median": float(1e3 * np.median(alone)),
            "assess_ms_mean": float(1e3 * np.mean(alone)),
            "assess_ms_p90": float(1e3 * np.percentile(alone, 90)),
            "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],  # before, after
            "cores_allowed": len(os.sched_getaffinity(0)),
        }
    return out


PARTS = ("timing", "study", "image", "bound", "estimators", "radius", "map-error")


def main() -> int:
    """Run the parts asked for (all by default), merge them into the results file, print the summary."""
    from parts import parse_parts

    from arclight.studies import integrity

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=500, help="samples per shift (honest scenes: 5x)")
    ap.add_argument("--image-samples", type=int, default=1000, help="rendered S1 poses (each checked at every shift)")
    ap.add_argument("--bound-samples", type=int, default=500, help="S1 samples for the detection and estimator bounds")
    ap.add_argument("--radius-samples", type=int, default=200, help="samples per radius or shift fault and scene")
    ap.add_argument("--timing-samples", type=int, default=300)
    ap.add_argument("--map-error-samples", type=int, default=200,
                    help="samples per map error and shift (honest scenes: 5x), each scene")
    args, only, out = parse_parts(ap, PARTS, "integrity", seed=1)
    t0 = time.perf_counter()
    if "timing" in only:
        out["timing_one_process"] = added_ms(args.timing_samples, args.seed)
    if "study" in only:
        out["results"] = {k: v for k, v in out["results"].items() if v["scene"] == "s1-image"}
        out["results"].update(integrity.run_study(args.samples, args.seed, args.jobs, progress=True, image_samples=0))
        out["samples"] = args.samples
    if "image" in only:
        out["results"] = {k: v for k, v in out["results"].items() if v["scene"] != "s1-image"}
        out["results"].update(integrity.run_image_study(args.image_samples, args.seed, args.jobs, progress=True))
        out["image_samples"] = args.image_samples
    if "bound" in only:
        out["s1_detection_bound"] = integrity.run_detection_bound(args.bound_samples, args.seed, args.jobs, True)
    if "radius" in only:
        out["radius_faults"] = integrity.run_radius_study(args.radius_samples, args.seed, args.jobs, True)
    if "map-error" in only:
        out["map_error"] = integrity.run_map_error_study(args.map_error_samples, args.seed, args.jobs, True)
        out["map_error_samples"] = args.map_error_samples
    if "estimators" in only:
        out["s1_estimator_bound"] = integrity.run_estimator_bound(args.bound_samples, args.seed, args.jobs, True)
    out.update(seed=args.seed, machine={"cpus": os.cpu_count(), "python": platform.python_version(),
                                        "note": "a shared 2-core machine: times are upper bounds"})
    out[f"wall_s_{'_'.join(sorted(only))}"] = time.perf_counter() - t0
    out["targets"] = integrity.targets(out["results"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(integrity.table(out["results"]))
    print(integrity.alert_table(out["results"]))
    if "map_error" in out:
        print(integrity.map_error_table(out["map_error"]))
    for arcs, t in out.get("timing_one_process", {}).items():
        print(f"{arcs}: integrity adds {t['added_ms_median']:.2f} ms median ({t['added_ms_mean']:.2f} mean) per fix; "
              f"assess {t['assess_ms_median']:.2f} median, {t.get('assess_ms_p90', float('nan')):.2f} p90; "
              f"load {t.get('load_average_1min', '?')}, {t.get('cores_allowed', '?')} core(s)")
    for shift, b in out.get("s1_detection_bound", {}).items():
        print(f"S1 {shift}: fixes > 5 cm off {b['fix_gt_5cm']:.3f}; accepted > 5 cm off: the monitor's test "
              f"{b['accepted_gt_5cm_glrt']:.3f}, any test at p_fa 1e-3 >= {b['accepted_gt_5cm_bound_0.001']:.3f}")
    est = out.get("s1_estimator_bound", {})
    if est:
        print(f"S1 estimators ({est['samples']} samples; honest sigma ML {est['sigma_ml_cm_median']:.2f} cm, "
              f"slope-1/2 fix {est['sigma_half_cm_median']:.2f} cm; ML's largest slope, median "
              f"{est.get('slope_ml_max_median', float('nan')):.2f}): accepted > 5 cm off, both hypotheses")
    for shift, e in ((k, v) for k, v in est.items() if k.startswith("shift=")):
        print(f"  {shift}: ML {e['misleading_ml']:.4f}, slope-1/2 {e['misleading_half']:.4f}, "
              f"shrunk {e['misleading_shrunk']:.4f}, any fix and test >= {e['misleading_any_bound']:.4f}")
    for case, r in out.get("radius_faults", {}).items():
        med = r["radius_error_cm_median"]
        print(f"{case}: flagged {r['flagged']:.3f}, the faulty luminaire's radius named {r['radius_named_right']:.3f}"
              f" (another's {r['radius_named_other']:.3f}), excluded right {r['excluded_right']:.3f}, accepted > 5 cm "
              f"{r['accepted_gt_5cm']:.3f}, radius error median {'-' if med is None else f'{med:.2f} cm'}")
    print(f"targets: {out['targets']['met']}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
