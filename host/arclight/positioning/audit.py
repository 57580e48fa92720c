"""Map audit: which luminaire's map entry is wrong, and by how much, from fixes at many camera poses (a survey).

One fix with two luminaires in view cannot tell a wrong entry from the other one wrong the opposite way (the
world moved; `integrity` refuses such fixes, and a shift of a few cm goes unseen). A survey can: every pose's
residuals, with its pose eliminated, depend linearly on each map entry's offset (the luminaire moved by d looks
as the camera moved by -d to that luminaire's rows only), and poses that see different sets of luminaires tell
the offsets apart. This is bundle adjustment with the map as a prior, run as RAIM does fault detection and
exclusion: the whole survey's consistency test, then the single map entry whose offset explains most of the
residual, estimated with the other entries held, tested at a false-alarm probability shared over the hypotheses
(every entry's offset and radius); the next fault the same way with the found ones free; and a found offset is
only called when no other entry explains the survey as well (a pair only ever seen together cannot be told apart:
it is reported as such). Offsets are refined by Gauss-Newton: the map corrected, every pose refitted, the model
linearised again. Beside "entry L moved by d" (3 unknowns) each entry with an outline has "its map radius is off
by dr" (1 unknown: the wrong luminaire model), its response the residuals' derivative with respect to the map
radius, found, refined and tested the same way; the two kinds compete by their fitted gain's margin over their
own thresholds. An entry found one way is then also tested the other way with the first free (a luminaire of
another model installed elsewhere, or an entry copied from the wrong row): both found, both are reported,
corrected and checked. The tests take each pose's residuals less their mean on an honest map
(`_expected_residual`: a noisy outline point lies outside its outline on average), which a survey of many
foreshortened outlines would otherwise sum into a wrong radius.
"""

from __future__ import annotations

from collections.abc import Sequence
from copy import copy
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.stats import chi2

from arclight.positioning.integrity import (
    IntegrityParams,
    Linearised,
    _monitored_ids,
    _solver,
    assess,
    beacon_checks,
    linearise,
    radius_response,
    row_luminaires,
    with_radius,
)
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import Fix, Observations

VERDICTS = ("moved", "radius", "ambiguous", "consistent", "unchecked", "not seen")
PLACE_MAX_SIGMA_M = 0.01  # a moved entry is corrected only when the survey places it this well (each axis)
# a wrong radius is corrected only when the survey knows it this well: an error dr of radius R puts the range
# D that an outline gives off by D dr / R, 1.3-2 cm at S1's 2-3 m for 1 mm of 15 cm, as a placed entry's 1 cm
PLACE_MAX_SIGMA_RADIUS_M = 0.001
RADIUS_TRIAL = 0.5  # a radius is fitted beside the offsets when its first-order margin is this share of theirs
RADIUS = "radius:"  # a radius unit's name is this and the luminaire's id: "its map radius is off by dr" (1 unknown)
REFIT_ABOVE_M = 0.02  # a found offset larger than this: every pose gets the full ML search again


@dataclass(frozen=True)
class AuditParams:
    """Risks and iteration limits of the audit (defaults in one place)."""

    p_fa: float = 1e-3  # chance that an honest survey names any luminaire (shared over the hypotheses tested)
    max_faults: int = 3  # entries estimated at most; more faults than this leave the survey inconsistent
    hypotheses: int = 2  # the candidates fitted before one is chosen (`_add_best`)
    max_iter: int = 20  # Gauss-Newton rounds per fault set (map corrected, poses refitted)
    tol_m: float = 2e-4  # offsets are converged when no update exceeds this
    # the per-fix monitor's parameters: the model error beside the noise (IMAGE_PARAMS for the image
    # receiver's observations) and the beacon checks' record tolerance
    integrity: IntegrityParams = IntegrityParams()


@dataclass(frozen=True)
class LuminaireAudit:
    """What the survey says of one map entry. verdict: moved (its entry is off by offset_m; with radius_m set,
    its map radius too: `_found_both`), radius (its map radius is off: the survey's is radius_m), ambiguous (it
    or one of `alike` is off: the survey cannot tell which), consistent (no offset found; sigma_m says how well
    it was checked), unchecked (never seen with another luminaire), not seen."""

    id: str
    verdict: str
    poses: int = 0  # poses whose fix it took part in
    partners: tuple[str, ...] = ()  # luminaires seen with it
    offset_m: np.ndarray | None = None  # survey minus map: where the entry should move
    sigma_m: np.ndarray | None = None  # 1-sigma of each axis of the offset (the others held)
    statistic: float = float("nan")  # the offset's test statistic (chi-square) and its threshold
    threshold: float = float("nan")
    alike: tuple[str, ...] = ()  # entries whose offset explains the survey as well (ambiguous)
    placed: bool = False  # moved, and its offset is known to PLACE_MAX_SIGMA_M: the corrected map moves it
    reason: str = ""
    flags: tuple[str, ...] = ()  # the beacon checks' reasons (a record that is not the map's, ...)
    # a radius found off (verdict radius, or ambiguous from it): the survey's radius, the map's, its 1-sigma
    radius_m: float = float("nan")
    radius_map_m: float = float("nan")
    radius_sigma_m: float = float("nan")
    rim_points: tuple[str, ...] = ()  # the named points that move with the radius (M too unless the map gives it)
    # an entry found both moved and with its radius off: the radius's test (statistic and threshold are the offset's)
    radius_statistic: float = float("nan")
    radius_threshold: float = float("nan")

    def to_dict(self) -> dict:
        """JSON-ready (mm)."""
        d = {"id": self.id, "verdict": self.verdict, "poses": self.poses, "partners": list(self.partners),
             "reason": self.reason}
        if self.offset_m is not None:
            d["offset_mm"] = np.round(1000 * self.offset_m, 2).tolist()
            d["sigma_mm"] = np.round(1000 * self.sigma_m, 2).tolist()
            d["statistic"], d["threshold"] = round(self.statistic, 3), round(self.threshold, 3)
        if self.alike:
            d["alike"] = list(self.alike)
        if self.verdict in ("moved", "radius"):
            d["placed"] = self.placed
        if np.isfinite(self.radius_m):
            d.update(_radius_dict(self))
        if self.flags:
            d["flags"] = list(self.flags)
        return d


def _radius_dict(a: LuminaireAudit) -> dict:
    """The JSON fields of a radius found off (mm): `fault` says which kind an ambiguous entry's is ("moved+radius"
    for both: the offset's fields stay as they are, the radius's test beside them)."""
    both = a.offset_m is not None
    d = {"fault": "moved+radius" if both else "radius", "radius_mm": round(1000 * a.radius_m, 2),
         "radius_map_mm": round(1000 * a.radius_map_m, 2), "radius_sigma_mm": round(1000 * a.radius_sigma_m, 3),
         "rim_points_moved": list(a.rim_points)}
    if both:
        d["radius_statistic"], d["radius_threshold"] = round(a.radius_statistic, 3), round(a.radius_threshold, 3)
    else:
        d["statistic"], d["threshold"] = round(a.statistic, 3), round(a.threshold, 3)
    return d


