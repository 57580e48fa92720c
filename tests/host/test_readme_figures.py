"""README's figures table and docs/positioning.md's benchmark block are what bench/results/ holds."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "bench" / "readme_figures.py"


def test_generated_figures_match_the_bench_results():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_a_stale_figure_is_found(tmp_path):
    readme = (ROOT / "README.md").read_text()
    count = re.search(r"\| protocol test vectors \(host and firmware\) \| (\d+) cases", readme)
    assert "<!-- figures:begin -->" in readme and count, "no generated vector count in README"
    old = count.group(0)
    copy = tmp_path / "bench"
    copy.mkdir()
    script = copy / "readme_figures.py"
    # the same script run against a copy of the tree whose README holds an old figure
    (tmp_path / "README.md").write_text(readme.replace(old, old.replace(count.group(1), str(int(count.group(1)) - 3))))
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "positioning.md").write_text((ROOT / "docs" / "positioning.md").read_text())
    (tmp_path / "protocol").symlink_to(ROOT / "protocol")
    (copy / "results").symlink_to(ROOT / "bench" / "results")
    script.write_text(SCRIPT.read_text())
    proc = subprocess.run([sys.executable, str(script), "--check"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "README.md" in proc.stderr and "--write" in proc.stderr
