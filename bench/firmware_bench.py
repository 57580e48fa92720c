"""Firmware benchmark on the simulated board -> bench/results/firmware.json.

Chip-edge timing against the reference grid at every rate and dim 10/20/50/80/90/97, 10 simulated seconds
each with the console saturated at 115200 baud (both UART directions); the highest chip rate sustained with
traffic; the light's level in 5-ms windows while a hung firmware waits for the watchdog; a static worst-case
cycle bound of each ISR from the disassembly; flash, static RAM and the painted stack peak per board; a
10,000-line console fuzz run and 200 resets during SAVE; 300 beacon -> frames switches (no pause); fast chips
(SPEC v1.2): 50000..100000 chips/s at dim 50/30/70 with console traffic, above the top rate on a probe build.
Run by `make bench` (or directly: python bench/firmware_bench.py [--fuzz N] [--resets N] [--seconds S]
[--only light|mode_switch|fast|v13|v14]); v13: the record-heavy schedules' flicker (SPEC v1.3); v14: the compact
record's (SPEC v1.4): flicker of `burst 0 chunk 9`, the AVR's azimuth cycles, the size.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import time
from pathlib import Path

import numpy as np

from arclight.board import SimBoard
from arclight.board.simboard import transmission
from arclight.light.waveform import reference_waveform
from arclight.protocol.console import Console
from arclight.protocol.schedule import chip_period
from arclight.protocol.settings import Settings, load_eeprom
from arclight_testkit.azimuth import azimuth_on_avr
from arclight_testkit.console import ConsoleClient, fuzz_lines, normalise_reply, windowed_session
from arclight_testkit.edges import lit_fraction_windows, match_reference, max_gap
from arclight_testkit.eeprom import VECTOR_SERIAL, eeprom_image
from arclight_testkit.switches import LONGEST_DARK, switch_run

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
OUT = ROOT / "bench" / "results" / "firmware.json"
MS = 16_000
RATES = (1000, 10000, 20000, 33333, 50000)
DIMS = (10, 20, 50, 80, 90, 97)
TRAFFIC = [b"GET", b"STATUS", b"IDENT", b"HELP", b"SET bogus 1", b"GET id", b"\x01\xff garbage",
           b"X" * 120, b"TEST", b"SET id zz", b"get code"]


def stats(err: np.ndarray) -> dict[str, float]:
    """p50 / p99.9 / max of |error| (median-anchored) and the peak-to-peak spread, in cycles."""
    a = np.abs(err)
    spread = int(err.max() - err.min()) if err.size else 0
    return {"n": int(err.size), "p50": float(np.percentile(a, 50)), "p99_9": float(np.percentile(a, 99.9)),
            "max": int(a.max()), "spread": spread, "minimax": (spread + 1) // 2}


def edge_run(rate: int, dim: int, traffic: bool, ms: float) -> dict[str, object]:
    """Record the light at rate/dim (optionally with a saturated console) and compare it to the reference."""
    s = Settings(rate=rate, dim=dim)
    lines = b"".join(TRAFFIC[i % len(TRAFFIC)] + b"\n" for i in range(int(ms) + 400)) if traffic else None
    with SimBoard(record=True, duration_ms=ms, eeprom=eeprom_image(s), uart_input=lines) as board:
        assert board.wait(timeout=600) == 0, board.stderr()
        wave = board.waveform()
        harness = board.stderr()
        out = board.uart_output()
    m = match_reference(wave, s)
    speed = re.search(r"in (\d+) B", harness)
    cyc, _ = transmission(wave)
    level = lit_fraction_windows(wave, int(cyc[0]), int(ms * MS) - MS, 5 * MS, 0x01) * 100
    return {"rate": rate, "dim": dim, "traffic": traffic, "simulated_s": ms / 1000,
            "edges_equal_reference": bool(m.masks_equal),
            "edges_compared": m.n, "error_cycles": stats(m.errors),
            "uart_in_bytes": int(speed.group(1)) if speed else 0, "uart_out_bytes": len(out),
            "level_min_pct": float(level.min()), "level_max_pct": float(level.max())}


def window_deviation(s: Settings, window_ms: float = 5.0) -> float:
    """Largest |mean - dim| (points) of the reference light (ch0) over windows starting every quarter chip of
    a whole schedule cycle (the firmware's edges equal the reference's: edge_timing)."""
    w = reference_waveform(s)
    P = chip_period(s.rate)
    starts = np.arange(0, w.period_cycles, max(1, P // 4), dtype=np.float64)
    win = window_ms * MS
    level = (w.lit_integral(starts + win, 0x01) - w.lit_integral(starts, 0x01)) / win * 100
    return float(np.abs(level - s.dim).max())


def spectrum(s: Settings, bins_per_chip: int = 8) -> dict[str, float]:
    """Line spectrum of the reference light (ch0, one schedule cycle, periodic): the strongest line below r/6
    as % of the mean, and the worst ratio of any line to IEEE 1789's low-risk limit (Mod% < 0.025 f below
    90 Hz, < 0.08 f up to 1250 Hz, none above)."""
    w = reference_waveform(s)
    nb = bins_per_chip * (w.period_cycles // chip_period(s.rate))
    edges = np.linspace(0, w.period_cycles, nb + 1)
    x = np.diff(w.lit_integral(edges, 0x01)) / np.diff(edges)
    f = np.arange(1, nb // 2 + 1) * (16_000_000 / w.period_cycles)
    amp = 2 * np.abs(np.fft.rfft(x)[1 : nb // 2 + 1]) / nb / x.mean() * 100
    limit = np.where(f < 90, 0.025 * f, np.where(f <= 1250, 0.08 * f, np.inf))
    below = f < s.rate / 6
    k = int(np.argmax(np.where(below, amp, 0.0)))
    worst = int(np.argmax(amp / limit))
    return {"rate": s.rate, "dim": s.dim, "cycle_hz": float(f[0]), "lowest_line_pct": float(amp[0]),
            "strongest_below_r_over_6_hz": float(f[k]), "strongest_below_r_over_6_pct": float(amp[k]),
            "worst_line_hz": float(f[worst]), "worst_line_pct": float(amp[worst]),
            "worst_ratio_to_ieee1789_low_risk": float(amp[worst] / limit[worst])}


def light_measurement() -> dict[str, object]:
    """SPEC §1.4's flicker claims measured: 5-ms window means at every rate 1000..50000 (step 500) at dim 50,
    and line spectra at six rates and three levels."""
    rates = list(range(1000, 50001, 500))
    dev = [window_deviation(Settings(rate=r, dim=50)) for r in rates]
    spectra = [spectrum(Settings(rate=r, dim=d))
               for r in (1000, 5000, 10000, 20000, 33333, 50000) for d in (10, 50, 90)]
    return {"window_ms": 5, "dim": 50, "rates": rates, "max_deviation_points": dev,
            "max_deviation_x_rate_over_20000": max(d * r / 20000 for d, r in zip(dev, rates, strict=True)),
            "rates_20k_50k_over_1_point": sum(1 for d, r in zip(dev, rates, strict=True) if r >= 20000 and d > 1),
            "spectra": spectra,
            "method": "reference light of channel 0 (BODY, lit in every pattern) over one schedule cycle; the "
                      "firmware's recorded edges equal the reference's (edge_timing)"}


def hang_run(dim: int) -> dict[str, object]:
    """A firmware hang at 300 ms until the watchdog resets the board: the light's level in 5-ms windows
    meanwhile (the chip ISR's underrun fallback must hold the set level)."""
    s = Settings(dim=dim)
    hang = 300 * MS
    with SimBoard(record=True, duration_ms=1800, eeprom=eeprom_image(s), hang_at=[hang]) as board:
        assert board.wait(timeout=120) == 0, board.stderr()
        wave, harness = board.waveform(), board.stderr()
    resets = [int(line.rsplit(" ", 1)[1]) for line in harness.splitlines() if "firmware reset (watchdog)" in line]
    restart = resets[0] if resets else int(wave.cycle[-1])
    level = lit_fraction_windows(wave, hang, restart - MS, 5 * MS, 0x01) * 100
    return {"dim": dim, "hang_cycle": hang, "watchdog_reset_cycle": restart, "windows": int(level.size),
            "level_min_pct": float(level.min()), "level_max_pct": float(level.max()),
            "within_2_points": bool(abs(level - dim).max() <= 2)}


def pty_flood_runs(n: int) -> dict[str, object]:
    """The simboard test's flood (binary garbage and unknown commands) through the pty, n times: the phase of
    the input against the chip grid is random there, unlike the deterministic --uart-input runs."""
    import threading

    worst = []
    for _ in range(n):
        with SimBoard(record=True, duration_ms=300, wait_client=True) as board:
            port = board.open_serial()
            port.readline()

            def flood(b: SimBoard = board, p: object = port) -> None:
                """Keep the RX line busy until the harness ends."""
                junk = bytes(range(256)) + b"HELLO\r\n" * 8
                while b.running:
                    try:
                        p.write(junk)  # type: ignore[attr-defined]
                    except Exception:
                        return
                    time.sleep(0.002)

            sender = threading.Thread(target=flood, daemon=True)
            sender.start()
            board.wait(timeout=120)
            sender.join(timeout=5)
            port.close()
            wave = board.waveform()
        isr = wave.cycle[wave.cycle > 0][1:].astype(np.int64)
        rel = isr - isr[0]
        err = rel - np.round(rel / 320).astype(np.int64) * 320
        worst.append(int(np.abs(err).max()))
    return {"runs": n, "max_error_cycles_per_run": worst, "runs_over_16": sum(1 for w in worst if w > 16)}


def isr_bounds() -> dict[str, object]:
    """Upper bound of each chip/UART ISR's cycles: every instruction once (no loops), from avr-objdump."""
    elf = FIRMWARE / "build" / "uno" / "arclight_luminaire.elf"
    dis = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True, check=True).stdout
    cost = {"push": 2, "pop": 2, "lds": 2, "sts": 2, "ld": 2, "st": 2, "ldd": 2, "std": 2, "jmp": 3, "rjmp": 2,
            "call": 4, "rcall": 3, "ret": 4, "reti": 4, "adiw": 2, "sbiw": 2, "lpm": 3, "mul": 2,
            "breq": 2, "brne": 2, "brcs": 2, "brcc": 2, "brlo": 2, "brsh": 2, "brge": 2, "brlt": 2,
            "sbrc": 3, "sbrs": 3, "sbic": 3, "sbis": 3, "cpse": 3}
    funcs: dict[str, int] = {}
    name = None
    for line in dis.splitlines():
        head = re.match(r"^[0-9a-f]+ <([\w.]+)>:", line)  # LTO names have dots (.lto_priv.N)
        if head:
            name = head.group(1)
            funcs[name] = 0
            continue
        ins = re.match(r"^\s+[0-9a-f]+:\s+(?:[0-9a-f]{2} )+\s*(\w+)", line)
        if ins and name is not None:
            funcs[name] += cost.get(ins.group(1), 1)
    keep = {k: v for k, v in funcs.items() if k.startswith("__vector")}
    # Interrupt response (4) + vector jmp (3) are added; the delay loops of the cut modes are not in the sum.
    return {"method": "upper bound: the sum of every instruction's cycles in the function (both sides of every "
                      "branch, branches taken), + 7 for response and vector jmp; not included: the cut delay "
                      "loops, up to 3 * 31 cycles in the COMPA stub (short cuts < 100) and 3 * (4 + 6) in COMPB "
                      "(long cuts); __vector_11 = TIMER1_COMPA (edge, cut modes, the assembly refill: 82 cycles on "
                      "its common path, counted in board_avr.cpp), 12 = COMPB, 18/19 = UART RX/UDRE stubs",
            "functions": {k: v + 7 for k, v in sorted(keep.items())},
            "chip_start_worst": keep.get("__vector_11", 0) + keep.get("__vector_arclight_chip_refill", 0) + 7}


