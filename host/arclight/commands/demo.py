"""`arclight demo`: the end-to-end loopback, printed side by side (what `make demo` runs)."""

from __future__ import annotations

import argparse
import contextlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arclight.cli import CliError, non_negative_int

if TYPE_CHECKING:
    from arclight.loopback import LoopbackResult


def register(parser: argparse.ArgumentParser) -> None:
    """Add the demo options."""
    parser.add_argument("--seed", type=non_negative_int, default=1, help="pose, capture times and noise (default 1)")
    parser.add_argument("--firmware", choices=("sim", "native"), default="sim",
                        help="sim: the real ELF on the simulated board (default); native: its portable code built "
                        "for the host")
    parser.add_argument("--max-captures", type=int, default=48, help="captures before giving up (default 48)")
    parser.add_argument("--rate", type=int, default=50_000,
                        help="the luminaires' chip rate, chips/s (default 50000; up to 72727, SPEC §1.2 v1.2: 1.375 "
                        "rows per chip on the S2 camera)")
    parser.add_argument("--schedule", type=_schedule_arg, default=None, metavar="BURST,CHUNK[,RATE[,RECORD]]",
                        help="the luminaires' schedule instead of the demo's burst 1 chunk 4 at --rate, e.g. "
                        "0,9,72727,compact: the record-only schedule with the compact record (SPEC §3.3, §3.1)")
    parser.add_argument("--save", type=Path, default=None, metavar="DIR",
                        help="write the captures, their sidecars and a PNG with the decoded overlay into DIR")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def _schedule_arg(text: str) -> tuple[int, int, int, str]:
    """`--schedule` parsed as `decode` and `locate` parse it (imported here: captures.py loads the image reader)."""
    from arclight.commands.captures import schedule_arg

    return schedule_arg(text)


def run(args: argparse.Namespace) -> int:
    """Run the loopback and print what was sent, what was decoded at each stage and the position error."""
    from arclight.geometry.rotations import rotation_angle
    from arclight.loopback import run_loopback
    from arclight.protocol.settings import INT_RANGES

    if args.max_captures < 6:
        raise CliError(f"--max-captures {args.max_captures}: at least 6 (three dual-exposure pairs come first)")
    lo, hi = INT_RANGES["rate"]
    if not lo <= args.rate <= hi:
        raise CliError(f"--rate {args.rate}: a luminaire's chip rate is {lo}..{hi} chips/s (SPEC §1.2)")
    if args.save is not None and args.save.exists() and not args.save.is_dir():
        raise CliError(f"--save {args.save}: is a file, not a folder; give a folder for the captures (it is created)")
    result = _saved_loopback(args.save, lambda save_dir: run_loopback(
        seed=args.seed, firmware=args.firmware, max_captures=args.max_captures, save_dir=save_dir, rate=args.rate,
        schedule=args.schedule))
    rows = []
    for s in result.sent:
        d = result.decoded.get(str(s.id))
        rec = d["record"] if d else None
        row = {"id": s.id, "sent_G_mm": [s.gx, s.gy, s.gz], "sent_M_mm": [s.mx, s.my, s.mz],
               "sent_radius_mm": s.radius, "in_view": d is not None,
               "rows_spanned": d["rows"] if d else None, "decoded_id": d["id"] if d else None,
               "decoded_G_mm": list(rec.G_mm) if rec else None,
               "decoded_M_mm": [round(v, 2) for v in rec.M_mm] if rec else None,  # compact: rebuilt, real mm
               "decoded_radius_mm": rec.radius_mm if rec else None,
               "match": bool(rec and rec == s.location_record()), "stage": d["stage"] if d else "not in view",
               "map_source": (d.get("map_source", "record") if rec or d.get("map_source") else None) if d else None}
        for k in ("rim_error_px", "G_error_px", "M_error_px"):
            if d and k in d:
                row[k] = round(d[k], 3)
        rows.append(row)
    fixes = {}
    for name, fix in result.fixes.items():
        entry = {"ok": fix.ok, "reason": fix.reason, "luminaires_used": list(fix.luminaires_used)}
        if fix.ok:
            entry["t_c_w_m"] = [float(x) for x in fix.t_c_w]
            entry["position_error_cm"] = float(np.linalg.norm(fix.t_c_w - result.t_true) * 100)
            entry["rotation_error_deg"] = float(np.degrees(rotation_angle(result.R_true, fix.R_c_w)))
        fixes[name] = entry
    reason = None if fixes else _no_fix_reason(rows)
    out = {"firmware": args.firmware, "rate": result.sent[0].rate, "luminaires": rows, "captures": result.captures,
           "true_position_m": result.t_true.tolist(), "fixes": fixes, "banners": result.banners,
           "no_fix_reason": reason, "saved": result.saved}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        _print(result, rows, fixes, args.firmware, reason)
    return 0 if fixes and all(f["ok"] for f in fixes.values()) else 1


