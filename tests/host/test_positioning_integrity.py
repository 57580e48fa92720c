"""Integrity monitoring: consistency tests, exclusion, protection levels, beacon checks (positioning.integrity)."""

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from arclight.cli import main
from arclight.positioning import ALGORITHMS, locate, locate_checked
from arclight.positioning.crb import crb
from arclight.positioning.integrity import IntegrityParams
from arclight.studies import integrity as study
from arclight.studies.s3 import S3Params, s3_sample
from arclight.studies.scenes import add_noise, s1_sample


def _error(fix, s):
    return float(np.linalg.norm(fix.t_c_w - s.t_c_w))


def test_honest_fix_passes_with_protection_levels():
    for i in range(5):
        s = s1_sample(1, i)
        fix = locate_checked("ml", s.obs, s.lum_map)
        integ = fix.integrity
        assert fix.ok and integ.status == "ok" and integ.test == "F"
        assert integ.statistic < integ.threshold and integ.fault_statistic <= 1
        assert 0.3 < integ.sigma_est_px < 0.6  # S1: 2 px over sqrt(20) images = 0.45 px
        e = fix.t_c_w - s.t_c_w
        assert np.linalg.norm(e[:2]) < integ.hpl_m < 1.0 and abs(e[2]) < integ.vpl_m < 1.0
        d = fix.to_dict()["integrity"]
        assert d["ok"] and d["hpl_m"] == integ.hpl_m and d["excluded_ids"] == []
        assert integ.summary_line().startswith("integrity ok")


def test_two_luminaires_that_disagree_are_refused_with_both_named():
    for i in range(4):
        s = s1_sample(1, i)
        if len(s.obs.luminaires) != 2:
            continue
        faulty = s.obs.luminaires[0].id
        fix = locate_checked("ml", s.obs, study.moved(s.lum_map, faulty, 0.30))
        assert not fix.ok and fix.integrity.status == "refused"
        a, b = (lo.id for lo in s.obs.luminaires)
        m = re.search(rf"luminaires {a} and {b} disagree by (\d+) cm \((\d+) sigma\)", fix.reason)
        assert m, fix.reason
        assert 20 <= int(m.group(1)) <= 40 and int(m.group(2)) > 4
        assert locate("ml", s.obs, study.moved(s.lum_map, faulty, 0.30)).ok  # unchecked, it is accepted


def test_the_moved_luminaire_is_excluded_with_three_in_view():
    for i in range(3):
        s = study.sample("dense", 1, i)
        faulty = s.obs.luminaires[0].id
        fix = locate_checked("ml", s.obs, study.moved(s.lum_map, faulty, 0.30))
        assert fix.ok and fix.integrity.status == "excluded" and fix.integrity.excluded == (faulty,)
        assert faulty not in fix.luminaires_used and faulty in fix.integrity.reason
        assert _error(fix, s) < 0.03


def test_noise_is_estimated_from_the_outlines_when_the_declared_sigma_is_wrong():
    clean = s1_sample(1, 3, replace(study.S1Params(), sigma_px=0.0))
    noisy = add_noise(clean, np.random.default_rng(7), 1.5)
    s = replace(noisy, obs=replace(noisy.obs, pixel_sigma_px=0.5))  # declared 3x too small
    fix = locate_checked("ml", s.obs, s.lum_map)
    integ = fix.integrity
    assert integ.ok, integ.summary_line()  # the F test needs no trusted sigma
    assert 1.3 < integ.sigma_est_px < 1.7 and 6 < integ.covariance_scale < 12
    raw = locate("ml", s.obs, s.lum_map)
    scale = raw.details["covariance_scale"]
    assert 6 < scale < 12  # chi2 / dof: the ML covariance alone is scaled too
    bound = crb(s.obs, s.lum_map, s.R_c_w, s.t_c_w)  # what the declared sigma claims
    for cov in (raw.covariance, fix.covariance):
        assert np.all(np.diag(cov)[3:] > 0.6 * scale * np.diag(bound)[3:])


