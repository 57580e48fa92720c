"""GOPA as published (eq. 1-18, code lookup) and arclight's gopa-ml; S3 scenes."""

from dataclasses import replace

import numpy as np
import pytest

from arclight.geometry.rotations import rot_x, rot_y, rot_z
from arclight.positioning import gopa, locate
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.studies.s3 import CASES, S3_CAMERA, S3Params, evaluate, s3_sample


def test_count_identifiers_eq15():
    assert gopa.count_identifiers(6, 3) == 419496


def test_codes_and_lookup():
    m = gopa.s3_map()
    codes = [lum.code for lum in m.luminaires.values()]
    assert len(set(codes)) == 4
    for c in codes:
        assert c[:3] == "RRR" and c.count("R") == c.count("G") == c.count("B") == 6 and c[-3:] != "RRR"
    lum = m["LM3"]
    grid = np.array(list(lum.code)).reshape(6, 3)
    for k in range(4):
        seen = ["".join(r) for r in np.rot90(grid, -k)]
        lid, rot = gopa.identify(seen, m)
        assert lid == "LM3" and rot == 90 * k
    with pytest.raises(KeyError):
        gopa.identify(["GGG"] * 6, m)


def test_calibration_eq16_18():
    # a camera with Z_c = 0.4 cm and U = 1e-3 cm/px (f = 400 px); LED A at X1 + x2 U... build from geometry
    f = 400.0
    Z, X2 = 220.0, 50.0
    X1 = 30.0  # distance between the two LEDs' feet beyond B (paper Fig. 8)
    x2 = X2 * f / Z
    x1 = (X1 + X2) * f / Z
    U, Zc = gopa.calibrate(Z, X1, X2, x1, x2)
    assert np.isclose(Zc / U, f)


@pytest.mark.parametrize("case", CASES[:3])
def test_published_exact_without_noise(case):
    p = S3Params(case=case, led_sigma_px=0.0, acc_sigma_deg=0.0)
    for i in range(20):
        r = evaluate(i, 4, p)
        assert r["gopa"][0] < 1e-9 and r["gopa-ml"][0] < 1e-9


def test_virtual_plane_signs_and_its_approximation():
    """Small single-axis tilts are compensated to a few cm (a wrong sign would give ~35 cm); the virtual
    plane is an approximation, so never exact under tilt; gopa-ml is exact."""
    m = gopa.s3_map()
    lum = m["LM1"]
    t = lum.centre_m - np.array([0.1, 0.1, 1.8])
    pts = lum.extra_points_m
    for R, small in ((rot_x(0.1), True), (rot_y(-0.1), True), (rot_z(1.0) @ rot_x(0.4) @ rot_y(0.4), False)):
        uv = S3_CAMERA.project(np.array(list(pts.values())), R, t)
        lo = LuminaireObservation("LM1", np.zeros((0, 2)), dict(zip(pts, uv, strict=True)))
        obs = Observations(S3_CAMERA, (lo,), 1e-3, 9.8 * (R.T @ [0, 0, 1.0]))
        e = np.linalg.norm(gopa.solve(obs, m).t_c_w - t)
        assert 1e-4 < e < (0.05 if small else 0.5)
        assert np.linalg.norm(gopa.solve_ml(obs, m).t_c_w - t) < 1e-8


def test_s3_tilt_target_and_ml_beats_published():
    p = S3Params()
    rows = [evaluate(i, 2, p) for i in range(60)]
    pub = np.mean([r["gopa"][0] for r in rows])
    ml = np.mean([r["gopa-ml"][0] for r in rows])
    # measured 2.10 cm (ML) and 6.72 cm (published GOPA, same simulation): ML a third of published, not ~0.6
    assert 0.015 < ml < 0.025 and 0.055 < pub < 0.08 and ml < 0.35 * pub


def test_registry_and_no_fix():
    obs, R, t, m, _ = s3_sample(1, 0)
    assert np.linalg.norm(locate("gopa-ml", obs, m).t_c_w - t) < 0.1
    lo = obs.luminaires[0]
    bare = replace(obs, luminaires=(replace(lo, points_px={"r1c1": lo.points_px["r1c1"]}),))
    for name in ("gopa", "gopa-ml"):
        fix = locate(name, bare, m)
        assert not fix.ok and fix.reason


def test_default_ml_handles_landmarks():
    obs, _R, t, m, _ = s3_sample(1, 5)
    fix = locate("ml", obs, m)
    assert fix.ok and fix.algorithm == "ml" and fix.details["via"] == "gopa-ml"
    assert np.linalg.norm(fix.t_c_w - t) < 0.1
