"""A camera's row time measured from its own fringe captures (`arclight row-time`, `receiver.row_time`): S2 rendered
by a phone whose rows take 15 us where the calibration says 10 (1.5 x: beyond the fringe decoder's clock search,
so the receiver names nothing); measured, written as a camera file, and the same photos then give the fix."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arclight import cli

TRUE_ROW_S = 15e-6


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """S2 from (0.9, 0.9, 1.3) m by a camera of 15 us rows: 2 dual-exposure pairs and 4 fringe captures."""
    root = tmp_path_factory.mktemp("rowtime")
    cam = root / "phone-true.json"
    cam.write_text(json.dumps({"schema": "arclight.camera/1", "base": "s2", "shutter": {"row_time_s": TRUE_ROW_S}}))
    assert cli.main(["render", "--site", "s2", "--camera", str(cam), "--pose", "0.9,0.9,1.3", "--pairs", "2",
                     "--singles", "4", "--seed", "5", "--out", str(root / "caps")]) == 0
    return root / "caps"


def test_the_row_time_is_measured_and_the_camera_file_then_names_the_luminaires(shots, tmp_path, capsys) -> None:
    images = [str(p) for p in sorted(shots.glob("*.png"))]
    assert cli.main(["locate", *images, "--map", "s2", "--camera", "s2"]) == 1  # 10 us: no chip read
    assert "`arclight row-time` measures the row time" in capsys.readouterr().out  # the reason points here
    out = tmp_path / "phone.json"
    assert cli.main(["row-time", *images, "--rate", "50000", "--camera", "s2", "--out", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["row_time_s"] == pytest.approx(TRUE_ROW_S, rel=3e-3) and d["decoded"] >= 6
    assert d["camera_row_time_s"] == 10e-6 and json.loads(out.read_text())["base"] == "s2"
    assert cli.main(["locate", *images, "--map", "s2", "--camera", str(out), "--json"]) == 0
    fix = json.loads(capsys.readouterr().out)
    assert len(fix["luminaires_used"]) >= 4 and np.linalg.norm(np.subtract(fix["t_c_w_m"], [0.9, 0.9, 1.3])) < 0.01


def test_nothing_decoded_and_bad_input_are_said(shots, tmp_path, capfd) -> None:
    """At 30 000 chips/s where the light is 50 000 no candidate decodes (exit 1, the way out said); --rate 0, a
    folder as an image, and --out over --camera are one line each with exit 2."""
    images = [str(p) for p in sorted(shots.glob("*short.png"))]
    assert cli.main(["row-time", *images, "--rate", "30000"]) == 1
    assert "no luminaire decoded" in capfd.readouterr().out
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"schema": "arclight.camera/1", "base": "s2"}))
    for argv, words in ((["--rate", "0"], "--rate"), ([str(tmp_path), "--rate", "50000"], "is a folder"),
                        (["--rate", "50000", "--camera", str(cam), "--out", str(cam)], "is --camera itself")):
        assert cli.main(["row-time", *images[:1], *argv]) == 2
        err = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
        assert len(err) == 1 and words in err[0], err
    assert json.loads(cam.read_text()) == {"schema": "arclight.camera/1", "base": "s2"}
    assert cli.main(["row-time", *map(str, sorted(shots.glob("*long.png"))), "--rate", "50000"]) == 2
    assert "is a fringe capture" in capfd.readouterr().err
