"""`arclight console` and `arclight status` on the real firmware (simulated board), and `sim board` input."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from arclight.cli import main

pytestmark = [pytest.mark.sim, pytest.mark.usefixtures("sim_built")]


def test_console_sends_pasted_lines_one_by_one_with_the_check(monkeypatch, capsys) -> None:
    pasted = "".join(f"SET gx {v}\n" for v in range(1000, 1040)) + "SET gx 1é\nGET gx\nSTATUS\n"
    monkeypatch.setattr("sys.stdin", io.StringIO(pasted))
    assert main(["console", "sim://"]) == 1  # piped lines, one not sent: a script sees it
    captured = capsys.readouterr()
    assert "1 of 43 lines not applied" in captured.err
    out = captured.out.splitlines()
    assert out[0].startswith("ARCLIGHT BOOT")
    assert out[1:41] == [f"OK gx={v}" for v in range(1000, 1040)]  # every pasted line applied, in order
    assert out[41].startswith("not sent: printable ASCII only")
    assert out[42] == "OK gx=1039"
    assert out[43].endswith("lost=0 refused=0")  # paced: nothing lost, nothing refused


def test_status_reads_several_controllers(capsys) -> None:
    assert main(["status", "sim://", "sim://", "--json"]) == 0
    import json

    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 2 and rows[0]["serial"] != rows[1]["serial"]  # distinct boards, distinct serials
    assert all(r["mode"] == "vpa" and r["saved"] == "no" and r["lost"] == "0" for r in rows)


def test_sim_board_refuses_an_eeprom_in_a_missing_folder(tmp_path, capsys) -> None:
    assert main(["sim", "board", "--eeprom", str(tmp_path / "no" / "ee.bin"), "--duration-ms", "5"]) == 2
    assert "existing folder" in capsys.readouterr().err


def test_a_busy_port_is_named_busy(capsys) -> None:
    from arclight.board.ports import open_port
    from arclight.board.simboard import SimBoard

    with SimBoard(wait_client=True) as board:
        first = open_port(board.pty)
        try:
            assert main(["status", board.pty]) == 2
            assert f"port {board.pty} is busy: another program has it open" in capsys.readouterr().out
            layout = Path(__file__).resolve().parents[2] / "docs" / "site-layout.json"
            assert main(["provision", str(layout), "--id", "101", "--port", board.pty]) == 2
            assert "is busy" in capsys.readouterr().err
        finally:
            first.close()


def test_status_watch_lets_go_of_an_unplugged_controller(capsys) -> None:
    """A board that goes away during --watch is named once and no longer watched; status ends, exit 1."""
    import threading

    from arclight.board.simboard import SimBoard

    with SimBoard() as board:
        threading.Timer(1.0, board.stop).start()  # the controller unplugged a second into the watch
        done: list[int] = []
        watcher = threading.Thread(target=lambda: done.append(main(["status", board.pty, "--watch", "0.2"])),
                                   daemon=True)
        watcher.start()
        watcher.join(timeout=20)
    assert done == [1], "status kept watching a port that had gone"
    out = capsys.readouterr().out
    assert out.count("the port failed") == 1 and "is no longer watched" in out and "Traceback" not in out


def test_console_piped_lines_all_applied_exit_0(monkeypatch, capsys) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("SET gx 5\nGET gx\n"))
    assert main(["console", "sim://"]) == 0
    assert capsys.readouterr().out.splitlines()[1:] == ["OK gx=5", "OK gx=5"]
