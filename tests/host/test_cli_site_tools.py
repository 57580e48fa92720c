"""Site tools without a board: `arclight map export` (JSON map and PNG plan), and bad input to the commands of
issue 9 (non-JSON vector files, binary layouts, missing folders) answered with one line, exit 2, no traceback."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from arclight.cli import main

DOCS = Path(__file__).resolve().parents[2] / "docs"
SPEC = DOCS.parent / "protocol" / "SPEC.md"


def vocabulary_table(text: str) -> list[list[str]]:
    """The rows of the file/console vocabulary table (SPEC §6.4) in a Markdown text."""
    start = text.index("| quantity | files | console key |")
    rows = text[start:].split("\n\n", 1)[0].splitlines()
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows if not r.startswith("|---")]


def test_one_vocabulary_shared_by_spec_and_docs_and_spoken_by_the_files(tmp_path) -> None:
    from arclight.layout import ENTRY_KEYS, Planned, geometry, layout_map
    from arclight.positioning.map import map_from_dict
    from arclight.protocol.settings import Settings

    table = vocabulary_table(SPEC.read_text())
    assert vocabulary_table((DOCS / "site-layout.md").read_text()) == table  # one table, not two versions
    file_keys = [row[1].split("`")[1].split(" ")[0] for row in table[1:-1]]
    wire_keys = [[k.strip("`") for k in row[2].split(", ")] for row in table[1:-1]]
    assert file_keys == ["id", "centre_mm", "mark_mm", "radius_mm"]
    s = Settings(id=7, gx=1, gy=2, gz=3, mx=1, my=152, mz=3)
    assert list(geometry(s)) == file_keys and set(file_keys) <= set(ENTRY_KEYS)  # layouts and reports
    assert all(k in s.as_dict() for keys in wire_keys for k in keys)  # the console's keys
    written = layout_map([Planned(s)])["luminaires"][0]
    assert written == {"id": 7, "centre_mm": [1, 2, 3], "mark_mm": [1, 152, 3], "radius_mm": 150}
    again = map_from_dict({"luminaires": [written]}).to_dict()["luminaires"][0]
    assert {k: again[k] for k in file_keys} == written  # maps read and write the same names


def test_map_export_writes_the_map_and_a_floor_plan(tmp_path, capsys) -> None:
    layout = tmp_path / "site.toml"
    shutil.copy(DOCS / "site-layout.toml", layout)
    assert main(["map", "export", str(layout)]) == 0
    data = json.loads((tmp_path / "site-map.json").read_text())
    assert [lum["id"] for lum in data["luminaires"]] == list(range(201, 213))  # IDs are integers in maps as in layouts
    assert data["luminaires"][0]["mark_mm"] == [250, 435, 2840]  # the vocabulary of layouts (mm)
    png = (tmp_path / "site-plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20000  # a drawn plan, not an empty canvas
    from arclight.positioning.map import load_map

    assert "212" in load_map(tmp_path / "site-map.json")


def test_a_layout_is_a_map_for_every_command_that_takes_one(tmp_path, capsys) -> None:
    """`--map LAYOUT` (TOML, CSV, or JSON of the layout schema) is the map `map export` writes, sigma_mm and all:
    a site needs no exported map to plan, locate or audit."""
    from arclight.commands.captures import load_map_arg
    from arclight.positioning.map import load_map

    layout = tmp_path / "site.toml"
    layout.write_text((DOCS / "site-layout.toml").read_text().replace("[defaults]", "sigma_mm = 5\n\n[defaults]", 1))
    assert main(["map", "export", str(layout)]) == 0
    exported = load_map(tmp_path / "site-map.json").to_dict()
    assert load_map_arg(str(layout)).to_dict() == exported
    from arclight.layout import geometry, load_layout

    as_json = tmp_path / "site.json"
    site = load_layout(layout)
    as_json.write_text(json.dumps({"schema": "arclight.layout/1", "sigma_mm": 5,
                                   "luminaires": [geometry(p.settings) for p in site.luminaires]}))
    assert load_map_arg(str(as_json)).to_dict() == exported


def test_a_layout_states_how_well_its_positions_were_measured(tmp_path, capsys) -> None:
    """`sigma_mm` at the top (every luminaire) or per luminaire ([horizontal, vertical]) goes into the exported
    map, where the integrity monitor reads it; in a CSV it is a column (one number, empty: the layout's)."""
    from arclight.layout import LayoutError, load_layout
    from arclight.positioning.map import load_map

    text = (DOCS / "site-layout.toml").read_text()
    text = text.replace("[defaults]", "sigma_mm = 5\n\n[defaults]", 1).replace(
        'room = "lab-west"', 'room = "lab-west"\nsigma_mm = [2, 8]', 1)
    layout = tmp_path / "site.toml"
    layout.write_text(text)
    assert main(["map", "export", str(layout)]) == 0
    m = load_map(tmp_path / "site-map.json")
    assert m[201].sigma_m == (0.002, 0.008) and m[202].sigma_m == (0.005, 0.005)
    rows = (DOCS / "site-layout.csv").read_text().splitlines()
    csv = tmp_path / "site.csv"
    csv.write_text("\n".join([rows[0] + ",sigma_mm", rows[1] + ",2.5", *(r + "," for r in rows[2:])]) + "\n")
    got = load_layout(csv).luminaires
    assert got[0].sigma_m == (0.0025, 0.0025) and got[1].sigma_m is None
    layout.write_text(text.replace("sigma_mm = [2, 8]", "sigma_mm = [2, -8]"))
    with pytest.raises(LayoutError, match=r"site\.toml:\d+: luminaires\[0\]\.sigma_mm: expected the entry's accuracy"):
        load_layout(layout)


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
    (["map", "export", "{dir}/site.toml", "--png", "{dir}/bin.json"], "give a file name ending in .png"),
    (["map", "export", "{dir}/bin.json", "--json", "{dir}/bin.json"], "not a text file"),
    (["map", "export", "{dir}/site.toml", "--json", "{dir}/site.toml"], "is the layout itself"),
    (["map"], "arclight map export LAYOUT"),
    (["provision", "{dir}/bin.json", "--check"], "not a text file"),
    (["commission", "{dir}/bin.json", "--dry-run"], "not a text file"),
    (["status", "/dev/ttyNOPE"], "no port could be opened"),
    (["console", "/dev/ttyNOPE"], "cannot open /dev/ttyNOPE"),
])
def test_bad_input_gets_one_line_and_exit_2(tmp_path, capsys, argv, message) -> None:
    (tmp_path / "bin.json").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    shutil.copy(DOCS / "site-layout.toml", tmp_path / "site.toml")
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


