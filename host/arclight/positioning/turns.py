"""A phone's turn during each capture, from the luminaires' rims and the map: rolling-shutter pose estimation
for captures no gyroscope reading came with.

A camera that turns at w (rad/s, camera frame) during its readout sees a rim point of row time dt (from the
capture's middle read row, `Shutter.from_middle_s`) turned by w dt: a hand's tremor of 3 deg/s moves the
lamps at the top of an S2 frame (read 16 ms before those at the bottom) 2.5 px against them, 50 times the
rims' noise, so a still model refuses the fix (integrity: "check the map entries"). Rims alone cannot tell a
turn (an ellipse sheared is an ellipse): the map's lamps can, since their images must agree with one pose.

The estimate is the joint maximum-likelihood fit of the pose, each long capture's orientation about the
captures' mean (a hand's jitter between captures) and each one's turn rate, over every rim point of every
luminaire of each capture (the ML estimator's second-order conic distance, `ml.Problem`), with Gaussian
priors on offsets and rates. The turns are taken only when they explain the rims significantly better than a
still camera does (a likelihood-ratio test at TURN_TEST_P, 3 degrees of freedom an offset and a rate), and
when their mean is what the captures' orientations drift by (`TurnEstimate.plausible`): a wrong map entry is
not taken for a turn.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from arclight.geometry.rotations import rotate_by_rotvecs
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations

TURN_PRIOR_DPS = 20.0  # 1-sigma per axis of a capture's turn rate about the captures' mean (tremor, framing)
MEAN_TURN_PRIOR_DPS = 2.0  # ... of the captures' mean rate: a pose held for its captures turns little on average
TURN_ACCEL_PRIOR_DPS2 = 1000.0  # 1-sigma per axis of a rate's change (a 10 Hz tremor's at 10 deg/s: 630)
OFFSET_PRIOR_DEG = 0.5  # 1-sigma per axis of a capture's orientation about the captures' mean (a hand's jitter)
MAX_UNEXPLAINED_TURN_DPS = 8.0  # a mean turn the drift of the orientations does not show: a 10 deg/s tremor's
TURN_TEST_P = 1e-3  # false-alarm probability of the test that takes the turns (a still phone's captures)
MIN_RIM_POINTS = 30  # a capture's rim of a luminaire enters the estimate with at least this many points
MAX_ALIGNED_DEG = 4 * OFFSET_PRIOR_DEG  # captures whose views of a luminaire are further apart are of two poses
STILL_RIM_PX = 0.05  # long captures whose rims' centres agree within this are still with each other: S2's
# still phone's agree within 0.004 px; a 1 deg/s tremor moves them 0.1-1.3 px from one pair to the next


@dataclass(frozen=True)
class CaptureRim:
    """One luminaire's rim in one long capture: ideal pixels, each point's time from the middle read row, the
    rim's noise, and whether a gyroscope reading corrected it already (its rate is then not estimated)."""

    luminaire_id: str
    capture: int
    points_px: np.ndarray
    dt_s: np.ndarray
    rms_px: float  # the points' scatter about their own ellipse: the rim's noise
    gyro: bool = False
    t_s: float = 0.0  # the capture's time (its first row's), to tell a steady turn from a wrong map entry
    centre_px: np.ndarray | None = None  # the centre of the rim's own ellipse, to tell still captures cheaply


@dataclass(frozen=True)
class TurnEstimate:
    """Each capture's orientation about the captures' mean (rotation vector, camera frame) and, where no
    gyroscope read it, turn rate (rad/s, camera frame); and the test that decides whether to take them."""

    offset_rad: dict[int, np.ndarray]
    omega_radps: dict[int, np.ndarray]
    accel_radps2: dict[int, np.ndarray]  # each turning capture's change of rate over its readout
    chi2_still: float  # the rims' whitened cost with a still camera (pose refitted)
    chi2_turning: float  # ... with each capture's own orientation and turn
    threshold: float  # the cost drop that a still camera exceeds with probability TURN_TEST_P
    unexplained_dps: float = 0.0  # the captures' mean turn beyond what their orientations' drift shows

    @property
    def significant(self) -> bool:
        """The turns explain the rims better than chance: take them."""
        return self.chi2_still - self.chi2_turning > self.threshold

    @property
    def plausible(self) -> bool:
        """The turns are a hand's: their mean is what the captures' orientations drift by (within a tremor's
        MAX_UNEXPLAINED_TURN_DPS). A wrong map entry is the same in every capture, so a fit can only take it
        for a mean turn, which the captures' orientations, measured against each other, do not show."""
        return self.unexplained_dps <= MAX_UNEXPLAINED_TURN_DPS

    def rates_dps(self) -> dict[int, float]:
        """Each capture's estimated turn rate (deg/s), for the report."""
        return {k: float(np.degrees(np.linalg.norm(w))) for k, w in self.omega_radps.items()}


