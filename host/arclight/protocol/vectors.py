"""Test vectors (SPEC §8): generated from this reference implementation, checked by host and firmware.

Each file in protocol/vectors/ is `{"spec": ..., "cases": [{"name", "kind", "input", "expect"}, ...]}`.
`generate()` builds every case; `check(directory)` compares files against it so a change to the reference
that alters the contract is caught.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

from arclight.paths import special_file_problem, staged_folder
from arclight.protocol import gopa
from arclight.protocol.console import Console, with_check
from arclight.protocol.crc import crc8, crc16
from arclight.protocol.decoder import decode_chips, find_delimiters
from arclight.protocol.frames import LongFrame, ShortBeacon
from arclight.protocol.manchester import chips_to_str, encode_bytes
from arclight.protocol.record import azimuth16, fragment_frames, fragment_payloads
from arclight.protocol.schedule import (
    chip_period,
    cycle_chips,
    cycle_frames,
    freq_edges,
    freq_timing,
    pulse_widths,
    units,
    vpa_edges,
)
from arclight.protocol.settings import (
    EEPROM_SIZE,
    SERIAL_ADDR,
    Settings,
    load_eeprom,
    pack_serial,
    pack_slot,
    save_target,
    unpack_serial,
)

Case = dict[str, object]
SPEC_TAG = "arclight protocol v1 (protocol/SPEC.md)"


def _case(name: str, kind: str, inp: dict, expect: dict) -> Case:
    return {"name": name, "kind": kind, "input": inp, "expect": expect}


def xorshift32_chips(seed: int, n: int) -> list[int]:
    """Reproducible pseudo-random chips: xorshift32 (13, 17, 5), one chip per step from bit 0."""
    state, chips = seed & 0xFFFFFFFF, []
    for _ in range(n):
        state ^= (state << 13) & 0xFFFFFFFF
        state ^= state >> 17
        state ^= (state << 5) & 0xFFFFFFFF
        chips.append(state & 1)
    return chips


def crc_cases() -> list[Case]:
    """CRC check values and a few frame-shaped inputs."""
    inputs = [b"123456789", b"", b"\x42\x00\x01", b"\x42\xff\xfe", bytes(range(23))]
    out = []
    for data in inputs:
        label = data.hex() or "empty"
        out.append(_case(f"crc8-{label[:16]}", "crc8", {"data_hex": data.hex()}, {"crc": crc8(data)}))
        out.append(_case(f"crc16-{label[:16]}", "crc16", {"data_hex": data.hex()}, {"crc": crc16(data)}))
    return out


def frame_cases() -> list[Case]:
    """Short beacons and long frames: settings -> body bytes -> chips."""
    out = []
    for lid in (1, 2, 17, 300, 0x1234, 40000, 65534):
        b = ShortBeacon(lid)
        out.append(_case(f"short-beacon-{lid}", "short-beacon", {"id": lid},
                         {"body_hex": b.body().hex(), "chips": chips_to_str(b.chips())}))
    for ftype, payload in ((0, b"\x00\x11"), (1, b"\x84\x01\x02\x03\x04"), (1, b"\x98\xab"), (2, b""),
                           (3, bytes(range(15)))):
        f = LongFrame(ftype, payload)
        out.append(_case(f"long-frame-t{ftype}-{payload.hex()[:10] or 'empty'}", "long-frame",
                         {"type": ftype, "payload_hex": payload.hex()},
                         {"body_hex": f.body().hex(), "chips": chips_to_str(f.chips())}))
    out.append(_case("manchester-bytes", "manchester", {"data_hex": "00ff5aa5"},
                     {"chips": chips_to_str(encode_bytes(bytes.fromhex("00ff5aa5")))}))
    return out


EXAMPLES = {
    "default": Settings(),
    "site-a": Settings(id=17, gx=2000, gy=4000, gz=3000, mx=2000, my=4150, mz=3000, radius=150, chunk=4),
    "negative": Settings(id=40000, gx=-1250, gy=-8388608, gz=2840, mx=-1285, my=-8388608, mz=2840, radius=35,
                         chunk=3, burst=1),
    "chunk8": Settings(id=65534, gx=8388607, gy=0, gz=-1, mx=8388607, my=0, mz=-1, radius=1, chunk=8),
    "long-burst": Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, burst=9, chunk=8),
    "fast": Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, rate=72727, dim=30, burst=1, chunk=8),  # v1.2
    # v1.3: the record-only schedule (burst 0) and fragments of up to 12 bytes
    "burst0-chunk9": Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, rate=72727, burst=0, chunk=9),
    "chunk12": Settings(id=40000, gx=-1250, gy=-8388608, gz=2840, mx=-1285, my=-8388608, mz=2840, radius=35,
                        burst=1, chunk=12),
    "v13": Settings(id=65534, gx=8388607, gy=0, gz=-1, mx=8388607, my=0, mz=-1, radius=1, rate=72727, burst=0,
                    chunk=12),
    # v1.4: the compact record (M as an azimuth about G, SPEC §3.1)
    "compact": Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, rate=72727, burst=0, chunk=9, record="compact"),
    "compact-oblique": Settings(id=4242, gx=1234, gy=-5678, gz=2750, mx=1340, my=-5784, mz=2750, radius=150,
                                burst=1, chunk=12, record="compact"),
    "compact-edge": Settings(id=40000, gx=-8388573, gy=8388607, gz=-8388608, mx=-8388608, my=8388606,
                             mz=-8388608, radius=35, record="compact"),
}
# (dx, dy) pairs for the `azimuth` vector: axes, diagonals, the extremes, small and typical rims, and pairs where the
# integer AZ and a rounded float atan2 differ by one (SPEC §3.1)
AZIMUTH_PAIRS = ((1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1), (150, 0), (0, 150), (-150, 0),
                 (0, -150), (106, -106), (-35, -1), (3, -4), (-4, 3), (16777215, 16777215), (-16777215, 16777215),
                 (-16777215, -16777215), (16777215, -16777215), (16777215, 1), (-16777215, -1), (1, -16777215),
                 (2, 1), (1000, 1), (-1000, 1), (-1000, -1), (149, 17), (-61, 137), (12, -148), (-98, -113),
                 (1, 2), (7, 0), (-7, 0), (0, 16777215))


def _azimuth_pairs() -> list[tuple[int, int]]:
    """AZIMUTH_PAIRS and the first 12 pairs within 150 mm (100 mm or more out) where AZ and a rounded atan2 differ."""
    pairs = list(AZIMUTH_PAIRS)
    differ = ((dx, dy) for dx in range(-150, 151) for dy in range(-150, 151) if max(abs(dx), abs(dy)) >= 100
              and azimuth16(dx, dy) != round(math.atan2(dy, dx) / (2 * math.pi) * 65536) % 65536)
    return pairs + [next(differ) for _ in range(12)]


def record_cases() -> list[Case]:
    """Location records and their fragments, and the compact record's azimuth (v1.4)."""
    pairs = _azimuth_pairs()
    out = [_case("azimuth", "azimuth", {"pairs": [list(p) for p in pairs]},
                 {"az": [azimuth16(dx, dy) for dx, dy in pairs],
                  "atan2_rounded": [round(math.atan2(dy, dx) / (2 * math.pi) * 65536) % 65536 for dx, dy in pairs]})]
    for name, s in EXAMPLES.items():
        rec = s.location_record().pack()
        frags = fragment_frames(rec, s.chunk)
        keys = ("id", "gx", "gy", "gz", "mx", "my", "mz", "radius", "layout", "chunk")
        out.append(_case(f"record-{name}", "record",
                         {k: s.as_dict()[k] for k in keys + (("record",) if s.record != "full" else ())},
                         {"record_hex": rec.hex(),
                          "fragments": [{"payload_hex": p.hex(), "chips": chips_to_str(f.chips())}
                                        for p, f in zip(fragment_payloads(rec, s.chunk), frags, strict=True)]}))
    return out


