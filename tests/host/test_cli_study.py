"""`arclight study` through arclight.cli.main(argv), small sample counts."""

import json

import pytest

from arclight.cli import main


def test_study_fig8_writes_json_and_png(tmp_path, capsys):
    out = tmp_path / "o"
    assert (
        main(["study", "fig8", "--samples", "12", "--seed", "3", "--out", str(out), "--jobs", "2", "--no-progress"])
        == 0
    )
    d = json.loads((out / "fig8.json").read_text())
    assert d["samples"] == 12 and set(d["results"]) >= {"vpa", "pnp", "vimu", "ml"}
    assert d["results"]["ml"]["samples"] == 12
    assert (out / "fig8.png").stat().st_size > 1000
    assert "p90" in capsys.readouterr().out


def test_study_reproducible(tmp_path):
    for k in ("a", "b"):
        assert (
            main(
                [
                    "study",
                    "arcs",
                    "--samples",
                    "6",
                    "--seed",
                    "5",
                    "--out",
                    str(tmp_path / k),
                    "--jobs",
                    "1",
                    "--no-progress",
                ]
            )
            == 0
        )
    ra = json.loads((tmp_path / "a" / "arcs.json").read_text())["results"]
    rb = json.loads((tmp_path / "b" / "arcs.json").read_text())["results"]
    assert ra["semicircle:ml"]["p50_cm"] == rb["semicircle:ml"]["p50_cm"]


@pytest.mark.parametrize("args", [["fig8", "--samples", "0"], ["fig8", "--jobs", "0"], ["crb", "--realisations", "0"],
                                  ["fig8", "--samples", "2.5"]])
def test_study_bad_arguments(capsys, args: list[str]) -> None:
    """A count below one is refused in one line naming its option (crb with no realisations printed nan, exit 0)."""
    assert main(["study", *args]) == 2
    err = capsys.readouterr().err
    assert args[1] in err and len(err.strip().splitlines()) == 1


def test_study_crb_s3_and_sweeps_run(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["study", "crb", "--realisations", "3", "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    d = json.loads((out / "crb.json").read_text())
    assert len(d["results"]) == 6 and all(r["crb_cm"] > 0 for r in d["results"].values())
    assert main(["study", "s3", "--samples", "3", "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    d = json.loads((out / "s3.json").read_text())
    assert "3d-azimuth-tilt35:gopa-ml" in d["results"] and (out / "s3.png").exists()
    assert main(["study", "noise", "--samples", "1", "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    assert (out / "noise_fig9.png").exists() and (out / "noise_fig12.png").exists()
    assert "ratio" in capsys.readouterr().out
