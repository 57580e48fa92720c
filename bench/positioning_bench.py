"""Positioning benchmark (make bench): S1 at --samples, published V-PA and arclight ML, JSON to
bench/results/positioning.json. Metrics as in ../shared/notes/benchmarks.md."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def main() -> int:
    """Run S1 (full circles) and S1 arcs (semicircles), print and write the summary."""
    from arclight.studies import s1
    from arclight.studies.scenes import S1Params

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=10000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "positioning.json")
    args = ap.parse_args()
    cases = [
        s1.Case("S1:vpca", S1Params(), "vpca"),
        s1.Case("S1:vpa", S1Params(), "vpa"),
        s1.Case("S1:ml", S1Params(), "ml"),
        s1.Case("S1-semicircle:oavpa", S1Params(arcs="semicircle"), "oavpa"),
        s1.Case("S1-semicircle:ml", S1Params(arcs="semicircle"), "ml"),
    ]
    t0 = time.perf_counter()
    res = s1.run_cases(cases, args.samples, args.seed, args.jobs, progress=True)
    for r in res.values():
        r.pop("cdf", None)
    out = {
        "benchmark": "positioning",
        "samples": args.samples,
        "seed": args.seed,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "wall_s": time.perf_counter() - t0,
        "results": res,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    for k, r in res.items():
        print(
            f"{k:22s} p50 {r.get('p50_cm', float('nan')):6.2f}  p90 {r.get('p90_cm', float('nan')):6.2f} cm"
            f"  >50cm {r.get('share_gt_50cm', float('nan')):.4f}  fail {r['failures']}"
            f"  {r.get('ms_per_fix_median', float('nan')):.2f} ms  (scene wall {r['wall_s']:.0f} s)"
        )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