def schedule_cases() -> list[Case]:
    """Chip period, the frame order and the exact chips of one schedule cycle."""
    out = []
    for name in ("default", "site-a", "negative", "long-burst", "fast", "burst0-chunk9", "chunk12", "v13", "compact",
                 "compact-oblique"):
        s = EXAMPLES[name]
        kinds = ["B" if isinstance(f, ShortBeacon) else "LF"[f.frame_type] for f in cycle_frames(s)]
        out.append(_case(f"schedule-{name}", "schedule", s.as_dict(),
                         {"chip_period": chip_period(s.rate), "frames": "".join(kinds),
                          "chips": chips_to_str(cycle_chips(s))}))
    return out


def dimming_cases() -> list[Case]:
    """Pulse widths per rate and level, and exact port edges of a dimmed beacon start."""
    out = []
    for rate in (1000, 10000, 33333, 50000):
        for dim in (1, 10, 33, 50, 51, 75, 90, 100):
            P = chip_period(rate)
            w_on, w_off = pulse_widths(dim, P)
            out.append(_case(f"dimming-r{rate}-d{dim}", "dimming", {"rate": rate, "dim": dim},
                             {"chip_period": P, "w_on": w_on, "w_off": w_off}))
    # chip-period rounding (SPEC §1.2): 27 700 chips/s (the iPhone 5 front camera's limit) -> P = 578
    out.append(_case("dimming-r27700-d50", "dimming", {"rate": 27700, "dim": 50},
                     {"chip_period": chip_period(27700), "w_on": pulse_widths(50, chip_period(27700))[0],
                      "w_off": 0}))
    # v1.2 fast chips (SPEC §4): cuts moved into [80, P - 20], an OFF chip's lit part below 40 dropped
    for rate in (50001, 62500, 72727):
        for dim in (1, 10, 30, 49, 50, 51, 62, 63, 75, 97, 100):
            P = chip_period(rate)
            w_on, w_off = pulse_widths(dim, P)
            out.append(_case(f"dimming-r{rate}-d{dim}", "dimming", {"rate": rate, "dim": dim},
                             {"chip_period": P, "w_on": w_on, "w_off": w_off}))
    for dim in (25, 50, 80):
        s = Settings(id=17, dim=dim, pattern="all")
        out.append(_case(f"edges-d{dim}", "edges", {**s.as_dict(), "chips": 120},
                         {"edges": [list(e) for e in vpa_edges(s, 120)]}))
    return out


