"""`arclight provision` and the Provisioner against the real firmware on the simulated board (sim://)."""

from __future__ import annotations

import json

import pytest

from arclight.board.ports import open_port
from arclight.cli import main
from arclight.protocol.settings import load_eeprom
from arclight.provisioning import LayoutError, Provisioner, ProvisionError, load_layout, parse_layout

LAYOUT = {"schema": "arclight.layout/1", "defaults": {"dim": 60},
          "luminaires": [{"id": 7, "centre_mm": [1000, 2000, 2800], "mark_mm": [1000, 2100, 2800],
                          "radius_mm": 100, "settings": {"chunk": 3}},
                         {"id": 8, "centre_mm": [3000, 2000, 2800], "mark_mm": [3000, 2100, 2800],
                          "radius_mm": 100}]}


def test_provision_writes_eeprom_and_a_second_run_writes_nothing(sim_built, tmp_path, capsys):
    layout = tmp_path / "site.json"
    layout.write_text(json.dumps(LAYOUT))
    ee = tmp_path / "ee.bin"
    url = f"sim://?eeprom={ee}"
    assert main(["provision", str(layout), "--id", "7", "--port", url]) == 0
    assert "> SAVE\n< OK SAVE slot=0 seq=1" in capsys.readouterr().out
    saved = load_eeprom(ee.read_bytes())
    assert saved is not None and saved[0] == load_layout(layout)[0]
    assert main(["provision", str(layout), "--id", "7", "--port", url]) == 0
    assert "SAVE" not in capsys.readouterr().out
    assert load_eeprom(ee.read_bytes())[2] == 1  # no second save


def test_a_refused_save_discards_the_changes_and_keeps_the_eeprom(sim_built, tmp_path):
    ee = tmp_path / "ee.bin"
    good = parse_layout(LAYOUT)[1]
    port = open_port(f"sim://?eeprom={ee}", timeout=5.0)
    try:
        prov = Provisioner(port)
        prov.apply(good)
        with pytest.raises(ProvisionError, match="refused `SAVE`: ERR 11.*previous settings"):
            prov.apply(good.with_value("radius", 300))  # M no longer on the rim: the board refuses
        assert prov.current() == good  # LOAD restored the saved settings
    finally:
        port.close()
    assert load_eeprom(ee.read_bytes())[0] == good


@pytest.mark.parametrize(("change", "message"), [
    ({"schema": "x"}, "schema: expected 'arclight.layout/1'"),
    ({"luminaires": []}, "luminaires: expected a non-empty list"),
    ({"defaults": {"dim": 0}}, r"luminaire 7 \(luminaires\[0\]\): dim: dim out of range 1..100"),
    ({"luminaires": [{"id": 7, "centre_mm": [0, 0], "mark_mm": [0, 1, 2], "radius_mm": 1}]},
     r"centre_mm: expected a list of 3 integers"),
    ({"luminaires": LAYOUT["luminaires"] + [LAYOUT["luminaires"][0]]}, r"duplicate luminaire id 7"),
    ({"defualts": {"dim": 40}}, r"unknown key 'defualts' \(known: schema, defaults, sigma_mm, luminaires\)"),
    ({"luminaires": [{**LAYOUT["luminaires"][1], "setings": {"dim": 40}}]}, r"unknown key 'setings'"),
    ({"luminaires": [{"centre_mm": [0, 0, 0], "mark_mm": [0, 100, 0], "radius_mm": 100}]}, r"missing id"),
    ({"luminaires": [{**LAYOUT["luminaires"][1], "id": "8"}]}, r"id: expected an integer 1..65534, got '8'"),
    ({"luminaires": [{**LAYOUT["luminaires"][1], "settings": {"gx": 5}}]}, r"give it as the luminaire's id"),
    ({"luminaires": [LAYOUT["luminaires"][1], {**LAYOUT["luminaires"][1], "id": 9}]}, r"same centre"),
    ({"luminaires": [LAYOUT["luminaires"][1], {**LAYOUT["luminaires"][1], "id": 9, "centre_mm": [3150, 2000, 2800],
                                               "mark_mm": [3150, 2100, 2800]}]}, r"8 and 9 overlap"),
    ({"luminaires": [{**LAYOUT["luminaires"][1], "mark_mm": [3000, 2200, 2800]}]}, r"mark M must lie on the rim"),
])
def test_bad_layouts_name_the_field_and_send_nothing(tmp_path, capsys, change, message):
    with pytest.raises(LayoutError, match=message):
        parse_layout({**LAYOUT, **change})
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**LAYOUT, **change}, indent=1))
    assert main(["provision", str(path), "--id", "7", "--port", "/dev/nonexistent"]) == 2
    err = capsys.readouterr().err
    assert "(nothing was sent)" in err and "Traceback" not in err


