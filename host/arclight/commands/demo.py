"""`arclight demo`: the end-to-end loopback, printed side by side (what `make demo` runs)."""

from __future__ import annotations

import argparse
import json

import numpy as np

from arclight.cli import CliError


def register(parser: argparse.ArgumentParser) -> None:
    """Add the demo options."""
    parser.add_argument("--seed", type=int, default=1, help="pose, capture times and noise (default 1)")
    parser.add_argument("--sigma-px", type=float, default=0.5, help="pixel noise on outlines, G', M'")
    parser.add_argument("--firmware", choices=("sim", "native"), default="sim",
                        help="sim: the real ELF on the simulated board (default); native: its portable code built "
                        "for the host")
    parser.add_argument("--json", action="store_true", help="machine-readable output")


def run(args: argparse.Namespace) -> int:
    """Run the loopback and print what was sent, what was decoded and the position error."""
    from arclight.geometry.rotations import rotation_angle
    from arclight.loopback import LoopbackError, run_loopback

    try:
        result = run_loopback(seed=args.seed, sigma_px=args.sigma_px, firmware=args.firmware)
    except LoopbackError as exc:
        raise CliError(str(exc)) from None
    rows = []
    for s in result.sent:
        d = result.decoded.get(str(s.id))
        rec = d["record"] if d else None
        rows.append({"id": s.id, "sent_G_mm": [s.gx, s.gy, s.gz], "sent_M_mm": [s.mx, s.my, s.mz],
                     "sent_radius_mm": s.radius, "in_view": d is not None,
                     "rows_spanned": d["rows"] if d else None, "decoded_id": d["id"] if d else None,
                     "decoded_G_mm": list(rec.G_mm) if rec else None, "decoded_M_mm": list(rec.M_mm) if rec else None,
                     "decoded_radius_mm": rec.radius_mm if rec else None,
                     "match": bool(rec and rec == s.record())})
    fixes = {}
    for name, fix in result.fixes.items():
        entry = {"ok": fix.ok, "reason": fix.reason, "luminaires_used": list(fix.luminaires_used)}
        if fix.ok:
            entry["t_c_w_m"] = [float(x) for x in fix.t_c_w]
            entry["position_error_cm"] = float(np.linalg.norm(fix.t_c_w - result.t_true) * 100)
            entry["rotation_error_deg"] = float(np.degrees(rotation_angle(result.R_true, fix.R_c_w)))
        fixes[name] = entry
    out = {"firmware": args.firmware, "luminaires": rows, "captures": result.captures,
           "true_position_m": result.t_true.tolist(), "fixes": fixes, "banners": result.banners}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0 if fixes and all(f["ok"] for f in fixes.values()) else 1
    _print(result, rows, fixes, args.firmware)
    return 0 if fixes and all(f["ok"] for f in fixes.values()) else 1


def _print(result: object, rows: list[dict], fixes: dict, firmware: str) -> None:
    where = "the Uno ELF on the simulated board (simavr)" if firmware == "sim" else "its portable code built natively"
    print(f"arclight loopback: protocol -> firmware ({where}) -> light -> rolling shutter -> receiver -> "
          "positioning\n")
    print("1. provisioning through the firmware's console (serial port), saved to its EEPROM; reboot:")
    for s, transcript, banner in zip(result.sent, result.transcripts, result.banners, strict=True):
        sets = ", ".join(cmd.split(" ", 2)[1] + "=" + cmd.split(" ", 2)[2] for cmd, _ in transcript[:-1])
        print(f"   luminaire {s.id}: {sets}; {transcript[-1][0]} -> {transcript[-1][1]}")
        print(f"      reboot: {banner}")
    print(f"\n2-4. camera at {np.round(result.t_true, 3).tolist()} m; {result.captures} rolling-shutter "
          "captures (10 us rows, 10 us exposure, 50 kchip/s):")
    print(f"   {'id':>4} {'rows':>5}  {'sent G / M / R (mm)':<40} {'decoded':<40} match")
    for r in rows:
        sent = f"{r['sent_G_mm']} {r['sent_M_mm'][1]} {r['sent_radius_mm']}"
        if not r["in_view"]:
            print(f"   {r['id']:>4} {'-':>5}  {sent:<40} {'(not in view)':<40}")
            continue
        got = (f"id {r['decoded_id']} {r['decoded_G_mm']} {r['decoded_M_mm'][1]} {r['decoded_radius_mm']}"
               if r["decoded_G_mm"] else f"id {r['decoded_id']}, record incomplete")
        print(f"   {r['id']:>4} {r['rows_spanned']:>5}  {sent:<40} {got:<40} {'yes' if r['match'] else 'NO'}")
    print("\n5. pose from the decoded map (outline, G' and M' simulated at observation level, sigma 0.5 px):")
    for name, f in fixes.items():
        if f["ok"]:
            print(f"   {name:<4} position {np.round(f['t_c_w_m'], 4).tolist()} m   error "
                  f"{f['position_error_cm']:.2f} cm   rotation error {f['rotation_error_deg']:.3f} deg   "
                  f"luminaires {f['luminaires_used']}")
        else:
            print(f"   {name:<4} no fix: {f['reason']}")
    if not fixes:
        print("   no fix: fewer than two luminaires decoded")
