"""Site tools without a board: `arclight map export` (JSON map and PNG plan), and bad input to the commands of
issue 9 (non-JSON vector files, binary layouts, missing folders) answered with one line, exit 2, no traceback."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from arclight.cli import main

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_map_export_writes_the_map_and_a_floor_plan(tmp_path, capsys) -> None:
    layout = tmp_path / "site.toml"
    shutil.copy(DOCS / "site-layout.toml", layout)
    assert main(["map", "export", str(layout)]) == 0
    data = json.loads((tmp_path / "site-map.json").read_text())
    assert [lum["id"] for lum in data["luminaires"]] == list(range(201, 213))  # IDs are integers in maps as in layouts
    assert data["luminaires"][0]["mark_m"] == [0.25, 0.435, 2.84]
    png = (tmp_path / "site-plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000  # a drawn plan, not an empty canvas
    from arclight.positioning.map import load_map

    assert "212" in load_map(tmp_path / "site-map.json")


def test_the_csv_layout_in_docs_is_the_toml_one(tmp_path) -> None:
    from arclight.layout import load_layout

    a, b = load_layout(DOCS / "site-layout.toml"), load_layout(DOCS / "site-layout.csv")
    assert [p.settings for p in a.luminaires] == [p.settings.with_value("chunk", 2).with_value("burst", 1)
                                                  for p in b.luminaires]
    assert [p.room for p in a.luminaires] == [p.room for p in b.luminaires]


@pytest.mark.parametrize(("argv", "message"), [
    (["map", "export", "{dir}/bin.json"], "not a text file"),
    (["map", "export", "{dir}/missing.toml"], "cannot read"),
    (["map", "export", "{dir}"], "is a folder"),
    (["map", "export", "{docs}/site-layout.toml", "--png", "{dir}/no/plan.png"], "does not exist"),
    (["map", "export", "{docs}/site-layout.toml", "--json", "{dir}/no/map.json"], "does not exist"),
    (["map"], "arclight map export LAYOUT"),
    (["provision", "{dir}/bin.json", "--check"], "not a text file"),
    (["commission", "{dir}/bin.json", "--dry-run"], "not a text file"),
    (["status", "/dev/ttyNOPE"], "no port could be opened"),
    (["console", "/dev/ttyNOPE"], "cannot open /dev/ttyNOPE"),
])
def test_bad_input_gets_one_line_and_exit_2(tmp_path, capsys, argv, message) -> None:
    (tmp_path / "bin.json").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    args = [a.format(dir=tmp_path, docs=DOCS) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_vectors_check_names_a_file_that_is_not_json(tmp_path, capsys) -> None:
    from arclight.protocol import vectors

    vectors.write(tmp_path)
    (tmp_path / "crc.json").write_text("not json")
    (tmp_path / "frames.json").write_bytes(b"\x89PNG\x00\xff")
    assert main(["vectors", "--dir", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert "crc.json: not a vector file" in out and "frames.json: not a vector file" in out