def fuzz_run(n: int) -> dict[str, object]:
    """n fuzz lines against the board and the reference console; pins must keep toggling, EEPROM intact."""
    lines = fuzz_lines(seed=2026, n=n)
    image = eeprom_image(Settings(id=77))
    ref = Console(eeprom=bytearray(image), board="native", serial=VECTOR_SERIAL)
    ref.boot()
    expected = [normalise_reply(ref.feed(line + b"\n")[0].encode()) for line in lines]
    t0 = time.monotonic()
    timeouts = 0
    with SimBoard(eeprom=image, wait_client=True, record=True) as board:
        port = board.open_serial(timeout=10)
        client = ConsoleClient(port)
        client.readline()
        try:
            replies = windowed_session(port, lines)
        except TimeoutError:
            replies, timeouts = [], 1
        port.close()
        board.stop()
        wave = board.waveform()
        resets = board.stderr().count("RESET")
        ee = board.eeprom()
        out = board.uart_output()
    got = [normalise_reply(r) for r in replies]
    mismatches = sum(1 for a, b in zip(got, expected, strict=False) if a != b) + abs(len(got) - len(expected))
    cyc, _ = transmission(wave)
    return {"lines": n, "answered": len(got), "mismatched_replies": mismatches, "hangs": timeouts,
            "resets": resets + max(0, out.count(b"ARCLIGHT BOOT") - 1),
            "longest_pin_gap_cycles": max_gap(wave, int(cyc[0]), int(wave.cycle[-1])),
            "light_stopped": max_gap(wave, int(cyc[0]), int(wave.cycle[-1])) > 3 * 320 + 16,
            "eeprom_intact": ee == image, "wall_s": round(time.monotonic() - t0, 1)}


