"""Integrity monitoring: every fix checked against the map it used (RAIM, as satellite navigation does it).

A luminaire whose map entry is wrong (typed wrong at commissioning, moved since) moves every fix under it
while the fit still looks plausible. The monitor re-expresses any algorithm's fix in arclight's
measurement model (`ml.Problem`: Sampson distances of the outlines, reprojection errors of named points and
centroids, whitened by the declared pixel sigma) and asks three questions:

1. Noise: each outline fitted alone with a free conic (no map) shows the noise the contours really have;
   with enough points that estimate (sigma_est) replaces the declared `pixel_sigma_px`. Beside it, a model
   error (IntegrityParams; IMAGE_PARAMS for the image receiver's rims): a whole outline's error, which does
   not average down with its points, and each named point's; every test below weighs the rows by it.
2. Consistency: the likelihood ratio between the joint fit and every luminaire fitted alone (map-free),
   an F test at the chosen false-alarm probability (a chi-square test with the declared sigma when the
   outlines are too short to estimate the noise); and, per luminaire, the generalised likelihood ratio of
   "this luminaire's map position is off by an unknown 3-D shift" (the single-fault model), Bonferroni
   split over luminaires. The fault test's shift estimate says by how much a luminaire disagrees.
3. Protection levels: the horizontal and vertical radii the position error stays within at the integrity
   risk, under no fault (the honest covariance) and under the worst undetected shift of any one luminaire
   (its detection limit at missed-detection probability p_ir / 2, mapped to position); a fix that is not
   the ML optimum (published algorithms) adds its distance from it.

`locate_checked` adds fault detection and exclusion around any algorithm, and beacon-level checks (an ID
decoded twice in one capture, a record whose centre disagrees with the map) before it.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from functools import lru_cache, partial

import numpy as np
from scipy.special import chdtri, chndtrinc, fdtri, ndtri

from arclight.geometry.conics import ConicFitError, conic_distance, fit_algebraic, is_ellipse
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, LuminaireObservation, Observations


@dataclass(frozen=True)
class IntegrityParams:
    """Risks and tolerances of the monitor (defaults in one place)."""

    p_fa: float = 1e-3  # false-alarm probability of the consistency tests on an honest scene
    p_ir: float = 1e-5  # integrity risk of the protection levels
    record_tol_m: float = 0.01  # a decoded record's centre may differ from the map by this much (mm records)
    min_noise_dof: int = 20  # outline residual degrees of freedom needed to estimate the noise from the data
    min_outline_points: int = 30  # an outline needs this many points to enter the noise estimate
    max_exclusions_tried: int = 3  # candidates refitted without, most suspect first
    # a protection level beyond this bounds nothing indoors: a shift direction the others see only through
    # rounding (the rank test keeps an eigenvalue 1e-8 of the largest) gives kilometres, not infinity;
    # such a fix is unavailable as an unbounded one is
    max_protection_level_m: float = 100.0
    # model error (px) beside the noise: the whole outline's error, which does not average down with its
    # number of points (an outline of n points weighs as if its noise were sqrt(sigma^2 + n delta^2)), and
    # each named point's; 0 for observations that follow the model (simulated rims), see IMAGE_PARAMS
    outline_model_error_px: float = 0.0
    point_model_error_px: float = 0.0
    # alert limits (m) of the operation using the fix (RAIM's HAL / VAL): a fix whose protection level
    # exceeds one is unavailable for it; None: no limit. A post-filter on the levels (`locate_checked`'s
    # last step): nothing the tests decide depends on it
    alert_limit_h_m: float | None = None
    alert_limit_v_m: float | None = None
    # the map's own accuracy (m, 1-sigma per axis: horizontal, vertical) of every entry: how well the
    # luminaires were measured in (a tape or a laser meter: a few mm). Each luminaire's rows then carry its
    # entry's error as correlated noise (`_map_whitening`), so the tests do not call a map as good as it was
    # measured wrong and the levels include it; (0, 0): the map is exact; None: each entry's own
    # (`Luminaire.sigma_m`, the map file's `sigma_mm`; exact where it states none)
    map_sigma_m: tuple[float, float] | None = None


IMAGE_PARAMS = IntegrityParams(outline_model_error_px=0.05, point_model_error_px=0.15)
"""For observations from the image receiver (`arclight locate IMAGE...`): rims pooled from rendered long
exposures have about 0.06 px of noise but a whole-outline error (mean radial offset) of 0.02-0.05 px, and
G', M' errors of 0.05-0.25 px; calibrated on rendered S1 captures (docs/positioning.md, Integrity)."""


@dataclass(frozen=True)
class Flag:
    """One luminaire observation left out before the fix, and why."""

    id: str
    reason: str


@dataclass(frozen=True)
class Integrity:
    """The integrity of one fix. status: ok | excluded (a faulty luminaire was left out) | refused (no fix)
    | unavailable (consistent, but a protection level is unbounded: nothing bounds the error, the reason
    says which luminaire's shift the others cannot see; or beyond the alert limit) | unchecked (no
    redundancy: nothing to test against) | no fix (the algorithm gave none)."""

    status: str
    reason: str = ""
    statistic: float = float("nan")  # consistency test statistic (F, or chi2/dof with the declared sigma)
    threshold: float = float("nan")
    test: str = ""  # "F" or "chi2"
    dof: tuple[int, int] = (0, 0)  # (joint-minus-alone, outline noise) degrees of freedom
    fault_statistic: float = float("nan")  # the worst luminaire's shift test over its threshold (> 1 flags)
    suspect: str = ""  # the luminaire most likely faulty
    suspect_shift_m: float = float("nan")  # its estimated map shift
    suspect_sigmas: float = float("nan")  # that shift in standard deviations (root of its test statistic)
    # an inconsistent fix that one luminaire's radius being off explains (its outline's apparent size): which,
    # the radius the outline says, the map's, in standard deviations (`radius_fault`)
    radius_suspect: str = ""
    radius_est_m: float = float("nan")
    radius_map_m: float = float("nan")
    radius_sigmas: float = float("nan")
    sigma_declared_px: float = float("nan")
    sigma_est_px: float = float("nan")  # from the outlines alone (nan: too few points)
    model_error_px: tuple[float, float] = (0.0, 0.0)  # (whole outline, named point) beside the noise
    covariance_scale: float = 1.0
    hpl_m: float = float("inf")
    vpl_m: float = float("inf")
    hpl_set_by: str = ""  # the unit whose undetected map shift sets HPL ("": the noise alone does)
    vpl_set_by: str = ""
    alert_limit_h_m: float | None = None
    alert_limit_v_m: float | None = None
    map_sigma_m: tuple[float, float] = (0.0, 0.0)  # the largest map error allowed for (`entry_sigmas`)
    excluded: tuple[str, ...] = ()
    flags: tuple[Flag, ...] = ()
    p_fa: float = IntegrityParams.p_fa
    p_ir: float = IntegrityParams.p_ir
    elapsed_ms: float = 0.0
    covariance: np.ndarray | None = field(default=None, repr=False)  # honest 6x6 at the ML optimum

    @property
    def ok(self) -> bool:
        """True when the fix passed (possibly after excluding a luminaire) with bounded protection levels."""
        return self.status in ("ok", "excluded")

    @property
    def available(self) -> bool:
        """True when both protection levels are bounded and within the alert limits (RAIM's availability:
        integrity can be assured for this operation); an accepted fix (`ok`) is also consistent."""
        return self.status != "unavailable" and within_alert_limits(
            self.hpl_m, self.vpl_m, self.alert_limit_h_m, self.alert_limit_v_m
        )

    @property
    def consistent(self) -> bool:
        """True when the observations agree with the map (whether or not the error can be bounded)."""
        return self.ok or self.status == "unavailable"

    def as_dict(self) -> dict:
        """JSON-ready dict (the `integrity` object of `arclight locate --json`)."""

        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        d: dict = {
            "status": self.status,
            "ok": self.ok,
            "test": self.test,
            "statistic": num(self.statistic),
            "threshold": num(self.threshold),
            "dof": list(self.dof),
            "fault_statistic": num(self.fault_statistic),
            "suspect": self.suspect or None,
            "suspect_shift_m": num(self.suspect_shift_m),
            "suspect_sigmas": num(self.suspect_sigmas),
            "radius_suspect": self.radius_suspect or None,
            "radius_est_m": num(self.radius_est_m),
            "radius_map_m": num(self.radius_map_m),
            "sigma_declared_px": num(self.sigma_declared_px),
            "sigma_est_px": num(self.sigma_est_px),
            "model_error_px": {"outline": self.model_error_px[0], "point": self.model_error_px[1]},
            "map_sigma_m": {"horizontal": self.map_sigma_m[0], "vertical": self.map_sigma_m[1]},
            "covariance_scale": self.covariance_scale,
            "hpl_m": num(self.hpl_m),
            "vpl_m": num(self.vpl_m),
            "hpl_set_by": self.hpl_set_by or None,
            "vpl_set_by": self.vpl_set_by or None,
            "alert_limit_h_m": self.alert_limit_h_m,
            "alert_limit_v_m": self.alert_limit_v_m,
            "available": self.available,
            "excluded_ids": list(self.excluded),
            "flags": [{"id": f.id, "reason": f.reason} for f in self.flags],
            "p_fa": self.p_fa,
            "p_ir": self.p_ir,
            "elapsed_ms": self.elapsed_ms,
        }
        if self.reason:
            d["reason"] = self.reason
        return d

    def summary_line(self) -> str:
        """One line for `arclight locate`'s text output."""
        parts = [f"integrity {self.status}"]
        if np.isfinite(self.statistic):
            parts.append(f"test {self.statistic:.2f} vs {self.threshold:.2f} ({self.test}, p_fa {self.p_fa:g})")
        if np.isfinite(self.sigma_est_px):
            parts.append(f"noise {self.sigma_est_px:.2f} px (declared {self.sigma_declared_px:.2f})")
        if any(self.model_error_px):
            outline, point = self.model_error_px
            parts.append(f"model error {outline:.2f} px an outline, {point:.2f} a point")
        if any(self.map_sigma_m):
            parts.append(f"map error {1000 * self.map_sigma_m[0]:.1f} mm H, {1000 * self.map_sigma_m[1]:.1f} mm V")
        if self.ok or self.status in ("unavailable", "unchecked"):
            pl = [
                f"{n} {100 * v:.1f} cm" if np.isfinite(v) else f"{n} unbounded"
                for n, v in (("H", self.hpl_m), ("V", self.vpl_m))
            ]
            parts.append(f"protection {' '.join(pl)} at {self.p_ir:g}")
        if self.alert_limit_h_m is not None or self.alert_limit_v_m is not None:
            parts.append(f"alert limit {_limits_text(self.alert_limit_h_m, self.alert_limit_v_m)}: "
                         + ("available" if self.available else "unavailable"))
        line = ", ".join(parts)
        extra = [self.reason] if self.reason else []
        extra += [f"{f.id}: {f.reason}" for f in self.flags]
        return line + ("; " + "; ".join(extra) if extra else "")