def pattern_cases() -> list[Case]:
    """Which pattern mask each PRE+frame unit carries."""
    out = []
    for pattern, period in (("st", 10), ("st", 100), ("all", 10)):
        s = Settings(pattern=pattern, period=period)
        n = 20000
        us = units(s, n)
        out.append(_case(f"patterns-{pattern}-{period}ms", "patterns", {**s.as_dict(), "chips": n},
                         {"units": [[u.start_chip, u.mask] for u in us]}))
    return out


def freq_cases() -> list[Case]:
    """Frequency-beacon timing."""
    out = []
    for freq, dim in ((1250, 50), (5000, 50), (9400, 30), (25000, 75)):
        period, lit = freq_timing(freq, dim)
        s = Settings(mode="freq", freq=freq, dim=dim)
        out.append(_case(f"freq-{freq}-d{dim}", "freq", {"freq": freq, "dim": dim},
                         {"period": period, "lit": lit, "edges": [list(e) for e in freq_edges(s, 3)]}))
    return out


def gopa_cases() -> list[Case]:
    """Landmark code validity, packing, and identifier counts against eq. 15."""
    out = []
    codes = [("6x3", "RRRGBGBRBGBGBGRGBR"), ("6x3", "RRRGGGBBBGGGBBBRRR"), ("6x3", "GRRGBGBRBGBGBGRRBR"),
             ("6x3", "RRRGGGGGGBBBBBBRRR"), ("6x3", "RRRGBGBRB"), ("3x3", "RRRGGGBBB"), ("3x3", "RRRGBGBGB"),
             ("4x3", "RRRRGBGBGBGB"), ("6x3", "RRRGBGBRBGBGBGRGBX")]
    for grid, code in codes:
        m, n = map(int, grid.split("x"))
        err = gopa.code_error(code, m, n)
        exp: dict = {"valid": err is None, "error": err}
        if err is None:
            exp["packed_hex"] = gopa.pack_code(code).hex()
        out.append(_case(f"gopa-code-{grid}-{code}", "gopa-code", {"grid": grid, "code": code}, exp))
    for m, n in ((3, 3), (4, 3), (5, 3), (6, 2), (6, 3), (3, 6)):
        out.append(_case(f"gopa-count-{m}x{n}", "gopa-count", {"grid": f"{m}x{n}"},
                         {"count": gopa.count_codes(m, n), "eq15": gopa.eq15(m, n)}))
    return out