def power_fail_run(n: int) -> dict[str, object]:
    """n resets at random cycles during a SAVE: settings afterwards must be exactly the old or the new."""
    old, new = Settings(id=7, dim=40), Settings(id=4242, dim=30, gx=5, mx=5)
    cmds = b"SET id 4242\nSET dim 30\nSET gx 5\nSET mx 5\nSAVE\n"
    image = eeprom_image(old)
    with SimBoard(duration_ms=40, eeprom=image, uart_input=cmds, watch_eeprom=True) as board:
        board.wait(timeout=60)
        changes = board.eeprom_changes()
    lo, hi = changes[0] - 400, changes[-1] + 400
    rng = np.random.default_rng(7)
    counts = {"old": 0, "new": 0, "corrupt": 0, "no_reboot": 0}
    for cycle in rng.integers(lo, hi, n):
        with SimBoard(duration_ms=int(cycle) / MS + 15, eeprom=image, uart_input=cmds, reset_at=[int(cycle)]) as b:
            b.wait(timeout=60)
            ee, out = b.eeprom(), b.uart_output()
        loaded = load_eeprom(ee)
        if loaded is not None and (loaded[0], loaded[2]) == (old, 1):
            counts["old"] += 1
        elif loaded is not None and (loaded[0], loaded[2]) == (new, 2):
            counts["new"] += 1
        else:
            counts["corrupt"] += 1
        if out.count(b"settings=eeprom") != 2:
            counts["no_reboot"] += 1
    return {"resets": n, "save_window_cycles": [int(lo), int(hi)], **counts}