def _saved_loopback(save: Path | None, loopback: Callable[[Path | None], LoopbackResult]) -> LoopbackResult:
    """`loopback(save_dir)`, with --save's files written into a temporary folder and moved into place
    (`paths.staged_folder`): a failure half-way (a full disk, Ctrl-C) leaves no --save folder when it was new (never
    half the captures looking complete), and in an existing one every file either old or new, never partial."""
    from arclight.loopback import LoopbackError
    from arclight.paths import staged_folder

    try:
        with staged_folder(save) if save is not None else contextlib.nullcontext(None) as stage:
            try:
                result = loopback(stage)
            except (LoopbackError, CliError) as exc:  # the overlay's write is a CliError; name --save, not the stage
                raise CliError(str(exc).replace(str(stage), str(save)) if stage else str(exc)) from None
    except OSError as exc:  # moving the files into place
        raise CliError(f"cannot write into {save}: {exc.strerror or exc}") from None
    if save is not None:
        result.saved = [str(save / Path(p).name) for p in result.saved]
    return result


def _no_fix_reason(rows: list[dict]) -> str:
    """Why there is no fix, naming each luminaire in view that could not be used."""
    seen = [r for r in rows if r["in_view"]]
    bad = [f"luminaire {r['id']}: {r['stage']}" for r in seen if r["map_source"] is None]
    return (f"a fix needs two luminaires identified in the images; {len(seen) - len(bad)} of {len(seen)} in view "
            "are. " + "; ".join(bad))


def _print(result: object, rows: list[dict], fixes: dict, firmware: str, reason: str | None) -> None:
    where = "the Uno ELF on the simulated board (simavr)" if firmware == "sim" else "its portable code built natively"
    print(f"arclight loopback: protocol -> firmware ({where}) -> light -> camera images -> receiver -> "
          "positioning\n")
    print("1. provisioning through the firmware's console (serial port), saved to its EEPROM; reboot:")
    for s, transcript, banner in zip(result.sent, result.transcripts, result.banners, strict=True):
        sets = ", ".join("=".join(cmd.split(" ", 2)[1:]) for cmd, _ in transcript if cmd.startswith("SET "))
        rest = "; ".join(f"{cmd} -> {reply}" for cmd, reply in transcript if not cmd.startswith("SET "))
        print(f"   luminaire {s.id}: {sets}; {rest}")
        print(f"      reboot: {banner}")
    print(f"\n2-4. pins recorded -> {result.captures} rendered 4160 x 3120 captures from "
          f"{np.round(result.t_true, 3).tolist()} m (3 dual-exposure pairs: 6.67 ms and 10 us; then 10 us fringe "
          "captures; 10 us rows) -> image receiver:")
    print(f"   {'id':>4} {'rows':>5}  {'sent G / M.y / R (mm)':<28} {'decoded':<34} {'rim/G/M err px':<16} stage")
    for r in rows:
        sent = f"{r['sent_G_mm']} {r['sent_M_mm'][1]} {r['sent_radius_mm']}"
        if not r["in_view"]:
            print(f"   {r['id']:>4} {'-':>5}  {sent:<28} {'(not wholly in view)':<34}")
            continue
        got = (f"id {r['decoded_id']} {r['decoded_G_mm']} {r['decoded_M_mm'][1]} {r['decoded_radius_mm']}"
               if r["decoded_G_mm"] else f"id {r['decoded_id']}, record incomplete")
        errs = "/".join(f"{r[k]:.2f}" if k in r else "-" for k in ("rim_error_px", "G_error_px", "M_error_px"))
        print(f"   {r['id']:>4} {r['rows_spanned']:>5}  {sent:<28} {got:<34} {errs:<16} {r['stage']}")
    layout = [str(r["id"]) for r in rows if r.get("map_source") == "layout"]
    print("\n5. pose from the images and the map decoded from the luminaires' own records"
          + (f" (from the site layout for {', '.join(layout)}: record incomplete)" if layout else "") + ":")
    for name, f in fixes.items():
        if f["ok"]:
            print(f"   {name:<4} position {np.round(f['t_c_w_m'], 4).tolist()} m   error "
                  f"{f['position_error_cm']:.2f} cm   rotation error {f['rotation_error_deg']:.3f} deg   "
                  f"luminaires {f['luminaires_used']}")
        else:
            print(f"   {name:<4} no fix: {f['reason']}")
    if reason:
        print(f"   no fix: {reason}")
    if result.saved:
        print(f"\n   saved {len(result.saved)} files, overlay: {result.saved[-1]}")