def test_protection_level_covers_faults_too_small_to_detect():
    # shifts the tests cannot always see: every accepted fix must still lie within its protection level
    n_accepted = 0
    for i in range(12):
        s = s1_sample(2, i)
        for shift in (0.03, 0.06, 0.10):
            fix = locate_checked("ml", s.obs, study.moved(s.lum_map, s.obs.luminaires[0].id, shift))
            if fix.integrity.ok:
                n_accepted += 1
                e = fix.t_c_w - s.t_c_w
                assert np.linalg.norm(e[:2]) <= fix.integrity.hpl_m and abs(e[2]) <= fix.integrity.vpl_m
    assert n_accepted >= 10


def test_beacon_checks_flag_a_twice_decoded_id_and_a_wrong_record():
    s = study.sample("dense", 1, 0)
    lums = s.obs.luminaires
    dup = replace(lums[1], id=lums[0].id)
    fix = locate_checked("ml", replace(s.obs, luminaires=(*lums, dup)), s.lum_map)
    flags = {f.id: f.reason for f in fix.integrity.flags}
    assert "decoded at two places" in flags[lums[0].id] and lums[0].id not in fix.luminaires_used
    rec = replace(lums[1], record_centre_m=s.lum_map[lums[1].id].centre_m + [0.2, 0, 0])
    fix = locate_checked("ml", replace(s.obs, luminaires=(lums[0], rec, *lums[2:])), s.lum_map)
    assert "20.0 cm apart" in {f.id: f.reason for f in fix.integrity.flags}[lums[1].id]
    assert lums[1].id not in fix.luminaires_used and fix.ok
    ok = replace(lums[1], record_centre_m=s.lum_map[lums[1].id].centre_m + [0.004, 0, 0])  # mm records
    fix = locate_checked("ml", replace(s.obs, luminaires=(lums[0], ok, *lums[2:])), s.lum_map)
    assert not fix.integrity.flags and lums[1].id in fix.luminaires_used


def test_vpa_fix_from_a_wrong_map_is_refused():
    caught = 0
    for i in range(6):
        s = s1_sample(1, i)
        faulty = s.obs.luminaires[0].id
        lum_map = study.moved(s.lum_map, faulty, 0.45)
        raw = locate("vpa", s.obs, lum_map)
        if raw.ok and _error(raw, s) > 0.1:  # accepted by vpa's own check, far off
            fix = locate_checked("vpa", s.obs, lum_map)
            integ = fix.integrity
            assert not integ.ok or (integ.excluded == (faulty,) and _error(fix, s) <= integ.hpl_m), integ.summary_line()
            caught += 1
    assert caught >= 3


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_every_algorithm_is_checked(name):
    if name.startswith("gopa"):
        obs, R, t, lum_map, _ = s3_sample(1, 0, S3Params(case="3d-azimuth-tilt35"))
    else:
        from arclight.studies.scenes import with_orientation_prior

        s = with_orientation_prior(s1_sample(1, 1), np.random.default_rng(0))
        obs, t, lum_map = s.obs, s.t_c_w, s.lum_map
    raw = locate(name, obs, lum_map)
    fix = locate_checked(name, obs, lum_map)
    assert fix.integrity is not None and fix.ok == raw.ok  # an honest scene: nothing refused
    if fix.ok:
        assert fix.integrity.status in ("ok", "unchecked"), fix.integrity.summary_line()
        e = fix.t_c_w - t
        assert np.linalg.norm(e[:2]) <= fix.integrity.hpl_m and abs(e[2]) <= fix.integrity.vpl_m


def test_a_wrong_led_of_a_landmark_is_excluded():
    obs, R, t, lum_map, _ = s3_sample(1, 2, S3Params(case="3d-azimuth"))
    lo = obs.luminaires[0]
    pts = dict(lo.points_px)
    pts["r3c1"] = pts["r3c1"] + [25.0, 0.0]  # one LED misread (a colour decoded wrong)
    bad = replace(obs, luminaires=(replace(lo, points_px=pts),))
    fix = locate_checked("gopa-ml", bad, lum_map)
    assert fix.integrity.status == "excluded" and fix.integrity.excluded == (f"{lo.id}:r3c1",)
    assert np.linalg.norm(fix.t_c_w - t) < 0.05