@dataclass(frozen=True)
class Audit:
    """A survey's verdict on a map: per entry (`LuminaireAudit`), the poses used and skipped, the survey's
    consistency test after the found offsets, and the map with the moved entries corrected."""

    luminaires: dict[str, LuminaireAudit]
    poses_used: int
    skipped: tuple[tuple[int, str], ...]  # (pose index, why it was not used)
    cost: float  # the survey's whitened sum of squares after the found offsets (each pose over its noise)
    redundancy: int  # measurements less the poses' unknowns and the found offsets
    corrected_map: LuminaireMap = field(repr=False)
    iterations: int = 0
    p_fa: float = 1e-3  # each entry's test shares this over the candidates
    # the survey's normal blocks over the entries' offsets (`_System.blocks`) and its median pixel noise (px):
    # what a plan of further poses adds to (`survey_plan.plan_survey`'s prior)
    blocks: dict = field(default_factory=dict, repr=False)
    noise_px: float = 0.0
    # the corrected map with every entry that states its accuracy, and is not found off, at the survey's
    # estimate given that accuracy (`_refined`); None when the survey leaves an entry unsettled or none states one
    refined_map: LuminaireMap | None = field(default=None, repr=False)

    @property
    def consistent(self) -> bool:
        """No entry moved, with a wrong radius or ambiguous."""
        return not any(a.verdict in ("moved", "radius", "ambiguous") for a in self.luminaires.values())

    @property
    def settled(self) -> bool:
        """No entry ambiguous and every one found off placed: the corrected map holds every error the survey
        found (the map to deploy; otherwise the survey goes on: `arclight audit --plan`)."""
        return _settled(self.luminaires)

    @property
    def moved(self) -> list[str]:
        """The entries found off (the corrected map moves those it places: `LuminaireAudit.placed`)."""
        return [k for k, a in self.luminaires.items() if a.verdict == "moved"]

    @property
    def radius_off(self) -> list[str]:
        """The entries whose map radius was found off, alone or beside a move (the corrected map sets those it
        places)."""
        return [k for k, a in self.luminaires.items()
                if a.verdict == "radius" or (a.verdict == "moved" and np.isfinite(a.radius_m))]

    def to_dict(self) -> dict:
        """JSON-ready: the output of `arclight audit --json`."""
        return {"schema": "arclight.audit/1", "consistent": self.consistent, "poses_used": self.poses_used,
                "skipped": [{"pose": i, "reason": r} for i, r in self.skipped],
                "cost": round(self.cost, 3), "redundancy": self.redundancy, "p_fa": self.p_fa,
                "luminaires": [a.to_dict() for a in self.luminaires.values()]}


@dataclass
class _Pose:
    """One survey pose: its observations (beacon-checked), its current pose and linearised model."""

    index: int
    obs: Observations
    R: np.ndarray
    t: np.ndarray
    lin: Linearised | None = None
    # per radius unit, the whitened residuals' response to that luminaire's map radius (`_radius_of`: computed
    # when a system asks for it, on the map the pose was linearised on)
    rad: dict[str, np.ndarray] | None = None
    lin_map: LuminaireMap | None = None
    # the residuals an honest pose leaves on average at this linearisation (`_expected_residual`), whitened as
    # `_whitened`'s: subtracted before the survey's tests
    bias: np.ndarray | None = None


@dataclass(frozen=True)
class _System:
    """The survey's linear model at the current map: per luminaire pair the normal block sum_i A_iL^T A_iK
    and per luminaire sum_i A_iL^T e_i (A_iL: pose i's residual response to L's offset with the pose
    eliminated, e_i: its residuals, both over the pose's noise), the cost sum |e_i|^2 and its dof."""

    blocks: dict[tuple[str, str], np.ndarray]
    g: dict[str, np.ndarray]
    cost: float
    dof: int
    # per position unit whose entry states its accuracy (`Luminaire.sigma_m`): the precision Sigma^-1 (m^-2)
    # of its offset, a random effect b ~ N(0, Sigma) that the survey's cost integrates out (`_solve`)
    prior: dict[str, np.ndarray] = field(default_factory=dict)

    def gain(self, units: Sequence[str]) -> tuple[float, np.ndarray, np.ndarray, int]:
        """The cost the offsets of `units` remove (jointly estimated), the offsets (`_dim` per unit), their
        covariance and the rank of their normal matrix."""
        c1, x, inv = self._solve({}, units)
        k = sum(_dim(u) for u in units)
        return self._solve({}, [])[0] - c1, x[:k], inv[:k, :k], _pinv(self._normal(units))[1]

    def cost_with(self, fixed: dict[str, np.ndarray], free: Sequence[str]) -> float:
        """The least cost with the offsets in `fixed` set (from the current map) and those of `free` fitted:
        |e + A_c v + A_u d|^2 minimised over d, from the normal blocks alone (with stated accuracies: `_solve`)."""
        return self._solve(fixed, free)[0]

    def _solve(self, fixed: dict[str, np.ndarray], free: Sequence[str]) -> tuple[float, np.ndarray, np.ndarray]:
        """The least cost with `free` fitted and `fixed` set, and every other entry that states its accuracy
        within it: a fixed one about its set value (m), the rest about the map, each adding (b - m)^T P (b - m)
        (integrating a Gaussian random effect out leaves that minimum: the cost of a free offset b^ over its
        prior is b^T (C + Sigma)^-1 b^, chi-square under "within its accuracy"). The cost, then the minimiser
        and covariance of the variables (`free` first)."""
        exact = [u for u in fixed if u not in self.prior]
        v = np.concatenate([fixed[u] for u in exact]) if exact else np.zeros(0)
        cost = self.cost + (2 * self._g(exact) @ v + v @ self._normal(exact) @ v if exact else 0.0)
        within = [u for u in self.prior if u not in free]
        var = [*free, *within]
        if not var:
            return float(cost), np.zeros(0), np.zeros((0, 0))
        k = sum(_dim(u) for u in free)
        m = np.concatenate([fixed.get(u, np.zeros(3)) for u in within]) if within else np.zeros(0)
        P = np.zeros((len(m), len(m)))
        for i, u in enumerate(within):
            P[3 * i:3 * i + 3, 3 * i:3 * i + 3] = self.prior[u]
        b = self._g(var) + (self._cross(var, exact) @ v if exact else 0.0)
        b[k:] -= P @ m
        M = self._normal(var)
        M[k:, k:] += P
        inv, _ = _pinv(M)
        return float(cost + m @ P @ m - b @ inv @ b), -inv @ b, inv

    def _normal(self, units: Sequence[str]) -> np.ndarray:
        """The normal matrix of these units' offsets."""
        return self._cross(units, units)

    def _cross(self, rows: Sequence[str], cols: Sequence[str]) -> np.ndarray:
        """The normal blocks of rows' offsets against cols' offsets."""
        return np.block([[self.blocks.get((a, b), np.zeros((_dim(a), _dim(b)))) for b in cols] for a in rows])

    def _g(self, units: Sequence[str]) -> np.ndarray:
        """The cost's half gradient over these units' offsets."""
        return np.concatenate([self.g.get(u, np.zeros(_dim(u))) for u in units])


