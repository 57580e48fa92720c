"""S5 (Luxapose-style frequency-beacon photos, issue 7 item 5): a rendered phone JPEG gives each lamp's
frequency within 1 % and an AoA fix within 5 cm; three lamps (the P3P case: up to four poses fit the centres)
are resolved by the lamps' outlines or a tilt prior, or refused, never answered with a wrong pose."""

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.render import Exposure, render
from arclight.capture.session import encode_image
from arclight.commands.render import build_scene, pose_from_args
from arclight.positioning import locate
from arclight.positioning.aoa import p3p_poses
from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.receiver.image.load import load_image
from arclight.receiver.image.pipeline import Capture, ImageReceiver, identify_frequencies
from arclight.studies.sites import s5_map

# three lamps whole in view (F1, F2, F5: a right triangle of the grid); all four P3P poses of their centres
# are on the lit side, so the centres alone cannot say which is the camera's
THREE_LAMP_T = np.array([0.45, 0.20, 1.20])
THREE_LAMP_YAW_DEG = 30.0


def _three_lamp_pose() -> tuple[np.ndarray, np.ndarray]:
    return pose_from_args(THREE_LAMP_T, 0.0, THREE_LAMP_YAW_DEG)[0], THREE_LAMP_T


@pytest.fixture(scope="module")
def s5_photo(tmp_path_factory):
    """One S5 JPEG (q90, sRGB, Bayer phone sensor) at the three-lamp pose, decoded with the S5 map."""
    cam = preset("s5")
    rng = np.random.default_rng(51)
    scene, lum_map = build_scene("s5", 50, None, rng)
    R, t = _three_lamp_pose()
    r = render(cam, scene, R, t, Exposure(0.37, cam.shutter.exposure_s, 1.0), rng)
    path = Path(tmp_path_factory.mktemp("s5")) / "photo.jpg"
    path.write_bytes(encode_image(cam, r, 90))
    rx = ImageReceiver()
    rx.add(Capture(load_image(path), cam, 0.0, cam.shutter.exposure_s))
    obs, report = rx.observations()
    obs = identify_frequencies(report, obs, rx.tracks, lum_map)
    return lum_map, R, t, r.truth, obs, report


def test_s5_photo_gives_every_lamp_within_one_percent(s5_photo):
    lum_map, _, _, truth, obs, report = s5_photo
    whole = {d["id"] for d in truth if d["whole"]}
    named = {e["id"]: e for e in report if e.get("id_from") == "frequency"}
    assert whole <= set(named)  # every lamp wholly in view is identified ...
    for lid, e in named.items():  # ... and every identification is right, within 1 % (0.2 % here)
        near = min(truth, key=lambda d: np.linalg.norm(np.array(d["G_px"]) - e["centroid_px"]))
        assert near["id"] == lid
        assert abs(e["freq_hz"] / lum_map[lid].freq_hz - 1) < 0.002
        assert e["confidence"] > 0.9  # 0.2 % off against the 3 % match tolerance, a whole rim


def test_s5_photo_three_lamp_aoa_fix_within_5_cm(s5_photo):
    lum_map, _, t, _, obs, _ = s5_photo
    fix = locate("aoa", obs, lum_map)
    assert fix.ok, fix.reason
    assert len(fix.luminaires_used) == 3 and fix.details["p3p_poses"] == 4  # the ambiguous case ...
    assert fix.details["consistent"] == 1  # ... told apart by the lamps' outlines
    assert np.linalg.norm(fix.t_c_w - t) < 0.05


def _three_lamp_observations(outlines: bool) -> tuple[Observations, LuminaireMap, np.ndarray, np.ndarray]:
    cam = preset("s5").intrinsics
    full = s5_map()
    R, t = _three_lamp_pose()
    lobs, lums = [], {}
    for lid in ("F1", "F2", "F5"):
        g = full[lid]
        c = cam.project(g.centre_m[None], R, t)[0]
        rim = cam.project(g.rim(np.linspace(0, 2 * np.pi, 48, endpoint=False)), R, t) if outlines else np.zeros((0, 2))
        lobs.append(LuminaireObservation(lid, rim, {}, centroid_px=c))
        lums[lid] = g if outlines else Luminaire(lid, g.centre_m)  # point lamps: no radius in the map
    return Observations(cam, tuple(lobs), 0.3), LuminaireMap(lums), R, t


