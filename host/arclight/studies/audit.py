"""Map audit study: S1 surveys of K random poses (two or more whole luminaires each) against a map with one
luminaire's entry moved by 0-100 cm in a random horizontal direction. Per case: how often the survey names
the right entry (and how close its offset is), calls it ambiguous, misses it, or names a wrong one; false
alarms on honest maps; and fresh S1 fixes on the corrected map (accepted more than 5 cm off), the figure
a single two-luminaire fix cannot reach (`studies.integrity`, estimator bound)."""

from __future__ import annotations

import time
from functools import partial

import numpy as np

from arclight.positioning import locate_checked
from arclight.positioning.audit import audit_map
from arclight.studies.runner import run_parallel
from arclight.studies.scenes import s1_sample

SURVEY_POSES = (5, 10, 20)
AUDIT_SHIFTS_CM = (0, 2, 5, 10, 30, 100)
HONEST_FACTOR = 10  # honest surveys get this many times the samples: false alarms are rare
POSE_STRIDE = 100  # survey k's poses are S1 indices k*100 + j: a K = 5 survey is the first 5 of the K = 20 one
FRESH_FIXES = 5  # S1 fixes per survey on its corrected map (indices k*100 + 50 + j, not in any survey)
BAD_FIX_M = 0.05


def survey(seed: int, k: int, poses: int) -> list:
    """Survey k: `poses` S1 samples (scenes.Sample), nested across sizes."""
    return [s1_sample(seed, k * POSE_STRIDE + j) for j in range(poses)]


def fault(seed: int, k: int, ids: list[str], shift_m: float) -> tuple[str, np.ndarray]:
    """Survey k's faulty entry (the map's IDs in turn) and its map offset: shift_m in a random horizontal
    direction."""
    a = np.random.default_rng([seed, k, 3]).uniform(0, 2 * np.pi)
    return ids[k % len(ids)], shift_m * np.array([np.cos(a), np.sin(a), 0.0])


def evaluate(k: int, seed: int, poses: int, shift_cm: float) -> dict:
    """One survey against its map with the fault (none at 0 cm): the audit's verdicts against the truth,
    then fresh fixes with the corrected map."""
    return _audited(k, seed, survey(seed, k, poses), shift_cm)


def _audited(k: int, seed: int, samples: list, shift_cm: float, lum_map=None) -> dict:  # noqa: ANN001 - LuminaireMap
    """Survey k's samples audited against the map with survey k's fault, and the fresh fixes after it. The map
    is the samples' own unless `lum_map` is given (a map as measured); then a placed entry's error is its
    corrected centre against the truth, its own measurement error included."""
    from arclight.positioning.audit import _corrected

    truth = samples[0].lum_map
    base = truth if lum_map is None else lum_map
    lid, d = fault(seed, k, sorted(base.luminaires), shift_cm / 100)
    wrong = _corrected(base, {lid: d}) if shift_cm else base
    t0 = time.perf_counter()
    a = audit_map([s.obs for s in samples], wrong)
    row = _row(k, lid, d, shift_cm, a, time.perf_counter() - t0)
    row.update(_fresh(seed, k, a.corrected_map))
    if lum_map is not None and "offset_error_mm" in row:
        row["offset_error_mm"] = 1000 * float(np.linalg.norm(a.corrected_map[lid].centre_m - truth[lid].centre_m))
    if a.settled:  # the map deployed: refined where the map states its accuracy (`Audit.refined_map`)
        deployed = a.corrected_map if a.refined_map is None else a.refined_map
        row["deployed"] = _fresh(seed, k, deployed) if a.refined_map is not None else _fresh_of(row)
        row["deployed_map_err_mm"] = _map_error_mm(deployed, truth)
    return row


def _fresh_of(row: dict) -> dict:
    """A row's fresh-fix fields."""
    return {k: row[k] for k in ("fresh_fixes", "fresh_accepted", "fresh_accepted_gt_5cm", "fresh_pl_exceeded")}


def _map_error_mm(lum_map, truth) -> float:  # noqa: ANN001 - LuminaireMap
    """The median distance of the map's entries from the truth (mm)."""
    return 1000 * float(np.median([np.linalg.norm(lum_map[lid].centre_m - truth[lid].centre_m)
                                   for lid in truth.luminaires]))


S1_AREA_M = (0.0, 0.0, 8.0, 6.0)  # S1's floor: where its surveyor can stand
PLAN_SHIFTS_CM = (0, 1, 2, 5, 10, 30, 100)
AIM_ERROR = (0.05, 0.03, 2.0)  # the surveyor's pose error: 1-sigma horizontal and vertical (m), rotation (deg)