def eeprom_cases() -> list[Case]:
    """Slot images, and which slot a load picks from two-slot images, including torn writes."""
    out = []
    for name, s in EXAMPLES.items():
        out.append(_case(f"eeprom-slot-{name}", "eeprom-slot", {**s.as_dict(), "seq": 7},
                         {"slot_hex": pack_slot(s, 7).hex()}))
    a, b = EXAMPLES["default"], EXAMPLES["site-a"]
    blank = b"\xff" * 60
    scenarios = {
        "empty": (blank, blank),
        "slot0-only": (pack_slot(a, 1), blank),
        "both-newer-1": (pack_slot(a, 1), pack_slot(b, 2)),
        "both-newer-0": (pack_slot(b, 9), pack_slot(a, 8)),
        "wrap": (pack_slot(a, 65535), pack_slot(b, 0)),
        "torn-write-half": (pack_slot(a, 4), pack_slot(b, 5)[:30] + pack_slot(a, 3)[30:]),
        "torn-write-crc": (pack_slot(a, 4), pack_slot(b, 5)[:59] + b"\x00"),
        "torn-write-seq-only": (pack_slot(a, 4), pack_slot(b, 5)[:5] + pack_slot(a, 3)[5:]),
        "bad-range": (pack_slot(a, 4), _with_crc(pack_slot(b, 5)[:6] + b"\x00\x00" + pack_slot(b, 5)[8:58])),
        "equal-seq": (pack_slot(a, 6), pack_slot(b, 6)),  # neither newer: slot 0 (SPEC §7)
        "half-apart": (pack_slot(a, 100), pack_slot(b, 100 + 32768)),  # neither newer either: slot 0
    }
    for name, (s0, s1) in scenarios.items():
        image = bytearray(b"\xff" * EEPROM_SIZE)
        image[0:60], image[64:124] = s0, s1
        got = load_eeprom(bytes(image))
        target = save_target(bytes(image))
        out.append(_case(f"eeprom-load-{name}", "eeprom-load", {"slot0_hex": s0.hex(), "slot1_hex": s1.hex()},
                         {"valid": got is not None, "slot": got[1] if got else None,
                          "seq": got[2] if got else None, "settings": got[0].as_dict() if got else None,
                          "save_slot": target[0], "save_seq": target[1]}))
    for name, raw in (("vector", pack_serial(0x00C0FFEE)), ("one", pack_serial(1)),
                      ("bad-crc", pack_serial(0x12345678)[:4] + b"\x00"), ("erased", b"\xff" * 5)):
        serial = unpack_serial(raw)
        out.append(_case(f"eeprom-serial-{name}", "eeprom-serial", {"at": SERIAL_ADDR, "bytes_hex": raw.hex()},
                         {"valid": serial is not None, "serial": serial}))
    return out