# --- beacon-level checks ---------------------------------------------------------------------------------


def beacon_checks(obs: Observations, lum_map: LuminaireMap, params: IntegrityParams,
                  keep_records: bool = False) -> tuple[Observations, list]:
    """Observations without the luminaires that cannot be trusted before any fit, and a Flag for each: an
    ID decoded at two places in one capture (which one is it?), a record whose centre is not the map's.
    `keep_records` (the map audit): a luminaire whose record is not its map entry stays, flagged, so that the
    survey's geometry says which of the two is right (the map entry, or the controller's provisioning)."""
    flags, keep = [], []
    ids = [lo.id for lo in obs.luminaires]
    for lo in obs.luminaires:
        where = _where(lo)
        if ids.count(lo.id) > 1:
            others = [_where(o) for o in obs.luminaires if o.id == lo.id and o is not lo]
            flags.append(Flag(lo.id, f"decoded at two places ({where} and {others[0]}): not used (two controllers "
                                     "given one ID, or captures taken from more than one camera pose)"))
            continue
        if lo.record_centre_m is not None and lo.id in lum_map:
            d = float(np.linalg.norm(lo.record_centre_m - lum_map[lo.id].centre_m))
            if d > params.record_tol_m:
                what = ("the survey says which is right" if keep_records
                        else "not used; check the map or re-provision the luminaire")
                flags.append(
                    Flag(
                        lo.id,
                        f"its record says centre {np.round(lo.record_centre_m, 3).tolist()} m, the map "
                        f"{np.round(lum_map[lo.id].centre_m, 3).tolist()} m ({100 * d:.1f} cm apart): {what}",
                    )
                )
                if not keep_records:
                    continue
        keep.append(lo)
    # one flag per duplicated ID is enough
    seen, unique = set(), []
    for f in flags:
        if (f.id, f.reason[:10]) not in seen:
            seen.add((f.id, f.reason[:10]))
            unique.append(f)
    return replace(obs, luminaires=tuple(keep)), unique


