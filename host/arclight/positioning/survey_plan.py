"""Survey planning for the map audit: which camera poses to capture so that `audit.audit_map` names any one
map entry that is off by a chosen size and tells it apart from every other entry.

The audit's evidence is its normal system over the entries' offsets (each pose's residual response to an
entry's offset, the pose eliminated: `audit.responses`). That system depends only on where the poses are, not
on what they measure, so it can be designed before anyone stands under a luminaire: optimal experimental
design on the audit's own model. For an entry i the survey's power against a fault d is the non-centrality
d^T N_ii d of the audit's candidate test; against the alternative "entry j is off instead" it is
d^T S_ij d with S_ij = N_ii - N_ij N_jj^+ N_ji (what remains when j's offset absorbs what it can: a pair only
ever seen together has S = 0, the audit's ambiguity). The smallest error an entry is named and told apart at,
in its worst direction, is then sqrt(lambda_req / min eigenvalue), lambda_req the non-centrality at which the
audit's chi-square(3) threshold is passed with the chosen power. Poses are picked greedily (every gain a pose
taken changes is stale: not lazily, the value is not submodular; the stale ones are evaluated anew in the order
of a true bound, what the entries a pose reaches still miss, until none left can win) from candidates that
point the camera at a luminaire, a pair's midpoint or a triple's centroid from a ring of tilts and azimuths at
the offered heights, each keeping at least two luminaires whole in the image with a margin for the surveyor's
aim; a pose's value is how much it brings the entries towards the target.

A map entry that states its accuracy (`sigma_mm`: a random effect Sigma the audit integrates out) is tested
against d^T (M^-1 + Sigma)^-1 d instead, M being N_ii or S_ij with every other stated entry eliminated as a
random effect, over the whole survey (they, not the exact map, hold the frame): there is then a smallest error
that no survey resolves however long, its limit (every candidate taken often enough: LIMIT_RATIO), and the plan
aims near it. The survey also measures those entries: the plan says what the refined map will state of each.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import brentq
from scipy.stats import ncx2

from arclight.camera import Camera
from arclight.positioning.audit import (
    PLACE_MAX_SIGMA_M,
    AuditParams,
    _candidate_threshold,
    _priors,
    add_blocks,
    responses,
)
from arclight.positioning.integrity import _groups, _model_weights, row_luminaires
from arclight.positioning.map import LuminaireMap, read_json
from arclight.positioning.observations import LuminaireObservation, Observations

Blocks = dict[tuple[str, str], np.ndarray]
FLOOR_M = 0.05  # a camera height at or below this is a phone lying on the floor: level poses only
AREA_GROWTH_M = 1.0  # the default standing area: the luminaires' extent grown by this on every side
RANK_TOL = 1e-9  # information below this share of an entry's largest is none (as `audit._pinv`'s rank rule)
MIN_GAIN = 0.01  # a pose that moves the summed progress less than this (1 % of one entry's target) is not worth it
CLOSE_SHARE = 0.25  # near the target a pose is still worth it when it closes this share of what is left
LIMIT_MARGIN = 1.5  # an entry whose limit is above the target is planned for this many times its limit
LIMIT_RATIO = 1e4  # a stated map's limits: every candidate taken so often that its weakest information is this
# many times the largest stated precision (so that the stated accuracies alone remain)
GAIN_TIE = 1e-9  # gains this close are a tie, taken by the first candidate: mirror poses' gains differ in rounding
EVAL_BATCH = 128  # stale gains evaluated at once while looking for the largest (`_best`)
CACHE_BYTES = 400e6  # candidates' normal blocks kept (packed) rather than computed again, up to this size
PLAN_SCHEMA = "arclight.survey-plan/1"  # the plan file (`SurveyPlan.to_dict`, `load_plan_poses`)
DEDUPE_M = 0.2  # candidates seeing the same luminaires from within this (and 15 degrees of roll) are one


@dataclass(frozen=True)
class PlanParams:
    """What the surveyor can do and what the survey must show (defaults in one place)."""

    # camera heights offered (map z; the floor at 0, where the phone lies level on it)
    heights_m: tuple[float, ...] = (0.0, 0.4, 0.8, 1.2)
    # where the surveyor can stand: x0, y0, x1, y1 (m); None: the luminaires' extent grown by AREA_GROWTH_M
    area_m: tuple[float, float, float, float] | None = None
    tilts_deg: tuple[float, ...] = (0.0, 15.0, 30.0, 40.0)  # optical axis from straight up
    azimuths: int = 6  # directions of the tilt per aim point
    margin_px: float = 20.0  # luminaires counted only when whole with this margin (the surveyor's aim errs)
    min_rows: float = 0.0  # ... and spanning this many image rows (the receiver reads IDs from them; 0: any)
    resolve_m: float = 0.05  # target: an entry this far off (worst direction) named and told apart
    power: float = 0.99  # ... with this probability
    max_poses: int = 500
    n_rim: int = 100  # contour points per whole luminaire the receiver delivers
    pixel_sigma_px: float = 0.45  # their noise (S1's 2 px over 20 images; the image receiver's is lower)
    points: tuple[str, ...] = ("G", "M")  # named points the receiver delivers (the space-time coding's G', M')
    audit: AuditParams = AuditParams()  # p_fa and the model error, as the audit will run

    def __post_init__(self) -> None:
        """Parameters that would plan nothing, or plan on a wrong model, are refused."""
        if not self.heights_m or not self.tilts_deg:
            raise ValueError("the plan needs at least one camera height and one tilt")
        if not all(0 <= t < 90 for t in self.tilts_deg):
            raise ValueError("tilts must be in [0, 90) degrees from straight up")
        if not (self.resolve_m > 0 and 0 < self.power < 1 and self.pixel_sigma_px > 0):
            raise ValueError("resolve_m and pixel_sigma_px must be > 0 and power in (0, 1)")
        if self.min_rows < 0:
            raise ValueError("min_rows must be >= 0")
        if self.max_poses < 1 or self.azimuths < 1 or self.n_rim < 8:
            raise ValueError("max_poses and azimuths must be >= 1 and n_rim >= 8")
        if self.area_m is not None and not (self.area_m[0] < self.area_m[2] and self.area_m[1] < self.area_m[3]):
            raise ValueError("the standing area must be x0, y0, x1, y1 with x0 < x1 and y0 < y1")

    def standing_area(self, lum_map: LuminaireMap) -> tuple[float, float, float, float]:
        """Where the surveyor can stand: the given area, or the luminaires' extent grown by AREA_GROWTH_M."""
        if self.area_m is not None:
            return self.area_m
        C = np.array([lum.centre_m for lum in lum_map.luminaires.values()])
        lo, hi = C[:, :2].min(0) - AREA_GROWTH_M, C[:, :2].max(0) + AREA_GROWTH_M
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


