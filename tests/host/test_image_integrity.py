"""Integrity on fixes from images: `arclight locate IMAGE...` checked like the observations path, with the
image receiver's model error (positioning.integrity.IMAGE_PARAMS) beside the rims' noise."""

import json
from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.render import Scene, SceneLuminaire
from arclight.capture.session import CapturePlan, capture_session, receive, write_session
from arclight.cli import main
from arclight.commands.render import pose_from_args
from arclight.light.waveform import transmission_waveform
from arclight.positioning import locate, locate_checked
from arclight.positioning.integrity import IMAGE_PARAMS, IntegrityParams
from arclight.protocol.settings import Settings
from arclight.studies import integrity as study
from arclight.studies.sites import map_from_settings


@pytest.fixture(scope="module")
def close_pair(tmp_path_factory):
    """Two R = 15 cm luminaires 0.6 m apart seen from 0.9 m by the S1 camera (each spans ~180 rows, so the
    fringes carry their IDs): 2 dual-exposure pairs and 6 fringe captures written as PNGs."""
    sent = [Settings(id=201 + k, gx=x, gy=2000, gz=3000, mx=x, my=2150, mz=3000, radius=150, dim=50, chunk=4,
                     burst=1) for k, x in enumerate((1700, 2300))]
    lum_map = map_from_settings(sent)
    cam = preset("s1")
    rng = np.random.default_rng([7, 1])
    scene = Scene(tuple(SceneLuminaire(lum_map[str(s.id)], transmission_waveform(s), t_offset_s=rng.uniform(0, 1))
                        for s in sent))
    R, t = pose_from_args(np.array([2.0 + rng.uniform(-0.1, 0.1), 2.0 + rng.uniform(-0.1, 0.1), 2.1]),
                          rng.uniform(0, 5), rng.uniform(0, 360))
    caps = capture_session(cam, scene, R, t, CapturePlan(pairs=2, singles=6), rng)
    folder = tmp_path_factory.mktemp("close_pair")
    paths = [str(p) for p in write_session(folder, cam, caps, R, t)]
    (folder / "map.json").write_text(json.dumps(lum_map.to_dict()))
    return {"paths": paths, "folder": folder, "map": lum_map, "t": t, "obs": receive(cam, caps).observations()[0]}


