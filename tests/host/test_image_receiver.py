"""The image path: rendered captures -> image receiver -> observations -> pose, against the ground truth."""

import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.render import Exposure, Scene, SceneLuminaire, render
from arclight.capture.session import CapturePlan, capture_session, receive
from arclight.capture.shape import plain_disc
from arclight.cli import main
from arclight.commands.render import build_scene, pose_from_args
from arclight.light.waveform import square_wave
from arclight.positioning import locate
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.receiver.image.frequency import estimate_frequency
from arclight.receiver.image.fringe import row_signal
from arclight.receiver.image.regions import find_regions


@pytest.fixture(scope="module")
def s2_session():
    cam = preset("s2")
    rng = np.random.default_rng(5)
    scene, lum_map = build_scene("s2", 50, None, rng)
    R, t = pose_from_args(np.array([0.90, 0.90, 1.30]), 15.0, 0.0)
    caps = capture_session(cam, scene, R, t, CapturePlan(pairs=4, singles=12), rng, t_start_s=0.31)
    return cam, lum_map, R, t, caps


def test_s2_images_give_ids_points_and_a_centimetre_fix(s2_session):
    cam, lum_map, R, t, caps = s2_session
    rx = receive(cam, caps)
    obs, report = rx.observations()
    truth = {d["id"]: d for d in caps[0].truth if d["whole"]}
    assert len(obs.luminaires) >= 2
    for lo in obs.luminaires:
        tr = truth[lo.id]  # every identified luminaire is one that is really there, at that place
        assert np.linalg.norm(lo.points_px["G"] - tr["G_px"]) < 0.5
        if "M" in lo.points_px:
            assert np.linalg.norm(lo.points_px["M"] - tr["M_px"]) < 0.8
        rim = cam.intrinsics.project(lum_map[lo.id].rim(np.linspace(0, 2 * np.pi, 3000)), R, t)
        d = np.min(np.linalg.norm(lo.contour_px[:, None, :] - rim[None], axis=2), axis=1)
        assert np.median(d) < 0.3  # rim points lie on the true rim
    fix = locate("ml", obs, lum_map)
    assert fix.ok, fix.reason
    assert np.linalg.norm(fix.t_c_w - t) < 0.01


def test_image_path_agrees_with_observation_path(s2_session):
    cam, lum_map, R, t, caps = s2_session
    obs_img, _ = receive(cam, caps).observations()
    rng = np.random.default_rng(2)
    lobs = []
    for lo in obs_img.luminaires:
        g = lum_map[lo.id]
        rim = cam.intrinsics.project(g.rim(np.linspace(0, 2 * np.pi, 100, endpoint=False)), R, t)
        pts = {k: cam.intrinsics.project(P[None], R, t)[0] for k, P in (("G", g.centre_m), ("M", g.mark))
               if k in lo.points_px}
        lobs.append(LuminaireObservation(lo.id, rim + rng.normal(0, 0.1, rim.shape), pts, complete=True))
    fix_obs = locate("ml", Observations(cam.intrinsics, tuple(lobs), 0.1), lum_map)
    fix_img = locate("ml", obs_img, lum_map)
    assert fix_obs.ok and fix_img.ok
    assert np.linalg.norm(fix_obs.t_c_w - fix_img.t_c_w) < 0.01


def test_frequency_beacon_photo_gives_each_lamp_within_one_percent():
    cam = preset("s5")
    rng = np.random.default_rng(3)
    scene, lum_map = build_scene("s5", 50, None, rng)
    from arclight.studies.sites import s5_map

    freqs = {lid: g.freq_hz for lid, g in s5_map().luminaires.items()}
    R, t = pose_from_args(np.array([0.9, 0.45, 1.2]), 0.0, 0.0)
    r = render(cam, scene, R, t, Exposure(0.2, cam.shutter.exposure_s, 1.0), rng)
    regions = find_regions(r.image.astype(np.float32))
    assert len(regions) == 6
    got = []
    for reg in regions:
        _, level = row_signal(r.image.astype(np.float32), reg, cam.shutter, cam.height_px).contiguous()
        got.append(estimate_frequency(level, cam.shutter.row_time_s).freq_hz)
    for f_true in freqs.values():
        assert min(abs(g / f_true - 1) for g in got) < 0.01


