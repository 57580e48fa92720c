"""GOPA landmarks at image level: rendered S3 colour captures -> LED blobs and colours -> grid and code -> named
LED points -> pose, against the renderer's ground truth."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.landmark import SceneLandmark, landmark_leds, render_landmarks
from arclight.capture.render import Exposure, Scene, SceneLuminaire, render
from arclight.positioning.map import LuminaireMap
from arclight.protocol.gopa import code_error
from arclight.receiver.image.colours import add_landmarks, classify, load_colour, read_landmarks, to_colour
from arclight.receiver.image.load import ImageError
from arclight.studies.s3 import CASES, PAPER_MEAN_CM, S3Params, solve_sample
from arclight.studies.s3_image import render_sample

CAM = preset("s3")


def _capture(case: str, index: int, cam=CAM, scene_map: LuminaireMap | None = None):
    """One S3 sample rendered in colour: (rendered, observation-level obs, R, t, map, height below)."""
    return render_sample(1, index, S3Params(case=case), cam, scene_map)


def _whole(r) -> dict:
    return {d["id"]: d for d in r.truth if d["whole"]}


def _point_errors(readings, truth: dict) -> list[float]:
    err = []
    for rd in readings:
        if rd.id is None:
            continue
        assert rd.id in truth  # an identified landmark is one that is really there, whole
        assert set(rd.points_px) == set(truth[rd.id]["points_px"])
        err += [float(np.linalg.norm(rd.points_px[k] - truth[rd.id]["points_px"][k])) for k in rd.points_px]
    return err


@pytest.mark.parametrize("case", CASES)
def test_s3_captures_decode_to_the_codes_and_led_points(case):
    err = []
    for i in range(3):
        r, _, _, _, lum_map, _ = _capture(case, i)
        readings = read_landmarks(to_colour(r.image, CAM, 255), CAM, lum_map)
        truth = _whole(r)
        found = {rd.id for rd in readings if rd.id is not None}
        assert found == set(truth), [rd.why for rd in readings]
        for rd in readings:
            if rd.id is not None:
                assert rd.code_seen == lum_map[rd.id].code
        err += _point_errors(readings, truth)
    assert max(err) < 0.4 and np.mean(err) < 0.15  # px; the observation-level S3 assumes 0.5 px


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_bayer_raw_captures_are_demosaiced_and_decoded(pattern):
    cam = replace(CAM, sensor=replace(CAM.sensor, bayer=pattern))
    r, _, _, _, lum_map, _ = _capture("3d-azimuth", 2, cam)
    assert r.image.ndim == 2  # the raw mosaic
    readings = read_landmarks(to_colour(r.image, cam, 255), cam, lum_map)
    truth = _whole(r)
    assert {rd.id for rd in readings if rd.id} == set(truth)
    assert max(_point_errors(readings, truth)) < 0.6


def test_jpeg_captures_decode_and_poor_ones_are_refused_not_misread():
    from arclight.studies.s3_image import jpeg_roundtrip

    err = []
    for i in range(3):
        r, _, _, _, lum_map, _ = _capture("3d-azimuth-tilt35", i)
        good = read_landmarks(to_colour(jpeg_roundtrip(r.image, 90), CAM, 255), CAM, lum_map)
        assert {rd.id for rd in good if rd.id} == set(_whole(r)), [rd.why for rd in good]
        err += _point_errors(good, _whole(r))
        poor = read_landmarks(to_colour(jpeg_roundtrip(r.image, 40), CAM, 255), CAM, lum_map)
        _point_errors(poor, _whole(r))  # whatever is identified is really there, with its LEDs
    assert np.mean(err) < 0.4


def test_an_led_cut_by_the_image_edge_counts_for_the_code_but_gives_no_point():
    r, _, _, _, lum_map, _ = _capture("3d-azimuth-tilt35", 215)  # one of LM3's LEDs sits on the last column
    cut = {d["id"]: d for d in r.truth}["LM3"]
    assert cut["leds_in_view"] == 17
    readings = {rd.id: rd for rd in read_landmarks(to_colour(r.image, CAM, 255), CAM, lum_map) if rd.id}
    assert set(readings) == {"LM3", "LM4"}
    assert len(readings["LM3"].points_px) == 17
    assert max(_point_errors(list(readings.values()), {d["id"]: d for d in r.truth})) < 0.5


def _mirrored(code: str, m: int, n: int) -> str:
    return "".join(np.array(list(code)).reshape(m, n)[:, ::-1].ravel())


def test_a_mirrored_code_is_not_matched():
    _, _, _, _, lum_map, _ = _capture("3d-level", 0)
    lid = next(iter(_whole(_capture("3d-level", 0)[0])))
    m, n = landmark_leds().default_grid
    mirror = _mirrored(lum_map[lid].code, m, n)
    assert mirror != lum_map[lid].code and code_error(mirror, m, n) is None
    scene = LuminaireMap({**lum_map.luminaires, lid: replace(lum_map[lid], code=mirror)})
    r, *_ = _capture("3d-level", 0, scene_map=scene)
    readings = read_landmarks(to_colour(r.image, CAM, 255), CAM, lum_map)
    assert not [rd for rd in readings if rd.id is not None]
    assert any(f"mirror image of {lid}" in (rd.why or "") for rd in readings)


def test_a_mirrored_image_is_not_read_as_the_landmark():
    r, _, _, _, lum_map, _ = _capture("3d-azimuth", 1)
    assert _whole(r)
    flipped = cv2.flip(r.image, 1)  # as if seen from above the ceiling: the code reads mirrored
    readings = read_landmarks(to_colour(flipped, CAM, 255), CAM, lum_map)
    assert readings and not [rd for rd in readings if rd.id is not None]
    assert all("mirror image of" in rd.why for rd in readings if rd.code_seen and "R" * 3 == rd.code_seen[:3])


def test_a_code_one_swap_away_is_not_matched():
    r, _, _, _, lum_map, _ = _capture("3d-azimuth-tilt35", 3)
    lid = next(iter(_whole(r)))
    code = list(lum_map[lid].code)
    i, j = code.index("G"), code.index("B")
    code[i], code[j] = code[j], code[i]
    wrong = LuminaireMap({**lum_map.luminaires, lid: replace(lum_map[lid], code="".join(code))})
    readings = read_landmarks(to_colour(r.image, CAM, 255), CAM, wrong)
    assert not [rd for rd in readings if rd.id is not None]
    assert any("matches no map landmark" in (rd.why or "") for rd in readings)


@pytest.mark.parametrize("case", CASES)
def test_gopa_on_decoded_observations_is_within_the_s3_targets(case):
    p = S3Params(case=case)
    ml, pub = [], []
    for i in range(4):
        r, obs, R, t, lum_map, dz = _capture(case, 10 + i)
        obs_img, report = add_landmarks(replace(obs, luminaires=()), to_colour(r.image, CAM, 255), CAM, lum_map)
        assert [e["id"] for e in report if e["id"]] == list(_whole(r))
        out = solve_sample(obs_img, R, t, lum_map, dz, p)
        assert out["gopa-ml"][0] is not None and out["gopa"][0] is not None, out
        ml.append(out["gopa-ml"][0])
        pub.append(out["gopa"][0])
    assert max(ml) < 0.04 and np.mean(ml) < 0.02  # arclight's target: gopa-ml within 2 cm (S3)
    if "tilt" not in case:  # the published algorithm's level cases: the paper's hardware means
        assert np.mean(pub) * 100 < PAPER_MEAN_CM[case]


def test_landmarks_over_a_white_luminaire_capture():
    r0, obs, R, t, lum_map, _ = _capture("3d-level", 4)
    lid = next(iter(_whole(r0)))
    g = lum_map[lid]
    lamp = replace(g, id="W1", centre_m=g.centre_m + np.array([0.45, 0.0, 0.0]), radius_m=0.1, extra_points_m={},
                   code=None)
    rng = np.random.default_rng(7)
    exp = Exposure(0.0, CAM.shutter.exposure_s)
    base = render(CAM, Scene((SceneLuminaire(lamp, brightness_e_per_s=4e6),)), R, t, exp, rng)
    r = render_landmarks(CAM, (SceneLandmark(g),), R, t, exp, rng, base=base)
    u, v = np.round(r.truth[0]["G_px"]).astype(int)
    assert r.truth[0]["id"] == "W1" and r.image[v, u].min() > 120  # the lamp is there, white, in every channel
    readings = read_landmarks(to_colour(r.image, CAM, 255), CAM, lum_map)
    assert [rd.id for rd in readings if rd.id] == [lid]
    assert max(_point_errors(readings, _whole(r))) < 0.4


def test_colours_are_told_by_hue_and_white_is_unknown():
    leds = landmark_leds()
    for letter, rgb in leds.camera_rgb.items():
        assert classify(np.array(rgb[::-1]), 0.3)[0] == letter  # (B, G, R) sums
    assert classify(np.array([1.0, 1.0, 0.95]), 0.3)[0] == "?"  # a saturated white core: no guess
    assert classify(np.zeros(3), 0.3)[0] == "?"


def test_grey_and_bad_files_give_one_clear_error(tmp_path):
    with pytest.raises(ImageError, match="grey image has no colours"):
        to_colour(np.zeros((480, 640), np.uint8), CAM, 255)
    with pytest.raises(ImageError, match="no such file"):
        load_colour(tmp_path / "missing.png", CAM)
    junk = tmp_path / "junk.png"
    junk.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ImageError, match="not a PNG"):
        load_colour(junk, CAM)
    r, *_ = _capture("2d", 0)
    path = tmp_path / "s3.png"
    cv2.imwrite(str(path), r.image)
    assert np.array_equal(load_colour(path, CAM), r.image.astype(np.float32))


def test_the_image_bench_study_reports_every_figure():
    from arclight.studies.s3_image import CASES as IMAGE_CASES
    from arclight.studies.s3_image import run_study

    res = run_study(3, 1, 1, False, cases=(IMAGE_CASES[-1],))["3d-level-30mm"]
    assert res["pitch_m"] == 0.03 and res["identified_share"] == 1.0 and res["wrong_ids"] == 0
    assert res["image:gopa-ml"]["fixes"] == 3 and res["observation:gopa"]["fixes"] == 3
    assert res["led_err_px"]["max"] < 0.4


def test_a_malformed_landmark_entry_names_the_problem(tmp_path, repo_root):
    import json

    from arclight.capture.shape import ShapeError

    good = json.loads((repo_root / "hardware" / "luminaire.json").read_text())
    for patch, words in ((lambda d: d.pop("landmark"), "landmark entry malformed"),
                         (lambda d: d["landmark"].update(pitch_m=0.003), "pitch_m > emitter_diameter_m"),
                         (lambda d: d["landmark"]["camera_rgb"].pop("G"), "malformed")):
        d = json.loads(json.dumps(good))
        patch(d)
        p = tmp_path / "luminaire.json"
        p.write_text(json.dumps(d))
        with pytest.raises(ShapeError, match=words):
            landmark_leds(p)


def test_arclight_decode_reads_landmarks_from_a_colour_capture(tmp_path, capsys):
    import json

    from arclight.cli import main

    r, _, _, _, lum_map, _ = _capture("3d-level", 3)
    img = tmp_path / "landmark.png"
    cv2.imwrite(str(img), r.image)
    m = tmp_path / "map.json"
    m.write_text(json.dumps(lum_map.to_dict()))
    assert main(["decode", str(img), "--map", str(m), "--camera", "s3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ids = {lo["id"] for lo in out["observations"]["luminaires"]}
    assert ids & set(_whole(r))  # a landmark wholly in view is identified by its code
    for lo in out["observations"]["luminaires"]:
        assert any(k.startswith("r0c") for k in lo.get("points_px", {}))


def test_locate_takes_the_phones_accelerometer_from_a_sidecar_or_the_command_line(tmp_path, capsys):
    """S3 tilted up to 35 deg, from the image files: published GOPA needs the accelerometer for its tilt (eq. 12-14);
    a capture's sidecar `accelerometer_mps2` (or --accelerometer) gives it, and without it the tilted fixes are
    decimetres off."""
    import json

    from arclight.capture.session import write_session
    from arclight.cli import main

    errors: dict[str, list[float]] = {"none": [], "sidecar": [], "option": []}
    for i in range(10, 16):
        r, obs, R, t, lum_map, _ = _capture("3d-azimuth-tilt35", i)
        (tmp_path / "map.json").write_text(json.dumps(lum_map.to_dict()))
        image = write_session(tmp_path / f"pose{i}", CAM, [r], R, t)[0]
        side = json.loads(image.with_suffix(".json").read_text())
        acc = obs.accelerometer_mps2  # the sample's reading: 0.5 deg of noise per axis
        for mode in errors:
            side.pop("accelerometer_mps2", None)
            if mode == "sidecar":
                side["accelerometer_mps2"] = acc.tolist()
            image.with_suffix(".json").write_text(json.dumps(side))
            more = [f"--accelerometer={','.join(map(str, acc))}"] if mode == "option" else []  # "=": AX < 0
            assert main(["locate", str(image), "--map", str(tmp_path / "map.json"), "--camera", "s3",
                         "--algorithm", "gopa", "--json", *more]) == 0
            errors[mode].append(float(np.linalg.norm(np.array(json.loads(capsys.readouterr().out)["t_c_w_m"]) - t)))
    assert errors["sidecar"] == pytest.approx(errors["option"], abs=1e-6)
    assert np.median(errors["sidecar"]) < 0.08 and np.median(errors["none"]) > 0.2, errors


def test_a_sidecar_accelerometer_that_is_not_one_is_refused(tmp_path, capsys):
    import json

    from arclight.capture.session import write_session
    from arclight.cli import main

    r, _, R, t, _, _ = _capture("3d-level", 1)
    image = write_session(tmp_path, CAM, [r], R, t)[0]
    side = json.loads(image.with_suffix(".json").read_text())
    for bad in ([0, 0], [0, 0, 0], ["a", 1, 2], [0, 0, float("inf")]):
        image.with_suffix(".json").write_text(json.dumps({**side, "accelerometer_mps2": bad}))
        assert main(["locate", str(image), "--map", "s1", "--camera", "s3"]) == 2
        assert "accelerometer_mps2: expected [ax, ay, az]" in capsys.readouterr().err
    for bad in ("0,0", "x", ""):
        assert main(["locate", str(image), "--map", "s1", f"--accelerometer={bad}"]) == 2
        assert f"--accelerometer: expected [ax, ay, az] in m/s^2 in the camera frame (about 9.8 long at rest), " \
               f"got {bad!r}" in capsys.readouterr().err
