"""Integrity study: S1 with one luminaire's map entry moved by 0-100 cm in x, fixes with integrity
monitoring (`positioning.locate_checked`): detection and exclusion against the shift, false alarms on
honest scenes, accepted fixes more than 5 cm off, and accepted fixes whose error exceeds their protection
level. A dense room (1.5 m grid) gives scenes with three or more whole luminaires in view for exclusion."""

from __future__ import annotations

import time
from dataclasses import replace
from functools import partial

import numpy as np

from arclight.positioning import locate, locate_checked
from arclight.positioning.integrity import within_alert_limits
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.studies.runner import run_parallel
from arclight.studies.scenes import S1Params, s1_sample

SHIFTS_CM = (0, 2, 5, 10, 15, 20, 30, 50, 100)
DENSE_SHIFTS_CM = (0, 5, 15, 30, 100)  # exclusion scenes: an inconsistent scene's full ML search is slow
HONEST_FACTOR = 5  # honest scenes (shift 0) get this many times the samples: false alarms are rare
BAD_FIX_M = 0.05
NEES_99 = 11.345  # chi-square, 3 dof, 99 %: an honest covariance has 1 % of position errors beyond it
ALGORITHMS = ("vpa", "vpca", "oavpa", "pnp", "aoa", "ml")  # the cross-algorithm check (vimu: IMU pose)
SCENES = ("s1", "dense")
IMAGE_SHIFTS_CM = (0, 5, 15, 30, 100)  # s1-image: every shift on the same decoded poses
ALERT_LIMITS_CM = (5, 10, 25, 50, None)  # horizontal = vertical, as `locate --alert-limit H` sets them; None: none
STANFORD_EDGES_CM = np.geomspace(0.005, 5e3, 61)  # 10 bins a decade, 0.05 mm to 50 m (5 and 50 cm on edges)


def dense_map(radius_m: float = 0.15) -> LuminaireMap:
    """A 4 x 3 grid of luminaires 1.5 m apart at z = 3 m over the S1 room: three to six in view."""
    lums = {}
    for i, x in enumerate((1.5, 3.0, 4.5, 6.0)):
        for j, y in enumerate((1.5, 3.0, 4.5)):
            lid = f"D{j}{i}"
            lums[lid] = Luminaire(lid, np.array([x, y, 3.0]), radius_m)
    return LuminaireMap(lums)


def moved(lum_map: LuminaireMap, lid: str, shift_m: float) -> LuminaireMap:
    """The map with luminaire `lid` (centre and mark) moved by shift_m along x."""
    lum = lum_map[lid]
    d = np.array([shift_m, 0.0, 0.0])
    mark = None if lum.mark_m is None else lum.mark_m + d
    return LuminaireMap({**lum_map.luminaires, lid: replace(lum, centre_m=lum.centre_m + d, mark_m=mark)})


def sample(scene: str, seed: int, index: int):  # noqa: ANN201 - scenes.Sample
    """One capture of the scene: S1 (two or more whole luminaires), dense (three or more), or s1-image (the
    S1 pose rendered and decoded from images)."""
    if scene == "dense":
        return s1_sample(seed, index, S1Params(), lum_map=dense_map(), min_full=3)
    if scene == "s1-image":
        return s1_image_sample(seed, index)[0]
    return s1_sample(seed, index)


S1_IMAGE_SCHEDULE = (255, 2)  # burst, chunk of the S1-image site (SPEC §3.4 long bursts)


def s1_image_receive(seed: int, index: int, pose=None) -> tuple:  # noqa: ANN001 - scenes.Sample
    """An S1 pose rendered at 640 x 480 (the demo site's luminaires on SPEC §3.4 long bursts, as a site whose
    luminaires every camera sees small is provisioned; 3 dual-exposure pairs and 9 fringe captures) and fed to
    the image receiver, told the schedule. Returns the pose (`s1_sample`, or the one given), the site's map, the
    renderer's truth of the luminaires in view (by ID) and the receiver."""
    from arclight.camera import preset
    from arclight.capture.render import Scene
    from arclight.capture.session import CapturePlan, capture_session, receive
    from arclight.loopback import site
    from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams
    from arclight.studies.sites import map_from_settings

    pose = s1_sample(seed, index) if pose is None else pose
    cam = preset("s1")
    rng = np.random.default_rng([seed, index, 1])
    sent = [replace(s, burst=S1_IMAGE_SCHEDULE[0], chunk=S1_IMAGE_SCHEDULE[1]) for s in site()]
    lum_map = map_from_settings(sent)
    scene = Scene.of_settings(sent, lum_map, rng)
    caps = capture_session(cam, scene, pose.R_c_w, pose.t_c_w, CapturePlan(pairs=3, singles=9), rng)
    rx = receive(cam, caps, ImageReceiver(ReceiverParams(schedule=(*S1_IMAGE_SCHEDULE, sent[0].rate))))
    return pose, lum_map, {str(d["id"]): d for d in caps[0].truth if d["in_view"]}, rx


def name_tracks(rx, truth: dict, max_id_px: float = 20.0) -> tuple[int, dict[str, str]]:  # noqa: ANN001
    """The ID oracle of `s1_image_sample`: a track whose fringes carry no ID takes the true luminaire's under it
    (within max_id_px). Returns how many tracks had their ID from the fringes, and the wrong IDs they gave."""
    from_fringes = sum(tr.beacon_id is not None for tr in rx.tracks)
    wrong_ids = {}
    for tr in rx.tracks:
        if not truth:
            break
        d = min(truth.values(), key=lambda d: float(np.linalg.norm(np.array(d["G_px"]) - tr.centroid_px)))
        near = np.linalg.norm(np.array(d["G_px"]) - tr.centroid_px) < max_id_px
        if tr.beacon_id is None and near:
            tr.fringe.ids[int(d["id"])] = 1
        elif tr.beacon_id is not None and near and tr.beacon_id != int(d["id"]):
            wrong_ids[str(tr.beacon_id)] = f"the fringes gave ID {tr.beacon_id} to luminaire {d['id']}"
    return from_fringes, wrong_ids


