"""`arclight flash` and `arclight ports` against the simulated board: a running board (optiboot + firmware)
is reset through DTR, written, verified and answers with its banner; clear errors otherwise."""

from __future__ import annotations

import shutil
import time

import pytest

from arclight.board.simboard import SimBoard, find_elf
from arclight.cli import main

pytestmark = [pytest.mark.sim, pytest.mark.usefixtures("sim_built"),
              pytest.mark.skipif(shutil.which("avrdude") is None, reason="avrdude not installed (`make setup`)")]


def test_flashing_a_running_board_resets_it_through_dtr_and_reads_the_banner(capsys) -> None:
    with SimBoard(find_elf("uno"), bootloader="optiboot", dtr_reset=True) as board:
        time.sleep(0.3)  # the firmware runs: only the DTR reset brings optiboot back
        assert main(["flash", "--board", "uno", "--port", board.pty, "--no-build"]) == 0
        assert board.resets() >= 2  # avrdude's open, then ours for the banner
    out = capsys.readouterr().out
    assert "bytes of arclight_luminaire.hex" in out and "the board answers: ARCLIGHT BOOT fw=0.1.0" in out


def test_a_board_without_bootloader_and_a_missing_port_give_one_clear_line(capsys) -> None:
    with SimBoard(find_elf("uno"), dtr_reset=True) as board:  # firmware only: nothing answers avrdude
        assert main(["flash", "--board", "uno", "--port", board.pty, "--no-build", "--attempts", "1"]) == 2
    err = capsys.readouterr().err
    assert "does not answer its bootloader" in err and "Traceback" not in err
    assert main(["flash", "--board", "nano-old", "--port", "/dev/ttyNOPE", "--no-build"]) == 2
    assert "cannot open /dev/ttyNOPE: no such port" in capsys.readouterr().err
    assert main(["flash", "--board", "uno", "--port", __file__, "--no-build"]) == 2  # a file, not a port
    assert "it is a file, not a serial device" in capsys.readouterr().err
    assert main(["flash", "--board", "uno", "--no-build", "--attempts", "0"]) == 2


def test_ports_lists_usb_adapters_or_says_there_is_none(capsys) -> None:
    from arclight.board.ports import usb_ports

    found = usb_ports()
    assert main(["ports"]) == (0 if found else 1)
    out = capsys.readouterr().out
    assert all(p["device"] in out for p in found) if found else "no USB serial adapter found" in out
    if not found:
        assert main(["flash", "--board", "uno", "--no-build"]) == 2
        assert "no USB serial adapter found" in capsys.readouterr().err


def test_avrdude_failures_become_one_line_naming_the_way_out():
    """avrdude's own words mapped to arclight's: a missing device, and a URL nothing listens on (not 'no such
    port': the name is right, the bridge is not there)."""
    from arclight.board.flash import _avrdude_problem

    log = "avrdude: ser_open(): can't open device \"x\": No such file or directory"
    assert _avrdude_problem(log, "/dev/ttyUSB0") == "cannot open /dev/ttyUSB0: no such port (see `arclight ports`)"
    said = _avrdude_problem("avrdude: ser_open(): can't open device \"net:127.0.0.1:9\"", "socket://127.0.0.1:9")
    assert said.startswith("cannot open socket://127.0.0.1:9: nothing answers there"), said
    assert "does not answer its bootloader" in _avrdude_problem("avrdude: stk500_recv(): programmer is not responding",
                                                                "/dev/x")
