"""`arclight locate` through arclight.cli.main(argv)."""

import json

import numpy as np
import pytest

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


def test_locate_alert_limit_json_and_text(tmp_path, capsys):
    _s, o, m = _files(tmp_path)  # HPL 19.3 cm, VPL 12.4 cm
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["integrity"]
    assert (d["alert_limit_h_m"], d["alert_limit_v_m"], d["available"], d["status"]) == (None, None, True, "ok")
    assert main(["locate", str(o), "--map", str(m), "--json", "--alert-limit", "10"]) == 0  # a pose, not protected
    out = json.loads(capsys.readouterr().out)
    d = out["integrity"]
    assert out["ok"] and not d["ok"] and not d["available"] and d["status"] == "unavailable"
    assert (d["alert_limit_h_m"], d["alert_limit_v_m"]) == (0.1, 0.1) and "HPL 19.3 cm > 10 cm" in d["reason"]
    for text, h, v in (("0.3m,none", 0.3, None), ("250mm, 30 cm", 0.25, 0.3), ("none,20", None, 0.2)):
        assert main(["locate", str(o), "--map", str(m), "--json", "--alert-limit", text]) == 0
        d = json.loads(capsys.readouterr().out)["integrity"]
        assert d["alert_limit_h_m"] == pytest.approx(h) if h else d["alert_limit_h_m"] is None
        assert d["alert_limit_v_m"] == pytest.approx(v) if v else d["alert_limit_v_m"] is None
        assert d["available"] and d["ok"]
    assert main(["locate", str(o), "--map", str(m), "--alert-limit", "25"]) == 0
    assert "alert limit H 25 cm V 25 cm: available" in capsys.readouterr().out


@pytest.mark.parametrize("option, text", [("--alert-limit", t) for t in ("abc", "0", "-5", "10,20,30", "none,none", "",
                                                                        "10cm,", "inf", "nan", "1e400", "10 km", "5,0")]
                         + [("--map-sigma", t) for t in ("abc", "-1", "2m", "1,2,3", "nan", "", "5mm,", "none")])
def test_locate_bad_alert_limit_or_map_sigma_is_one_line_exit_2(tmp_path, capsys, option, text):
    """A bad --alert-limit or --map-sigma: one line naming it, exit 2, on the observations and the images path."""
    _s, o, m = _files(tmp_path)
    png = tmp_path / "cap.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)))  # the images path checks it before any decoding
    for f in (o, png):
        assert main(["locate", str(f), "--map", str(m), option, text]) == 2
        cap = capsys.readouterr()
        assert cap.out == "" and len(cap.err.strip().splitlines()) == 1
        assert f"{option} {text!r}" in cap.err and "Traceback" not in cap.err