def s1_plan(resolve_cm: float = 5.0, sigma_mm: float = 0.0) -> object:  # SurveyPlan
    """The survey plan for S1's room (`survey_plan.plan_survey` with its defaults, S1's camera and floor), for
    its map stating sigma_mm on every axis (0: exact)."""
    from arclight.camera import S1_CAMERA
    from arclight.positioning.map import s1_map
    from arclight.positioning.survey_plan import PlanParams, plan_survey

    lum_map = s1_map(0.15)
    lum_map = lum_map.with_accuracy((sigma_mm / 1000,) * 2) if sigma_mm else lum_map
    return plan_survey(lum_map, S1_CAMERA, PlanParams(area_m=S1_AREA_M, resolve_m=resolve_cm / 100))


def planned_poses(seed: int, k: int, plan) -> list[tuple[np.ndarray, np.ndarray]]:  # noqa: ANN001 - SurveyPlan
    """Survey k of a plan as a surveyor takes it: each planned pose (R_c_w, t_c_w) off by AIM_ERROR, drawn
    per survey."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng([seed, k, 5])
    out = []
    for q in plan.poses:
        dt = rng.normal(0, 1, 3) * np.array([AIM_ERROR[0], AIM_ERROR[0], AIM_ERROR[1]])
        dR = Rotation.from_rotvec(rng.normal(0, np.radians(AIM_ERROR[2]), 3)).as_matrix()
        out.append((dR @ q.R_c_w, q.t_c_w + dt))
    return out


def planned_survey(seed: int, k: int, plan) -> list:  # noqa: ANN001 - SurveyPlan
    """Survey k's captures (`planned_poses`), each drawn as S1 draws its own (`scenes.s1_sample_at`, indices
    k*100 + j)."""
    from arclight.studies.scenes import s1_sample_at

    return [s1_sample_at(seed, k * POSE_STRIDE + j, R, t) for j, (R, t) in enumerate(planned_poses(seed, k, plan))]


def evaluate_planned(k: int, seed: int, plan, shift_cm: float) -> dict:  # noqa: ANN001 - SurveyPlan
    """`evaluate` for survey k of a plan (`planned_survey`)."""
    return _audited(k, seed, planned_survey(seed, k, plan), shift_cm)


def _plan_key(plan, resolve_cm: float, part: str) -> str:  # noqa: ANN001 - SurveyPlan
    """The results key's prefix of a plan's part."""
    return f"{part}:resolve={resolve_cm:g}cm:poses={len(plan.poses)}"


def _plan_fields(plan, plan_s: float) -> dict:  # noqa: ANN001 - SurveyPlan
    """What a result row records of the plan it was taken from."""
    return {"poses": len(plan.poses), "plan_s": plan_s, "plan_resolved": plan.resolved,
            "plan_resolvable_cm_max": 100 * max(e.resolvable_m for e in plan.entries.values()),
            "plan": [q.to_dict() for q in plan.poses]}


def run_planned_study(samples: int, seed: int, jobs: int | None, progress: bool, resolve_cm: float = 5.0,
                      shifts_cm: tuple = PLAN_SHIFTS_CM) -> dict:
    """S1 surveys taken from S1's plan (`s1_plan`) with the surveyor's pose errors, at every shift: results
    keyed 's1-planned:resolve=Rcm:poses=K:shift=Ncm' as `run_study`'s."""
    t0 = time.perf_counter()
    plan = s1_plan(resolve_cm)
    plan_s = time.perf_counter() - t0
    return _plan_cases(partial(evaluate_planned, seed=seed, plan=plan), plan, plan_s, resolve_cm, shifts_cm,
                       samples, jobs, progress, f"{_plan_key(plan, resolve_cm, 's1-planned')}:",
                       f"planned ({resolve_cm:g} cm) audit")


def _plan_cases(fn, plan, plan_s: float, resolve_cm: float, shifts_cm: tuple, samples: int, jobs: int | None,  # noqa: ANN001
                progress: bool, key: str, desc: str, **fields) -> dict:
    """Every shift's surveys from one plan (`fn(k, shift_cm=...)`, `_case`), each summary with the plan's fields
    (`_plan_fields`), `fields` and the median of poses used; keyed `key` + 'shift=Ncm'."""
    out = {}
    for sh in shifts_cm:
        res, rows = _case(fn, sh, samples, jobs, progress, f"{desc} {sh} cm")
        res.update(_plan_fields(plan, plan_s), resolve_cm=resolve_cm, shift_cm=sh, **fields,
                   poses_used_median=float(np.median([r["poses_used"] for r in rows])))
        out[f"{key}shift={sh}cm"] = res
    return out


