"""Point lamps, integer IDs, frequency-beacon lamps, the mirror checks and unreadable files (positioning inputs)."""

import json
import re
import warnings
from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import S1_CAMERA
from arclight.cli import main
from arclight.positioning import locate, locate_checked
from arclight.positioning.map import LuminaireMap, MapError, VocabularyWarning, load_map, map_from_dict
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
            {"id": 201 + k, "centre_mm": [1000 * x, 1000 * y, 3000], "freq_hz": 1000.0 + 250 * k}
            for k, (x, y) in enumerate(LAMPS)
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
            {"id": 101, "centre_mm": [1000, 2000, 3000], "radius_mm": 100},
            {"id": 102, "centre_mm": [2000, 2000, 3000], "freq_hz": 2500},
        ]
    }
    m = map_from_dict(d)
    assert m[101].radius_m == 0.1 and not m[101].is_point and "101" in m and 101 in m
    assert np.allclose(m[101].centre_m, [1, 2, 3])  # millimetres in the file, metres in memory
    assert m[102].is_point and set(m[102].points()) == {"G"}
    assert m.by_frequency(2510.0).id == "102" and m.by_frequency(2600.0) is None
    assert m.to_dict()["luminaires"] == [{**d["luminaires"][0], "normal": [0.0, 0.0, -1.0]},
                                         {**d["luminaires"][1], "normal": [0.0, 0.0, -1.0]}]  # written as read
    for item, field in (
        ({"id": 1, "centre_mm": [1, 2, 3], "freq_hz": -5}, "freq_hz"),
        ({"id": 1, "centre_mm": [1, 2, 3], "radius_mm": 0}, "radius_mm"),
        ({"id": True, "centre_mm": [1, 2, 3]}, "id"),
        ({"id": 1, "centre_mm": [1, 2, float("nan")]}, "centre_mm"),
        ({"id": 1, "centre_mm": [1, 2, 10**400]}, "centre_mm"),
        ({"id": 1}, "centre_mm"),
        ({"id": 1, "centre_mm": [1, 2, 3], "centre_m": [1, 2, 3]}, ""),  # one name, not both
    ):
        with pytest.raises(MapError, match=rf"luminaires\[0\]\.?{field}"):
            map_from_dict({"luminaires": [item]})


def test_maps_in_the_former_vocabulary_are_read_with_a_note():
    old = {"luminaires": [{"id": "101", "centre_m": [1, 2, 3], "radius_m": 0.1, "mark_m": [1, 2.1, 3],
                           "points_m": {"LED0": [1, 2, 3.01]}},
                          {"id": "L2", "centre_m": [2, 2, 3], "freq_hz": 2500}]}
    with pytest.warns(VocabularyWarning) as notes:
        m = map_from_dict(old)
    said = " ".join(str(n.message) for n in notes)
    for name in ("'centre_m' (metres)", "'radius_m'", "'mark_m'", "'points_m'", "luminaires[].id: a string ID"):
        assert name in said, (name, said)
    assert m[101].radius_m == 0.1 and np.allclose(m[101].mark, [1, 2.1, 3]) and m["L2"].freq_hz == 2500
    new = m.to_dict()["luminaires"]
    assert new[0]["id"] == 101 and new[0]["centre_mm"] == [1000, 2000, 3000] and new[0]["radius_mm"] == 100
    assert new[0]["mark_mm"] == [1000, 2100, 3000] and new[0]["points_mm"] == {"LED0": [1000, 2000, 3010]}
    assert new[1]["id"] == "L2"  # a name is kept (it has no integer)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the new form reads without a note
        again = map_from_dict({"luminaires": new[:1]})
    assert np.allclose(again[101].mark, m[101].mark)


def test_observations_accept_integer_ids_and_check_new_fields():
    d = s1_sample(1, 0).obs.to_dict()
    assert all(isinstance(lo["id"], int) for lo in d["luminaires"])  # written as integers, as in maps
    d["luminaires"][0]["id"] = 7
    d["luminaires"][1]["record_centre_mm"] = [2000, 2000, 3000]
    obs = observations_from_dict(d)
    assert obs.luminaires[0].id == "7" and np.allclose(obs.luminaires[1].record_centre_m, [2, 2, 3])
    assert obs.to_dict()["luminaires"][1]["record_centre_mm"] == [2000, 2000, 3000]
    for key, val in (("centroid_px", [1]), ("record_centre_mm", [1, 2]), ("centroid_px", [1, float("inf")])):
        bad = json.loads(json.dumps(d))
        bad["luminaires"][1][key] = val
        with pytest.raises(ObservationsError, match=rf"luminaires\[1\]\.{key}"):
            observations_from_dict(bad)
    old = json.loads(json.dumps(d))
    old["luminaires"][0]["id"] = "7"
    old["luminaires"][1]["record_centre_m"] = old["luminaires"][1].pop("record_centre_mm") and [2, 2, 3]
    with pytest.warns(VocabularyWarning) as notes:
        again = observations_from_dict(old)
    said = " ".join(str(n.message) for n in notes)
    assert "luminaires[].id: a string ID" in said and "'record_centre_m' (metres)" in said, said
    assert again.luminaires[0].id == "7" and np.allclose(again.luminaires[1].record_centre_m, [2, 2, 3])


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


def test_locate_reads_former_names_with_a_one_line_note(tmp_path, capsys):
    s = s1_sample(1, 0)
    old = s.lum_map.to_dict()
    for lum in old["luminaires"]:  # the map as it was written before: metres and string IDs
        lum["id"] = str(lum["id"])
        lum["centre_m"] = [x / 1000 for x in lum.pop("centre_mm")]
        lum["radius_m"] = lum.pop("radius_mm") / 1000
    (tmp_path / "map.json").write_text(json.dumps(old))
    (tmp_path / "obs.json").write_text(json.dumps(s.obs.to_dict()))
    assert main(["locate", str(tmp_path / "obs.json"), "--map", str(tmp_path / "map.json"), "--json"]) == 0
    captured = capsys.readouterr()
    notes = captured.err.strip().splitlines()
    assert all(n.startswith("arclight: note: luminaires[].") for n in notes), captured.err
    assert len(notes) == 3, captured.err  # one per former key (id, centre_m, radius_m), not one per luminaire
    assert "'centre_m' (metres)" in captured.err and "Traceback" not in captured.err
    assert json.loads(captured.out)["ok"]


def test_aoa_drops_the_lamp_whose_map_entry_is_wrong_among_many():
    """Eight lamps in view, one map entry 30 cm off: the lamp left out is that one, found in one pass per lamp
    (every subset was tried before: 18 s here, and the one dropped was another)."""
    from arclight.positioning import locate
    from arclight.studies import integrity as study

    for index in (3, 9):
        s = study.sample("dense", 1, index)
        faulty = s.obs.luminaires[0].id
        fix = locate("aoa", s.obs, study.moved(s.lum_map, faulty, 0.30))
        assert fix.ok and fix.details["dropped"] == faulty