def _with_crc(head58: bytes) -> bytes:
    return head58 + crc16(head58).to_bytes(2, "big")


def _session(name: str, lines: list[str | bytes | tuple[str, int]], eeprom: bytes | None = None,
             lost_bytes: int = 0) -> Case:
    """A console exchange; a (line, k) step tells the console that a byte was lost before the line's byte k."""
    con = Console(serial=0x00C0FFEE, lost_bytes=lost_bytes)
    if eeprom is not None:
        con.eeprom[:] = eeprom
    banner = con.boot()
    steps = []
    for line in lines:
        line, lost_before = line if isinstance(line, tuple) else (line, None)
        data = line if isinstance(line, bytes) else (line + "\n").encode("ascii")
        if lost_before is None:
            replies = con.feed(data)
        else:
            replies = con.feed(data[:lost_before])
            con.mark_lost()
            replies += con.feed(data[lost_before:])
        step: dict = {"send_hex": data.hex()} if isinstance(line, bytes) else {"send": line}
        if lost_before is not None:
            step["lost_before"] = lost_before
        step["expect"] = replies
        steps.append(step)
    inputs = {"serial": con.serial, "board": con.board, "eeprom_hex": eeprom.hex() if eeprom is not None else None}
    if lost_bytes:
        inputs["lost_bytes"] = lost_bytes
    return _case(name, "console", inputs,
                 {"banner": banner, "steps": steps, "eeprom_hex": bytes(con.eeprom).hex(),
                  "settings": con.live.as_dict()})


