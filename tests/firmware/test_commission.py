"""`arclight commission` against the real firmware on simulated controllers: a whole site from TOML with report
and map, resume from the journal, refusal to overwrite, faults on the line, and clear errors."""

from __future__ import annotations

import csv
import json
import shutil
import time
from collections import Counter
from pathlib import Path

import pytest

from arclight.board.ports import open_port
from arclight.cli import main
from arclight.commissioning import Commissioner, Journal, write_report
from arclight.layout import load_layout
from arclight.protocol.settings import Settings, load_eeprom
from arclight_testkit.eeprom import eeprom_image
from arclight_testkit.faults import FaultRates, FaultyPort

pytestmark = [pytest.mark.sim, pytest.mark.usefixtures("sim_built")]
DOCS = Path(__file__).resolve().parents[2] / "docs"


def _eeproms(out: Path) -> dict[int, Settings]:
    """Luminaire ID -> settings saved in each simulated controller's EEPROM file."""
    got = {}
    for path in sorted((out / "sim-controllers").glob("controller-*.bin")):
        saved = load_eeprom(path.read_bytes())
        if saved:
            got[saved[0].id] = saved[0]
    return got


def _tables(out: Path) -> tuple[list[dict], list[dict]]:
    """report.csv (one row per luminaire) and controllers.csv (one row per controller run)."""
    return [list(csv.DictReader(open(out / name))) for name in ("report.csv", "controllers.csv")]


def test_a_new_user_commissions_the_s2_site_from_toml_with_report_and_map(tmp_path, capsys) -> None:
    layout = tmp_path / "site.toml"
    shutil.copy(DOCS / "site-layout.toml", layout)
    assert main(["commission", str(layout), *["--port", "sim://"] * 4]) == 0
    out = tmp_path / "site-commissioning"
    assert "all 12 luminaires verified" in capsys.readouterr().out
    rows, controllers = _tables(out)
    assert [int(r["id"]) for r in rows] == list(range(201, 213))  # every luminaire, each with its ID
    assert {r["result"] for r in rows} == {"verified"} and len({r["serial"] for r in rows}) == 12
    first = json.loads(rows[0]["settings"])  # the layout's vocabulary, not the console's wire keys
    assert first["centre_mm"] == [250, 400, 2840] and "radius_mm" in first and "gx" not in first
    # Every controller touched is in controllers.csv, and on healthy boards (even on a loaded machine) that is
    # the 12 that hold a luminaire: no spare controller opened, none failed.
    assert sorted((r["luminaire"], r["serial"], r["result"]) for r in controllers) == \
        [(r["id"], r["serial"], "verified") for r in rows], controllers
    planned = {p.id: p.settings for p in load_layout(layout).luminaires}
    assert _eeproms(out) == planned  # what each controller boots into is the layout's
    from arclight.positioning.map import load_map

    assert sorted(load_map(out / "map.json").luminaires) == [str(i) for i in range(201, 213)]  # verified only
    assert main(["commission", str(layout), "--port", "sim://"]) == 0  # a rerun: nothing left, nothing written
    assert "12 already verified" in capsys.readouterr().out