@dataclass(frozen=True)
class PlannedPose:
    """One pose of the plan: where the camera is, what it points at, and the luminaires it sees whole."""

    t_c_w: np.ndarray
    R_c_w: np.ndarray
    aim_m: np.ndarray
    ids: tuple[str, ...]

    @property
    def tilt_deg(self) -> float:
        """Optical axis from straight up."""
        return float(np.degrees(np.arccos(np.clip(self.R_c_w[2, 2], -1, 1))))

    @property
    def azimuth_deg(self) -> float:
        """Direction the camera leans towards (map degrees, counterclockwise from +x); 0 when level."""
        z = self.R_c_w[:, 2]
        return float(np.degrees(np.arctan2(z[1], z[0])) % 360) if np.hypot(z[0], z[1]) > 1e-9 else 0.0

    @property
    def image_x_azimuth_deg(self) -> float:
        """Map direction of the image's +x axis (its long side, left to right), as the surveyor turns it."""
        x = self.R_c_w[:, 0]
        return float(np.degrees(np.arctan2(x[1], x[0])) % 360)

    def instruction(self) -> str:
        """The pose as a surveyor reads it."""
        x, y, z = self.t_c_w
        ax, ay, _ = self.aim_m
        tilt = (f"tilted {self.tilt_deg:.0f} deg towards {self.azimuth_deg:.0f} deg" if self.tilt_deg >= 0.5
                else "level, facing straight up")
        return (f"camera at ({x:.2f}, {y:.2f}) m, {z:.2f} m high, pointing at ({ax:.2f}, {ay:.2f}) on the ceiling "
                f"({tilt}), image +x towards {self.image_x_azimuth_deg:.0f} deg: sees {', '.join(self.ids)}")

    def to_dict(self) -> dict:
        """JSON form (arclight.survey-plan/1's poses)."""
        return {"t_c_w": np.round(self.t_c_w, 4).tolist(), "R_c_w": np.round(self.R_c_w, 6).tolist(),
                "aim_m": np.round(self.aim_m, 4).tolist(), "tilt_deg": round(self.tilt_deg, 2),
                "azimuth_deg": round(self.azimuth_deg, 2), "image_x_azimuth_deg": round(self.image_x_azimuth_deg, 2),
                "ids": list(self.ids)}


@dataclass(frozen=True)
class EntryCheck:
    """What a survey shows about one map entry: the smallest error it names and tells apart from every other
    entry (worst direction, at the plan's power), the entry it is least told apart from, and the 1-sigma of
    its offset estimate per axis (the audit places an entry only within PLACE_MAX_SIGMA_M)."""

    id: str
    resolvable_m: float
    sigma_m: np.ndarray
    alike: str | None = None
    ok: bool = False
    detectable_m: float = np.inf  # the smallest error named at all (another entry may explain it as well)
    limit_m: float = 0.0  # the smallest error any survey resolves, given the accuracy the map states (0: exact)
    # the 1-sigma (horizontal, vertical; m) the refined map states after an honest survey (None: states none)
    refined_m: tuple[float, float] | None = None

    def target_m(self, resolve_m: float) -> float:
        """What the plan aims at for this entry: the target, or near its limit when the limit is above it."""
        return max(resolve_m, LIMIT_MARGIN * self.limit_m) if np.isfinite(self.limit_m) else resolve_m

    def to_dict(self) -> dict:
        """JSON form."""
        fin = np.isfinite(self.resolvable_m)
        return {"id": self.id, "resolvable_m": round(float(self.resolvable_m), 5) if fin else None,
                "detectable_m": round(float(self.detectable_m), 5) if np.isfinite(self.detectable_m) else None,
                "sigma_m": [round(float(s), 5) if np.isfinite(s) else None for s in self.sigma_m],
                "least_told_apart_from": self.alike, "ok": self.ok,
                "limit_m": round(float(self.limit_m), 5) if np.isfinite(self.limit_m) else None,
                "refined_sigma_m": None if self.refined_m is None else [round(v, 5) for v in self.refined_m]}


@dataclass(frozen=True)
class SurveyPlan:
    """The planned poses in capture order and what the survey will show about each map entry."""

    poses: tuple[PlannedPose, ...]
    entries: dict[str, EntryCheck]
    params: PlanParams = field(repr=False)
    candidates: int = 0

    @property
    def resolved(self) -> bool:
        """Every entry named and told apart at the target."""
        return all(e.ok for e in self.entries.values())

    def to_dict(self) -> dict:
        """JSON form (schema arclight.survey-plan/1)."""
        p = self.params
        return {"schema": PLAN_SCHEMA, "resolve_m": p.resolve_m, "power": p.power,
                "p_fa": p.audit.p_fa, "pixel_sigma_px": p.pixel_sigma_px, "min_rows": p.min_rows,
                "resolved": self.resolved,
                "candidates": self.candidates, "poses": [q.to_dict() for q in self.poses],
                "entries": [e.to_dict() for e in self.entries.values()]}


class PlanFileError(ValueError):
    """A plan file that cannot be read back; the message names the field."""


@dataclass(frozen=True)
class PlanFile:
    """A plan file read back: its poses in capture order and, when planned with the site's schedule
    (`plan-survey --schedule`), the dual-exposure pairs a pose and each pose's fringe captures (None: none name
    its luminaires)."""

    poses: list[PlannedPose]
    pairs: int | None = None
    fringe_captures: list[int | None] | None = None


def load_plan_poses(path: str) -> PlanFile:
    """The poses of a plan file (`SurveyPlan.to_dict`), in capture order: each camera pose and the luminaires it
    was planned to see (R_c_w, rounded in the file, made a rotation again: the nearest one); and the captures a
    pose when the plan gives them."""
    d = read_json(path, PlanFileError, "a survey plan file")
    if not isinstance(d, dict) or d.get("schema") != PLAN_SCHEMA:
        got = d.get("schema") if isinstance(d, dict) else type(d).__name__
        raise PlanFileError(f"schema: expected {PLAN_SCHEMA!r}, got {got!r}")
    poses = d.get("poses")
    if not isinstance(poses, list) or not poses:
        raise PlanFileError("poses: expected a non-empty list")
    out = [_pose_from_dict(q, f"poses[{k}]") for k, q in enumerate(poses)]
    if "pairs" not in d:
        return PlanFile(out)
    pairs, counts = d["pairs"], [q.get("fringe_captures") for q in poses]
    if not _count(pairs) or not all(n is None or _count(n) for n in counts):
        raise PlanFileError("pairs and poses[].fringe_captures: expected whole numbers >= 1 (or null: none names "
                            "the pose's luminaires)")
    return PlanFile(out, pairs, counts)


def _count(n: object) -> bool:
    """A whole number >= 1 (not a bool)."""
    return isinstance(n, int) and not isinstance(n, bool) and n >= 1


def _pose_from_dict(q: object, where: str) -> PlannedPose:
    """One planned pose back from its JSON form."""
    if not isinstance(q, dict):
        raise PlanFileError(f"{where}: expected an object")
    R, t, aim = (_numbers(q.get(k), shape, f"{where}.{k}") for k, shape in
                 (("R_c_w", (3, 3)), ("t_c_w", (3,)), ("aim_m", (3,))))
    U, _, Vt = np.linalg.svd(R)
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-4 or np.linalg.det(R) <= 0:
        raise PlanFileError(f"{where}.R_c_w: not a rotation (R^T R = I, det R = 1)")
    ids = q.get("ids")
    if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
        raise PlanFileError(f"{where}.ids: expected a list of luminaire IDs (strings)")
    return PlannedPose(t, U @ Vt, aim, tuple(ids))


def _numbers(v: object, shape: tuple[int, ...], where: str) -> np.ndarray:
    """A nested list of finite numbers of this shape."""
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)) or isinstance(v, str):
        raise PlanFileError(f"{where}: expected {' x '.join(map(str, shape))} finite numbers")
    return a


# --- the design criterion --------------------------------------------------------------------------------