def _where(lo: LuminaireObservation) -> str:
    """Where a luminaire was seen, for messages: its centre or outline mean in px."""
    c = lo.centre_px()
    if c is None and len(lo.contour_px):
        c = lo.contour_px.mean(axis=0)
    if c is None and lo.points_px:
        c = np.mean(list(lo.points_px.values()), axis=0)
    return "?" if c is None else f"({c[0]:.0f}, {c[1]:.0f}) px"


# --- the consistency tests and protection levels ----------------------------------------------------------


def _groups(problem, obs: Observations) -> tuple[list[str], np.ndarray]:  # noqa: ANN001 - ml.Problem
    """Fault units and the unit of every residual row: luminaires; the LEDs of a lone landmark each."""
    pts = problem.point_keys
    lum_ids = set(problem.contour_ids) | {k[0] for k in pts}
    per_point = len(lum_ids) == 1 and not problem.contour_ids and len(pts) >= 5
    point_units = [f"{lid}:{name}" if per_point else lid for lid, name in pts]
    names = list(dict.fromkeys(problem.contour_ids + point_units))
    index = {k: i for i, k in enumerate(names)}
    contour_unit = np.array([index[k] for k in problem.contour_ids], dtype=int)
    point_unit = np.repeat(np.array([index[k] for k in point_units], dtype=int), 2)
    return names, np.concatenate([contour_unit[problem.idx] if len(contour_unit) else problem.idx, point_unit])


def row_luminaires(names: list[str], unit: np.ndarray) -> np.ndarray:
    """Each residual row's luminaire, from its fault unit (`_groups`: a landmark LED's unit is "ID:LED")."""
    return np.array([name.split(":")[0] for name in names])[unit]


def outline_noise(obs: Observations, ids: list[str], lum_map: LuminaireMap, params: IntegrityParams) -> dict:
    """Per outline, the sum of squared Sampson distances (px^2) to its own free conic fit and its dof.
    Outlines whose free fit is not an ellipse, or with few points, are left out: on short arcs the
    algebraic fit is far from the least-squares conic and would inflate the noise."""
    out = {}
    for lo in obs.luminaires:
        if lo.id not in ids or lum_map[lo.id].is_point or len(lo.contour_px) < params.min_outline_points:
            continue
        fit = _free_fit(lo.contour_px)
        if fit is not None:
            out[lo.id] = fit
    return out


def _free_fit(contour: np.ndarray) -> tuple[float, int] | None:
    """An outline's sum of squared Sampson distances to its own free conic and its dof (None: no ellipse).
    `ml`'s covariance scale, the monitor and its exclusion refits ask for the same outlines (the map does
    not enter), so each is fitted once: cached by the points' bytes."""
    pts = np.ascontiguousarray(contour, dtype=float)
    return _free_fit_of(pts.tobytes(), len(pts))


@lru_cache(maxsize=256)
def _free_fit_of(data: bytes, n: int) -> tuple[float, int] | None:
    """`_free_fit` of the n points in data (float64 pairs)."""
    pts = np.frombuffer(data, dtype=float).reshape(n, 2)
    try:
        conic = fit_algebraic(pts)
    except ConicFitError:
        return None
    if not is_ellipse(conic):
        return None
    d = conic_distance(conic, pts)  # the distance the joint fit uses (ml.Problem)
    return float(d @ d), len(d) - 5


def _monitored_ids(obs: Observations, lum_map: LuminaireMap) -> list[str]:
    """Every luminaire in the map with evidence the measurement model can use."""
    out = []
    for lo in obs.luminaires:
        if lo.id not in lum_map or lo.id in out:
            continue
        lum = lum_map[lo.id]
        named = set(lo.points_px) & set(lum.points())
        if (len(lo.contour_px) >= 5 and not lum.is_point) or named or lo.centroid_px is not None:
            out.append(lo.id)
    return out


def _model_weights(problem, s2: float, params: IntegrityParams) -> np.ndarray:  # noqa: ANN001 - ml.Problem
    """Per residual row, 1 / (1 + model error variance over the noise variance): an outline's rows by its
    whole-outline error (n points: n delta^2 over sigma^2, so a long outline weighs like sqrt(n) shorter
    ones, not n), named points' by their own; all ones without a model error."""
    var = s2 * problem.sigma**2  # the noise variance (px^2)
    n_pts = np.bincount(problem.idx, minlength=len(problem.contour_ids)) if len(problem.idx) else np.zeros(0)
    m_out = 1 + n_pts[problem.idx] * params.outline_model_error_px**2 / var if len(problem.idx) else np.zeros(0)
    m_pts = np.full(2 * len(problem.point_keys), 1 + params.point_model_error_px**2 / var)
    return 1 / np.concatenate([m_out, m_pts])


@dataclass(frozen=True)
class UnitFault:
    """What the single-fault test knows about one unit's map shift b (see `assess`)."""

    rank: int  # dimensions of b the other units see
    statistic: float  # T_k (chi-square-like, in the estimated noise)
    threshold: float
    shift_m: np.ndarray  # the estimated b (the part the others see)
    bias_h_m: float  # largest horizontal position bias of a shift the test misses with p_ir / 2
    bias_v_m: float
    M: np.ndarray = field(repr=False)  # information about b left after the pose absorbed what it can
    D: np.ndarray = field(repr=False)  # position response to b