def _dim(unit: str) -> int:
    """A unit's unknowns: 3 for an entry's position, 1 for its radius (`RADIUS`)."""
    return 1 if unit.startswith(RADIUS) else 3


def _lum(unit: str) -> str:
    """The luminaire of a unit (a position unit is its id)."""
    return unit[len(RADIUS):] if unit.startswith(RADIUS) else unit


def _at(units: Sequence[str], k: int) -> slice:
    """Where unit k's unknowns lie in the stacked vector of `units`."""
    start = sum(_dim(u) for u in units[:k])
    return slice(start, start + _dim(units[k]))


def _pinv(N: np.ndarray) -> tuple[np.ndarray, int]:
    """Pseudo-inverse of a normal matrix and its rank (directions the survey does not see are left out)."""
    w, V = np.linalg.eigh(N)
    keep = w > 1e-9 * max(float(w.max()), 1e-300)
    return (V[:, keep] / w[keep]) @ V[:, keep].T, int(keep.sum())


def audit_map(surveys: Sequence[Observations], lum_map: LuminaireMap, params: AuditParams = AuditParams()) -> Audit:
    """Audit the map against the survey's poses (one `Observations` each): see the module docstring."""
    poses, skipped, flags = _start(surveys, lum_map, params)
    offsets: dict[str, np.ndarray] = {}
    faulty: list[str] = []
    iterations = _converge(poses, lum_map, offsets, faulty, params)
    pruned: set[str] = set()
    for _ in range(2 * params.max_faults):
        if len(faulty) >= params.max_faults:
            break
        held = {_lum(u) for u in faulty}  # a found entry's other kind is tested with it free (`_complements`)
        system = _system(poses, radius=True)
        cand = _seen(poses, exclude=[*held, *pruned])
        units_r = _radius_units(poses)
        rcand = [u for u in units_r if _lum(u) not in held and u not in pruned]
        n_tests = len(cand) + len(rcand)  # p_fa is shared over every hypothesis tested: offsets and radii
        ranked = _candidates(system, faulty, cand, params, n_tests)
        ranked_r = _candidates(system, faulty, rcand, params, n_tests)
        other = _other_kind(system, faulty, held, _complements(faulty, units_r, pruned), {**ranked, **ranked_r},
                            params, n_tests)
        if not ranked and not ranked_r and not other:
            break
        iterations += _add_best(poses, lum_map, offsets, faulty, _hypotheses(ranked, ranked_r, params) + other,
                                params, n_tests)
        gone = _prune(poses, offsets, faulty, params)
        if gone:
            pruned |= gone
            iterations += _fit(poses, lum_map, offsets, faulty, params)
    system = _system(poses, radius=_any_radius(faulty))
    verdicts = _verdicts(poses, system, lum_map, offsets, faulty, flags, params)
    verdicts = _checked_placements(verdicts, poses, _corrected(lum_map, offsets), params)
    moved = {u: offsets[u] for u in faulty if verdicts[_lum(u)].placed}
    noise = [p.obs.pixel_sigma_px * np.sqrt(p.lin.s2) for p in poses if p.lin is not None]
    blocks = {k: v for k, v in system.blocks.items() if not (k[0].startswith(RADIUS) or k[1].startswith(RADIUS))}
    corrected = _placed_accuracy(_corrected(lum_map, moved), verdicts)
    refined = _refined(system, corrected, faulty) if _settled(verdicts) and system.prior else None
    return Audit(verdicts, len(poses), tuple(skipped), system.cost_with({}, faulty),
                 system.dof - sum(_dim(u) for u in faulty), corrected,
                 iterations, params.p_fa, blocks, float(np.median(noise)) if noise else 0.0, refined)


def _placed_accuracy(lum_map: LuminaireMap, verdicts: dict[str, LuminaireAudit]) -> LuminaireMap:
    """The corrected map's placed entries state the accuracy the survey placed them to (`sigma_m`: the larger
    horizontal 1-sigma, the vertical one), so that fixes on it allow for that and the next audit tests them
    against it."""
    placed = {lid: a.sigma_m for lid, a in verdicts.items() if a.placed and a.verdict == "moved"}
    if not placed:
        return lum_map
    return LuminaireMap({**lum_map.luminaires, **{lid: replace(lum_map[lid], sigma_m=(float(max(sd[0], sd[1])),
                                                                                     float(sd[2])))
                                                   for lid, sd in placed.items()}})


def _settled(verdicts: dict[str, LuminaireAudit]) -> bool:
    """No entry ambiguous and every one found off placed: the corrected map holds every error the survey found."""
    return all(v.verdict != "ambiguous" and (v.placed or v.verdict not in ("moved", "radius"))
               for v in verdicts.values())


def _refined(system: _System, corrected: LuminaireMap, faulty: list[str]) -> LuminaireMap:
    """The corrected map with every entry that states its accuracy and is not among the found ones at its
    estimate from the survey and that accuracy together (the random effects' posterior, the found offsets free:
    `_System._solve`), stating the posterior 1-sigma (the larger horizontal one, the vertical). The survey sees the
    entries' relative positions well; their common part stays as the map stated it."""
    within = [u for u in system.prior if u not in faulty]
    _, x, cov = system._solve({}, faulty)
    k = sum(_dim(u) for u in faulty)
    out = {}
    for n, lid in enumerate(within):
        at = slice(k + 3 * n, k + 3 * n + 3)
        sd = np.sqrt(np.clip(np.diag(cov[at, at]), 0, None))
        out[lid] = replace(_shifted(corrected[lid], x[at]), sigma_m=(float(max(sd[0], sd[1])), float(sd[2])))
    return LuminaireMap({**corrected.luminaires, **out})


