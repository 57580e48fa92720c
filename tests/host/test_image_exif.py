"""A phone's photo says its exposure and time in EXIF, not in a sidecar: the receiver reads them there
(`receiver.image.load.exif_exposure_and_time`, `commands.captures.load_captures`), and rendered JPEGs carry them
as a phone's do (`capture.session._with_exif`)."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from arclight import cli
from arclight.commands.captures import _capture_times, load_camera_arg, load_captures
from arclight.receiver.image.load import _exposure, _taken, exif_exposure_and_time


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """S2 rendered as JPEG (two dual-exposure pairs and two fringe captures): the folder as written (sidecars)
    and the same photos bare, as a phone leaves them."""
    root = tmp_path_factory.mktemp("exif")
    caps, bare = root / "caps", root / "bare"
    assert cli.main(["render", "--site", "s2", "--pose", "0.9,0.9,1.3", "--tilt", "15", "--pairs", "2",
                     "--singles", "2", "--jpeg", "90", "--seed", "3", "--out", str(caps)]) == 0
    bare.mkdir()
    for p in caps.glob("*.jpg"):
        shutil.copy(p, bare / p.name)
    return caps, bare


def test_a_bare_phone_jpeg_is_timed_and_exposed_by_its_exif(shots) -> None:
    """Without sidecars each photo's exposure (so geometry or fringe capture) and time come from its EXIF: the
    same as the sidecars say, the times from the first photo and not good to a chip."""
    caps, bare = shots
    cam = load_camera_arg("s2")
    told = load_captures(sorted(caps.glob("*.jpg")), cam)
    read = load_captures(sorted(bare.glob("*.jpg")), cam)
    assert [c.is_long for c in read] == [c.is_long for c in told] == [True, False, True, False, False, False]
    assert [c.exposure_s for c in read] == pytest.approx([c.exposure_s for c in told], rel=1e-6)
    t_told = np.array([c.t0_s for c in told])
    assert np.allclose([c.t0_s for c in read], t_told - t_told[0], atol=1.5e-3)  # EXIF's milliseconds
    assert all(c.timed for c in told) and not any(c.timed for c in read)


def test_a_bare_phone_jpeg_locates_as_with_its_sidecars(shots, capsys) -> None:
    """`locate` on the bare photos: every luminaire with its rim, G' and M' (from the long exposures EXIF names),
    and the fix of the sidecars' folder."""
    fixes = []
    for folder in shots:
        assert cli.main(["locate", *map(str, sorted(folder.glob("*.jpg"))), "--map", "s2", "--json"]) == 0
        fixes.append(json.loads(capsys.readouterr().out))
    told, read = fixes
    assert read["luminaires_used"] == told["luminaires_used"] and len(read["luminaires_used"]) >= 4
    assert np.linalg.norm(np.subtract(read["t_c_w_m"], [0.9, 0.9, 1.3])) < 0.01
    assert np.allclose(read["t_c_w_m"], told["t_c_w_m"], atol=1e-4)


def test_exif_fields_are_parsed_or_left_out() -> None:
    """EXIF's time with its sub-second digits, and exposures a camera can take; anything else is no value."""
    assert _taken("2026:12:18 05:52:36", "123") - _taken("2026:12:18 05:52:35", "9") == pytest.approx(0.223)
    assert _taken("2026:12:18 05:52:36\x00", None) == _taken("2026:12:18 05:52:36", "")
    assert _taken("    :  :     :  :  ", "1") is None and _taken(None, None) is None
    assert _exposure(1e-5) == 1e-5 and _exposure("1/8000") is None
    assert all(_exposure(v) is None for v in (0, -1e-3, float("inf"), float("nan"), 3600, None, b"x"))


def test_a_photo_without_usable_exif_has_none(tmp_path, capfd) -> None:
    """A PNG without EXIF, a JPEG whose EXIF segment is garbage (Pillow warns "Corrupt EXIF data"), one Pillow
    cannot identify (a stray marker; it raises): no exposure, no time, no warning, nothing on stderr."""
    import warnings

    img = (np.random.default_rng(1).random((48, 64)) * 255).astype(np.uint8)
    (tmp_path / "plain.png").write_bytes(cv2.imencode(".png", img)[1].tobytes())
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    junk = b"Exif\x00\x00MM\x00*\x00\x00\x00\x08\xff\xff" + bytes(range(40))
    (tmp_path / "junk.jpg").write_bytes(jpeg[:2] + b"\xff\xe1" + (len(junk) + 2).to_bytes(2, "big") + junk + jpeg[2:])
    (tmp_path / "marker.jpg").write_bytes(jpeg[:2] + b"\xff\x01\x00\x04ab" + jpeg[2:])
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        for name in ("plain.png", "junk.jpg", "marker.jpg"):
            assert exif_exposure_and_time(tmp_path / name) == (None, None), name
    assert not said, [str(w.message) for w in said]
    assert capfd.readouterr().err == ""


def test_capture_times_take_one_clock() -> None:
    """A sidecar's t0_s is to the row; the images without one take EXIF times (from the earliest) only when all
    of them have one, else the frame clock (EXIF times and the frame clock are not mixed among them)."""
    frame = 1 / 30
    assert _capture_times([{}, {}, {}], [100.5, 100.25, 101.0], frame) == [(0.25, False), (0.0, False), (0.75, False)]
    assert _capture_times([{}, {}], [100.5, None], frame) == [(0.0, True), (frame, True)]
    assert _capture_times([{"t0_s": 7.0}, {}], [None, 5.0], frame) == [(7.0, True), (0.0, False)]


