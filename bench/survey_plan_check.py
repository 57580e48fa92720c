"""Survey plan on a map that states its accuracy, against the whole survey's system by brute force: plan (the
dense room of `studies.integrity.dense_map` by default, or with --grid N an N x N grid of S1's luminaires
1.5 m apart at 3 m, the surveyor anywhere within 1.5 m of it), then on the plan's own poses eliminate the full
normal matrix for every entry (every other stated entry a random effect; j free for the ambiguity test) and
print what the plan says each entry resolves beside what the whole system does, and the time the plan took
(on the clock and of CPU, this process's: with --jobs the workers' is not counted).

  python bench/survey_plan_check.py --sigma-mm 5 --resolve-cm 10
  python bench/survey_plan_check.py --grid 8 --sigma-mm 5 --resolve-cm 10
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def whole_system_resolvable(blocks: dict, ids: list[str], acc: dict, lam_req: float) -> dict[str, float]:
    """Each entry's smallest error named and told apart (worst direction) from the full normal matrix."""
    from arclight.positioning.survey_plan import _with_accuracy

    n, z3 = len(ids), np.zeros((3, 3))
    N = np.block([[blocks.get((a, b), z3) for b in ids] for a in ids])
    P = np.zeros_like(N)
    for k, lid in enumerate(ids):
        P[3 * k:3 * k + 3, 3 * k:3 * k + 3] = np.linalg.inv(acc[lid])
    out = {}
    for r, lid in enumerate(ids):
        o = [3 * c + x for c in range(n) if c != r for x in range(3)]
        lam = np.inf
        for free in [None, *(c for c in range(n) if c != r and (lid, ids[c]) in blocks)]:
            A = N[np.ix_(o, o)] + P[np.ix_(o, o)]
            if free is not None:
                f = [o.index(3 * free + x) for x in range(3)]
                A[np.ix_(f, f)] -= P[3 * free:3 * free + 3, 3 * free:3 * free + 3]
            B = N[3 * r:3 * r + 3, o]
            M = N[3 * r:3 * r + 3, 3 * r:3 * r + 3] - B @ np.linalg.pinv(A) @ B.T
            lam = min(lam, float(np.linalg.eigvalsh(_with_accuracy(M[None], acc[lid][None])[0])[0]))
        out[lid] = float(np.sqrt(lam_req / lam)) if lam > 0 else np.inf
    return out


GRID_PITCH_M = 1.5  # --grid: luminaires this far apart, at GRID_HEIGHT_M, radius GRID_RADIUS_M (S1's)
GRID_HEIGHT_M = 3.0
GRID_RADIUS_M = 0.15


def grid_map(n: int):  # noqa: ANN201 (arclight is imported late, as the script's --help needs none of it)
    """An n x n grid of luminaires GRID_PITCH_M apart, IDs Gjjii, and the standing area around it."""
    from arclight.positioning.map import Luminaire, LuminaireMap

    lums = {f"G{j:02d}{i:02d}": Luminaire(f"G{j:02d}{i:02d}", np.array([GRID_PITCH_M * (i + 1),
                                          GRID_PITCH_M * (j + 1), GRID_HEIGHT_M]), GRID_RADIUS_M)
            for j in range(n) for i in range(n)}
    side = GRID_PITCH_M * (n + 1)
    return LuminaireMap(lums), (0.0, 0.0, side, side)


def main() -> int:
    """Plan, compare, print."""
    from arclight.camera import S1_CAMERA
    from arclight.positioning.survey_plan import (
        PlanParams,
        audit_tests,
        map_accuracy,
        plan_survey,
        required_noncentrality,
        survey_blocks,
    )
    from arclight.studies.integrity import dense_map

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sigma-mm", type=float, default=5.0, help="every entry's stated 1-sigma (mm)")
    ap.add_argument("--resolve-cm", type=float, default=10.0, help="the plan's target (cm)")
    ap.add_argument("--grid", type=int, default=0, metavar="N", help="an N x N grid instead of the dense room")
    ap.add_argument("--jobs", type=int, default=1, help="processes evaluating the candidates (default 1)")
    args = ap.parse_args()
    if not (args.sigma_mm > 0 and args.resolve_cm > 0):
        ap.error("--sigma-mm and --resolve-cm must be > 0")
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    if args.grid < 0 or args.grid == 1:
        ap.error("--grid must be 2 or more (0: the dense room)")
    if args.grid:
        lm, area = grid_map(args.grid)
        name = f"{args.grid} x {args.grid} grid"
    else:
        lm, area, name = dense_map(0.15), (0.0, 0.0, 7.5, 6.0), "dense room"
    lm = lm.with_accuracy((args.sigma_mm / 1000,) * 2)
    pp = PlanParams(area_m=area, resolve_m=args.resolve_cm / 100)
    t0, c0 = time.perf_counter(), time.process_time()
    plan = plan_survey(lm, S1_CAMERA, pp, progress=True, jobs=args.jobs)
    took, cpu = time.perf_counter() - t0, time.process_time() - c0
    blocks = survey_blocks(S1_CAMERA, lm, plan.poses, pp)
    ids = [lid for lid in lm.luminaires if (lid, lid) in blocks]
    whole = whole_system_resolvable(blocks, ids, map_accuracy(lm), required_noncentrality(audit_tests(lm), pp))
    print(f"{name}, {args.sigma_mm:g} mm stated, {args.resolve_cm:g} cm target: {len(plan.poses)} poses of "
          f"{plan.candidates} candidates, resolved {plan.resolved}, in {took:.0f} s ({cpu:.0f} s of CPU; "
          f"{args.jobs} job{'s' if args.jobs > 1 else ''})")
    print(f"{'entry':8}{'plan (cm)':>12}{'whole (cm)':>12}")
    for lid in ids:
        print(f"{lid:8}{100 * plan.entries[lid].resolvable_m:12.2f}{100 * whole[lid]:12.2f}")
    worst = max(whole[lid] / plan.entries[lid].resolvable_m for lid in ids)
    print(f"whole system / plan, worst entry: {worst:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