def _start(surveys: Sequence[Observations], lum_map: LuminaireMap, params: AuditParams) -> tuple:
    """Each pose's ML fix on the map as given (beacon checks first: a luminaire whose record is not its map
    entry stays, flagged, for the survey to place); poses without one, or with fewer than two luminaires
    (nothing to check them against), are skipped with the reason."""
    poses, skipped, flags = [], [], {}
    for k, obs in enumerate(surveys):
        clean, fl = beacon_checks(obs, lum_map, params.integrity, keep_records=True)
        for f in fl:
            flags.setdefault(f.id, []).append(f"pose {k}: {f.reason}")
        ids = _monitored_ids(clean, lum_map)
        if len(ids) < 2:
            seen = ", ".join(ids) or "no luminaire of the map"
            skipped.append((k, f"{seen} in view: nothing to check against"))
            for lid in ids:
                flags.setdefault(lid, [])
            continue
        fix = _solver("ml")(clean, lum_map)
        if not fix.ok:
            skipped.append((k, f"no fix: {fix.reason}"))
            continue
        poses.append(_Pose(k, clean, np.asarray(fix.R_c_w, float), np.asarray(fix.t_c_w, float)))
    return poses, skipped, {k: tuple(v) for k, v in flags.items()}


def _corrected(lum_map: LuminaireMap, offsets: dict[str, np.ndarray]) -> LuminaireMap:
    """The map with each entry in `offsets` moved by its offset (centre, mark and named points), or its radius
    changed by it (a `RADIUS` unit: `integrity.with_radius`, the rim points with it)."""
    if not offsets:
        return lum_map
    for unit, d in offsets.items():
        if unit.startswith(RADIUS):
            lum_map = with_radius(lum_map, _lum(unit), lum_map[_lum(unit)].radius_m + float(d[0]))
    shifts = {lid: d for lid, d in offsets.items() if not lid.startswith(RADIUS)}
    return LuminaireMap({**lum_map.luminaires, **{lid: _shifted(lum_map[lid], d) for lid, d in shifts.items()}})


def _shifted(lum: Luminaire, d: np.ndarray) -> Luminaire:
    """One entry moved by d (m)."""
    mark = None if lum.mark_m is None else lum.mark_m + d
    return replace(lum, centre_m=lum.centre_m + d, mark_m=mark,
                   extra_points_m={k: v + d for k, v in lum.extra_points_m.items()})


def _linearise_all(poses: list[_Pose], lum_map: LuminaireMap, params: AuditParams) -> None:
    """Every pose's model at the ML optimum near its current pose on this map (the pose moves there). The map
    is taken as exact here, whatever accuracy its entries state: the survey measures them."""
    exact = replace(params.integrity, map_sigma_m=(0.0, 0.0))
    for p in poses:
        lin = linearise(Fix("survey", p.R, p.t), p.obs, lum_map, exact)
        p.lin = lin if isinstance(lin, Linearised) else None
        p.rad, p.lin_map = None, lum_map
        p.bias = None if p.lin is None else _expected_residual(p.lin)
        if p.lin is not None:
            p.R, p.t = p.lin.R_lin, p.lin.t_lin


def _radius_of(p: _Pose) -> dict[str, np.ndarray]:
    """A pose's radius responses (`_radius_responses`), computed once per linearisation: only the candidates'
    ranking and a survey with a radius found need them (a residual vector per outline)."""
    if p.rad is None:
        p.rad = {} if p.lin is None else _radius_responses(p.lin, p.obs, p.lin_map)
    return p.rad


def _any_radius(units: Sequence[str]) -> bool:
    """Whether a radius unit is among these (its system needs the radius responses)."""
    return any(u.startswith(RADIUS) for u in units)


def _radius_responses(lin: Linearised, obs: Observations, lum_map: LuminaireMap) -> dict[str, np.ndarray]:
    """Per luminaire with an outline in a linearised pose, its whitened residuals' response to its map radius
    (`integrity.radius_response`, as `integrity.radius_fault` takes it) with the pose eliminated as `responses`
    does, over the pose's noise: one column per radius unit."""
    out = {}
    for lid in lin.problem.contour_ids:
        if lid in lum_map and not lum_map[lid].is_point:
            f = radius_response(lin, obs, lum_map, lid)
            out[RADIUS + lid] = (_eliminated(lin.J, lin.W, f) / np.sqrt(lin.s2))[:, None]
    return out


def _snapshot(poses: list[_Pose]) -> list[tuple]:
    """Every pose's state (pose and linearisation), to go back to after a trial fit."""
    return [(p.R, p.t, p.lin, p.rad, p.lin_map, p.bias) for p in poses]


def _restore(poses: list[_Pose], snapshot: list[tuple]) -> None:
    """Every pose back to a `_snapshot`."""
    for p, (R, t, lin, rad, lin_map, bias) in zip(poses, snapshot, strict=True):
        p.R, p.t, p.lin, p.rad, p.lin_map, p.bias = R, t, lin, rad, lin_map, bias


def _cost(poses: list[_Pose]) -> float:
    """The survey's cost, `_System.cost` without the normal blocks."""
    cost = 0.0
    for p in poses:
        if p.lin is not None:
            e = _debiased(p)
            cost += float(e @ e)
    return cost


def _whitened(lin: Linearised) -> np.ndarray:
    """A pose's residuals over its own noise estimate."""
    return lin.r * (1.0 / np.sqrt(lin.s2))


def _debiased(p: _Pose) -> np.ndarray:
    """A linearised pose's residuals over its noise (`_whitened`) less what an honest pose leaves on average
    (`_expected_residual`): what the survey's tests take as zero-mean noise."""
    e = _whitened(p.lin)
    return e if p.bias is None else e - p.bias


CURVATURE_STEP_PX = 0.05  # the image step of `_expected_residual`'s second differences (px)


def _expected_residual(lin: Linearised) -> np.ndarray:
    """The residuals an honest pose leaves on average, whitened as `_whitened`'s: a point's distance to its
    outline's conic d(x + n), noise n of variance v = s2 sigma^2, is on average v / 2 times the Laplacian of d (the
    outline's curvature: a noisy point lies outside a convex outline on average, so the fitted outline is too
    large), less what the pose absorbs. Summed over a survey's outlines it reads as a wrong radius
    (measured on S1's 3 cm plan: `docs/positioning.md`, the audit's honest surveys). Named points: none."""
    mean = noise_mean(lin.problem, lin.R_lin, lin.t_lin, lin.s2 * lin.problem.sigma**2)
    return _eliminated(lin.J, lin.W, lin.whiten(mean)[:, None])[:, 0] / np.sqrt(lin.s2)


def noise_mean(problem, R: np.ndarray, t: np.ndarray, var_px2: float) -> np.ndarray:  # noqa: ANN001 - ml.Problem
    """The mean of each residual row (the problem's units: over sigma) at pose (R, t) when every contour point
    has isotropic noise of variance var_px2: var / 2 times the Laplacian of its distance to the conic (second
    differences, CURVATURE_STEP_PX); a named point's residual is linear in its noise: 0."""
    h, n = CURVATURE_STEP_PX, len(problem.x)
    r0 = problem.residuals(R, t)
    lap = np.zeros_like(r0)
    for dx, dy in ((h, 0.0), (-h, 0.0), (0.0, h), (0.0, -h)):
        shifted = copy(problem)
        shifted.x, shifted.y = problem.x + dx, problem.y + dy
        lap[:n] += shifted.residuals(R, t)[:n] - r0[:n]
    return 0.5 * var_px2 * lap / h**2


