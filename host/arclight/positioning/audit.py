"""Map audit: which luminaire's map entry is wrong, and by how much, from fixes at many camera poses (a survey).

One fix with two luminaires in view cannot tell a wrong entry from the other one wrong the opposite way
(the world moved; `integrity` refuses such fixes, and a shift of a few cm goes unseen). A survey can: every
pose's residuals, with its pose eliminated, depend linearly on each map entry's offset (the luminaire moved
by d looks as the camera moved by -d to that luminaire's rows only), and poses that see different sets
of luminaires tell the offsets apart. This is bundle adjustment with the map as a prior, run as RAIM does
fault detection and exclusion: the whole survey's consistency test, then the single map entry whose offset
explains most of the residual, estimated with the other entries held, tested at a false-alarm probability
shared over the candidates; the next fault the same way with the found ones free; and a found offset is
only called when no other entry explains the survey as well (a pair only ever seen together cannot be told
apart: it is reported as such). Offsets are refined by Gauss-Newton: the map corrected, every pose refitted,
the model linearised again.
"""

from __future__ import annotations

from collections.abc import Sequence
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
)
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import Fix, Observations

VERDICTS = ("moved", "ambiguous", "consistent", "unchecked", "not seen")
PLACE_MAX_SIGMA_M = 0.01  # a moved entry is corrected only when the survey places it this well (each axis)
REFIT_ABOVE_M = 0.02  # a found offset larger than this: every pose gets the full ML search again


@dataclass(frozen=True)
class AuditParams:
    """Risks and iteration limits of the audit (defaults in one place)."""

    p_fa: float = 1e-3  # chance that an honest survey names any luminaire (shared over the candidates)
    max_faults: int = 3  # entries estimated at most; more faults than this leave the survey inconsistent
    hypotheses: int = 2  # the candidates fitted before one is chosen (`_add_best`)
    max_iter: int = 20  # Gauss-Newton rounds per fault set (map corrected, poses refitted)
    tol_m: float = 2e-4  # offsets are converged when no update exceeds this
    # the per-fix monitor's parameters: the model error beside the noise (IMAGE_PARAMS for the image
    # receiver's observations) and the beacon checks' record tolerance
    integrity: IntegrityParams = IntegrityParams()


@dataclass(frozen=True)
class LuminaireAudit:
    """What the survey says of one map entry. verdict: moved (its entry is off by offset_m), ambiguous (it
    or one of `alike` is off: the survey cannot tell which), consistent (no offset found; sigma_m says how
    well it was checked), unchecked (never seen with another luminaire), not seen."""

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
        if self.verdict == "moved":
            d["placed"] = self.placed
        if self.flags:
            d["flags"] = list(self.flags)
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

    @property
    def consistent(self) -> bool:
        """No entry moved or ambiguous."""
        return not any(a.verdict in ("moved", "ambiguous") for a in self.luminaires.values())

    @property
    def moved(self) -> list[str]:
        """The entries found off (the corrected map moves those it places: `LuminaireAudit.placed`)."""
        return [k for k, a in self.luminaires.items() if a.verdict == "moved"]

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