def test_a_starved_host_touches_no_spare_controller_and_a_dead_one_is_reported(tmp_path) -> None:
    """4 ports, 2 luminaires, every port opening 0.3 s late (a host starved by load) and the first controller
    on a dead cable: only the controllers that get a luminaire or fail are touched, and the dead one is a
    controller row with its reason, not a luminaire row."""
    site = load_layout(DOCS / "site-layout.toml")
    site.luminaires = site.luminaires[:2]
    opened: list[str] = []

    def slow(url: str) -> object:
        time.sleep(0.3)
        opened.append(url)
        port = open_port(url, timeout=0.05)
        return FaultyPort(port, FaultRates(close=1.0), 0) if url == opened[0] else port

    (tmp_path / "sim-controllers").mkdir()
    journal = Journal(tmp_path / "journal.jsonl")
    runner = Commissioner(site, ["sim://"] * 4, journal, opener=slow, sim_dir=tmp_path / "sim-controllers")
    outcomes = runner.run()
    assert sorted((o.id, o.result) for o in outcomes if o.id is not None) == [(201, "verified"), (202, "verified")]
    dead = [o for o in outcomes if o.id is None]
    assert len(dead) == 1 and dead[0].result == "failed" and "the port failed" in dead[0].detail, outcomes
    write_report(tmp_path, journal, site)
    rows, controllers = _tables(tmp_path)
    assert [(r["id"], r["result"]) for r in rows] == [("201", "verified"), ("202", "verified")]
    assert [(r["luminaire"], r["result"]) for r in controllers].count(("none", "failed")) == 1
    assert len(controllers) == 3 and {r["port"] for r in controllers} == set(opened)  # 3 controllers, not 4


def test_an_interrupted_run_resumes_from_the_journal(tmp_path, capsys) -> None:
    layout = tmp_path / "site.json"
    shutil.copy(DOCS / "site-layout.json", layout)
    assert main(["commission", str(layout), "--port", "sim://", "--limit", "2"]) == 1
    assert "2 luminaire(s) not verified yet: 103, 104" in capsys.readouterr().out
    assert main(["commission", str(layout), "--dry-run"]) == 0
    assert "would commission: 103, 104" in capsys.readouterr().out
    assert main(["commission", str(layout), "--port", "sim://", "--port", "sim://"]) == 0
    journal = Journal(tmp_path / "site-commissioning" / "journal.jsonl")
    assert sorted(journal.done()) == [101, 102, 103, 104] and len(journal.entries()) == 4


def test_a_controller_holding_another_luminaire_is_not_overwritten_unless_told(tmp_path, capsys) -> None:
    layout = tmp_path / "site.json"
    shutil.copy(DOCS / "site-layout.json", layout)
    other = Settings(id=999, gx=0, gy=0, gz=3000, mx=0, my=150, mz=3000)
    ee = tmp_path / "held.bin"
    ee.write_bytes(eeprom_image(other, serial=0x0BADCAFE))
    url = f"sim://?eeprom={ee}&dtr_reset=1"
    assert main(["commission", str(layout), "--port", url]) == 1
    assert "controller 0BADCAFE holds luminaire 999 (not in this layout): left as it is" in capsys.readouterr().out
    assert load_eeprom(ee.read_bytes())[0] == other
    rows, controllers = _tables(tmp_path / "site-commissioning")
    assert [(r["id"], r["result"]) for r in rows] == [(str(i), "not started") for i in (101, 102, 103, 104)]
    assert [(r["serial"], r["luminaire"], r["result"]) for r in controllers] == [("0BADCAFE", "none", "refused")]
    assert main(["commission", str(layout), "--port", url, "--overwrite"]) == 1  # one controller, 4 luminaires
    assert load_eeprom(ee.read_bytes())[0].id == 101


def test_faults_on_the_line_end_verified_or_failed_never_wrong(tmp_path) -> None:
    site = load_layout(DOCS / "site-layout.toml")
    site.luminaires = site.luminaires[:4]
    counts: Counter = Counter()
    seeds = iter(range(1000))

    def faulty(url: str) -> FaultyPort:
        rates = FaultRates(drop=0.004, garble=0.004, close=0.02, stall=0.02, reset_on_save=0.5)
        return FaultyPort(open_port(url, timeout=0.05), rates, next(seeds), counts)

    (tmp_path / "sim-controllers").mkdir()
    runner = Commissioner(site, ["sim://", "sim://"], Journal(tmp_path / "j.jsonl"), opener=faulty,
                          sim_dir=tmp_path / "sim-controllers", timeout=0.5, attempts=6)
    outcomes = runner.run()
    assert counts["reset during SAVE"] >= 1 and counts["byte dropped"] + counts["byte garbled"] >= 1, counts
    verified = {o.id for o in outcomes if o.result == "verified"}
    assert verified == {p.id for p in site.luminaires}, [(o.id, o.result, o.detail) for o in outcomes]
    stored = _eeproms(tmp_path)
    assert all(stored[i] == site.by_id(i).settings for i in verified)  # verified means what it boots into
    assert sum(o.retries for o in outcomes) >= 1