def _case(fn, shift_cm: float, samples: int, jobs: int | None, progress: bool, desc: str) -> tuple[dict, list]:  # noqa: ANN001
    """One shift's surveys (`fn(k, shift_cm=...)`; honest maps HONEST_FACTOR times as many) run and summarised
    with their wall time; the summary and the rows."""
    n = samples * (HONEST_FACTOR if shift_cm == 0 else 1)
    t0 = time.perf_counter()
    rows = run_parallel(partial(fn, shift_cm=shift_cm), range(n), jobs, desc=desc, progress=progress)
    res = summarise(rows, shift_cm)
    res["wall_s"] = time.perf_counter() - t0
    return res, rows


def _row(k: int, lid: str, d: np.ndarray, shift_cm: float, a, seconds: float) -> dict:  # noqa: ANN001 - Audit
    """One survey's audit against the truth (entry `lid` moved by d in the map, none at 0 cm)."""
    row = {"index": k, "faulty": lid if shift_cm else "", "s": seconds, "moved": a.moved,
           "ambiguous": [x for x, v in a.luminaires.items() if v.verdict == "ambiguous"],
           "radius_off": a.radius_off, "verdict": a.luminaires[lid].verdict, "poses_used": a.poses_used,
           "iterations": a.iterations, "placed": a.luminaires[lid].placed, "settled": a.settled}
    if shift_cm and row["placed"]:
        row["offset_error_mm"] = 1000 * float(np.linalg.norm(a.luminaires[lid].offset_m + d))
    return row