def test_square_wave_frequency_estimate_is_sub_percent_from_few_periods():
    cam = preset("s5")
    g = build_scene("s5", 50, None, np.random.default_rng(0))[1]["F1"]
    lum = SceneLuminaire(g, square_wave(1234.5), plain_disc())
    rows = np.arange(200)
    from arclight.capture.render import row_levels

    level = row_levels(cam, lum, Exposure(0.0, cam.shutter.exposure_s), rows)[0]
    est = estimate_frequency(level, cam.shutter.row_time_s)
    assert abs(est.freq_hz / 1234.5 - 1) < 0.005  # half the 1 % target, from 4 periods


@pytest.mark.parametrize("make, words", [
    (lambda p: p.write_bytes(b""), "empty file"),
    (lambda p: p.write_bytes(b"\x7fELF\x02\x01\x01" + bytes(100)), "not a PNG"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(30)), "truncated or corrupt"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + (200000).to_bytes(4, "big") * 2), "MP limit"),
])
def test_bad_image_files_exit_2(tmp_path, capsys, make, words):
    p = tmp_path / "x.png"
    make(p)
    assert main(["decode", str(p)]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


@pytest.mark.parametrize("value", [0, 255, None])
def test_blank_saturated_and_noise_images_exit_2(tmp_path, capsys, value):
    import cv2

    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (480, 640), dtype=np.uint8) if value is None else np.full((480, 640), value, np.uint8)
    p = tmp_path / "blank.png"
    cv2.imwrite(str(p), img)
    assert main(["decode", str(p), "--camera", "s1"]) == 2
    assert "no luminaire found" in capsys.readouterr().err


def test_occluded_luminaire_keeps_its_true_rim():
    cam = preset("s2")
    rng = np.random.default_rng(8)
    R, t = pose_from_args(np.array([0.85, 1.20, 1.27]), 0.0, 0.0)
    scene, lum_map = build_scene("s2", 50, None, rng)
    centre = cam.project(lum_map["205"].centre_m[None], R, t)[0]
    occ = np.array([[centre[0] + 20, centre[1] - 200], [centre[0] + 200, centre[1] - 200],
                    [centre[0] + 200, centre[1] + 200], [centre[0] + 20, centre[1] + 200]])
    scene = Scene(scene.luminaires, occluder_px=occ)
    r = render(cam, scene, R, t, Exposure(0.1, 6.67e-3, 1.5e-3), rng)
    rx = receive(cam, [r])
    tr = min(rx.tracks, key=lambda k: np.linalg.norm(k.centroid_px - centre))
    from arclight.receiver.image.pipeline import _contour

    contour, _, _ = _contour(tr)
    rim = cam.intrinsics.project(lum_map["205"].rim(np.linspace(0, 2 * np.pi, 720)), R, t)
    d = np.min(np.linalg.norm(contour[:, None, :] - rim[None], axis=2), axis=1)
    assert len(contour) > 40 and np.percentile(d, 95) < 1.0  # the occluder's straight edge is not taken as rim


def _receiver_with_rims(*ellipses):
    """An image receiver holding one identified track per rim ellipse (rim points as a long exposure gives)."""
    from arclight.geometry.conics import ellipse_points
    from arclight.receiver.image.pipeline import ImageReceiver, Track

    rx = ImageReceiver()
    rx.camera = preset("s2")
    for k, el in enumerate(ellipses):
        tr = Track(np.array([el.x0, el.y0]), el.a)
        tr.rim_long.append(ellipse_points(el, np.linspace(0, 2 * np.pi, 180, endpoint=False)))
        tr.fringe.ids[201 + k] = 1
        tr.short_captures = tr.long_captures = 1
        rx.tracks.append(tr)
    return rx


