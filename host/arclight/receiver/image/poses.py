"""Stage 0, poses: a survey walk's flat list of captures -> groups of captures taken from one camera pose each.

The receiver (`pipeline.ImageReceiver`) assumes its captures share one pose (it matches each capture's lamps to
its tracks by position). A surveyor walks from point to point and holds the phone still for a burst at each; the
captures end up in one folder in time order. A new pose starts where the lamps move in the image: each capture's
bright regions (`regions.find_regions`: long exposures and short, fringed ones both show the lamps, at the same
centroid within 1 px) are matched to the previous capture's of the group, nearest neighbour to nearest neighbour,
and the camera moved when their median shift exceeds `max_shift_rad` (an angle, so that the tolerance does not
depend on the image's resolution) or what a hand's turn at `max_turn_radps` moves them in the time between the
two, up to `max_turn_shift_rad` (the larger), or their median size changes by more than `max_size_change` (a
step straight up or down moves the lamps near the image centre little). The sidecar times are a hint: a gap
longer than `max_gap_s`, or a time running backwards, starts a new pose too.

Measured on rendered S2 captures (camera fx 3091 px, lamps 1.57 m above it; `docs/receiver.md`, "Survey walks"):
long and short exposures of one pose agree within 0.13 px and 0.4 % in size; hand jitter of 0.2 deg of tilt
moves the lamps 12 px (0.23 deg), 0.4 deg 24 px; a 10 cm step sideways moves them 197 px (3.6 deg), a 10 cm step
up 90 px and 6.8 % in size. 0.5 deg (27 px at fx 3091) keeps jitter up to about 0.44 deg of tilt in one group and
splits a 10 cm step sideways from lamps up to 11 m away (1.9 deg at 3 m); 2.5 % splits a 10 cm step up or down
from lamps up to 4 m away. A 10 deg/s tremor (`capture.session.Hand`) moved them over 0.5 deg between pairs two
frames apart, and 0.5 deg alone split 12 of 16 S2 bursts (4 pairs, 8 fringe captures) into 2-4 poses; with the
turn allowed for at 15 deg/s, 1 of 16 (3 deg/s: none either way).

Within a pose, the receiver pools the rims of still long exposures only (`still_captures`): jitter that keeps
the pose moves rims by pixels, and the rims' noise is 0.05 px (`commands.imaging.receive_pose` takes them all
where the turns estimated from them and a map align them).

Limits: a step of exactly one lamp spacing on a regular grid looks the same (the time gap is then the only
hint); a capture that shows no lamp joins the pose being captured (it adds nothing to it).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arclight.receiver.image.pipeline import Capture
from arclight.receiver.image.regions import RegionParams, find_regions


@dataclass(frozen=True)
class PoseParams:
    """Where one pose ends and the next begins; defaults in one place (measured: see the module docstring)."""

    max_shift_rad: float = float(np.deg2rad(0.5))  # median lamp shift between captures of one pose, as an angle
    max_size_change: float = 0.025  # ... and median relative change of a lamp's size (sqrt of its area)
    min_size_change_px: float = 1.5  # a change this small is never a move (a small lamp's edge pixels)
    max_gap_s: float = 1.0  # a longer pause between two captures' first rows is a walk to the next point
    # a hand's turn that stays one pose: the shift allowed grows to this rate times the time between the
    # captures compared (a 10 deg/s tremor moves lamps over 0.5 deg between pairs two frames apart, which the
    # receiver aligns; a 10 cm step sideways is 3.6 deg, a walk at 1 m/s 1.2 deg a frame: 36 deg/s)
    max_turn_radps: float = float(np.deg2rad(15.0))
    # ... up to this (a tremor's orientation swings about 1 deg peak to peak; a step 10 cm sideways under lamps
    # up to 5.7 m away turns their view by more, so a slow step stays a new pose); captures with no times
    # (all at 0 s) get no allowance
    max_turn_shift_rad: float = float(np.deg2rad(1.0))
    # long exposures whose rims are pooled: lamps within this of each other's (two of one still pose: 0.01 px).
    # Pooled, jitter reads as rim noise: 0.12 px at 0.3 px apart, 0.22 at 0.6, 0.43 at 1.2, 0.84 at 2.4 (the
    # rims' own 0.05 px); at 12 px the fix failed its integrity test (34.6 > 1.9)
    still_px: float = 0.5
    regions: RegionParams = RegionParams()


@dataclass(frozen=True)
class Blobs:
    """One capture's lamps as the grouping sees them: centroids (u, v) px, sizes (sqrt of area) px, and whether
    each is cut by the image edge (its size follows the cut, not the pose)."""

    centroids_px: np.ndarray  # (n, 2)
    sizes_px: np.ndarray  # (n,)
    touches_edge: np.ndarray  # (n,) bool


def blobs_of(cap: Capture, params: PoseParams = PoseParams()) -> Blobs:
    """The capture's bright regions, reduced to what tells a pose (`Blobs`)."""
    regions = find_regions(cap.image.grey, params.regions)
    return Blobs(np.array([r.centroid_px for r in regions]).reshape(-1, 2),
                 np.sqrt(np.array([r.area_px for r in regions], dtype=float)),
                 np.array([r.touches_edge for r in regions], dtype=bool))


