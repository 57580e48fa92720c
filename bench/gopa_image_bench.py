"""GOPA image benchmark (make bench): S3 rendered as colour captures, decoded by the colour receiver, published
GOPA and gopa-ml per case beside the observation-level S3 on the same poses; JSON to bench/results/gopa_image.json.
Cases: the paper's Table II (2-D, 3-D level, azimuth, azimuth + tilt to 35 deg), the tilted case on a Bayer
sensor and saved as JPEG, and the level case at the BOM's former 30 mm LED pitch."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def main() -> int:
    """Run every case, print one line per case and algorithm, write the JSON."""
    from arclight.studies import s3_image

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=300, help="samples per case")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "gopa_image.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    res = s3_image.run_study(args.samples, args.seed, args.jobs, progress=True)
    out = {"benchmark": "gopa_image (S3 at image level)", "samples": args.samples, "seed": args.seed,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
           "wall_s": time.perf_counter() - t0, "results": res}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    nan = float("nan")
    for name, r in res.items():
        e = r["led_err_px"] or {}
        print(f"{name:24s} identified {r['identified_share']:.3f}  wrong IDs {r['wrong_ids']}  LED error mean "
              f"{e.get('mean', nan):.3f} p95 {e.get('p95', nan):.3f} px  decode {r['decode_ms_median']:.1f} ms")
        for alg in ("gopa", "gopa-ml"):
            im, ob = r[f"image:{alg}"], r[f"observation:{alg}"]
            print(f"  {alg:8s} mean image {im.get('mean_cm', nan):6.2f} cm (p90 {im.get('p90_cm', nan):6.2f}, "
                  f"fail {im['failures']})  observation {ob.get('mean_cm', nan):6.2f} cm  "
                  f"paper {r['paper_hardware_mean_cm']:.2f} cm")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