class _TurnProblem:
    """Whitened rim residuals of x = (world rotation increment, position, an orientation offset a capture, a
    turn rate a capture without gyroscope) and the priors on offsets and rates (linear in x)."""

    def __init__(self, rims: list[CaptureRim], camera: object, lum_map: LuminaireMap, sigma_px: float,
                 R0: np.ndarray) -> None:
        from arclight.positioning.ml import Problem

        obs = Observations(camera, tuple(LuminaireObservation(r.luminaire_id, r.points_px) for r in rims),
                           pixel_sigma_px=sigma_px)
        self.problem = Problem(obs, lum_map, sorted({r.luminaire_id for r in rims}), use_points=False)
        self.captures = sorted({r.capture for r in rims})
        self.turning = sorted({r.capture for r in rims if not r.gyro})
        slot, tslot = {k: i for i, k in enumerate(self.captures)}, {k: i for i, k in enumerate(self.turning)}
        self.slot = np.concatenate([np.full(len(r.points_px), slot[r.capture]) for r in rims])
        self.tslot = np.concatenate([np.full(len(r.points_px), tslot.get(r.capture, -1)) for r in rims])
        self.dt = np.concatenate([r.dt_s for r in rims])
        self.K = camera.K  # type: ignore[attr-defined]
        pts = np.concatenate([r.points_px for r in rims])
        self.rays = np.column_stack([(pts[:, 0] - self.K[0, 2]) / self.K[0, 0],
                                     (pts[:, 1] - self.K[1, 2]) / self.K[1, 1], np.ones(len(pts))])
        self.R0 = np.asarray(R0, dtype=float)
        self.n_off, self.n_turn = 3 * len(self.captures), 3 * len(self.turning)
        self.P = self._prior_matrix()

    @property
    def n_params(self) -> int:
        return 6 + self.n_off + 2 * self.n_turn

    def _prior_matrix(self) -> np.ndarray:
        """Rows of the priors, whitened: the offsets (their sum pinned: the pose is their mean), each rate about
        the rates' mean, and that mean."""
        K, J = len(self.captures), len(self.turning)
        eye = np.eye(3)
        off = np.kron(np.eye(K), eye) / np.radians(OFFSET_PRIOR_DEG)
        pin = np.kron(np.ones((1, K)), eye) / 1e-6
        mean = np.kron(np.ones((1, J)), eye) / max(J, 1)
        dev = (np.kron(np.eye(J), eye) - np.kron(np.ones((J, 1)), mean)) / np.radians(TURN_PRIOR_DPS)
        P = np.zeros((3 * K + 3 + 3 * J + 3 + 3 * J, self.n_params))
        P[:3 * K, 6:6 + 3 * K] = off
        P[3 * K:3 * K + 3, 6:6 + 3 * K] = pin
        if J:
            rates = slice(6 + 3 * K, 6 + 3 * K + 3 * J)
            P[3 * K + 3:3 * K + 3 + 3 * J, rates] = dev
            P[3 * K + 3 + 3 * J:3 * K + 6 + 3 * J, rates] = mean / np.radians(MEAN_TURN_PRIOR_DPS)
            P[3 * K + 6 + 3 * J:, 6 + 3 * K + 3 * J:] = np.eye(3 * J) / np.radians(TURN_ACCEL_PRIOR_DPS2)
        return P

    def turned_rays(self, x: np.ndarray) -> np.ndarray:
        """The rays as the captures' mean orientation sees them: offset o(k) exp(w(k) dt + a(k) dt^2 / 2) d."""
        d = self.rays
        if self.n_turn:
            base = 6 + self.n_off
            w = np.vstack([x[base:base + self.n_turn].reshape(-1, 3), np.zeros((1, 3))])[self.tslot]  # -1: none
            a = np.vstack([x[base + self.n_turn:].reshape(-1, 3), np.zeros((1, 3))])[self.tslot]
            dt = self.dt[:, None]
            d = rotate_by_rotvecs(w * dt + 0.5 * a * dt * dt, d)
        off = Rotation.from_rotvec(x[6:6 + self.n_off].reshape(-1, 3)).as_matrix()  # one a capture
        return np.einsum("nij,nj->ni", off[self.slot], d)

    def rim_residuals(self, x: np.ndarray) -> np.ndarray:
        """Whitened rim residuals at x."""
        d = self.turned_rays(x)
        self.problem.x = d[:, 0] / d[:, 2] * self.K[0, 0] + self.K[0, 2]
        self.problem.y = d[:, 1] / d[:, 2] * self.K[1, 1] + self.K[1, 2]
        R = Rotation.from_rotvec(x[:3]).as_matrix() @ self.R0
        return self.problem.residuals(R, x[3:6])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """Rim residuals then the priors."""
        return np.concatenate([self.rim_residuals(x), self.P @ x])

    def jacobian(self, x: np.ndarray, free: np.ndarray, h: float = 1e-7) -> np.ndarray:
        """Forward differences over the `free` parameters: the pose's one at a time, each offset's and rate's
        axis for every capture at once (a capture's parameters move its own rims only); the priors exactly."""
        r0 = self.rim_residuals(x)
        J = np.zeros((len(r0), self.n_params))
        steps = [[i] for i in range(6)]
        blocks = ((6, len(self.captures)), (6 + self.n_off, len(self.turning)),
                  (6 + self.n_off + self.n_turn, len(self.turning)))
        for base, n in blocks:
            steps += [[base + 3 * i + a for i in range(n)] for a in range(3)]
        turning = np.repeat(np.arange(len(self.turning)), 3)
        owner = np.concatenate([np.zeros(6, int) - 1, np.repeat(np.arange(len(self.captures)), 3), turning, turning])
        point_owner = np.concatenate([np.zeros(6 + self.n_off, int), np.ones(2 * self.n_turn, int)])
        for cols in steps:
            cols = [c for c in cols if free[c]]
            if not cols:
                continue
            xs = x.copy()
            xs[cols] += h
            dr = (self.rim_residuals(xs) - r0) / h
            for c in cols:
                if owner[c] < 0:
                    J[:, c] = dr
                else:
                    rows = (self.tslot if point_owner[c] else self.slot) == owner[c]
                    J[rows, c] = dr[rows]
        return np.vstack([J, self.P])[:, free]