def pose_change(a: Blobs, b: Blobs, min_size_change_px: float = PoseParams.min_size_change_px
                ) -> tuple[float, float]:
    """How far the lamps moved from `a` to `b`: the median shift (px) of each lamp of the smaller set to its
    nearest in the other, and the median relative size change of those pairs away from the image edge (0 when
    every pair touches it). (0, 0) when either shows no lamp."""
    if not len(a.sizes_px) or not len(b.sizes_px):
        return 0.0, 0.0
    few, many = (a, b) if len(a.sizes_px) <= len(b.sizes_px) else (b, a)
    d = np.linalg.norm(few.centroids_px[:, None, :] - many.centroids_px[None, :, :], axis=2)
    near = d.argmin(axis=1)
    shift = float(np.median(d[np.arange(len(near)), near]))
    whole = ~(few.touches_edge | many.touches_edge[near])
    if not whole.any():
        return shift, 0.0
    ds = np.abs(many.sizes_px[near] - few.sizes_px)[whole]
    rel = np.where(ds > min_size_change_px, ds / few.sizes_px[whole], 0.0)
    return shift, float(np.median(rel))


def group_by_pose(captures: Sequence[Capture], params: PoseParams = PoseParams()) -> list[list[int]]:
    """Indices of `captures` in groups of one camera pose each, in the captures' order (each group's indices
    rising, the groups following each other). Every capture is in one group; a group may hold short exposures
    only (captures at a point with no long one): it cannot give a fix, and the commands say so for it
    ("no long (geometry) exposure among its captures", `has_geometry`) instead of running the receiver on it.
    A capture is compared with the group's last capture of its own kind (long or short), else its last one."""
    groups: list[list[int]] = []
    seen: list[Blobs] = []
    for i, cap in enumerate(captures):
        seen.append(blobs_of(cap, params))
        if not groups or not _continues(captures, seen, groups[-1], i, params):
            groups.append([i])
        else:
            groups[-1].append(i)
    return groups


def _continues(captures: Sequence[Capture], seen: list[Blobs], group: list[int], i: int,
               params: PoseParams) -> bool:
    """Capture i was taken from the pose of `group` (which ends with capture i - 1)."""
    gap = captures[i].t0_s - captures[group[-1]].t0_s
    if gap < 0 or gap > params.max_gap_s:
        return False
    with_lamps = [j for j in group if len(seen[j].sizes_px)]
    same_kind = [j for j in with_lamps if captures[j].is_long == captures[i].is_long]
    ref = (same_kind or with_lamps or [None])[-1]
    if ref is None:
        return True
    shift_px, size_change = pose_change(seen[ref], seen[i], params.min_size_change_px)
    shift_rad = shift_px / captures[i].camera.intrinsics.fx_px
    turn = min(params.max_turn_radps * (captures[i].t0_s - captures[ref].t0_s), params.max_turn_shift_rad)
    allowed = max(params.max_shift_rad, turn)
    return shift_rad <= allowed and size_change <= params.max_size_change


def still_captures(captures: Sequence[Capture], group: list[int], params: PoseParams = PoseParams()
                   ) -> tuple[list[int], list[int]]:
    """The group's captures for one receiver run, and the long ones left out: the receiver pools the rims of
    its long exposures, which must be still to a fraction of a pixel, while jitter within the pose's
    tolerance moves them by pixels. Kept: every short exposure (its fringes join the lamp's track at a few px)
    and the largest set of long ones within `still_px` of one of them (the earliest such set on a tie)."""
    longs = [j for j in group if captures[j].is_long]
    if len(longs) < 2:
        return list(group), []
    blobs = {j: blobs_of(captures[j], params) for j in longs}
    still = [[k for k in longs if pose_change(blobs[j], blobs[k], params.min_size_change_px)[0] <= params.still_px]
             for j in longs]
    best = set(max(still, key=len))  # max keeps the first of equals
    return [j for j in group if j in best or not captures[j].is_long], [j for j in longs if j not in best]


def has_geometry(captures: Sequence[Capture], group: list[int]) -> bool:
    """The group holds a long (geometry) exposure: the rims a fix needs."""
    return any(captures[j].is_long for j in group)
