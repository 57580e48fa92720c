"""The real firmware ELF on the simulated board: banner over pyserial, chip-edge timing, parallel runs,
resets with EEPROM kept, and avrdude flashing through optiboot."""

from __future__ import annotations

import argparse
import errno
import json
import os
import random
import re
import select
import shutil
import signal
import subprocess
import sys
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from arclight.board import SimBoard, SimBoardError, open_port
from arclight.board.simboard import find_harness
from arclight_testkit.azimuth import azimuth_on_avr

ROOT = Path(__file__).resolve().parents[2]
FIRMWARE = ROOT / "firmware"
BUILD = FIRMWARE / "build"
BANNER = b"ARCLIGHT BOOT fw=0.1.0 proto=1"
CYCLES_PER_CHIP = 320  # 16 MHz / 50 kchips/s
SELFTEST_ELF = BUILD / "sim" / "selftest_eeprom_counter.elf"
UNO_HEX = BUILD / "uno" / "arclight_luminaire.hex"


pytestmark = [pytest.mark.sim, pytest.mark.usefixtures("sim_built")]


def edge_errors(cycles: np.ndarray, period: int) -> np.ndarray:
    """Each edge's distance in cycles from the ideal chip grid anchored at the first edge."""
    rel = cycles.astype(np.int64) - int(cycles[0])
    return rel - np.round(rel / period).astype(np.int64) * period


def test_boot_banner_over_pyserial() -> None:
    port = open_port("sim://uno")
    try:
        line = port.readline()
        assert line.startswith(BANNER), line  # the console may append settings=... (SPEC 6.1)
    finally:
        port.close()
    assert getattr(port, "board", None) is None  # closing the port stopped the harness


def test_nano_build_boots_too() -> None:
    with SimBoard(board="nano", duration_ms=10) as board:  # the SPEC 6.1 banner takes ~5 ms on the line
        board.wait(timeout=20)
        assert BANNER in board.uart_output()


def test_chip_edges_on_ideal_grid() -> None:
    with SimBoard(record=True, duration_ms=200) as board:
        assert board.wait(timeout=30) == 0
        wave = board.waveform()
        speed, cpu_speed = board.speed(), board.cpu_speed()
    assert wave.channels[0] == 0
    started = wave.cycle > 0
    cyc, chans = wave.cycle[started], wave.channels[started]
    assert np.all(chans & ~np.uint8(0x1F) == 0), "a pin beyond PB0..PB4 in the channel column"
    # The first store is the direct write in board_chip_timer_start(); the grid starts at the ISR's.
    # Whatever the application sends (idle today, frames later), every edge must sit on the chip grid.
    isr = cyc[1:]
    err = np.abs(edge_errors(isr, CYCLES_PER_CHIP))
    p50, p999, worst = np.percentile(err, 50), np.percentile(err, 99.9), int(err.max())
    print(f"\nchip edges: n={isr.size} p50={p50:.0f} p99.9={p999:.1f} max={worst} cycles; "
          f"harness {speed}x real time, {cpu_speed}x per CPU second")
    chips = (200 * 16_000 - int(isr[0])) // CYCLES_PER_CHIP
    # Manchester has an edge in every bit (every 2 chips) at least; idle has one at every chip.
    assert chips // 2 - 2 <= isr.size <= chips + 2, (isr.size, chips)
    assert worst <= 16, f"edge error {worst} cycles exceeds 1 us"
    # No edge missing: consecutive edges are 1..3 chips apart (3 = the longest run, SPEC 1.4).
    gaps = np.diff(isr.astype(np.int64))
    assert np.all((gaps >= CYCLES_PER_CHIP - 16) & (gaps <= 3 * CYCLES_PER_CHIP + 16))
    # Faster than real time per CPU second of the harness (the wall-clock ratio also counts the time other
    # work on a loaded machine takes the core away: it may drop below 1 there without the harness changing).
    assert cpu_speed is not None and cpu_speed > 1.0, f"harness slower than real time: {cpu_speed}x per CPU second"


