"""Console integrity on the real firmware (simulated board): pasted lines at the line rate lose bytes in the
64-byte ring, and every line that lost one is refused, never applied (SPEC §6.1); the `*HH` check; the host
link resends refused lines and never leaves more than one line unanswered."""

from __future__ import annotations

import pytest

from arclight.board.link import ConsoleLink
from arclight.board.ports import open_port
from arclight.protocol.console import parse_reply, with_check
from arclight_testkit.console import paste_values

pytestmark = [pytest.mark.sim, pytest.mark.usefixtures("sim_built")]


def _values(n: int) -> list[str]:
    """n distinct 6-digit values: a lost or garbled digit never turns one into another."""
    return [str(100000 + 7919 * i % 800000) for i in range(n)]


@pytest.mark.parametrize("checked", [False, True])
def test_a_paste_at_line_rate_stores_no_wrong_value(checked: bool) -> None:
    port = open_port("sim://", timeout=0.1)
    try:
        port.reset_input_buffer()
        res = paste_values(port, "gx", _values(1000), checked=checked)
        status = ConsoleLink(port).fields("STATUS")
    finally:
        port.close()
    assert res.wrong == 0 and res.other_errors == 0, res  # every damaged line is flagged as such (ERR 13)
    assert res.refused > 20, res  # the ring really overflowed: this is the case the issue measured
    assert res.applied >= 1 and res.stored == res.expected, res
    assert int(status["lost"]) > 0 and int(status["refused"]) >= res.refused, status  # + the link's own resends


def test_the_check_refuses_a_garbled_line_and_the_link_resends_it() -> None:
    port = open_port("sim://", timeout=0.1)
    try:
        link = ConsoleLink(port)
        good = with_check("SET gy 4242")
        port.write(good.replace("4242", "4243").encode() + b"\n")  # a garbled digit: the check no longer holds
        assert link.reply() == "ERR 14 check failed: resend"
        assert link.command("SET gy 4242") == "OK gy=4242"
        assert link.command("GET gy") == "OK gy=4242"
        fields = parse_reply(link.command("STATUS"))[1]
        assert fields["refused"] == "1" and fields["last"] == "14"
    finally:
        port.close()


def test_a_reset_during_save_is_reported_not_taken_for_its_reply() -> None:
    import os

    from arclight.board.link import ControllerResetError
    from arclight.board.simboard import SimBoard

    board = SimBoard(dtr_reset=True, wait_client=True).start()
    port = board.open_serial(timeout=0.05)
    try:
        link = ConsoleLink(port)
        assert link.wait_banner(3.0)
        assert link.command("SET dim 33") == "OK dim=33"
        os.close(os.open(board.pty, os.O_RDWR | os.O_NOCTTY))  # DTR: the reset comes within 1 ms, before the reply
        with pytest.raises(ControllerResetError, match="reset while answering `SAVE`"):
            link.command("SAVE")
        assert link.command("GET dim") == "OK dim=50"  # the unsaved change is gone, as the error says
    finally:
        port.close()
        board.close()