def _add_best(poses: list[_Pose], lum_map: LuminaireMap, offsets: dict, faulty: list[str], ranked: list[str],
              params: AuditParams, n_candidates: int) -> int:
    """Each of the top-ranked candidates added and fitted (`_fit`) in turn from the same state; the one whose
    fitted gain has the largest margin over its own threshold is kept (`_margin`: of two positions, the one
    whose fitted survey costs least). The first-order ranking is made on a map that may be a metre off, where
    an entry and its neighbour in a pair rank alike, and the wrong one fits to a mirror solution. The rounds."""
    start_offsets, start = {k: v.copy() for k, v in offsets.items()}, _snapshot(poses)
    start_cost = _cost(poses)
    best, rounds = None, 0
    for lid in ranked:
        offsets.clear()
        offsets.update({k: v.copy() for k, v in start_offsets.items()}, **{lid: np.zeros(_dim(lid))})
        _restore(poses, start)
        rounds += _fit(poses, lum_map, offsets, [*faulty, lid], params)
        margin = _margin(start_cost - _cost(poses), lid, n_candidates, params)
        if best is None or margin > best[0]:
            best = (margin, lid, {k: v.copy() for k, v in offsets.items()}, _snapshot(poses))
    _, lid, kept, states = best
    offsets.clear()
    offsets.update(kept)
    _restore(poses, states)
    faulty.append(lid)
    return rounds


def _fit(poses: list[_Pose], lum_map: LuminaireMap, offsets: dict, faulty: list[str], params: AuditParams) -> int:
    """The found entries' offsets: Gauss-Newton, every pose searched again once an offset exceeds REFIT_ABOVE_M (a
    pose may lie in another basin on the corrected map) and Gauss-Newton again, then `_escape`. The rounds."""
    rounds = _converge(poses, lum_map, offsets, faulty, params)
    if faulty and max(np.linalg.norm(offsets[lid]) for lid in faulty) > REFIT_ABOVE_M:
        _refit_all(poses, _corrected(lum_map, offsets), exclude=[_lum(u) for u in faulty])
        rounds += _converge(poses, lum_map, offsets, faulty, params)
    return rounds + _escape(poses, lum_map, offsets, faulty, params)


def _prune(poses: list[_Pose], offsets: dict, faulty: list[str], params: AuditParams) -> set[str]:
    """Found entries that the survey no longer needs (putting one back, the others free, costs less than its
    threshold: found while another was still held in a local minimum) are dropped; which."""
    system = _system(poses, radius=_any_radius(faulty))
    best = system.cost_with({}, faulty)
    n = len(_seen(poses)) + len(_radius_units(poses))  # the hypotheses the candidates were tested among
    gone = {lid for lid in faulty if system.cost_with({lid: -offsets[lid]}, [f for f in faulty if f != lid]) - best
            < _candidate_threshold(_dim(lid), n, params)}
    for lid in gone:
        faulty.remove(lid)
        offsets.pop(lid)
    return gone


def _inconsistent(poses: list[_Pose], faulty: list[str], lum_map: LuminaireMap, params: AuditParams) -> set[int]:
    """The poses that see a found entry and fail the per-fix consistency test on this (corrected) map."""
    return {p.index for p in poses if p.lin is not None and {_lum(u) for u in faulty} & set(_responses_ids(p.lin))
            and not assess(Fix("survey", p.R, p.t), p.obs, lum_map, params.integrity, explain=False).consistent}


def _escape(poses: list[_Pose], lum_map: LuminaireMap, offsets: dict, faulty: list[str], params: AuditParams) -> int:
    """Out of a local minimum that poses stuck in a compromise fit hold the offsets in (a pose that sees three
    or more luminaires, fitted with one entry a metre off, can keep a compromise basin as the entry comes
    back): the offsets re-estimated without the poses that fail their per-fix test, then with every pose again
    from their full search; kept when the survey's cost falls. The rounds taken."""
    bad = _inconsistent(poses, faulty, _corrected(lum_map, offsets), params)
    if not bad:
        return 0
    saved, saved_cost = _snapshot(poses), _cost(poses)
    trial = {k: v.copy() for k, v in offsets.items()}
    rounds = _converge([p for p in poses if p.index not in bad], lum_map, trial, faulty, params)
    _refit_all(poses, _corrected(lum_map, trial))
    rounds += _converge(poses, lum_map, trial, faulty, params)
    if _cost(poses) < saved_cost:
        offsets.update(trial)
    else:
        _restore(poses, saved)
    return rounds


def _refit_all(poses: list[_Pose], lum_map: LuminaireMap, exclude: Sequence[str] = ()) -> None:
    """Every pose's full ML search on this map (a large offset found: a pose may lie in another basin), without
    the entries in `exclude` where two or more others remain: the found entries' offsets are still only
    partly right, and a pose fitted to them can settle in a compromise basin that holds the offsets there."""
    for p in poses:
        obs = p.obs
        kept = tuple(lo for lo in obs.luminaires if lo.id not in exclude)
        if exclude and len(_monitored_ids(replace(obs, luminaires=kept), lum_map)) >= 2:
            obs = replace(obs, luminaires=kept)
        fix = _solver("ml")(obs, lum_map)
        if fix.ok:
            p.R, p.t = np.asarray(fix.R_c_w, float), np.asarray(fix.t_c_w, float)


def _converge(poses: list[_Pose], lum_map: LuminaireMap, offsets: dict, faulty: list[str],
              params: AuditParams) -> int:
    """Gauss-Newton on the offsets of the faulty entries, every pose refitted on the corrected map each round
    (the poses' unknowns eliminated: bundle adjustment's reduced system). The rounds taken; every pose is left
    linearised at the offsets."""
    _linearise_all(poses, _corrected(lum_map, offsets), params)
    for it in range(params.max_iter if faulty else 0):
        _, step, _, _ = _system(poses, radius=_any_radius(faulty)).gain(faulty)
        for k, lid in enumerate(faulty):
            offsets[lid] = offsets[lid] + step[_at(faulty, k)]
        _linearise_all(poses, _corrected(lum_map, offsets), params)
        if np.max(np.abs(step)) < params.tol_m:
            return it + 2
    return params.max_iter + 1 if faulty else 1


