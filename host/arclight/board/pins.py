"""The luminaire pin map: hardware/pins.json is the source, src/board/pins.h is generated from it.

Standard library only, so the firmware Makefile can run it as a plain script
(`python3 host/arclight/board/pins.py --check firmware/.../pins.h`) without the package installed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[3]
PINS_JSON = REPO_ROOT / "hardware" / "pins.json"
PINS_HEADER = REPO_ROOT / "firmware" / "arclight_luminaire" / "src" / "board" / "pins.h"


class PinMapError(ValueError):
    """The pin map is inconsistent (overlapping pins, wrong port, missing field)."""


def load(path: Path = PINS_JSON) -> dict[str, Any]:
    """Read and validate the pin map so every consumer sees the same checked data."""
    try:
        pins = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PinMapError(f"cannot read pin map {path}: {exc}") from exc
    validate(pins)
    return pins


def validate(pins: dict[str, Any]) -> None:
    """Check the invariants the firmware relies on (one PORTB write drives every channel)."""
    for key in ("schema", "mcu", "channel_port", "channels", "status_led", "ws2812", "uart0", "en_polarity"):
        if key not in pins:
            raise PinMapError(f"pins.json: missing field '{key}'")
    if pins["mcu"] != "atmega328p":
        raise PinMapError(f"pins.json: mcu must be atmega328p, got {pins['mcu']!r}")
    if pins["en_polarity"] not in ("active_high", "active_low"):
        raise PinMapError("pins.json: en_polarity must be 'active_high' or 'active_low'")
    chans = pins["channels"]
    if [c["ch"] for c in chans] != list(range(len(chans))):
        raise PinMapError("pins.json: channels must be listed as ch 0, 1, 2, ... in order")
    port = pins["channel_port"]
    used: set[tuple[str, int]] = set()
    for c in chans:
        if c["port"] != port:
            raise PinMapError(f"pins.json: channel {c['ch']} is on port {c['port']}, all must be on {port}")
        if not 0 <= int(c["bit"]) <= 5:
            raise PinMapError(f"pins.json: channel {c['ch']} bit {c['bit']} outside PB0..PB5 (PB6/7 = crystal)")
        pin = (c["port"], int(c["bit"]))
        if pin in used:
            raise PinMapError(f"pins.json: pin P{pin[0]}{pin[1]} used twice")
        used.add(pin)
    for name in ("status_led", "ws2812"):
        pin = (pins[name]["port"], int(pins[name]["bit"]))
        if pin in used:
            raise PinMapError(f"pins.json: {name} pin P{pin[0]}{pin[1]} overlaps another pin")
        used.add(pin)


def channel_mask(pins: dict[str, Any]) -> int:
    """Bit mask of the LED channel pins within their port."""
    mask = 0
    for c in pins["channels"]:
        mask |= 1 << int(c["bit"])
    return mask


def render_header(pins: dict[str, Any]) -> str:
    """Render src/board/pins.h from the pin map (deterministic, so the build can compare bytes)."""
    lines = [
        "// GENERATED from hardware/pins.json by host/arclight/board/pins.py -- do not edit by hand.",
        "// Regenerate: make -C firmware pins      Check: make -C firmware pins-check (part of every build)",
        "#pragma once",
        "",
        f"#define BOARD_PIN_MAP_SCHEMA \"{pins['schema']}\"",
        f"#define BOARD_CHANNEL_COUNT {len(pins['channels'])}",
        f"#define BOARD_CHANNEL_PORT_LETTER '{pins['channel_port']}'",
    ]
    for c in pins["channels"]:
        lines.append(
            f"#define BOARD_CH{c['ch']}_BIT {c['bit']}  // {c['arduino']} = P{c['port']}{c['bit']}: {c['drives']}"
        )
    lines += [
        f"#define BOARD_CHANNEL_MASK 0x{channel_mask(pins):02X}",
        f"#define BOARD_STATUS_LED_BIT {pins['status_led']['bit']}  // {pins['status_led']['arduino']} = "
        f"P{pins['status_led']['port']}{pins['status_led']['bit']}",
        f"#define BOARD_WS2812_BIT {pins['ws2812']['bit']}  // {pins['ws2812']['arduino']} = "
        f"P{pins['ws2812']['port']}{pins['ws2812']['bit']}",
        f"#define BOARD_WS2812_PORT_LETTER '{pins['ws2812']['port']}'",
        f"#define BOARD_UART_BAUD {int(pins['uart0']['baud'])}UL",
        f"#define BOARD_EN_ACTIVE_HIGH {1 if pins['en_polarity'] == 'active_high' else 0}"
        "  // ASSUMPTION, see hardware/pins.json",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Write or check the generated header; exit 1 with the fix when they disagree."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=PINS_JSON, help="pin map (default: hardware/pins.json)")
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, metavar="HEADER", help="write the generated header here")
    group.add_argument("--check", type=Path, metavar="HEADER", help="fail if HEADER differs from the pin map")
    args = ap.parse_args(argv)
    try:
        text = render_header(load(args.json))
    except PinMapError as exc:
        print(f"pins: error: {exc}", file=sys.stderr)
        return 2
    if args.write:
        args.write.write_text(text)
        return 0
    try:
        current = args.check.read_text()
    except OSError as exc:
        print(f"pins: error: cannot read {args.check}: {exc}; run `make -C firmware pins`", file=sys.stderr)
        return 1
    if current != text:
        print(
            f"pins: error: {args.check} does not match {args.json}; run `make -C firmware pins` to regenerate",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