def mode_switch_runs(boards: int = 5, switches: int = 60) -> dict[str, object]:
    """freq -> vpa switches through the console (SET mode vpa 0..10 ms after SET mode freq, random from a seed
    per board), fed in simulated time: the longest dark stretch against the frames' own (SFD_L)."""
    runs = []
    for seed in range(boards):
        gaps = np.random.default_rng(seed).integers(0, 120, switches).tolist()
        r = switch_run(gaps)
        ok = len(r.replies) == 5 + 2 * switches and not any(x.startswith(b"ERR") for x in r.replies)
        runs.append({"seed": seed, "switches": switches, "replies_ok": ok, "longest_dark_cycles": r.longest_dark,
                     "beacon_runs": r.beacon_runs, "simulated_s": round(r.simulated_s, 2)})
    return {"note": "25000 chips/s dim 20 frames and a 10000 Hz dim 20 beacon; a pause is a dark stretch longer "
                    f"than the frames' own {LONGEST_DARK} cycles (+16); one dark fallback chip made 2880",
            "switches": boards * switches, "simulated_s": round(sum(r["simulated_s"] for r in runs), 2),
            "longest_dark_cycles": max(r["longest_dark_cycles"] for r in runs),
            "pauses": sum(r["longest_dark_cycles"] > LONGEST_DARK + 16 for r in runs), "runs": runs}


