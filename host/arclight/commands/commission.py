"""`arclight commission LAYOUT`: provision a whole site, controller after controller (several ports in
parallel), with a journal (a rerun resumes), a report (CSV and JSON) and the positioning map."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from arclight.cli import CliError, positive_float


def register(parser: argparse.ArgumentParser) -> None:
    """Add the commission options."""
    parser.add_argument("layout", type=Path, help="site layout (.toml, .json or .csv; see docs/site-layout.md)")
    parser.add_argument("--port", action="append", default=[], metavar="URL",
                        help="a port with a controller on it (repeat for several in parallel); sim:// is a "
                             "simulated controller, a new one for every luminaire")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for journal.jsonl, report.csv, controllers.csv, report.json, map.json "
                             "(default: LAYOUT's folder / <layout name>-commissioning)")
    parser.add_argument("--overwrite", action="store_true",
                        help="reuse controllers that already hold a luminaire this run does not give them")
    parser.add_argument("--dry-run", action="store_true", help="check the layout and show the plan; touch nothing")
    parser.add_argument("--limit", type=int, default=None, metavar="N", help="stop after N controllers")
    parser.add_argument("--timeout", type=positive_float, default=2.0, metavar="S",
                        help="wait per reply, in seconds of polling: time a loaded machine kept this program "
                             "from running does not count (default 2 s)")


def _outdir(args: argparse.Namespace) -> Path:
    out = args.out or args.layout.parent / f"{args.layout.stem}-commissioning"
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} is a file: give a folder")
    if not out.parent.is_dir():
        raise CliError(f"cannot create {out}: folder {out.parent} does not exist")
    return out


def run(args: argparse.Namespace) -> int:
    """Check, plan, commission, report; exit 1 when a luminaire is left unverified."""
    from arclight.commands.provision import checked_layout
    from arclight.commissioning import DONE, Commissioner, Journal, Outcome, write_report

    layout = checked_layout(args.layout)
    if args.limit is not None and args.limit < 1:
        raise CliError(f"--limit must be at least 1, got {args.limit}")
    out = _outdir(args)
    journal = Journal(out / "journal.jsonl")
    done = journal.done()
    todo = [p.id for p in layout.luminaires if p.id not in done]
    print(f"{args.layout}: {len(layout.luminaires)} luminaires, {len(done)} already verified (journal "
          f"{journal.path}), {len(todo)} to do")
    if args.dry_run:
        print("would commission: " + (", ".join(map(str, todo)) or "nothing"))
        return 0
    if not args.port:
        raise CliError("give --port URL (repeat it for several controllers in parallel; see `arclight ports`)")
    from arclight.board.ports import port_problem

    for problem in filter(None, map(port_problem, args.port)):
        raise CliError(problem)
    sim_dir = out / "sim-controllers"  # the EEPROM files of simulated controllers (sim:// ports)
    try:
        out.mkdir(exist_ok=True)
        if any(u.startswith("sim:") for u in args.port):
            sim_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create {exc.filename}: {exc.strerror}; give --out a folder you can write") from None
    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="luminaire", file=sys.stderr, disable=None)

    def done_one(o: Outcome) -> None:
        why = f": {o.detail}" if o.result in ("failed", "refused") else ""
        what = f"luminaire {o.id}" if o.id is not None else "no luminaire"
        bar.write(f"{o.result:<9} {what} on controller {o.serial or 'unknown'} ({o.seconds:.1f} s){why}")
        if o.result in DONE:
            bar.update(1)

    runner = Commissioner(layout, args.port, journal, overwrite=args.overwrite, timeout=args.timeout,
                          sim_dir=sim_dir, on_done=done_one, limit=args.limit)
    try:
        runner.run()
    except KeyboardInterrupt:
        print("interrupted: the journal keeps what was done; run the same command again to resume")
        return 130
    finally:
        bar.close()
    csv_path, controllers_path, json_path, map_path = write_report(out, journal, layout)
    left = [p.id for p in layout.luminaires if p.id not in journal.done()]
    print(f"report: {csv_path}, {controllers_path}, {json_path}; map: {map_path}")
    if left:
        print(f"{len(left)} luminaire(s) not verified yet: {', '.join(map(str, left))} "
              "(connect controllers and run the same command again)")
        return 1
    print(f"all {len(layout.luminaires)} luminaires verified")
    return 0
