"""Point lamps, integer IDs, frequency-beacon lamps, the mirror checks and unreadable files (positioning inputs)."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import S1_CAMERA
from arclight.cli import main
from arclight.positioning import locate, locate_checked
from arclight.positioning.map import LuminaireMap, MapError, load_map, map_from_dict
from arclight.positioning.observations import (
    LuminaireObservation,
    Observations,
    ObservationsError,
    load_observations,
    observations_from_dict,
)
from arclight.studies.s3 import S3Params, s3_sample
from arclight.studies.scenes import random_pose, s1_sample

LAMPS = [(2.0, 2.0), (3.0, 2.2), (2.4, 3.1), (3.3, 3.0), (2.8, 2.6)]


def _point_lamp_scene(seed=0, sigma=0.3):
    """Five point lamps (no radius) on a 3 m ceiling, each seen as a centroid only."""
    rng = np.random.default_rng(seed)
    d = {
        "schema": "arclight.map/1",
        "luminaires": [
            {"id": 201 + k, "centre_m": [x, y, 3.0], "freq_hz": 1000.0 + 250 * k} for k, (x, y) in enumerate(LAMPS)
        ],
    }
    lum_map = map_from_dict(d)
    while True:
        R, t = random_pose(rng, 20, lo=(2.2, 2.2, 0.8), hi=(3.0, 2.9, 1.5))
        uv = S1_CAMERA.project_camera(S1_CAMERA.world_to_camera(np.array([[x, y, 3.0] for x, y in LAMPS]), R, t))
        if S1_CAMERA.inside(uv, 5).all():
            break
    lobs = tuple(
        LuminaireObservation(str(201 + k), np.zeros((0, 2)), centroid_px=p + rng.normal(0, sigma, 2))
        for k, p in enumerate(uv)
    )
    return Observations(S1_CAMERA, lobs, sigma), lum_map, R, t


def test_point_lamps_from_centroids_alone():
    obs, lum_map, R, t = _point_lamp_scene()
    assert lum_map["201"].is_point and lum_map[201] is lum_map["201"]  # integer IDs accepted
    for name in ("aoa", "ml"):
        fix = locate(name, obs, lum_map)
        assert fix.ok, fix.reason
        assert np.linalg.norm(fix.t_c_w - t) < 0.03
    checked = locate_checked("aoa", obs, lum_map)
    assert checked.integrity.status == "ok" and checked.integrity.test == "chi2"  # no outlines: declared sigma
    assert np.linalg.norm(checked.t_c_w - t) < checked.integrity.hpl_m
    # the same through the JSON files
    d = json.loads(json.dumps(obs.to_dict()))
    assert "centroid_px" in d["luminaires"][0] and not d["luminaires"][0]["contour_px"]
    assert locate("aoa", observations_from_dict(d), lum_map).ok


def test_a_misplaced_point_lamp_is_excluded():
    obs, lum_map, R, t = _point_lamp_scene(seed=3)
    lum = lum_map["203"]
    bad = LuminaireMap({**lum_map.luminaires, "203": replace(lum, centre_m=lum.centre_m + [0.3, 0, 0])})
    fix = locate_checked("aoa", obs, bad)
    assert fix.integrity.excluded == ("203",) and np.linalg.norm(fix.t_c_w - t) < 0.05


def test_map_ids_radius_and_frequency_fields():
    d = {
        "luminaires": [
            {"id": 101, "centre_m": [1, 2, 3], "radius_m": 0.1},
            {"id": "L2", "centre_m": [2, 2, 3], "freq_hz": 2500},
        ]
    }
    m = map_from_dict(d)
    assert m[101].radius_m == 0.1 and not m[101].is_point and "101" in m and 101 in m
    assert m["L2"].is_point and set(m["L2"].points()) == {"G"}
    assert m.by_frequency(2510.0).id == "L2" and m.by_frequency(2600.0) is None
    again = map_from_dict(json.loads(json.dumps(m.to_dict())))
    assert again["L2"].freq_hz == 2500 and "radius_m" not in m.to_dict()["luminaires"][1]
    for item, field in (
        ({"id": 1, "centre_m": [1, 2, 3], "freq_hz": -5}, "freq_hz"),
        ({"id": 1, "centre_m": [1, 2, 3], "radius_m": 0}, "radius_m"),
        ({"id": True, "centre_m": [1, 2, 3]}, "id"),
        ({"id": 1, "centre_m": [1, 2, float("nan")]}, "centre_m"),
        ({"id": 1, "centre_m": [1, 2, 10**400]}, "centre_m"),
    ):
        with pytest.raises(MapError, match=rf"luminaires\[0\]\.{field}"):
            map_from_dict({"luminaires": [item]})


def test_observations_accept_integer_ids_and_check_new_fields():
    d = s1_sample(1, 0).obs.to_dict()
    d["luminaires"][0]["id"] = 7
    d["luminaires"][1]["record_centre_m"] = [2, 2, 3]
    obs = observations_from_dict(d)
    assert obs.luminaires[0].id == "7" and np.allclose(obs.luminaires[1].record_centre_m, [2, 2, 3])
    for key, val in (("centroid_px", [1]), ("record_centre_m", [1, 2]), ("centroid_px", [1, float("inf")])):
        bad = json.loads(json.dumps(d))
        bad["luminaires"][1][key] = val
        with pytest.raises(ObservationsError, match=rf"luminaires\[1\]\.{key}"):
            observations_from_dict(bad)


def test_gopa_ml_refuses_the_mirror_solution():
    refused = 0
    for i in range(5):
        obs, R, t, lum_map, _ = s3_sample(1, i, S3Params(case="3d-azimuth"))
        lo = obs.luminaires[0]
        # columns read the wrong way round: the layout a camera above the ceiling would see
        mirrored = {re.sub(r"c(\d)", lambda k: f"c{2 - int(k.group(1))}", n): v for n, v in lo.points_px.items()}
        fix = locate("gopa-ml", replace(obs, luminaires=(replace(lo, points_px=mirrored),)), lum_map)
        assert not fix.ok and "mirror" in fix.reason
        refused += 1
        assert locate("gopa-ml", obs, lum_map).ok
    assert refused == 5


@pytest.mark.parametrize("content", [b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "é".encode("latin-1") * 20, b"{\x00}"])
def test_binary_or_non_utf8_files_give_one_line_and_exit_2(tmp_path, capsys, content):
    bad = tmp_path / "bad.json"
    bad.write_bytes(content)
    s = s1_sample(1, 0)
    good_map, good_obs = tmp_path / "map.json", tmp_path / "obs.json"
    good_map.write_text(json.dumps(s.lum_map.to_dict()))
    good_obs.write_text(json.dumps(s.obs.to_dict()))
    for obs_file, map_file in ((bad, good_map), (good_obs, bad)):
        assert main(["locate", str(obs_file), "--map", str(map_file)]) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err and len(err.strip().splitlines()) == 1
        # a PNG header in the observations' place goes to the image path, which names the problem itself
        assert "not a JSON text file" in err or (obs_file == bad and "image" in err), err
    with pytest.raises(ObservationsError, match="not a JSON text file"):
        load_observations(bad)
    with pytest.raises(MapError, match="not a JSON text file"):
        load_map(bad)


def test_pnp_refuses_rim_points_seen_mirrored():
    s = s1_sample(1, 0)
    lo = max(s.obs.luminaires, key=lambda x: len(x.points_px))
    pts = dict(lo.points_px)
    pts["N"], pts["Q"] = pts["Q"], pts["N"]  # N and Q swapped: the rim as seen from above the ceiling
    obs = replace(s.obs, luminaires=(replace(lo, points_px=pts),))
    fix = locate("pnp", obs, s.lum_map)
    assert not fix.ok and "mirror" in fix.reason
    assert locate("pnp", replace(s.obs, luminaires=(lo,)), s.lum_map).ok