FAST_RATES = (50000, 62500, 66667, 72727, 80000, 90909, 100000)  # P = 320, 256, 240, 220, 200, 176, 160
FAST_DIMS = (50, 30, 70)
FAST_TRAFFIC = [b"GET", b"STATUS", b"SET grid 6x3", b"GET rate", b"SET code RRRGBGBRBGBGBGRGBR", b"STATUS", b"GET dim"]


RATE_NOTE = ("72727 chips/s is the spec's (v1.2) and the console's maximum; sustained = every edge equals the "
             "reference and lands within 16 cycles while RX and TX run at 115200 baud (edge_timing up to 50000, "
             "fast_chips above)")
PROBE_BUILD = FIRMWARE / "build" / "probe"  # the firmware with the console's rate range raised (above SPEC's top)
TOP_RATE = 72727  # SPEC §1.2 v1.2


def probe_elf() -> Path:
    """Build the probe image (-DAL_RATE_MAX=100000L, its own build dir) for rates above the protocol's top."""
    flags = "-std=gnu++11 -fno-exceptions -fno-threadsafe-statics -DAL_RATE_MAX=100000L"
    subprocess.run(["make", "-s", "-C", str(FIRMWARE), "uno", f"BUILD={PROBE_BUILD}", f"AVR_CXXFLAGS={flags}"],
                   check=True, capture_output=True)
    return PROBE_BUILD / "uno" / "arclight_luminaire.elf"


def fast_run(rate: int, dim: int, ms: float) -> dict[str, object]:
    """One fast-chip run: the light at rate/dim for `ms` simulated ms with GET/STATUS/SET lines fed at 115200 baud
    (settings set to the values they have: the light does not change), against the reference; replies counted."""
    s = Settings(rate=rate, dim=dim)
    n_lines = int(ms / 2)  # more than the line rate delivers in `ms`: RX stays saturated
    lines = b"".join(FAST_TRAFFIC[i % len(FAST_TRAFFIC)] + b"\n" for i in range(n_lines))
    elf = probe_elf() if rate > TOP_RATE else None
    with SimBoard(elf, record=True, duration_ms=ms, eeprom=eeprom_image(s), uart_input=lines) as board:
        rc = board.wait(timeout=900)
        if rc != 0:  # the simulated CPU crashed (e.g. nested chip interrupts overflowing the stack)
            return {"rate": rate, "P": chip_period(rate), "dim": dim, "simulated_s": ms / 1000, "exact": False,
                    "crashed": board.stderr().strip().splitlines()[-2][:200]}
        wave = board.waveform()
        out = board.uart_output()
    m = match_reference(wave, s)
    replies = sum(1 for ln in out.split(b"\n") if ln.startswith((b"OK", b"ERR")))
    errors = sum(1 for ln in out.split(b"\n") if ln.startswith(b"ERR"))
    e = stats(m.errors)
    chips = m.n  # edges compared (a chip edge where the level changes)
    return {"rate": rate, "P": chip_period(rate), "dim": dim, "simulated_s": ms / 1000, "probe_build": elf is not None,
            "booted_with_these_settings": b"settings=eeprom" in out,
            "edges_equal_reference": bool(m.masks_equal), "first_mismatch_edge": m.first_mismatch,
            "edges_compared": chips, "error_cycles": e,
            "exact": bool(m.masks_equal) and e["max"] <= 16,
            "lines_sent": n_lines, "replies": replies, "error_replies": errors}


def fast_light() -> dict[str, object]:
    """SPEC §1.4 at the v1.2 fast rates: 5-ms window means at dim 50 (50500..72727 chips/s, step 500) against
    F2's ±40 000 / r points, and line spectra at the top rate (the fast-chip cut rule of §4 applied)."""
    rates = [*range(50500, 72501, 500), 72727]
    dev = [window_deviation(Settings(rate=r, dim=50)) for r in rates]
    spectra = [spectrum(Settings(rate=72727, dim=d)) for d in (10, 30, 50, 70, 90)]
    return {"rates": rates, "max_deviation_points": dev,
            "max_deviation_x_rate_over_20000": max(d * r / 20000 for d, r in zip(dev, rates, strict=True)),
            "within_f2": all(d <= 40000 / r for d, r in zip(dev, rates, strict=True)), "spectra_72727": spectra}


