"""Map audit benchmark (make bench): S1 surveys of 5, 10 and 20 poses against a map with one entry moved
0-100 cm (`studies.audit`): the right entry named and placed, called ambiguous, missed, a wrong one named,
false alarms on honest maps, and fresh fixes on the corrected map; JSON to bench/results/audit.json."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path


def main() -> int:
    """Run the study, write the results file, print the table."""
    from arclight.studies import audit

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=100,
                    help=f"surveys per size and shift (honest maps: {audit.HONEST_FACTOR}x)")
    ap.add_argument("--poses", default=",".join(map(str, audit.SURVEY_POSES)), help="survey sizes, comma list")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "audit.json")
    args = ap.parse_args()
    t0 = time.perf_counter()
    poses = tuple(int(x) for x in args.poses.split(","))
    results = audit.run_study(args.samples, args.seed, args.jobs, progress=True, poses=poses)
    out = {"benchmark": "audit", "results": results, "samples": args.samples, "seed": args.seed,
           "honest_factor": audit.HONEST_FACTOR, "fresh_fixes_per_survey": audit.FRESH_FIXES,
           "wall_s": time.perf_counter() - t0,
           "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                       "note": "a shared 2-core machine: times are upper bounds"}}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(audit.table(results))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