def test_chip_edges_stay_on_grid_with_console_traffic() -> None:
    # A saturated 115200-baud RX line (the harness feeds the input file at the line rate from cycle 0, so the
    # run is deterministic): the UART ISRs must not push chip edges off the grid by more than 1 us. (A flood
    # through the pty lands at random phases against the chip grid: bench/firmware_bench.py runs that case
    # ten times, `edge_timing_pty_flood`.)
    junk = bytes(range(256)) + b"HELLO\r\n" * 8  # binary garbage and unknown commands
    with SimBoard(record=True, duration_ms=300, uart_input=junk * 12) as board:
        assert board.wait(timeout=60) == 0
        wave = board.waveform()
        received = int(re.search(r"in (\d+) B", board.stderr()).group(1))
    isr = wave.cycle[wave.cycle > 0][1:]
    err = np.abs(edge_errors(isr, CYCLES_PER_CHIP))
    p50, p999, worst = np.percentile(err, 50), np.percentile(err, 99.9), int(err.max())
    print(f"\nchip edges with {received} B of console input: n={isr.size} p50={p50:.0f} "
          f"p99.9={p999:.1f} max={worst} cycles")
    assert received > 1000, "the console traffic did not reach the simulated UART"
    assert worst <= 16, f"edge error {worst} cycles exceeds 1 us under console traffic"
    gaps = np.diff(isr.astype(np.int64))
    assert np.all(gaps <= 3 * CYCLES_PER_CHIP + 16), "the light stalled under console traffic"


@pytest.mark.parametrize("rate", [1_000, 10_000, 50_000])
def test_uart_full_duplex_echo_is_exact_and_edges_hold(rate: int) -> None:
    # Board-layer self-test firmware echoes UART0 while emitting chips: RX and TX ISRs both busy.
    period = 16_000_000 // rate
    data = bytes(random.Random(rate).randrange(256) for _ in range(2000))
    eeprom = rate.to_bytes(4, "little")
    with SimBoard(BUILD / "sim" / "selftest_uart_echo.elf", record=True, wait_client=True, eeprom=eeprom) as board:
        port = board.open_serial(timeout=10)
        assert port.readline() == b"ECHO READY\r\n"
        writer = threading.Thread(target=port.write, args=(data,))
        writer.start()
        echoed = port.read(len(data))
        writer.join()
        port.close()
        board.stop()
        wave = board.waveform()
    assert echoed == data, f"echo differs: got {len(echoed)} of {len(data)} bytes"
    chans = wave.channels[wave.cycle > 0]
    assert set(np.unique(chans).tolist()) == {0x00, 0x1F}
    assert np.all(chans[1:] != chans[:-1]), "the idle pattern skipped a chip (FIFO underrun?)"
    isr = wave.cycle[wave.cycle > 0][1:]
    assert isr.size > 100
    err = np.abs(edge_errors(isr, period))
    print(f"\n{rate} chips/s, {len(data)} B full-duplex echo: n={isr.size} p50={np.percentile(err, 50):.0f} "
          f"p99.9={np.percentile(err, 99.9):.1f} max={int(err.max())} cycles")
    assert int(err.max()) <= 16


def test_period_change_lands_on_its_chip() -> None:
    # Board-layer self-test firmware: 320 cycles/chip, chip 1000 on 800, chip 2000 on 320 again.
    elf = BUILD / "sim" / "selftest_period_change.elf"
    with SimBoard(elf, record=True, duration_ms=120) as board:
        assert board.wait(timeout=30) == 0
        wave = board.waveform()
    starts = wave.cycle[wave.cycle > 0].astype(np.int64)  # starts[k] = start of chip k
    durations = np.diff(starts)
    assert durations.size > 2100
    assert np.all(np.abs(durations[5:1000] - 320) <= 1)
    assert np.all(durations[1000:2000] == 800), np.unique(durations[1000:2000])
    assert np.all(np.abs(durations[2000:] - 320) <= 1)


