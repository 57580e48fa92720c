"""`arclight sim board`: start the simulated luminaire board (simavr harness) and print its pty path."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from arclight.cli import CliError, positive_float, refuse_special_file

EM_AVR = 83  # an ELF header's e_machine for Atmel AVR 8-bit


def register(parser: argparse.ArgumentParser) -> None:
    """Add `sim board` and its options."""
    sub = parser.add_subparsers(dest="sim_command", metavar="WHAT")
    board = sub.add_parser("board", help="run the firmware on a simulated ATmega328P with UART0 on a pty",
                           description="Run the firmware on a simulated ATmega328P (16 MHz) with UART0 on a pty.")
    board.add_argument("--elf", type=Path, default=None,
                       help="firmware ELF or HEX (default firmware/build/<board>/arclight_luminaire.elf)")
    board.add_argument("--board", choices=("uno", "nano"), default="uno", help="which build to run (default uno)")
    board.add_argument("--bootloader", default=None, metavar="optiboot|HEX",
                       help="load a bootloader (with the firmware, unless --blank) so avrdude can flash the "
                            "simulated board over the pty; the board then resets on DTR (each open) like an Uno")
    board.add_argument("--blank", action="store_true", help="with --bootloader: no application, as a new chip")
    board.add_argument("--dtr-reset", action="store_true",
                       help="reset whenever a program opens the pty (a real Uno's DTR; on with --bootloader)")
    board.add_argument("--record", type=Path, default=None, metavar="CSV",
                       help="record LED channel pin changes (cycle,portb,pd7; .vcd for VCD)")
    board.add_argument("--duration-ms", type=positive_float, default=None, metavar="N",
                       help="stop after N ms of simulated time (default: run until Ctrl-C)")
    board.add_argument("--eeprom", type=Path, default=None, metavar="FILE",
                       help="EEPROM image, loaded if it exists and saved at exit")
    board.add_argument("--reset-at", type=int, action="append", default=[], metavar="CYCLE",
                       help="reset the MCU at this cycle (repeatable)")
    board.add_argument("--no-wait", action="store_true",
                       help="start the CPU at once instead of when a client opens the pty")


def _check_firmware(option: str, path: Path) -> None:
    """CliError when `path` cannot be an AVR image (an ELF for the AVR, or Intel HEX), said before the harness
    starts (it would only report that it gave no pty)."""
    refuse_special_file(path, "a firmware file")
    hint = "give optiboot or a bootloader's HEX" if option == "--bootloader" else \
        "run `make firmware` or give firmware/build/<board>/arclight_luminaire.elf"
    if not path.is_file():
        raise CliError(f"{option} {path}: {'is a folder' if path.is_dir() else 'no such file'}; {hint}")
    try:
        with path.open("rb") as f:
            head = f.read(20)
    except OSError as exc:
        raise CliError(f"{option} {path}: cannot read it ({exc.strerror})") from None
    if head.startswith(b":") or (head.startswith(b"\x7fELF") and int.from_bytes(head[18:20], "little") == EM_AVR):
        return
    what = "an ELF for another processor" if head.startswith(b"\x7fELF") else "empty" if not head else \
        "neither an ELF nor an Intel HEX file"
    raise CliError(f"{option} {path}: {what}, not AVR firmware; {hint}")


def _check_eeprom(path: Path) -> None:
    """CliError when the EEPROM image cannot be saved at `path` at exit (said now: a session's EEPROM is not lost)."""
    import tempfile

    if path.is_dir() or not path.parent.is_dir():
        raise CliError(f"--eeprom {path}: give a file in an existing folder (it is saved there at exit)")
    refuse_special_file(path, "an EEPROM file")
    try:
        with tempfile.NamedTemporaryFile(dir=path.parent, prefix=".arclight-eeprom-"):
            pass
    except OSError as exc:
        raise CliError(f"--eeprom {path}: cannot write in {path.parent} ({exc.strerror}), where it is saved at "
                       "exit; choose another folder") from None


def _interrupt(signum: int, frame: object) -> None:
    """Turn SIGTERM into the same clean stop as Ctrl-C."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Start the harness, print `PTY /dev/pts/N`, run until the duration ends or Ctrl-C."""
    from arclight.board.simboard import SimBoard, SimBoardError, find_elf

    if getattr(args, "sim_command", None) != "board":
        raise CliError("say what to simulate: `arclight sim board` (see `arclight sim board --help`)")
    if args.blank and not args.bootloader:
        raise CliError("--blank needs --bootloader (a chip with neither runs nothing)")
    if args.elf is not None:
        _check_firmware("--elf", args.elf)
    if args.bootloader not in (None, "optiboot"):
        _check_firmware("--bootloader", Path(args.bootloader))
    if args.eeprom is not None:
        _check_eeprom(args.eeprom)
    if args.record is not None and not args.record.parent.is_dir():
        raise CliError(f"--record {args.record}: folder {args.record.parent} does not exist")
    if args.record is not None and args.duration_ms is None:
        print("arclight sim: recording until Ctrl-C (give --duration-ms N to stop by itself)", file=sys.stderr)
    try:
        elf = args.elf if args.elf is not None or not args.bootloader or args.blank else find_elf(args.board)
        board = SimBoard(
            elf, board=args.board, bootloader=args.bootloader, wait_client=not args.no_wait,
            dtr_reset=args.dtr_reset or bool(args.bootloader),
            record=args.record if args.record is not None else False, duration_ms=args.duration_ms,
            reset_at=args.reset_at, eeprom=args.eeprom, keep_workdir=False,
        )
        board.start()
    except SimBoardError as exc:
        raise CliError(str(exc)) from exc
    print(f"PTY {board.pty}", flush=True)
    print(f"arclight sim: firmware {board.elf or '(bootloader only)'}; open the pty at 115200 baud, Ctrl-C to stop",
          file=sys.stderr)
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        while board.running:
            time.sleep(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        # the handler goes with the command: a process that ran it in-process (a test, a script) and later forks
        # workers must not hand them a SIGTERM that only raises (multiprocessing's terminate would then hang)
        signal.signal(signal.SIGTERM, previous)
        board.stop()
        report = board.stderr().strip().splitlines()
        board.close()
    for line in report[-3:]:
        print(line, file=sys.stderr)
    if args.record is not None:
        print(f"arclight sim: pin record in {args.record}", file=sys.stderr)
    return 0 if board.returncode in (0, None) else 1