MIN_SIGMA_PX = 0.02  # the rims' noise is taken as at least this (a render's rims can be cleaner than any model)


def rim_spread_px(rims: list[CaptureRim]) -> float | None:
    """How far apart the long captures' views of one luminaire are: the largest distance of a rim's centre in
    a capture from that luminaire's mean centre (px); None when no luminaire is seen in two long captures (the
    captures cannot be compared). A phone that turned moves its lamps between captures as within them."""
    centres: dict[str, list[np.ndarray]] = {}
    for r in rims:
        if r.centre_px is not None and len(r.points_px) >= MIN_RIM_POINTS:
            centres.setdefault(r.luminaire_id, []).append(np.asarray(r.centre_px, dtype=float))
    spreads = [float(np.max(np.linalg.norm(np.array(c) - np.mean(c, axis=0), axis=1)))
               for c in centres.values() if len(c) >= 2]
    return max(spreads) if spreads else None


def estimate_turns(rims: list[CaptureRim], camera: object, lum_map: LuminaireMap, R0: np.ndarray,
                   t0: np.ndarray, leave_out: str | None = None) -> TurnEstimate | None:
    """The joint fit of pose, each capture's orientation offset and each capture's turn from a first fix
    (R0, t0), the rims' noise their median scatter about their own ellipses; None when too little is seen
    (fewer than two luminaires' rims in every capture). `leave_out`: a luminaire whose rims are not used
    (suspected of a wrong map entry: `plausible_turns`)."""
    rims = [r for r in rims if r.luminaire_id in lum_map and not lum_map[r.luminaire_id].is_point
            and len(r.points_px) >= MIN_RIM_POINTS and r.luminaire_id != leave_out]
    per_capture: dict[int, set] = {}
    for r in rims:
        per_capture.setdefault(r.capture, set()).add(r.luminaire_id)
    keep = {k for k, ids in per_capture.items() if len(ids) >= 2}
    rims = [r for r in rims if r.capture in keep]
    if not rims:
        return None
    sigma_px = max(float(np.median([r.rms_px for r in rims])), MIN_SIGMA_PX)
    tp = _TurnProblem(rims, camera, lum_map, sigma_px, R0)
    x0 = np.zeros(tp.n_params)
    x0[3:6] = np.asarray(t0, dtype=float)
    pose_only = np.zeros(tp.n_params, bool)
    pose_only[:6] = True
    a = _fit(tp, x0, pose_only)
    b = _fit(tp, a, np.ones(tp.n_params, bool))
    off = b[6:6 + tp.n_off].reshape(-1, 3)
    w = b[6 + tp.n_off:6 + tp.n_off + tp.n_turn].reshape(-1, 3)
    acc = b[6 + tp.n_off + tp.n_turn:].reshape(-1, 3)
    cost = [float(np.sum(tp.residuals(v) ** 2)) for v in (a, b)]
    dof = tp.n_off - 3 + 2 * tp.n_turn
    times = {r.capture: r.t_s for r in rims}
    unexplained = _unexplained_turn(off, [times[k] for k in tp.captures], w)
    return TurnEstimate({k: off[i] for i, k in enumerate(tp.captures)},
                        {k: w[i] for i, k in enumerate(tp.turning)}, {k: acc[i] for i, k in enumerate(tp.turning)},
                        cost[0], cost[1],
                        float(chi2.ppf(1 - TURN_TEST_P, max(dof, 1))), unexplained)


