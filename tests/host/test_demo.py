"""`arclight demo` runs the whole loopback for real and reports a fix from the decoded map."""

from __future__ import annotations

import json
import subprocess

from arclight.cli import main


def test_demo_decodes_every_visible_luminaire_and_fixes(repo_root, capsys):
    subprocess.run(["make", "-s", "-C", str(repo_root / "firmware"), "native"], check=True, capture_output=True)
    assert main(["demo", "--json", "--seed", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    seen = [r for r in out["luminaires"] if r["in_view"]]
    assert len(seen) >= 2 and all(r["match"] for r in seen)
    for fix in out["fixes"].values():
        assert fix["ok"] and fix["position_error_cm"] < 5.0