def test_a_starved_machine_stretches_the_waits_and_a_silent_controller_still_times_out(tmp_path) -> None:
    """Host and board stopped for 0.8 s after a fifth of the lines (replies wait 0.5 s): no line is resent,
    the luminaire ends verified; a controller that swallows every line still fails within a few seconds."""
    site = load_layout(DOCS / "site-layout.toml")
    site.luminaires = site.luminaires[:1]
    counts: Counter = Counter()

    def run(rates: FaultRates, name: str) -> Commissioner:
        (tmp_path / name).mkdir()
        runner = Commissioner(site, ["sim://"], Journal(tmp_path / name / "j.jsonl"), timeout=0.5, attempts=1,
                              opener=lambda url: FaultyPort(open_port(url, timeout=0.05), rates, 3, counts),
                              sim_dir=tmp_path / name)
        runner.run()
        return runner

    starved = run(FaultRates(starve=0.2, starve_s=0.8), "starved").outcomes
    assert counts["machine starved"] >= 2, counts
    assert [(o.result, o.retries) for o in starved] == [("verified", 0)], starved
    silent = run(FaultRates(stall=1.0), "silent").outcomes
    assert [o.result for o in silent] == ["failed"] and "no usable reply to `IDENT`" in silent[0].detail, silent
    assert silent[0].seconds < 4.0, silent


def test_a_busy_port_is_a_failed_controller_with_its_reason(tmp_path, capsys) -> None:
    from arclight.board.simboard import SimBoard

    layout = tmp_path / "site.json"
    shutil.copy(DOCS / "site-layout.json", layout)
    with SimBoard(wait_client=True) as board:
        first = open_port(board.pty)  # a serial monitor holds the controller's port
        try:
            assert main(["commission", str(layout), "--port", board.pty]) == 1
        finally:
            first.close()
    assert f"port {board.pty} is busy: another program has it open" in capsys.readouterr().out
    rows, controllers = _tables(tmp_path / "site-commissioning")
    assert [(r["luminaire"], r["result"]) for r in controllers] == [("none", "failed")]
    assert controllers[0]["detail"].startswith(f"cannot open {board.pty}: port {board.pty} is busy")
    assert {r["result"] for r in rows} == {"not started"}


@pytest.mark.parametrize(("argv", "message"), [
    (["--port", "/dev/ttyNOPE"], "cannot open /dev/ttyNOPE"),
    (["--port", "sim://mega"], "cannot open sim://mega: sim:// board must be one of uno, nano"),
    (["--port", "sim://?speed=9"], "unknown sim:// option 'speed'"),
    (["--port", "site.json"], "cannot open site.json: it is a file, not a serial device"),
    ([], "give --port URL"),
    (["--port", "sim://", "--limit", "0"], "--limit must be at least 1"),
    (["--port", "sim://", "--out", "/nonexistent/dir/x"], "folder /nonexistent/dir does not exist"),
])
def test_bad_commission_input_gets_one_line_and_no_traceback(tmp_path, capsys, monkeypatch, argv, message) -> None:
    layout = tmp_path / "site.json"
    shutil.copy(DOCS / "site-layout.json", layout)
    monkeypatch.chdir(tmp_path)
    rc = main(["commission", str(layout), *argv])
    captured = capsys.readouterr()
    assert rc == 2 and message in captured.out + captured.err
    assert not (tmp_path / "site-commissioning").exists()  # refused before anything was written
    assert "Traceback" not in captured.out + captured.err