def s1_image_sample(seed: int, index: int, max_id_px: float = 20.0, pose=None) -> tuple:  # noqa: ANN001
    """An S1 pose rendered and decoded (`s1_image_receive`): rims, G' and M' from the images, IDs from the
    fringes folded across captures (receiver.folding; S1's luminaires span 25-100 rows, one beacon needs 120).
    Where the fringes still carry no ID the track takes the ID of the true luminaire under it (within
    max_id_px): this study checks geometry against the map; `ids_from_fringes` counts the others.
    Returns the sample, per luminaire whose decoded geometry is off (`decode_faults`) why, and how many
    tracks had their ID from the fringes. `pose`: a given one (`scenes.Sample`) instead of S1's random one."""
    pose, lum_map, truth, rx = s1_image_receive(seed, index, pose)
    from_fringes, wrong_ids = name_tracks(rx, truth, max_id_px)
    obs, _ = rx.observations()
    return replace(pose, obs=obs, lum_map=lum_map), {**decode_faults(obs, truth), **wrong_ids}, from_fringes


POINT_TOL_PX = 0.5  # a decoded G', M' or centroid farther than this from the truth is a receiver fault
RIM_TOL_PX = 0.15  # likewise a rim whose mean offset from the true outline exceeds this (typical: 0.02-0.05)


def decode_faults(obs, truth: dict) -> dict[str, str]:  # noqa: ANN001 - Observations
    """Per luminaire whose decoded geometry is off against the renderer's truth, what is off."""
    from arclight.geometry.conics import fit_algebraic, sampson_distance

    out = {}
    for lo in obs.luminaires:
        d = truth.get(lo.id)
        if d is None:
            out[lo.id] = "not in view"
            continue
        pts = dict(lo.points_px)
        if lo.centroid_px is not None and not len(lo.contour_px):
            pts["centroid"] = lo.centroid_px
        for k, uv in pts.items():
            e = float(np.linalg.norm(np.asarray(uv) - np.array(d["M_px" if k == "M" else "G_px"])))
            if e > POINT_TOL_PX:
                out[lo.id] = f"{k} {e:.2f} px off"
        if len(lo.contour_px) >= 5:
            off = float(np.mean(sampson_distance(fit_algebraic(np.array(d["rim_px"])), lo.contour_px)))
            if abs(off) > RIM_TOL_PX:
                out[lo.id] = f"rim {off:+.2f} px off"
    return out


def evaluate_image(index: int, seed: int, shifts_cm: tuple) -> list[dict]:
    """One rendered S1 pose, decoded once, checked against the map with each shift (the first luminaire's
    entry moved): rows as `evaluate` gives, plus whether the decoded geometry was right."""
    from arclight.positioning.integrity import IMAGE_PARAMS

    s, faults, _ = s1_image_sample(seed, index)
    rows = []
    if len(s.obs.luminaires) < 2:
        return [{"index": index, "shift_cm": sh, "status": "not decoded", "ok": False, "excluded": [],
                 "faulty": "", "ms": 0.0, "integrity_ms": 0.0, "decode_ok": not faults} for sh in shifts_cm]
    raw = locate("ml", s.obs, s.lum_map)
    seen = {lo.id: {"points": sorted(lo.points_px), "outline_points": len(lo.contour_px)} for lo in s.obs.luminaires}
    for sh in shifts_cm:
        row = _checked_row(s, s.obs.luminaires[0].id, sh, "ml", IMAGE_PARAMS)
        row.update(index=index, shift_cm=sh, decode_ok=not faults, seen=seen,
                   raw_e_loc=float(np.linalg.norm(raw.t_c_w - s.t_c_w)) if raw.ok and not sh else None,
                   raw_nees=_nees(raw, s) if not sh else None)
        rows.append(row)
    return rows


def _checked_row(s, faulty: str, shift_cm: float, algorithm: str, params=None) -> dict:  # noqa: ANN001
    """The checked fix of sample s with `faulty`'s map entry moved by shift_cm, against the truth."""
    lum_map = moved(s.lum_map, faulty, shift_cm / 100) if shift_cm else s.lum_map
    t0 = time.perf_counter()
    fix = locate_checked(algorithm, s.obs, lum_map, params)
    ms = 1e3 * (time.perf_counter() - t0)
    integ = fix.integrity
    out = {"status": integ.status, "excluded": list(integ.excluded), "faulty": faulty, "ms": ms,
           "integrity_ms": integ.elapsed_ms, "ok": integ.ok, "statistic": integ.statistic,
           "threshold": integ.threshold, "fault_statistic": integ.fault_statistic, "suspect": integ.suspect,
           "rms_px": fix.rms_px, "reason": integ.reason}
    if fix.ok:
        e = fix.t_c_w - s.t_c_w
        out.update(e_loc=float(np.linalg.norm(e)), e_h=float(np.linalg.norm(e[:2])), e_v=float(abs(e[2])),
                   hpl=integ.hpl_m, vpl=integ.vpl_m, nees=_nees(fix, s))
    return out


def _nees(fix, s) -> float | None:  # noqa: ANN001 - Fix, scenes.Sample
    """The position error squared in the fix's own covariance (chi-square with 3 dof when it is honest)."""
    if not fix.ok or fix.covariance is None:
        return None
    e = fix.t_c_w - s.t_c_w
    return float(e @ np.linalg.solve(fix.covariance[3:, 3:], e))


def evaluate(index: int, seed: int, scene: str, shift_cm: float, algorithm: str) -> dict:
    """One sample: the first whole luminaire's map entry moved; the checked fix against the truth."""
    s = sample(scene, seed, index)
    faulty = s.obs.luminaires[0].id
    out = {"index": index, **_checked_row(s, faulty, shift_cm, algorithm)}
    if out["excluded"] and scene == "dense":
        # the same algorithm on the same observations without the faulty luminaire
        sub = replace(s.obs, luminaires=tuple(lo for lo in s.obs.luminaires if lo.id != faulty))
        ref = locate(algorithm, sub, s.lum_map)
        out["e_loc_without_faulty"] = float(np.linalg.norm(ref.t_c_w - s.t_c_w)) if ref.ok else None
    return out


def _s1_linearised(seed: int, index: int) -> tuple:
    """An S1 sample, the monitor's linearised model at its ML fix (or the reason there is none) and the
    default IntegrityParams it used: what the bound studies start from."""
    from arclight.positioning.integrity import IntegrityParams, _solver, linearise

    s = s1_sample(seed, index)
    params = IntegrityParams()
    return s, linearise(_solver("ml")(s.obs, s.lum_map), s.obs, s.lum_map, params), params