@dataclass(frozen=True)
class _System:
    """The survey's linear model at the current map: per luminaire pair the normal block sum_i A_iL^T A_iK
    and per luminaire sum_i A_iL^T e_i (A_iL: pose i's residual response to L's offset with the pose
    eliminated, e_i: its residuals, both over the pose's noise), the cost sum |e_i|^2 and its dof."""

    blocks: dict[tuple[str, str], np.ndarray]
    g: dict[str, np.ndarray]
    cost: float
    dof: int

    def gain(self, units: Sequence[str]) -> tuple[float, np.ndarray, np.ndarray, int]:
        """The cost the offsets of `units` remove (jointly estimated), the offsets (3 per unit), their
        covariance and the rank of their normal matrix."""
        N, g = self._normal(units), self._g(units)
        inv, rank = _pinv(N)
        return float(g @ inv @ g), -inv @ g, inv, rank

    def cost_with(self, fixed: dict[str, np.ndarray], free: Sequence[str]) -> float:
        """The least cost with the offsets in `fixed` set (from the current map) and those of `free` fitted:
        |e + A_c v + A_u d|^2 minimised over d, from the normal blocks alone."""
        c = list(fixed)
        v = np.concatenate([fixed[k] for k in c]) if c else np.zeros(0)
        cost = self.cost + (2 * self._g(c) @ v + v @ self._normal(c) @ v if c else 0.0)
        if not free:
            return float(cost)
        b = self._g(free) + (self._cross(free, c) @ v if c else 0.0)
        inv, _ = _pinv(self._normal(free))
        return float(cost - b @ inv @ b)

    def _normal(self, units: Sequence[str]) -> np.ndarray:
        """The normal matrix of these units' offsets."""
        return self._cross(units, units)

    def _cross(self, rows: Sequence[str], cols: Sequence[str]) -> np.ndarray:
        """The normal blocks of rows' offsets against cols' offsets."""
        return np.block([[self.blocks.get((a, b), np.zeros((3, 3))) for b in cols] for a in rows])

    def _g(self, units: Sequence[str]) -> np.ndarray:
        """The cost's half gradient over these units' offsets."""
        return np.concatenate([self.g.get(u, np.zeros(3)) for u in units])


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
        ranked = _candidates(_system(poses), faulty, _seen(poses, exclude=[*faulty, *pruned]), params)
        if not ranked:
            break
        iterations += _add_best(poses, lum_map, offsets, faulty, ranked[:params.hypotheses], params)
        gone = _prune(poses, offsets, faulty, params)
        if gone:
            pruned |= gone
            iterations += _fit(poses, lum_map, offsets, faulty, params)
    system = _system(poses)
    verdicts = _verdicts(poses, system, lum_map, offsets, faulty, flags, params)
    verdicts = _checked_placements(verdicts, poses, _corrected(lum_map, offsets), params)
    moved = {lid: offsets[lid] for lid, a in verdicts.items() if a.placed}
    noise = [p.obs.pixel_sigma_px * np.sqrt(p.lin.s2) for p in poses if p.lin is not None]
    return Audit(verdicts, len(poses), tuple(skipped), system.cost_with({}, faulty), system.dof - 3 * len(faulty),
                 _corrected(lum_map, moved), iterations, params.p_fa, system.blocks,
                 float(np.median(noise)) if noise else 0.0)


def _start(surveys: Sequence[Observations], lum_map: LuminaireMap, params: AuditParams) -> tuple:
    """Each pose's ML fix on the map as given (beacon checks first); poses without one, or with fewer than
    two luminaires (nothing to check them against), are skipped with the reason."""
    poses, skipped, flags = [], [], {}
    for k, obs in enumerate(surveys):
        clean, fl = beacon_checks(obs, lum_map, params.integrity)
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
    """The map with each entry in `offsets` moved by its offset (centre, mark and named points)."""
    if not offsets:
        return lum_map
    return LuminaireMap({**lum_map.luminaires, **{lid: _shifted(lum_map[lid], d) for lid, d in offsets.items()}})


def _shifted(lum: Luminaire, d: np.ndarray) -> Luminaire:
    """One entry moved by d (m)."""
    mark = None if lum.mark_m is None else lum.mark_m + d
    return replace(lum, centre_m=lum.centre_m + d, mark_m=mark,
                   extra_points_m={k: v + d for k, v in lum.extra_points_m.items()})


def _linearise_all(poses: list[_Pose], lum_map: LuminaireMap, params: AuditParams) -> None:
    """Every pose's model at the ML optimum near its current pose on this map (the pose moves there)."""
    for p in poses:
        lin = linearise(Fix("survey", p.R, p.t), p.obs, lum_map, params.integrity)
        p.lin = lin if isinstance(lin, Linearised) else None
        if p.lin is not None:
            p.R, p.t = p.lin.R_lin, p.lin.t_lin


def _snapshot(poses: list[_Pose]) -> list[tuple]:
    """Every pose's state (pose and linearisation), to go back to after a trial fit."""
    return [(p.R, p.t, p.lin) for p in poses]


def _restore(poses: list[_Pose], snapshot: list[tuple]) -> None:
    """Every pose back to a `_snapshot`."""
    for p, (R, t, lin) in zip(poses, snapshot, strict=True):
        p.R, p.t, p.lin = R, t, lin


def _cost(poses: list[_Pose]) -> float:
    """The survey's cost, `_System.cost` without the normal blocks."""
    cost = 0.0
    for p in poses:
        if p.lin is not None:
            e = _whitened(p.lin)
            cost += float(e @ e)
    return cost


def _whitened(lin: Linearised) -> np.ndarray:
    """A pose's residuals over its own noise estimate."""
    return lin.r * (1.0 / np.sqrt(lin.s2))


