"""The firmware builds for both boards within flash/RAM limits, and the pin map data and header agree."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from arclight_testkit.build import firmware_make

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
BUILD = FIRMWARE / "build"
PINS_JSON = ROOT / "hardware" / "pins.json"
PINS_H = FIRMWARE / "arclight_luminaire" / "src" / "board" / "pins.h"
PINS_PY = ROOT / "host" / "arclight" / "board" / "pins.py"


def _missing_toolchain() -> str | None:
    """Why the AVR build cannot run here, or None."""
    for tool in ("make", "avr-gcc", "avr-g++", "avr-gcc-ar", "avr-objcopy", "avr-size", "g++"):
        if shutil.which(tool) is None:
            return f"{tool} not installed (Debian: gcc-avr avr-libc binutils-avr g++ make; `make setup`)"
    if not Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h").is_file():
        return "Arduino AVR core not installed (Debian: arduino-core-avr; `make setup`)"
    return None


pytestmark = pytest.mark.skipif(_missing_toolchain() is not None, reason=str(_missing_toolchain()))


@pytest.fixture(scope="module")
def built() -> str:
    """Build both boards once; returns make's output."""
    return firmware_make("all").stdout


def test_both_boards_build(built: str) -> None:
    for board in ("uno", "nano"):
        elf = BUILD / board / "arclight_luminaire.elf"
        hex_ = BUILD / board / "arclight_luminaire.hex"
        assert elf.is_file() and hex_.is_file(), f"{board}: missing {elf} or {hex_}"
        assert hex_.stat().st_mtime >= elf.stat().st_mtime


def test_size_report_printed_and_within_limits(built: str) -> None:
    again = firmware_make("all").stdout  # up to date: still reports sizes
    for out in (built, again):
        for board in ("uno", "nano"):
            assert re.search(rf"SIZE \[{board}\] flash +\d+ / 16384 B .* RAM +\d+ static \+ +\d+ stack = +\d+ / 1024 B",
                             out), out
    size = json.loads((BUILD / "size.json").read_text())
    assert size["flash_limit_bytes"] == 16384 and size["ram_limit_bytes"] == 1024
    for board in ("uno", "nano"):
        entry = size["boards"][board]
        # Issue 10's targets: flash <= 85 % (room for the next feature), static RAM + measured stack <= 1 KB.
        assert 0 < entry["flash_bytes"] <= 0.85 * 16384, entry
        assert 200 < entry["stack_peak_bytes"] < 1024, entry  # measured, not a placeholder
        assert entry["ram_with_stack_bytes"] == entry["ram_bytes"] + entry["stack_peak_bytes"] <= 1024, entry


def test_boards_use_their_variant(built: str) -> None:
    # Uno = variants/standard, Nano = variants/eightanaloginputs (from the compilers' dependency files).
    for board, variant in (("uno", "standard"), ("nano", "eightanaloginputs")):
        dep = (BUILD / board / "sketch" / "arclight_luminaire.ino.d").read_text()
        assert f"variants/{variant}/pins_arduino.h" in dep, f"{board} not built against variants/{variant}"


def test_hex_has_no_simulation_sections(built: str) -> None:
    # Real images stay inside the 32 KB flash (no .mmcu at 0x910000, no EEPROM section).
    for board in ("uno", "nano"):
        upper = 0
        for line in (BUILD / board / "arclight_luminaire.hex").read_text().split():
            count, addr, rtype = int(line[1:3], 16), int(line[3:7], 16), int(line[7:9], 16)
            if rtype == 4:
                upper = int(line[9:13], 16) << 16
            if rtype == 0:
                assert upper + addr + count <= 0x8000, f"{board}: hex data at 0x{upper + addr:x}"


def test_pins_json_and_header_agree() -> None:
    pins = json.loads(PINS_JSON.read_text())
    header = PINS_H.read_text()
    defines = dict(re.findall(r"^#define (\w+) (\S+)", header, flags=re.M))
    assert int(defines["BOARD_CHANNEL_COUNT"]) == len(pins["channels"]) == 5
    mask = 0
    for ch in pins["channels"]:
        assert ch["port"] == "B"
        assert int(defines[f"BOARD_CH{ch['ch']}_BIT"]) == ch["bit"]
        assert ch["arduino"] == f"D{8 + ch['bit']}"  # PB0..PB4 = D8..D12
        mask |= 1 << ch["bit"]
    assert int(defines["BOARD_CHANNEL_MASK"], 16) == mask == 0x1F
    assert int(defines["BOARD_STATUS_LED_BIT"]) == pins["status_led"]["bit"] == 5
    assert int(defines["BOARD_WS2812_BIT"]) == pins["ws2812"]["bit"] == 7
    assert defines["BOARD_UART_BAUD"] == f"{pins['uart0']['baud']}UL"
    assert int(defines["BOARD_EN_ACTIVE_HIGH"]) == (1 if pins["en_polarity"] == "active_high" else 0)
    proc = subprocess.run([sys.executable, str(PINS_PY), "--check", str(PINS_H)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_pins_check_catches_a_stale_header(tmp_path: Path) -> None:
    stale = tmp_path / "pins.h"
    stale.write_text(PINS_H.read_text().replace("#define BOARD_CH2_BIT 2", "#define BOARD_CH2_BIT 6"))
    proc = subprocess.run([sys.executable, str(PINS_PY), "--check", str(stale)], capture_output=True, text=True)
    assert proc.returncode == 1
    assert "make -C firmware pins" in proc.stderr


def test_pins_json_validation_rejects_overlap(tmp_path: Path) -> None:
    pins = json.loads(PINS_JSON.read_text())
    pins["status_led"]["bit"] = 0  # on top of channel 0
    bad = tmp_path / "pins.json"
    bad.write_text(json.dumps(pins))
    proc = subprocess.run([sys.executable, str(PINS_PY), "--json", str(bad), "--check", str(PINS_H)],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "overlaps" in proc.stderr


def test_native_build_and_fifo_tests() -> None:
    firmware_make("native")
    test = BUILD / "native" / "test_chip_fifo"
    assert test.is_file()
    proc = subprocess.run([str(test)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "test_chip_fifo: ok" in proc.stdout, proc.stdout + proc.stderr


NATIVE_TESTS = sorted(p.stem for p in (FIRMWARE / "tests").glob("*.cpp"))


@pytest.mark.parametrize("name", NATIVE_TESTS)
def test_every_native_test_program_runs_and_passes(name: str) -> None:
    """Each firmware/tests/*.cpp is built by `make native` and run here (test_app_feeder was only built)."""
    firmware_make("native")
    program = BUILD / "native" / name
    assert program.is_file(), f"{program} was not built"
    proc = subprocess.run([str(program)], capture_output=True, text=True, timeout=300, cwd=ROOT)
    tail = proc.stdout.rstrip().splitlines()[-1] if proc.stdout.strip() else ""
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert re.search(r"(\b0 failed$)|(: ok$)", tail), f"{name}: no pass line at the end: {tail!r}"