def test_locate_cli_prints_the_integrity(tmp_path, capsys):
    s = s1_sample(1, 0)
    o, m = tmp_path / "obs.json", tmp_path / "map.json"
    o.write_text(json.dumps(s.obs.to_dict()))
    m.write_text(json.dumps(s.lum_map.to_dict()))
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["integrity"]
    assert d["ok"] and d["statistic"] < d["threshold"] and d["hpl_m"] > 0 and d["excluded_ids"] == []
    assert main(["locate", str(o), "--map", str(m)]) == 0
    assert "integrity ok" in capsys.readouterr().out
    bad = study.moved(s.lum_map, s.obs.luminaires[0].id, 0.5)
    m.write_text(json.dumps(bad.to_dict()))
    assert main(["locate", str(o), "--map", str(m)]) == 1
    assert "disagree by" in capsys.readouterr().out


def test_params_change_the_thresholds():
    s = s1_sample(1, 0)
    strict = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(p_fa=0.5)).integrity
    loose = locate_checked("ml", s.obs, s.lum_map).integrity
    assert strict.threshold < loose.threshold
    tight = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(p_ir=1e-2)).integrity
    assert tight.hpl_m < loose.hpl_m


def test_study_integrity_writes_json_and_png(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["study", "integrity", "--samples", "1", "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    d = json.loads((out / "integrity.json").read_text())
    assert d["results"]["s1:shift=0cm:ml"]["samples"] == study.HONEST_FACTOR
    assert "dense:shift=30cm:ml" in d["results"] and "s1:shift=30cm:vpa" in d["results"]
    img = d["results"]["s1-image:shift=0cm:ml"]  # one rendered pose, decoded, checked at every shift
    assert img["samples"] == 1 and img["right_decodes"] + img["decode_fault_share"] == 1
    assert set(d["targets"]["met"]) >= {"s1_image_honest_flagged_le_0.2pct", "s1_image_pl_exceeded_le_0.1pct"}
    assert set(d["targets"]["met"]) >= {"honest_flagged_le_0.2pct", "pl_exceeded_le_0.1pct"}
    assert (out / "integrity.png").stat().st_size > 1000 and (out / "stanford.png").stat().st_size > 1000
    assert set(d["results"]["s1:shift=5cm:ml"]["alert_limits"]) == {"5cm", "10cm", "25cm", "50cm", "none"}
    restated = "accepted_gt_5cm_le_1pct_with_5cm_alert_limit"
    assert {restated, f"s1_image_{restated}"} <= set(d["targets"]["met"])
    assert "targets:" in capsys.readouterr().out


def test_gopa_ml_lit_side_check_refuses_a_mirror_optimum(monkeypatch):
    # PnP's own lit-side filter refuses mirrored LEDs before gopa-ml's check is reached (issue 7, item 4:
    # "gopa-ml has no lit-side check"); here the start is the mirror solution itself, the camera reflected
    # through the landmark plane, which fits the mirrored LEDs exactly: only gopa-ml's check can refuse it
    from arclight.positioning import gopa

    obs, R, t, lum_map, _ = s3_sample(1, 0, S3Params(case="3d-azimuth"))
    lo = obs.luminaires[0]
    lum = lum_map[lo.id]
    cols = lum.axes[1]  # the LED columns c0..c2 run along the landmark's v axis
    flip = (np.eye(3) - 2 * np.outer(lum.normal, lum.normal)) @ (np.eye(3) - 2 * np.outer(cols, cols))
    mirrored = {re.sub(r"c(\d)", lambda k: f"c{2 - int(k.group(1))}", n): v for n, v in lo.points_px.items()}
    bad = replace(obs, luminaires=(replace(lo, points_px=mirrored),))
    monkeypatch.setattr(gopa, "pose_from_points", lambda *a: (flip @ R, lum.centre_m + flip @ (t - lum.centre_m)))
    fix = locate("gopa-ml", bad, lum_map)
    assert not fix.ok and "mirror solution" in fix.reason
    monkeypatch.undo()
    assert locate("gopa-ml", obs, lum_map).ok


def test_detection_bound_no_test_beats_neyman_pearson():
    rows = [study.detection_bound(i, 1, shifts_cm=(5, 10)) for i in range(4)]
    for r in rows:
        assert r[10]["lam"] == pytest.approx(4 * r[5]["lam"], rel=1e-9)  # lam = b^T M b / s^2: quadratic
        for sh in (5, 10):  # the test told the fault is at least as powerful as the monitor's GLRT
            assert r[sh]["p_np_0.001"] >= r[sh]["p_glrt"] and r[sh]["p_np_0.002"] >= r[sh]["p_np_0.001"]
            assert r[sh]["e_loc"] > 0.2 * sh / 100  # the moved entry moves the ML fix


def test_an_unbounded_protection_level_is_not_reported_ok(tmp_path, capsys):
    # two luminaires seen as circles without G'/M': consistent, but a shift of either is invisible to the other
    s = s1_sample(1, 0)
    lums = tuple(replace(lo, points_px={}, centroid_px=None) for lo in s.obs.luminaires)
    o, m = tmp_path / "obs.json", tmp_path / "map.json"
    o.write_text(json.dumps(replace(s.obs, luminaires=lums).to_dict()))
    m.write_text(json.dumps(s.lum_map.to_dict()))
    assert main(["locate", str(o), "--map", str(m), "--json"]) == 0  # a pose, not a protected one
    out = json.loads(capsys.readouterr().out)
    d = out["integrity"]
    assert out["ok"] and not d["ok"] and d["status"] == "unavailable" and d["hpl_m"] is None
    assert d["reason"].startswith("protection level unbounded") and all(lo.id in d["reason"] for lo in lums)
    assert main(["locate", str(o), "--map", str(m)]) == 0
    text = capsys.readouterr().out
    assert "integrity unavailable" in text and "H unbounded" in text and "integrity ok" not in text


def test_outline_fits_are_cached_by_their_points_not_their_array():
    # ml's covariance scale and the monitor share each outline's free fit; a contour changed in place is new
    from arclight.positioning.integrity import _free_fit

    contour = s1_sample(1, 0).obs.luminaires[0].contour_px.copy()
    first = _free_fit(contour)
    assert _free_fit(contour.copy()) == first
    contour += np.random.default_rng(3).normal(0, 2.0, contour.shape)
    assert _free_fit(contour)[0] > 4 * first[0]


def test_study_counts_an_exclusion_left_unprotected_as_flagged_not_accepted():
    base = {"faulty": "A", "ms": 1.0, "integrity_ms": 1.0}
    rows = [
        {**base, "status": "unavailable", "excluded": ["A"], "ok": False},  # A caught; the rest cannot be bounded
        {**base, "status": "unavailable", "excluded": [], "ok": False},  # A's shift invisible: not caught, no bound
        {**base, "status": "ok", "excluded": [], "ok": True, "e_loc": 0.3, "e_h": 0.3, "e_v": 0.0, "hpl": 1.0,
         "vpl": 1.0},
    ]
    r = study.summarise(rows)
    assert r["flagged_or_refused"] == r["unavailable_unflagged"] == r["ok_unflagged"] == pytest.approx(1 / 3)
    assert r["excluded_right"] == pytest.approx(1 / 3) and r["accepted"] == pytest.approx(1 / 3)


def test_a_protection_level_beyond_the_limit_is_unavailable_too():
    # a level of kilometres bounds nothing: reported as an unbounded one, with the luminaire that causes it
    s = s1_sample(1, 0)
    ok = locate_checked("ml", s.obs, s.lum_map).integrity
    assert ok.status == "ok" and 0.05 < ok.hpl_m < 1.0
    fix = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(max_protection_level_m=0.05))
    integ = fix.integrity
    assert fix.ok and integ.status == "unavailable" and not integ.ok and integ.hpl_m == ok.hpl_m
    assert integ.reason.startswith("protection level H") and "beyond 0.05 m" in integ.reason
    assert any(f"luminaire {lo.id}" in integ.reason for lo in s.obs.luminaires)


def test_an_alert_limit_makes_a_high_pl_fix_unavailable_and_leaves_a_low_pl_one_ok():
    s = s1_sample(1, 0)  # HPL 19.3 cm, VPL 12.4 cm
    free = locate_checked("ml", s.obs, s.lum_map).integrity
    assert free.status == "ok" and free.available and free.alert_limit_h_m is None
    tight = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(alert_limit_h_m=0.10, alert_limit_v_m=0.10))
    integ = tight.integrity
    assert tight.ok and integ.status == "unavailable" and not integ.ok and not integ.available
    assert (integ.hpl_m, integ.vpl_m, integ.statistic) == (free.hpl_m, free.vpl_m, free.statistic)
    assert integ.reason.startswith("beyond the alert limit: HPL 19.3 cm > 10 cm and VPL 12.4 cm > 10 cm")
    assert f"luminaire {free.hpl_set_by}'s map entry" in integ.reason and free.hpl_set_by in tight.luminaires_used
    assert "alert limit H 10 cm V 10 cm: unavailable" in integ.summary_line()
    loose = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(alert_limit_h_m=0.25, alert_limit_v_m=None))
    assert loose.integrity.status == "ok" and loose.integrity.available
    assert "alert limit H 25 cm V none: available" in loose.integrity.summary_line()
    d = loose.to_dict()["integrity"]
    assert (d["alert_limit_h_m"], d["alert_limit_v_m"], d["available"]) == (0.25, None, True)
    # V alone binds too: VPL 12.4 cm over a 10 cm vertical limit
    v_only = locate_checked("ml", s.obs, s.lum_map, IntegrityParams(alert_limit_v_m=0.10)).integrity
    assert v_only.status == "unavailable" and "VPL 12.4 cm > 10 cm" in v_only.reason and "HPL" not in v_only.reason