def detection_bound(index: int, seed: int, shifts_cm: tuple = (2, 5, 10), p_fa: tuple = (1e-3, 2e-3)) -> dict:
    """What any test could do against one S1 sample's first luminaire moved by each shift along x: the
    non-centrality lam = b^T M b / s^2 of the shift (M: the information about it left after the pose
    absorbed what it can), the power of the monitor's test (GLRT, rank-3 chi-square at its threshold) and
    the Neyman-Pearson bound (a test told the fault's exact size and direction, the whole p_fa on it:
    Phi(sqrt(lam) - z_pfa)), and the error of the ML fix on the moved map."""
    from scipy.stats import ncx2, norm

    from arclight.positioning.integrity import _solver, unit_fault

    s, lin, params = _s1_linearised(seed, index)
    faulty = s.obs.luminaires[0].id
    thr_args = (lin.use_f, lin.d2, params.p_fa / 2 / len(lin.names))
    uf = unit_fault(lin.J, lin.r, lin.unit == lin.names.index(faulty), lin.W, lin.s2, thr_args, params)
    out = {}
    for sh in shifts_cm:
        b = np.array([sh / 100, 0.0, 0.0])
        lam = float(b @ uf.M @ b) / lin.s2
        fix = _solver("ml")(s.obs, moved(s.lum_map, faulty, sh / 100))
        out[sh] = {"lam": lam, "p_glrt": float(ncx2.sf(uf.threshold, uf.rank, lam)),
                   "e_loc": float(np.linalg.norm(fix.t_c_w - s.t_c_w)) if fix.ok else float("nan"),
                   **{f"p_np_{p:g}": float(norm.sf(norm.isf(p) - np.sqrt(lam))) for p in p_fa}}
    return out