def test_locate_images_is_checked_and_honest_fixes_pass(close_pair, capsys):
    argv = ["locate", *close_pair["paths"], "--map", str(close_pair["folder"] / "map.json"), "--camera", "s1"]
    assert main([*argv, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    integ = d["integrity"]
    assert integ["ok"] and integ["status"] == "ok" and integ["statistic"] < integ["threshold"]
    e = np.array(d["t_c_w_m"]) - close_pair["t"]
    assert np.linalg.norm(e[:2]) <= integ["hpl_m"] < 0.2 and abs(e[2]) <= integ["vpl_m"]
    assert main(argv) == 0
    assert "integrity ok" in capsys.readouterr().out
    # without the model error the rims' 0.05 px noise makes this honest fix look inconsistent
    plain = locate_checked("ml", close_pair["obs"], close_pair["map"], IntegrityParams())
    assert plain.integrity.status == "refused", plain.integrity.summary_line()


def test_locate_images_refuses_a_wrong_map_naming_both(close_pair, capsys):
    bad = study.moved(close_pair["map"], "201", 0.15)
    (close_pair["folder"] / "bad.json").write_text(json.dumps(bad.to_dict()))
    argv = ["locate", *close_pair["paths"], "--map", str(close_pair["folder"] / "bad.json"), "--camera", "s1"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert "luminaires 201 and 202 disagree by" in out or "luminaires 202 and 201 disagree by" in out, out


def test_an_outline_weighs_by_its_whole_outline_error():
    from arclight.positioning.integrity import _model_weights
    from arclight.positioning.ml import Problem

    s, faults, _ = study.s1_image_sample(1, 9)  # S1 rendered and decoded: two whole outlines with G' and M'
    assert not faults
    problem = Problem(s.obs, s.lum_map, [lo.id for lo in s.obs.luminaires])
    w = _model_weights(problem, 1.0, IMAGE_PARAMS)
    n = np.bincount(problem.idx)
    var = problem.sigma**2
    assert np.allclose(w[: len(problem.idx)], 1 / (1 + n[problem.idx] * 0.05**2 / var))
    assert np.allclose(w[len(problem.idx):], 1 / (1 + 0.15**2 / var))
    assert np.all(_model_weights(problem, 1.0, IntegrityParams()) == 1)  # simulated rims: no model error
    fix = locate_checked("ml", s.obs, s.lum_map, IMAGE_PARAMS)
    assert fix.integrity.ok and np.linalg.norm(fix.t_c_w - s.t_c_w) < fix.integrity.hpl_m


def test_ml_covariance_is_scaled_when_the_outlines_disagree_with_the_map():
    # issue 7: "the ML covariance claimed 0.3 cm where the error was 2.6 cm"; on image rims chi2 / dof stays
    # near 1 (0.06 px noise over 1000 points), only the joint-minus-outline-alone residual shows the model error
    s, _, _ = study.s1_image_sample(1, 9)
    raw = locate("ml", s.obs, s.lum_map)  # rendered rims agree with the map: the covariance is left as it is
    assert raw.details["covariance_scale"] == 1
    e = raw.t_c_w - s.t_c_w
    assert e @ np.linalg.solve(raw.covariance[3:, 3:], e) < 11.34  # inside its 99 % ellipsoid (chi2, 3 dof)
    lo = s.obs.luminaires[0]  # one rim 0.1 px outward all round (a glow or blur the edge model lacks)
    r = lo.contour_px - lo.contour_px.mean(0)
    grown = replace(lo, contour_px=lo.contour_px + 0.1 * r / np.linalg.norm(r, axis=1, keepdims=True))
    raw = locate("ml", replace(s.obs, luminaires=(grown, *s.obs.luminaires[1:])), s.lum_map)
    assert raw.details["chi2_per_dof"] < 1.5 and raw.details["covariance_scale"] > 3


def test_an_observations_file_from_images_takes_the_model_error(close_pair, capsys):
    obs_file = close_pair["folder"] / "obs.json"
    obs_file.write_text(json.dumps(close_pair["obs"].to_dict()))  # what `arclight decode --observations-out` writes
    argv = ["locate", str(obs_file), "--map", str(close_pair["folder"] / "map.json")]
    assert main(argv) == 1  # a file does not say it came from images: no model error, the honest fix refused
    assert "no fix: integrity:" in capsys.readouterr().out
    assert main([*argv, "--model-error", "image"]) == 0
    assert main([*argv, "--model-error", "0.05,0.15"]) == 0
    assert "integrity ok" in capsys.readouterr().out
    for bad in ("abc", "0.1", "-1,0", "nan,0"):
        assert main([*argv, f"--model-error={bad}"]) == 2
        err = capsys.readouterr().err
        assert "--model-error" in err and "OUTLINE,POINT" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def misprovisioned(tmp_path_factory):
    """Three R = 15 cm luminaires seen from 0.7 m by the S1 camera on issue 7's schedule (burst 1 chunk 6, compact
    record, 72 727 chips/s), drawn where the map says; two ways their controllers were provisioned wrong: 201
    broadcasts a centre 30 cm off the map's, or 202 was given 201's ID. Rendered, written as PNGs, the map."""
    truth = [Settings(id=201 + k, gx=x, gy=y, gz=3000, mx=x, my=y + 150, mz=3000, radius=150, dim=50, chunk=6,
                      burst=1, rate=72727, record="compact") for k, (x, y) in enumerate(((1700, 2000), (2300, 2000),
                                                                                          (2000, 2500)))]
    lum_map = map_from_settings(truth)
    cases = {"record": [replace(truth[0], gx=2000, mx=2000), *truth[1:]],
             "twice": [truth[0], replace(truth[1], id=201), truth[2]]}
    cam = preset("s1")
    R, t = pose_from_args(np.array([2.0, 2.2, 2.3]), 3.0, 20.0)
    out = {"map": lum_map, "t": t}
    for name, lights in cases.items():
        rng = np.random.default_rng([7, 2])
        scene = Scene(tuple(SceneLuminaire(lum_map[str(lum.id)], transmission_waveform(s), t_offset_s=rng.uniform(0, 1))
                            for lum, s in zip(truth, lights, strict=True)))
        caps = capture_session(cam, scene, R, t, CapturePlan(pairs=2, singles=16), rng)
        folder = tmp_path_factory.mktemp(name)
        out[name] = [str(p) for p in write_session(folder, cam, caps, R, t)]
    out["map_path"] = folder / "map.json"
    out["map_path"].write_text(json.dumps(lum_map.to_dict()))
    return out


def _locate_images(paths: list[str], map_path, capsys) -> tuple[int, dict]:  # noqa: ANN001
    code = main(["locate", *paths, "--map", str(map_path), "--camera", "s1", "--schedule", "1,6,72727,compact",
                 "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_a_record_that_disagrees_with_the_map_is_not_used_and_named(misprovisioned, capsys):
    """Beacon-level check from images: 201's decoded record says 30 cm from its map entry; it is left out with
    that reason and the fix comes from 202 and 203."""
    code, d = _locate_images(misprovisioned["record"], misprovisioned["map_path"], capsys)
    flags = {f["id"]: f["reason"] for f in d["integrity"]["flags"]}
    assert code == 0 and d["integrity"]["ok"], d["integrity"]
    assert "its record says centre [2.0, 2.0, 3.0] m" in flags["201"] and "30.0 cm apart" in flags["201"], flags
    assert sorted(d["luminaires_used"]) == ["202", "203"]
    assert np.linalg.norm(np.array(d["t_c_w_m"]) - misprovisioned["t"]) < 0.01


def test_an_id_decoded_at_two_places_is_not_used(misprovisioned, capsys):
    """Two controllers provisioned with ID 201: the image receiver decodes it at two places; neither is used, so
    with one luminaire left there is no fix, and the reason says why."""
    code, d = _locate_images(misprovisioned["twice"], misprovisioned["map_path"], capsys)
    flags = {f["id"]: f["reason"] for f in d["integrity"]["flags"]}
    assert code != 0 and not d["integrity"]["ok"]
    assert "decoded at two places" in flags["201"], flags
    assert "201" not in d.get("luminaires_used", [])
    # the text output says why there were too few, too
    assert main(["locate", *misprovisioned["twice"], "--map", str(misprovisioned["map_path"]), "--camera", "s1",
                 "--schedule", "1,6,72727,compact"]) == 1
    out = capsys.readouterr().out
    assert "no fix" in out and "\n201: decoded at two places" in out and "two controllers given one ID" in out, out


def test_a_wrong_radius_is_named_from_images_too(close_pair, capsys):
    """The radius test on the image receiver's rims (with IMAGE_PARAMS' model error): the map says 18 cm for a
    15 cm luminaire; the fix is refused naming that luminaire's radius, the one the outline says."""
    bad = study.scaled_radius(close_pair["map"], "202", 1.2)
    (close_pair["folder"] / "radius.json").write_text(json.dumps(bad.to_dict()))
    argv = ["locate", *close_pair["paths"], "--map", str(close_pair["folder"] / "radius.json"), "--camera", "s1",
            "--json"]
    assert main(argv) == 1
    integ = json.loads(capsys.readouterr().out)["integrity"]
    assert integ["radius_suspect"] == "202" and abs(integ["radius_est_m"] - 0.15) < 0.002, integ
    reason = integ["reason"]
    assert reason.startswith("luminaire 202: its outline's apparent size says a radius of 15."), reason
