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
    rng = np.random.default_rng(seed)
    centres = rng.uniform([0, 0], [2, 2], (3, 2))
    lum_map = LuminaireMap(
        {f"X{i}": Luminaire(f"X{i}", np.array([*c, ceiling]), radius) for i, c in enumerate(centres)}
    )
    mid = centres[:2].mean(axis=0)
    R, t = random_pose(rng, 25, (*(mid - 0.3), ceiling - 2.5), (*(mid + 0.3), ceiling - 1.5))
    obs = _observe(lum_map, R, t)
    for alg in ("vpca", "ml"):
        fix = locate(alg, obs, lum_map)
        if len(obs.luminaires) < 2:
            assert not fix.ok and fix.reason
            continue
        d = np.linalg.norm(lum_map[obs.luminaires[0].id].centre_m - lum_map[obs.luminaires[1].id].centre_m)
        if d < 2 * radius + 1e-3:  # overlapping luminaires are not a valid room
            continue
        assert fix.ok, (alg, fix.reason)
        assert np.linalg.norm(fix.t_c_w - t) < 1e-6, alg
