"""Published V-PCA, OA-V-PA, V-PA: zero-noise exactness and 'no fix' with a reason on degenerate input."""

from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import S1_CAMERA
from arclight.geometry.rotations import rotation_angle
from arclight.positioning import locate
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.studies.scenes import S1Params, random_pose, s1_sample

CLEAN = S1Params(sigma_px=0.0)


@pytest.mark.parametrize("alg", ["vpca", "vpa"])
def test_zero_noise_exact(alg):
    for i in range(40):
        s = s1_sample(7, i, CLEAN)
        fix = locate(alg, s.obs, s.lum_map)
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - s.t_c_w) <= 1e-6
        assert rotation_angle(s.R_c_w, fix.R_c_w) <= 1e-6
        if alg == "vpa":  # V-PA with both patterns' lines takes the exact V-PCA route in every sample
            assert fix.details["chosen"] == "vpca", (i, fix.details)


def test_oavpa_within_its_approximation():
    errs = []
    for i in range(40):
        s = s1_sample(7, i, replace(CLEAN, arcs="superior"))
        fix = locate("vpa", s.obs, s.lum_map)
        assert fix.ok and fix.details["chosen"] == "oavpa", fix.reason
        errs.append(np.linalg.norm(fix.t_c_w - s.t_c_w))
    # the ellipse centre is not the projected centre: a few mm (the paper: 0.7 cm mean), never exact
    assert 1e-4 < np.mean(errs) < 0.02 and max(errs) < 0.06


def _one(s):
    return replace(s.obs, luminaires=s.obs.luminaires[:1])


@pytest.mark.parametrize("alg", ["vpca", "oavpa", "vpa", "ml", "pnp", "aoa"])
def test_one_luminaire_is_no_fix(alg):
    s = s1_sample(7, 0, CLEAN)
    obs = _one(s)
    if alg == "pnp":  # PnP has 5 points on one luminaire: strip them to a single point
        lo = obs.luminaires[0]
        obs = replace(obs, luminaires=(replace(lo, points_px={"M": lo.points_px["M"]}),))
    fix = locate(alg, obs, s.lum_map)
    assert not fix.ok and fix.reason


def test_hyperbola_contour_is_no_fix():
    s = s1_sample(7, 1, CLEAN)
    t = np.linspace(-1.2, 1.2, 100)
    hyp = np.stack([320 + 30 * np.cosh(t), 240 + 30 * np.sinh(t)], 1)
    lo = s.obs.luminaires[1]
    obs = replace(s.obs, luminaires=(s.obs.luminaires[0], replace(lo, contour_px=hyp, points_px={}, complete=False)))
    for alg in ("vpca", "oavpa", "ml"):
        fix = locate(alg, obs, s.lum_map)
        assert not fix.ok and fix.reason, alg


def test_collinear_contour_is_no_fix():
    s = s1_sample(7, 2, CLEAN)
    line = np.stack([np.linspace(100, 200, 50), np.linspace(50, 120, 50)], 1)
    lo = s.obs.luminaires[1]
    obs = replace(s.obs, luminaires=(s.obs.luminaires[0], replace(lo, contour_px=line, points_px={}, complete=False)))
    for alg in ("vpca", "oavpa"):
        fix = locate(alg, obs, s.lum_map)
        assert not fix.ok and "collinear" in fix.reason, (alg, fix.reason)
    assert not locate("ml", obs, s.lum_map).ok


def test_luminaire_behind_the_camera_is_no_fix():
    """A contour computed through the pinhole from a luminaire behind the camera (negative depth) is
    refused: no pose puts that luminaire in front and fits the other."""
    rng = np.random.default_rng(11)
    lum_map = s1_sample(7, 0, CLEAN).lum_map
    found = 0
    for _ in range(4000):
        R, t = random_pose(rng, 80, (0, 0, 0.5), (8, 6, 2.0))
        front, back = None, None
        for lum in lum_map.luminaires.values():
            P = (lum.rim(np.linspace(0, 2 * np.pi, 100, endpoint=False)) - t) @ R
            uv = S1_CAMERA.normalised_to_pixel(P[:, :2] / P[:, 2:3])
            if np.all(P[:, 2] > 0) and S1_CAMERA.inside(uv, 2).all() and front is None:
                g = S1_CAMERA.project(lum.points()["G"][None], R, t)[0]
                m = S1_CAMERA.project(lum.points()["M"][None], R, t)[0]
                front = LuminaireObservation(lum.id, uv, {"G": g, "M": m}, True)
            elif np.all(P[:, 2] < 0) and np.ptp(uv, axis=0).max() < 2000:
                back = LuminaireObservation(lum.id, uv, {}, False)
        if front is None or back is None:
            continue
        found += 1
        obs = Observations(S1_CAMERA, (front, back), 1e-3)
        for alg in ("vpca", "vpa", "ml"):
            fix = locate(alg, obs, lum_map)
            assert not fix.ok and fix.reason, (alg, fix.t_c_w, t)
        if found >= 3:
            break
    assert found >= 1


def test_noisy_vpca_is_in_the_papers_range():
    e = []
    for i in range(60):
        s = s1_sample(3, i, S1Params())
        fix = locate("vpca", s.obs, s.lum_map)
        if fix.ok:
            e.append(np.linalg.norm(fix.t_c_w - s.t_c_w))
    assert 0.005 < np.median(e) < 0.15  # noise matters (cm level), but no gross failure on average


def test_a_misspelt_arc_mode_is_refused():
    """ARC_MODES validates S1Params.arcs: a typo used to give full contours silently."""
    with pytest.raises(ValueError, match="unknown arc mode 'semicircles'"):
        S1Params(arcs="semicircles")
    assert S1Params(arcs="circle+semicircle").arcs == "circle+semicircle"
