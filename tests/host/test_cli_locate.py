"""`arclight locate` through arclight.cli.main(argv)."""

import json

import numpy as np

from arclight.cli import main
from arclight.studies.scenes import s1_sample


def _files(tmp_path, index=0):
    s = s1_sample(1, index)
    o, m = tmp_path / "obs.json", tmp_path / "map.json"
    o.write_text(json.dumps(s.obs.to_dict()))
    m.write_text(json.dumps(s.lum_map.to_dict()))
    return s, o, m


def test_locate_json(tmp_path, capsys):
    s, o, m = _files(tmp_path)
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["ok"] and d["algorithm"] == "ml"
    assert np.linalg.norm(np.array(d["t_c_w_m"]) - s.t_c_w) < 0.05
    assert len(d["covariance"]) == 6 and len(d["position_sigma_m"]) == 3
    assert set(d["luminaires_used"]) <= {lo.id for lo in s.obs.luminaires}


def test_locate_text_and_algorithms(tmp_path, capsys):
    _s, o, _m = _files(tmp_path)
    for alg in ("vpa", "vpca", "oavpa", "pnp"):
        assert main(["locate", str(o), "--map", "s1", "--algorithm", alg]) == 0
        assert "location" in capsys.readouterr().out


def test_locate_no_fix_exit_1(tmp_path, capsys):
    s, o, m = _files(tmp_path)
    d = s.obs.to_dict()
    d["luminaires"] = d["luminaires"][:1]
    o.write_text(json.dumps(d))
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert not out["ok"] and "luminaires" in out["reason"]


def test_locate_bad_file_names_field(tmp_path, capsys):
    _s, o, m = _files(tmp_path)
    d = json.loads(o.read_text())
    del d["camera"]["cy_px"]
    o.write_text(json.dumps(d))
    assert main(["locate", str(o), "--map", str(m)]) == 2
    assert "camera.cy_px" in capsys.readouterr().err
    o.write_text("{not json")
    assert main(["locate", str(o), "--map", str(m)]) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(["locate", str(tmp_path / "missing.json"), "--map", str(m)]) == 2
    assert main(["locate", str(o), "--map", str(tmp_path / "nomap.json")]) == 2
