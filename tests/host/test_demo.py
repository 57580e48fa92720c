"""`arclight demo` runs the whole loopback for real, through rendered images, and reports a fix."""

from __future__ import annotations

import json

import pytest

from arclight.cli import main


@pytest.fixture(scope="module")
def built(sim_built, native_built):
    """The demo runs the simulated board or the native build."""


def test_demo_prints_the_chain_on_the_simulated_board(built, capsys):
    """What `make demo` shows: each stage in words, from the real ELF's console to the fix (no traceback)."""
    assert main(["demo", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "luminaire 101: id=101, gx=2000, gy=2000, mx=2000, my=2150, burst=1; SAVE -> OK SAVE" in out
    assert out.count("reboot: ARCLIGHT BOOT fw=0.1.0 proto=1 settings=eeprom") == 4
    assert "   ml   position" in out and "error 0." in out


@pytest.mark.parametrize("firmware", ["sim", "native"])
def test_demo_identifies_every_visible_luminaire_and_fixes(built, capsys, tmp_path, firmware):
    save = ["--save", str(tmp_path / "caps")] if firmware == "native" else []
    assert main(["demo", "--json", "--seed", "3", "--firmware", firmware, *save]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["firmware"] == firmware
    assert all(b == "ARCLIGHT BOOT fw=0.1.0 proto=1 settings=eeprom" for b in out["banners"])
    seen = [r for r in out["luminaires"] if r["in_view"]]
    assert len(seen) >= 2
    for r in seen:
        assert r["decoded_id"] == r["id"]  # the ID came out of the fringes of the rendered images
        assert r["match"] or r["decoded_G_mm"] is None  # a record, when complete, is the one sent
        assert r["rim_error_px"] < 0.5 and r["G_error_px"] < 1.0
    for fix in out["fixes"].values():
        assert fix["ok"] and fix["position_error_cm"] < 1.0
    if save:
        names = sorted(p.name for p in (tmp_path / "caps").iterdir())
        assert "decoded-overlay.png" in names and "capture-000-long.png" in names
        assert "capture-001-short.json" in names


def test_demo_refuses_a_tiny_capture_budget(capsys):
    assert main(["demo", "--max-captures", "2"]) == 2
    assert "at least 6" in capsys.readouterr().err


def test_demo_at_the_fast_chip_rate_reads_every_record(built, capsys):
    """SPEC §1.2 v1.2: provisioned at 72 727 chips/s (1.375 rows per chip on the S2 camera) the luminaires in
    view give their IDs and whole records from the fringes, and the fix uses them."""
    assert main(["demo", "--json", "--seed", "1", "--firmware", "native", "--rate", "72727"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rate"] == 72_727  # what the luminaires were provisioned with
    seen = [r for r in out["luminaires"] if r["in_view"]]
    assert len(seen) >= 2 and all(r["decoded_id"] == r["id"] and r["match"] for r in seen)
    assert all(fix["ok"] and fix["position_error_cm"] < 1.0 for fix in out["fixes"].values())


def test_demo_refuses_a_chip_rate_outside_the_protocol(capsys):
    assert main(["demo", "--rate", "80000"]) == 2
    assert "1000..72727" in capsys.readouterr().err