def console_cases() -> list[Case]:
    """Console exchanges: every command, every error code, torn lines and binary input."""
    provisioned = Console()
    provisioned.boot()
    provisioned.feed(b"SET id 17\nSET gx 2000\nSET mx 2000\nSET gy 4000\nSET my 4150\nSAVE\n")
    saved = bytes(provisioned.eeprom)
    return [
        _session("console-ident-help", ["IDENT", "HELP", "", "   ", "ident extra"]),
        _session("console-get-all", ["GET", "GET id", "get RADIUS", "GET nope", "GET id gx"]),
        _session("console-provision-save", ["SET id 17", "SET gx 2000", "SET gy 4000", "SET mx 2000",
                                            "SET my 4150", "STATUS", "SAVE", "STATUS", "GET", "SAVE"]),
        _session("console-load-saved", ["GET id", "SET id 99", "STATUS", "LOAD", "GET id", "STATUS"], saved),
        _session("console-load-empty", ["LOAD", "STATUS"]),
        _session("console-factory", ["GET id", "FACTORY", "GET id", "LOAD", "GET gx"], saved),
        _session("console-number-errors", ["SET id abc", "SET id +5", "SET id 1.5", "SET id 0x10",
                                           "SET id 12345678901", "SET id -", "SET id 0", "SET id 65535",
                                           "SET gx -8388609", "SET gx -8388608", "SET rate 999",
                                           "SET rate 50001", "SET dim 0", "SET dim 101", "STATUS"]),
        _session("console-warnings", ["SET rate 9999", "SET rate 10000", "SET dim 9", "SET dim 91",
                                      "SET dim 90"]),
        _session("console-fast-rate", ["SET rate 72727", "SET rate 72728", "SET rate 65536", "SET dim 30",
                                       "GET rate", "SAVE", "SET rate 50000", "LOAD", "GET rate", "SET dim 10",
                                       "SET dim 5", "SET dim 55", "SET dim 50", "SET dim 97", "SET rate 50000",
                                       "SET dim 10", "SET rate 72727", "SET rate 50078"]),
        _session("console-long-burst", ["SET burst 8", "SET burst 9", "SET burst 255", "SET burst 256",
                                        "SET burst 0", "GET burst"]),
        _session("console-burst0", ["SET burst 0", "SET chunk 12", "SET chunk 13", "SET chunk 0", "SET burst -1",
                                    "GET chunk", "SAVE", "SET burst 2", "SET chunk 4", "LOAD", "GET burst",
                                    "GET chunk", "STATUS"]),  # v1.3
        _session("console-compact", ["SET record compact", "GET record", "SET record COMPACT", "SET record short",
                                     "SET record", "SET burst 0", "SET chunk 9", "SET mz 2999", "SAVE", "TEST",
                                     "SET mz 3000", "TEST", "SAVE", "SET record full", "SET mz 2999", "TEST", "LOAD",
                                     "GET", "STATUS"], saved),  # v1.4
        _session("console-enums", ["SET pattern ALL", "SET pattern st", "SET pattern stripes", "SET mode freq",
                                   "SET mode gopa", "SET mode xyz", "GET mode"]),
        _session("console-grid-code", ["SET grid 3x3", "SAVE", "SET code rrrgbgbgb", "SET code RRRGGGBBB",
                                       "SET grid 9x3", "SET grid 2x2", "SET grid 6X3", "SET code RRRGBGBGB",
                                       "SAVE", "SET code RRRGBGBRBGBGBGRGBR", "SAVE"]),
        _session("console-inconsistent", ["SET radius 100", "SAVE", "TEST", "SET radius 148", "TEST", "SAVE",
                                          "SET my 153", "SAVE", "SET my 152", "SAVE"]),
        _session("console-arg-errors", ["SET", "SET id", "SET id 1 2", "SET bogus 1", "SET bogus",
                                        "SAVE now", "FROB", "frobnicate_the_luminaire_now", "STATUS"]),
        _session("console-line-errors", ["X" * 96, "GET " + "x" * 92, "GET " + "x" * 93,
                                         b"GET\x00id\n", b"\xff\xfe\n", b"SET id\t5\n", b"GET id\r\n",
                                         b"GE", b"T id\n", "STATUS"]),
        _session("console-overlong-then-ok", [b"A" * 300 + b"\n", b"IDENT\n", "STATUS"]),
        _session("console-test-status", ["TEST", "SAVE", "TEST", "STATUS"]),
        _session("console-check", [
            with_check("SET gx 1234"), with_check("SET gx 12345")[:-1] + "0",
            with_check("GET gx")[:-2] + with_check("GET gx")[-2:].lower(), "SET gx 5*ZZ", "SET gx 5*",
            with_check("SET gx"), with_check("X" * 93), with_check("X" * 94), with_check("SAVE"), "STATUS"]),
        _session("console-lost-byte", [
            ("SET gx 100", 7), ("SET gx 1000", 10), ("SET gy 25", 0), "GET gx", (with_check("SET gy 7"), 11),
            (with_check("SET gy 7"), 4), with_check("SET gy 7"), "STATUS"], lost_bytes=3),
    ]


def decode_cases() -> list[Case]:
    """Chip streams a receiver must decode, or must reject (SPEC §2)."""
    good = ShortBeacon(17).chips()
    frag = LongFrame(1, b"\x84\x01\x02\x03\x04").chips()
    flipped_crc = good[:-2] + [good[-1], good[-2]]
    violation = good[:20] + [1, 1] + good[22:]
    truncated = good[:-4]
    bad_version = LongFrame(1, b"\x00\x01", version=2).chips()
    id_zero = list(good[:12]) + encode_bytes(b"\x00\x00" + bytes([crc8(b"\x42\x00\x00")]))
    reserved = LongFrame(2, b"\x01").chips()
    mid_join = frag[40:] + good
    streams = {
        "good-beacon": good, "good-fragment": frag, "flipped-crc-bit": flipped_crc,
        "manchester-violation": violation, "truncated": truncated, "bad-version": bad_version,
        "id-zero": id_zero, "reserved-type": reserved, "joined-mid-stream": mid_join,
        "two-frames-back-to-back": good + frag + good, "idle-only": [1, 0] * 64,
        "inverted-polarity": [1 - c for c in good],
    }
    out = [_case(f"decode-{name}", "decode", {"chips": chips_to_str(ch)},
                 {"frames": [f.as_dict() for f in decode_chips(ch)]}) for name, ch in streams.items()]
    for seed, n in ((1, 100000), (0xC0FFEE, 100000), (12345, 100000)):
        chips = xorshift32_chips(seed, n)
        out.append(_case(f"noise-rejection-{seed}", "noise", {"xorshift32_seed": seed, "chips": n},
                         {"delimiters": len(find_delimiters(chips)), "frames": len(decode_chips(chips))}))
    return out


