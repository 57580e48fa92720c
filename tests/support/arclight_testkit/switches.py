"""Beacon <-> frames switches through the console while the light runs, fed in simulated time (after the boot,
lines paced by CRs), so that a loaded machine changes nothing: the light's longest dark stretch and the
beacon's runs. Shared by tests/firmware/test_luminaire_sim.py and bench/firmware_bench.py."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arclight.board import SimBoard
from arclight.board.simboard import transmission
from arclight.protocol.settings import Settings
from arclight_testkit.eeprom import eeprom_image

MS = 16_000  # cycles per millisecond
START = [b"SET mode freq", b"SET freq 10000", b"SET dim 20", b"SET rate 25000", b"SET mode vpa"]
# 25000 chips/s (P = 640) at dim 20: the longest dark stretch is an ON chip's dark end and 3 OFF chips (SFD_L);
# the beacon at 10000 Hz dim 20 is dark 1280 of 1600 cycles, lit 320 (one fallback chip made 2,880).
LONGEST_DARK = 4 * 640 - 256
BEACON_LIT = 320
FRAME_LIT = 256


def paced(lines: list[bytes], gaps: list[int]) -> bytes:
    """Console input with `gaps[i]` CRs (one byte time each, ignored by the console) after line i: lines
    arriving at chosen simulated times, as a client that waits for each reply sends them."""
    return b"".join(line + b"\n" + b"\r" * gap for line, gap in zip(lines, gaps, strict=True))


@dataclass(frozen=True)
class SwitchRun:
    """What one board did over its switches."""

    switches: int  # freq -> vpa switches after the start (each `SET mode freq`, then `SET mode vpa`)
    replies: list[bytes]
    longest_dark: int  # cycles, the whole run
    beacon_runs: int  # stretches of beacon pulses between frames, after START
    frame_pulses: np.ndarray  # lit pulse widths in the last 10 ms (the frames at 25000 chips/s dim 20)
    simulated_s: float


def switch_run(gaps_after_freq: list[int], settle: int = 60) -> SwitchRun:
    """START, then per entry `SET mode freq`, that many byte times, `SET mode vpa`, `settle` byte times."""
    lines, gaps = list(START), [40] * len(START)
    for g in gaps_after_freq:
        lines += [b"SET mode freq", b"SET mode vpa"]
        gaps += [int(g), settle]
    # the input's bytes at the line rate (~1389 cycles each; simavr's byte time is a little longer), then 30 ms
    ms = 20 + 1.5 * 1389 * (sum(gaps) + sum(len(line) + 1 for line in lines)) / MS + 30
    with SimBoard(record=True, duration_ms=ms, eeprom=eeprom_image(Settings()), uart_input=paced(lines, gaps),
                  uart_input_from=20 * MS) as board:
        if board.wait(timeout=600) != 0:
            raise RuntimeError(board.stderr())
        wave, out = board.waveform(), board.uart_output()
    replies = [r for r in out.split(b"\r\n") if r.startswith((b"OK", b"ERR"))]
    cyc, ch = transmission(wave)
    gaps_c = np.diff(cyc)
    lit = ch[:-1] != 0
    pulses = gaps_c[lit]
    frames = np.nonzero(np.abs(pulses - FRAME_LIT) <= 16)[0]  # from the first frame at 25000 chips/s dim 20 on
    beacon = np.abs(pulses[frames[0] if frames.size else pulses.size:] - BEACON_LIT) <= 16  # a beacon period's
    runs = int(np.count_nonzero(beacon[1:] & ~beacon[:-1]))
    tail = (cyc > int(wave.cycle[-1]) - 10 * MS)[:-1]
    return SwitchRun(len(gaps_after_freq), replies, int(gaps_c[~lit].max()), runs, gaps_c[tail & lit], ms / 1000)
