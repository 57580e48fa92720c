"""The V-PA paper's simulation study on S1 (Figs. 8-13) and the CRB check on fixed configurations."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from arclight.geometry.rotations import pose_error
from arclight.positioning import locate
from arclight.positioning.crb import position_rmse_bound_m
from arclight.studies.metrics import cdf, summarise
from arclight.studies.runner import run_parallel
from arclight.studies.scenes import S1Params, add_noise, s1_sample, with_orientation_prior

FIG8_ALGORITHMS = ("vpa", "vpca", "oavpa", "pnp", "vimu", "aoa", "ml")
SWEEP_ALGORITHMS = ("vpa", "pnp", "vimu", "ml")
# Figs. 12/13: (arcs seen, algorithm) series of the noise and radius sweeps.
ARC_SERIES = (("semicircle", "oavpa"), ("superior", "oavpa"), ("circle+semicircle", "vpca"), ("semicircle", "ml"),
              ("superior", "ml"))
ARC_SERIES_NAMES = tuple(f"{arcs}:{a}" for arcs, a in ARC_SERIES)
NOISE_SIGMAS_PX = (0, 0.5, 1, 2, 3, 4)
RADII_CM = (4, 6, 8, 10, 12, 14, 16, 18)
DEFAULT_S1 = S1Params()
CDF_GRID_CM = np.linspace(0, 100, 201)


@dataclass(frozen=True)
class Case:
    """One curve of a figure: scene parameters and the algorithm run on them."""

    label: str
    params: S1Params
    algorithm: str


def evaluate(index: int, seed: int, params: S1Params, algorithms: tuple[str, ...], with_crb: bool = False) -> dict:
    """Run every algorithm on S1 sample `index`; per algorithm: E_loc (m), E_pos, ms, or the failure reason."""
    s = s1_sample(seed, index, params)
    s = with_orientation_prior(s, np.random.default_rng([seed, index, 2]))
    out: dict = {"index": index}
    for alg in algorithms:
        t0 = time.perf_counter()
        fix = locate(alg, s.obs, s.lum_map)
        ms = 1e3 * (time.perf_counter() - t0)
        if fix.ok:
            out[alg] = (float(np.linalg.norm(fix.t_c_w - s.t_c_w)), pose_error(s.R_c_w, fix.R_c_w), ms, "")
        else:
            out[alg] = (None, None, ms, fix.reason)
    if with_crb:
        try:
            out["crb_m"] = position_rmse_bound_m(s.obs, s.lum_map, s.R_c_w, s.t_c_w)
        except np.linalg.LinAlgError:
            out["crb_m"] = None
    return out


def _collect(rows: list[dict], alg: str) -> dict:
    e, p, ms, fails, reasons = [], [], [], 0, {}
    for r in rows:
        el, ep, t, why = r[alg]
        ms.append(t)
        if el is None:
            fails += 1
            key = re.sub(r"\d+(\.\d+)?", "#", why)  # group reasons that differ only in numbers
            reasons[key] = reasons.get(key, 0) + 1
        else:
            e.append(el)
            p.append(ep)
    summary = summarise(e, p, ms, fails)
    if reasons:
        summary["failure_reasons"] = dict(sorted(reasons.items(), key=lambda kv: -kv[1])[:5])
    summary["cdf"] = cdf(e, len(rows), CDF_GRID_CM)
    return summary


def run_cases(cases: list[Case], samples: int, seed: int, jobs: int | None, progress: bool) -> dict:
    """Run each distinct scene once with all its algorithms; results keyed by case label."""
    by_params: dict[S1Params, list[Case]] = {}
    for c in cases:
        by_params.setdefault(c.params, []).append(c)
    results: dict = {}
    for params, cs in by_params.items():
        algs = tuple(dict.fromkeys(c.algorithm for c in cs))
        fn = partial(evaluate, seed=seed, params=params, algorithms=algs, with_crb="ml" in algs)
        t0 = time.perf_counter()
        rows = run_parallel(fn, range(samples), jobs, desc=cs[0].label.split(":")[0], progress=progress)
        wall = time.perf_counter() - t0
        crbs = [r["crb_m"] for r in rows if r.get("crb_m") is not None]
        for c in cs:
            res = _collect(rows, c.algorithm)
            res["algorithm"] = c.algorithm
            res["scene"] = params.__dict__.copy()
            res["wall_s"] = wall
            if c.algorithm == "ml" and crbs:
                res["crb_rmse_cm_median"] = float(np.median(crbs) * 100)
                res["crb_rmse_cm_mean"] = float(np.sqrt(np.mean(np.square(crbs))) * 100)
            results[c.label] = res
    return results


def fig8_cases(base: S1Params = DEFAULT_S1) -> list[Case]:
    """Fig. 8: CDF of E_loc for V-PA (and its parts), the baselines and arclight's ML."""
    return [Case(a, base, a) for a in FIG8_ALGORITHMS]