def test_map_out_is_the_positioning_map(tmp_path):
    from arclight.positioning.map import load_map

    path = tmp_path / "site.json"
    path.write_text(json.dumps(LAYOUT))
    assert main(["provision", str(path), "--check", "--map-out", str(tmp_path / "map.json")]) == 0
    m = load_map(tmp_path / "map.json")
    assert m["8"].radius_m == pytest.approx(0.1)
    before = path.read_bytes()
    assert main(["provision", str(path), "--check", "--map-out", str(path)]) == 2  # never onto the layout
    assert path.read_bytes() == before


TOML = """schema = "arclight.layout/1"
[defaults]
dim = 60

[[luminaires]]
id = 7
centre_mm = [1000, 2000, 2800]
mark_mm = [1000, 2100, 2800]
radius_mm = 100
room = "hall"
[luminaires.settings]
chunk = 3

[[luminaires]]
id = 8
centre_mm = [3000, 2000, 2800]
mark_mm = [3000, 2100, 2800]
radius_mm = 100
"""
CSV = """id,centre_x_mm,centre_y_mm,centre_z_mm,mark_x_mm,mark_y_mm,mark_z_mm,radius_mm,room,dim,chunk
7,1000,2000,2800,1000,2100,2800,100,hall,60,3
8,3000,2000,2800,3000,2100,2800,100,,60,
"""


def test_toml_json_and_csv_layouts_give_the_same_luminaires(tmp_path):
    (tmp_path / "a.toml").write_text(TOML)
    (tmp_path / "a.json").write_text(json.dumps(LAYOUT))
    (tmp_path / "a.csv").write_text(CSV)
    got = [load_layout(tmp_path / f"a.{ext}") for ext in ("toml", "json", "csv")]
    assert got[0] == got[1] == got[2]
    assert [s.id for s in got[0]] == [7, 8] and got[0][0].chunk == 3 and got[0][1].dim == 60


@pytest.mark.parametrize(("name", "text", "message"), [
    ("typo.toml", TOML.replace("[defaults]", "[defualts]"), r"typo.toml:2: unknown key 'defualts'"),
    ("typo2.toml", TOML.replace("[luminaires.settings]", "[luminaires.setings]"),
     r"typo2.toml:11: luminaires\[0\]: unknown key 'setings'"),
    ("noid.toml", TOML.replace("id = 8\n", ""), r"luminaires\[1\]: missing id"),
    ("bad.toml", "schema = ", r"bad.toml: not valid TOML"),
    ("bad.json", "{\n\"schema\": ", r"bad.json:2: not valid JSON"),
    ("col.csv", CSV.replace("room,dim", "room,dimm"), r"col.csv:1: unknown column 'dimm'"),
    ("row.csv", CSV.replace("8,3000", "8,3000x"), r"row.csv:3: .*centre_mm: expected a list of 3 integers"),
    ("bin.json", b"\x89PNG\r\n\x1a\n\x00\xff", r"bin.json: not a text file"),
])
def test_layout_file_errors_name_file_line_and_field(tmp_path, capsys, name, text, message):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(LayoutError, match=message):
        load_layout(path)
    assert main(["provision", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and name in err


def test_warnings_for_flicker_and_contrast_and_map_out_into_a_missing_folder(tmp_path, capsys):
    path = tmp_path / "site.json"
    path.write_text(json.dumps({**LAYOUT, "defaults": {"rate": 5000, "dim": 95}}))
    assert main(["provision", str(path), "--check"]) == 0
    out = capsys.readouterr().out
    assert "luminaire 7: rate 5000 chips/s is below 10000" in out and "dim 95 %" in out
    assert main(["provision", str(path), "--check", "--map-out", str(tmp_path / "nope" / "map.json")]) == 2
    assert "folder" in capsys.readouterr().err and not (tmp_path / "nope").exists()


def test_a_layout_at_a_fast_chip_rate_warns_where_the_fast_chip_rule_moves_the_dim(tmp_path, capsys):
    # SPEC §4 v1.2: above 50 000 chips/s a cut is kept in [80, P - 20] cycles; the console answers `warn=dim`
    path = tmp_path / "site.json"
    for dim, warned in ((10, True), (30, False), (50, False), (60, True)):
        path.write_text(json.dumps({**LAYOUT, "defaults": {"rate": 72727, "dim": dim}}))
        assert main(["provision", str(path), "--check"]) == 0
        assert ("the fast-chip rule moves" in capsys.readouterr().out) == warned