def _unexplained_turn(offsets: np.ndarray, times: list[float], rates: np.ndarray) -> float:
    """|mean rate - drift| (deg/s): the drift is the slope of the orientation offsets over the captures' times
    (0 with one capture, or all at one time: a session with no drift to tell)."""
    if not len(rates):
        return 0.0
    t = np.asarray(times, dtype=float)
    drift = np.zeros(3)
    if len(t) >= 2 and np.ptp(t) > 0:
        tc = t - t.mean()
        drift = (tc[:, None] * offsets).sum(0) / (tc @ tc)
    return float(np.degrees(np.linalg.norm(rates.mean(0) - drift)))


def _fit(tp: _TurnProblem, x0: np.ndarray, free: np.ndarray) -> np.ndarray:
    """x with the `free` parameters fitted (Levenberg-Marquardt from x0), the others as in x0."""

    def fun(z: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[free] = z
        return tp.residuals(x)

    def jac(z: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[free] = z
        return tp.jacobian(x, free)

    # tolerances 1e-6: the rates agree with 1e-8's to 0.001 deg/s and the costs to 1e-6, in 60 % of the time
    res = least_squares(fun, x0[free], jac=jac, method="lm", max_nfev=50, ftol=1e-6, xtol=1e-6)
    out = x0.copy()
    out[free] = res.x
    return out


MAX_LEFT_OUT = 8  # luminaires tried one at a time as the wrong entry when the turns with all of them are not a hand's


def plausible_turns(rims: list[CaptureRim], camera: object, lum_map: LuminaireMap, R0: np.ndarray,
                    t0: np.ndarray, suspects: tuple[str, ...] = ()) -> tuple[TurnEstimate | None, str | None]:
    """The captures' turns when they are significant and a hand's (`TurnEstimate.plausible`), and the luminaire
    left out for them (None: all used). A wrong map entry under a turning phone makes the turns of all
    luminaires implausible; with it left out they are a hand's again, and the monitor then sees it alone
    disagree. `suspects`: the only ones left out in turn (the monitor's exclusion), else each luminaire seen.
    (None, None) when no estimate is both."""
    est = estimate_turns(rims, camera, lum_map, R0, t0)
    if est is None or not est.significant:
        return None, None
    if est.plausible:
        return est, None
    ids = sorted({r.luminaire_id for r in rims})
    if len(ids) < 3:
        return None, None  # with one of two left out, nothing is left to tell a turn from a wrong entry
    best: tuple[TurnEstimate, str] | None = None
    for lid in [i for i in suspects if i in ids] if suspects else ids[:MAX_LEFT_OUT]:
        e = estimate_turns(rims, camera, lum_map, R0, t0, leave_out=lid)
        if e is not None and e.significant and e.plausible and (best is None or e.chi2_turning < best[0].chi2_turning):
            best = (e, lid)
    return best if best is not None else (None, None)