def test_g_prime_away_from_the_rims_centre_is_not_a_centre():
    from types import SimpleNamespace

    from arclight.geometry.conics import Ellipse
    from arclight.receiver.image.pipeline import _near_centre, _rim_ellipse

    el = Ellipse(100.0, 80.0, 60.0, 40.0, 0.3)
    assert _near_centre(np.array([103.0, 82.0]), el)  # perspective moves G' by a few px at most
    assert not _near_centre(np.array([100.0, 130.0]), el)  # lines of misread strips meeting elsewhere
    for g, kept in ((np.array([103.0, 82.0]), True), (np.array([100.0, 130.0]), False)):
        rx = _receiver_with_rims(el)
        rx.tracks[0].patterns = SimpleNamespace(centre=lambda g=g: g, north=lambda: None)  # strips' lines meet at g
        obs, report = rx.observations()
        assert ("G" in obs.luminaires[0].points_px) == kept and ("dropped" in report[0]) != kept
    assert _rim_ellipse(np.array([1.0, 0.0, -1.0, 0.0, 0.0, -1.0])) is None  # a hyperbola is no rim


def test_rims_seen_nearly_edge_on_are_not_used():
    from arclight.geometry.conics import Ellipse

    # rims as thin as 8 px across are used (rendered S1: within 0.04 px of the truth); thinner ones are not
    rx = _receiver_with_rims(Ellipse(100.0, 80.0, 30.0, 2.5, 0.0), Ellipse(300.0, 80.0, 30.0, 4.0, 0.0))
    obs, report = rx.observations()
    assert [lo.id for lo in obs.luminaires] == ["202"]
    assert "edge-on" in report[0]["why_not_used"] and "why_not_used" not in report[1]


def test_a_thin_lamps_region_mask_holds_the_lamp_not_its_box():
    """The mask is the lamp: closing the fringes' gaps must not fill it out to the box (OpenCV's default border
    did: a 10 px-tall ellipse's mask reached the box's top and bottom, its median fell to the background's and
    the rim's half level with it, 0.5 px outward)."""
    import cv2

    from arclight.receiver.image.regions import find_regions

    img = np.full((120, 160), 8.0, np.float32)
    cv2.ellipse(img, ((80.0, 60.0), (50.0, 12.0), 25.0), 70.0, -1, cv2.LINE_AA)
    img = cv2.GaussianBlur(img, (0, 0), 1.0) + np.random.default_rng(0).normal(0, 1, img.shape)
    grey = np.clip(np.round(img), 0, 255).astype(np.uint8)
    (region,) = find_regions(grey)
    x0, y0, x1, y1 = region.box
    inside = grey[y0:y1, x0:x1][region.mask]
    assert np.mean(inside < 20) < 0.15  # a rim's blur, not the background around the lamp
    assert np.linalg.norm(region.centroid_px - [80, 60]) < 0.3


def test_a_row_mostly_covered_by_a_lit_strip_keeps_the_bodys_level():
    """A strip running along a row (or an occluder hiding the rest of it) can light most of the row's pixels:
    the row's level is the body's, not the strip's (rendered S4 with an occluder: 0.75 -> 1.00 IDs)."""
    from arclight.camera import preset
    from arclight.receiver.image.fringe import row_signal
    from arclight.receiver.image.regions import Region

    roi = np.full((5, 20), 50.0)
    roi[2, :12] = 150.0  # 9 of the row's 14 inner pixels
    mask = np.zeros((5, 20), bool)
    mask[:, 2:18] = True
    level = row_signal(roi, Region((0, 0, 20, 5), mask, 8.0, 1.0, False), preset("s2").shutter, 3120).level
    assert np.allclose(level, 42.0)
