"""Observations and map JSON: round trip and errors that name the field."""

import json

import numpy as np
import pytest

from arclight.positioning.map import MapError, load_map, map_from_dict, s1_map
from arclight.positioning.observations import ObservationsError, load_observations, observations_from_dict
from arclight.studies.scenes import s1_sample


def test_roundtrip(tmp_path):
    s = s1_sample(1, 0)
    p = tmp_path / "obs.json"
    p.write_text(json.dumps(s.obs.to_dict()))
    obs = load_observations(p)
    assert [lo.id for lo in obs.luminaires] == [lo.id for lo in s.obs.luminaires]
    assert np.allclose(obs.luminaires[0].contour_px, s.obs.luminaires[0].contour_px, atol=1e-4)
    assert obs.camera == s.obs.camera
    m = tmp_path / "map.json"
    m.write_text(json.dumps(s1_map().to_dict()))
    lm = load_map(m)
    assert np.allclose(lm[1].mark, [2, 2.15, 3])


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d.pop("schema"), "schema"),
        (lambda d: d["camera"].pop("fx_px"), "camera.fx_px"),
        (lambda d: d["camera"].update(width_px=-1), "camera.width_px"),
        (lambda d: d["luminaires"][0].update(contour_px=[[1, 2], [3]]), "luminaires[0].contour_px[1]"),
        (lambda d: d["luminaires"][1].pop("id"), "luminaires[1].id"),
        (lambda d: d["luminaires"][0].update(points_px={"G": [1]}), "luminaires[0].points_px.G"),
        (lambda d: d.update(pixel_sigma_px=0), "pixel_sigma_px"),
        (lambda d: d.update(accelerometer_mps2=[0, 9.8]), "accelerometer_mps2"),
        (lambda d: d["luminaires"][0].update(complete="yes"), "luminaires[0].complete"),
    ],
)
def test_errors_name_the_field(mutate, field):
    d = s1_sample(1, 0).obs.to_dict()
    mutate(d)
    with pytest.raises(ObservationsError) as exc:
        observations_from_dict(d)
    assert str(exc.value).startswith(field)


def test_map_errors_name_the_field():
    good = s1_map().to_dict()
    bad = json.loads(json.dumps(good))
    bad["luminaires"][2]["radius_mm"] = 0
    with pytest.raises(MapError, match=r"luminaires\[2\].radius_mm"):
        map_from_dict(bad)
    bad = json.loads(json.dumps(good))
    bad["luminaires"][1]["id"] = 1
    with pytest.raises(MapError, match="duplicate"):
        map_from_dict(bad)