GENERATORS: dict[str, Callable[[], list[Case]]] = {
    "crc": crc_cases, "frames": frame_cases, "record": record_cases, "schedule": schedule_cases,
    "dimming": dimming_cases, "patterns": pattern_cases, "freq": freq_cases, "gopa": gopa_cases,
    "eeprom": eeprom_cases, "console": console_cases, "decode": decode_cases,
}


def generate() -> dict[str, dict]:
    """Every vector file's content, by file stem."""
    return {name: {"spec": SPEC_TAG, "cases": gen()} for name, gen in GENERATORS.items()}


def write(directory: Path) -> list[Path]:
    """Write every vector file; returns the paths. The set is written into a temporary folder first and moved in
    (`paths.staged_folder`): a failure half-way (a full disk, Ctrl-C) leaves every file either old or new, never
    partial, and a new `directory` is made whole or not at all; OSError says why."""
    with staged_folder(directory) as stage:
        names = []
        for name, content in generate().items():
            (stage / f"{name}.json").write_text(json.dumps(content, indent=1) + "\n")
            names.append(f"{name}.json")
    return [directory / name for name in names]


def check(directory: Path) -> list[str]:
    """Differences between the files in `directory` and the reference; empty when all agree."""
    return check_cases(directory)[0]


def check_cases(directory: Path) -> tuple[list[str], int, int]:
    """The differences (`check`), how many of the reference's cases they fail (a missing or unreadable file
    fails every case it should hold) and how many stored cases the reference does not produce."""
    problems, failed, extra = [], 0, 0
    for name, content in generate().items():
        got, n, x = _check_file(directory / f"{name}.json", content["cases"])
        problems += got
        failed += n
        extra += x
    return problems, failed, extra


def _check_file(path: Path, cases: list[dict]) -> tuple[list[str], int, int]:
    """One vector file against the reference's cases: its problems, the cases it fails, its extra cases."""
    if not path.exists():
        return [f"{path}: missing (run `arclight vectors --write`)"], len(cases), 0
    if problem := special_file_problem(path, "a vector file"):  # a pipe would block the check
        return [problem], len(cases), 0
    try:
        stored = json.loads(path.read_bytes().decode("utf-8"))
        stored_cases = {c["name"]: c for c in stored.get("cases", [])}
    except OSError as exc:  # a folder, no permission
        why = f"{path}: cannot read it ({exc.strerror}); regenerate it with `arclight vectors --write`"
        return [why], len(cases), 0
    except (UnicodeDecodeError, json.JSONDecodeError, AttributeError, TypeError, KeyError) as exc:
        return [f"{path}: not a vector file ({type(exc).__name__}: {exc}); "
                "regenerate it with `arclight vectors --write`"], len(cases), 0
    problems = []
    for case in cases:
        got = stored_cases.get(case["name"])
        if got is None:
            problems.append(f"{path.name}: case {case['name']} missing")
        elif got != json.loads(json.dumps(case)):
            problems.append(f"{path.name}: case {case['name']} differs from the reference")
    failed = len(problems)
    extra = sorted(set(stored_cases) - {c["name"] for c in cases})
    problems.extend(f"{path.name}: case {n} not produced by the reference" for n in extra)
    return problems, failed, len(extra)
