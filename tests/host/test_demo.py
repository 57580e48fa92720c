"""`arclight demo` runs the whole loopback for real and reports a fix from the decoded map."""

from __future__ import annotations

import json

import pytest

from arclight.cli import main


@pytest.fixture(scope="module")
def built(sim_built, native_built):
    """The demo runs the simulated board or the native build."""


@pytest.mark.parametrize("firmware", ["sim", "native"])
def test_demo_decodes_every_visible_luminaire_and_fixes(built, capsys, firmware):
    assert main(["demo", "--json", "--seed", "3", "--firmware", firmware]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["firmware"] == firmware
    assert all(b == "ARCLIGHT BOOT fw=0.1.0 proto=1 settings=eeprom" for b in out["banners"])
    seen = [r for r in out["luminaires"] if r["in_view"]]
    assert len(seen) >= 2 and all(r["match"] for r in seen)
    for fix in out["fixes"].values():
        assert fix["ok"] and fix["position_error_cm"] < 5.0
