"""The integrity monitor on a map as measured: every entry a few mm off (a tape, a laser meter), allowed for by
`IntegrityParams.map_sigma_m` (`arclight locate --map-sigma`)."""

import json
import re

import numpy as np
import pytest

from arclight.cli import main
from arclight.positioning import locate_checked
from arclight.positioning.integrity import IntegrityParams, _map_whitening, _whiten_map
from arclight.studies import integrity as study
from arclight.studies.scenes import s1_sample

SIGMA_M = 0.005


def _measured(i: int):
    """S1 sample i (seed 1) and its map with every entry off by N(0, 5 mm) per axis."""
    s = s1_sample(1, i)
    return s, study.measured_map(s.lum_map, SIGMA_M, np.random.default_rng([1, i, 11]))


def test_the_whitening_makes_the_noise_and_the_map_error_white() -> None:
    """Rows of one luminaire with covariance s2 I + F Sigma F^T come out with covariance I (times s2), and a
    landmark's LEDs (units 'L:name') are one entry: one block over all their rows."""
    rng = np.random.default_rng(0)
    J = rng.normal(0, 1, (12, 6))
    unit = np.array([0] * 5 + [1] * 4 + [2] * 3)
    names = ["1", "L:a", "L:b"]
    from arclight.positioning.map import Luminaire, LuminaireMap

    lum_map = LuminaireMap({"1": Luminaire("1", np.zeros(3), 0.15), "L": Luminaire("L", np.ones(3), 0.0)})
    s2, h, v = 1.7, 0.004, 0.009
    map_w = _map_whitening(J, unit, names, lum_map, s2, IntegrityParams(map_sigma_m=(h, v)))
    assert [len(rows) for rows, _, _ in map_w] == [5, 7]
    sigma = np.diag([h, h, v]) ** 2
    for rows, _, _ in map_w:
        F = J[rows, 3:]
        C = s2 * np.eye(len(rows)) + F @ sigma @ F.T
        A = _whiten_map(np.eye(12), map_w)[np.ix_(rows, rows)]
        assert np.allclose(A @ C @ A.T, s2 * np.eye(len(rows)), atol=1e-12)
    assert _map_whitening(J, unit, names, lum_map, s2, IntegrityParams()) == ()


def test_a_map_measured_to_5mm_flags_honest_fixes_unless_it_is_declared() -> None:
    """S1 on a map whose every entry is 5 mm off (1-sigma per axis): the monitor that takes the map as exact
    refuses honest fixes (15 % of 300 measured); told the map's accuracy it refuses none and every fix stays
    within its protection levels, which grow by the map's error."""
    undeclared = declared = 0
    for i in range(30):
        s, m = _measured(i)
        plain = locate_checked("ml", s.obs, m)
        told = locate_checked("ml", s.obs, m, IntegrityParams(map_sigma_m=(SIGMA_M, SIGMA_M)))
        undeclared += plain.integrity.status == "refused"
        declared += told.integrity.status == "refused"
        assert told.integrity.ok and told.integrity.map_sigma_m == (SIGMA_M, SIGMA_M)
        e = told.t_c_w - s.t_c_w
        assert np.linalg.norm(e[:2]) < told.integrity.hpl_m and abs(e[2]) < told.integrity.vpl_m
        if plain.integrity.ok:
            assert told.integrity.hpl_m > plain.integrity.hpl_m
    assert undeclared >= 2 and declared == 0


def test_a_moved_entry_is_still_refused_on_a_declared_map() -> None:
    """Allowing 5 mm of map error does not let a luminaire moved by 30 cm through."""
    for i in range(3):
        s, m = _measured(i)
        lid = s.obs.luminaires[0].id
        fix = locate_checked("ml", s.obs, study.moved(m, lid, 0.30), IntegrityParams(map_sigma_m=(SIGMA_M, SIGMA_M)))
        assert fix.integrity.status in ("refused", "excluded")


def test_the_study_row_measures_the_map_error() -> None:
    """`studies.integrity.evaluate_map_error`: the same sample flagged without the map error declared, accepted
    with it."""
    flagged = next(i for i in range(30) if study.evaluate_map_error(i, 1, "s1", 5, 0, False)["status"] == "refused")
    row = study.evaluate_map_error(flagged, 1, "s1", 5, 0, True)
    assert row["ok"] and row["e_h"] < row["hpl"]
    res = {"s1:map=5mm:declared:shift=0cm": study.summarise([row])}
    assert "s1:map=5mm:declared:shift=0cm" in study.map_error_table(res)


def _refused_files(tmp_path):
    """An honest S1 sample that the monitor refuses on its 5 mm map taken as exact: observations and map files."""
    i = next(i for i in range(30) if locate_checked("ml", _measured(i)[0].obs, _measured(i)[1]).integrity.status
             == "refused")
    s, m = _measured(i)
    o, mp = tmp_path / "obs.json", tmp_path / "map.json"
    o.write_text(json.dumps(s.obs.to_dict()))
    mp.write_text(json.dumps(m.to_dict()))
    return o, mp