def _fresh(seed: int, k: int, lum_map) -> dict:  # noqa: ANN001 - LuminaireMap
    """FRESH_FIXES new S1 fixes (indices k*100 + 50 + j, in no survey) checked on this map (`fresh_fixes`)."""
    return fresh_fixes([s1_sample(seed, k * POSE_STRIDE + POSE_STRIDE // 2 + j) for j in range(FRESH_FIXES)], lum_map)


def fresh_fixes(samples: list, lum_map, params=None) -> dict:  # noqa: ANN001 - LuminaireMap, IntegrityParams
    """Samples (`scenes.Sample`) located with integrity on this map: how many are accepted (`integrity.ok`: a
    consistent, bounded fix), accepted and more than 5 cm off, and accepted with the horizontal or vertical
    error beyond its protection level."""
    acc = bad = over = 0
    for s in samples:
        fix = locate_checked("ml", s.obs, lum_map, params)
        if not (fix.ok and fix.integrity.ok):
            continue
        e = fix.t_c_w - s.t_c_w
        acc += 1
        bad += float(np.linalg.norm(e)) > BAD_FIX_M
        over += float(np.linalg.norm(e[:2])) > fix.integrity.hpl_m or float(abs(e[2])) > fix.integrity.vpl_m
    return {"fresh_fixes": len(samples), "fresh_accepted": acc, "fresh_accepted_gt_5cm": bad,
            "fresh_pl_exceeded": over}


def _fresh_shares(rows: list[dict]) -> dict:
    """The fresh fixes of a case's surveys: their number, the shares accepted and accepted > 5 cm off (of all),
    and beyond their protection level (of the accepted); where the rows say (`settled`), the share of surveys
    the audit settled and the share of the fresh fixes on their deployed maps accepted > 5 cm off (the refined
    map where the map states its accuracy), and those maps' median entry error."""
    n = sum(r["fresh_fixes"] for r in rows)
    acc = sum(r["fresh_accepted"] for r in rows)
    out = {"fresh_fixes": n, "fresh_accepted": acc / max(n, 1),
           "fresh_accepted_gt_5cm": sum(r["fresh_accepted_gt_5cm"] for r in rows) / max(n, 1),
           "fresh_pl_exceeded": sum(r["fresh_pl_exceeded"] for r in rows) / max(acc, 1)}
    if rows and all("settled" in r and (not r["settled"] or "deployed" in r) for r in rows):  # the maps deployed
        done = [r for r in rows if r["settled"]]
        fixes = [r["deployed"] for r in done]
        out.update(settled=len(done) / len(rows), settled_fresh_gt_5cm=(
            sum(f["fresh_accepted_gt_5cm"] for f in fixes) / max(sum(f["fresh_fixes"] for f in fixes), 1)))
        if done:
            out["deployed_map_err_mm_median"] = float(np.median([r["deployed_map_err_mm"] for r in done]))
    return out


def summarise(rows: list[dict], shift_cm: float) -> dict:
    """Shares over the surveys of one case."""
    n = len(rows)
    out = {"surveys": n, **_fresh_shares(rows),
           "s_median": float(np.median([r["s"] for r in rows])),
           "iterations_median": float(np.median([r["iterations"] for r in rows]))}
    if not shift_cm:
        # any entry named: moved, a wrong radius (`Audit.consistent`'s rule) or ambiguous
        out["false_alarm"] = float(np.mean([bool(r["moved"] or r["radius_off"] or r["ambiguous"]) for r in rows]))
        out["named_moved"] = float(np.mean([bool(r["moved"]) for r in rows]))
        return out
    right = [r for r in rows if r["faulty"] in r["moved"]]
    err = [r["offset_error_mm"] for r in right if r["placed"]]
    out.update(
        right_moved=len(right) / n,
        right_placed=len(err) / n,
        right_ambiguous=float(np.mean([r["verdict"] == "ambiguous" for r in rows])),
        missed=float(np.mean([not r["moved"] and not r["ambiguous"] for r in rows])),
        wrong_moved=float(np.mean([any(x != r["faulty"] for x in r["moved"]) for r in rows])),
        **_median_p95("offset_error_mm", err),
    )
    return out


def run_study(samples: int, seed: int, jobs: int | None, progress: bool, poses: tuple = SURVEY_POSES,
              shifts_cm: tuple = AUDIT_SHIFTS_CM) -> dict:
    """Every survey size and shift: results keyed 's1:poses=K:shift=Ncm'."""
    results = {}
    for K in poses:
        for sh in shifts_cm:
            res, _ = _case(partial(evaluate, seed=seed, poses=K), sh, samples, jobs, progress, f"audit K={K} {sh} cm")
            res.update(poses=K, shift_cm=sh)
            results[f"s1:poses={K}:shift={sh}cm"] = res
    return results


RADIUS_ERRORS_PCT = (1, 2, 5, 10)
RADIUS_POSES = 20


def radius_fault(seed: int, k: int, ids: list[str], pct: float) -> tuple[str, float]:
    """Survey k's entry with the wrong radius (the map's IDs in turn, as `fault`) and the factor its map radius
    is off by: pct larger or smaller (a random sign per survey: the wrong model either way)."""
    sign = 1.0 if np.random.default_rng([seed, k, 4]).uniform() < 0.5 else -1.0
    return ids[k % len(ids)], 1.0 + sign * pct / 100


def evaluate_radius(k: int, seed: int, poses: int, pct: float) -> dict:
    """Survey k against the true map with one entry's radius pct off (`radius_fault`): the audit's verdicts
    against the truth (a radius found on the right entry, how close; an entry called moved instead), then fresh
    fixes on the corrected map."""
    from arclight.positioning.integrity import with_radius

    samples = survey(seed, k, poses)
    truth = samples[0].lum_map
    lid, factor = radius_fault(seed, k, sorted(truth.luminaires), pct)
    t0 = time.perf_counter()
    a = audit_map([s.obs for s in samples], with_radius(truth, lid, truth[lid].radius_m * factor))
    v = a.luminaires[lid]
    row = {"index": k, "faulty": lid, "factor": factor, "s": time.perf_counter() - t0, "moved": a.moved,
           "radius_off": a.radius_off, "ambiguous": [x for x, w in a.luminaires.items() if w.verdict == "ambiguous"],
           "verdict": v.verdict, "placed": v.placed and v.verdict == "radius", "poses_used": a.poses_used,
           "iterations": a.iterations}
    if row["placed"]:
        row["radius_error_mm"] = 1000 * abs(v.radius_m - truth[lid].radius_m)
    row.update(_fresh(seed, k, a.corrected_map))
    return row


def summarise_radius(rows: list[dict]) -> dict:
    """Shares over the surveys of one radius case: the right entry's radius named (and set), ambiguous, missed,
    any entry called moved (the wrong kind), another entry named; the set radius's error; fresh fixes."""
    n = len(rows)
    err = [r["radius_error_mm"] for r in rows if r["placed"]]
    return {"surveys": n, **_fresh_shares(rows),
            "right_radius": float(np.mean([r["faulty"] in r["radius_off"] for r in rows])),
            "right_placed": len(err) / n,
            "right_ambiguous": float(np.mean([r["verdict"] == "ambiguous" for r in rows])),
            "missed": float(np.mean([not (r["moved"] or r["radius_off"] or r["ambiguous"]) for r in rows])),
            "any_moved": float(np.mean([bool(r["moved"]) for r in rows])),
            "wrong_named": float(np.mean([any(x != r["faulty"] for x in r["moved"] + r["radius_off"]) for r in rows])),
            **_median_p95("radius_error_mm", err),
            "s_median": float(np.median([r["s"] for r in rows]))}


def run_radius_study(samples: int, seed: int, jobs: int | None, progress: bool, poses: int = RADIUS_POSES,
                     errors_pct: tuple = RADIUS_ERRORS_PCT) -> dict:
    """S1 surveys against a map with one entry's radius off by each of errors_pct: results keyed
    's1-radius:poses=K:radius=N%'."""
    results = {}
    for pct in errors_pct:
        t0 = time.perf_counter()
        rows = run_parallel(partial(evaluate_radius, seed=seed, poses=poses, pct=pct), range(samples), jobs,
                            desc=f"audit radius {pct} %", progress=progress)
        res = summarise_radius(rows)
        res.update(poses=poses, radius_pct=pct, wall_s=time.perf_counter() - t0)
        results[f"s1-radius:poses={poses}:radius={pct}%"] = res
    return results


def radius_table(results: dict) -> str:
    """The radius part's table as text (the 's1-radius:' keys of results)."""
    cols = ("right_radius", "right_placed", "right_ambiguous", "missed", "any_moved", "wrong_named",
            "radius_error_mm_median", "radius_error_mm_p95", "fresh_accepted", "fresh_accepted_gt_5cm",
            "fresh_pl_exceeded", "s_median")
    heads = ("radius", "set", "ambig", "missed", "moved", "wrong", "err_mm", "err_p95", "fresh_ok", "fresh>5cm",
             "fresh>PL", "s")
    return _table({k: v for k, v in results.items() if k.startswith("s1-radius:")}, cols, heads)


COMBINED_SHIFTS_CM = (5, 10, 30)
COMBINED_RADIUS_PCT = (2, 5)


def evaluate_combined(k: int, seed: int, poses: int, shift_cm: float, pct: float) -> dict:
    """Survey k against the true map with one entry both moved (`fault`) and its radius pct off (`radius_fault`:
    the same entry, a luminaire of another model installed elsewhere): the audit's verdicts against the truth
    (named both ways, or one way only), the corrected entry's centre and radius errors, fresh fixes."""
    from arclight.positioning.audit import _corrected
    from arclight.positioning.integrity import with_radius

    samples = survey(seed, k, poses)
    truth = samples[0].lum_map
    lid, d = fault(seed, k, sorted(truth.luminaires), shift_cm / 100)
    _, factor = radius_fault(seed, k, sorted(truth.luminaires), pct)
    t0 = time.perf_counter()
    a = audit_map([s.obs for s in samples], with_radius(_corrected(truth, {lid: d}), lid, truth[lid].radius_m * factor))
    v, fixed = a.luminaires[lid], a.corrected_map[lid]
    row = {"index": k, "faulty": lid, "offset_m": d.tolist(), "factor": factor, "s": time.perf_counter() - t0,
           "moved": a.moved, "radius_off": a.radius_off, "verdict": v.verdict, "placed": v.placed,
           "ambiguous": [x for x, w in a.luminaires.items() if w.verdict == "ambiguous"],
           "poses_used": a.poses_used, "iterations": a.iterations,
           "centre_error_mm": 1000 * float(np.linalg.norm(fixed.centre_m - truth[lid].centre_m)),
           "radius_error_mm": 1000 * abs(fixed.radius_m - truth[lid].radius_m)}
    row.update(_fresh(seed, k, a.corrected_map))
    return row


def summarise_combined(rows: list[dict]) -> dict:
    """Shares over the surveys of one moved-and-radius case: the right entry named both ways (and corrected), one
    way only (moved, radius), ambiguous, missed, another entry named; the corrected entry's errors; fresh fixes."""
    n = len(rows)
    both = [r for r in rows if r["faulty"] in r["moved"] and r["faulty"] in r["radius_off"]]
    placed = [r for r in both if r["placed"]]
    centre, radius = [r["centre_error_mm"] for r in placed], [r["radius_error_mm"] for r in placed]
    return {"surveys": n, **_fresh_shares(rows), "right_both": len(both) / n, "right_placed": len(placed) / n,
            "moved_only": float(np.mean([r["faulty"] in r["moved"] and r["faulty"] not in r["radius_off"]
                                         for r in rows])),
            "radius_only": float(np.mean([r["faulty"] in r["radius_off"] and r["faulty"] not in r["moved"]
                                          for r in rows])),
            "right_ambiguous": float(np.mean([r["verdict"] == "ambiguous" for r in rows])),
            "missed": float(np.mean([not (r["moved"] or r["radius_off"] or r["ambiguous"]) for r in rows])),
            "wrong_named": float(np.mean([any(x != r["faulty"] for x in r["moved"] + r["radius_off"]) for r in rows])),
            **_median_p95("centre_error_mm", centre), **_median_p95("radius_error_mm", radius),
            "s_median": float(np.median([r["s"] for r in rows]))}


def _median_p95(name: str, values: list[float]) -> dict:
    """A summary's median and 95th percentile of some errors (None without any)."""
    return {f"{name}_median": float(np.median(values)) if values else None,
            f"{name}_p95": float(np.percentile(values, 95)) if values else None}


def run_combined_study(samples: int, seed: int, jobs: int | None, progress: bool, poses: int = RADIUS_POSES,
                       shifts_cm: tuple = COMBINED_SHIFTS_CM, errors_pct: tuple = COMBINED_RADIUS_PCT) -> dict:
    """S1 surveys against a map with one entry both moved by each of shifts_cm and its radius off by each of
    errors_pct: results keyed 's1-combined:poses=K:shift=Ncm:radius=P%'."""
    results = {}
    for sh in shifts_cm:
        for pct in errors_pct:
            t0 = time.perf_counter()
            rows = run_parallel(partial(evaluate_combined, seed=seed, poses=poses, shift_cm=sh, pct=pct),
                                range(samples), jobs, desc=f"audit moved {sh} cm, radius {pct} %", progress=progress)
            res = summarise_combined(rows)
            res.update(poses=poses, shift_cm=sh, radius_pct=pct, wall_s=time.perf_counter() - t0)
            results[f"s1-combined:poses={poses}:shift={sh}cm:radius={pct}%"] = res
    return results


def combined_table(results: dict) -> str:
    """The moved-and-radius part's table as text (the 's1-combined:' keys of results)."""
    cols = ("right_both", "right_placed", "moved_only", "radius_only", "right_ambiguous", "missed", "wrong_named",
            "centre_error_mm_median", "centre_error_mm_p95", "radius_error_mm_median", "radius_error_mm_p95",
            "fresh_accepted", "fresh_accepted_gt_5cm", "fresh_pl_exceeded", "s_median")
    heads = ("both", "set", "moved", "radius", "ambig", "missed", "wrong", "c_err_mm", "c_p95", "r_err_mm", "r_p95",
             "fresh_ok", "fresh>5cm", "fresh>PL", "s")
    return _table({k: v for k, v in results.items() if k.startswith("s1-combined:")}, cols, heads)


IMAGE_SHIFTS_CM = (0, 5, 10, 30)


def _image_pose(index: int, seed: int) -> tuple:
    """One S1 pose rendered and decoded (`integrity.s1_image_sample`): its observations and the site's map."""
    from arclight.studies.integrity import s1_image_sample

    s, _, _ = s1_image_sample(seed, index)
    return s.obs, s.lum_map


def run_image_study(surveys: int, poses: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """S1-image: surveys x poses rendered S1 poses decoded by the image receiver (disjoint surveys), audited
    with the image receiver's model error against the site's map with one entry moved (IMAGE_SHIFTS_CM), and
    FRESH_IMAGE_FIXES rendered fixes a survey on its corrected map; results keyed 's1-image:poses=K:shift=Ncm' as
    `run_study`'s."""
    t0 = time.perf_counter()
    rendered = run_parallel(partial(_image_pose, seed=seed), range(surveys * poses), jobs, desc="s1-image poses",
                            progress=progress)
    fresh = _fresh_images(surveys, seed, jobs, progress)
    render_s = time.perf_counter() - t0
    out = _audit_rendered(rendered, fresh, poses, seed)
    for res in out.values():
        res.update(render_s=render_s)
    return {f"s1-image:poses={poses}:{key}": v for key, v in out.items()}


FRESH_IMAGE_FIXES = 10  # rendered fixes a survey on its corrected map (the same ones at every shift)
FRESH_IMAGE_BASE = 1_000_000  # they are S1 indices base + k * FRESH_IMAGE_FIXES + j: in no survey


def _fresh_image(index: int, seed: int):  # noqa: ANN202 - scenes.Sample
    """Fresh fix `index` (survey k's j-th: k * FRESH_IMAGE_FIXES + j) rendered and decoded as S1-image's poses are."""
    from arclight.studies.integrity import s1_image_sample

    return s1_image_sample(seed, FRESH_IMAGE_BASE + index)[0]


def _fresh_images(surveys: int, seed: int, jobs: int | None, progress: bool) -> list[list]:
    """Per survey its FRESH_IMAGE_FIXES rendered and decoded S1 fixes (`_fresh_image`)."""
    n = FRESH_IMAGE_FIXES
    out = run_parallel(partial(_fresh_image, seed=seed), range(surveys * n), jobs, desc="fresh s1-image fixes",
                       progress=progress)
    return [out[k * n:(k + 1) * n] for k in range(surveys)]


def _audit_rendered(rendered: list, fresh: list[list], poses: int, seed: int) -> dict:
    """Rendered poses (observations, site map) cut into disjoint surveys of `poses`, each audited at every
    IMAGE_SHIFTS_CM with the image receiver's model error, then its fresh rendered fixes (`fresh[k]`) checked
    on its corrected map with that model error; results keyed 'shift=Ncm'."""
    from arclight.positioning.audit import AuditParams, _corrected
    from arclight.positioning.integrity import IMAGE_PARAMS

    site = rendered[0][1]
    out = {}
    for sh in IMAGE_SHIFTS_CM:
        rows = []
        for k in range(len(fresh)):
            obs = [o for o, _ in rendered[k * poses:(k + 1) * poses] if len(o.luminaires) >= 2]
            lid, d = fault(seed, k, sorted(site.luminaires), sh / 100)
            t1 = time.perf_counter()
            a = audit_map(obs, _corrected(site, {lid: d}) if sh else site, AuditParams(integrity=IMAGE_PARAMS))
            rows.append({**_row(k, lid, d, sh, a, time.perf_counter() - t1),
                         **fresh_fixes(fresh[k], a.corrected_map, IMAGE_PARAMS)})
        res = summarise(rows, sh)
        res.update(poses=poses, shift_cm=sh, poses_used_median=float(np.median([r["poses_used"] for r in rows])))
        out[f"shift={sh}cm"] = res
    return out


def _planned_image_pose(index: int, seed: int, plan) -> tuple:  # noqa: ANN001 - SurveyPlan
    """Pose j of survey k (index = k * poses + j) of a plan, rendered and decoded as S1-image's are."""
    from arclight.studies.integrity import s1_image_sample
    from arclight.studies.scenes import s1_sample_at

    k, j = divmod(index, len(plan.poses))
    R, t = planned_poses(seed, k, plan)[j]
    s, _, _ = s1_image_sample(seed, k * POSE_STRIDE + j, pose=s1_sample_at(seed, k * POSE_STRIDE + j, R, t))
    return s.obs, s.lum_map


def run_planned_image_study(surveys: int, seed: int, jobs: int | None, progress: bool,
                            resolve_cm: float = 5.0) -> dict:
    """S1-image surveys from S1's plan: each planned pose with the surveyor's error, rendered and decoded by the
    image receiver, audited with its model error (IMAGE_SHIFTS_CM), and fresh rendered fixes on the corrected
    map; keyed 's1-image-planned:...'."""
    t0 = time.perf_counter()
    plan = s1_plan(resolve_cm)
    plan_s = time.perf_counter() - t0
    K = len(plan.poses)
    rendered = run_parallel(partial(_planned_image_pose, seed=seed, plan=plan), range(surveys * K), jobs,
                            desc="planned s1-image poses", progress=progress)
    fresh = _fresh_images(surveys, seed, jobs, progress)
    render_s = time.perf_counter() - t0
    out = _audit_rendered(rendered, fresh, K, seed)
    for res in out.values():
        res.update(_plan_fields(plan, plan_s), resolve_cm=resolve_cm, render_s=render_s)
    return {f"{_plan_key(plan, resolve_cm, 's1-image-planned')}:{key}": v for key, v in out.items()}


_MAIN_COLUMNS = (("right_moved", "right_placed", "right_ambiguous", "missed", "wrong_moved", "false_alarm",
                  "offset_error_mm_median", "offset_error_mm_p95", "fresh_accepted", "fresh_accepted_gt_5cm",
                  "fresh_pl_exceeded", "s_median"),
                 ("right", "placed", "ambig", "missed", "wrong", "false", "err_mm", "err_p95", "fresh_ok", "fresh>5cm",
                  "fresh>PL", "s"))


def table(results: dict) -> str:
    """The study's table as text."""
    own_tables = ("s1-radius:", "s1-combined:", "s1-measured:", "rehearsal:")  # their own tables
    return _table({k: v for k, v in results.items() if not k.startswith(own_tables)}, *_MAIN_COLUMNS)


_MEASURED_COLUMNS = (_MAIN_COLUMNS[0][:-1] + ("settled", "settled_fresh_gt_5cm", "deployed_map_err_mm_median",
                                              "s_median"),
                     _MAIN_COLUMNS[1][:-1] + ("settled", "dep>5cm", "dep_mm", "s"))


def measured_table(results: dict) -> str:
    """The measured part's table as text (the 's1-measured:' keys of results), with the main table's columns,
    and the surveys the audit settled, the fresh fixes > 5 cm off on their deployed maps and those maps' error."""
    return _table({k: v for k, v in results.items() if k.startswith("s1-measured:")}, *_MEASURED_COLUMNS)


def _table(results: dict, cols: tuple, heads: tuple) -> str:
    """Rows of results as text: a column per field (`cols`, headed `heads`), '-' where a row has none."""
    w = max([len(k) for k in results] + [4])
    lines = [f"{'case':<{w}} " + " ".join(f"{h:>9}" for h in heads)]
    for key, r in results.items():
        vals = [r.get(c) for c in cols]
        lines.append(f"{key:<{w}} " + " ".join(f"{v:9.4f}" if isinstance(v, float) else f"{'-':>9}" for v in vals))
    return "\n".join(lines)


def plot(results: dict, path) -> None:  # noqa: ANN001 - Path
    """Per survey size: the right entry named (and placed), ambiguous, missed, a wrong one named, against the
    shift; fresh fixes on the corrected map accepted more than 5 cm off."""
    from arclight.studies.plots import pyplot, save_shift_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    sizes = sorted({v["poses"] for v in results.values()})
    for K, ls in zip(sizes, ("-", "--", ":", "-."), strict=False):
        rows = sorted((v for v in results.values() if v["poses"] == K and v["shift_cm"]), key=lambda v: v["shift_cm"])
        xs = [v["shift_cm"] for v in rows]
        axes[0].plot(xs, [v["right_moved"] for v in rows], ls, marker="o", label=f"{K} poses: right entry named")
        axes[0].plot(xs, [v["right_placed"] for v in rows], ls, marker="s", label=f"{K} poses: and placed")
        axes[0].plot(xs, [v["right_ambiguous"] for v in rows], ls, marker="^", label=f"{K} poses: ambiguous")
        axes[0].plot(xs, [v["wrong_moved"] for v in rows], ls, marker="x", label=f"{K} poses: a wrong entry named")
        every = sorted((v for v in results.values() if v["poses"] == K), key=lambda v: v["shift_cm"])
        axes[1].plot([max(v["shift_cm"], 0.5) for v in every], [max(v["fresh_accepted_gt_5cm"], 1e-4) for v in every],
                     ls, marker="o", label=f"{K} poses")
    title = ("Map audit: S1 surveys, one luminaire's map entry moved in a random horizontal direction; right: "
             "fresh fixes on the corrected map")
    save_shift_figure(fig, axes, ("share of surveys", "fresh fixes accepted > 5 cm off (floor 1e-4)"), title, path)


MEASURED_SIGMA_MM = 5  # the map as measured: every entry off by N(0, this) per axis (a tape)
MEASURED_SHIFTS_CM = (0, 5, 10, 30)
MEASURED_POSES = 10


def evaluate_measured(k: int, seed: int, shift_cm: float, stated: bool, plan=None) -> dict:  # noqa: ANN001 - SurveyPlan
    """Survey k (MEASURED_POSES random S1 poses, or the plan's as `planned_survey` takes them) against its map as
    measured (`integrity.measured_map`, drawn per survey) with survey k's fault on top, the map stating its
    accuracy or taken as exact; `evaluate`'s row, the fresh fixes on the corrected map (which states what the
    survey placed)."""
    from arclight.studies.integrity import measured_map

    samples = survey(seed, k, MEASURED_POSES) if plan is None else planned_survey(seed, k, plan)
    sigma = MEASURED_SIGMA_MM / 1000
    measured = measured_map(samples[0].lum_map, sigma, np.random.default_rng([seed, k, 13]))
    return _audited(k, seed, samples, shift_cm, measured.with_accuracy((sigma, sigma)) if stated else measured)


def run_measured_study(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """S1 surveys on a map measured to MEASURED_SIGMA_MM, stated or taken as exact, at every MEASURED_SHIFTS_CM:
    results keyed 's1-measured:map=5mm:stated|exact:shift=Ncm' as `run_study`'s."""
    out = {}
    for stated in (False, True):
        for sh in MEASURED_SHIFTS_CM:
            name = "stated" if stated else "exact"
            res, _ = _case(partial(evaluate_measured, seed=seed, stated=stated), sh, samples, jobs, progress,
                           f"measured map ({name}) audit {sh} cm")
            res.update(poses=MEASURED_POSES, shift_cm=sh, map_sigma_mm=MEASURED_SIGMA_MM, stated=stated)
            out[f"{MEASURED_KEY}:{name}:shift={sh}cm"] = res
    return out


MEASURED_KEY = f"s1-measured:map={MEASURED_SIGMA_MM}mm"
MEASURED_PLANNED_KEY = f"{MEASURED_KEY}:stated:plan="


def run_measured_planned_study(samples: int, seed: int, jobs: int | None, progress: bool,
                               resolve_cm: tuple = (5.0, 8.0)) -> dict:
    """`run_measured_study` for surveys taken from S1's plans for the map as stated (`s1_plan`, the surveyor's
    pose errors), the map stating its accuracy: the issue-11 path on a real map (measure, state it, plan, survey,
    audit, fix on the corrected map). Results keyed 's1-measured:map=5mm:stated:plan=Rcm:poses=K:shift=Ncm'."""
    out = {}
    for r in resolve_cm:
        t0 = time.perf_counter()
        plan = s1_plan(r, MEASURED_SIGMA_MM)
        plan_s = time.perf_counter() - t0
        out.update(_plan_cases(partial(evaluate_measured, seed=seed, stated=True, plan=plan), plan, plan_s, r,
                               MEASURED_SHIFTS_CM, samples, jobs, progress,
                               f"{MEASURED_PLANNED_KEY}{r:g}cm:poses={len(plan.poses)}:",
                               f"measured map, {r:g} cm plan, audit", map_sigma_mm=MEASURED_SIGMA_MM, stated=True))
    return out
