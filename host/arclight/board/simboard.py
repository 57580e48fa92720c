"""A simulated luminaire board: runs firmware/build/sim/arclight-simboard on the built firmware ELF.

The harness exposes UART0 as a pty, records the LED channel pins with cycle timestamps, resets the
MCU at chosen cycles and keeps the EEPROM in a file; this class starts and stops it and reads what it
wrote. Each instance works in its own temporary folder, so parallel boards never collide.
"""

from __future__ import annotations

import os
import re
import selectors
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import numpy as np

from arclight.paths import firmware_build, special_file_problem

if TYPE_CHECKING:
    import serial

F_CPU_HZ = 16_000_000
EEPROM_SIZE = 1024
BOARDS = ("uno", "nano")
HARNESS_NAME = "arclight-simboard"
ELF_NAME = "arclight_luminaire.elf"


class SimBoardError(RuntimeError):
    """The simulated board cannot start or misbehaved; the message names the way out."""


@dataclass(frozen=True)
class PinWaveform:
    """Recorded pin changes: cycle of each change and the pin levels from then on."""

    cycle: np.ndarray  # uint64, CPU cycles at 16 MHz since the harness started
    channels: np.ndarray  # uint8, bit i = LED channel i (PB0..PB4)
    ws2812: np.ndarray  # uint8, PD7 level

    def __len__(self) -> int:
        """Number of recorded changes (the first row is the state at cycle 0)."""
        return int(self.cycle.size)

    def as_array(self) -> np.ndarray:
        """The waveform as one (N, 3) uint64 array: cycle, channels, ws2812."""
        return np.stack([self.cycle, self.channels.astype(np.uint64), self.ws2812.astype(np.uint64)], axis=1)

    def seconds(self) -> np.ndarray:
        """Change times in seconds."""
        return self.cycle.astype(np.float64) / F_CPU_HZ