V13_SCHEDULES = ((0, 9), (0, 12), (1, 9), (1, 12))  # (burst, chunk): SPEC v1.3's record-heavy schedules


def v13_light() -> dict[str, object]:
    """SPEC §1.4 for v1.3's record-heavy schedules (`burst` 0, `chunk` up to 12): line spectra at 10 000, 50 000
    and 72 727 chips/s and dim 10/50/90, and F2's 5-ms window means at dim 50 against ±40 000 / r points."""
    spectra, f2 = [], []
    for burst, chunk in V13_SCHEDULES:
        for rate in (10000, 50000, 72727):
            s = Settings(burst=burst, chunk=chunk, rate=rate)
            spectra += [{"burst": burst, "chunk": chunk, **spectrum(s.with_value("dim", d))} for d in (10, 50, 90)]
            dev = window_deviation(s)
            f2.append({"burst": burst, "chunk": chunk, "rate": rate, "dim": 50, "max_deviation_points": dev,
                       "x_rate_over_20000": dev * rate / 20000, "within_f2": dev <= 40000 / rate})
    return {"spectra": spectra, "f2": f2, "worst_ratio_to_ieee1789_low_risk":
            max(x["worst_ratio_to_ieee1789_low_risk"] for x in spectra),
            "method": "reference light of channel 0 over one schedule cycle, as `light` (the firmware's edges "
                      "equal the reference's: test_luminaire_sim.py::test_record_only_chunk_12_for_two_seconds)"}


V14_RATES = (10000, 50000, 72727)


def v14_light() -> dict[str, object]:
    """SPEC §1.4 for v1.4's compact record on the record-only schedule (`record compact burst 0 chunk 9`: two
    9-byte fragments, 408 chips a cycle), as `schedule_light` measures a schedule."""
    return {**schedule_light(0, 9, "compact"),
            "method": "reference light of channel 0 over one schedule cycle, as `light` (the firmware's edges "
                      "equal the reference's: test_luminaire_sim.py::"
                      "test_compact_record_provisioned_over_the_console_for_two_seconds)"}


def v14_azimuth() -> dict[str, object]:
    """The compact record's AZ (SPEC §3.1's CORDIC) as avr-gcc builds it, over the vector `azimuth`'s pairs on
    the simulated board: agreement with the vector and the cycles of a call."""
    case = next(c for c in json.loads((ROOT / "protocol" / "vectors" / "record.json").read_text())["cases"]
                if c["kind"] == "azimuth")
    got = azimuth_on_avr([(dx, dy) for dx, dy in case["input"]["pairs"]])
    cycles = [c for _, c in got]
    return {"pairs": len(got), "equal_to_vector": sum(a == w for (a, _), w in zip(got, case["expect"]["az"],
                                                                                    strict=True)),
            "cycles_min": min(cycles), "cycles_max": max(cycles),
            "method": "firmware/sim/selftest/azimuth_cycles.cpp: al::azimuth16 timed by Timer1 at clk/1 with "
                      "interrupts off; computed when the settings change, outside the FIFO refill, with the "
                      "FIFO pumped every 4 of its 20 steps"}


SCHEDULE_LIGHT = ((1, 6, "compact"),)  # (burst, chunk, record): schedules SPEC names for a use, beside those above


def schedule_light(burst: int, chunk: int, record: str) -> dict[str, object]:
    """SPEC §1.4 for one schedule, as v14_light measures its own: line spectra at V14_RATES and dim 10/50/90, F2
    at dim 50."""
    spectra, f2 = [], []
    for rate in V14_RATES:
        s = Settings(record=record, burst=burst, chunk=chunk, rate=rate)
        spectra += [spectrum(s.with_value("dim", d)) for d in (10, 50, 90)]
        dev = window_deviation(s)
        f2.append({"rate": rate, "dim": 50, "max_deviation_points": dev, "x_rate_over_20000": dev * rate / 20000,
                   "within_f2": dev <= 40000 / rate})
    return {"schedule": f"record {record}, burst {burst}, chunk {chunk}", "spectra": spectra, "f2": f2,
            "worst_ratio_to_ieee1789_low_risk": max(x["worst_ratio_to_ieee1789_low_risk"] for x in spectra)}