def required_noncentrality(n_tests: int, params: PlanParams) -> float:
    """The non-centrality at which the audit's chi-square(3) test is passed with the plan's power, p_fa shared
    over n_tests hypotheses as the audit shares it (`audit_tests`)."""
    thr = _candidate_threshold(3, n_tests, params.audit)
    return float(brentq(lambda lam: ncx2.sf(thr, 3, lam) - params.power, 1e-6, 1e5))


def audit_tests(lum_map: LuminaireMap) -> int:
    """The hypotheses an audit of a survey that sees the whole map shares p_fa over: every entry's offset and
    every outline's radius (`audit.audit_map`'s n_tests)."""
    return sum(1 if lum.is_point else 2 for lum in lum_map.luminaires.values())


def entry_checks(rows: Sequence[str], cols: Sequence[str] | Mapping[str, Sequence[str]], blocks: Blocks | _Sum,
                 lam_req: float, params: PlanParams, accuracy: dict[str, np.ndarray] | None = None,
                 limits: dict[str, float] | None = None,
                 stated_cov: tuple[list[str], np.ndarray] | None = None) -> list[EntryCheck]:
    """The `EntryCheck` of each entry in `rows` from the survey's normal blocks, each entry in `cols` (or in
    cols[row]) that shares a pose with it tried as the one that explains its offset instead (batched: a
    candidate pose's gain asks for many); `accuracy`: the covariance (m^2) of the entries whose map entry
    states one (`map_accuracy`), `limits` their limits; `stated_cov`: (ids, (N + P)^-1 over them as blocks)
    when known (`_Design`), every stated entry seen among the rows and columns in ids."""
    z3 = np.zeros((3, 3))
    acc = accuracy or {}
    D = np.array([_block(blocks, (i, i), z3) for i in rows]).reshape(-1, 3, 3)
    Sig = np.array([acc.get(i, z3) for i in rows]).reshape(-1, 3, 3)
    w_raw = np.linalg.eigvalsh(D)
    full = np.all(w_raw > RANK_TOL * np.maximum(w_raw[:, -1:], 1e-300), axis=-1)
    pairs, N_ij = _pairs(rows, cols, blocks)
    S, ls_raw = _tried_instead(pairs, N_ij, blocks, D)
    refined: list[tuple[float, float] | None] = [None] * len(rows)
    if acc:  # the stated entries are random effects: they take a share of i's information
        D, S, post = _stated_system(rows, pairs, blocks, acc, D, S, stated_cov)
        sd = np.sqrt(np.clip(np.diagonal(post, axis1=-2, axis2=-1), 0, None))
        refined = [None if np.isnan(v[0]) else (float(max(v[0], v[1])), float(v[2])) for v in sd]
    inv = _pinv_stack(D)
    w = np.linalg.eigvalsh(_with_accuracy(D, Sig))
    lam = w[:, 0].copy()
    alike: list[str | None] = [None] * len(rows)
    if pairs:
        r_ = np.array([r for r, _ in pairs])
        ls = np.linalg.eigvalsh(_with_accuracy(S, Sig[r_]))[:, 0]
        ls = np.where(ls_raw > RANK_TOL * w_raw[r_, -1], ls, 0.0)  # a pair only seen together: zero, not rounding
        ends = np.flatnonzero(np.diff(r_, append=-1))  # pairs come row by row, each row's in its order
        for start, end in zip(np.r_[0, ends[:-1] + 1], ends + 1, strict=True):
            k = start + int(np.argmin(ls[start:end]))  # the first least
            if ls[k] < lam[r_[k]]:
                lam[r_[k]], alike[r_[k]] = ls[k], pairs[k][1]
    limit = [(limits or {}).get(i, 0.0) for i in rows]
    out = []
    for r, lid in enumerate(rows):
        if not np.any(D[r]):
            out.append(EntryCheck(lid, np.inf, np.full(3, np.inf), limit_m=limit[r], refined_m=refined[r]))
            continue
        sigma = np.sqrt(np.clip(np.diag(inv[r]), 0, None)) if full[r] else np.full(3, np.inf)
        resolvable = float(np.sqrt(lam_req / lam[r])) if lam[r] > 0 else np.inf
        detectable = float(np.sqrt(lam_req / w[r, 0])) if w[r, 0] > 0 else np.inf
        ok = bool(resolvable <= params.resolve_m and np.max(sigma) <= PLACE_MAX_SIGMA_M)
        out.append(EntryCheck(lid, resolvable, sigma, alike[r], ok, detectable, limit[r], refined[r]))
    return out


def _pairs(rows: Sequence[str], cols: Sequence[str] | Mapping[str, Sequence[str]], blocks: Blocks | _Sum
           ) -> tuple[list[tuple[int, str]], np.ndarray]:
    """(row index, j) for each entry j tried against a row that shares a pose with it (N_ij not zero: any
    other j takes none of i's information), row by row in the columns' order; and their N_ij."""
    pairs, N_ij = [], []
    for r, i in enumerate(rows):
        for j in (cols.get(i, ()) if isinstance(cols, Mapping) else cols):
            b = blocks.get((i, j)) if j != i else None
            if b is not None:
                pairs.append((r, j))
                N_ij.append(b)
    return pairs, np.array(N_ij).reshape(-1, 3, 3)


