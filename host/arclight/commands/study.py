"""`arclight study NAME`: the papers' simulation studies (S1: V-PA paper Figs. 8-13; crb; s3: GOPA Table II).

Writes NAME.json and PNG plots into --out (nothing is written without it) and prints a summary table."""

from __future__ import annotations

import argparse
import json
import sys
import time
from functools import partial
from pathlib import Path

STUDIES = {
    "fig8": "S1: CDF of E_loc, V-PA vs PnP, V-IMU, AoA and arclight ML (paper Fig. 8)",
    "noise": "S1: mean E_loc/E_pos vs image noise, all schemes (paper Figs. 9 and 12)",
    "radius": "S1: mean E_loc/E_pos vs luminaire radius (paper Figs. 10 and 13)",
    "arcs": "S1: CDF for semicircles, superior arcs, circle+semicircle, two circles (paper Fig. 11)",
    "crb": "S1: ML RMSE against the Cramer-Rao bound on six fixed configurations",
    "s3": "S3: GOPA Table II cases, published and arclight (observation level)",
    "integrity": "S1 with one luminaire's map entry moved 0-100 cm: detection, exclusion, protection levels",
    "audit": "S1 surveys of 5-20 poses against a map with one entry moved 0-100 cm: the map audit",
    "audit-planned": "the map audit from surveys taken from S1's survey plan, with the surveyor's pose errors",
}


