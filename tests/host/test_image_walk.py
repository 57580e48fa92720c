"""A phone walking while it captures (`render --walk`): `locate --walking` fixes each long exposure, its rims
corrected for the walk during the readout (`positioning.walk`), the velocity from the fixes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arclight import cli
from arclight.camera import preset
from arclight.commands.captures import load_map_arg
from arclight.positioning.observations import LuminaireObservation, Observations
from arclight.positioning.walk import walk_corrected, walk_velocity


@pytest.fixture(scope="module")
def walked(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("walk")
    args = ["render", "--walk", "0.7", "--pairs", "2", "--singles", "4", "--seed", "5", "--out", str(out)]
    assert cli.main(args) == 0
    return out


def _truth(path: Path) -> dict:
    return json.loads(path.with_suffix(".json").read_text())["truth"]


def test_a_walking_burst_gets_a_fix_per_long_exposure(walked: Path, capsys) -> None:
    """Each long exposure a consistent fix within a millimetre of where the phone was at its middle row, the
    walk's velocity from them (the images in any order: they are taken in time); as one pose the burst is
    refused, and `locate` says to give --walking."""
    images = sorted(map(str, walked.glob("*.png")))
    capsys.readouterr()
    assert cli.main(["locate", *images, "--map", "s2", "--walking", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [Path(f["capture"]).name for f in d["fixes"]] == ["capture-000-long.png", "capture-002-long.png"]
    for f in d["fixes"]:
        assert f["fix"]["ok"] and f["fix"]["integrity"]["status"] == "ok", f["fix"]["integrity"]
        assert np.linalg.norm(np.array(f["fix"]["t_c_w_m"]) - _truth(Path(f["capture"]))["t_c_w_m"]) < 1e-3
        v_true = np.array(_truth(Path(f["capture"]))["motion"]["velocity_mps"])  # its own: the gait changes it
        assert f["inertial"] and np.linalg.norm(np.array(f["velocity_mps"]) - v_true) < 0.03, (f, v_true)
    by_kind = sorted(images, key=lambda p: "short" in p)  # long, long, short, ...: taken in time order
    assert cli.main(["locate", *by_kind, "--map", "s2", "--walking"]) == 0
    text = capsys.readouterr().out
    speed = float(text.split("walking: ")[1].split(" m/s")[0])
    assert abs(speed - 0.7) < 0.1 and "taken as steady" not in text, text
    assert text.count("its velocity (from the accelerometer's samples") == 2
    assert text.rstrip().endswith("2 of 2 long exposures fixed")
    assert cli.main(["locate", *images, "--map", "s2"]) == 1  # as one pose: refused, and told what to give
    assert "a phone on the move: give --walking for a fix per long exposure" in capsys.readouterr().out


def test_a_gait_without_the_accelerometer_is_refused_and_said(tmp_path: Path, capsys) -> None:
    """The same walk with no accelerometer samples (`render --no-accel`): taken as steady, the gait's change of
    velocity is left in the rims, each exposure is refused, and `locate` says the refusals may be the gait's."""
    args = ["render", "--walk", "0.7", "--pairs", "2", "--singles", "4", "--seed", "5", "--no-accel",
            "--out", str(tmp_path)]
    assert cli.main(args) == 0
    assert not any("linear_accel_samples" in json.loads(p.read_text()) for p in tmp_path.glob("*.json"))
    capsys.readouterr()
    assert cli.main(["locate", *sorted(map(str, tmp_path.glob("*.png"))), "--map", "s2", "--walking"]) == 1
    text = capsys.readouterr().out
    assert "taken as steady" in text and "0 of 2 long exposures fixed" in text
    assert "the refusals may be the gait's, not the map's" in text


def test_accelerometer_samples_with_a_gap_are_not_integrated(walked: Path, tmp_path: Path, capsys) -> None:
    """One capture's accelerometer samples missing from the burst (a gap of a frame): the walk is taken as
    steady and `locate` says why, rather than integrating across what is not there."""
    import shutil

    for f in walked.iterdir():
        shutil.copy(f, tmp_path / f.name)
    side = tmp_path / "capture-001-short.json"
    d = json.loads(side.read_text())
    del d["linear_accel_samples"]
    side.write_text(json.dumps(d))
    cli.main(["locate", *sorted(map(str, tmp_path.glob("*.png"))), "--map", "s2", "--walking"])
    text = capsys.readouterr().out
    assert "taken as steady: the accelerometer's samples leave a gap of more than 20 ms" in text, text
    assert "its velocity (from the accelerometer's samples" not in text


