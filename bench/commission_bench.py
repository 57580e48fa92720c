"""Benchmark S6 (../shared/notes/benchmarks.md): 100 luminaires of a layout commissioned into simulated
controllers (the real firmware ELF), 4 in parallel, with faults injected on the serial line at fixed rates from
a seed: dropped and garbled bytes, the port closed mid-command, a controller that stops answering (a swallowed
line), a reset during SAVE. Also the console paste target: 1,000 `SET` lines pasted at the line rate.

Each luminaire is judged by what its controller's EEPROM holds afterwards (what it boots into), not by what
the commissioning run said: verified (ended verified and holds the layout's settings), silently wrong (ended
verified but holds something else: must be 0), corrupted (did not end verified and holds saved settings
other than the layout's: a controller left with settings nobody asked for).

Writes bench/results/commission.json. Run: `.venv/bin/python bench/commission_bench.py [--luminaires N]`.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from pathlib import Path

from arclight.board.ports import open_port
from arclight.commissioning import Commissioner, Journal
from arclight.layout import parse_layout
from arclight.protocol.settings import load_eeprom
from arclight_testkit.console import paste_values
from arclight_testkit.faults import FaultRates, FaultyPort

RESULTS = Path(__file__).resolve().parent / "results"
RATES = FaultRates(drop=0.002, garble=0.002, close=0.01, stall=0.01, reset_on_save=0.2)


def s6_layout(n: int) -> dict:
    """n luminaires on a 10-wide grid, 2 m apart, with varied dimming and rates (all flicker-safe)."""
    lums = []
    for i in range(n):
        x, y = 1000 + 2000 * (i % 10), 1000 + 2000 * (i // 10)
        lums.append({"id": 1001 + i, "centre_mm": [x, y, 3000], "mark_mm": [x, y + 150, 3000], "radius_mm": 150,
                     "room": f"floor-{i // 50}", "settings": {"dim": 20 + (7 * i) % 61,
                                                              "rate": (20000, 25000, 40000, 50000)[i % 4]}})
    return {"schema": "arclight.layout/1", "defaults": {"chunk": 2, "burst": 1}, "luminaires": lums}


def s6(n: int, workers: int, seed: int) -> dict:
    """Commission n luminaires through FaultyPorts; judge every controller's EEPROM."""
    layout = parse_layout(s6_layout(n))
    counts: Counter = Counter()
    seeds = iter(range(seed, seed + 100000))

    def faulty(url: str) -> FaultyPort:
        return FaultyPort(open_port(url, timeout=0.05), RATES, next(seeds), counts)

    with tempfile.TemporaryDirectory(prefix="arclight-s6-") as tmp:
        sim_dir = Path(tmp) / "controllers"
        sim_dir.mkdir()
        runner = Commissioner(layout, ["sim://"] * workers, Journal(Path(tmp) / "journal.jsonl"), opener=faulty,
                              sim_dir=sim_dir, timeout=0.5, attempts=6)
        t0 = time.monotonic()
        outcomes = runner.run()
        # A rerun of what is left, as a technician would (the journal resumes): no faults this time.
        rest = [o for o in outcomes if o.result != "verified"]
        if runner.pending:
            runner2 = Commissioner(layout, ["sim://"] * workers, runner.journal, sim_dir=sim_dir, timeout=0.5)
            outcomes += runner2.run()
        wall = time.monotonic() - t0
        held: dict[str, object] = {}
        for path in sim_dir.glob("controller-*.bin"):
            saved = load_eeprom(path.read_bytes())
            held[f"sim://?eeprom={path}&dtr_reset=1"] = saved[0] if saved else None
    by_port = {o.port: o for o in outcomes}
    verified = silently_wrong = corrupted = 0
    for port, settings in held.items():
        o = by_port.get(port)
        target = layout.by_id(o.id).settings if o is not None and o.id is not None else None
        if o is not None and o.result == "verified":
            verified += settings == target
            silently_wrong += settings != target
        elif settings is not None and settings != target:
            corrupted += 1  # left holding settings nobody asked for (reported as failed, but still)
    ended = {o.id for o in outcomes if o.result == "verified"}
    return {
        "luminaires": n, "workers": workers, "seed": seed, "fault_rates": RATES.__dict__,
        "faults_injected": dict(counts),
        "verified": len(ended), "verified_by_eeprom": verified, "silently_wrong": silently_wrong,
        "corrupted": corrupted, "failed_first_pass": len(rest), "retries": sum(o.retries for o in outcomes),
        "wall_s": round(wall, 1), "s_per_luminaire": round(wall / n, 2),
        "controller_runs": len(outcomes),
    }


def paste(n: int, checked: bool) -> dict:
    """n distinct `SET gx` lines pasted at the line rate into one controller: wrong values stored."""
    values = [str(100000 + 7919 * i % 800000) for i in range(n)]
    port = open_port("sim://", timeout=0.1)
    try:
        r = paste_values(port, "gx", values, checked=checked, settle_s=3.0)
    finally:
        port.close()
    return {"lines": r.sent, "applied": r.applied, "refused_reported": r.refused, "other_errors": r.other_errors,
            "wrong_values": r.wrong, "stored_is_last_applied": r.stored == r.expected, "with_check": checked}


def main() -> None:
    """Run S6 and the paste target; write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--luminaires", type=int, default=100)
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument("--paste-lines", type=int, default=1000)
    args = parser.parse_args()
    result = {"machine": "shared 2-core machine (5 engineers)",
              "s6": s6(args.luminaires, args.workers, args.seed),
              "paste": [paste(args.paste_lines, False), paste(args.paste_lines, True)]}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "commission.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