def unit_fault(J, r, rows, W, s2, thr_args, params) -> UnitFault:  # noqa: ANN001 - arrays
    """The generalised likelihood ratio of one unit's map shift, and the worst undetected shift's bias."""
    Fk = J[rows, 3:]  # a shift b of this unit's map position moves its residuals by -Fk b
    B = J[rows].T @ Fk
    M = Fk.T @ Fk - B.T @ W @ B
    D = (W @ B)[3:]
    w, V = np.linalg.eigh(M)
    keep = w > 1e-9 * max(w.max(), 1e-300)
    rank = int(keep.sum())
    if rank == 0:  # a fault here is invisible and moves the fix
        return UnitFault(0, 0.0, float("inf"), np.zeros(3), float("inf"), float("inf"), M, D)
    u = V[:, keep].T @ (Fk.T @ r[rows])
    T = float(np.sum(u**2 / w[keep])) / s2
    use_f, d2, a_unit = thr_args
    thr = float(rank * fdtri(rank, d2, 1 - a_unit)) if use_f else float(chdtri(rank, a_unit))
    shift = V[:, keep] @ (u / w[keep])
    if np.any(np.abs(D @ V[:, ~keep]) > 1e-6):  # an unseen shift direction moves the fix
        return UnitFault(rank, T, thr, shift, float("inf"), float("inf"), M, D)
    lam = float(chndtrinc(thr, rank, params.p_ir / 2))  # b^T M b = s2 lambda: missed with p_ir / 2
    G = ((D @ V[:, keep]) / np.sqrt(w[keep])) * np.sqrt(s2 * lam)  # unit ball of b -> position bias
    return UnitFault(rank, T, thr, shift, float(np.sqrt(np.linalg.eigvalsh(G[:2] @ G[:2].T)[-1])),
                     float(np.linalg.norm(G[2])), M, D)


def with_radius(lum_map: LuminaireMap, lid: str, radius_m: float) -> LuminaireMap:
    """The map with luminaire `lid`'s radius set to `radius_m` (its centre and given mark as they are)."""
    return LuminaireMap({**lum_map.luminaires, lid: replace(lum_map[lid], radius_m=radius_m)})


def radius_response(lin: Linearised, obs: Observations, lum_map: LuminaireMap, unit: str,
                    rel_step: float = 1e-3) -> np.ndarray:
    """The weighted residuals' derivative with respect to one luminaire's map radius at the linearised pose (a
    step of rel_step of the radius in the map): what a wrong radius does to the fix's residuals."""
    from arclight.positioning.ml import Problem

    radius = lum_map[unit].radius_m
    d = rel_step * radius
    wider = with_radius(lum_map, unit, radius + d)
    return lin.whiten((Problem(obs, wider, lin.ids, use_points=True).residuals(lin.R_lin, lin.t_lin) - lin.r_lin) / d)


def radius_fault(lin: Linearised, obs: Observations, lum_map: LuminaireMap, unit: str,
                 rel_step: float = 1e-3) -> tuple[float, float] | None:
    """The generalised likelihood ratio (rank 1, in the estimated noise) of "this luminaire's radius in the map
    is off" and the radius its outline says; None for a unit without an outline. A wrong radius moves the
    range the outline gives, so the shift test sees it too: this one says which map field to check."""
    if unit not in lin.problem.contour_ids or unit not in lum_map:
        return None
    radius = lum_map[unit].radius_m
    f = radius_response(lin, obs, lum_map, unit, rel_step)
    f_perp = f - lin.J @ (lin.W @ (lin.J.T @ f))  # what the pose cannot absorb
    ff = float(f_perp @ f_perp)
    if ff <= 1e-12 * max(float(f @ f), 1e-300):
        return None
    g = float(f_perp @ lin.r)
    return g * g / ff / lin.s2, radius - g / ff


@dataclass(frozen=True)
class Linearised:
    """The measurement model at the fix, whitened by the noise and model error: what every test uses."""

    problem: object = field(repr=False)  # ml.Problem
    r: np.ndarray = field(repr=False)  # residuals at the weighted optimum (first order)
    J: np.ndarray = field(repr=False)
    W: np.ndarray = field(repr=False)  # (J^T J)^-1
    t_opt: np.ndarray = field(repr=False)  # the weighted optimum's position
    names: list[str]
    unit: np.ndarray = field(repr=False)
    S: float  # weighted joint cost
    S_alone: float  # weighted outline-alone cost
    ss_px: float  # outline-alone sum of squares (px^2), unweighted: the noise
    d1: int
    d2: int
    use_f: bool
    s2: float
    ids: list[str] = field(default_factory=list, repr=False)  # the luminaires the problem was built with
    R_lin: np.ndarray | None = field(default=None, repr=False)  # the pose the residuals were linearised at
    t_lin: np.ndarray | None = field(default=None, repr=False)
    r_lin: np.ndarray | None = field(default=None, repr=False)  # the residuals there, before the weights
    sqrt_w: np.ndarray | None = field(default=None, repr=False)  # each row's whitening by the model error
    map_w: tuple = field(default=(), repr=False)  # and by the map's own error (`_map_whitening`)

    def whiten(self, x: np.ndarray) -> np.ndarray:
        """Residual rows (before the weights) in the tests' metric: the model error's weights, the map error's."""
        return _whiten_map(x * self.sqrt_w, self.map_w)


def linearise(
    fix: Fix, obs: Observations, lum_map: LuminaireMap, params: IntegrityParams = IntegrityParams()
) -> Linearised | str:
    """The whitened, model-error-weighted measurement model at the ML optimum in this fix's basin, or the
    reason nothing can be checked."""
    from arclight.positioning.ml import MLParams, Problem, refine

    sig = obs.pixel_sigma_px
    ids = _monitored_ids(obs, lum_map)
    problem = Problem(obs, lum_map, ids, use_points=True)
    n = problem.n_res
    if n <= 6:
        return f"no redundancy to check: {n} measurements for 6 pose unknowns"
    R, t = np.asarray(fix.R_c_w, dtype=float), np.asarray(fix.t_c_w, dtype=float)
    if fix.algorithm != "ml" or "via" in fix.details:
        R, t, _, _ = refine(problem, R, t, MLParams(), max_iter=10)  # the ML optimum in this fix's basin
    r, J = problem.jacobian(R, t)
    names, unit = _groups(problem, obs)
    alone = outline_noise(obs, ids, lum_map, params)
    ss_px, d2 = sum(a for a, _ in alone.values()), sum(d for _, d in alone.values())
    use_f = d2 >= params.min_noise_dof
    d1 = n - 6 - (d2 if use_f else 0)
    if d1 <= 0:
        return "no redundancy between the outlines and the map to check"
    s2 = ss_px / sig**2 / d2 if use_f else 1.0  # noise variance over the declared one
    wts = _model_weights(problem, s2, params)
    rw, Jw = r * np.sqrt(wts), J * np.sqrt(wts)[:, None]
    map_w = _map_whitening(Jw, unit, names, lum_map, s2, params)
    rw, Jw = _whiten_map(rw, map_w), _whiten_map(Jw, map_w)
    try:
        W = np.linalg.inv(Jw.T @ Jw)
    except np.linalg.LinAlgError:
        return "the pose is not determined by these observations"
    dx = -W @ (Jw.T @ rw)  # Gauss-Newton step to the weighted optimum (zero without a model error)
    rw = rw + Jw @ dx
    row = {lid: wts[int(np.argmax(problem.idx == g))] for g, lid in enumerate(problem.contour_ids)}
    S_alone = sum(row[lid] * a for lid, (a, _) in alone.items()) / sig**2  # each outline's rows share a weight
    return Linearised(problem, rw, Jw, W, t + dx[3:], names, unit, float(rw @ rw), float(S_alone), ss_px,
                      int(d1), int(d2), use_f, float(s2), ids, R, t, r, np.sqrt(wts), map_w)