def _system(poses: list[_Pose], radius: bool = False) -> _System:
    """The survey's linear model (`_System`) from each pose's linearisation, with the radius units (`RADIUS`)
    when asked for, and the accuracy the seen entries state (`_priors`)."""
    blocks: dict[tuple[str, str], np.ndarray] = {}
    g: dict[str, np.ndarray] = {}
    cost, dof = 0.0, 0
    prior: dict[str, np.ndarray] = {}
    for p in poses:
        lin = p.lin
        if lin is None:
            continue
        scale = 1.0 / np.sqrt(lin.s2)
        e = _debiased(p)
        A = {lid: Aa * scale for lid, Aa in _responses(lin).items()} | (_radius_of(p) if radius else {})
        cost += float(e @ e)
        dof += len(lin.r) - 6
        for a, Aa in A.items():
            g[a] = g.get(a, np.zeros(Aa.shape[1])) + Aa.T @ e
        add_blocks(blocks, A)
        prior.update(_priors(p.lin_map, [u for u in A if not u.startswith(RADIUS)]))
    return _System(blocks, g, cost, dof, prior)


def _priors(lum_map: LuminaireMap, ids: Sequence[str]) -> dict[str, np.ndarray]:
    """The precision of each entry's offset whose map entry states its accuracy on both axes (`sigma_m`,
    horizontal and vertical 1-sigma): diag(1/h^2, 1/h^2, 1/v^2). An entry that states none is exact."""
    out = {}
    for lid in ids:
        h, v = lum_map[lid].sigma_m or (0.0, 0.0)
        if h > 0 and v > 0:
            out[lid] = np.diag([h**-2, h**-2, v**-2])
    return out


def add_blocks(blocks: dict[tuple[str, str], np.ndarray], A: dict[str, np.ndarray]) -> None:
    """Add one pose's normal blocks A_a^T A_b (A: `responses`, over the noise) to the survey's, in place."""
    for a, Aa in A.items():
        for b, Ab in A.items():
            blocks[(a, b)] = blocks.get((a, b), np.zeros((Aa.shape[1], Ab.shape[1]))) + Aa.T @ Ab


def _responses(lin: Linearised) -> dict[str, np.ndarray]:
    """Per luminaire of a linearised pose, its whitened residuals' response to the map offset (`responses`)."""
    return responses(lin.J, lin.W, row_luminaires(lin.names, lin.unit))


def responses(J: np.ndarray, W: np.ndarray, lum_of: np.ndarray) -> dict[str, np.ndarray]:
    """Per luminaire of a pose, the whitened residuals' response to its map offset with the pose re-fitted
    (P F: F = -J's position columns on its rows, P the projection off the pose's columns; W = (J^T J)^-1,
    lum_of: each row's luminaire)."""
    out = {}
    for lid in dict.fromkeys(lum_of):
        F = np.zeros((len(J), 3))
        rows = lum_of == lid
        F[rows] = -J[rows, 3:]
        out[lid] = _eliminated(J, W, F)
    return out


def _eliminated(J: np.ndarray, W: np.ndarray, F: np.ndarray) -> np.ndarray:
    """F with the pose's columns projected off (I - J W J^T) F, W = (J^T J)^-1: the part of a map response the
    pose cannot absorb."""
    return F - J @ (W @ (J.T @ F))


def _seen(poses: list[_Pose], exclude: Sequence[str] = ()) -> list[str]:
    """The luminaires the linearised poses hold, in first-seen order, but those in `exclude`."""
    out: dict[str, None] = {}
    for p in poses:
        if p.lin is not None:
            out.update(dict.fromkeys(_responses_ids(p.lin)))
    return [lid for lid in out if lid not in exclude]


def _responses_ids(lin: Linearised) -> list[str]:
    """The luminaires of one linearised pose."""
    return list(dict.fromkeys(name.split(":")[0] for name in lin.names))


def _radius_units(poses: list[_Pose]) -> list[str]:
    """The radius units the linearised poses hold (luminaires with an outline), in first-seen order."""
    out: dict[str, None] = {}
    for p in poses:
        out.update(dict.fromkeys(_radius_of(p)))
    return list(out)


def _complements(faulty: list[str], radius_units: list[str], pruned: set[str]) -> list[str]:
    """The other kind of each entry found one way only: its radius beside its offset (when it has an outline),
    its offset beside its radius (`_other_kind` says when one is tried)."""
    out = []
    for u in faulty:
        other = _lum(u) if u.startswith(RADIUS) else RADIUS + u
        if other not in faulty and other not in pruned and (other in radius_units or not other.startswith(RADIUS)):
            out.append(other)
    return out


def _other_kind(system: _System, faulty: list[str], held: set[str], complements: list[str],
                ranked: dict[str, float], params: AuditParams, n_candidates: int) -> list[str]:
    """A found entry's other kind as a hypothesis beside the round's (`_hypotheses`), when, with the found ones
    free, it passes its threshold and either no other candidate does or one entry is found and its first-order
    margin is above every other candidate's. Gated so that a survey with one kind of fault audits as before:
    measured on S1 (seed 2, 20 poses), a 30 cm move whose fit had gone wrong passed it too, but neither way."""
    if ranked and len(held) != 1:
        return []
    best = max(ranked.values(), default=0.0)
    return [u for u, m in _candidates(system, faulty, complements, params, n_candidates).items() if m > best][:1]


def _hypotheses(ranked: dict[str, float], ranked_r: dict[str, float], params: AuditParams) -> list[str]:
    """The hypotheses `_add_best` fits: the best-ranked offsets (`params.hypotheses`) and the best-ranked radius
    when its first-order margin is at least RADIUS_TRIAL of the best offset's (else it cannot win: measured on S1,
    a radius 1 % off ranks 1.9-3.5 times above the best offset, a 5 cm to 1 m move's radius at most 0.8 of it)."""
    out = list(ranked)[:params.hypotheses]
    best_r = next(iter(ranked_r), None)
    if best_r is not None and (not ranked or ranked_r[best_r] >= RADIUS_TRIAL * next(iter(ranked.values()))):
        out.append(best_r)
    return out


def _margin(gain: float, unit: str, n_candidates: int, params: AuditParams) -> float:
    """A hypothesis' fitted gain over its own threshold (chi-square of its unknowns): how the two kinds of fault
    compare, the one with fewer unknowns preferred when they explain the survey alike."""
    return gain / _candidate_threshold(_dim(unit), n_candidates, params)


def _candidate_threshold(rank: int, n_candidates: int, params: AuditParams) -> float:
    """A candidate's chi-square threshold: the false-alarm probability shared over the n_candidates hypotheses
    (each entry's offset and, with an outline, its radius: `audit_map`)."""
    return float(chi2.isf(params.p_fa / max(n_candidates, 1), max(rank, 1)))