def test_three_point_lamps_are_refused_with_the_reason():
    obs, lum_map, _, _ = _three_lamp_observations(outlines=False)
    fix = locate("aoa", obs, lum_map)
    assert not fix.ok
    assert "4 remain consistent" in fix.reason and "tilt prior" in fix.reason


@pytest.mark.parametrize("prior", ["outlines", "accelerometer", "imu"])
def test_three_lamps_resolved_by_outlines_or_a_tilt_prior(prior):
    obs, lum_map, R, t = _three_lamp_observations(outlines=prior == "outlines")
    if prior == "accelerometer":
        obs = replace(obs, accelerometer_mps2=R.T @ np.array([0.0, 0.0, 9.81]))
    elif prior == "imu":
        obs = replace(obs, orientation_prior=cv2.Rodrigues(np.deg2rad([2.0, -1.0, 40.0]))[0] @ R)  # yaw unknown
    fix = locate("aoa", obs, lum_map)
    assert fix.ok, fix.reason
    assert np.linalg.norm(fix.t_c_w - t) < 1e-6


def test_p3p_finds_the_true_pose_also_near_the_danger_cylinder():
    K = preset("s5").intrinsics.K
    m = s5_map()
    rng = np.random.default_rng(7)
    for _ in range(100):  # exact centres, random non-collinear triples and poses under the grid
        ids = [["F1", "F2", "F5"], ["F2", "F3", "F4"], ["F1", "F5", "F6"], ["F3", "F4", "F5"]][rng.integers(4)]
        t = np.array([rng.uniform(-0.2, 2.0), rng.uniform(-0.2, 1.1), rng.uniform(0.8, 1.5)])
        R = cv2.Rodrigues(np.r_[rng.normal(0, 0.15, 2), 0.0])[0] @ pose_from_args(t, 0, rng.uniform(0, 360))[0]
        W = np.array([m[i].centre_m for i in ids])
        P = (W - t) @ R
        pix = P[:, :2] / P[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
        assert min(np.linalg.norm(tc - t) for _, tc in p3p_poses(K, W, pix)) < 1e-6
    # on the circle through F1, F2, F5 (a corner of their square): a double root, which 0.5 px of noise on the
    # centres turns complex (the exact roots left are 1.4 m off); the near-root, refined, gives it to mm
    t = np.array([0.976, 0.093, 1.06])
    R = pose_from_args(t, 0.0, 20.0)[0]
    W = np.array([m[i].centre_m for i in ("F2", "F5", "F1")])
    P = (W - t) @ R
    pix = P[:, :2] / P[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2] + [[-0.3, -0.1], [-0.2, 0.2], [0.0, -0.1]]
    assert min(np.linalg.norm(tc - t) for _, tc in p3p_poses(K, W, pix)) < 0.01


def test_a_frequency_between_two_map_entries_names_neither():
    m = LuminaireMap({k: Luminaire(k, np.array([i, 0.0, 2.7]), 0.06, freq_hz=f)
                      for i, (k, f) in enumerate({"A": 8500.0, "B": 9000.0}.items())})
    assert m.by_frequency(8510.0, 0.03).id == "A" and m.by_frequency(8990.0, 0.03).id == "B"
    assert m.by_frequency(8745.0, 0.03) is None  # within 3 % of both: the nearer one would be a guess
    assert [x.id for x in m.frequency_matches(8745.0, 0.03)] == ["A", "B"]


def test_four_lamps_drop_the_one_whose_centre_disagrees():
    # a fourth lamp cut by the image edge: half its rim seen, its centre 20 px off; the four centres' least
    # squares would move the camera by cm, and their rms (px) shows it; the lamp is dropped, the rest decide
    obs, lum_map, R, t = _three_lamp_observations(outlines=True)
    cam = obs.camera
    g = s5_map()["F4"]
    half = cam.project(g.rim(np.linspace(0, np.pi, 24)), R, t)
    c = cam.project(g.centre_m[None], R, t)[0] + [20.0, 0.0]
    obs = replace(obs, luminaires=obs.luminaires + (LuminaireObservation("F4", half, {}, centroid_px=c),))
    lum_map = LuminaireMap({**lum_map.luminaires, "F4": g})
    fix = locate("aoa", obs, lum_map)
    assert fix.ok, fix.reason
    assert fix.details["dropped"] == "F4" and np.linalg.norm(fix.t_c_w - t) < 1e-6
