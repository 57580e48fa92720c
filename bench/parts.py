"""What the benchmarks made of parts share (integrity_bench, audit_bench): the --seed/--jobs/--only/--out
arguments, the parts asked for, and the results file merged into rather than replaced."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def parse_parts(ap: argparse.ArgumentParser, parts: tuple[str, ...], name: str, seed: int
                ) -> tuple[argparse.Namespace, set[str], dict]:
    """Add the shared arguments, parse; the namespace, the parts to run (all by default) and the results so
    far (results/NAME.json, or an empty one), which the parts run update."""
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--only", default="", help=f"comma list of {','.join(parts)} (default: all)")
    ap.add_argument("--out", type=Path, default=RESULTS / f"{name}.json")
    args = ap.parse_args()
    only = set(args.only.split(",")) if args.only else set(parts)
    if only - set(parts):
        ap.error(f"--only {args.only}: unknown part {', '.join(sorted(only - set(parts)))}; one of {', '.join(parts)}")
    out = json.loads(args.out.read_text()) if args.out.exists() else {"benchmark": name, "results": {}}
    return args, only, out