def _candidates(system: _System, faulty: list[str], cand: list[str], params: AuditParams,
                n_candidates: int) -> dict[str, float]:
    """The units whose offset (with the found ones free) passes its threshold (p_fa shared over n_candidates
    entries) and their margins over it, the largest first."""
    base = system.cost_with({}, faulty)
    rank0 = _pinv(system._normal(faulty))[1] if faulty else 0
    margins = {}
    for lid in cand:
        extra_rank = _pinv(system._normal([*faulty, lid]))[1] - rank0
        if extra_rank > 0:
            gain = base - system.cost_with({}, [*faulty, lid])
            margins[lid] = gain / _candidate_threshold(extra_rank, n_candidates, params)
    return {lid: margins[lid] for lid in sorted((u for u, m in margins.items() if m > 1.0), key=lambda u: -margins[u])}


def _verdicts(poses: list[_Pose], system: _System, lum_map: LuminaireMap, offsets: dict, faulty: list[str],
              flags: dict, params: AuditParams) -> dict[str, LuminaireAudit]:
    """Per map entry its verdict (`LuminaireAudit`): found offsets are called moved only when no other
    entry's offset explains the survey as well."""
    seen_in: dict[str, int] = {}
    partners: dict[str, set] = {}
    for p in poses:
        ids = _responses_ids(p.lin) if p.lin is not None else []
        for lid in ids:
            seen_in[lid] = seen_in.get(lid, 0) + 1
            partners.setdefault(lid, set()).update(set(ids) - {lid})
    cand = [lid for lid in seen_in if lid not in faulty]
    out = {}
    for lid in lum_map.luminaires:
        fl = flags.get(lid, ())
        if lid not in seen_in:
            verdict = "unchecked" if lid in flags else "not seen"
            why = ("seen in no pose with another luminaire: nothing to check it against" if verdict == "unchecked"
                   else "in no pose of the survey")
            out[lid] = LuminaireAudit(lid, verdict, reason=why, flags=fl)
            continue
        common = {"poses": seen_in[lid], "partners": tuple(sorted(partners[lid])), "flags": fl}
        if lid in faulty and RADIUS + lid in faulty:
            out[lid] = _found_both(lid, _found(lid, system, offsets, faulty, cand, lum_map, common, params),
                                   _found_radius(lid, system, offsets, faulty, cand, lum_map, common, params),
                                   lum_map)
        elif lid in faulty:
            out[lid] = _found(lid, system, offsets, faulty, cand, lum_map, common, params)
        elif RADIUS + lid in faulty:
            out[lid] = _found_radius(lid, system, offsets, faulty, cand, lum_map, common, params)
        else:
            out[lid] = _held(lid, system, faulty, cand, common, params)
    return _symmetric(out)


def _checked_placements(verdicts: dict[str, LuminaireAudit], poses: list[_Pose], corrected: LuminaireMap,
                        params: AuditParams) -> dict[str, LuminaireAudit]:
    """A placed entry stays placed only when every pose that sees it passes the per-fix consistency test on
    the corrected map (`integrity.assess`): the survey's optimum may also be a compromise between poses."""
    verdicts = dict(verdicts)
    for lid, a in list(verdicts.items()):
        if not a.placed:
            continue
        bad = sorted(_inconsistent(poses, [lid], corrected, params))
        if bad:
            what = ("its radius" if a.verdict == "radius" else
                    "where it is and its radius" if np.isfinite(a.radius_m) else "where it is")
            reason = (f"its map entry disagrees with the survey ({np.sqrt(max(a.statistic, 0)):.0f} sigma), but the "
                      f"poses do not agree on {what} (pose {', '.join(map(str, bad))} inconsistent with the "
                      "survey's correction): check its map entry, and the other entries of those poses")
            verdicts[lid] = replace(a, placed=False, reason=reason)
    return verdicts


def _symmetric(out: dict[str, LuminaireAudit]) -> dict[str, LuminaireAudit]:
    """An entry that another's ambiguity names is ambiguous too ("it or X is off"), never consistent."""
    named: dict[str, list[str]] = {}
    for a in out.values():
        for other in a.alike if a.verdict == "ambiguous" else ():
            named.setdefault(other, []).append(a.id)
    for lid, by in named.items():
        a = out[lid]
        if a.verdict == "consistent":
            reason = (f"it or {' or '.join(by)} is off (see {by[0]}): this survey cannot tell which; capture poses "
                      f"that see {lid} or {by[0]} with a third luminaire")
            out[lid] = replace(a, verdict="ambiguous", alike=tuple(by), reason=reason)
    return out


def _found(lid: str, system: _System, offsets: dict, faulty: list[str], cand: list[str], lum_map: LuminaireMap,
           common: dict, params: AuditParams) -> LuminaireAudit:
    """A found entry: moved, or ambiguous when another entry's offset instead explains the survey as well.
    The model is linearised at the corrected map, so the entry's test is the cost of putting it back."""
    rest = [f for f in faulty if f != lid]
    d = offsets[lid]
    best = system.cost_with({}, faulty)
    back = {lid: -d}
    stat = system.cost_with(back, rest) - best
    _, _, cov, _ = system.gain(faulty)
    sigma = np.sqrt(np.clip(np.diag(cov)[_at(faulty, faulty.index(lid))], 0, None))
    thr = _candidate_threshold(3, len(cand) + 1, params)
    alike = tuple(other for other in cand if system.cost_with(back, [*rest, other]) - best <= thr)
    size = _size(d)
    sig = np.sqrt(max(stat, 0.0))
    if alike:
        reason = (f"it or {' or '.join(alike)} is off by about {size} ({sig:.0f} sigma): this survey cannot tell "
                  f"which; capture poses that see {lid} or {alike[0]} with a third luminaire")
        return LuminaireAudit(lid, "ambiguous", offset_m=d, sigma_m=sigma, statistic=stat, threshold=thr,
                              alike=alike, reason=reason, **common)
    placed = bool(np.max(sigma) <= PLACE_MAX_SIGMA_M)
    if placed:
        reason = (f"{_puts_it(lum_map[lid], d)} ({sig:.0f} sigma{_beyond(lum_map[lid])}, {_poses(common['poses'])}): "
                  "check its map entry")
    else:
        reason = (f"its map entry disagrees with the survey ({sig:.0f} sigma, {_poses(common['poses'])}), which does "
                  f"not place it (1-sigma {_length(sigma)}): check its map entry, or survey "
                  "poses that see it whole")
    return LuminaireAudit(lid, "moved", offset_m=d, sigma_m=sigma, statistic=stat, threshold=thr,
                          reason=reason, placed=placed, **common)


def _beyond(lum: Luminaire) -> str:
    """What a moved entry's test allowed for: the accuracy its map entry states (`_priors`), if any."""
    h, v = lum.sigma_m or (0.0, 0.0)
    return f" beyond the {1000 * h:.1f} mm H, {1000 * v:.1f} mm V it states" if h > 0 and v > 0 else ""


