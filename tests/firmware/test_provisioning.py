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
    ({"defaults": {"dim": 0}}, r"luminaires\[0\]: dim: dim out of range 1..100"),
    ({"luminaires": [{"id": 7, "centre_mm": [0, 0], "mark_mm": [0, 1, 2], "radius_mm": 1}]},
     r"luminaires\[0\].centre_mm: expected a list of 3 integers"),
    ({"luminaires": LAYOUT["luminaires"] + [LAYOUT["luminaires"][0]]}, r"luminaires\[2\].id: duplicate"),
])
def test_bad_layouts_name_the_field_and_send_nothing(tmp_path, capsys, change, message):
    with pytest.raises(LayoutError, match=message):
        parse_layout({**LAYOUT, **change})
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**LAYOUT, **change}))
    assert main(["provision", str(path), "--id", "7", "--port", "/dev/nonexistent"]) == 2
    assert "(nothing was sent)" in capsys.readouterr().err


def test_map_out_is_the_positioning_map(tmp_path):
    from arclight.positioning.map import load_map

    path = tmp_path / "site.json"
    path.write_text(json.dumps(LAYOUT))
    assert main(["provision", str(path), "--check", "--map-out", str(tmp_path / "map.json")]) == 0
    m = load_map(tmp_path / "map.json")
    assert m["8"].radius_m == pytest.approx(0.1)
