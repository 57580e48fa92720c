"""Baselines (PnP, V-IMU, AoA) and the algorithm registry."""

import numpy as np
import pytest

from arclight.camera import S1_CAMERA
from arclight.positioning import ALGORITHMS, get_algorithm, locate
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import Fix, LuminaireObservation, Observations
from arclight.studies.scenes import S1Params, random_pose, s1_sample, with_orientation_prior

CLEAN = S1Params(sigma_px=0.0)


def test_pnp_zero_noise_exact():
    for i in range(15):
        s = s1_sample(4, i, CLEAN)
        fix = locate("pnp", s.obs, s.lum_map)
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - s.t_c_w) < 1e-6


def test_vimu_exact_with_perfect_imu_facing_up():
    # V-IMU's projected-radius approximation is exact only facing the luminaire squarely
    lum_map = LuminaireMap(
        {"A": Luminaire("A", np.array([2.0, 2.0, 3.0]), 0.15), "B": Luminaire("B", np.array([2.0, 2.0, 3.0]), 0.15)}
    )
    R = np.eye(3)  # camera z axis = world up
    t = np.array([2.0, 2.0, 1.0])
    uv = S1_CAMERA.project(lum_map["A"].rim(np.linspace(0, 6.28, 80)), R, t)
    obs = Observations(S1_CAMERA, (LuminaireObservation("A", uv), LuminaireObservation("B", uv)), 1e-3, None, R)
    fix = locate("vimu", obs, lum_map)
    assert fix.ok and np.linalg.norm(fix.t_c_w - t) < 1e-6


def test_vimu_needs_imu_and_is_rough_with_paper_errors():
    s = s1_sample(4, 0, CLEAN)
    assert not locate("vimu", s.obs, s.lum_map).ok
    s = with_orientation_prior(s, np.random.default_rng(0))
    fix = locate("vimu", s.obs, s.lum_map)
    # the projected-radius approximation with the paper's IMU errors: tens of cm here (47 cm), not mm, not m
    assert fix.ok and 0.3 < np.linalg.norm(fix.t_c_w - s.t_c_w) < 0.7


def test_aoa_zero_noise_exact_with_three_lamps():
    rng = np.random.default_rng(3)
    lum_map = LuminaireMap(
        {
            k: Luminaire(k, np.array(c, float), 0.05)
            for k, c in {"A": (1, 1, 3), "B": (2, 1, 3), "C": (1, 2.5, 3), "D": (2.2, 2.2, 3)}.items()
        }
    )
    for _ in range(5):
        R, t = random_pose(rng, 20, (1.2, 1.2, 0.8), (1.8, 1.8, 1.2))
        lobs = []
        for lum in lum_map.luminaires.values():
            uv = S1_CAMERA.project(lum.rim(np.linspace(0, 6.28, 60)), R, t)
            g = S1_CAMERA.project(lum.centre_m[None], R, t)[0]
            lobs.append(LuminaireObservation(lum.id, uv, {"G": g}, True))
        fix = locate("aoa", Observations(S1_CAMERA, tuple(lobs), 1e-3), lum_map)
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - t) < 1e-6


# What each registered algorithm must give on one noisy S1 sample (two lamps, no IMU, no GOPA landmark): a fix
# within the bound (m), or no fix with a reason naming what is missing.
REGISTRY_EXPECT = {"vpca": 0.05, "vpa": 0.05, "ml": 0.05, "oavpa": 0.1, "pnp": 0.5, "aoa": "three lamps",
                   "vimu": "IMU", "gopa": "landmark", "gopa-ml": "LEDs"}


def test_registry_expectations_cover_every_algorithm():
    assert set(REGISTRY_EXPECT) == set(ALGORITHMS)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_registry_walk(name):
    fn = get_algorithm(name)
    s = s1_sample(4, 1, S1Params())
    fix = fn(s.obs, s.lum_map)
    assert isinstance(fix, Fix)
    want = REGISTRY_EXPECT[name]
    if isinstance(want, str):
        assert not fix.ok and want in fix.reason, fix.reason
    else:
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - s.t_c_w) < want