def test_compact_record_azimuth_on_the_avr_equals_the_vector() -> None:
    """SPEC §3.1's integer CORDIC as avr-gcc builds the firmware's al::azimuth16 (int is 16 bits there, the
    table in flash): every pair of the vector `azimuth` gives its AZ (the native test checks the x86 build)."""
    case = next(c for c in json.loads((ROOT / "protocol" / "vectors" / "record.json").read_text())["cases"]
                if c["kind"] == "azimuth")
    got = azimuth_on_avr([(dx, dy) for dx, dy in case["input"]["pairs"]])
    assert [az for az, _ in got] == case["expect"]["az"]
    cycles = [c for _, c in got]
    print(f"\nAZ on the AVR: {len(got)} pairs as the vector, {min(cycles)}..{max(cycles)} cycles a call")
    assert 0 < min(cycles)


def test_watchdog_reset_and_reset_cause() -> None:
    # Self-test firmware prints board_reset_cause() and lets the watchdog reset it once per boot cause.
    elf = BUILD / "sim" / "selftest_watchdog.elf"
    with SimBoard(elf, duration_ms=100, reset_at=[800_000]) as board:
        assert board.wait(timeout=30) == 0
        causes = re.findall(rb"CAUSE (\d+)", board.uart_output())
    # power-on, watchdog, external (--reset-at sets EXTRF), watchdog; then it stays up.
    assert causes == [b"1", b"8", b"2", b"8"], causes


def test_open_port_plain_urls() -> None:
    port = open_port("loop://")
    try:
        port.write(b"PING\n")
        assert port.readline() == b"PING\n"
    finally:
        port.close()
    with pytest.raises(Exception, match="cannot open port"):
        open_port("/dev/does-not-exist-arclight")


def test_two_harnesses_in_parallel_do_not_collide() -> None:
    a = SimBoard(record=True, duration_ms=40, wait_client=True)
    b = SimBoard(record=True, duration_ms=40, wait_client=True)
    with a, b:
        assert a.pty != b.pty and a.workdir != b.workdir
        pa, pb = a.open_serial(), b.open_serial()
        try:
            assert pa.readline().startswith(BANNER)
            assert pb.readline().startswith(BANNER)
        finally:
            pa.close()
            pb.close()
        assert a.wait(timeout=30) == 0 and b.wait(timeout=30) == 0
        wa, wb = a.waveform(), b.waveform()
    # Same firmware, same simulated time: the two recordings match change for change, to the cycle, though their
    # power-up RAM and so their serial numbers differ (the next test); a collision would change the content.
    assert len(wa) > 1000
    assert np.array_equal(wa.as_array(), wb.as_array())


def test_first_boot_takes_the_same_cycles_whatever_serial_it_draws() -> None:
    # A fresh board's first boot writes the serial number it draws from power-up RAM (SPEC §7). An EEPROM write
    # that skipped a byte already holding its value (0xFF, erased) by a shorter path made that boot 8 cycles
    # shorter per 0xFF byte: two boards in parallel came 8 cycles apart in ~1 run of 25. SRAM seed 31 draws a
    # serial with one 0xFF byte, seed 1 one without.
    waves, serials = [], []
    for seed in (31, 1):
        with SimBoard(record=True, duration_ms=10, sram_seed=seed) as board:
            assert board.wait(timeout=30) == 0
            waves.append(board.waveform())
            serials.append(board.eeprom()[0x3F0:0x3F5])  # SPEC §7: 4 bytes and their crc8
    assert [s.count(0xFF) for s in serials] == [1, 0], [s.hex() for s in serials]  # what the test is about
    assert serials[0] != serials[1] and len(waves[0]) > 100
    first = [int(w.cycle[1]) for w in waves]
    assert np.array_equal(waves[0].as_array(), waves[1].as_array()), f"first edges at cycles {first}"