def test_an_exclusion_over_the_alert_limit_keeps_its_excluded_luminaire_and_reason():
    s = study.sample("dense", 1, 0)
    faulty = s.obs.luminaires[0].id
    fix = locate_checked("ml", s.obs, study.moved(s.lum_map, faulty, 0.30), IntegrityParams(alert_limit_h_m=0.01,
                                                                                            alert_limit_v_m=0.01))
    integ = fix.integrity
    assert integ.status == "unavailable" and integ.excluded == (faulty,) and not integ.ok
    assert integ.reason.startswith(f"{faulty} excluded") and "beyond the alert limit" in integ.reason


def test_the_alert_limit_is_a_post_filter_the_study_can_apply_to_its_rows():
    # one unlimited run gives every limit: locate_checked with a limit changes the status only, and exactly as
    # the study's post-filter (alert_limit_shares) does on the unlimited rows
    limits = IntegrityParams(alert_limit_h_m=0.25, alert_limit_v_m=0.25)
    rows, limited = [], []
    for i in range(6):
        s = s1_sample(1, i)
        for shift_cm in (0, 5):
            lum_map = study.moved(s.lum_map, s.obs.luminaires[0].id, shift_cm / 100) if shift_cm else s.lum_map
            free, lim = (locate_checked("ml", s.obs, lum_map, p) for p in (IntegrityParams(), limits))
            a, b = free.integrity, lim.integrity
            assert (a.hpl_m, a.vpl_m, a.statistic, a.excluded) == (b.hpl_m, b.vpl_m, b.statistic, b.excluded)
            assert free.ok == lim.ok and (not free.ok or np.array_equal(free.t_c_w, lim.t_c_w))
            over = a.ok and not (a.hpl_m <= 0.25 and a.vpl_m <= 0.25)
            assert b.status == ("unavailable" if over else a.status)
            rows.append(study._checked_row(s, s.obs.luminaires[0].id, shift_cm, "ml"))
            limited.append(b.ok)
    shares = study.alert_limit_shares(rows)["25cm"]
    assert 0 < sum(limited) < len(rows)  # the limit takes some fixes and leaves others
    assert shares["available"] == pytest.approx(sum(limited) / len(rows))


