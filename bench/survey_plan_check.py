"""Survey plan on a map that states its accuracy, against the whole survey's system by brute force: plan (the
dense room of `studies.integrity.dense_map` by default), then on the plan's own poses eliminate the full
normal matrix for every entry (every other stated entry a random effect; j free for the ambiguity test) and
print what the plan says each entry resolves beside what the whole system does, and the time the plan took.

  python bench/survey_plan_check.py --sigma-mm 5 --resolve-cm 10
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
    args = ap.parse_args()
    if not (args.sigma_mm > 0 and args.resolve_cm > 0):
        ap.error("--sigma-mm and --resolve-cm must be > 0")
    lm = dense_map(0.15).with_accuracy((args.sigma_mm / 1000,) * 2)
    pp = PlanParams(area_m=(0.0, 0.0, 7.5, 6.0), resolve_m=args.resolve_cm / 100)
    t0 = time.perf_counter()
    plan = plan_survey(lm, S1_CAMERA, pp)
    took = time.perf_counter() - t0
    blocks = survey_blocks(S1_CAMERA, lm, plan.poses, pp)
    ids = [lid for lid in lm.luminaires if (lid, lid) in blocks]
    whole = whole_system_resolvable(blocks, ids, map_accuracy(lm), required_noncentrality(audit_tests(lm), pp))
    print(f"dense room, {args.sigma_mm:g} mm stated, {args.resolve_cm:g} cm target: {len(plan.poses)} poses of "
          f"{plan.candidates} candidates in {took:.0f} s")
    print(f"{'entry':8}{'plan (cm)':>12}{'whole (cm)':>12}")
    for lid in ids:
        print(f"{lid:8}{100 * plan.entries[lid].resolvable_m:12.2f}{100 * whole[lid]:12.2f}")
    worst = max(whole[lid] / plan.entries[lid].resolvable_m for lid in ids)
    print(f"whole system / plan, worst entry: {worst:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