def _tried_instead(pairs: list[tuple[int, str]], N_ij: np.ndarray, blocks: Blocks | _Sum, D: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Each pair's S = D_i - N_ij N_jj^+ N_ji, what is left of i's information when j's offset absorbs what it
    can (the map taken as exact), and its least eigenvalue (rank: a pair only seen together)."""
    if not pairs:
        return np.zeros((0, 3, 3)), np.zeros(0)
    js = list(dict.fromkeys(j for _, j in pairs))
    P = _pinv_stack(np.array([blocks.get((j, j)) for j in js]))
    at = {j: k for k, j in enumerate(js)}
    r_, k_ = np.array([r for r, _ in pairs]), np.array([at[j] for _, j in pairs])
    S = D[r_] - N_ij @ P[k_] @ N_ij.swapaxes(-1, -2)
    return S, np.linalg.eigvalsh(S)[:, 0]


def _stated_system(rows: Sequence[str], pairs: list[tuple[int, str]], blocks: Blocks | _Sum,
                   acc: dict[str, np.ndarray], D: np.ndarray, S: np.ndarray,
                   stated_cov: tuple[list[str], np.ndarray] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """D and S (one per pair, (row index, j)) when every entry that states its accuracy is a random effect
    (prior precision P = Sigma^-1), as in the audit's whole system, and entry j, tried instead, is free: i's
    information left after all the others are eliminated. One inverse C = (N + P)^-1 over the stated entries
    serves every row: D_i = C_ii^-1 - P_i, and freeing j takes C_ii^-1 C_ij (Sigma_j - C_jj + C_ji C_ii^-1
    C_ij)^+ C_ji C_ii^-1 more (Woodbury). Pairs with an entry taken as exact are eliminated directly. Third:
    each row's posterior covariance, what the refined map states (`audit.Audit.refined_map`; the stated one
    where unseen, NaN where the entry states none). `stated_cov`: (ids, C over them) when known (`_Design`):
    every stated entry seen among the rows and pairs, and only those need be there."""
    everyone = [u for u in acc if blocks.get((u, u)) is not None]  # the stated entries seen
    D = D.copy()
    post = np.stack([acc.get(i, np.full((3, 3), np.nan)) for i in rows]) if rows else np.zeros((0, 3, 3))
    if not everyone:
        return D, S, post
    U, C = stated_cov if stated_cov is not None else (everyone, _stated_covariance(everyone, blocks, acc))
    at = {u: k for k, u in enumerate(U)}
    H = np.zeros_like(D)
    mine = [r for r, i in enumerate(rows) if i in at]
    if mine:
        k = [at[rows[r]] for r in mine]
        post[mine] = C[k, k]
        H[mine] = np.linalg.inv(post[mine])
        D[mine] = H[mine] - np.linalg.inv(np.stack([acc[rows[r]] for r in mine]))
    for r, i in enumerate(rows):
        if i not in at and blocks.get((i, i)) is not None:
            D[r] = _eliminated_info(i, everyone, set(), blocks, acc)
    if not pairs:
        return D, S, post
    S = np.zeros((len(pairs), 3, 3))
    fast = [k for k, (r, j) in enumerate(pairs) if rows[r] in at and j in at]
    if fast:
        r_ = np.array([pairs[k][0] for k in fast])
        iu, ju = np.array([at[rows[r]] for r in r_]), np.array([at[pairs[k][1]] for k in fast])
        Hi, Cij, Cjj = H[r_], C[iu, ju], C[ju, ju]
        Sig = np.stack([acc[pairs[k][1]] for k in fast])
        G = Hi @ Cij
        M = Sig - Cjj + Cij.swapaxes(-1, -2) @ G
        S[fast] = D[r_] - G @ _pinv_stack(0.5 * (M + M.swapaxes(-1, -2))) @ G.swapaxes(-1, -2)
    for k in sorted(set(range(len(pairs))) - set(fast)):
        (r, j), i = pairs[k], rows[pairs[k][0]]
        others = [u for u in everyone if u != i] + ([] if j in at else [j])
        S[k] = _eliminated_info(i, others, {j}, blocks, acc)
    return D, S, post


def _stated_covariance(U: list[str], blocks: Blocks | _Sum, acc: dict[str, np.ndarray]) -> np.ndarray:
    """(N + P)^-1 over the stated entries U, each with its prior precision, as blocks [a, b] (3x3 each)."""
    n = len(U)
    at = {u: k for k, u in enumerate(U)}
    A = np.zeros((3 * n, 3 * n))
    for (a, b), v in blocks.items():
        if a in at and b in at:
            A[3 * at[a]:3 * at[a] + 3, 3 * at[b]:3 * at[b] + 3] += v
    for u, k in at.items():
        A[3 * k:3 * k + 3, 3 * k:3 * k + 3] += np.linalg.inv(acc[u])
    C = np.linalg.inv(0.5 * (A + A.T))
    return C.reshape(n, 3, n, 3).transpose(0, 2, 1, 3)


def _eliminated_info(i: str, others: list[str], free: set[str], blocks: Blocks | _Sum,
                     acc: dict[str, np.ndarray]) -> np.ndarray:
    """N_ii - N_io (N_oo + P_o)^+ N_oi: entry i's information with the `others` eliminated, each with its prior
    precision P (none for those in `free`, nor for those that state no accuracy)."""
    z3 = np.zeros((3, 3))
    B = np.hstack([_block(blocks, (i, j), z3) for j in others])
    A = np.block([[_block(blocks, (a, b), z3) for b in others] for a in others])
    for k, j in enumerate(others):
        if j not in free and j in acc:
            A[3 * k:3 * k + 3, 3 * k:3 * k + 3] += np.linalg.inv(acc[j])
    return _block(blocks, (i, i), z3) - B @ _pinv_stack(A[None])[0] @ B.T


def _with_accuracy(M: np.ndarray, Sig: np.ndarray) -> np.ndarray:
    """Information M (a stack of 3x3) about an offset that also carries a random error of covariance Sig:
    (M^-1 + Sig)^-1 = M (I + Sig M)^-1, which keeps M's null space (a pair only seen together stays so)."""
    if not np.any(Sig):
        return M
    Sig = np.broadcast_to(Sig, M.shape)
    X = np.linalg.solve(np.eye(3) + M @ Sig, M)  # (I + M Sig)^-1 M, the same matrix transposed
    return 0.5 * (X + X.swapaxes(-1, -2))


def map_accuracy(lum_map: LuminaireMap) -> dict[str, np.ndarray]:
    """The covariance of each entry that states its accuracy (`Luminaire.sigma_m`): diag(h^2, h^2, v^2), the
    inverse of the audit's prior precision (`audit._priors`, whose rule it keeps: an entry that states none is
    exact and left out)."""
    return {lid: np.linalg.inv(P) for lid, P in _priors(lum_map, list(lum_map.luminaires)).items()}


def _block(blocks: Blocks | _Sum, key: tuple[str, str], zero: np.ndarray) -> np.ndarray:
    """A normal block, zero where the survey has none."""
    b = blocks.get(key)
    return zero if b is None else b


def _pinv_stack(N: np.ndarray) -> np.ndarray:
    """`audit._pinv` of a stack of normal matrices (K, 3, 3), by the same rank rule."""
    w, V = np.linalg.eigh(N)
    keep = w > RANK_TOL * np.maximum(w.max(axis=-1, keepdims=True), 1e-300)
    return (V * np.where(keep, 1 / np.where(keep, w, 1.0), 0.0)[:, None, :]) @ V.transpose(0, 2, 1)


def _progress(check: EntryCheck, params: PlanParams) -> float:
    """How far an entry is towards the target, in [0, 1] (as information, so squared shares): half for being
    named and placed (its own information), half for being told apart from every other entry."""
    if not np.all(np.isfinite(check.sigma_m)):
        return 0.0
    place = (PLACE_MAX_SIGMA_M / float(np.max(check.sigma_m))) ** 2
    target = check.target_m(params.resolve_m)
    named = min(1.0, place, (target / check.detectable_m) ** 2)
    apart = min(1.0, (target / check.resolvable_m) ** 2) if np.isfinite(check.resolvable_m) else 0.0
    return 0.5 * (named + apart)


ROWS_STEP = 10  # a pose's luminaires are simulated at their rows rounded down to this (one trial set a step,
# with the settings of the first luminaire there: IDs change the chips, not how many windows hold them)


