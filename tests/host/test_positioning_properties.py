"""Property tests over random poses: exact recovery without noise, and never a confident wrong fix."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arclight.camera import S1_CAMERA
from arclight.positioning import locate
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.studies.scenes import random_pose


def _observe(lum_map, R, t, n=60):
    lobs = []
    for lum in lum_map.luminaires.values():
        P = (lum.rim(np.linspace(0, 2 * np.pi, n, endpoint=False)) - t) @ R
        if np.any(P[:, 2] <= 0):
            continue
        uv = S1_CAMERA.project_camera(P)
        if not S1_CAMERA.inside(uv).all():
            continue
        pts = {k: S1_CAMERA.project(v[None], R, t)[0] for k, v in lum.points().items() if k in ("G", "M")}
        lobs.append(LuminaireObservation(lum.id, uv, pts, True))
    return Observations(S1_CAMERA, tuple(lobs), 1e-3)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.floats(0.05, 0.3), st.floats(2.0, 3.5))
def test_random_rooms_and_poses(seed, radius, ceiling):
    """Every drawn case is checked (none skipped): the room keeps its luminaires apart by construction and
    the camera looks up from under the first two, so at least two are seen whole."""
    rng = np.random.default_rng(seed)
    c0 = rng.uniform([0, 0], [2, 2])
    ang = rng.uniform(0, 2 * np.pi, 2)
    c1 = c0 + rng.uniform(2 * radius + 0.05, 2 * radius + 0.3) * np.array([np.cos(ang[0]), np.sin(ang[0])])
    far = np.linalg.norm(c1 - c0) / 2 + 2 * radius + 0.1  # X2 clear of X0 and X1 too
    c2 = (c0 + c1) / 2 + rng.uniform(far, far + 1.0) * np.array([np.cos(ang[1]), np.sin(ang[1])])
    centres = np.array([c0, c1, c2])
    lum_map = LuminaireMap(
        {f"X{i}": Luminaire(f"X{i}", np.array([*c, ceiling]), radius) for i, c in enumerate(centres)}
    )
    mid = centres[:2].mean(axis=0)
    R, t = random_pose(rng, 10, (*(mid - 0.1), ceiling - 2.8), (*(mid + 0.1), ceiling - 2.2))
    obs = _observe(lum_map, R, t)
    assert {"X0", "X1"} <= {lo.id for lo in obs.luminaires}, "the construction must show X0 and X1"
    for alg in ("vpca", "ml"):
        fix = locate(alg, obs, lum_map)
        assert fix.ok, (alg, fix.reason)
        assert np.linalg.norm(fix.t_c_w - t) < 1e-6, alg
