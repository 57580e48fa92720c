"""The firmware's portable code built natively (tools/native_luminaire): provisioning, EEPROM persistence,
and its light program against the host reference, edge for edge (dimming and patterns included)."""

from __future__ import annotations

import pytest

from arclight.loopback import LoopbackError, NativeLuminaire
from arclight.protocol.schedule import cycle_chips, freq_edges, vpa_edges
from arclight.protocol.settings import Settings


@pytest.fixture(scope="module")
def built(native_built):
    return native_built / "tools" / "native_luminaire"


CASES = [
    Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150),
    Settings(id=40000, gx=-1250, gy=-30, gz=2840, mx=-1285, my=-30, mz=2840, radius=35, dim=25, chunk=3),
    Settings(id=9, dim=80, pattern="all", burst=1, chunk=8, rate=33333),
    Settings(id=5, dim=50, period=10, rate=20000),
]


@pytest.mark.parametrize("settings", CASES, ids=lambda s: f"id{s.id}")
def test_native_light_equals_reference(built, tmp_path, settings):
    board = NativeLuminaire(tmp_path / "ee.bin", built)
    transcript = board.provision(settings)
    assert transcript[-1][1].startswith("OK SAVE slot=0 seq=1")
    n = 3 * len(cycle_chips(settings))
    banner, edges = board.boot_edges(n)
    assert banner == "ARCLIGHT BOOT fw=0.1.0 proto=1 settings=eeprom"
    assert edges == vpa_edges(settings, n)


def test_frequency_beacon_equals_reference(built, tmp_path):
    s = Settings(mode="freq", freq=9400, dim=30)
    board = NativeLuminaire(tmp_path / "ee.bin", built)
    board.provision(s)
    _, edges = board.boot_edges(50)
    assert edges == freq_edges(s, 50)


def test_refused_setting_is_reported_and_nothing_saved(built, tmp_path):
    board = NativeLuminaire(tmp_path / "ee.bin", built)
    with pytest.raises(LoopbackError, match="refused `SAVE`: ERR 11"):
        board.provision(Settings(radius=90))
    banner, _ = board.boot_edges(10)
    assert banner.endswith("settings=defaults")