def test_locate_map_sigma(tmp_path, capsys) -> None:
    """`arclight locate --map-sigma`: the refused fix is accepted with the map's accuracy given, which the JSON
    and the text line report."""
    o, m = _refused_files(tmp_path)
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["integrity"]["status"] == "refused"
    assert main(["locate", str(o), "--map", str(m), "--json", "--map-sigma", "5mm"]) == 0
    d = json.loads(capsys.readouterr().out)["integrity"]
    assert d["ok"] and d["map_sigma_m"] == {"horizontal": pytest.approx(0.005), "vertical": pytest.approx(0.005)}
    assert main(["locate", str(o), "--map", str(m), "--map-sigma", "0.5,1cm"]) == 0
    assert "map error 5.0 mm H, 10.0 mm V" in capsys.readouterr().out


def _stated(m, sigma_mm):  # noqa: ANN001, ANN202 - LuminaireMap
    """Map m as a file that states its accuracy (`sigma_mm`, map-wide), read back."""
    from arclight.positioning.map import map_from_dict

    return map_from_dict({**m.to_dict(), "sigma_mm": sigma_mm})


def test_the_map_file_states_its_accuracy_per_entry_or_for_all() -> None:
    """`sigma_mm`: one number or [horizontal, vertical] (mm), an entry's own over the map-wide one, written back
    per entry; a bad value names its field."""
    from arclight.positioning.map import MapError, map_from_dict

    d = {"luminaires": [{"id": 1, "centre_mm": [0, 0, 3000], "radius_mm": 150, "sigma_mm": [3, 8]},
                        {"id": 2, "centre_mm": [900, 0, 3000], "radius_mm": 150},
                        {"id": 3, "centre_mm": [0, 900, 3000], "radius_mm": 150, "sigma_mm": 0}], "sigma_mm": 5}
    m = map_from_dict(d)
    assert m[1].sigma_m == (0.003, 0.008) and m[2].sigma_m == (0.005, 0.005) and m[3].sigma_m == (0.0, 0.0)
    assert [e["sigma_mm"] for e in m.to_dict()["luminaires"]] == [[3, 8], [5, 5], [0, 0]]
    assert [map_from_dict(m.to_dict())[i].sigma_m for i in (1, 2, 3)] == [m[i].sigma_m for i in (1, 2, 3)]
    del d["sigma_mm"]
    assert map_from_dict(d)[2].sigma_m is None
    for bad, where in (([1, -1], "luminaires[0].sigma_mm"), ("5", "luminaires[0].sigma_mm"),
                       ([1, 2, 3], "luminaires[0].sigma_mm")):
        with pytest.raises(MapError, match=rf"^{re.escape(where)}: expected the entry's accuracy"):
            map_from_dict({**d, "luminaires": [{**d["luminaires"][0], "sigma_mm": bad}]})
    with pytest.raises(MapError, match=r"^sigma_mm: "):
        map_from_dict({**d, "sigma_mm": True})


def test_an_accuracy_the_map_states_is_allowed_for_as_the_option_is() -> None:
    """A map that states 5 mm gives the fix the option's integrity (statistic, levels, status); the option
    states every entry's over the file's, and (0, 0) takes the map as exact."""
    for i in range(6):
        s, measured = _measured(i)
        m = _stated(measured, None)  # the same map through its file (mm), stating nothing
        told = locate_checked("ml", s.obs, m, IntegrityParams(map_sigma_m=(SIGMA_M, SIGMA_M))).integrity
        stated = locate_checked("ml", s.obs, _stated(m, 5)).integrity
        assert (stated.status, stated.statistic, stated.hpl_m, stated.vpl_m, stated.map_sigma_m) == \
            (told.status, told.statistic, told.hpl_m, told.vpl_m, told.map_sigma_m)
        exact = locate_checked("ml", s.obs, _stated(m, 5), IntegrityParams(map_sigma_m=(0.0, 0.0))).integrity
        plain = locate_checked("ml", s.obs, m).integrity
        assert (exact.statistic, exact.hpl_m, exact.map_sigma_m) == (plain.statistic, plain.hpl_m, (0.0, 0.0))


def test_locate_reads_the_accuracy_from_the_map_file(tmp_path, capsys) -> None:
    """The refused fix of `test_locate_map_sigma` is accepted when the map file says it was measured to 5 mm."""
    o, m = _refused_files(tmp_path)
    d = json.loads(m.read_text())
    m.write_text(json.dumps({**d, "sigma_mm": 5}))
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["integrity"]
    assert got["ok"] and got["map_sigma_m"] == {"horizontal": pytest.approx(0.005), "vertical": pytest.approx(0.005)}
    assert main(["locate", str(o), "--map", str(m), "--map-sigma", "0"]) == 1  # the option over the file's
    assert "inconsistent with the map" in capsys.readouterr().out