def test_vectors_check_counts_the_cases_a_missing_or_bad_file_fails(tmp_path, capsys) -> None:
    """The count is of the reference's cases: an empty folder fails them all, a file that is not JSON fails
    all of its own, and a stored case the reference does not produce is counted apart."""
    import json

    from arclight.protocol import vectors

    ref = vectors.generate()
    total, crc = sum(len(c["cases"]) for c in ref.values()), len(ref["crc"]["cases"])
    assert main(["vectors", "--dir", str(tmp_path)]) == 1
    assert capsys.readouterr().out.splitlines()[-1] == f"0 passed, {total} failed"
    vectors.write(tmp_path)
    (tmp_path / "crc.json").write_text("not json")
    frames = json.loads((tmp_path / "frames.json").read_text())
    frames["cases"].append({**frames["cases"][0], "name": "bogus"})
    (tmp_path / "frames.json").write_text(json.dumps(frames))
    assert main(["vectors", "--dir", str(tmp_path)]) == 1
    last = capsys.readouterr().out.splitlines()[-1]
    assert last == f"{total - crc} passed, {crc} failed, 1 not in the reference"


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00", "é".encode("latin-1") * 8, b"[1, 2]", b"{"])
def test_encode_with_a_bad_settings_file_gives_one_line_and_exit_2(tmp_path, capsys, content) -> None:
    bad = tmp_path / "settings.json"
    bad.write_bytes(content)
    assert main(["encode", "--settings", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err and "codec" not in err, err


def test_load_layout_refuses_a_pipe_instead_of_waiting_for_a_writer(tmp_path):
    """The library, not only the CLI: reading a FIFO would block until something writes to it."""
    import os
    import threading

    from arclight.layout import LayoutError, load_layout

    fifo = tmp_path / "site.toml"
    os.mkfifo(fifo)
    raised: list[Exception] = []

    def read() -> None:
        try:
            load_layout(fifo)
        except Exception as exc:  # noqa: BLE001 - the test looks at which
            raised.append(exc)

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(5)
    if t.is_alive():  # blocked in open(): give it a writer so the thread ends, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        t.join(5)
        pytest.fail("load_layout blocked on a FIFO")
    assert len(raised) == 1 and isinstance(raised[0], LayoutError), raised
    assert "is a pipe (FIFO), not a layout file" in str(raised[0])