def test_stanford_regions_and_alert_limit_shares_count_each_fix_once():
    r = study.stanford_regions([(0.03, 0.01), (0.03, 0.04), (0.04, 0.06), (0.2, 0.01), (0.2, 0.3)], 0.05)
    assert r == {"normal": 1, "misleading": 2, "hazardously_misleading": 1, "unavailable": 1}
    base = {"faulty": "A", "ms": 1.0, "integrity_ms": 1.0, "excluded": []}
    rows = [
        {**base, "status": "ok", "ok": True, "e_loc": 0.06, "e_h": 0.06, "e_v": 0.0, "hpl": 0.04, "vpl": 0.01},
        {**base, "status": "ok", "ok": True, "e_loc": 0.02, "e_h": 0.02, "e_v": 0.0, "hpl": 0.2, "vpl": 0.01},
        {**base, "status": "refused", "ok": False},
        {**base, "status": "ok", "ok": True, "e_loc": 0.01, "e_h": 0.01, "e_v": 0.0, "hpl": 0.02, "vpl": 0.3},
    ]
    a = study.summarise(rows)["alert_limits"]
    assert a["5cm"] == {"available": 0.25, "hazardously_misleading": 0.25, "accepted_gt_5cm": 0.25}
    assert a["25cm"]["available"] == 0.5 and a["25cm"]["hazardously_misleading"] == 0  # the VPL binds the last
    assert a["50cm"]["available"] == a["none"]["available"] == 0.75 and a["none"]["hazardously_misleading"] is None
    st = study.stanford_counts(rows)
    assert (st["fixes"], st["no_pose"], st["unbounded"]) == (4, 1, 0) and sum(c for *_, c in st["h"]) == 3
    assert st["regions_h"]["5cm"] == {"normal": 1, "misleading": 0, "hazardously_misleading": 1, "unavailable": 1}