def read_until_hangup(fd: int, timeout: float = 10.0) -> bytes:
    """Everything a pty client reads until the harness hangs the pty up (EOF or EIO)."""
    got = bytearray()
    while select.select([fd], [], [], timeout)[0]:
        try:
            chunk = os.read(fd, 4096)
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise
            return bytes(got)
        if not chunk:
            return bytes(got)
        got += chunk
    pytest.fail(f"the pty was not hung up within {timeout} s")


def test_a_client_reading_as_the_budget_ends_gets_every_byte() -> None:
    # The echo firmware answers a stream until the cycle budget ends, so the last bytes reach the pty just before
    # the harness exits; it must not hang the pty up (which discards unread bytes) before the client has them all.
    # It took the slave's FIONREAD 0 for "all read" while the last bytes were still in the kernel's flip buffer:
    # 32 of 50 runs lost 1-210 of ~210 bytes (and a boot banner was lost once in ~4 100 parallel-board pairs).
    elf = BUILD / "sim" / "selftest_uart_echo.elf"
    for _ in range(6):
        with SimBoard(elf, wait_client=True, duration_ms=20, uart_input=bytes(range(256)) * 4) as board:
            assert board.pty is not None
            fd = os.open(board.pty, os.O_RDWR | os.O_NOCTTY)
            try:
                tty.setraw(fd)
                board.release()
                got = read_until_hangup(fd)
            finally:
                os.close(fd)
            assert board.wait(timeout=10) == 0
            sent = board.uart_output()
        assert len(sent) > 100 and got == sent, f"the client got {len(got)} of the {len(sent)} bytes sent"


def test_reset_at_restarts_the_firmware() -> None:
    resets = [400_000, 1_000_003]
    with SimBoard(record=True, duration_ms=100, reset_at=resets) as board:
        assert board.wait(timeout=30) == 0
        out = board.uart_output()
        wave = board.waveform()
        assert board.stderr().count("RESET at cycle") == 2
    assert out.count(b"ARCLIGHT BOOT") == 3
    # The LEDs go dark at each reset, stay dark while the firmware boots, then the light resumes.
    for r in resets:
        at = int(np.searchsorted(wave.cycle, r + 4, side="right")) - 1  # state just after the reset
        assert wave.channels[at] == 0
        assert int(wave.cycle[at + 1]) - r > 1_000  # (today ~52k cycles: banner, then the first chip)
    assert int(wave.cycle[-1]) > 100 * 16_000 - 10 * 16_000, "no light in the last 10 ms"


def test_firmware_eeprom_writes_survive_resets(tmp_path: Path) -> None:
    # Harness self-test firmware: counts boots in EEPROM byte 0 and prints BOOTCOUNT n.
    ee = tmp_path / "ee.bin"
    with SimBoard(SELFTEST_ELF, duration_ms=40, reset_at=[100_000, 300_000, 500_000], eeprom=ee) as board:
        assert board.wait(timeout=30) == 0
        out = board.uart_output()
    assert re.findall(rb"BOOTCOUNT (\d+)", out) == [b"1", b"2", b"3", b"4"]
    assert ee.read_bytes()[0] == 4
    with SimBoard(SELFTEST_ELF, duration_ms=5, eeprom=ee) as board:  # a later run continues from the file
        board.wait(timeout=30)
        assert b"BOOTCOUNT 5" in board.uart_output()


@pytest.mark.skipif(shutil.which("avrdude") is None, reason="avrdude not installed (`make setup`)")
def test_avrdude_flashes_through_optiboot_and_image_boots() -> None:
    with SimBoard(bootloader="optiboot", wait_client=True) as board:  # empty application flash
        t0 = time.monotonic()
        proc = subprocess.run(
            ["timeout", "60", "avrdude", "-c", "arduino", "-p", "m328p", "-P", str(board.pty), "-b", "115200",
             "-D", "-U", f"flash:w:{UNO_HEX}:i"],
            capture_output=True, text=True,
        )
        took = time.monotonic() - t0
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert re.search(r"\d+ bytes of flash verified", proc.stderr), proc.stderr[-2000:]
        print(f"\navrdude flashed and verified {UNO_HEX.stat().st_size} B of hex in {took:.2f} s")
        # optiboot leaves through a watchdog reset; the flashed image then boots and prints its banner.
        board.wait_uart(BANNER, timeout=10)