def run_detection_bound(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """`detection_bound` over S1 samples: per shift, the share of fixes > 5 cm off and the least share of
    accepted fixes > 5 cm off that the monitor's test, and any test at p_fa (Neyman-Pearson), would leave."""
    rows = run_parallel(partial(detection_bound, seed=seed), range(samples), jobs, desc="detection bound",
                        progress=progress)
    out = {}
    for sh in rows[0]:
        r = [x[sh] for x in rows]
        bad = np.array([x["e_loc"] > BAD_FIX_M for x in r])
        res = {"samples": samples, "sqrt_lam_median": float(np.median(np.sqrt([x["lam"] for x in r]))),
               "sqrt_lam_p10": float(np.percentile(np.sqrt([x["lam"] for x in r]), 10)),
               "fix_gt_5cm": float(bad.mean()),
               "accepted_gt_5cm_glrt": float(np.mean((1 - np.array([x["p_glrt"] for x in r])) * bad))}
        for k in r[0]:
            if k.startswith("p_np_"):
                res[f"accepted_gt_5cm_bound_{k[5:]}"] = float(np.mean((1 - np.array([x[k] for x in r])) * bad))
        out[f"shift={sh}cm"] = res
    return out


RADIUS_FACTORS = (0.8, 0.9, 0.95, 0.98, 1.02, 1.05, 1.1, 1.2)  # the map's radius of one luminaire over the truth
RADIUS_SHIFTS_CM = (5, 15, 30)  # shift faults: is a radius ever named instead?


def scaled_radius(lum_map: LuminaireMap, lid: str, factor: float) -> LuminaireMap:
    """The map with luminaire `lid`'s radius times `factor` (its centre and given mark as they are)."""
    from arclight.positioning.integrity import with_radius

    return with_radius(lum_map, lid, lum_map[lid].radius_m * factor)


def evaluate_radius(index: int, seed: int, scene: str, fault: str, size: float) -> dict:
    """One sample with the first whole luminaire's map radius times `size` (fault "radius") or its entry moved
    by `size` cm in x ("shift"): the checked ML fix, which luminaire's radius its reason names, and the radius
    the outline said."""
    s = sample(scene, seed, index)
    faulty = s.obs.luminaires[0].id
    lum_map = scaled_radius(s.lum_map, faulty, size) if fault == "radius" else moved(s.lum_map, faulty, size / 100)
    fix = locate_checked("ml", s.obs, lum_map)
    integ = fix.integrity
    out = {"index": index, "status": integ.status, "excluded": list(integ.excluded), "faulty": faulty,
           "radius_named": integ.radius_suspect,
           "reason": integ.reason, "ok": integ.ok}
    if integ.radius_suspect:
        out["radius_error_cm"] = 100 * float(integ.radius_est_m - s.lum_map[integ.radius_suspect].radius_m)
    if fix.ok:
        out["e_loc"] = float(np.linalg.norm(fix.t_c_w - s.t_c_w))
    return out


def run_radius_study(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """`evaluate_radius` over S1 and the dense room: per fault, the shares flagged (refused or excluded), with
    the faulty luminaire's radius named, with another's named, the right exclusion, accepted > 5 cm off, and
    the radius error of the named radius."""
    out = {}
    cases = [("radius", f) for f in RADIUS_FACTORS] + [("shift", c) for c in RADIUS_SHIFTS_CM]
    for scene in SCENES:
        for fault, size in cases:
            rows = run_parallel(partial(evaluate_radius, seed=seed, scene=scene, fault=fault, size=size),
                                range(samples), jobs, desc=f"{scene} {fault} {size}", progress=progress)
            n = len(rows)
            err = [abs(r["radius_error_cm"]) for r in rows
                   if "radius_error_cm" in r and r["radius_named"] == r["faulty"]]
            out[f"{scene}:{fault}={size:g}"] = {
                "samples": n,
                "flagged": sum(r["status"] in ("refused", "excluded") or bool(r["excluded"]) for r in rows) / n,
                "radius_named_right": sum(r["radius_named"] == r["faulty"] for r in rows) / n,
                "radius_named_other": sum(r["radius_named"] not in ("", r["faulty"]) for r in rows) / n,
                "excluded_right": sum(r["excluded"] == [r["faulty"]] for r in rows) / n,
                "accepted_gt_5cm": sum(r["ok"] and r.get("e_loc", 0) > BAD_FIX_M for r in rows) / n,
                "radius_error_cm_median": float(np.median(err)) if err else None,
                "radius_error_cm_max": float(np.max(err)) if err else None,
                "reasons": sorted({r["reason"][:160] for r in rows if r["reason"]})[:3],
            }
    return out


MAP_ERROR_SIGMAS_MM = (0, 2, 5, 10)  # every entry of the map off by N(0, sigma) per axis: how it was measured
MAP_ERROR_SHIFTS_CM = (0, 15)  # and one entry moved on top of that


def measured_map(lum_map: LuminaireMap, sigma_m: float, rng: np.random.Generator) -> LuminaireMap:
    """The map as measured: every entry (centre, mark, named points) off by N(0, sigma_m) on each axis."""
    from arclight.positioning.audit import _corrected

    return _corrected(lum_map, {lid: rng.normal(0, sigma_m, 3) for lid in lum_map.luminaires}) if sigma_m else lum_map


def evaluate_map_error(index: int, seed: int, scene: str, sigma_mm: float, shift_cm: float, declared: bool) -> dict:
    """One sample on its map as measured (`measured_map`, sigma_mm), the first whole luminaire's entry moved by
    shift_cm in x on top; the checked ML fix with the map error allowed for (`declared`) or not."""
    from arclight.positioning.integrity import IntegrityParams

    s = sample(scene, seed, index)
    noisy = replace(s, lum_map=measured_map(s.lum_map, sigma_mm / 1000, np.random.default_rng([seed, index, 11])))
    params = IntegrityParams(map_sigma_m=(sigma_mm / 1000, sigma_mm / 1000)) if declared else None
    return {"index": index, **_checked_row(noisy, s.obs.luminaires[0].id, shift_cm, "ml", params)}


def run_map_error_study(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """`evaluate_map_error` over S1 and the dense room, every map error with and without it declared, at each
    shift (honest scenes HONEST_FACTOR times the samples): `summarise`'s shares, keyed
    'SCENE:map=Nmm:declared|undeclared:shift=Ncm'."""
    out = {}
    for scene in SCENES:
        for sig in MAP_ERROR_SIGMAS_MM:
            for declared in (False, True) if sig else (False,):
                for sh in MAP_ERROR_SHIFTS_CM:
                    n = samples * (HONEST_FACTOR if sh == 0 else 1)
                    key = f"{scene}:map={sig}mm:{'declared' if declared else 'undeclared'}:shift={sh}cm"
                    rows = run_parallel(partial(evaluate_map_error, seed=seed, scene=scene, sigma_mm=sig, shift_cm=sh,
                                                declared=declared), range(n), jobs, desc=key, progress=progress)
                    out[key] = {**summarise(rows), "scene": scene, "map_sigma_mm": sig, "declared": declared,
                                "shift_cm": sh}
    return out


def map_error_table(results: dict) -> str:
    """The map-error study as text: flagged, accepted, accepted > 5 cm off, beyond the level, median HPL."""
    lines = [f"{'case':<42} {'n':>5} {'flagged':>8} {'accepted':>8} {'acc>5cm':>8} {'e>PL':>8} {'HPL_cm':>8}"]
    for key, r in results.items():
        hpl = r.get("hpl_median_cm")
        lines.append(f"{key:<42} {r['samples']:>5} {r['flagged_or_refused']:8.4f} {r['accepted']:8.4f} "
                     f"{r['accepted_gt_5cm']:8.4f} {r['pl_exceeded']:8.4f} {'-' if hpl is None else f'{hpl:.2f}':>8}")
    return "\n".join(lines)


ESTIMATOR_SHIFTS_CM = (0, 2, 4, 5, 6, 7, 8, 10, 12, 15)


def estimator_bound(index: int, seed: int, shifts_cm: tuple = ESTIMATOR_SHIFTS_CM, p_fa: float = 2e-3,
                    draws: int = 2000) -> dict | None:
    """Would another fix than ML meet "no accepted fix > 5 cm off in > 1 %" on one S1 sample (two luminaires)?
    Luminaire A's entry moved by +b and B's by -b give the same images (the world moved by b): one fix, errors
    e and e - b, so every translation-equivariant fix's two fault slopes sum to one. In the linearised model
    (Monte Carlo, the monitor's shift test deciding): ML, the best linear fix whose slope is 1/2 for either
    luminaire (least variance), and ML shrunk towards it as the shift test grows; and the bound on any fix and
    any test at p_fa: (1 - Neyman-Pearson power) * min_c [G(c) + G(c - b)] / 2, G the chance that ML's noise
    (the CRB) puts c more than 5 cm off. Shares averaged over the two hypotheses; None: not two luminaires."""
    from scipy.stats import norm

    from arclight.positioning.integrity import unit_fault

    s, lin, params = _s1_linearised(seed, index)
    if isinstance(lin, str) or len(lin.names) != 2:
        return None
    J, s2, W = lin.J, lin.s2, lin.W
    rows = lin.unit == lin.names.index(s.obs.luminaires[0].id)
    F = np.zeros((len(J), 3))
    F[rows] = J[rows, 3:]  # position rows of A's map shift
    K_half = half_slope_fix(J, F)
    K_ml = (W @ J.T)[3:]
    uf = unit_fault(J, lin.r, rows, W, s2, (lin.use_f, lin.d2, params.p_fa / 2 / 2), params)
    w, V = np.linalg.eigh(uf.M)
    keep = w > 1e-9 * w.max()
    P_res = np.eye(len(J)) - J @ W @ J.T
    T_map = (V[:, keep].T @ F.T @ P_res) / np.sqrt(w[keep])[:, None]  # the shift test's statistic = |T_map y|^2/s2
    crb = np.linalg.cholesky(s2 * W[3:, 3:])
    rng = np.random.default_rng([seed, index, 7])
    z = rng.standard_normal((draws, 3)) @ crb.T
    out = {"sigma_ml_cm": 100 * float(np.sqrt(s2 * np.trace(W[3:, 3:]))),
           "sigma_half_cm": 100 * float(np.sqrt(s2 * np.trace(K_half @ K_half.T))),
           "slope_ml_max": float(np.linalg.svd(K_ml @ F, compute_uv=False)[0])}  # ML's worst response to A's shift
    for sh in shifts_cm:
        b = np.array([sh / 100, 0.0, 0.0])
        y = rng.standard_normal((draws, len(J))) * np.sqrt(s2) + F @ b  # residuals of the moved map
        T = np.sum((y @ T_map.T) ** 2, axis=1) / s2
        ok = T <= uf.threshold
        e_ml, e_half = y @ K_ml.T, y @ K_half.T
        shrink = np.clip((np.sqrt(T) - 2.0) / 1.5, 0, 1)[:, None]  # ML below 2, the slope-1/2 fix above 3.5
        row = {}
        for name, e in (("ml", e_ml), ("half", e_half), ("shrunk", e_ml + shrink * (e_half - e_ml))):
            bad = (np.linalg.norm(e, axis=1) > BAD_FIX_M).astype(float) + (np.linalg.norm(e - b, axis=1) > BAD_FIX_M)
            row[f"misleading_{name}"] = float(np.mean(ok * bad) / 2)
            row[f"rms_{name}_cm"] = 100 * float(np.sqrt(np.mean(np.sum(e**2, axis=1))))
        lam = float(b @ uf.M @ b) / s2
        missed = float(norm.cdf(norm.isf(p_fa) - np.sqrt(lam)))
        row["misleading_any_bound"] = 0.5 * missed * least_pair_miss(z, b)
        out[sh] = row
    return out


def half_slope_fix(J: np.ndarray, F: np.ndarray) -> np.ndarray:
    """The least-variance linear fix (position error K y of whitened residuals y) that is unbiased (K J = [0 I])
    and moves by half of luminaire A's map shift (K F = I/2, F: A's position columns), hence also by half of
    B's: the smallest worst-case slope any translation-equivariant fix can have with two luminaires."""
    A = np.hstack([J, F])
    C = np.hstack([np.zeros((3, 3)), np.eye(3), 0.5 * np.eye(3)])
    return C @ np.linalg.solve(A.T @ A, A.T)


def least_pair_miss(z: np.ndarray, b: np.ndarray) -> float:
    """min over fixes c of P(|c + n| > 5 cm) + P(|c - b + n| > 5 cm), n the noise draws z: the least chance that
    one fix is more than 5 cm off for at least one of two truths b apart (0 shift: none off needed)."""
    from scipy.optimize import minimize

    if not np.any(b):
        return 0.0

    def pair(c: np.ndarray) -> float:
        off = [np.mean(np.linalg.norm(z + c - truth, axis=1) > BAD_FIX_M) for truth in (0.0, b)]
        return float(sum(off))

    best = min(pair(t * b) for t in np.linspace(0, 1, 21))
    simplex = 0.5 * b + 0.5 * np.linalg.norm(b) * np.vstack([np.zeros(3), np.eye(3)])
    res = minimize(pair, 0.5 * b, method="Nelder-Mead", options={"initial_simplex": simplex, "xatol": 1e-4})
    return min(best, float(res.fun))


def run_estimator_bound(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """`estimator_bound` over S1 samples with two luminaires: per shift the mean shares and rms errors."""
    rows = [r for r in run_parallel(partial(estimator_bound, seed=seed), range(samples), jobs,
                                    desc="estimator bound", progress=progress) if r is not None]
    out = {"samples": len(rows), "sigma_ml_cm_median": float(np.median([r["sigma_ml_cm"] for r in rows])),
           "sigma_half_cm_median": float(np.median([r["sigma_half_cm"] for r in rows])),
           "slope_ml_max_median": float(np.median([r["slope_ml_max"] for r in rows]))}
    for sh in ESTIMATOR_SHIFTS_CM:
        out[f"shift={sh}cm"] = {k: float(np.mean([r[sh][k] for r in rows])) for k in rows[0][sh]}
    return out


def summarise(rows: list[dict]) -> dict:
    """Shares (of all samples) and medians for one (scene, shift, algorithm)."""
    n = len(rows)
    acc = [r for r in rows if r["ok"] and "e_loc" in r]
    status = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    excl = [r for r in rows if r["excluded"]]
    right = [r for r in excl if r["excluded"] == [r["faulty"]]]
    exceed = [r for r in acc if r["e_h"] > r["hpl"] or r["e_v"] > r["vpl"]]
    out = {
        "samples": n,
        "status": status,
        "flagged_or_refused": float(sum(1 for r in rows if _flagged(r)) / n),
        "ok_unflagged": float(sum(1 for r in rows if r["status"] == "ok") / n),  # accepted, nothing excluded
        "no_fix": float(sum(1 for r in rows if r["status"] == "no fix") / n),
        # consistent but with an unbounded protection level: a pose, not accepted (integrity.ok false)
        "unavailable": float(sum(1 for r in rows if r["status"] == "unavailable") / n),
        "unavailable_unflagged": float(sum(1 for r in rows if r["status"] == "unavailable" and not r["excluded"]) / n),
        "excluded": float(len(excl) / n),
        "excluded_right": float(len(right) / n),
        "accepted": float(len(acc) / n),
        "accepted_gt_5cm": float(sum(1 for r in acc if r["e_loc"] > BAD_FIX_M) / n),
        "pl_exceeded": float(len(exceed) / max(len(acc), 1)),
        "pl_exceeded_count": len(exceed),
        "ms_per_fix_median": float(np.median([r["ms"] for r in rows])),
        "integrity_ms_median": float(np.median([r["integrity_ms"] for r in rows])),
        "integrity_ms_mean": float(np.mean([r["integrity_ms"] for r in rows])),
    }
    if acc:
        e = np.array([r["e_loc"] for r in acc]) * 100
        out.update(
            median_accepted_cm=float(np.median(e)),
            p95_accepted_cm=float(np.percentile(e, 95)),
            # unbounded levels (inf) are order statistics too: no interpolation between them; None in JSON
            hpl_median_cm=_finite(100 * np.percentile([r["hpl"] for r in acc], 50, method="higher")),
            vpl_median_cm=_finite(100 * np.percentile([r["vpl"] for r in acc], 50, method="higher")),
            hpl_p95_cm=_finite(100 * np.percentile([r["hpl"] for r in acc], 95, method="higher")),
        )
    if "decode_ok" in rows[0]:  # image scenes: were the receiver's rims and points right?
        flagged = [_flagged(r) for r in rows]
        good = [f for f, r in zip(flagged, rows, strict=True) if r["decode_ok"]]
        out.update(
            not_decoded=float(sum(1 for r in rows if r["status"] == "not decoded") / n),
            decode_fault_share=float(sum(1 for r in rows if not r["decode_ok"]) / n),
            right_decodes=len(good),
            flagged_right_decode=float(np.mean(good)) if good else float("nan"),
        )
        if rows[0]["shift_cm"] >= 15:  # a moved entry let through (the >= 15 cm target): how the tests saw it
            out["accepted_cases"] = [_case(r) for r in rows if r["ok"] and "e_loc" in r]
            out["unavailable_cases"] = [_case(r) for r in rows if r["status"] == "unavailable"]
        raw = [(f, r["raw_e_loc"]) for f, r in zip(flagged, rows, strict=True) if r.get("raw_e_loc") is not None]
        if raw:  # honest map: how far off the unchecked fixes were that the monitor flagged, and let through
            out["flagged_unchecked_within_2cm"] = float(sum(1 for f, e in raw if f and e <= 0.02) / n)
            out["unchecked_gt_5cm"] = float(sum(1 for _, e in raw if e > BAD_FIX_M) / n)
    for key, name in (("nees", "accepted"), ("raw_nees", "unchecked")):  # is the covariance honest?
        v = np.array([r[key] for r in rows if r.get(key) is not None])
        if len(v):
            out[f"nees_median_{name}"] = float(np.median(v))
            out[f"nees_gt_chi2_99pct_{name}"] = float(np.mean(v > NEES_99))
    out["alert_limits"] = alert_limit_shares(rows)
    after = [r for r in right if "e_loc" in r and r.get("e_loc_without_faulty") is not None]
    if after:
        out["median_after_exclusion_cm"] = float(np.median([r["e_loc"] for r in after]) * 100)
        out["median_without_faulty_cm"] = float(np.median([r["e_loc_without_faulty"] for r in after]) * 100)
    return out


def alert_limit_shares(rows: list[dict]) -> dict:
    """Per alert limit (`ALERT_LIMITS_CM`), of all samples: available (accepted with both protection levels
    within the limit), hazardously misleading (available and an error beyond the limit) and available and
    more than 5 cm off. A post-filter on the rows: a limit changes only which accepted fixes stay accepted
    (`integrity.with_alert_limits` is `locate_checked`'s last step), so one run gives every limit."""
    n, out = len(rows), {}
    acc = [r for r in rows if r["ok"] and "e_loc" in r]
    for al_cm in ALERT_LIMITS_CM:
        al = None if al_cm is None else al_cm / 100
        avail = [r for r in acc if within_alert_limits(r["hpl"], r["vpl"], al, al)]
        hmi = None if al is None else sum(1 for r in avail if r["e_h"] > al or r["e_v"] > al) / n
        out["none" if al_cm is None else f"{al_cm}cm"] = {
            "available": len(avail) / n,
            "hazardously_misleading": hmi,
            "accepted_gt_5cm": sum(1 for r in avail if r["e_loc"] > BAD_FIX_M) / n,
        }
    return out


def stanford_counts(rows: list[dict]) -> dict:
    """The Stanford diagram's 2-D histograms (protection level against error, horizontal and vertical) of the
    fixes with a pose and a bounded level, sparse: [PL bin, error bin, count] on STANFORD_EDGES_CM (values
    outside go to the end bins); beside it the fixes without a pose (refused, no fix) and the unbounded."""
    posed = [r for r in rows if "e_loc" in r]
    bounded = [r for r in posed if np.isfinite(r["hpl"]) and np.isfinite(r["vpl"])]
    out = {"edges_cm": [float(x) for x in STANFORD_EDGES_CM], "fixes": len(rows), "no_pose": len(rows) - len(posed),
           "unbounded": len(posed) - len(bounded)}
    edges = STANFORD_EDGES_CM
    for axis, pl, e in (("h", "hpl", "e_h"), ("v", "vpl", "e_v")):
        out[f"regions_{axis}"] = {f"{al}cm": stanford_regions([(r[pl], r[e]) for r in bounded], al / 100)
                                  for al in ALERT_LIMITS_CM if al is not None}
        x, y = (np.clip([100 * r[k] for r in bounded], edges[0], edges[-1]) for k in (pl, e))
        counts = np.histogram2d(x, y, bins=[edges, edges])[0]
        out[axis] = [[int(i), int(j), int(counts[i, j])] for i, j in zip(*np.nonzero(counts), strict=True)]
    return out


def stanford_regions(pl_e: list[tuple[float, float]], al: float) -> dict:
    """How many (protection level, error) pairs fall in each region of the Stanford diagram at alert limit al:
    hazardously misleading (error > AL >= PL), misleading (error > PL, otherwise), unavailable (PL > AL,
    error within it), normal (error <= PL <= AL)."""
    out = dict.fromkeys(("normal", "misleading", "hazardously_misleading", "unavailable"), 0)
    for pl, e in pl_e:
        key = ("hazardously_misleading" if pl <= al < e else "misleading" if e > pl
               else "unavailable" if pl > al else "normal")
        out[key] += 1
    return out


def _flagged(r: dict) -> bool:
    """Refused, or a luminaire excluded (also when what is left cannot be protected: 'unavailable')."""
    return r["status"] in ("refused", "excluded") or bool(r["excluded"])


def _case(r: dict) -> dict:
    """One accepted fix's diagnostics (S1-image, moved map): the moved luminaire, the tests, the errors."""
    keys = ("index", "status", "faulty", "excluded", "statistic", "threshold", "fault_statistic", "suspect",
            "rms_px", "decode_ok", "seen", "reason")
    out = {k: r.get(k) for k in keys}
    out.update(e_cm=100 * r["e_loc"], hpl_cm=_finite(100 * r["hpl"]), vpl_cm=_finite(100 * r["vpl"]))
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in out.items()}


def _finite(x: float) -> float | None:
    """x as a float, None when it is not finite (an unbounded protection level)."""
    return float(x) if np.isfinite(x) else None


def run_study(
    samples: int,
    seed: int,
    jobs: int | None,
    progress: bool,
    shifts_cm: tuple = SHIFTS_CM,
    algorithms: tuple = ALGORITHMS,
    image_samples: int | None = None,
) -> dict:
    """Every scene and shift with the default `ml`; the other algorithms at 0 and 30 cm with a fifth of
    the samples; rendered S1 poses (image_samples, default `samples`; 0: none). Results keyed
    'scene:shift=Ncm:algorithm'."""
    image_samples = samples if image_samples is None else image_samples
    jobs_list = []
    for scene in SCENES:
        for shift in shifts_cm if scene == "s1" else [x for x in shifts_cm if x in DENSE_SHIFTS_CM]:
            n = samples * (HONEST_FACTOR if shift == 0 else 1)
            jobs_list.append((scene, shift, "ml", n))
        for alg in algorithms:
            if alg != "ml":
                for shift in (0, 30):
                    jobs_list.append((scene, shift, alg, max(samples // 5, 1)))
    results = {}
    if image_samples:
        results.update(run_image_study(image_samples, seed, jobs, progress))
    for scene, shift, alg, n in jobs_list:
        fn = partial(evaluate, seed=seed, scene=scene, shift_cm=shift, algorithm=alg)
        t0 = time.perf_counter()
        rows = run_parallel(fn, range(n), jobs, desc=f"{scene} {shift} cm {alg}", progress=progress)
        res = summarise(rows)
        res.update(scene=scene, shift_cm=shift, algorithm=alg, wall_s=time.perf_counter() - t0)
        if alg == "ml":
            res["stanford"] = stanford_counts(rows)
        results[f"{scene}:shift={shift}cm:{alg}"] = res
    return results


def run_image_study(samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """S1 rendered and decoded (`s1_image_sample`), each pose checked with every shift in IMAGE_SHIFTS_CM
    (default `ml`, the image receiver's model error): results keyed 's1-image:shift=Ncm:ml'."""
    t0 = time.perf_counter()
    fn = partial(evaluate_image, seed=seed, shifts_cm=IMAGE_SHIFTS_CM)
    per_pose = run_parallel(fn, range(samples), jobs, desc="s1-image", progress=progress)
    wall = time.perf_counter() - t0
    out = {}
    for k, shift in enumerate(IMAGE_SHIFTS_CM):
        res = summarise([rows[k] for rows in per_pose])
        res.update(scene="s1-image", shift_cm=shift, algorithm="ml", wall_s=wall,
                   stanford=stanford_counts([rows[k] for rows in per_pose]))
        out[f"s1-image:shift={shift}cm:ml"] = res
    return out


def targets(results: dict) -> dict:
    """The issue's targets, each with the measured value and whether it is met (default `ml`; the time is
    what the monitor adds to an honest fix, as run here: `bench/integrity_bench.py` times it in one process)."""
    out: dict = {"met": {}}
    ml = {k: v for k, v in results.items() if v["algorithm"] == "ml" and v["scene"] in SCENES}
    if ml:
        out = observation_targets(ml)
    img = [v for v in results.values() if v["scene"] == "s1-image"]
    if img:
        out["s1_image"] = image_targets(img)
        out["met"].update({f"s1_image_{k}": v for k, v in out["s1_image"]["met"].items()})
    return out


def observation_targets(ml: dict) -> dict:
    """The observation-level targets over the `ml` results of S1 and the dense room."""
    honest = [v for v in ml.values() if v["shift_cm"] == 0]
    big = [v for v in ml.values() if v["shift_cm"] >= 15]
    d30 = [v for v in ml.values() if v["scene"] == "dense" and v["shift_cm"] == 30]
    out = {
        "honest_flagged_max": max(v["flagged_or_refused"] for v in honest),
        "detected_at_15cm_plus_min": min(v["flagged_or_refused"] for v in big),
        "accepted_gt_5cm_max": max(v["accepted_gt_5cm"] for v in ml.values()),
        "pl_exceeded_max": max(v["pl_exceeded"] for v in ml.values()),
        "integrity_ms_median_honest": max(v["integrity_ms_median"] for v in honest),
    }
    for scene in SCENES:
        out[f"accepted_gt_5cm_max_{scene}"] = max(v["accepted_gt_5cm"] for v in ml.values() if v["scene"] == scene)
    if d30:
        out["dense_30cm_excluded_right"] = d30[0]["excluded_right"]
        out["dense_30cm_median_after_exclusion_cm"] = d30[0].get("median_after_exclusion_cm")
        out["dense_30cm_median_without_faulty_cm"] = d30[0].get("median_without_faulty_cm")
    out.update(alert_limit_targets(ml, "5cm"))
    out["met"] = {
        "honest_flagged_le_0.2pct": out["honest_flagged_max"] <= 0.002,
        "detected_ge_99pct_at_15cm_plus": out["detected_at_15cm_plus_min"] >= 0.99,
        "accepted_gt_5cm_le_1pct": out["accepted_gt_5cm_max"] <= 0.01,
        "accepted_gt_5cm_le_1pct_with_5cm_alert_limit": out.get("accepted_gt_5cm_max_with_5cm_alert_limit", 1) <= 0.01,
        "pl_exceeded_le_0.1pct": out["pl_exceeded_max"] <= 0.001,
        "dense_30cm_right_exclusion_ge_95pct": out.get("dense_30cm_excluded_right", 0) >= 0.95,
        "integrity_le_2ms": out["integrity_ms_median_honest"] <= 2.0,
    }
    return out


def alert_limit_targets(ml: dict, limit: str) -> dict:
    """The issue's "no accepted fix more than 5 cm off in more than 1 % of fixes at any shift" restated with an
    alert limit (`limit`, a key of `alert_limit_shares`): the worst share over every scene and shift, and what
    it costs, the availability on honest scenes (per scene). Empty for results without the alert limits."""
    rows = [v for v in ml.values() if limit in v.get("alert_limits", {})]
    if not rows:
        return {}
    shares = [v["alert_limits"][limit] for v in rows]
    out = {f"accepted_gt_5cm_max_with_{limit}_alert_limit": max(a["accepted_gt_5cm"] for a in shares),
           f"hazardously_misleading_max_with_{limit}_alert_limit": max(a["hazardously_misleading"] for a in shares)}
    for v in rows:
        if v["shift_cm"] == 0:
            out[f"honest_available_{v['scene']}_with_{limit}_alert_limit"] = v["alert_limits"][limit]["available"]
            out[f"honest_available_{v['scene']}_without_alert_limit"] = v["alert_limits"]["none"]["available"]
    return out


def image_targets(rows: list[dict]) -> dict:
    """The S1-image targets: honest flagged (all poses, and those the receiver decoded right), moved >= 15 cm
    flagged or excluded, accepted fixes beyond their protection level, accepted fixes > 5 cm off."""
    honest = next(v for v in rows if v["shift_cm"] == 0)
    big = [v for v in rows if v["shift_cm"] >= 15]
    out = {
        "honest_flagged": honest["flagged_or_refused"],
        "honest_flagged_right_decodes": honest["flagged_right_decode"],
        "right_decodes": honest["right_decodes"],
        "decode_fault_share": honest["decode_fault_share"],
        "detected_at_15cm_plus_min": min(v["flagged_or_refused"] for v in big),
        # neither flagged nor accepted: consistent, the moved entry's shift invisible, no bound (unavailable)
        "unavailable_unflagged_at_15cm_plus_max": max(v.get("unavailable_unflagged", 0.0) for v in big),
        "ok_unflagged_at_15cm_plus_max": max(v.get("ok_unflagged", 0.0) for v in big),
        "pl_exceeded_max": max(v["pl_exceeded"] for v in rows),
        "accepted_gt_5cm_max": max(v["accepted_gt_5cm"] for v in rows),
        **alert_limit_targets(dict(enumerate(rows)), "5cm"),
    }
    out["met"] = {
        "honest_flagged_le_0.2pct": out["honest_flagged"] <= 0.002,
        "honest_flagged_right_decodes_le_0.2pct": out["honest_flagged_right_decodes"] <= 0.002,
        "detected_ge_99pct_at_15cm_plus": out["detected_at_15cm_plus_min"] >= 0.99,
        "pl_exceeded_le_0.1pct": out["pl_exceeded_max"] <= 0.001,
        "accepted_gt_5cm_le_1pct": out["accepted_gt_5cm_max"] <= 0.01,
    }
    with_al = out.get("accepted_gt_5cm_max_with_5cm_alert_limit")
    if with_al is not None:
        out["met"]["accepted_gt_5cm_le_1pct_with_5cm_alert_limit"] = with_al <= 0.01
    return out


def plot(results: dict, path) -> None:  # noqa: ANN001 - Path
    """Detection, exclusion and accepted-bad-fix shares against the shift; protection-level exceedance."""
    from arclight.studies.plots import pyplot, save_shift_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for scene, ls in (("s1", "-"), ("dense", "--"), ("s1-image", ":")):
        rows = sorted(
            (v for v in results.values() if v["scene"] == scene and v["algorithm"] == "ml"), key=lambda v: v["shift_cm"]
        )
        xs = [max(v["shift_cm"], 0.5) for v in rows]
        axes[0].plot(xs, [v["flagged_or_refused"] for v in rows], ls, marker="o", label=f"{scene}: flagged/refused")
        axes[0].plot(xs, [v["excluded_right"] for v in rows], ls, marker="s", label=f"{scene}: right one excluded")
        axes[0].plot(xs, [v["accepted_gt_5cm"] for v in rows], ls, marker="x", label=f"{scene}: accepted, > 5 cm off")
        axes[1].plot(xs, [max(v["pl_exceeded"], 1e-5) for v in rows], ls, marker="o", label=f"{scene}: error > PL")
        axes[1].plot(
            xs,
            [v.get("median_accepted_cm", np.nan) / 100 for v in rows],
            ls,
            marker="s",
            label=f"{scene}: median error accepted (m)",
        )
        axes[1].plot(
            xs,
            [(v.get("hpl_median_cm") or np.inf) / 100 for v in rows],  # None: unbounded
            ls,
            marker="^",
            label=f"{scene}: median HPL (m)",
        )
    save_shift_figure(fig, axes, ("share of fixes", "share of accepted fixes (floor 1e-5) / metres"),
                      "Integrity: S1 and dense room, one luminaire's map entry moved in x (ml)", path)


def alert_table(results: dict) -> str:
    """Per `ml` case with alert-limit shares: available / hazardously misleading / accepted > 5 cm, per limit."""
    rows = {k: v for k, v in results.items() if v.get("algorithm") == "ml" and "alert_limits" in v}
    if not rows:
        return "(no alert-limit results)"
    w = max(len(k) for k in rows)
    limits = list(next(iter(rows.values()))["alert_limits"])
    lines = ["alert limit H = V: available / hazardously misleading (error > AL) / accepted > 5 cm off, of all fixes",
             f"{'case':<{w}} " + " ".join(f"{al:>20}" for al in limits)]
    for k, v in rows.items():
        cells = [" /".join(f"{x:6.4f}" if x is not None else f"{'-':>6}" for x in a.values())
                 for a in v["alert_limits"].values()]
        lines.append(f"{k:<{w}} " + " ".join(f"{c:>20}" for c in cells))
    return "\n".join(lines)


def stanford_plot(results: dict, keys: list[str], path, al_cm: int = 5) -> None:  # noqa: ANN001 - Path
    """The Stanford diagram of each case in keys (horizontal and vertical: error against protection level,
    log-log 2-D histogram) with the alert limit's lines and each region's count: normal operation,
    misleading (error > PL), hazardously misleading (error > AL, PL <= AL), unavailable (PL > AL)."""
    from arclight.studies.plots import pyplot

    plt = pyplot()
    from matplotlib.colors import LogNorm
    keys = [k for k in keys if "stanford" in results.get(k, {})]
    fig, axes = plt.subplots(len(keys), 2, figsize=(10, 4.3 * len(keys)), squeeze=False)
    for row, key in zip(axes, keys, strict=True):
        st = results[key]["stanford"]
        edges = np.array(st["edges_cm"])
        mid = np.sqrt(edges[:-1] * edges[1:])
        for ax, axis, name in zip(row, ("h", "v"), ("horizontal", "vertical"), strict=True):
            grid = np.zeros((len(mid), len(mid)))
            for i, j, c in st[axis]:
                grid[j, i] += c
            if grid.any():
                mesh = ax.pcolormesh(edges, edges, np.ma.masked_equal(grid, 0), norm=LogNorm(vmin=1), cmap="viridis")
                fig.colorbar(mesh, ax=ax, label="fixes")
            ax.plot(edges[[0, -1]], edges[[0, -1]], "k-", lw=0.8)
            ax.axvline(al_cm, color="r", lw=0.8)
            ax.axhline(al_cm, color="r", lw=0.8)
            regions = st[f"regions_{axis}"][f"{al_cm:g}cm"]
            text = "\n".join(f"{k.replace('_', ' ')}: {v}" for k, v in regions.items())
            text += f"\nno pose: {st['no_pose']}, unbounded: {st['unbounded']} (of {st['fixes']})"
            ax.text(0.02, 0.98, text, transform=ax.transAxes, va="top", fontsize=7,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
            ax.set(xscale="log", yscale="log", xlim=(0.01, 1e3), ylim=(0.01, 1e3),
                   xlabel=f"{name} protection level (cm)", ylabel=f"{name} error (cm)",
                   title=f"{key}: {name}, alert limit {al_cm:g} cm")
            ax.grid(alpha=0.3)
    fig.suptitle("Stanford diagrams: S1 (observation level, ml), 10 bins a decade; region counts per fix", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(results: dict) -> str:
    """The study's summary table, one line per (scene, shift, algorithm)."""
    cols = (
        "flagged_or_refused",
        "no_fix",
        "unavailable",
        "excluded_right",
        "accepted",
        "accepted_gt_5cm",
        "pl_exceeded",
        "median_accepted_cm",
        "hpl_median_cm",
        "integrity_ms_median",
    )
    heads = ("flagged", "no_fix", "unavail", "excl_ok", "accepted", "acc>5cm", "e>PL", "med_cm", "HPL_cm", "int_ms")
    if not results:
        return "(no study results)"
    w = max(len(k) for k in results)
    lines = [f"{'case':<{w}} {'n':>6} " + " ".join(f"{h:>8}" for h in heads)]
    for k, r in results.items():
        vals = " ".join(f"{r[c]:8.4f}" if isinstance(r.get(c), float) else f"{'-':>8}" for c in cols)
        lines.append(f"{k:<{w}} {r['samples']:>6} {vals}")
    return "\n".join(lines)