def noise_cases(sigmas: tuple[float, ...] = NOISE_SIGMAS_PX) -> list[Case]:
    """Figs. 9 and 12: mean errors against the per-image noise sigma (px)."""
    cases = []
    for s in sigmas:
        for a in SWEEP_ALGORITHMS:
            cases.append(Case(f"sigma={s}:{a}", S1Params(sigma_px=s), a))
        for arcs, a in ARC_SERIES:
            cases.append(Case(f"sigma={s}:{arcs}:{a}", S1Params(sigma_px=s, arcs=arcs), a))
    return cases


def radius_cases(radii_cm: tuple[int, ...] = RADII_CM) -> list[Case]:
    """Figs. 10 and 13: mean errors against the luminaire radius."""
    cases = []
    for r in radii_cm:
        p = S1Params(radius_m=r / 100)
        cases += [Case(f"R={r}cm:{a}", p, a) for a in SWEEP_ALGORITHMS]
        for arcs, a in ARC_SERIES:
            cases.append(Case(f"R={r}cm:{arcs}:{a}", replace(p, arcs=arcs), a))
    return cases


def arcs_cases() -> list[Case]:
    """Fig. 11: arc length: OA-V-PA with two semicircles / superior arcs, V-PCA with circle + semicircle and
    two circles, and arclight's ML on each."""
    cases = []
    for arcs, pub in (("semicircle", "oavpa"), ("superior", "oavpa"), ("circle+semicircle", "vpca"), ("full", "vpca")):
        p = S1Params(arcs=arcs)
        cases += [Case(f"{arcs}:{pub}", p, pub), Case(f"{arcs}:ml", p, "ml")]
    return cases


CRB_CONFIGS = 6


def crb_check(index: int, seed: int, realisations: int, params: S1Params = DEFAULT_S1) -> dict:
    """One fixed configuration: RMSE of ML over independent noise draws against the CRB."""
    clean = s1_sample(seed, index, replace(params, sigma_px=0.0))
    sig = params.sigma_eff_px
    errs, fails = [], 0
    noisy0 = add_noise(clean, np.random.default_rng([seed, index, 9, 0]), sig)
    bound = position_rmse_bound_m(noisy0.obs, clean.lum_map, clean.R_c_w, clean.t_c_w)
    for k in range(realisations):
        s = add_noise(clean, np.random.default_rng([seed, index, 9, k]), sig)
        fix = locate("ml", s.obs, s.lum_map)
        if fix.ok:
            errs.append(np.sum((fix.t_c_w - clean.t_c_w) ** 2))
        else:
            fails += 1
    rmse = float(np.sqrt(np.mean(errs))) if errs else float("nan")
    return {
        "index": index,
        "position_m": clean.t_c_w.tolist(),
        "luminaires": [lo.id for lo in clean.obs.luminaires],
        "rmse_cm": rmse * 100,
        "crb_cm": bound * 100,
        "ratio": rmse / bound,
        "failures": fails,
    }