def _puts_it(lum: Luminaire, d: np.ndarray) -> str:
    """Where the survey puts a placed entry against the map, and how far off."""
    return (f"the survey puts it at {np.round(lum.centre_m + d, 3).tolist()} m, the map at "
            f"{np.round(lum.centre_m, 3).tolist()} m: {_size(d)} off")


def _size(d: np.ndarray) -> str:
    """An offset's length in cm, or in mm under 1 cm."""
    return f"{100 * np.linalg.norm(d):.1f} cm" if np.linalg.norm(d) >= 0.01 else f"{1000 * np.linalg.norm(d):.1f} mm"


def _found_both(lid: str, pos: LuminaireAudit, rad: LuminaireAudit, lum_map: LuminaireMap) -> LuminaireAudit:
    """An entry found both moved and with its map radius off (`_found`'s and `_found_radius`'s verdicts on it):
    moved with the radius fields filled, placed only when both are known well enough to correct; ambiguous
    when another entry explains either as well."""
    fields = {"radius_m": rad.radius_m, "radius_map_m": rad.radius_map_m, "radius_sigma_m": rad.radius_sigma_m,
              "rim_points": rad.rim_points, "radius_statistic": rad.statistic, "radius_threshold": rad.threshold}
    radius = (f"its map radius {100 * rad.radius_map_m:.2f} cm disagrees with the survey: {100 * rad.radius_m:.2f} cm "
              f"({np.sqrt(max(rad.statistic, 0.0)):.0f} sigma")
    sig = np.sqrt(max(pos.statistic, 0.0))
    alike = tuple(dict.fromkeys(pos.alike + rad.alike))
    if alike:
        reason = (f"it or {' or '.join(alike)} is off: about {_size(pos.offset_m)} ({sig:.0f} sigma), and {radius}): "
                  f"this survey cannot tell which; capture poses that see {lid} or {alike[0]} with a third luminaire")
        return replace(pos, verdict="ambiguous", alike=alike, placed=False, reason=reason, **fields)
    seen = f"{sig:.0f} sigma, {_poses(pos.poses)}"
    where = (f"{_puts_it(lum_map[lid], pos.offset_m)} ({seen})" if pos.placed else
             f"its position disagrees with the survey ({seen}), which does not place it (1-sigma "
             f"{_length(pos.sigma_m)})")
    radius += ")" if rad.placed else f"), which does not fix it (1-sigma {1000 * rad.radius_sigma_m:.1f} mm)"
    placed = pos.placed and rad.placed
    reason = (f"{where}, and {radius}: check its map entry and the luminaire model in it"
              + ("" if placed else ", or survey poses that see it whole"))
    return replace(pos, placed=placed, reason=reason, **fields)


def _found_radius(lid: str, system: _System, offsets: dict, faulty: list[str], cand: list[str],
                  lum_map: LuminaireMap, common: dict, params: AuditParams) -> LuminaireAudit:
    """An entry found with its map radius off: radius, or ambiguous when another entry's offset or radius
    instead explains the survey as well (its own position is the other kind of the same fault: not another
    entry). Tested as `_found` tests an offset, at chi-square(1)."""
    unit = RADIUS + lid
    rest = [f for f in faulty if f != unit]
    dr = float(offsets[unit][0])
    best = system.cost_with({}, faulty)
    back = {unit: -offsets[unit]}
    stat = system.cost_with(back, rest) - best
    _, _, cov, _ = system.gain(faulty)
    sigma = float(np.sqrt(max(float(np.diag(cov)[_at(faulty, faulty.index(unit))][0]), 0.0)))
    thr = _candidate_threshold(1, len(cand) + 1, params)
    others = [c for c in cand if c != lid] + [RADIUS + c for c in cand if c != lid and RADIUS + c in system.g]
    alike = tuple(dict.fromkeys(_lum(o) for o in others if system.cost_with(back, [*rest, o]) - best <= thr))
    r_map = lum_map[lid].radius_m
    rim = ("N", "P", "Q") if lum_map[lid].mark_m is not None else ("M", "N", "P", "Q")
    fields = {"radius_m": r_map + dr, "radius_map_m": r_map, "radius_sigma_m": sigma, "rim_points": rim,
              "statistic": stat, "threshold": thr, **common}
    sig = np.sqrt(max(stat, 0.0))
    if alike:
        reason = (f"its map radius {100 * r_map:.2f} cm, or the entry of {' or '.join(alike)}, is off ({sig:.0f} "
                  f"sigma; the survey's radius {100 * (r_map + dr):.2f} cm): this survey cannot tell which; capture "
                  f"poses that see {lid} or {alike[0]} with a third luminaire")
        return LuminaireAudit(lid, "ambiguous", alike=alike, reason=reason, **fields)
    placed = sigma <= PLACE_MAX_SIGMA_RADIUS_M
    says = (f"its map radius {100 * r_map:.2f} cm disagrees with the survey: {100 * (r_map + dr):.2f} cm "
            f"({sig:.0f} sigma, {_poses(common['poses'])})")
    if placed:
        reason = f"{says}: check the luminaire model in its map entry"
    else:
        reason = (f"{says}, which does not fix it (1-sigma {1000 * sigma:.1f} mm): check the luminaire model in its "
                  "map entry, or survey poses that see it whole")
    return LuminaireAudit(lid, "radius", placed=placed, reason=reason, **fields)


def _held(lid: str, system: _System, faulty: list[str], cand: list[str], common: dict,
          params: AuditParams) -> LuminaireAudit:
    """An entry not found off: its offset estimated with the others held (how well the survey checked it)."""
    best = system.cost_with({}, faulty)
    _, step, cov, rank = system.gain([*faulty, lid])
    own = _at([*faulty, lid], len(faulty))
    sigma = np.sqrt(np.clip(np.diag(cov)[own], 0, None))
    stat = best - system.cost_with({}, [*faulty, lid])
    thr = _candidate_threshold(max(rank - _pinv(system._normal(faulty))[1], 1) if faulty else rank, len(cand), params)
    reason = f"no offset found: its estimate {_length(step[own])}, 1-sigma {_length(sigma)}"
    return LuminaireAudit(lid, "consistent", offset_m=step[own], sigma_m=sigma, statistic=stat, threshold=thr,
                          reason=reason, **common)


def _poses(n: int) -> str:
    """'1 pose', 'n poses'."""
    return f"{n} pose{'s' if n != 1 else ''}"


def _length(v: np.ndarray) -> str:
    """A vector of lengths in cm, or in mm when under 1 cm (a well-seen entry's sigma is a fraction of a mm)."""
    if np.max(np.abs(v)) >= 0.01:
        return f"{np.round(100 * v, 1).tolist()} cm"
    return f"{np.round(1000 * v, 1).tolist()} mm"


__all__ = ["VERDICTS", "Audit", "AuditParams", "LuminaireAudit", "audit_map"]