def register(parser: argparse.ArgumentParser) -> None:
    """Arguments of `arclight study`."""
    from arclight.cli import non_negative_int, positive_int

    parser.add_argument("name", choices=sorted(STUDIES), help="; ".join(f"{k}: {v}" for k, v in STUDIES.items()))
    parser.add_argument("--samples", type=positive_int, default=1000, help="samples per scene (the papers: 10000)")
    parser.add_argument("--seed", type=non_negative_int, default=1, help="seed; samples are drawn from (seed, index)")
    parser.add_argument("--out", type=Path, default=None, help="folder for NAME.json and PNG plots")
    parser.add_argument("--jobs", type=positive_int, default=None, help="worker processes (default: every core)")
    parser.add_argument("--realisations", type=positive_int, default=200, help="crb: noise draws per configuration")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _table(results: dict) -> str:
    cols = (
        "p50_cm",
        "p90_cm",
        "p95_cm",
        "mean_cm",
        "share_lt_10cm",
        "share_gt_50cm",
        "failures",
        "mean_e_pos_pct",
        "ms_per_fix_median",
    )
    w = max([len(k) for k in results] + [10])
    lines = [f"{'case':<{w}} " + " ".join(f"{c.replace('_cm', '').replace('share_', ''):>9}" for c in cols)]
    for k, r in results.items():
        vals = []
        for c in cols:
            v = r.get(c)
            vals.append(f"{v:9.3f}" if isinstance(v, float) else f"{v!s:>9}")
        lines.append(f"{k:<{w}} " + " ".join(vals))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the study; exit 0."""
    from arclight.cli import CliError

    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CliError(f"cannot create --out folder {args.out}: {exc}; choose a writable folder") from exc
    import numpy as np

    from arclight.studies import plots, s1
    from arclight.studies.runner import run_parallel

    t0 = time.perf_counter()
    progress = not args.no_progress
    out: dict = {
        "study": args.name,
        "description": STUDIES[args.name],
        "samples": args.samples,
        "seed": args.seed,
        "command": "arclight " + " ".join(sys.argv[1:]) if sys.argv else "",
    }
    pngs = []
    if args.name in ("fig8", "arcs", "noise", "radius"):
        cases = {"fig8": s1.fig8_cases, "arcs": s1.arcs_cases, "noise": s1.noise_cases, "radius": s1.radius_cases}[
            args.name
        ]()
        results = s1.run_cases(cases, args.samples, args.seed, args.jobs, progress)
        out["results"] = results
        if args.out is not None:
            if args.name in ("fig8", "arcs"):
                p = args.out / f"{args.name}.png"
                plots.cdf_plot(results, list(results), s1.CDF_GRID_CM, p, STUDIES[args.name])
                pngs.append(p)
            elif args.name == "noise":
                xs = list(s1.NOISE_SIGMAS_PX)
                p = args.out / "noise_fig9.png"
                plots.sweep_plot(
                    results,
                    xs,
                    "sigma={}",
                    list(s1.SWEEP_ALGORITHMS),
                    "noise sigma per image (px)",
                    p,
                    "Fig. 9 style: S1, 20 images averaged",
                )
                p2 = args.out / "noise_fig12.png"
                plots.sweep_plot(
                    results,
                    xs,
                    "sigma={}",
                    list(s1.ARC_SERIES_NAMES),
                    "noise sigma per image (px)",
                    p2,
                    "Fig. 12 style: arc length",
                )
                pngs += [p, p2]
            else:
                xs = list(s1.RADII_CM)
                p = args.out / "radius_fig10.png"
                plots.sweep_plot(
                    results, xs, "R={}cm", list(s1.SWEEP_ALGORITHMS), "luminaire radius (cm)", p, "Fig. 10 style: S1"
                )
                p2 = args.out / "radius_fig13.png"
                plots.sweep_plot(
                    results,
                    xs,
                    "R={}cm",
                    list(s1.ARC_SERIES_NAMES),
                    "luminaire radius (cm)",
                    p2,
                    "Fig. 13 style: arc length",
                )
                pngs += [p, p2]
    elif args.name == "crb":
        fn = partial(s1.crb_check, seed=args.seed, realisations=args.realisations)
        rows = run_parallel(fn, range(s1.CRB_CONFIGS), args.jobs, desc="crb", progress=progress)
        out["results"] = {f"config{r['index']}": r for r in rows}
        out["realisations"] = args.realisations
        out["max_ratio"] = max(r["ratio"] for r in rows)
    elif args.name == "integrity":
        from arclight.studies import integrity

        out["results"] = integrity.run_study(args.samples, args.seed, args.jobs, progress)
        out["targets"] = integrity.targets(out["results"])
        if args.out is not None:
            pngs.append(args.out / "integrity.png")
            integrity.plot(out["results"], pngs[-1])
            pngs.append(args.out / "stanford.png")  # S1 honest and moved 5 cm, the 5 cm alert limit
            integrity.stanford_plot(out["results"], ["s1:shift=0cm:ml", "s1:shift=5cm:ml"], pngs[-1])
    elif args.name in ("audit", "audit-planned"):
        from arclight.studies import audit

        run_audit = audit.run_study if args.name == "audit" else audit.run_planned_study
        out["results"] = run_audit(args.samples, args.seed, args.jobs, progress)
        if args.out is not None:
            pngs.append(args.out / f"{args.name}.png")
            audit.plot(out["results"], pngs[-1])
    else:
        from arclight.studies import s3

        out["results"] = s3.run_study(args.samples, args.seed, args.jobs, progress)
        if args.out is not None:
            r = out["results"]
            p = args.out / "s3.png"
            plots.bars_plot(
                list(s3.CASES),
                {
                    "GOPA (published)": [r[f"{c}:gopa"].get("mean_cm", np.nan) for c in s3.CASES],
                    "arclight gopa-ml": [r[f"{c}:gopa-ml"].get("mean_cm", np.nan) for c in s3.CASES],
                    "paper (hardware)": [s3.PAPER_MEAN_CM[c] for c in s3.CASES],
                },
                "mean location error (cm)",
                p,
                "S3: GOPA Table II cases",
            )
            pngs.append(p)
    out["wall_s"] = time.perf_counter() - t0
    printable = {k: {kk: vv for kk, vv in v.items() if kk not in ("cdf", "scene")} for k, v in out["results"].items()}
    if args.name in ("audit", "audit-planned"):
        print(audit.table(out["results"]))
    elif args.name == "integrity":
        print(integrity.table(out["results"]) + "\n" + integrity.alert_table(out["results"])
              + f"\ntargets: {out['targets']['met']}")
    elif args.name == "crb":
        for k, r in printable.items():
            print(
                f"{k}: rmse {r['rmse_cm']:.3f} cm  crb {r['crb_cm']:.3f} cm  ratio {r['ratio']:.3f}"
                f"  failures {r['failures']}"
            )
    else:
        print(_table(printable))
    print(f"wall {out['wall_s']:.1f} s")
    if args.out is not None:
        path = args.out / f"{args.name}.json"
        path.write_text(json.dumps(out, indent=1))
        print(f"wrote {path}" + "".join(f", {p}" for p in pngs))
    return 0