def _map_whitening(J: np.ndarray, unit: np.ndarray, names: list[str], lum_map: LuminaireMap, s2: float,
                   params: IntegrityParams) -> tuple:
    """Per luminaire whose entry has a map error (`IntegrityParams.map_sigma_m`), its rows and the whitening of
    the noise plus that error: an entry off by b ~ N(0, Sigma) moves its rows by F b (F: the camera position's
    columns there), so their covariance is s2 I + F Sigma F^T; with F Sigma^1/2 / sqrt(s2) = U S V^T the
    inverse square root is I + U diag(1 / sqrt(1 + S^2) - 1) U^T. Empty for an exact map."""
    lum_rows = row_luminaires(names, unit)  # a landmark's LEDs: one entry
    sigmas = entry_sigmas(lum_map, dict.fromkeys(lum_rows), params)
    out = []
    for lid, (h, v) in sigmas.items():
        if not (h > 0 or v > 0):
            continue
        sigma = np.array([h, h, v], dtype=float)
        rows = np.flatnonzero(lum_rows == lid)
        U, S, _ = np.linalg.svd(J[rows, 3:] * (sigma / np.sqrt(s2)), full_matrices=False)
        out.append((rows, U, 1 / np.sqrt(1 + S**2) - 1))
    return tuple(out)


def entry_sigmas(lum_map: LuminaireMap, ids: Iterable[str], params: IntegrityParams) -> dict[str, tuple[float, float]]:
    """Each entry's accuracy (1-sigma m, horizontal and vertical) that the monitor allows for: the parameters'
    for every entry when they state one, else the entry's own (`Luminaire.sigma_m`), else exact."""
    if params.map_sigma_m is not None:
        return {lid: tuple(params.map_sigma_m) for lid in ids}
    return {lid: lum_map[lid].sigma_m or (0.0, 0.0) for lid in ids if lid in lum_map}


def largest_sigma(sigmas: dict[str, tuple[float, float]]) -> tuple[float, float]:
    """The largest horizontal and vertical accuracy among the entries (what a fix's report states)."""
    return (max((h for h, _ in sigmas.values()), default=0.0), max((v for _, v in sigmas.values()), default=0.0))


def _whiten_map(x: np.ndarray, map_w: tuple) -> np.ndarray:
    """Residuals or Jacobian rows (x) whitened by the map error too (`_map_whitening`); x itself when none."""
    if not map_w:
        return x
    x = np.array(x, dtype=float, copy=True)
    for rows, U, c in map_w:
        proj = U.T @ x[rows]
        x[rows] += U @ (c[:, None] * proj if x.ndim == 2 else c * proj)
    return x


