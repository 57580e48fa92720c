"""The stored vectors equal what the host reference produces, and the checker catches a change."""

from __future__ import annotations

import json
import shutil

from arclight.cli import main
from arclight.protocol import vectors


def test_stored_vectors_match_reference(repo_root):
    assert vectors.check(repo_root / "protocol" / "vectors") == []


def test_at_least_thirty_cases_and_every_kind_documented(repo_root):
    content = vectors.generate()
    cases = [c for f in content.values() for c in f["cases"]]
    assert len(cases) >= 30
    readme = (repo_root / "protocol" / "vectors" / "README.md").read_text()
    for kind in {c["kind"] for c in cases}:
        assert f"`{kind}`" in readme, f"kind {kind} not documented"


def test_check_detects_a_changed_case(tmp_path, repo_root, capsys):
    shutil.copytree(repo_root / "protocol" / "vectors", tmp_path / "v")
    path = tmp_path / "v" / "frames.json"
    data = json.loads(path.read_text())
    data["cases"][0]["expect"]["body_hex"] = "000000"
    path.write_text(json.dumps(data))
    assert main(["vectors", "--dir", str(tmp_path / "v")]) == 1
    assert "short-beacon-1 differs" in capsys.readouterr().out


def test_check_missing_dir_is_a_clear_error(tmp_path, capsys):
    assert main(["vectors", "--dir", str(tmp_path / "none")]) == 2
    assert "no vector directory" in capsys.readouterr().err


def test_crc_check_values():
    from arclight.protocol.crc import crc8, crc16

    assert crc8(b"123456789") == 0xF4
    assert crc16(b"123456789") == 0x29B1


def test_pattern_masks_have_one_source(repo_root):
    """hardware/luminaire.json's pattern masks (SPEC §5.2) are the ones the host and the firmware use."""
    import re

    from arclight.protocol.schedule import PATTERN_MASKS

    layout = json.loads((repo_root / "hardware" / "luminaire.json").read_text())["layouts"][0]
    declared = {k: tuple(v) for k, v in layout["patterns"].items()}
    header = (repo_root / "firmware" / "arclight_luminaire" / "src" / "protocol" / "schedule.h").read_text()
    fw = {name: int(value, 16) for name, value in re.findall(r"MASK_(ALL|A|B) = (0x[0-9A-Fa-f]+);", header)}
    assert declared == PATTERN_MASKS
    assert declared == {"all": (fw["ALL"],), "st": (fw["A"], fw["B"])}
