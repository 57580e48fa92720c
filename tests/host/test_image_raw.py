"""Raw Bayer mosaics of white lamps: rendered per colour site, balanced per site by the receiver."""

from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import preset
from arclight.camera.model import WHITE_LED_RAW_RESPONSE, cfa_response
from arclight.capture.render import Exposure, render
from arclight.capture.session import CapturePlan, capture_session, encode_image, receive
from arclight.cli import main
from arclight.commands.render import build_scene, pose_from_args
from arclight.positioning import locate
from arclight.receiver.image.mosaic import site_gains
from arclight.receiver.image.regions import find_regions

POSE = np.array([0.90, 0.90, 1.27])


def _bayer_s2(pattern: str = "RGGB"):
    cam = preset("s2")
    return replace(cam, sensor=replace(cam.sensor, bayer=pattern))


@pytest.mark.parametrize("pattern", ["RGGB", "GBRG"])  # green first in row 1, and first in row 0
def test_site_gains_are_the_filters_response_and_none_for_luminance(pattern):
    cam = _bayer_s2(pattern).scaled(1040, 780)
    rng = np.random.default_rng(3)
    scene, _ = build_scene("s2", 50, None, rng)
    R, t = pose_from_args(POSE, 0.0, 0.0)
    sen = cam.sensor
    for raw in (True, False):
        img = render(cam, scene, R, t, Exposure(0.2, 10e-6), rng, raw=raw).image
        gains = site_gains(img, find_regions(img), pattern, sen.black_level_dn, 0.98 * sen.max_dn)
        if raw:
            want = cfa_response(pattern) / WHITE_LED_RAW_RESPONSE["G"]
            assert gains is not None and np.allclose(gains, want, rtol=0.03), (gains, want)
        else:
            assert gains is None  # a luminance image of the same camera is not a mosaic


@pytest.fixture(scope="module")
def sessions():
    cam = _bayer_s2()
    out = {}
    for raw in (False, True):
        rng = np.random.default_rng(5)
        scene, lum_map = build_scene("s2", 50, None, rng)
        R, t = pose_from_args(POSE, 0.0, 0.0)
        caps = capture_session(cam, scene, R, t, CapturePlan(pairs=2, singles=10, raw=raw), rng)
        out[raw] = (caps, *receive(cam, caps).observations())
    return cam, lum_map, R, t, out


def test_raw_mosaic_decodes_like_the_luminance_image(sessions):
    cam, lum_map, R, t, out = sessions
    assert out[True][0][1].mosaic == "RGGB" and out[False][0][1].mosaic == "none"
    rms = {raw: {e["id"]: e["rim_rms_px"] for e in rep if e["id"] is not None} for raw, (_, _, rep) in out.items()}
    assert rms[True] and set(rms[True]) >= set(rms[False])  # the same luminaires identified
    for lid, r in rms[False].items():
        assert rms[True][lid] < 1.3 * r  # unbalanced sites would double the rim scatter
    fix = locate("ml", out[True][1], lum_map)
    assert fix.ok, fix.reason
    assert np.linalg.norm(fix.t_c_w - t) < 0.004


def test_raw_is_png_only_and_needs_a_bayer_camera(sessions, tmp_path, capsys):
    cam, _, _, _, out = sessions
    with pytest.raises(ValueError, match="PNG"):
        encode_image(cam, out[True][0][1], 90)
    assert main(["render", "--raw", "--out", str(tmp_path)]) == 2  # the S2 camera has no Bayer pattern
    assert "no Bayer pattern" in capsys.readouterr().err
    assert main(["render", "--raw", "--camera", "s5", "--jpeg", "90", "--out", str(tmp_path)]) == 2
    assert "drop --jpeg" in capsys.readouterr().err
