"""A survey walk's captures grouped by camera pose (receiver.image.poses), and the commands that take a walk's
flat folder: `arclight locate --per-pose` (one fix per pose) and `arclight audit` (the walk's poses as its survey).

The walk is rendered once per module: S2 from (0.90, 0.90, 1.27), again there with 0.2 deg of hand jitter (the
lamps move 11 px), 10 cm sideways from there, then at (1.35, 0.90, 1.27); into one folder in time order, each
capture one frame after the last (no pause: the images alone must tell the poses apart)."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from arclight import cli
from arclight.receiver.image.poses import PoseParams, group_by_pose

# (pose, tilt deg, pairs): the first two are one pose (jitter), then a 10 cm step, then 35 cm on
WALK = (((0.90, 0.90, 1.27), 0.0, 2), ((0.90, 0.90, 1.27), 0.2, 1), ((1.00, 0.90, 1.27), 0.0, 1),
        ((1.35, 0.90, 1.27), 0.0, 2))
POSES = [[0, 1, 2, 3, 4, 5], [6, 7], [8, 9, 10, 11]]  # the captures of each camera pose in the flat folder
FRAME_S = 1 / 30


@pytest.fixture(scope="module")
def walk(tmp_path_factory) -> Path:
    """The walk's flat folder: walk-NNN-long/short.png with their sidecars, t0_s rising one frame a capture."""
    root = tmp_path_factory.mktemp("walk")
    flat = root / "flat"
    flat.mkdir()
    n, t = 0, 10.0
    for i, (pose, tilt, pairs) in enumerate(WALK):
        out = root / f"render{i}"
        assert cli.main(["render", "--site", "s2", "--pose", ",".join(map(str, pose)), "--tilt", str(tilt),
                         "--pairs", str(pairs), "--seed", str(i), "--out", str(out)]) == 0
        images = sorted(out.glob("*.png"))
        first = json.loads(images[0].with_suffix(".json").read_text())["t0_s"]
        for p in images:
            side = json.loads(p.with_suffix(".json").read_text())
            side["t0_s"] = side["t0_s"] - first + t  # the session's own spacing kept, after the last capture
            name = f"walk-{n:03d}-{p.stem.rsplit('-', 1)[1]}"
            shutil.copy(p, flat / f"{name}.png")
            (flat / f"{name}.json").write_text(json.dumps(side))
            n += 1
        t = side["t0_s"] + FRAME_S
    return flat


def _captures(walk: Path) -> list:
    from arclight.commands.captures import load_camera_arg, load_captures

    return load_captures(sorted(walk.glob("*.png")), load_camera_arg("s2"))


def test_walk_is_grouped_into_its_three_poses(walk) -> None:
    """Jitter of 0.2 deg stays in its pose, a 10 cm step and a 35 cm one start new ones."""
    assert group_by_pose(_captures(walk)) == POSES


def test_a_pause_starts_a_new_pose(walk) -> None:
    """The same pose's captures 5 s apart (a walk off and back) are two poses; 0.9 s apart one."""
    caps = _captures(walk)[:4]
    for pause, groups in ((5.0, [[0, 1], [2, 3]]), (0.9, [[0, 1, 2, 3]])):
        later = caps[:2] + [replace(c, t0_s=c.t0_s + pause) for c in caps[2:]]
        assert group_by_pose(later) == groups, pause


def _disc(radius_px: float, centre_px: tuple[float, float], t0_s: float):  # noqa: ANN202 - Capture
    """A capture of one lamp right above the camera (at the image centre): a bright disc on a noisy background."""
    from arclight.commands.captures import load_camera_arg
    from arclight.receiver.image.load import LoadedImage
    from arclight.receiver.image.pipeline import Capture

    cam = load_camera_arg("s2").scaled(832, 624)
    img = np.random.default_rng(int(t0_s * 100)).normal(200, 5, (624, 832)).clip(0, 4095).astype(np.uint16)
    centre = (int(round(centre_px[0] * 16)), int(round(centre_px[1] * 16)))
    cv2.circle(img, centre, int(round(radius_px * 16)), 3000, -1, cv2.LINE_AA, shift=4)
    return Capture(LoadedImage("disc", img, 12, 1), cam, t0_s, 5e-3)


def test_a_step_straight_up_under_a_lamp_starts_a_new_pose() -> None:
    """A lamp at the image centre does not move when the camera rises: its size does (4 %; 1 px jitter stays)."""
    caps = [_disc(50, (416, 312), 0.0), _disc(50, (417, 312), 0.03), _disc(52, (417, 312), 0.06)]
    assert group_by_pose(caps) == [[0, 1], [2]]
    assert group_by_pose(caps, PoseParams(max_size_change=0.05)) == [[0, 1, 2]]


def test_a_hands_turn_between_captures_stays_one_pose() -> None:
    """A lamp 0.8 deg further two frames later (a 12 deg/s turn: a hand framing the shot) is the same pose; one
    frame later (24 deg/s), or with no turn allowed for, a new one; 1.2 deg half a second later (beyond a
    tremor's swing, at 2.4 deg/s) a new one too."""
    first = _disc(50, (416, 312), 0.0)
    px = float(np.radians(0.8) * first.camera.intrinsics.fx_px)
    later = _disc(50, (416 + px, 312), 2 * FRAME_S)
    assert group_by_pose([first, later]) == [[0, 1]]
    assert group_by_pose([first, replace(later, t0_s=FRAME_S)]) == [[0], [1]]
    assert group_by_pose([first, later], PoseParams(max_turn_radps=0.0)) == [[0], [1]]
    stepped = _disc(50, (416 + 1.5 * px, 312), 0.5)  # 1.2 deg half a second later: a slow step, not a turn
    assert group_by_pose([first, stepped]) == [[0], [1]]