def test_a_walk_without_a_gyroscope_has_the_hands_turns_estimated(tmp_path: Path, capsys) -> None:
    """A 3 deg/s tremor on a 1 m/s walk and no gyroscope: the hand's turn during each readout is estimated
    across the walk (every exposure's rims moved to one position along it), and each exposure is fixed within
    5 mm of its own position (two long exposures; refused with the turns left in)."""
    args = ["render", "--walk", "1", "--turn", "3", "--no-gyro", "--pairs", "2", "--singles", "4", "--seed", "3",
            "--out", str(tmp_path)]
    assert cli.main(args) == 0
    capsys.readouterr()
    assert cli.main(["locate", *sorted(map(str, tmp_path.glob("*.png"))), "--map", "s2", "--walking", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for f in d["fixes"]:
        truth = _truth(Path(f["capture"]))
        assert f["fix"]["integrity"]["status"] in ("ok", "excluded"), f["fix"]["integrity"]
        assert np.linalg.norm(np.array(f["fix"]["t_c_w_m"]) - truth["t_c_w_m"]) < 5e-3  # the bench's worst: 3.9 mm
        rate = np.degrees(np.linalg.norm(truth["motion"]["omega_radps"]))  # the middle row's (the tremor's varies)
        assert f["turn_dps"] is not None and abs(f["turn_dps"] - rate) < 2.5, (f["turn_dps"], rate)


def test_walking_needs_images_with_long_exposures(walked: Path, tmp_path: Path, capsys) -> None:
    """--walking of an observations file, with --per-pose, or of fringe captures alone: one line, exit 2."""
    obs = tmp_path / "obs.json"
    obs.write_text("{}")
    shorts = sorted(map(str, walked.glob("*-short.png")))
    junk = tmp_path / "junk.png"
    junk.write_bytes(bytes(range(256)) * 4)
    for args, said in (([str(obs)], "--walking fixes each long exposure: give the images"),
                       ([str(junk)], "junk.png: not a PNG/JPEG image (its first bytes are no image's)"),
                       ([*shorts, "--per-pose"], "--per-pose and --walking: give one"),
                       (shorts, "a fix on the move needs long (geometry) exposures")):
        assert cli.main(["locate", *args, "--map", "s2", "--walking"]) == 2
        err = capsys.readouterr().err
        assert said in err and len(err.strip().splitlines()) == 1, err


def test_walk_velocity_is_the_slope_and_only_a_walks() -> None:
    """The least-squares slope of the positions; None from one fix, a hand's drift, or a jump no walk makes."""
    t = np.array([0.0, 0.1, 0.2, 0.3])
    v = np.array([0.8, -0.6, 0.0])
    noise = np.array([[1, -1, 0], [-1, 1, 0], [-1, 1, 0], [1, -1, 0]]) * 1e-4
    assert np.allclose(walk_velocity(t, np.outer(t, v) + [1, 2, 1.3] + noise), v, atol=2e-3)
    assert walk_velocity(t[:1], np.zeros((1, 3))) is None
    assert walk_velocity(t, np.outer(t, [0.01, 0, 0])) is None and walk_velocity(t, np.outer(t, [9, 0, 0])) is None


def test_walk_corrected_moves_each_point_by_its_rows_walk() -> None:
    """Standing still nothing moves; walking along +x a point read before the middle row (seen from behind)
    moves towards where the middle row's position sees it, by the walk in that time over the depth; so does
    one accelerating (a gait), and one read from an offset position."""
    cam = preset("s2")
    lum_map = load_map_arg("s2")
    lid, lum = next(iter(lum_map.luminaires.items()))
    C, R = np.array([0.9, 0.9, 1.3]), np.eye(3)
    top = np.array([[2080.0, 10.0]])  # read 15.5 ms before the middle row
    obs = Observations(cam.intrinsics, (LuminaireObservation(lid, top, {"G": top[0]}),))
    still = walk_corrected(obs, cam, lum_map, R, C, np.zeros(3)).luminaires[0]
    assert np.allclose(still.contour_px, top) and np.allclose(still.points_px["G"], top[0])
    moved = walk_corrected(obs, cam, lum_map, R, C, np.array([1.0, 0, 0])).luminaires[0]
    dt = cam.shutter.from_middle_s(top[:, 1], cam.height_px)[0]
    depth = lum.centre_m[2] - C[2]
    assert dt < -0.015
    assert np.allclose(moved.contour_px - top, [[cam.intrinsics.fx_px * dt / depth, 0]], atol=0.05)
    # accelerating (a gait's) at 2 m/s^2 along +x, from standing: read dt^2 further along; and an offset's own
    accel = walk_corrected(obs, cam, lum_map, R, C, np.zeros(3), accel=np.array([2.0, 0, 0])).luminaires[0]
    assert np.allclose(accel.contour_px - top, [[cam.intrinsics.fx_px * dt * dt / depth, 0]], atol=0.005)
    offset = walk_corrected(obs, cam, lum_map, R, C, np.zeros(3), offset_m=np.array([0, 0.01, 0])).luminaires[0]
    assert np.allclose(offset.contour_px - top, [[0, cam.intrinsics.fy_px * 0.01 / depth]], atol=0.05)


def test_lamps_that_move_up_to_two_radii_a_frame_stay_one_track_each() -> None:
    """Three lamps four radii apart moving together (a walk: 0.9 radii a capture at 1 m/s on S2, 1.4 at 1.5 m/s,
    2 at 2.2) for ten captures: three tracks that follow them, the image's motion predicted from all of them
    (`_image_velocity`). A lone lamp has no motion to predict and is matched where it was (up to 1.5 radii)."""
    from arclight.receiver.image.pipeline import ImageReceiver
    from arclight.receiver.image.regions import Region

    yy, xx = np.mgrid[:61, :61]
    disc = (xx - 30) ** 2 + (yy - 30) ** 2 <= 30**2  # radius 30 px

    def region(x: float, y: float) -> Region:
        return Region((int(x) - 30, int(y) - 30, int(x) + 31, int(y) + 31), disc, 0.0, 1.0, False)

    def follow(rx: ImageReceiver, step_px: float, lamps: int) -> list:
        got = []
        for k in range(10):
            regions = [region(500 + step_px * k, 500 + 120 * j) for j in range(lamps)]
            t = 0.0333 * k
            v = rx._image_velocity(np.array([r.centroid_px for r in regions]), t)
            got.append([rx._track_for(r, v, t) for r in regions])
        return got

    for step in (27, 42, 60):
        rx = ImageReceiver()
        got = follow(rx, step, 3)
        assert len(rx.tracks) == 3 and all(a is b for row in got for a, b in zip(row, rx.tracks, strict=True)), step
    rx = ImageReceiver()
    follow(rx, 42, 1)
    assert len(rx.tracks) == 1
    rx = ImageReceiver()
    follow(rx, 60, 1)  # two radii a frame, alone: a new track each time
    assert len(rx.tracks) == 10