def assess(
    fix: Fix, obs: Observations, lum_map: LuminaireMap, params: IntegrityParams = IntegrityParams(),
    explain: bool = True,
) -> Integrity:
    """Consistency tests and protection levels of one fix (no exclusion); see the module docstring. An
    inconsistent fix is also asked whether one luminaire's radius explains it (`explain`)."""
    from arclight.positioning.ml import covariance_scale

    t0 = time.perf_counter()
    base = dict(sigma_declared_px=obs.pixel_sigma_px, p_fa=params.p_fa, p_ir=params.p_ir,
                model_error_px=(params.outline_model_error_px, params.point_model_error_px),
                map_sigma_m=largest_sigma(entry_sigmas(lum_map, [lo.id for lo in obs.luminaires], params)))
    if not fix.ok:
        return Integrity("no fix", fix.reason, **base)
    lin = linearise(fix, obs, lum_map, params)
    if isinstance(lin, str):
        return Integrity("unchecked", lin, **base)
    d1, d2, s2, use_f = lin.d1, lin.d2, lin.s2, lin.use_f
    alpha = params.p_fa / 2  # half to the joint test, half to the per-luminaire fault tests
    if use_f:
        stat, thr = max(lin.S - lin.S_alone, 0.0) / d1 / s2, float(fdtri(d1, d2, 1 - alpha))
    else:
        stat, thr = lin.S / d1, float(chdtri(d1, alpha)) / d1
    scale = max(s2, covariance_scale(lin.S, lin.problem.n_res - 6, params.p_fa))
    bias = np.asarray(fix.t_c_w, dtype=float) - lin.t_opt  # the fix's distance from the ML optimum
    thr_args = (use_f, d2, alpha / max(len(lin.names), 1))
    worst = (0.0, "", float("nan"), float("nan"))
    bias_h = bias_v = 0.0
    unseen = []  # units whose shift the others cannot see but which moves the fix: no bound
    widest = (0.0, "")  # the unit whose undetected shift moves the fix most
    widest_h, widest_v = (0.0, ""), (0.0, "")
    for k, name in enumerate(lin.names):
        uf = unit_fault(lin.J, lin.r, lin.unit == k, lin.W, s2, thr_args, params)
        if uf.rank and uf.statistic / uf.threshold > worst[0]:
            worst = (uf.statistic / uf.threshold, name, float(np.linalg.norm(uf.shift_m)), float(np.sqrt(uf.statistic)))
        bias_h, bias_v = max(bias_h, uf.bias_h_m), max(bias_v, uf.bias_v_m)
        widest = max(widest, (max(uf.bias_h_m, uf.bias_v_m), name))
        widest_h, widest_v = max(widest_h, (uf.bias_h_m, name)), max(widest_v, (uf.bias_v_m, name))
        if not (np.isfinite(uf.bias_h_m) and np.isfinite(uf.bias_v_m)):
            unseen.append(name)
    P = scale * lin.W[3:, 3:]
    sh, sv = float(np.sqrt(np.linalg.eigvalsh(P[:2, :2])[-1])), float(np.sqrt(P[2, 2]))
    k_h0, k_h1 = np.sqrt(-2 * np.log(params.p_ir)), np.sqrt(-2 * np.log(params.p_ir / 2))
    k_v0, k_v1 = float(ndtri(1 - params.p_ir / 2)), float(ndtri(1 - params.p_ir / 4))
    hpl = max(k_h0 * sh, bias_h + k_h1 * sh) + float(np.linalg.norm(bias[:2]))
    vpl = max(k_v0 * sv, bias_v + k_v1 * sv) + abs(float(bias[2]))
    ok = stat <= thr and worst[0] <= 1
    status = "ok" if ok else "refused"
    reason = ""
    size = {} if ok or not explain else _radius_explains(lin, obs, lum_map, thr_args, params, worst[3] ** 2)
    if ok and not (np.isfinite(hpl) and np.isfinite(vpl)):
        status, reason = "unavailable", _unbounded(unseen, hpl, vpl)
    elif ok and max(hpl, vpl) > params.max_protection_level_m:
        status = "unavailable"
        reason = (f"protection level H {hpl:.3g} m, V {vpl:.3g} m, beyond {params.max_protection_level_m:g} m: "
                  "consistent but not protected")
        if widest[0] > params.max_protection_level_m:
            reason += (f" (a shift of the map entry of luminaire {widest[1]} moves the fix by up to "
                       f"{widest[0]:.3g} m unseen by the others; G'/M' marks, or a third luminaire, in view bound it)")
    return Integrity(
        status,
        reason,
        statistic=stat,
        threshold=thr,
        test="F" if use_f else "chi2",
        dof=(int(d1), int(d2 if use_f else 0)),
        fault_statistic=worst[0],
        suspect=worst[1],
        suspect_shift_m=worst[2],
        suspect_sigmas=worst[3],
        **size,
        sigma_est_px=float(np.sqrt(lin.ss_px / d2)) if d2 > 0 else float("nan"),
        covariance_scale=float(scale),
        hpl_m=hpl,
        vpl_m=vpl,
        hpl_set_by=widest_h[1] if bias_h + k_h1 * sh > k_h0 * sh else "",
        vpl_set_by=widest_v[1] if bias_v + k_v1 * sv > k_v0 * sv else "",
        elapsed_ms=1e3 * (time.perf_counter() - t0),
        covariance=scale * lin.W,
        **base,
    )


# a radius (1 unknown) explains a fault when its statistic is within max(8, 5 %) of the best shift's (3 unknowns):
# on S1 and the dense room a wrong radius gives T_r within 0-8 (up to 2 % when large: the linearisation is at the
# wrong map's optimum) of T_shift, a shift T_r at least 11 below (or 20 % for large T)
RADIUS_MARGIN = (8.0, 0.05)
RADIUS_FIELDS = ("radius_suspect", "radius_est_m", "radius_map_m", "radius_sigmas")  # what `_radius_explains` sets


def _radius_explains(lin: Linearised, obs: Observations, lum_map: LuminaireMap, thr_args: tuple,
                     params: IntegrityParams, T_shift: float) -> dict:
    """The `Integrity` fields of the luminaire whose map radius being off explains an inconsistent fix, or {}:
    the luminaire with the largest radius test beyond its threshold and nearly as large as the best shift's
    (T_shift: RADIUS_MARGIN), its radius re-estimated with the pose refitted (a few Gauss-Newton steps: a 20 %
    error is far from linear), and the fix on the map with that radius consistent."""
    from arclight.positioning.ml import MLParams, Problem, refine

    use_f, d2, a_unit = thr_args
    tests = {n: rf for n in lin.names if (rf := radius_fault(lin, obs, lum_map, n)) is not None}
    if not tests:
        return {}
    name = max(tests, key=lambda n: tests[n][0])
    T_r, r_est = tests[name]
    if T_r <= (float(fdtri(1, d2, 1 - a_unit)) if use_f else float(chdtri(1, a_unit))):
        return {}
    if np.isfinite(T_shift) and T_r < T_shift - max(RADIUS_MARGIN[0], RADIUS_MARGIN[1] * T_shift):  # a shift does
        return {}
    R, t = lin.R_lin, lin.t_lin
    for _ in range(4):
        if not 0 < r_est < 100 * lum_map[name].radius_m:
            return {}
        fixed = with_radius(lum_map, name, r_est)
        R, t, _, _ = refine(Problem(obs, fixed, lin.ids, use_points=True), R, t, MLParams(), max_iter=30)
        lin_r = linearise(Fix("ml", R, t, None, tuple(lin.ids)), obs, fixed, params)
        rf = None if isinstance(lin_r, str) else radius_fault(lin_r, obs, fixed, name)
        if rf is None:
            return {}
        step, r_est = rf[1] - r_est, rf[1]
        if abs(step) < 1e-4 * r_est:
            break
    fixed = with_radius(lum_map, name, r_est)
    if not assess(Fix("ml", R, t, None, tuple(lin.ids)), obs, fixed, params, explain=False).consistent:
        return {}
    return dict(zip(RADIUS_FIELDS, (name, float(r_est), float(lum_map[name].radius_m), float(np.sqrt(T_r))),
                    strict=True))


def _radius_reason(integ: Integrity) -> str:
    """What the outline's apparent size says of the suspect luminaire's radius, for reasons."""
    return (f"its outline's apparent size says a radius of {100 * integ.radius_est_m:.1f} cm, the map "
            f"{100 * integ.radius_map_m:.1f} cm ({integ.radius_sigmas:.0f} sigma): check its radius in the map "
            "(or its position along the line of sight, which looks alike)")


def _unbounded(unseen: list[str], hpl: float, vpl: float) -> str:
    """Why a consistent fix has no protection level: whose map shift the others cannot see, what helps."""
    which = " and ".join(n for n, v in (("horizontal", hpl), ("vertical", vpl)) if not np.isfinite(v))
    if not unseen:
        return f"protection level not computable ({which}): the covariance is not finite"
    return (
        f"protection level unbounded ({which}): a shift of the map entry of luminaire {' or '.join(unseen)} would move "
        "the fix unseen by the others; consistent but not protected (G'/M' marks, or a third luminaire, in "
        "view bound it)"
    )