def fringe_captures(plan: SurveyPlan, lum_map: LuminaireMap, model, schedule: tuple,  # noqa: ANN001 - CameraModel
                    pairs: int) -> list[int | None]:
    """Per pose of `plan` (on `lum_map`, camera `model`), the fringe captures (its pairs' included) that name every
    luminaire it counts on in 99 % of trials on this schedule (`receiver.naming`); None where MAX_CAPTURES do not, or a
    luminaire cannot be a provisioned one."""
    from arclight.receiver.codebook import Codebook, settings_from_map
    from arclight.receiver.naming import captures_needed

    burst, chunk, rate, record = schedule
    sent = {str(s.id): replace(s, rate=rate) for s in settings_from_map(lum_map, burst, chunk, record)[0]}
    book, known = Codebook.for_site(lum_map, schedule), {}  # known: rows step -> captures
    out: list[int | None] = []
    for q in plan.poses:
        need = []
        for lid, rows in rows_spanned(model.intrinsics, lum_map, q).items():
            key = int(rows // ROWS_STEP) * ROWS_STEP
            if lid not in sent:
                need.append(None)
                continue
            if key not in known:
                known[key] = captures_needed(sent[lid], key, model.shutter, True, book, pairs=pairs)
            need.append(known[key])
        out.append(None if any(n is None for n in need) else max(need))
    return out


MAX_ROWS = 1280  # a luminaire spanning more is nearer than a survey stands (on S2, a 15 cm lamp 0.7 m off)


def schedule_min_rows(lum_map: LuminaireMap, model, schedule: tuple, pairs: int) -> int | None:  # noqa: ANN001
    """The fewest image rows (a multiple of ROWS_STEP) at which the map's first controller luminaire is named
    within MAX_CAPTURES fringe captures on `schedule` in 99 % of trials, as `fringe_captures` asks of a pose
    (camera `model`'s shutter); by bisection, more rows never needing more captures. None when MAX_ROWS do not,
    or no luminaire of the map can be a provisioned one."""
    from arclight.receiver.codebook import Codebook, settings_from_map
    from arclight.receiver.naming import captures_needed

    burst, chunk, rate, record = schedule
    sent = settings_from_map(lum_map, burst, chunk, record)[0]
    if not sent:
        return None
    s, book = replace(sent[0], rate=rate), Codebook.for_site(lum_map, schedule)

    def named(k: int) -> bool:
        return captures_needed(s, k * ROWS_STEP, model.shutter, True, book, pairs=pairs) is not None

    lo, hi = 0, MAX_ROWS // ROWS_STEP  # not named at lo (no rows), named at hi
    if not named(hi):
        return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if named(mid) else (mid, hi)
    return hi * ROWS_STEP


# --- candidate poses -------------------------------------------------------------------------------------


def pose_blocks(camera: Camera, lum_map: LuminaireMap, R: np.ndarray, t: np.ndarray, ids: Sequence[str],
                params: PlanParams) -> Blocks:
    """The normal blocks one pose adds: its expected observations (whole outlines and named points, noise
    free) at the declared noise and model error, the pose eliminated."""
    from arclight.positioning.ml import Problem

    obs = expected_observations(camera, lum_map, R, t, ids, params)
    problem = Problem(obs, lum_map, list(ids), use_points=True)
    _, J = problem.jacobian(R, t)
    Jw = J * np.sqrt(_model_weights(problem, 1.0, params.audit.integrity))[:, None]
    blocks: Blocks = {}
    add_blocks(blocks, responses(Jw, np.linalg.inv(Jw.T @ Jw), row_luminaires(*_groups(problem, obs))))
    return blocks


def sum_blocks(total: Blocks, extra: Blocks) -> None:
    """Add one pose's normal blocks into a survey's, in place."""
    for key, v in extra.items():
        total[key] = total[key] + v if key in total else v


def survey_blocks(camera: Camera, lum_map: LuminaireMap, poses: Iterable[PlannedPose], params: PlanParams) -> Blocks:
    """The summed normal blocks of a survey taken at these planned poses."""
    total: Blocks = {}
    for q in poses:
        sum_blocks(total, pose_blocks(camera, lum_map, q.R_c_w, q.t_c_w, q.ids, params))
    return total


def expected_observations(camera: Camera, lum_map: LuminaireMap, R: np.ndarray, t: np.ndarray,
                          ids: Sequence[str], params: PlanParams) -> Observations:
    """What the receiver would deliver of these luminaires at this pose, without noise."""
    ang = 2 * np.pi * np.arange(params.n_rim) / params.n_rim
    lobs = []
    for lid in ids:
        lum = lum_map[lid]
        named = lum.points()
        pts = {k: camera.project(named[k], R, t) for k in params.points if k in named}
        lobs.append(LuminaireObservation(lid, camera.project(lum.rim(ang), R, t), pts, complete=True))
    return Observations(camera, tuple(lobs), pixel_sigma_px=params.pixel_sigma_px)


def rim_points(lum_map: LuminaireMap, n: int = 48) -> tuple[list[str], np.ndarray]:
    """The luminaires with an outline and n points of each one's rim (L, n, 3): what `whole_in_view` checks."""
    ids = [lid for lid, lum in lum_map.luminaires.items() if not lum.is_point]
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return ids, np.array([lum_map[lid].rim(ang) for lid in ids]).reshape(len(ids), n, 3)


def whole_in_view(camera: Camera, ids: list[str], rims: np.ndarray, R: np.ndarray, t: np.ndarray,
                  margin_px: float, min_rows: float = 0.0) -> list[str]:
    """Those of the luminaires (`rim_points`) whose whole rim is in front of the camera and inside the image
    with the margin, and spans at least `min_rows` image rows (what the receiver needs for an ID)."""
    P_c = camera.world_to_camera(rims, R, t)
    front = np.flatnonzero(np.all(P_c[..., 2] > 1e-3, axis=1))
    if not front.size:
        return []
    uv = camera.project_camera(P_c[front].reshape(-1, 3))  # every rim in front at once (a large site has hundreds)
    whole = np.all(camera.inside(uv, margin_px).reshape(len(front), -1), axis=1)
    if min_rows > 0:
        v = uv[:, 1].reshape(len(front), -1)
        whole &= v.max(axis=1) - v.min(axis=1) >= min_rows
    return [ids[k] for k in front[whole]]


def rows_spanned(camera: Camera, lum_map: LuminaireMap, pose: PlannedPose) -> dict[str, float]:
    """The image rows each luminaire a pose sees spans (a rolling shutter's rows: what its ID is read from)."""
    ids, rims = rim_points(lum_map)
    at = {lid: k for k, lid in enumerate(ids)}
    out = {}
    for lid in pose.ids:
        v = camera.project(rims[at[lid]], pose.R_c_w, pose.t_c_w)[:, 1]
        out[lid] = float(v.max() - v.min())
    return out


def aim_points(lum_map: LuminaireMap, reach_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Points to point the camera at, each with the direction its luminaires spread in: every luminaire's
    centre, the midpoint of every pair of neighbours and the centroid of every triangle of them within reach
    (neighbours: the edges of the centres' Delaunay triangulation; every pair when it has none)."""
    lums = [lum for lum in lum_map.luminaires.values() if not lum.is_point]
    C = np.array([np.asarray(lum.centre_m, float) for lum in lums]).reshape(-1, 3)
    pairs, triangles = _neighbours(C[:, :2])
    pairs = {(a, b) for a, b in pairs if np.linalg.norm(C[a] - C[b]) <= reach_m}
    out = [(c, np.array([1.0, 0, 0])) for c in C]
    out += [((C[a] + C[b]) / 2, C[b] - C[a]) for a, b in sorted(pairs)]
    for tri in triangles:
        if {(tri[0], tri[1]), (tri[0], tri[2]), (tri[1], tri[2])} <= pairs:
            P = C[list(tri)]
            out.append((P.mean(0), np.linalg.svd(P - P.mean(0))[2][0]))
    return out


def _neighbours(xy: np.ndarray) -> tuple[set[tuple[int, int]], list[tuple[int, int, int]]]:
    """Delaunay edges (i < j) and triangles (sorted) of points in the plane; every pair and no triangle when
    the points are fewer than four or all on a line."""
    from scipy.spatial import Delaunay, QhullError

    every = {(i, j) for i in range(len(xy)) for j in range(i + 1, len(xy))}
    if len(xy) < 4:
        return every, [tuple(range(3))] if len(xy) == 3 else []
    try:
        tri = Delaunay(xy)
    except QhullError:
        return every, []
    simplices = [tuple(sorted(int(v) for v in s)) for s in tri.simplices]
    edges = {(a, b) for t in simplices for a, b in ((t[0], t[1]), (t[0], t[2]), (t[1], t[2]))}
    return edges, simplices


def _rotation(axis: np.ndarray, x_hint: np.ndarray) -> np.ndarray | None:
    """R_c_w with optical axis `axis` and image +x as near `x_hint` as the axis allows (None if parallel)."""
    z = axis / np.linalg.norm(axis)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-6:
        return None
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def candidate_poses(camera: Camera, lum_map: LuminaireMap, params: PlanParams) -> list[PlannedPose]:
    """Poses pointing at each aim point from rings of tilts and azimuths at each height, the image's long
    side or a diagonal along the aim's spread; kept when two or more luminaires are whole in view."""
    half_diag = np.arctan(np.hypot(camera.width_px, camera.height_px) / 2 / camera.K[0, 0])
    top = max(float(lum.centre_m[2]) for lum in lum_map.luminaires.values())
    reach = 2 * (top - min(params.heights_m)) * np.tan(half_diag) * 1.05
    diag = np.arctan2(camera.height_px, camera.width_px)
    x0, y0, x1, y1 = params.standing_area(lum_map)
    ids, rims = rim_points(lum_map)
    out, seen = [], set()
    for aim, spread in aim_points(lum_map, reach):
        for h, tilt in itertools.product(params.heights_m, params.tilts_deg):
            if aim[2] - h <= 0.1 or (h <= FLOOR_M and tilt > 0):  # a phone on the floor lies level
                continue
            azs = [0.0] if tilt == 0 else 2 * np.pi * np.arange(params.azimuths) / params.azimuths
            for az in azs:
                lean = np.array([np.cos(az), np.sin(az), 0.0]) * np.tan(np.radians(tilt))
                t = aim - (aim[2] - h) * (lean + np.array([0, 0, 1.0]))
                if not (x0 <= t[0] <= x1 and y0 <= t[1] <= y1):
                    continue
                for roll in (0.0, diag, -diag):
                    c, s = np.cos(roll), np.sin(roll)
                    hint = c * spread + s * np.cross([0, 0, 1.0], spread)
                    R = _rotation(aim - t, hint)
                    if R is None:
                        continue
                    seen_ids = tuple(whole_in_view(camera, ids, rims, R, t, params.margin_px, params.min_rows))
                    roll_key = round(float(np.degrees(np.arctan2(R[1, 0], R[0, 0]))) / 15)
                    key = (seen_ids, tuple(np.round(t / DEDUPE_M)), roll_key)
                    if len(seen_ids) >= 2 and key not in seen:
                        seen.add(key)
                        out.append(PlannedPose(t, R, aim, seen_ids))
    return out


# --- the plan ---------------------------------------------------------------------------------------------


class _Design:
    """The survey's normal blocks so far, and each entry's check and progress, updated per added pose."""

    def __init__(self, ids: Sequence[str], prior: Blocks, params: PlanParams, n_tests: int,
                 accuracy: dict[str, np.ndarray], limits: dict[str, float] | None = None):
        self.ids, self.params, self.accuracy, self.limits = set(ids), params, accuracy, limits or {}
        self.lam_req = required_noncentrality(n_tests, params)
        self.blocks: Blocks = dict(prior)
        self.partners: dict[str, set[str]] = {}
        for a, b in self.blocks:
            self.partners.setdefault(a, set()).add(b)
        self.stated = {u: k for k, u in enumerate(accuracy)}  # C's order
        self.C = self._covariance()
        self.progress = {c.id: _progress(c, params) for c in self.checks().values()}

    def _covariance(self) -> np.ndarray | None:
        """(N + P)^-1 over the stated entries (all of them, in the accuracy's order) as blocks; None if none."""
        return _stated_covariance(list(self.accuracy), self.blocks, self.accuracy) if self.accuracy else None

    def _updated(self, extra: Blocks | None, need: list[str]) -> np.ndarray:
        """C over the stated entries `need` (in that order) with a candidate's blocks added (none: C there), by
        Woodbury: C_nn - C_nE (I + X C_EE)^-1 X C_En over the stated entries E the pose sees (X its blocks
        there), so a candidate costs what it touches, not a new inverse nor a whole C (a large site's is
        thousands wide)."""
        assert self.C is not None
        at_n = [self.stated[a] for a in need]
        C_nn = self.C[np.ix_(at_n, at_n)]
        seen = sorted({a for a, _ in extra or {} if a in self.stated}, key=self.stated.get)
        if not seen:
            return C_nn
        at = {a: k for k, a in enumerate(seen)}
        E = [self.stated[a] for a in seen]
        X = np.zeros((len(E), len(E), 3, 3))
        for (a, b), v in extra.items():
            if a in at and b in at:
                X[at[a], at[b]] += v
        n, m = len(need), len(E)
        X = X.transpose(0, 2, 1, 3).reshape(3 * m, 3 * m)
        C_nE = self.C[np.ix_(at_n, E)].transpose(0, 2, 1, 3).reshape(3 * n, 3 * m)
        C_EE = self.C[np.ix_(E, E)].transpose(0, 2, 1, 3).reshape(3 * m, 3 * m)
        K = np.linalg.solve(np.eye(3 * m) + X @ C_EE, X)
        C = C_nn.transpose(0, 2, 1, 3).reshape(3 * n, 3 * n) - C_nE @ K @ C_nE.T
        return C.reshape(n, 3, n, 3).transpose(0, 2, 1, 3)

    def _checks(self, rows: Sequence[str], blocks: Blocks | _Sum, extra: Blocks | None = None) -> list[EntryCheck]:
        """These entries' checks on these blocks, each tried against every entry it shares a pose with."""
        own = {a for a, _ in extra} if extra else set()
        cols = {a: sorted(self.partners.get(a, set()) | (own if a in own else set()), key=_id_order) for a in rows}
        cov = None
        if self.C is not None:  # C over the stated entries seen among these rows and columns
            near = set(rows).union(*cols.values())
            need = sorted((u for u in near if u in self.stated and blocks.get((u, u)) is not None),
                          key=self.stated.get)
            cov = (need, self._updated(extra, need))
        return entry_checks(list(rows), cols, blocks, self.lam_req, self.params, self.accuracy, self.limits, cov)

    def _affected(self, extra: Blocks) -> list[str]:
        """The entries whose check a pose's blocks change: its own and their partners'; on a stated map every
        entry's, through the chain of poses, so a gain counts those within two partners (beyond, they are small)."""
        return self.near(extra, self.hops)

    @property
    def hops(self) -> int:
        """How far from a pose's entries a gain counts (`_affected`)."""
        return 2 if self.accuracy else 1

    def near(self, extra: Blocks, hops: int) -> list[str]:
        """The entries within `hops` partners of a pose's entries."""
        return sorted(self._near({a for a, _ in extra}, hops), key=_id_order)

    def _near(self, entries: set[str], hops: int) -> set[str]:
        """The entries within `hops` partners of these, unordered."""
        for _ in range(hops):
            entries = entries | {b for a in entries for b in self.partners.get(a, ())}
        return entries & self.ids

    def bound(self, ids: Iterable[str]) -> float:
        """The most a pose that sees these entries can gain: what its rows short of the target still miss (a row
        at the target can only stay or lose, `_open`). A stale gain is no bound (the value is not submodular);
        this is, and it needs no blocks."""
        return sum(1.0 - p for r in self._near(set(ids), self.hops) if (p := self.progress[r]) < 1.0)

    def gain(self, extra: Blocks) -> float:
        """How much adding these blocks raises the summed progress."""
        rows = self._open(self._affected(extra), extra)
        if not rows:
            return 0.0
        new = self._checks(rows, _Sum(self.blocks, extra), extra)
        return sum(_progress(c, self.params) - self.progress[c.id] for c in new)

    def _open(self, rows: list[str], extra: Blocks) -> list[str]:
        """The rows whose progress a pose can change: those short of the target, and those at it that the pose
        gives a partner they had none with (a new entry tried instead). More data only adds to an entry's
        information with the same entries tried, so one at the target otherwise stays there (its gain is 0)."""
        own = {a for a, _ in extra}
        return [r for r in rows if self.progress[r] < 1.0 or (r in own and not own <= self.partners.get(r, set()))]

    def add(self, extra: Blocks) -> None:
        """Take a pose into the survey."""
        sum_blocks(self.blocks, extra)
        for a, b in extra:
            self.partners.setdefault(a, set()).add(b)
        self.C = self._covariance()
        rows = sorted(self.ids, key=_id_order) if self.accuracy else self._affected(extra)
        for c in self._checks(rows, self.blocks):
            self.progress[c.id] = _progress(c, self.params)

    def checks(self) -> dict[str, EntryCheck]:
        """Every entry's check, in map order."""
        rows = sorted(self.ids, key=_id_order)
        return {c.id: c for c in self._checks(rows, self.blocks)} if rows else {}


class _Sum:
    """Two block sets added, looked up without copying either (a candidate's gain is asked often)."""

    def __init__(self, a: Blocks, b: Blocks):
        self.a, self.b = a, b

    def get(self, key: tuple[str, str]) -> np.ndarray | None:
        """The summed block, None when neither has it."""
        x, y = self.a.get(key), self.b.get(key)
        return y if x is None else x if y is None else x + y

    def items(self) -> Iterable[tuple[tuple[str, str], np.ndarray]]:
        """Both sets' blocks, a key twice where both have it (to be summed, as a dense system does)."""
        yield from self.a.items()
        yield from self.b.items()


def _id_order(lid: str) -> tuple:
    """Numeric IDs in number order, others after them by name."""
    return (0, int(lid), "") if lid.isdigit() else (1, 0, lid)


def plan_survey(lum_map: LuminaireMap, camera: Camera, params: PlanParams = PlanParams(),
                prior: Blocks | None = None, progress: bool = False, jobs: int = 1) -> SurveyPlan:
    """Poses to capture (in order) until every entry is named and told apart at params.resolve_m with
    params.power, or no candidate helps any more, or params.max_poses; `prior`: the normal blocks of a
    survey already taken (the plan then adds to it); `progress`: bars over the candidates and the plan (a large
    site has tens of thousands); `jobs`: processes evaluating the candidates (the plan is the same for any)."""
    from arclight.positioning.survey_pool import Pool, usable_jobs

    cands = candidate_poses(camera, lum_map, params)
    ids = [lid for lid, lum in lum_map.luminaires.items() if not lum.is_point]
    accuracy, n_tests = map_accuracy(lum_map), audit_tests(lum_map)

    def blocks_of(k: int) -> Blocks:
        c = cands[k]
        return pose_blocks(camera, lum_map, c.R_c_w, c.t_c_w, c.ids, params)

    def design_of(limits: dict[str, float]) -> _Design:
        return _Design(ids, prior or {}, params, n_tests, accuracy, limits)

    jobs = usable_jobs(jobs, len(cands))
    with Pool(jobs, len(cands), blocks_of, design_of) if jobs > 1 else _Local(len(cands), blocks_of) as ev:
        limits: dict[str, float] = {}
        if accuracy:
            with _bar("candidate poses, the limits", len(cands), progress) as bar:
                limits = _limits(ids, prior or {}, ev.all_blocks(bar.update), params, n_tests, accuracy)
        design = design_of(limits)
        ev.start(limits, design)
        chosen = _greedy(design, ev, cands, params, progress)
    return SurveyPlan(tuple(cands[k] for k in chosen), design.checks(), params, len(cands))


def _greedy(design: _Design, ev: _Local, cands: Sequence[PlannedPose], params: PlanParams,
            progress: bool) -> list[int]:
    """The candidates taken, in order: greedily, each time the one of the largest gain (ties to the first,
    `_best`), and after it the gains of the poses that see an entry near the one taken are stale (within two
    partners on an exact map: no other's inputs change; four on a stated one, where a gain's rows reach two
    partners and the pose changes those within two most: beyond, only through the stated entries' C, a little).
    Not lazily (a stale gain as a bound): a pose's gain grows once another has named the entries it tells apart.
    Each candidate is taken once: the same pose again would promise independent noise where the receiver's own
    errors at that geometry repeat (more captures at a pose are its captures' business, `fringe_captures`)."""
    n = len(cands)
    g, fresh, taken = np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    sees = [set(c.ids) for c in cands]
    chosen: list[int] = []
    with _PlanBar(design, progress) as bar:
        while n and len(chosen) < params.max_poses and min(design.progress.values(), default=1.0) < 1.0:
            k = _best(g, fresh, design, ev, cands, bar)
            if k < 0 or g[k] <= _worth(design):
                break
            extra = ev.blocks(k)
            design.add(extra)
            ev.add(k)
            chosen.append(k)
            taken[k] = True
            fresh[_stale(design, extra, sees)] = False
            fresh[taken], g[taken] = True, -np.inf
            bar.taken(len(chosen))
    return chosen


def _stale(design: _Design, extra: Blocks, sees: Sequence[set[str]]) -> list[int]:
    """The candidates whose gain a pose just taken (`extra`, added to `design`) can change: those that see an
    entry within twice a gain's reach of the pose's entries (a gain's rows reach `hops`, the pose's changes too:
    a row between them is tried against both)."""
    near = set(design.near(extra, 2 * design.hops))
    return [q for q, ids in enumerate(sees) if ids & near]


def _best(g: np.ndarray, fresh: np.ndarray, design: _Design, ev: _Local, cands: Sequence[PlannedPose],
          bar: _PlanBar) -> int:
    """The candidate of the largest gain, ties (GAIN_TIE) to the first, or -1 when none can be worth taking:
    the stale gains (`fresh` False) are evaluated anew in the order of their bound (`_Design.bound`) until no
    bound left reaches the best gain, or `_worth` (most candidates of a large site are then never evaluated, in
    any round; one whose bound ranks below `_worth` can neither be taken nor tie with one that can). `g`,
    `fresh` are updated."""
    stale = np.flatnonzero(~fresh)
    by_ids: dict[tuple[str, ...], float] = {}
    ub = np.array([by_ids[c] if (c := cands[q].ids) in by_ids else by_ids.setdefault(c, design.bound(c))
                   for q in stale])
    order = np.argsort(-ub, kind="stable")
    stale, tiers = stale[order], _tier(ub[order])
    best = float(np.max(_tier(g[fresh]))) if fresh.any() else -np.inf
    need = max(best, float(_tier(_worth(design))))
    i = 0
    while i < len(stale) and tiers[i] >= need:
        batch = stale[i:i + EVAL_BATCH][tiers[i:i + EVAL_BATCH] >= need]
        g[batch] = ev.gains(batch.tolist())
        fresh[batch] = True
        need = max(need, float(np.max(_tier(g[batch]))))
        bar.evaluated(len(batch))
        i += len(batch)
    rank = np.where(fresh, -_tier(g), np.inf)  # a pose taken has gain -inf: rank inf, as one not evaluated
    return int(np.argmin(rank)) if np.isfinite(rank).any() else -1


def _bar(desc: str, total: int, enabled: bool):  # noqa: ANN202 - a tqdm bar
    """A progress bar over the candidates."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="pose", disable=not enabled, mininterval=0.5)


class KeptBlocks:
    """Candidates' normal blocks by index, kept packed up to `room` bytes, else computed again (a large site's
    fill GBs)."""

    def __init__(self, blocks_of: Callable[[int], Blocks], room: float):
        self.blocks_of, self.room = blocks_of, room
        self.kept: dict[int, tuple[list[str], np.ndarray] | Blocks] = {}

    def __call__(self, k: int) -> Blocks:
        """Candidate k's normal blocks."""
        if k in self.kept:
            return _unpacked(self.kept[k])
        out = self.blocks_of(k)
        self._keep(k, out)
        return out

    def packed(self, k: int) -> tuple[list[str], np.ndarray] | Blocks:
        """Candidate k's normal blocks packed (`_packed`), as kept or computed now (for a worker to send)."""
        return self.kept[k] if k in self.kept else self._keep(k, self.blocks_of(k))

    def _keep(self, k: int, out: Blocks) -> tuple[list[str], np.ndarray] | Blocks:
        """`out` packed, kept when there is room for it."""
        packed = _packed(out)
        size = packed[1].nbytes if isinstance(packed, tuple) else 200 * len(out)
        if size <= self.room:
            self.kept[k], self.room = packed, self.room - size
        return packed


class _Local:
    """The candidates' evaluations in the plan's own process (`survey_pool.Pool`: the same on several), their
    normal blocks kept up to CACHE_BYTES."""

    def __init__(self, n_candidates: int, blocks_of: Callable[[int], Blocks]):
        self.n, self.blocks = n_candidates, KeptBlocks(blocks_of, CACHE_BYTES)
        self.design: _Design | None = None

    def __enter__(self) -> _Local:
        return self

    def __exit__(self, *exc: object) -> None:
        pass

    def all_blocks(self, done: Callable[[int], None]) -> Iterator[Blocks]:
        """Every candidate's blocks, in order."""
        for k in range(self.n):
            yield self.blocks(k)
            done(1)

    def start(self, limits: dict[str, float], design: _Design) -> None:
        """The design the gains are of (the plan's own)."""
        self.design = design

    def gains(self, ks: Sequence[int]) -> list[float]:
        """These candidates' gains on the design as it is."""
        return [self.design.gain(self.blocks(k)) for k in ks]

    def add(self, k: int) -> None:
        """Nothing: the design is the plan's, which took the pose."""


class _PlanBar:
    """The greedy loop's progress bar: the entries' summed progress towards the target (each entry counts 1),
    the poses taken and the gains evaluated (a large site's loop runs for minutes with no other sign)."""

    def __init__(self, design: _Design, enabled: bool):
        from tqdm import tqdm

        self.design, self.poses, self.gains, self.shown = design, 0, 0, 0
        self.bar = tqdm(total=float(len(design.progress)), desc="the plan, entries towards the target",
                        unit="entry", disable=not enabled, mininterval=0.5,
                        bar_format="{desc}: {n:.1f}/{total:.0f} |{bar}| {elapsed}{postfix}")
        self._show()

    def __enter__(self) -> _PlanBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self._show()
        self.bar.close()

    def _show(self) -> None:
        self.bar.n = float(sum(self.design.progress.values()))
        self.bar.set_postfix_str(f"poses taken: {self.poses}, gains evaluated: {self.gains}", refresh=False)
        self.bar.refresh()
        self.shown = self.gains

    def evaluated(self, n: int) -> None:
        """Gains evaluated (shown every 100 or so)."""
        self.gains += n
        if self.gains >= self.shown + 100:
            self._show()

    def taken(self, poses: int) -> None:
        """A pose taken."""
        self.poses = poses
        self._show()


def _packed(blocks: Blocks) -> tuple[list[str], np.ndarray] | Blocks:
    """A pose's blocks as (ids, one (m, m, 3, 3) array) when they are every pair of its m entries, 3x3 each (a
    pose's always are): a fifth of the dict's memory, so a large site's candidates stay kept."""
    ids = list(dict.fromkeys(a for a, _ in blocks))
    if len(blocks) != len(ids) ** 2 or any(v.shape != (3, 3) for v in blocks.values()):
        return blocks
    return ids, np.array([[blocks[(a, b)] for b in ids] for a in ids])


def _unpacked(kept: tuple[list[str], np.ndarray] | Blocks) -> Blocks:
    """The blocks `_packed` kept, as a dict again (views into its array)."""
    if not isinstance(kept, tuple):
        return kept
    ids, A = kept
    return {(a, b): A[m, n] for m, a in enumerate(ids) for n, b in enumerate(ids)}


def _limits(ids: Sequence[str], prior: Blocks, candidates: Iterable[Blocks], params: PlanParams, n_tests: int,
            accuracy: dict[str, np.ndarray]) -> dict[str, float]:
    """Each entry's limit on a map that states its accuracy: what it resolves when every candidate (and the
    survey already taken) is taken so often (LIMIT_RATIO) that the stated accuracies alone remain."""
    total: Blocks = dict(prior)
    for extra in candidates:
        sum_blocks(total, extra)
    w = np.concatenate([np.linalg.eigvalsh(v) for (a, b), v in total.items() if a == b] or [np.ones(1)])
    weakest = float(np.min(w[w > RANK_TOL * w.max()])) if w.max() > 0 else 1.0
    precision = max(float(np.linalg.eigvalsh(np.linalg.inv(S))[-1]) for S in accuracy.values())
    scale = LIMIT_RATIO * precision / weakest
    design = _Design(ids, {k: scale * v for k, v in total.items()}, params, n_tests, accuracy)
    return {lid: c.resolvable_m for lid, c in design.checks().items()}


def _worth(design: _Design) -> float:
    """The gain a pose must beat to be taken: MIN_GAIN, or near the target CLOSE_SHARE of the progress still
    missing (progress is capped at the target, so no pose can gain more than what is missing)."""
    return min(MIN_GAIN, CLOSE_SHARE * sum(1.0 - v for v in design.progress.values()))


def _tier(gain: float | np.ndarray) -> float | np.ndarray:
    """Gains in whole GAIN_TIEs: equal tiers are a tie, taken by the lower index (`_best`)."""
    return np.round(np.asarray(gain) / GAIN_TIE)


def _rank(gain: float) -> float:
    """A candidate's place in the greedy choice: the gain, less first, ties (GAIN_TIE) to the lower index."""
    return -float(_tier(gain)) * GAIN_TIE


def next_poses(audit, lum_map: LuminaireMap, camera: Camera, params: PlanParams = PlanParams(),  # noqa: ANN001
               progress: bool = False, jobs: int = 1) -> SurveyPlan:
    """The poses to add to an audited survey (`audit.Audit`) until every entry is named and told apart at the
    target: its normal blocks are the plan's prior and its pixel noise the candidates' (an ambiguous pair gets
    the poses that bridge it, an entry not seen those that see it)."""
    sigma = audit.noise_px if audit.noise_px > 0 else params.pixel_sigma_px
    return plan_survey(lum_map, camera, replace(params, pixel_sigma_px=sigma), prior=audit.blocks,
                       progress=progress, jobs=jobs)