def v14_compact() -> dict[str, object]:
    """Everything `--only v14` measures (the build's size included)."""
    return {**v14_light(), "azimuth": v14_azimuth(),
            "size": json.loads((FIRMWARE / "build" / "size.json").read_text())}


def fast_runs(ms: float) -> dict[str, object]:
    """Every FAST_RATES x FAST_DIMS run, and the highest rate exact at every dim."""
    runs = []
    for rate in FAST_RATES:
        for dim in FAST_DIMS:
            r = fast_run(rate, dim, ms)
            runs.append(r)
            if "crashed" in r:
                print(f"fast {rate:6d}/s P={r['P']} dim {dim}: crashed: {r['crashed']}", flush=True)
                continue
            print(f"fast {rate:6d}/s P={r['P']} dim {dim}: exact={r['exact']} equal={r['edges_equal_reference']} "
                  f"n={r['edges_compared']} max={r['error_cycles']['max']} replies {r['replies']}/{r['lines_sent']} "
                  f"(ERR {r['error_replies']})", flush=True)
    exact = [rt for rt in FAST_RATES if all(r["exact"] for r in runs if r["rate"] == rt)]
    return {"note": f"{ms / 1000:g} simulated s per rate and dim, console lines (GET, STATUS, SET grid/code to "
                    "their values) fed at the line rate, so RX saturates and most replies are ERR 13; exact = "
                    "every edge has the reference's level and lies within 16 cycles of it; rates above the "
                    f"protocol's top ({TOP_RATE}) run a probe build with the console's range raised",
            "runs": runs, "highest_exact_rate": max(exact, default=0)}


def machine() -> str:
    """The machine and simulator this ran on, as measured (not written by hand)."""
    sim = subprocess.run(["dpkg-query", "-W", "-f", "${Version}", "simavr"], capture_output=True, text=True)
    version = sim.stdout.strip() if sim.returncode == 0 else "unknown"
    return (f"{os.cpu_count()}-core {platform.machine()} ({platform.system()} {platform.release()}), "
            f"simavr {version} (cycle-exact at 16 MHz)")