# --- fault detection and exclusion ------------------------------------------------------------------------


def _without(obs: Observations, unit: str) -> Observations:
    """The observations without one fault unit: a luminaire, or one LED ('LM1:r0c2') of a landmark."""
    if (
        ":" in unit
        and unit.split(":", 1)[0] in {lo.id for lo in obs.luminaires}
        and unit not in {lo.id for lo in obs.luminaires}
    ):
        lid, name = unit.split(":", 1)
        lums = tuple(
            replace(lo, points_px={k: v for k, v in lo.points_px.items() if k != name}) if lo.id == lid else lo
            for lo in obs.luminaires
        )
    else:
        lums = tuple(lo for lo in obs.luminaires if lo.id != unit)
    return replace(obs, luminaires=lums)


def _disagreement(integ: Integrity, units: list[str]) -> str:
    """The refusal reason: who disagrees, by how much, what to check."""
    if integ.radius_suspect:
        return f"luminaire {integ.radius_suspect}: {_radius_reason(integ)}"
    if len(units) == 2 and integ.fault_statistic > 1:
        return (
            f"luminaires {units[0]} and {units[1]} disagree by {_shift_text(integ.suspect_shift_m)} "
            f"({integ.suspect_sigmas:.0f} sigma): check their map entries (which one: `arclight audit` over a "
            "survey tells)"
        )
    if integ.statistic > integ.threshold or not integ.suspect:
        return (
            f"observations inconsistent with the map (test {integ.statistic:.2f} > {integ.threshold:.2f}, "
            f"{integ.test}): check the map entries of {', '.join(units)}"
        )
    return (  # the joint test passed; one luminaire's shift test did not
        f"luminaire {integ.suspect} disagrees with the others by {_shift_text(integ.suspect_shift_m)} "
        f"({integ.suspect_sigmas:.0f} sigma, its shift test {integ.fault_statistic:.2f} times its threshold): check "
        f"the map entries of {', '.join(units)}"
    )


def locate_checked(
    name: str, obs: Observations, lum_map: LuminaireMap, params: IntegrityParams = IntegrityParams()
) -> Fix:
    """Run algorithm `name` with integrity monitoring: beacon checks, the fix, its consistency tests and
    protection levels; an inconsistent fix with three or more luminaires (or LEDs of a landmark) has the
    most suspect one excluded and is refitted; otherwise it is refused with a reason naming the
    luminaires. The returned Fix carries `integrity`; a refused fix has no pose."""
    t0 = time.perf_counter()
    locate = _solver(name)
    clean, flags = beacon_checks(obs, lum_map, params)
    fix = locate(clean, lum_map)
    integ = replace(assess(fix, clean, lum_map, params), flags=tuple(flags))
    if integ.status in ("ok", "unavailable", "unchecked"):
        return _finish(fix, integ, t0, params)
    ids = _monitored_ids(clean, lum_map)
    units = _groups_of(clean, lum_map, ids) if ids else []
    if integ.status == "no fix" and len(units) < 3:
        return _finish(fix, integ, t0, params)  # nothing to exclude: the algorithm's own reason stands
    if name != "ml" and fix.ok:
        # is it the map or this algorithm's solution? ML over the same observations tells them apart
        ml_fix = _solver("ml")(clean, lum_map)
        if assess(ml_fix, clean, lum_map, params).consistent:
            reason = (
                f"the {name} solution does not fit the observations (test {integ.statistic:.2f} > "
                f"{integ.threshold:.2f}) although they fit the map elsewhere (ml finds a consistent fix): "
                f"a wrong {name} solution, not a map fault"
            )
            refused = replace(integ, status="refused", reason=reason)
            fix = Fix(name, luminaires_used=fix.luminaires_used, reason=f"integrity: {reason}")
            return _finish(fix, refused, t0, params)
    tried, passing = [], []
    if len(units) >= 3:
        # refit without each unit, the suspect first; exclude only when exactly one exclusion leaves a
        # consistent fix (two candidates that both do cannot be told apart: refuse)
        first = integ.radius_suspect or integ.suspect  # a radius that explains it names its luminaire best
        order = sorted(units, key=lambda u: u != first)
        limit = params.max_exclusions_tried if integ.suspect else len(units)  # no fix: no suspect either
        start = None
        for unit in order[:limit]:
            sub = _without(clean, unit)
            # the suspect gets the algorithm's full search; once it passes, the others (is the exclusion
            # unique?) a local refit from its pose; if it did not, each the full search
            fix_k = locate(sub, lum_map) if start is None else _refit(name, locate, sub, lum_map, start)
            integ_k = assess(fix_k, sub, lum_map, params, explain=False)
            tried.append(unit)
            if integ_k.consistent:
                passing.append((unit, fix_k, integ_k))
                start = fix_k if unit == order[0] else start
        if len(passing) == 1:
            unit, fix_k, integ_k = passing[0]
            if unit != order[0] and start is not None and name == "ml":  # a local refit: the full search
                sub = _without(clean, unit)
                fix_k = locate(sub, lum_map)
                integ_k = assess(fix_k, sub, lum_map, params, explain=False)
            if unit == integ.radius_suspect:
                reason = f"{unit} excluded: {_radius_reason(integ)}"
            elif unit == integ.suspect:
                reason = (f"{unit} excluded: it disagrees with the others by {_shift_text(integ.suspect_shift_m)} "
                          f"({integ.suspect_sigmas:.0f} sigma): check its map entry")
            else:
                reason = f"{unit} excluded: the others agree without it: check its map entry"
            status = "excluded" if integ_k.ok else integ_k.status  # unavailable: consistent, not protected
            reason += f"; {integ_k.reason}" if integ_k.reason else ""
            size = {k: getattr(integ, k) for k in RADIUS_FIELDS} if unit == integ.radius_suspect else {}
            out = replace(integ_k, status=status, excluded=(unit,), reason=reason, flags=tuple(flags), **size)
            return _finish(fix_k, out, t0, params)
    if integ.status == "no fix":
        why = (
            "; no single luminaire's exclusion gives a consistent fix"
            if not passing
            else (f"; excluding {' or '.join(u for u, _, _ in passing)} each gives a consistent fix: which is wrong?")
        )
        return _finish(replace(fix, reason=fix.reason + why), replace(integ, reason=fix.reason + why), t0, params)
    reason = _disagreement(integ, units)
    if len(passing) > 1:
        reason += f" (excluding {' or '.join(u for u, _, _ in passing)} each leaves a consistent fix: which is wrong?)"
    elif tried:
        reason += f" (excluding {' or '.join(tried)} did not help)"
    refused = replace(integ, status="refused", reason=reason)
    return _finish(
        Fix(name, luminaires_used=fix.luminaires_used, reason=f"integrity: {reason}", details=fix.details),
        refused,
        t0,
        params,
    )


