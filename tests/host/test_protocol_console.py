"""The reference console: every command, every error code, and the provisioning helpers."""

from __future__ import annotations

import pytest

from arclight.protocol.console import Console, parse_reply, set_lines
from arclight.protocol.provision import checked, settings_from_pairs
from arclight.protocol.settings import Settings


def _run(con: Console, *lines: str) -> list[str]:
    return con.feed("".join(line + "\n" for line in lines).encode())


def test_every_error_code_is_reachable():
    con = Console()
    con.boot()
    replies = _run(con, "FROB", "SET", "GET nope", "SET id x", "SET id 0", "X" * 97, "SET id 1 2", "LOAD",
                   "SET radius 10", "SAVE", "TEST", "SET mode bad")
    codes = [parse_reply(r)[1].get("code") for r in replies]
    assert codes == ["01", "02", "03", "04", "05", "06", "10", "08", None, "11", "09", "12"]
    assert con.feed(b"\x01\n") == ["ERR 07 invalid byte 0x01 (printable ASCII only)"]


def test_failed_command_changes_nothing():
    con = Console()
    con.boot()
    before = con.live
    _run(con, "SET id 70000", "SET grid 5x5", "SET code RRR", "SET rate fast")
    assert con.live == before


def test_set_lines_provision_a_console_to_the_settings():
    target = Settings(id=9, gx=100, gy=200, mx=100, my=350, dim=70, grid="3x3", code="RRRGBGBGB")
    con = Console()
    con.boot()
    replies = _run(con, *set_lines(target), "SAVE")
    assert all(parse_reply(r)[0] for r in replies), replies
    assert con.live == target


def test_settings_from_pairs_names_the_key():
    with pytest.raises(ValueError, match="dim: dim out of range 1..100"):
        settings_from_pairs({"dim": 0})
    with pytest.raises(ValueError, match="unknown setting 'color'"):
        settings_from_pairs({"color": 1})
    with pytest.raises(ValueError, match="mark M must lie on the rim"):
        checked(settings_from_pairs({"radius": 30}))