def transmission(wave: PinWaveform, after_cycle: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Channel edges (cycle, mask) from the first lit edge after `after_cycle` on, repeats dropped."""
    cyc = wave.cycle.astype(np.int64)
    ch = wave.channels.astype(np.int64)
    keep = np.ones(cyc.size, dtype=bool)
    keep[1:] = ch[1:] != ch[:-1]
    cyc, ch = cyc[keep], ch[keep]
    sel = cyc > after_cycle
    cyc, ch = cyc[sel], ch[sel]
    first = int(np.argmax(ch != 0)) if np.any(ch != 0) else cyc.size
    return cyc[first:], ch[first:]


def read_waveform(path: Path) -> PinWaveform:
    """Load a harness CSV record (`cycle,portb,pd7`) into arrays; SimBoardError in one line for a file that is
    not one (a pipe or device is refused before it is opened: the read would block or never end)."""
    path = Path(path)
    if path.suffix.lower() == ".vcd":
        raise SimBoardError(f"{path}: VCD records are for viewers (GTKWave); record CSV to load arrays")
    problem = special_file_problem(path, "a pin record")
    if problem:
        raise SimBoardError(problem)
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.uint64, ndmin=2)
    except IsADirectoryError:
        raise SimBoardError(f"{path}: is a folder, not a pin record; give the CSV file the harness recorded "
                            "(--record)") from None
    except OSError as exc:
        why = exc.strerror or "no such file"  # numpy's own FileNotFoundError has no strerror
        raise SimBoardError(f"{path}: cannot read the pin record ({why})") from None
    except ValueError as exc:
        raise SimBoardError(f"{path}: not a pin record (cycle,portb,pd7 CSV): {str(exc).splitlines()[0]}") from None
    if data.size == 0:
        data = np.zeros((0, 3), dtype=np.uint64)
    return PinWaveform(cycle=data[:, 0], channels=data[:, 1].astype(np.uint8), ws2812=data[:, 2].astype(np.uint8))


def find_harness(build: Path | None = None) -> Path:
    """Path of the built harness, or an error naming the make target that builds it."""
    path = (build or firmware_build()) / "sim" / HARNESS_NAME
    if not path.is_file() or not os.access(path, os.X_OK):
        raise SimBoardError(f"simulation harness {path} not built: run `make firmware sim` (or `make -C firmware sim`)")
    return path


def find_elf(board: str = "uno", build: Path | None = None) -> Path:
    """Path of the built firmware ELF for a board, or an error naming `make firmware`."""
    if board not in BOARDS:
        raise SimBoardError(f"unknown board {board!r}: choose one of {', '.join(BOARDS)}")
    path = (build or firmware_build()) / board / ELF_NAME
    if not path.is_file():
        raise SimBoardError(f"firmware {path} not built: run `make firmware`")
    return path


class SimBoard:
    """Start/stop one simulated ATmega328P board; use as a context manager."""

    def __init__(
        self,
        elf: Path | str | None = None,
        *,
        board: str = "uno",
        bootloader: str | None = None,
        wait_client: bool = False,
        record: bool | Path = False,
        cycles: int | None = None,
        duration_ms: float | None = None,
        reset_at: Sequence[int] = (),
        hang_at: Sequence[int] = (),
        eeprom: bytes | Path | None = None,
        realtime: bool | None = None,
        workdir: Path | None = None,
        harness: Path | None = None,
        keep_workdir: bool = False,
        uart_input: bytes | None = None,
        uart_input_from: int = 0,
        watch_eeprom: bool = False,
        dtr_reset: bool = False,
        sram_seed: int | None = None,
    ) -> None:
        """Describe the run; nothing starts until start() (or `with`)."""
        self.harness = Path(harness) if harness else find_harness()
        if elf is None and bootloader is None:
            elf = find_elf(board)
        self.elf = Path(elf) if elf is not None else None
        if self.elf is not None and not self.elf.is_file():
            raise SimBoardError(f"firmware {self.elf} does not exist: run `make firmware` or pass an existing ELF")
        if cycles is not None and duration_ms is not None:
            raise SimBoardError("give cycles or duration_ms, not both")
        if duration_ms is not None:
            cycles = int(round(duration_ms * F_CPU_HZ / 1000))
        if cycles is not None and cycles <= 0:
            raise SimBoardError(f"the cycle budget must be positive, got {cycles}")
        self.cycles = cycles
        self.bootloader = bootloader
        self.wait_client = wait_client
        self.reset_at = [int(c) for c in reset_at]
        if any(c < 0 for c in self.reset_at):
            raise SimBoardError("reset_at cycles must be >= 0")
        self.hang_at = [int(c) for c in hang_at]  # firmware hangs there (watchdog tests)
        if any(c < 0 for c in self.hang_at):
            raise SimBoardError("hang_at cycles must be >= 0")
        self.realtime = realtime
        self._own_workdir = workdir is None
        self.workdir = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="arclight-sim-"))
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.keep_workdir = keep_workdir
        self.record_path: Path | None = None
        if record:
            self.record_path = self.workdir / "pins.csv" if record is True else Path(record)
        self.eeprom_path = self.workdir / "eeprom.bin"
        if isinstance(eeprom, (bytes, bytearray)):
            if len(eeprom) > EEPROM_SIZE:
                raise SimBoardError(f"EEPROM image is {len(eeprom)} bytes, the ATmega328P has {EEPROM_SIZE}")
            self.eeprom_path.write_bytes(bytes(eeprom) + b"\xff" * (EEPROM_SIZE - len(eeprom)))
        elif eeprom is not None:
            self.eeprom_path = Path(eeprom)
            if not self.eeprom_path.parent.is_dir():
                raise SimBoardError(f"EEPROM file {self.eeprom_path}: folder {self.eeprom_path.parent} does not "
                                    "exist (create it, or give a file in an existing folder)")
            if self.eeprom_path.is_dir():
                raise SimBoardError(f"EEPROM file {self.eeprom_path} is a folder: give a file name")
            size = self.eeprom_path.stat().st_size if self.eeprom_path.is_file() else 0
            if size not in (0, EEPROM_SIZE):  # saved over at exit: another file would be lost
                raise SimBoardError(f"EEPROM file {self.eeprom_path}: {size} bytes, not an ATmega328P EEPROM image "
                                    f"({EEPROM_SIZE} bytes), and it would be written over at exit; give a new file "
                                    "name, or an image a simulated board saved")
        self.uart_input_path: Path | None = None
        if uart_input is not None:  # fed to UART0 from cycle 0 at the line rate: deterministic runs
            self.uart_input_path = self.workdir / "uart.in"
            self.uart_input_path.write_bytes(bytes(uart_input))
        self.uart_input_from = int(uart_input_from)  # cycle the feed starts at (after the boot); CRs pace lines
        if self.uart_input_from < 0:
            raise SimBoardError("uart_input_from must be a cycle >= 0")
        self.watch_eeprom = watch_eeprom
        self.dtr_reset = dtr_reset  # reset whenever a client opens the pty again, as a real Uno's DTR does
        self.sram_seed = sram_seed  # power-up SRAM noise (the board serial's seed); None: random
        self.uart_log_path = self.workdir / "uart.log"
        self.stderr_path = self.workdir / "harness.stderr"
        self.proc: subprocess.Popen[str] | None = None
        self._stopping = threading.RLock()  # stop() may come from a timer thread and from close() at once
        self.pty: str | None = None
        self.returncode: int | None = None
        self.done_line: str | None = None

    # ---- lifecycle -----------------------------------------------------------------------------
    def command(self) -> list[str]:
        """The harness command line for this run."""
        cmd = [str(self.harness), "--eeprom", str(self.eeprom_path), "--uart-log", str(self.uart_log_path)]
        if self.bootloader:
            cmd += ["--bootloader", self.bootloader]
        if self.wait_client:
            cmd.append("--wait-client")
        if self.uart_input_path is not None:
            cmd += ["--uart-input", str(self.uart_input_path)]
            if self.uart_input_from:
                cmd += ["--uart-input-from", str(self.uart_input_from)]
        if self.watch_eeprom:
            cmd.append("--watch-eeprom")
        if self.dtr_reset:
            cmd.append("--dtr-reset")
        if self.sram_seed is not None:
            cmd += ["--sram-seed", str(self.sram_seed)]
        if self.record_path is not None:
            cmd += ["--record", str(self.record_path)]
        if self.cycles is not None:
            cmd += ["--cycles", str(self.cycles)]
        for c in self.reset_at:
            cmd += ["--reset-at", str(c)]
        for c in self.hang_at:
            cmd += ["--hang-at", str(c)]
        if self.realtime is True:
            cmd.append("--realtime")
        elif self.realtime is False:
            cmd.append("--fast")
        if self.elf is not None:
            cmd.append(str(self.elf))
        return cmd

    def start(self, timeout: float = 10.0) -> SimBoard:
        """Start the harness and wait for its pty path."""
        if self.proc is not None:
            raise SimBoardError("this SimBoard is already started")
        with open(self.stderr_path, "w") as err:
            self.proc = subprocess.Popen(
                self.command(), stdout=subprocess.PIPE, stderr=err, text=True, start_new_session=True
            )
        assert self.proc.stdout is not None
        deadline = time.monotonic() + timeout
        line = ""
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            while time.monotonic() < deadline:
                if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                    break
                line = self.proc.stdout.readline()
                if line.startswith("PTY "):
                    self.pty = line.split(None, 1)[1].strip()
                    return self
                if not line:
                    break
        self.stop()
        raise SimBoardError(f"harness did not report its pty (got {line!r}): {self.stderr().strip()}")

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the harness to end its cycle budget; returns its exit code."""
        if self.proc is None:
            raise SimBoardError("SimBoard not started")
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            self.stop()
            raise SimBoardError(f"harness still running after {timeout} s") from exc
        with self._stopping:
            if self.proc is not None:  # a stop() from another thread may have recorded it already
                self._finish(out)
        return int(self.returncode or 0)

    def stop(self, timeout: float = 10.0) -> int:
        """Stop the harness (SIGTERM, then SIGKILL) and collect its results; idempotent and thread-safe."""
        with self._stopping:
            return self._stop(timeout)

    def _stop(self, timeout: float) -> int:
        """Stop and collect, holding the lock: a second caller finds the results already recorded."""
        if self.proc is None:
            return int(self.returncode or 0)
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        self._finish(out)
        return int(self.returncode or 0)

    def _finish(self, out: str | None) -> None:
        """Record the exit code and the harness's DONE line."""
        assert self.proc is not None
        self.returncode = self.proc.returncode
        for line in (out or "").splitlines():
            if line.startswith("DONE "):
                self.done_line = line
        self.proc = None

    def close(self) -> None:
        """Stop the harness and remove the temporary folder (unless keep_workdir)."""
        self.stop()
        if self._own_workdir and not self.keep_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)

    def __enter__(self) -> SimBoard:
        """Start on entering a with-block."""
        return self.start() if self.proc is None else self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Stop and clean up on leaving the with-block."""
        self.close()

    @property
    def running(self) -> bool:
        """Whether the harness process is alive."""
        return self.proc is not None and self.proc.poll() is None

    # ---- results -------------------------------------------------------------------------------
    def open_serial(self, baudrate: int = 115200, timeout: float = 2.0) -> serial.Serial:
        """A pyserial port on the board's pty (the harness, with wait_client, starts the CPU then)."""
        import serial  # noqa: F811 (runtime import of the type-checking name)

        if self.pty is None:
            raise SimBoardError("SimBoard not started: no pty yet")
        port = serial.Serial(self.pty, baudrate=baudrate, timeout=timeout)
        self.release()
        return port

    def release(self) -> None:
        """Tell a wait_client harness that the client's port is open (SIGUSR1): the CPU starts now."""
        if self.wait_client and self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGUSR1)

    def waveform(self) -> PinWaveform:
        """The recorded pin waveform (complete once the harness has stopped)."""
        if self.record_path is None:
            raise SimBoardError("this SimBoard was started without record=True")
        if not self.record_path.is_file():
            raise SimBoardError(f"no record file {self.record_path}: {self.stderr().strip()}")
        return read_waveform(self.record_path)

    def eeprom(self) -> bytes:
        """The EEPROM image the harness saved (after resets and at exit)."""
        if not self.eeprom_path.is_file():
            return b"\xff" * EEPROM_SIZE
        return self.eeprom_path.read_bytes()

    def uart_output(self) -> bytes:
        """Everything the firmware sent on UART0 so far."""
        return self.uart_log_path.read_bytes() if self.uart_log_path.is_file() else b""

    def wait_uart(self, needle: bytes, timeout: float = 5.0) -> bytes:
        """Wait until the UART output contains needle; returns the output (or raises on timeout)."""
        deadline = time.monotonic() + timeout
        while True:
            out = self.uart_output()
            if needle in out:
                return out
            if time.monotonic() > deadline:
                raise SimBoardError(f"no {needle!r} on UART0 within {timeout} s; got {out[-200:]!r}")
            time.sleep(0.01)

    def resets(self) -> int:
        """MCU resets so far (--reset-at, DTR opens)."""
        return self.stderr().count("RESET at cycle")

    def stderr(self) -> str:
        """The harness's messages (warnings, resets, speed line)."""
        return self.stderr_path.read_text(errors="replace") if self.stderr_path.is_file() else ""

    def eeprom_changes(self) -> list[int]:
        """Cycles at which the first 128 EEPROM bytes changed (needs watch_eeprom=True)."""
        return [int(m) for m in re.findall(r"EEPROM changed at cycle (\d+)", self.stderr())]

    def speed(self) -> float | None:
        """Simulated/wall-clock speed ratio from the harness's exit report (None before exit)."""
        m = re.search(r"([0-9.]+)x real time", self.stderr())
        return float(m.group(1)) if m else None

    def cpu_speed(self) -> float | None:
        """Simulated seconds per CPU second of the harness (None before exit): its own speed, which other
        load on the machine does not change as it changes the wall-clock ratio of speed()."""
        m = re.search(r"([0-9.]+)x per CPU second", self.stderr())
        return float(m.group(1)) if m else None