def _solver(name: str):  # noqa: ANN202 - a solve function
    """The algorithm's solve function; ML with its rms limit opened, since the tests here decide (and
    need the best pose of an inconsistent scene to find the faulty luminaire)."""
    from arclight.positioning import get_algorithm

    if name == "ml":
        from arclight.positioning import ml

        return partial(ml.solve, params=ml.MLParams(max_rms_px=float("inf")))
    return get_algorithm(name)


def _refit(name: str, locate, sub: Observations, lum_map: LuminaireMap, fix: Fix) -> Fix:  # noqa: ANN001
    """A candidate exclusion's fix: ML refined locally from the full set's pose (an inconsistent set's full
    search is slow, and the pose is close once the faulty luminaire is out), other algorithms rerun."""
    if name != "ml" or not fix.ok:
        return locate(sub, lum_map)
    from arclight.positioning.ml import MLParams, Problem, refine

    ids = [i for i in _monitored_ids(sub, lum_map) if not lum_map[i].is_point]
    problem = Problem(sub, lum_map, ids, use_points=True)
    if problem.n_res <= 6:
        return locate(sub, lum_map)
    R, t, _, _ = refine(problem, fix.R_c_w, fix.t_c_w, MLParams(), max_iter=30)
    return Fix("ml", R, t, None, tuple(ids))


def _groups_of(obs: Observations, lum_map: LuminaireMap, ids: list[str]) -> list[str]:
    """The fault units of these observations (as `assess` tests them)."""
    from arclight.positioning.ml import Problem

    return _groups(Problem(obs, lum_map, ids, use_points=True), obs)[0]


def _finish(fix: Fix, integ: Integrity, t0: float, params: IntegrityParams) -> Fix:
    """The fix with its integrity (after the alert limits), the honest covariance where the algorithm gives
    one, total time."""
    integ = with_alert_limits(integ, params, fix.luminaires_used)
    integ = replace(integ, elapsed_ms=1e3 * (time.perf_counter() - t0) - (fix.elapsed_ms or 0.0))
    cov = fix.covariance
    if cov is not None and integ.covariance is not None and fix.ok:
        cov = integ.covariance
    return replace(fix, integrity=integ, covariance=cov)


# --- alert limits -----------------------------------------------------------------------------------------


def within_alert_limits(hpl_m: float, vpl_m: float, hal_m: float | None, val_m: float | None) -> bool:
    """True when both protection levels are bounded and within the alert limits (None: no limit on that
    axis). The one rule of `with_alert_limits` and of the integrity study's post-filter."""
    return bool(
        np.isfinite(hpl_m)
        and np.isfinite(vpl_m)
        and (hal_m is None or hpl_m <= hal_m)
        and (val_m is None or vpl_m <= val_m)
    )


def with_alert_limits(integ: Integrity, params: IntegrityParams, luminaires: tuple[str, ...] = ()) -> Integrity:
    """The integrity against the operation's alert limits: a fix that would be accepted (ok, excluded) or
    has nothing to check (unchecked) but whose protection level exceeds a limit becomes unavailable, with
    the levels, the limits, the unit that sets the level and what lowers it. Only the status and reason
    change: the pose, the tests and the levels are those without a limit."""
    hal, val = params.alert_limit_h_m, params.alert_limit_v_m
    integ = replace(integ, alert_limit_h_m=hal, alert_limit_v_m=val)
    if (hal is None and val is None) or integ.status not in ("ok", "excluded", "unchecked"):
        return integ
    if within_alert_limits(integ.hpl_m, integ.vpl_m, hal, val):
        return integ
    axes = (("HPL", integ.hpl_m, hal, integ.hpl_set_by), ("VPL", integ.vpl_m, val, integ.vpl_set_by))
    over = [(name, pl, al, who) for name, pl, al, who in axes if al is not None and not pl <= al]
    levels = " and ".join(f"{name} {_cm(pl)} > {_cm(al)}" if np.isfinite(pl) else f"{name} unbounded"
                          for name, pl, al, _ in over)
    causes = dict.fromkeys(f"an undetected shift of luminaire {who}'s map entry" if who else "the noise alone"
                           for *_, who in over)
    why = integ.reason if integ.status == "unchecked" else f"set by {' and '.join(causes)}"
    seen = f" (luminaires used: {', '.join(luminaires)})" if luminaires else ""
    help_ = ("another luminaire in view is needed to bound it" if not all(np.isfinite(pl) for _, pl, _, _ in over)
             else "another luminaire in view lowers the levels, or relax the limit")
    reason = f"beyond the alert limit: {levels}, {why}{seen}: {help_}"
    if integ.status == "excluded":
        reason = f"{integ.reason}; {reason}"
    return replace(integ, status="unavailable", reason=reason)


def _shift_text(x_m: float) -> str:
    """A map shift for reasons: whole cm, or mm below 1 cm (a 3 mm shift at 5 sigma is not '0 cm')."""
    return f"{100 * x_m:.0f} cm" if x_m >= 0.01 else f"{1000 * x_m:.0f} mm" if x_m >= 0.001 else f"{1000 * x_m:.1f} mm"


def _cm(x_m: float) -> str:
    """A length in cm for messages (unbounded when not finite)."""
    return f"{100 * x_m:.3g} cm" if np.isfinite(x_m) else "unbounded"


def _limits_text(hal_m: float | None, val_m: float | None) -> str:
    """The alert limits for messages: 'H 10 cm V 10 cm', 'H 10 cm V none'."""
    return " ".join(f"{n} {'none' if v is None else _cm(v)}" for n, v in (("H", hal_m), ("V", val_m)))