def main() -> None:
    """Run everything and write bench/results/firmware.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fuzz", type=int, default=10000, help="fuzz lines")
    parser.add_argument("--resets", type=int, default=200, help="resets during SAVE")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per edge-timing run")
    parser.add_argument("--only", choices=["light", "mode_switch", "fast", "v13", "v14", "schedules"],
                        help="recompute only this part into the existing JSON")
    args = parser.parse_args()
    if args.only == "light":
        result = json.loads(OUT.read_text())
        result["light"] = light_measurement()
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        print(f"light: {json.dumps(result['light']['spectra'][4])}; wrote {OUT.relative_to(ROOT)}")
        return
    if args.only == "schedules":
        result = json.loads(OUT.read_text())
        result["schedule_light"] = {f"burst{b}_chunk{c}_{r}": schedule_light(b, c, r) for b, c, r in SCHEDULE_LIGHT}
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        for k, v in result["schedule_light"].items():
            print(f"{k}: worst IEEE 1789 ratio {v['worst_ratio_to_ieee1789_low_risk']:.3f}")
        return
    if args.only == "v13":
        subprocess.run(["make", "-s", "-C", str(FIRMWARE), "all"], check=True, capture_output=True)
        result = json.loads(OUT.read_text())
        result["v13_schedules"] = {**v13_light(), "size": json.loads((FIRMWARE / "build" / "size.json").read_text())}
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        worst = result["v13_schedules"]["worst_ratio_to_ieee1789_low_risk"]
        print(f"v13 schedules: worst IEEE 1789 ratio {worst:.3f}; wrote {OUT.relative_to(ROOT)}")
        return
    if args.only == "v14":
        subprocess.run(["make", "-s", "-C", str(FIRMWARE), "all", "sim"], check=True, capture_output=True)
        result = json.loads(OUT.read_text())
        result["v14_compact"] = v14 = v14_compact()
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        az = v14["azimuth"]
        print(f"v14 compact: worst IEEE 1789 ratio {v14['worst_ratio_to_ieee1789_low_risk']:.3f}; "
              f"AZ {az['equal_to_vector']}/{az['pairs']} as the vector, {az['cycles_min']}..{az['cycles_max']} cycles; "
              f"wrote {OUT.relative_to(ROOT)}")
        return
    if args.only == "fast":
        subprocess.run(["make", "-s", "-C", str(FIRMWARE), "all", "sim"], check=True, capture_output=True)
        result = json.loads(OUT.read_text())
        result["fast_chips"] = fast = fast_runs(min(args.seconds, 5.0) * 1000.0)
        fast["light"] = fast_light()
        result["isr_cycles"] = isr_bounds()  # the chip ISR and its flash change with the chip path
        result["highest_chip_rate_sustained_with_traffic"] = fast["highest_exact_rate"]
        result["rate_note"] = RATE_NOTE
        result["size"] = json.loads((FIRMWARE / "build" / "size.json").read_text())
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        print(f"fast chips: highest exact rate {fast['highest_exact_rate']}; wrote {OUT.relative_to(ROOT)}")
        return
    if args.only == "mode_switch":
        result = json.loads(OUT.read_text())
        result["mode_switch"] = switches = mode_switch_runs()
        OUT.write_text(json.dumps(result, indent=1) + "\n")
        print(f"mode switch: {switches['switches']} switches, {switches['simulated_s']} s simulated, longest dark "
              f"{switches['longest_dark_cycles']} cycles, {switches['pauses']} runs paused; "
              f"wrote {OUT.relative_to(ROOT)}")
        return
    subprocess.run(["make", "-s", "-C", str(FIRMWARE), "all", "sim"], check=True, capture_output=True)
    t0 = time.monotonic()
    edges = []
    for rate in RATES:
        for dim in DIMS:
            r = edge_run(rate, dim, True, args.seconds * 1000.0)
            edges.append(r)
            e = r["error_cycles"]
            print(f"edges {rate:5d}/s dim {dim:3d} traffic=True {args.seconds:.0f} s: "
                  f"equal={r['edges_equal_reference']} n={e['n']} p50={e['p50']:.0f} p99.9={e['p99_9']:.1f} "
                  f"max={e['max']} spread={e['spread']} level {r['level_min_pct']:.2f}..{r['level_max_pct']:.2f} %",
                  flush=True)
    hangs = [hang_run(dim) for dim in (20, 50, 80)]
    for h in hangs:
        print(f"hang at dim {h['dim']}: 5-ms windows {h['level_min_pct']:.2f}..{h['level_max_pct']:.2f} % "
              f"over {h['windows']} windows until the watchdog reset", flush=True)
    flood = pty_flood_runs(10)
    print(f"pty flood at 50000 chips/s: {flood}", flush=True)
    sustained = [r for r in edges if r["traffic"] and r["edges_equal_reference"] and r["error_cycles"]["max"] <= 16]
    size = json.loads((FIRMWARE / "build" / "size.json").read_text())
    fuzz = fuzz_run(args.fuzz)
    print(f"fuzz: {fuzz}", flush=True)
    power = power_fail_run(args.resets)
    print(f"power-fail: {power}", flush=True)
    fast = {**fast_runs(min(args.seconds, 5.0) * 1000.0), "light": fast_light()}
    result = {
        "machine": machine(),
        "highest_chip_rate_sustained_with_traffic": max([*(int(r["rate"]) for r in sustained),
                                                         fast["highest_exact_rate"]]),
        "rate_note": RATE_NOTE,
        "edge_timing_note": f"{args.seconds:g} simulated s per rate and dim, console saturated at 115200 baud "
                            "(RX fed at the line rate, replies filling TX); error = recorded edge - reference "
                            "edge - the median offset, cycles",
        "edge_timing": edges,
        "hang": hangs,
        "light": light_measurement(),
        "mode_switch": mode_switch_runs(),
        "edge_timing_pty_flood": flood,
        "isr_cycles": isr_bounds(),
        "fast_chips": fast,
        "v13_schedules": {**v13_light(), "size": size},
        "v14_compact": v14_compact(),
        "schedule_light": {f"burst{b}_chunk{c}_{r}": schedule_light(b, c, r) for b, c, r in SCHEDULE_LIGHT},
        "size": size,
        "fuzz": fuzz,
        "power_fail": power,
        "wall_s": round(time.monotonic() - t0, 1),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {OUT.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