def test_an_unchecked_fix_is_unavailable_for_any_alert_limit():
    # three lamps seen as centroids (6 measurements, 6 unknowns): a pose, nothing to check it, no level
    from arclight.studies.scenes import with_orientation_prior

    s = with_orientation_prior(study.sample("dense", 1, 0), np.random.default_rng(0))
    lums = tuple(replace(lo, contour_px=np.zeros((0, 2)), points_px={}, centroid_px=lo.points_px["G"])
                 for lo in s.obs.luminaires[:3])
    obs = replace(s.obs, luminaires=lums)
    assert locate_checked("aoa", obs, s.lum_map).integrity.status == "unchecked"
    fix = locate_checked("aoa", obs, s.lum_map, IntegrityParams(alert_limit_h_m=10.0, alert_limit_v_m=None))
    integ = fix.integrity
    assert fix.ok and integ.status == "unavailable" and not integ.available
    assert integ.reason.startswith("beyond the alert limit: HPL unbounded, no redundancy to check")
    assert integ.reason.endswith("another luminaire in view is needed to bound it")


def test_one_luminaire_moved_is_the_other_moved_back_with_the_world():
    """The fact behind `study.estimator_bound`: with two luminaires, A's entry moved by +b and B's by -b give
    fixes exactly b apart and the same integrity test (the same images, the world moved), so no fix or test
    tells them apart."""
    from arclight.positioning.integrity import _solver, assess

    s = _two_luminaire_sample()
    a, b_id = (lo.id for lo in s.obs.luminaires)
    maps = study.moved(s.lum_map, a, 0.05), study.moved(s.lum_map, b_id, -0.05)
    fa, fb = (_solver("ml")(s.obs, m) for m in maps)
    assert np.allclose(fa.t_c_w - fb.t_c_w, [0.05, 0, 0], atol=1e-5)
    ia, ib = (assess(f, s.obs, m) for f, m in zip((fa, fb), maps, strict=True))
    assert ia.statistic == pytest.approx(ib.statistic, rel=1e-4)
    assert ia.fault_statistic == pytest.approx(ib.fault_statistic, rel=1e-4)
    assert ia.hpl_m == pytest.approx(ib.hpl_m, rel=1e-4)


