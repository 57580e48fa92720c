"""Map audit benchmark (make bench): S1 surveys of 5, 10 and 20 poses against a map with one entry moved
0-100 cm (`studies.audit`): the right entry named and placed, called ambiguous, missed, a wrong one named,
false alarms on honest maps, and fresh fixes on the corrected map (accepted, more than 5 cm off, beyond their
protection level); S1-image surveys (rendered poses decoded by the image receiver, and rendered fresh fixes);
the same for surveys taken from S1's survey plan (`arclight plan-survey`), with the surveyor's pose errors;
S1 surveys of 20 poses against a map with one entry's radius 1-10 % off (the radius part: the radius named and
set, not a move); and with one entry both moved 5-30 cm and its radius 2-5 % off (the combined part: named both
ways, both corrected); and S1 surveys of 10 poses on a map measured to 5 mm, the map stating that accuracy or
taken as exact (the measured part), and surveys from S1's 5 and 8 cm plans for that map as it states itself (the
measured-planned part); and the rehearsal part: S2's and the docs layout's plans rendered pose by pose at the S2
camera, decoded as `arclight audit` decodes them and audited with each entry in turn 5 cm off (`studies.rehearsal`).
JSON to bench/results/audit.json."""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

PARTS = ("study", "image", "planned", "planned-image", "radius", "combined", "measured", "measured-planned",
         "rehearsal")


def main() -> int:
    """Run the parts asked for (all by default), merge them into the results file, print the table."""
    from parts import parse_parts

    from arclight.studies import audit

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=100,
                    help=f"surveys per size and shift (honest maps: {audit.HONEST_FACTOR}x)")
    ap.add_argument("--poses", default=",".join(map(str, audit.SURVEY_POSES)), help="survey sizes, comma list")
    ap.add_argument("--image-surveys", type=int, default=20, help="S1-image surveys (disjoint rendered poses)")
    ap.add_argument("--image-poses", type=int, default=20, help="rendered poses per S1-image survey")
    ap.add_argument("--resolve-cm", default="5,3", help="the plans' targets (cm), comma list")
    ap.add_argument("--measured-resolve-cm", default="5,8",
                    help="the measured-planned part's plans' targets (cm), for the map as stated")
    ap.add_argument("--planned-image-surveys", type=int, default=50, help="S1-image surveys from the 5 cm plan")
    args, only, out = parse_parts(ap, PARTS, "audit", seed=2)
    t0 = time.perf_counter()
    if "study" in only:
        poses = tuple(int(x) for x in args.poses.split(","))
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1:")}
        out["results"].update(audit.run_study(args.samples, args.seed, args.jobs, progress=True, poses=poses))
        out.update(samples=args.samples, seed=args.seed, honest_factor=audit.HONEST_FACTOR,
                   fresh_fixes_per_survey=audit.FRESH_FIXES, wall_s=time.perf_counter() - t0)
    if "image" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1-image:")}
        out["results"].update(audit.run_image_study(args.image_surveys, args.image_poses, args.seed, args.jobs,
                                                    progress=True))
        out.update(image_surveys=args.image_surveys, image_seed=args.seed, wall_s_image=time.perf_counter() - t1,
                   fresh_image_fixes_per_survey=audit.FRESH_IMAGE_FIXES)
    if "planned" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1-planned:")}
        for r in (float(x) for x in args.resolve_cm.split(",")):
            out["results"].update(audit.run_planned_study(args.samples, args.seed, args.jobs, True, resolve_cm=r))
        out.update(planned_samples=args.samples, aim_error=audit.AIM_ERROR, wall_s_planned=time.perf_counter() - t1)
    if "planned-image" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1-image-planned:")}
        out["results"].update(audit.run_planned_image_study(args.planned_image_surveys, args.seed, args.jobs, True))
        out.update(planned_image_surveys=args.planned_image_surveys, wall_s_planned_image=time.perf_counter() - t1,
                   fresh_image_fixes_per_survey=audit.FRESH_IMAGE_FIXES)
    if "radius" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1-radius:")}
        out["results"].update(audit.run_radius_study(args.samples, args.seed, args.jobs, True))
        out.update(radius_samples=args.samples, wall_s_radius=time.perf_counter() - t1)
    if "combined" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("s1-combined:")}
        out["results"].update(audit.run_combined_study(args.samples, args.seed, args.jobs, True))
        out.update(combined_samples=args.samples, wall_s_combined=time.perf_counter() - t1)
    if "measured" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items()
                          if not k.startswith("s1-measured:") or k.startswith(audit.MEASURED_PLANNED_KEY)}
        out["results"].update(audit.run_measured_study(args.samples, args.seed, args.jobs, True))
        out.update(measured_samples=args.samples, wall_s_measured=time.perf_counter() - t1)
    if "measured-planned" in only:
        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith(audit.MEASURED_PLANNED_KEY)}
        resolve = tuple(float(x) for x in args.measured_resolve_cm.split(","))
        out["results"].update(audit.run_measured_planned_study(args.samples, args.seed, args.jobs, True, resolve))
        out.update(measured_planned_samples=args.samples, wall_s_measured_planned=time.perf_counter() - t1)
    if "rehearsal" in only:
        from arclight.studies import rehearsal

        t1 = time.perf_counter()
        out["results"] = {k: v for k, v in out["results"].items() if not k.startswith("rehearsal:")}
        out["results"].update(rehearsal.run(args.seed))
        out.update(wall_s_rehearsal=time.perf_counter() - t1)
    out["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                      "note": "a shared 2-core machine: times are upper bounds"}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(audit.table(out["results"]))
    if any(k.startswith("s1-radius:") for k in out["results"]):
        print(audit.radius_table(out["results"]))
    if any(k.startswith("s1-combined:") for k in out["results"]):
        print(audit.combined_table(out["results"]))
    if any(k.startswith("s1-measured:") for k in out["results"]):
        print(audit.measured_table(out["results"]))
    if any(k.startswith("rehearsal:") for k in out["results"]):
        from arclight.studies import rehearsal

        print(rehearsal.table(out["results"]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
