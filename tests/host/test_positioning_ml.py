"""arclight's ML estimator: exact without noise, consistent covariance, arcs, mirror solution excluded."""

from dataclasses import replace

import numpy as np
import pytest

from arclight.geometry.rotations import rotation_angle
from arclight.positioning import locate, ml
from arclight.positioning.common import NoFixError, check_fix
from arclight.positioning.crb import crb
from arclight.studies.scenes import S1Params, add_noise, s1_sample


@pytest.mark.parametrize("arcs", ["full", "semicircle", "superior"])
def test_zero_noise_exact(arcs):
    for i in range(12):
        s = s1_sample(5, i, S1Params(sigma_px=0.0, arcs=arcs))
        fix = locate("ml", s.obs, s.lum_map)
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - s.t_c_w) <= 1e-6
        assert rotation_angle(s.R_c_w, fix.R_c_w) <= 1e-6


def test_covariance_matches_errors_and_crb():
    """Normalised squared errors e^T C^-1 e average about 3 (position block), and C ~ CRB."""
    clean = s1_sample(5, 3, S1Params(sigma_px=0.0))
    sig = S1Params().sigma_eff_px
    nees, errs = [], []
    for k in range(120):
        s = add_noise(clean, np.random.default_rng([5, k]), sig)
        fix = locate("ml", s.obs, s.lum_map)
        assert fix.ok and fix.covariance is not None
        e = fix.t_c_w - clean.t_c_w
        nees.append(e @ np.linalg.solve(fix.covariance[3:, 3:], e))
        errs.append(e @ e)
    # 120 realisations: the mean of a chi-square(3) within 4 sigma (0.22) of 3; RMSE/CRB within 4 sigma (~4 %)
    # of 1 (measured 2.88 and 0.95; the README's "<= 1.08 x CRB" is the six-configuration study's worst)
    assert 2.1 < np.mean(nees) < 3.9
    bound = crb(s.obs, s.lum_map, clean.R_c_w, clean.t_c_w)
    ratio = np.sqrt(np.mean(errs) / np.trace(bound[3:, 3:]))
    assert 0.85 < ratio < 1.15


def test_mirror_solution_is_rejected():
    s = s1_sample(5, 0, S1Params(sigma_px=0.0))
    # reflect the camera through the ceiling plane z = 3: the rims fit, but the camera is above them
    F = np.diag([1.0, 1.0, -1.0])
    t_m = s.t_c_w * np.array([1, 1, -1]) + np.array([0, 0, 6.0])
    R_m = F @ s.R_c_w @ np.diag([1.0, -1.0, 1.0])  # keep it a rotation
    with pytest.raises(NoFixError, match="behind"):
        check_fix(s.obs, s.lum_map, R_m, t_m, [lo.id for lo in s.obs.luminaires])


def test_arcs_noisy_reasonable_and_every_luminaire_used():
    e = []
    used = 0
    for i in range(25):
        s = s1_sample(9, i, S1Params(arcs="superior"))
        fix = locate("ml", s.obs, s.lum_map)
        assert fix.ok, fix.reason
        used += len(fix.luminaires_used) == len([lo for lo in s.obs.luminaires if len(lo.contour_px) >= 5])
        e.append(np.linalg.norm(fix.t_c_w - s.t_c_w))
    assert np.median(e) < 0.05
    assert used == 25


def test_ml_beats_published_on_noisy_s1():
    e_ml, e_pub = [], []
    for i in range(40):
        s = s1_sample(2, i, S1Params())
        a, b = locate("ml", s.obs, s.lum_map), locate("vpa", s.obs, s.lum_map)
        if a.ok and b.ok:
            e_ml.append(np.linalg.norm(a.t_c_w - s.t_c_w))
            e_pub.append(np.linalg.norm(b.t_c_w - s.t_c_w))
    assert np.median(e_ml) < 0.5 * np.median(e_pub)


def test_robust_loss_option_runs():
    s = s1_sample(2, 0, S1Params())
    fix = ml.solve(s.obs, s.lum_map, ml.MLParams(loss="soft_l1"))
    assert fix.ok and np.linalg.norm(fix.t_c_w - s.t_c_w) < 0.05
    fix = ml.solve(replace(s.obs, luminaires=s.obs.luminaires[:1]), s.lum_map)
    assert not fix.ok and "at least 2" in fix.reason
