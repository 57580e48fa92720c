"""`make bench`: every benchmark, each writing its JSON under bench/results/, then a summary."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def run(script: str, *args: str) -> None:
    """Run one benchmark script with this interpreter; fail loudly."""
    path = HERE / script
    if not path.exists():
        print(f"bench: {script} not present, skipped")
        return
    print(f"bench: {script} {' '.join(args)}", flush=True)
    subprocess.run([sys.executable, str(path), *args], check=True, cwd=ROOT)


def main() -> None:
    """Run all benchmarks and print where their results are."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=10000, help="S1 samples for the positioning benchmark")
    args = parser.parse_args()
    run("protocol_bench.py")
    run("positioning_bench.py", "--samples", str(args.samples))
    run("integrity_bench.py")
    run("audit_bench.py")
    run("firmware_bench.py")
    run("gopa_image_bench.py")
    run("commission_bench.py")
    run("image_bench.py")
    size = ROOT / "firmware" / "build" / "size.json"
    if size.exists():
        (HERE / "results" / "firmware_size.json").write_text(size.read_text())
    run("readme_figures.py", "--write")  # README's and docs/positioning.md's figures from the new results
    for path in sorted((HERE / "results").glob("*.json")):
        print(f"bench: wrote {path.relative_to(ROOT)} ({len(json.loads(path.read_text()))} keys)")


if __name__ == "__main__":
    main()