def _two_luminaire_sample():  # noqa: ANN202 - scenes.Sample
    """The first S1 sample with exactly two luminaires in view (the case `study.estimator_bound` is about)."""
    return next(s for s in (s1_sample(1, i) for i in range(20)) if len(s.obs.luminaires) == 2)


def test_the_half_slope_fix_moves_by_half_either_luminaires_shift():
    """K J = [0 I] (unbiased) and K F_A = K F_B = I/2, with more variance than ML's (Cramér-Rao)."""
    s = _two_luminaire_sample()
    from arclight.positioning.integrity import _solver, linearise

    lin = linearise(_solver("ml")(s.obs, s.lum_map), s.obs, s.lum_map)
    F = [np.where((lin.unit == k)[:, None], lin.J[:, 3:], 0.0) for k in (0, 1)]
    K = study.half_slope_fix(lin.J, F[0])
    assert np.allclose(K @ lin.J, np.hstack([np.zeros((3, 3)), np.eye(3)]), atol=1e-9)
    for Fk in F:
        assert np.allclose(K @ Fk, 0.5 * np.eye(3), atol=1e-9)
    assert np.trace(K @ K.T) > np.trace(lin.W[3:, 3:])


def test_least_pair_miss_finds_the_midpoint():
    """Without noise one fix can be within 5 cm of two truths 8 cm apart (at the midpoint), never of two 12 cm
    apart."""
    z = np.zeros((10, 3))
    assert study.least_pair_miss(z, np.array([0.08, 0.0, 0.0])) == 0.0
    assert study.least_pair_miss(z, np.array([0.0, 0.12, 0.0])) == 1.0
    assert study.least_pair_miss(z, np.zeros(3)) == 0.0


def test_a_wrong_radius_with_two_luminaires_is_named_with_the_radius_the_outline_says():
    """A map radius 20 % too large: the shift test cannot say which of two luminaires is wrong, the radius
    test can, and the reason names the field to check with the radius the outline's apparent size gives."""
    s = _two_luminaire_sample()
    a = s.obs.luminaires[0].id
    fix = locate_checked("ml", s.obs, study.scaled_radius(s.lum_map, a, 1.2))
    integ = fix.integrity
    assert not fix.ok and integ.radius_suspect == a
    assert integ.reason.startswith(f"luminaire {a}: its outline's apparent size says a radius of 15.0 cm, the map "
                                   "18.0 cm"), integ.reason
    assert abs(integ.radius_est_m - 0.15) < 1e-3 and integ.as_dict()["radius_suspect"] == a


def test_a_wrong_radius_among_three_is_excluded_by_its_radius():
    s = study.sample("dense", 1, 0)
    a = s.obs.luminaires[0].id
    fix = locate_checked("ml", s.obs, study.scaled_radius(s.lum_map, a, 0.9))
    integ = fix.integrity
    assert integ.status == "excluded" and integ.excluded == (a,) and integ.radius_suspect == a
    assert integ.reason.startswith(f"{a} excluded: its outline's apparent size says a radius of 15."), integ.reason
    assert np.linalg.norm(fix.t_c_w - s.t_c_w) < 0.01


@pytest.mark.parametrize("scene,index,shift_cm", [("s1", 3, 5), ("s1", 0, 10), ("dense", 1, 10)])
def test_a_shifted_luminaire_is_not_called_a_wrong_radius(scene, index, shift_cm):
    """Shift faults keep the shift's reason; S1 sample 3 (three luminaires, one moved 5 cm) is one that a
    radius of another luminaire at 4 sigma would also make consistent: the shift test's is larger."""
    s = study.sample(scene, 1, index)
    fix = locate_checked("ml", s.obs, study.moved(s.lum_map, s.obs.luminaires[0].id, shift_cm / 100))
    assert fix.integrity.status != "ok"
    assert not fix.integrity.radius_suspect and "apparent size" not in fix.integrity.reason, fix.integrity.reason


def test_a_small_disagreement_is_given_in_mm_not_as_0_cm():
    from arclight.positioning.integrity import _shift_text

    assert [_shift_text(x) for x in (0.31, 0.01, 0.003, 0.0004)] == ["31 cm", "1 cm", "3 mm", "0.4 mm"]
