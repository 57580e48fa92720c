"""S1 scene generator, metrics and the parallel runner."""

from functools import partial

import numpy as np

from arclight.camera import S1_CAMERA
from arclight.studies.metrics import summarise
from arclight.studies.runner import run_parallel
from arclight.studies.s1 import evaluate
from arclight.studies.scenes import S1Params, s1_sample


def test_scene_follows_s1():
    for i in range(20):
        s = s1_sample(3, i)
        assert 0 <= s.t_c_w[0] <= 8 and 0 <= s.t_c_w[1] <= 6 and 0.5 <= s.t_c_w[2] <= 2.0
        assert np.degrees(np.arccos(s.R_c_w[2, 2])) <= 45 + 1e-9  # optical axis within 45 deg of up
        full = [lo for lo in s.obs.luminaires if lo.complete]
        assert len(full) >= 2
        for lo in full:
            assert len(lo.contour_px) == 100 and {"G", "M"} <= set(lo.points_px)
            assert S1_CAMERA.inside(lo.contour_px, 0.0).all()
    assert np.isclose(S1Params().sigma_eff_px, 2 / np.sqrt(20))


def test_reproducible_and_noise_level():
    a, b = s1_sample(3, 5), s1_sample(3, 5)
    assert np.array_equal(a.obs.luminaires[0].contour_px, b.obs.luminaires[0].contour_px)
    clean = s1_sample(3, 5, S1Params(sigma_px=0))
    pairs = zip(a.obs.luminaires, clean.obs.luminaires, strict=True)
    d = np.concatenate([lo.contour_px - lc.contour_px for lo, lc in pairs])
    assert abs(d.std() - 2 / np.sqrt(20)) < 0.05
    assert not np.array_equal(s1_sample(4, 5).t_c_w, a.t_c_w)


def test_arc_modes():
    s = s1_sample(3, 1, S1Params(arcs="semicircle"))
    full = [lo for lo in s.obs.luminaires if len(lo.contour_px) == 50]
    assert len(full) >= 2 and all(not lo.points_px for lo in s.obs.luminaires)
    s = s1_sample(3, 1, S1Params(arcs="circle+semicircle"))
    assert sum(lo.complete for lo in s.obs.luminaires) == 1


def test_metrics():
    m = summarise([0.01, 0.02, 0.2, 0.6], [0.001] * 4, [1.0, 2.0, 3.0, 4.0], failures=1)
    assert m["samples"] == 5 and m["failures"] == 1
    assert np.isclose(m["share_lt_10cm"], 2 / 5) and np.isclose(m["share_gt_50cm"], 2 / 5)
    assert np.isclose(m["p50_cm"], 11.0)


def test_parallel_equals_serial():
    fn = partial(evaluate, seed=2, params=S1Params(), algorithms=("vpa",))
    a = run_parallel(fn, range(6), jobs=1, progress=False)
    b = run_parallel(fn, range(6), jobs=2, progress=False)
    assert [r["vpa"][0] for r in a] == [r["vpa"][0] for r in b]