def test_bad_inputs_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(SimBoardError, match="make firmware"):
        SimBoard(tmp_path / "missing.elf")
    with pytest.raises(SimBoardError, match="board must be one of"):
        open_port("sim://mega")
    with pytest.raises(SimBoardError, match="unknown sim:// option"):
        open_port("sim://uno?speed=9")
    harness = find_harness()
    proc = subprocess.run([str(harness), "--cycles", "-5", "x.elf"], capture_output=True, text=True)
    assert proc.returncode == 2 and "non-negative integer" in proc.stderr
    proc = subprocess.run([str(harness), str(tmp_path / "nope.elf")], capture_output=True, text=True)
    assert proc.returncode != 0 and "make firmware" in proc.stderr
    proc = subprocess.run([str(harness)], capture_output=True, text=True)
    assert proc.returncode == 2 and "--bootloader" in proc.stderr


def test_harness_stops_cleanly_on_sigterm() -> None:
    board = SimBoard().start()  # no budget: runs until told to stop
    time.sleep(0.3)
    assert board.running
    assert board.stop() == 0
    assert board.done_line is not None and "reason=signal" in board.done_line
    board.close()
    assert not os.path.exists(board.workdir)


def test_stop_from_two_threads_at_once_records_one_result() -> None:
    """A timer's stop() (a board unplugged mid-test) racing close() on leaving the with-block: no error, one result."""
    import threading

    for _ in range(5):
        board = SimBoard().start()
        gate = threading.Barrier(3)
        errors: list[BaseException] = []

        def stop_at_gate(
            board: SimBoard = board, gate: threading.Barrier = gate, errors: list[BaseException] = errors
        ) -> None:
            gate.wait()
            try:
                board.stop()
            except BaseException as exc:  # noqa: BLE001 (the race's failure is what is recorded)
                errors.append(exc)

        threads = [threading.Thread(target=stop_at_gate) for _ in range(2)]
        for thread in threads:
            thread.start()
        gate.wait()
        board.close()
        for thread in threads:
            thread.join(timeout=20)
        assert errors == [] and board.proc is None and board.done_line is not None


def test_sim_command_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from arclight.commands import sim

    parser = argparse.ArgumentParser(prog="arclight sim")
    sim.register(parser)
    csv = tmp_path / "pins.csv"
    args = parser.parse_args(["board", "--record", str(csv), "--duration-ms", "10", "--no-wait"])
    before = signal.getsignal(signal.SIGTERM)
    assert sim.run(args) == 0
    # its SIGTERM handler goes with it: left in this process, it hung a later multiprocessing pool's terminate()
    assert signal.getsignal(signal.SIGTERM) is before
    assert capsys.readouterr().out.startswith("PTY /dev/pts/")
    assert csv.read_text().startswith("cycle,portb,pd7\n0,0,0\n")


def test_a_board_ends_with_the_process_that_started_it() -> None:
    # a killed test run once left a board (`--wait-client`, no budget) spinning for an hour under init
    elf = BUILD / "uno" / "arclight_luminaire.elf"
    starter = ("import subprocess, sys, time\n"
               f"p = subprocess.Popen([{str(find_harness())!r}, '--wait-client', {str(elf)!r}],"
               " stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)\n"
               "print(p.pid, flush=True)\n"
               "p.stdout.readline()\n"  # its PTY line: the board is up
               "import os; os._exit(0)\n")
    proc = subprocess.run([sys.executable, "-c", starter], capture_output=True, text=True, timeout=30)
    pid = int(proc.stdout.split()[0])
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    pytest.fail("the board outlived the process that started it")