def _add_best(poses: list[_Pose], lum_map: LuminaireMap, offsets: dict, faulty: list[str], ranked: list[str],
              params: AuditParams) -> int:
    """Each of the top-ranked candidates added and fitted (`_fit`) in turn from the same state; the one whose
    fitted survey costs least is kept. The first-order ranking is made on a map that may be a metre off, where
    an entry and its neighbour in a pair rank alike, and the wrong one fits to a mirror solution. The rounds."""
    start_offsets, start = {k: v.copy() for k, v in offsets.items()}, _snapshot(poses)
    best, rounds = None, 0
    for lid in ranked:
        offsets.clear()
        offsets.update({k: v.copy() for k, v in start_offsets.items()}, **{lid: np.zeros(3)})
        _restore(poses, start)
        rounds += _fit(poses, lum_map, offsets, [*faulty, lid], params)
        cost = _cost(poses)
        if best is None or cost < best[0]:
            best = (cost, lid, {k: v.copy() for k, v in offsets.items()}, _snapshot(poses))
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
        _refit_all(poses, _corrected(lum_map, offsets), exclude=faulty)
        rounds += _converge(poses, lum_map, offsets, faulty, params)
    return rounds + _escape(poses, lum_map, offsets, faulty, params)


def _prune(poses: list[_Pose], offsets: dict, faulty: list[str], params: AuditParams) -> set[str]:
    """Found entries that the survey no longer needs (putting one back, the others free, costs less than its
    threshold: found while another was still held in a local minimum) are dropped; which."""
    system = _system(poses)
    best = system.cost_with({}, faulty)
    n = len(_seen(poses))
    gone = {lid for lid in faulty if system.cost_with({lid: -offsets[lid]}, [f for f in faulty if f != lid]) - best
            < _candidate_threshold(3, n, params)}
    for lid in gone:
        faulty.remove(lid)
        offsets.pop(lid)
    return gone