def test_locate_per_pose_gives_one_fix_per_pose(walk, capsys, monkeypatch) -> None:  # noqa: ANN001
    """Three fixes, each within 2 cm of its pose; the text names each pose's captures. The first pose's jittered
    long exposure (11 px off the others) is aligned by its estimated orientation and used; where no turn is
    estimated it is left out (pooled unaligned, its rim failed the integrity test). Given as one pose, the walk's
    captures are not taken for a hand's turns (the lamps moved hundreds of px between them)."""
    import arclight.positioning.turns as turns

    images = sorted(map(str, walk.glob("*.png")))
    truth = [WALK[0][0], WALK[2][0], WALK[3][0]]
    for aligned in (True, False):
        if not aligned:
            monkeypatch.setattr(turns, "plausible_turns", lambda *a, **k: (None, None))
        assert cli.main(["locate", *images, "--map", "s2", "--per-pose", "--json"]) == 0
        fixes = json.loads(capsys.readouterr().out)
        monkeypatch.undo()
        assert [len(f["captures"]) for f in fixes] == [len(g) for g in POSES]
        assert [f["left_out"] for f in fixes] == [[] if aligned else [images[4]], [], []]
        assert ("turns" in fixes[0]) is aligned
        for f, t in zip(fixes, truth, strict=True):
            assert f["fix"]["ok"] and np.linalg.norm(np.array(f["fix"]["t_c_w_m"]) - t) < 0.02, (f, t)
    # without a long exposure a pose has no fix: exit 1, the pose named; an observations file is refused
    assert cli.main(["locate", images[1], *images[8:], "--map", "s2", "--per-pose"]) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"pose 1: {images[1]} (1 capture)" and "no long (geometry) exposure" in out[1]
    assert out[-1] == "1 of 2 poses fixed; no fix for pose 1"
    # without --per-pose the walk is one pose: no fix, and the last line names the poses and the flag
    estimated = []
    monkeypatch.setattr(turns, "plausible_turns", lambda *a, **k: estimated.append(1) or (None, None))
    assert cli.main(["locate", *images, "--map", "s2"]) == 1 and not estimated
    monkeypatch.undo()
    assert capsys.readouterr().out.splitlines()[-1] == ("the captures look like 3 camera poses, starting at "
                                                        "walk-000-long.png, walk-006-long.png, walk-008-long.png: "
                                                        "give --per-pose for a fix per pose")
    side = walk / "walk-000-long.json"
    assert cli.main(["locate", str(side), "--map", "s2", "--per-pose"]) == 2
    assert "--per-pose groups images" in capsys.readouterr().err


def test_audit_names_the_moved_entry_from_the_flat_folder(walk, tmp_path, capsys) -> None:
    """The walk's folder as the survey of `arclight audit`: 205 moved 5 cm in the map is named and placed."""
    from arclight.commands.captures import load_map_arg
    from arclight.positioning.audit import _corrected

    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_corrected(load_map_arg("s2"), {"205": np.array([0.05, 0, 0])}).to_dict()))
    assert cli.main(["audit", "--map", str(wrong), str(walk), "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert d["poses_used"] == 3
    lum = {x["id"]: x for x in d["luminaires"]}
    assert lum["205"]["verdict"] == "moved" and lum["205"]["placed"]
    assert np.linalg.norm(np.array(lum["205"]["offset_mm"]) + [50, 0, 0]) < 5
    assert all(x["verdict"] in ("consistent", "not seen") for k, x in lum.items() if k != "205")
    # a walk's pose without a long exposure is named as not audited, the others are
    images = sorted(map(str, walk.glob("*.png")))
    assert cli.main(["audit", "--map", "s2", images[1], *images[8:], "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["poses_used"] == 1 and [x["pose"] for x in d["poses_not_audited"]] == [f"{images[1]} (1 capture)"]
    assert "no long (geometry) exposure" in d["poses_not_audited"][0]["why"]


def test_decode_per_pose_writes_the_survey_audit_takes(walk, tmp_path, capsys) -> None:
    """`decode --per-pose --observations-out DIR`: a pose-NN.json per pose, which `audit` takes as the survey."""
    from arclight.commands.captures import load_map_arg
    from arclight.positioning.audit import _corrected

    out = tmp_path / "survey"
    images = sorted(map(str, walk.glob("*.png")))
    assert cli.main(["decode", *images, "--per-pose", "--map", "s2", "--observations-out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "3 of 3 poses decoded; wrote 3 observations files" in text and "pose 2: " in text
    files = sorted(out.glob("pose-*.json"))
    assert [f.name for f in files] == ["pose-01.json", "pose-02.json", "pose-03.json"]
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_corrected(load_map_arg("s2"), {"205": np.array([0.05, 0, 0])}).to_dict()))
    assert "--model-error image" in text  # the files are the image receiver's: `audit` is told so
    assert cli.main(["audit", "--map", str(wrong), *map(str, files), "--model-error", "image", "--json"]) == 1
    lum = {x["id"]: x for x in json.loads(capsys.readouterr().out)["luminaires"]}
    assert lum["205"]["verdict"] == "moved" and lum["205"]["placed"]
    # a file where the folder belongs: one line, exit 2, the file kept
    (tmp_path / "taken").write_text("keep")
    assert cli.main(["decode", *images, "--per-pose", "--observations-out", str(tmp_path / "taken")]) == 2
    assert (tmp_path / "taken").read_text() == "keep"
    assert cli.main(["decode", "--chips", "0101", "--per-pose"]) == 2
    assert cli.main(["decode", *images, "--per-pose", "--observations-out", str(tmp_path / "no" / "dir")]) == 2
    assert not (tmp_path / "no").exists()