def test_an_exif_time_places_no_chip_on_the_schedule(shots, monkeypatch) -> None:
    """The fringe stage gets a capture's time only when it is good to a chip (a sidecar's): the cycle stitcher
    and the long-burst fold would put a photo's chips milliseconds (tens of chips) off."""
    from arclight.receiver.image import pipeline

    caps, bare = shots
    cam, seen = load_camera_arg("s2"), []
    real = pipeline.decode_fringes
    monkeypatch.setattr(pipeline, "decode_fringes", lambda level, shutter, rates, t_start, *rest:
                        seen.append(t_start) or real(level, shutter, rates, t_start, *rest))
    for folder, timed in ((caps, True), (bare, False)):
        seen.clear()
        rx = pipeline.ImageReceiver()
        for c in load_captures(sorted(folder.glob("*.jpg")), cam):
            rx.add(c)
        assert seen and all((t is not None) == timed for t in seen), (folder.name, seen)


def test_a_portrait_photo_is_read_in_the_sensors_rows(shots, tmp_path) -> None:
    """A phone held upright stores its landscape rows with EXIF orientation 6 (show turned 90 degrees): the
    receiver reads the rows as the sensor read them out (the rolling shutter's and the calibration's), so the
    photo is taken as it is, not refused as turned; pixels turned for real are refused."""
    from PIL import Image

    caps, _ = shots
    rows = cv2.imread(str(sorted(caps.glob("*.jpg"))[0]), cv2.IMREAD_GRAYSCALE)
    jpeg = cv2.imencode(".jpg", rows, [cv2.IMWRITE_JPEG_QUALITY, 95])[1].tobytes()  # no EXIF of its own
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90 CW to show
    app1 = exif.tobytes()
    at = 4 + int.from_bytes(jpeg[4:6], "big")  # after SOI and the JFIF APP0 OpenCV writes
    tagged = tmp_path / "portrait.jpg"
    tagged.write_bytes(jpeg[:at] + b"\xff\xe1" + (len(app1) + 2).to_bytes(2, "big") + app1 + jpeg[at:])
    cam = load_camera_arg("s2")
    got = load_captures([tagged], cam)[0].image.grey
    assert got.shape == (cam.height_px, cam.width_px)
    assert np.array_equal(got, cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE))
    turned = tmp_path / "turned.png"
    turned.write_bytes(cv2.imencode(".png", cv2.rotate(got, cv2.ROTATE_90_CLOCKWISE))[1].tobytes())
    with pytest.raises(cli.CliError, match="turned by 90 degrees: its pixels were turned"):
        load_captures([turned], cam)


def test_a_survey_of_bare_phone_photos_names_a_wrong_entry(tmp_path, capsys) -> None:
    """The commissioning chain of README on photos as a phone leaves them: the docs layout planned (`plan-survey
    --min-rows 140 --schedule`), every pose rendered as JPEG with EXIF and its sidecars deleted, and audited
    against a map with 206's entry 5 cm off: 206 named and placed, every other entry consistent."""
    layout = Path(__file__).resolve().parents[2] / "docs" / "site-layout.toml"
    plan, caps = tmp_path / "plan.json", tmp_path / "caps"
    assert cli.main(["plan-survey", "--map", str(layout), "--camera", "s2", "--min-rows", "140", "--schedule",
                     "1,2,50000", "--out", str(plan), "--jobs", "1"]) == 0
    assert cli.main(["render", "--site", str(layout), "--plan", str(plan), "--jpeg", "90", "--out", str(caps)]) == 0
    for side in caps.glob("pose-*/*.json"):
        side.unlink()
    capsys.readouterr()
    from arclight.commands.captures import load_map_arg
    from arclight.positioning.audit import _corrected

    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_corrected(load_map_arg(str(layout)), {"206": np.array([0.05, 0, 0])}).to_dict()))
    poses = sorted(map(str, caps.glob("pose-*")))
    assert cli.main(["audit", "--map", str(wrong), *poses, "--schedule", "1,2,50000", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    verdicts = {x["id"]: x for x in d["luminaires"]}
    assert verdicts["206"]["verdict"] == "moved" and verdicts["206"]["placed"]
    assert np.linalg.norm(np.array(verdicts["206"]["offset_mm"]) + [50, 0, 0]) < 5
    assert all(x["verdict"] == "consistent" for k, x in verdicts.items() if k != "206"), verdicts
    roll = tmp_path / "roll"  # the same photos in one folder, as a phone's camera roll holds them
    roll.mkdir()
    for n, photo in enumerate(sorted(caps.glob("pose-*/*.jpg"))):  # pose by pose, in capture order
        shutil.copy(photo, roll / f"IMG_{n:04d}.jpg")
    # grouped by their EXIF times, as audit groups them: into the planned poses (the flat folder's audit:
    # test_image_poses)
    from arclight.commands.imaging import captures_by_pose

    sizes = [len(list(Path(q).glob("*.jpg"))) for q in poses]
    names = [f"IMG_{n:04d}.jpg" for n in range(sum(sizes))]
    groups = captures_by_pose(argparse.Namespace(camera="s2"), sorted(roll.glob("*.jpg")))
    assert [[p.name for p in g.paths] for g in groups] == [
        names[a:a + k] for a, k in zip(np.cumsum([0, *sizes[:-1]]), sizes, strict=True)]
    # the geometry captures told apart by their EXIF exposure: G' and M' from their strips (fringe rows alone
    # give a rim, and an audit nearly as good here, but no G'/M')
    assert cli.main(["decode", *map(str, sorted((caps / "pose-0").glob("*.jpg"))), "--map", str(layout),
                     "--schedule", "1,2,50000", "--json"]) == 0
    named = [e for e in json.loads(capsys.readouterr().out)["luminaires"] if e.get("id") is not None]
    assert len(named) >= 3 and all(e["points"] == ["G", "M"] for e in named), named