def _inconsistent(poses: list[_Pose], faulty: list[str], lum_map: LuminaireMap, params: AuditParams) -> set[int]:
    """The poses that see a found entry and fail the per-fix consistency test on this (corrected) map."""
    return {p.index for p in poses if p.lin is not None and set(faulty) & set(_responses_ids(p.lin))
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
        _, step, _, _ = _system(poses).gain(faulty)
        for k, lid in enumerate(faulty):
            offsets[lid] = offsets[lid] + step[3 * k:3 * k + 3]
        _linearise_all(poses, _corrected(lum_map, offsets), params)
        if np.max(np.abs(step)) < params.tol_m:
            return it + 2
    return params.max_iter + 1 if faulty else 1


def _system(poses: list[_Pose]) -> _System:
    """The survey's linear model (`_System`) from each pose's linearisation."""
    blocks: dict[tuple[str, str], np.ndarray] = {}
    g: dict[str, np.ndarray] = {}
    cost, dof = 0.0, 0
    for p in poses:
        lin = p.lin
        if lin is None:
            continue
        scale = 1.0 / np.sqrt(lin.s2)
        e = _whitened(lin)
        A = {lid: Aa * scale for lid, Aa in _responses(lin).items()}
        cost += float(e @ e)
        dof += len(lin.r) - 6
        for a, Aa in A.items():
            g[a] = g.get(a, np.zeros(3)) + Aa.T @ e
        add_blocks(blocks, A)
    return _System(blocks, g, cost, dof)


def add_blocks(blocks: dict[tuple[str, str], np.ndarray], A: dict[str, np.ndarray]) -> None:
    """Add one pose's normal blocks A_a^T A_b (A: `responses`, over the noise) to the survey's, in place."""
    for a, Aa in A.items():
        for b, Ab in A.items():
            blocks[(a, b)] = blocks.get((a, b), np.zeros((3, 3))) + Aa.T @ Ab


def _responses(lin: Linearised) -> dict[str, np.ndarray]:
    """Per luminaire of a linearised pose, its whitened residuals' response to the map offset (`responses`)."""
    return responses(lin.J, lin.W, np.array([name.split(":")[0] for name in lin.names])[lin.unit])


def responses(J: np.ndarray, W: np.ndarray, lum_of: np.ndarray) -> dict[str, np.ndarray]:
    """Per luminaire of a pose, the whitened residuals' response to its map offset with the pose re-fitted
    (P F: F = -J's position columns on its rows, P the projection off the pose's columns; W = (J^T J)^-1,
    lum_of: each row's luminaire)."""
    out = {}
    for lid in dict.fromkeys(lum_of):
        F = np.zeros((len(J), 3))
        rows = lum_of == lid
        F[rows] = -J[rows, 3:]
        out[lid] = F - J @ (W @ (J.T @ F))
    return out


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


def _candidate_threshold(rank: int, n_candidates: int, params: AuditParams) -> float:
    """A candidate offset's chi-square threshold: the false-alarm probability shared over the candidates."""
    return float(chi2.isf(params.p_fa / max(n_candidates, 1), max(rank, 1)))


def _candidates(system: _System, faulty: list[str], cand: list[str], params: AuditParams) -> list[str]:
    """The entries whose offset (with the found ones free) passes its threshold, the one that removes the most
    cost first."""
    base = system.cost_with({}, faulty)
    rank0 = _pinv(system._normal(faulty))[1] if faulty else 0
    margins = {}
    for lid in cand:
        extra_rank = _pinv(system._normal([*faulty, lid]))[1] - rank0
        if extra_rank > 0:
            gain = base - system.cost_with({}, [*faulty, lid])
            margins[lid] = gain / _candidate_threshold(extra_rank, len(cand), params)
    return sorted((lid for lid, m in margins.items() if m > 1.0), key=lambda lid: -margins[lid])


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
        if lid in faulty:
            out[lid] = _found(lid, system, offsets, faulty, cand, lum_map, common, params)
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
            reason = (f"its map entry disagrees with the survey ({np.sqrt(max(a.statistic, 0)):.0f} sigma), but the "
                      f"poses do not agree on where it is (pose {', '.join(map(str, bad))} inconsistent with the "
                      "survey's place): check its map entry, and the other entries of those poses")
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
    k = faulty.index(lid)
    _, _, cov, _ = system.gain(faulty)
    sigma = np.sqrt(np.clip(np.diag(cov)[3 * k:3 * k + 3], 0, None))
    thr = _candidate_threshold(3, len(cand) + 1, params)
    alike = tuple(other for other in cand if system.cost_with(back, [*rest, other]) - best <= thr)
    where = np.round(lum_map[lid].centre_m + d, 3).tolist()
    size = f"{100 * np.linalg.norm(d):.1f} cm" if np.linalg.norm(d) >= 0.01 else f"{1000 * np.linalg.norm(d):.1f} mm"
    sig = np.sqrt(max(stat, 0.0))
    if alike:
        reason = (f"it or {' or '.join(alike)} is off by about {size} ({sig:.0f} sigma): this survey cannot tell "
                  f"which; capture poses that see {lid} or {alike[0]} with a third luminaire")
        return LuminaireAudit(lid, "ambiguous", offset_m=d, sigma_m=sigma, statistic=stat, threshold=thr,
                              alike=alike, reason=reason, **common)
    placed = bool(np.max(sigma) <= PLACE_MAX_SIGMA_M)
    if placed:
        reason = (f"the survey puts it at {where} m, the map at {np.round(lum_map[lid].centre_m, 3).tolist()} m: "
                  f"{size} off ({sig:.0f} sigma, {_poses(common['poses'])}): check its map entry")
    else:
        reason = (f"its map entry disagrees with the survey ({sig:.0f} sigma, {_poses(common['poses'])}), which does "
                  f"not place it (1-sigma {_length(sigma)}): check its map entry, or survey "
                  "poses that see it whole")
    return LuminaireAudit(lid, "moved", offset_m=d, sigma_m=sigma, statistic=stat, threshold=thr,
                          reason=reason, placed=placed, **common)


def _held(lid: str, system: _System, faulty: list[str], cand: list[str], common: dict,
          params: AuditParams) -> LuminaireAudit:
    """An entry not found off: its offset estimated with the others held (how well the survey checked it)."""
    best = system.cost_with({}, faulty)
    _, step, cov, rank = system.gain([*faulty, lid])
    k = len(faulty)
    sigma = np.sqrt(np.clip(np.diag(cov)[3 * k:3 * k + 3], 0, None))
    stat = best - system.cost_with({}, [*faulty, lid])
    thr = _candidate_threshold(max(rank - _pinv(system._normal(faulty))[1], 1) if faulty else rank, len(cand), params)
    reason = f"no offset found: its estimate {_length(step[3 * k:])}, 1-sigma {_length(sigma)}"
    return LuminaireAudit(lid, "consistent", offset_m=step[3 * k:], sigma_m=sigma, statistic=stat, threshold=thr,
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
