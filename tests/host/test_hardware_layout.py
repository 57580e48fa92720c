"""hardware/luminaire.json agrees with SPEC §5: equal strips, constant flux across patterns, masks."""

from __future__ import annotations

import json

from arclight.protocol.schedule import PATTERN_MASKS


def test_layout_patterns_have_constant_flux(repo_root):
    layout = json.loads((repo_root / "hardware" / "luminaire.json").read_text())["layouts"][0]
    assert layout["code"] == 1
    leds = {c["channel"]: len(c["leds"]) for c in layout["channels"]}
    strips = [leds[k] for k in (1, 2, 3, 4)]
    assert len(set(strips)) == 1
    assert {k: tuple(v) for k, v in layout["patterns"].items()} == PATTERN_MASKS
    for mask in PATTERN_MASKS["st"]:
        assert mask & 1  # the body disc is always lit
    flux = {sum(leds[k] for k in range(5) if mask >> k & 1) for mask in PATTERN_MASKS["st"]}
    assert len(flux) == 1


def test_wiring_drawing_is_generated_from_the_data(repo_root):
    import importlib.util

    spec = importlib.util.spec_from_file_location("wiring", repo_root / "hardware" / "wiring.py")
    wiring = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(wiring)
    assert (repo_root / "hardware" / "WIRING.txt").read_text() == wiring.drawing(), "run python hardware/wiring.py"
    layout = json.loads((repo_root / "hardware" / "luminaire.json").read_text())["layouts"][0]
    drivers = sum(wiring.strings_per_channel(layout).values())
    bom = (repo_root / "hardware" / "bom.csv").read_text().splitlines()
    dd312 = next(line for line in bom if "DD312" in line.split(",")[2])
    assert int(dd312.split(",")[1]) == drivers
