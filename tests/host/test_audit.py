"""Map audit (`positioning.audit`, `arclight audit`): a survey of S1 poses names a wrong map entry that single
two-luminaire fixes cannot see, places it, calls a pair only ever seen together ambiguous, and leaves an
honest map alone; the command from observations files and from rendered image folders."""

from __future__ import annotations

import json
from copy import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from arclight import cli
from arclight.positioning import locate_checked
from arclight.positioning.audit import PLACE_MAX_SIGMA_M, _corrected, audit_map
from arclight.studies import audit as study

SEED = 2


@pytest.fixture(scope="module")
def bridged():
    """Survey 1 of seed 2: 10 S1 poses, three of them with three or more luminaires (pairs bridged)."""
    return study.survey(SEED, 1, 10)


def _obs(samples: list) -> list:
    return [s.obs for s in samples]


def test_honest_survey_is_consistent(bridged) -> None:
    truth = bridged[0].lum_map
    a = audit_map(_obs(bridged), truth)
    assert a.consistent and a.poses_used == 10 and not a.skipped
    assert {v.verdict for v in a.luminaires.values()} == {"consistent"}
    for v in a.luminaires.values():  # each estimate within 4 sigma of zero on every axis
        assert np.all(np.abs(v.offset_m) <= 4 * v.sigma_m + 1e-4), v
    assert a.corrected_map.to_dict() == truth.to_dict()


def test_a_5cm_error_single_fixes_accept_is_named_and_placed(bridged) -> None:
    truth = bridged[0].lum_map
    d = np.array([-0.029, -0.041, 0.0])  # luminaire 2's entry 5 cm off
    wrong = _corrected(truth, {"2": d})
    # the per-fix monitor accepts some of these fixes although they are more than 5 cm off (two in view)
    fixes = [locate_checked("ml", s.obs, wrong) for s in bridged]
    assert any(f.ok and np.linalg.norm(f.t_c_w - s.t_c_w) > 0.05 for f, s in zip(fixes, bridged, strict=True))
    a = audit_map(_obs(bridged), wrong)
    assert a.moved == ["2"] and not a.consistent
    v = a.luminaires["2"]
    assert v.placed and np.max(v.sigma_m) <= PLACE_MAX_SIGMA_M
    assert np.linalg.norm(v.offset_m + d) < 0.015  # the truth within 1.5 cm
    assert "check its map entry" in v.reason and "5.5 cm off" in v.reason
    fixed = a.corrected_map
    assert np.linalg.norm(fixed["2"].centre_m - truth["2"].centre_m) < 0.015
    assert audit_map(_obs(bridged), fixed).consistent  # the corrected map passes the same survey


def test_two_entries_off_a_metre_and_10cm_are_both_placed() -> None:
    samples = study.survey(SEED, 1, 20)
    truth = samples[0].lum_map
    a = audit_map(_obs(samples), _corrected(truth, {"2": np.array([1.0, 0, 0]), "3": np.array([0, 0.1, 0])}))
    assert sorted(a.moved) == ["2", "3"]
    assert np.linalg.norm(a.luminaires["2"].offset_m + [1.0, 0, 0]) < 0.02
    assert np.linalg.norm(a.luminaires["3"].offset_m + [0, 0.1, 0]) < 0.02
    assert {a.luminaires[k].verdict for k in ("1", "4")} == {"consistent"}


def test_a_pair_only_seen_together_is_ambiguous_and_not_corrected() -> None:
    samples = study.survey(SEED, 2, 10)  # luminaires 1 and 3 are only ever seen together, as are 2 and 4
    assert {tuple(sorted(lo.id for lo in s.obs.luminaires)) for s in samples} == {("1", "3"), ("2", "4")}
    truth = samples[0].lum_map
    wrong = _corrected(truth, {"3": np.array([0.049, -0.012, 0.0])})
    a = audit_map(_obs(samples), wrong)
    assert not a.moved and not a.consistent
    assert a.luminaires["1"].verdict == a.luminaires["3"].verdict == "ambiguous"
    assert "1" in a.luminaires["3"].alike and "3" in a.luminaires["1"].alike
    assert "cannot tell which" in a.luminaires["3"].reason and "third luminaire" in a.luminaires["3"].reason
    assert a.luminaires["2"].verdict == a.luminaires["4"].verdict == "consistent"
    assert a.corrected_map.to_dict() == wrong.to_dict()  # nothing moved on a guess


def test_an_entry_seen_as_a_sliver_is_named_but_not_placed() -> None:
    samples = study.survey(SEED, 0, 5)  # luminaire 1: one pose, a 20-point arc at the image's edge
    truth = samples[0].lum_map
    wrong = _corrected(truth, {"1": np.array([0.089, 0.287, 0.0])})
    a = audit_map(_obs(samples), wrong)
    v = a.luminaires["1"]
    assert a.moved == ["1"] and not v.placed and np.max(v.sigma_m) > PLACE_MAX_SIGMA_M
    assert "does not place it" in v.reason
    assert np.allclose(a.corrected_map["1"].centre_m, wrong["1"].centre_m)


def test_a_pose_with_one_luminaire_is_skipped_with_its_reason(bridged) -> None:

    lone = replace(bridged[1].obs, luminaires=bridged[1].obs.luminaires[:1])
    a = audit_map([lone, *_obs(bridged[2:])], bridged[0].lum_map)
    assert a.skipped and a.skipped[0][0] == 0 and "nothing to check against" in a.skipped[0][1]
    assert a.poses_used == 8


# --- the command ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def survey_files(tmp_path_factory, bridged):
    """The bridged survey as observations files, the true map and one with luminaire 2 off by 5 cm."""
    root = tmp_path_factory.mktemp("survey")
    poses = []
    for j, s in enumerate(bridged):
        poses.append(root / f"pose{j:02d}.json")
        poses[-1].write_text(json.dumps(s.obs.to_dict()))
    truth = bridged[0].lum_map
    (root / "map.json").write_text(json.dumps(truth.to_dict()))
    (root / "wrong.json").write_text(json.dumps(_corrected(truth, {"2": np.array([-0.029, -0.041, 0])}).to_dict()))
    return root, [str(p) for p in poses]


def test_cli_names_the_entry_and_writes_the_corrected_map(survey_files, capsys) -> None:
    root, poses = survey_files
    out = root / "fixed.json"
    assert cli.main(["audit", "--map", str(root / "wrong.json"), *poses, "--corrected-map", str(out)]) == 1
    text = capsys.readouterr().out
    assert "luminaire 2: moved: the survey puts it at" in text and "luminaire 2 corrected" in text
    assert cli.main(["audit", "--map", str(out), *poses, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema"] == "arclight.audit/1" and d["consistent"] and d["poses_used"] == 10
    assert [x["verdict"] for x in d["luminaires"]] == ["consistent"] * 4


def test_cli_bad_input_one_line_exit_2(survey_files, tmp_path, capfd) -> None:
    root, poses = survey_files
    empty = tmp_path / "empty"
    empty.mkdir()
    fake = tmp_path / "capture.png"
    fake.write_bytes(b"not an image" * 50)
    cases = [
        ([str(fake)], "not a PNG/JPEG image"),
        ([str(tmp_path / "missing.json")], "not found"),
        ([str(empty)], "holds no PNG/JPEG captures"),
        (["/bin/ls"], "not a JSON text file"),
        ([*poses[:2], "--corrected-map", str(tmp_path / "no" / "m.json")], "does not exist"),
        ([str(root / "map.json")], "observations"),  # a map where a pose belongs
    ]
    for args, words in cases:
        assert cli.main(["audit", "--map", str(root / "map.json"), *args]) == 2, args
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and "Traceback" not in err[0], (args, err)


def test_cli_from_rendered_image_folders(tmp_path, capsys) -> None:
    """Two S2 poses rendered as the prototype's captures, audited against the S2 map with 205 off by 5 cm."""
    from arclight.commands.captures import load_map_arg

    folders = []
    for i, x in enumerate(("0.90", "1.35")):
        folders.append(tmp_path / f"pose{i}")
        assert cli.main(["render", "--site", "s2", "--pose", f"{x},0.9,1.27", "--pairs", "2", "--seed", str(i),
                         "--out", str(folders[-1])]) == 0
    truth = load_map_arg("s2")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_corrected(truth, {"205": np.array([0.05, 0, 0])}).to_dict()))
    capsys.readouterr()
    assert cli.main(["audit", "--map", str(wrong), *map(str, folders), "--json"]) == 1
    d = {x["id"]: x for x in json.loads(capsys.readouterr().out)["luminaires"]}
    assert d["205"]["verdict"] == "moved" and d["205"]["placed"]
    assert np.linalg.norm(np.array(d["205"]["offset_mm"]) + [50, 0, 0]) < 5
    assert all(x["verdict"] in ("consistent", "not seen") for k, x in d.items() if k != "205")


def test_a_metre_off_is_placed_after_refitting_every_pose() -> None:
    """With the entry a metre off, poses start in other basins; found, every pose gets the full search again."""
    samples = study.survey(SEED, 13, 10)
    truth = samples[0].lum_map
    d = np.array([0.295, 0.955, 0.0])
    a = audit_map(_obs(samples), _corrected(truth, {"2": d}))
    assert a.moved == ["2"] and a.luminaires["2"].placed
    assert np.linalg.norm(a.luminaires["2"].offset_m + d) < 0.01


def test_a_placement_the_poses_disagree_with_is_withdrawn(bridged) -> None:
    """`_checked_placements`: an entry placed where the poses' own fixes do not agree is not corrected."""

    from arclight.positioning.audit import AuditParams, _checked_placements, _linearise_all, _Pose

    truth = bridged[0].lum_map
    poses = [_Pose(i, s.obs, s.R_c_w, s.t_c_w) for i, s in enumerate(bridged)]
    _linearise_all(poses, truth, AuditParams())
    a = audit_map(_obs(bridged), truth)
    claimed = {**a.luminaires, "2": replace(a.luminaires["2"], verdict="moved", placed=True, statistic=400.0)}
    wrong_place = _corrected(truth, {"2": np.array([0.2, 0.0, 0.0])})
    out = _checked_placements(claimed, poses, wrong_place, AuditParams())
    assert not out["2"].placed and "do not agree on where it is" in out["2"].reason
    right = _checked_placements(claimed, poses, truth, AuditParams())
    assert right["2"].placed


def test_the_study_scores_a_survey_against_the_truth(tmp_path) -> None:
    """`studies.audit`: a survey's row (the faulty entry and its verdict, the placed offset's error, fresh
    fixes on the corrected map), the case's shares, its table and plot."""
    row = study.evaluate(1, SEED, 10, 5)
    assert row["faulty"] == "2" and row["moved"] == ["2"] and row["placed"]
    assert row["offset_error_mm"] < 15 and row["fresh_accepted"] >= 4 and row["fresh_accepted_gt_5cm"] == 0
    assert row["fresh_fixes"] == study.FRESH_FIXES and row["fresh_pl_exceeded"] == 0
    honest = study.evaluate(1, SEED, 10, 0)
    assert honest["faulty"] == "" and not honest["moved"] and not honest["ambiguous"]
    pair = study.evaluate(2, SEED, 10, 5)  # luminaires 1 and 3 only seen together: 3 off is ambiguous
    assert pair["faulty"] == "3" and pair["verdict"] == "ambiguous" and not pair["moved"]
    res = study.summarise([row, pair], 5)
    assert res["right_moved"] == res["right_placed"] == res["right_ambiguous"] == 0.5 and res["wrong_moved"] == 0
    assert row["settled"] and not pair["settled"] and honest["settled"]  # an ambiguous pair leaves the survey open
    assert res["settled"] == 0.5 and res["settled_fresh_gt_5cm"] == row["fresh_accepted_gt_5cm"] / row["fresh_fixes"]
    assert row["deployed"]["fresh_fixes"] == row["fresh_fixes"] and "deployed" not in pair  # exact: the corrected map
    bad = {**row, "deployed": {**row["deployed"], "fresh_accepted_gt_5cm": 2}}  # the deployed maps' fixes only
    assert study.summarise([bad, pair], 5)["settled_fresh_gt_5cm"] == 2 / row["fresh_fixes"]
    assert res["deployed_map_err_mm_median"] == row["deployed_map_err_mm"] < 15
    assert study.summarise([honest], 0)["false_alarm"] == 0.0
    results = {"s1:poses=10:shift=5cm": {**res, "poses": 10, "shift_cm": 5},
               "s1:poses=10:shift=0cm": {**study.summarise([honest], 0), "poses": 10, "shift_cm": 0}}
    assert "s1:poses=10:shift=5cm" in study.table(results)
    study.plot(results, tmp_path / "audit.png")
    assert (tmp_path / "audit.png").stat().st_size > 10_000


def test_fresh_fixes_count_the_accepted_the_bad_and_those_beyond_their_level() -> None:
    """`studies.audit.fresh_fixes`: accepted means integrity.ok; a fix whose truth is 1 m away counts as more
    than 5 cm off and beyond its protection level; the case's shares are of all fixes and of the accepted."""
    samples = [study.s1_sample(SEED, 50 + j) for j in range(3)]
    honest = study.fresh_fixes(samples, samples[0].lum_map)
    assert honest == {"fresh_fixes": 3, "fresh_accepted": 3, "fresh_accepted_gt_5cm": 0, "fresh_pl_exceeded": 0}
    far = [replace(samples[0], t_c_w=samples[0].t_c_w + np.array([1.0, 0.0, 0.0])), samples[1]]
    assert study.fresh_fixes(far, samples[0].lum_map)["fresh_pl_exceeded"] == 1
    rows = [honest, study.fresh_fixes(far, samples[0].lum_map)]
    shares = study._fresh_shares(rows)
    assert shares["fresh_fixes"] == 5 and shares["fresh_accepted_gt_5cm"] == 0.2 and shares["fresh_pl_exceeded"] == 0.2
    moved = _corrected(samples[0].lum_map, {"1": np.array([0.3, 0.0, 0.0]), "2": np.array([0.0, -0.3, 0.0])})
    assert study.fresh_fixes(samples, moved)["fresh_accepted"] < 3  # refused fixes are not accepted
    s = samples[1]  # 2 and 4 without G'/M': a pose, consistent, but unavailable (its levels unbounded)
    bare = replace(s, obs=replace(s.obs, luminaires=tuple(replace(lo, points_px={}) for lo in s.obs.luminaires)))
    assert study.fresh_fixes([bare], s.lum_map)["fresh_accepted"] == 0


def test_the_rendered_study_checks_fresh_fixes_on_the_corrected_map() -> None:
    """`studies.audit._audit_rendered` (the S1-image parts) on observation-level poses: each survey audited at
    every shift and its fresh fixes checked on its corrected map."""
    samples = study.survey(SEED, 1, 10)
    rendered = [(s.obs, s.lum_map) for s in samples]
    fresh = [[study.s1_sample(SEED, 150 + j) for j in (1, 3)]]  # both see 1, the entry the first survey moves
    out = study._audit_rendered(rendered, fresh, 10, SEED)
    assert set(out) == {f"shift={sh}cm" for sh in study.IMAGE_SHIFTS_CM}
    assert out["shift=30cm"]["right_placed"] == 1.0 and out["shift=30cm"]["fresh_fixes"] == 2
    assert out["shift=30cm"]["fresh_accepted"] == 1.0 and out["shift=30cm"]["fresh_accepted_gt_5cm"] == 0


@pytest.mark.parametrize("k, why", [(85, "the pair's other entry ranks first and fits a mirror solution"),
                                    (9, "the bridging poses hold the first fit in a compromise")])
def test_a_metre_off_in_a_20_pose_survey_is_placed(k: int, why: str) -> None:
    """S1 surveys of 20 poses whose first-order ranking or first fit goes wrong (`_add_best`, `_escape`)."""
    samples = study.survey(SEED, k, 20)
    truth = samples[0].lum_map
    lid, d = study.fault(SEED, k, sorted(truth.luminaires), 1.0)
    a = audit_map(_obs(samples), _corrected(truth, {lid: d}))
    assert a.moved == [lid] and a.luminaires[lid].placed, why
    assert np.linalg.norm(a.luminaires[lid].offset_m + d) < 0.01, why
    assert all(v.verdict == "consistent" for x, v in a.luminaires.items() if x != lid), why


def test_a_candidate_dropped_again_leaves_no_fault() -> None:
    """Survey 57 of 5 poses, luminaire 2 off by 2 cm: its one candidate passes first order, is fitted, and is
    no longer needed (`_prune`); the audit then holds no fault (it crashed there once)."""
    row = study.evaluate(57, SEED, 5, 2)
    assert row["faulty"] == "2" and not row["moved"] and not row["ambiguous"] and row["verdict"] == "consistent"


# --- a wrong radius in the map -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def survey20():
    """Survey 1 of seed 2 with 20 poses (the measurement of the radius hypothesis' issue)."""
    return study.survey(SEED, 1, 20)


@pytest.mark.parametrize("factor", [1.02, 1.05])
def test_a_wrong_radius_is_named_and_set_not_a_move(survey20, factor: float) -> None:
    """Luminaire 2's map radius 2 % and 5 % too large, every position right: without the radius hypothesis the
    audit called 2 and 4 (at 5 %: all four) ambiguous with offsets of cm; now 2's radius, set within 0.5 mm."""
    from arclight.positioning.audit import PLACE_MAX_SIGMA_RADIUS_M
    from arclight.positioning.integrity import with_radius

    truth = survey20[0].lum_map
    a = audit_map(_obs(survey20), with_radius(truth, "2", 0.15 * factor))
    assert a.radius_off == ["2"] and not a.moved and not a.consistent
    assert all(v.verdict == "consistent" for k, v in a.luminaires.items() if k != "2")
    v = a.luminaires["2"]
    assert v.placed and v.radius_sigma_m <= PLACE_MAX_SIGMA_RADIUS_M and abs(v.radius_m - 0.15) < 5e-4
    assert v.radius_map_m == pytest.approx(0.15 * factor) and v.offset_m is None
    assert "check the luminaire model" in v.reason and f"{15 * factor:.2f} cm disagrees" in v.reason
    fixed = a.corrected_map
    assert abs(fixed["2"].radius_m - 0.15) < 5e-4 and np.allclose(fixed["2"].centre_m, truth["2"].centre_m)
    assert np.allclose(fixed["2"].points()["N"], truth["2"].points()["N"], atol=5e-4)  # the rim points with it
    assert audit_map(_obs(survey20), fixed).consistent  # the corrected map passes the same survey


def test_a_5cm_move_is_still_moved_not_radius() -> None:
    """Survey 11 of 20 poses, luminaire 4 moved 5 cm: of the S1 5 cm surveys measured, the one where its radius
    explains the most (fitted margin 91 against the move's 120): called moved, placed, no radius."""
    samples = study.survey(SEED, 11, 20)
    truth = samples[0].lum_map
    lid, d = study.fault(SEED, 11, sorted(truth.luminaires), 0.05)
    a = audit_map(_obs(samples), _corrected(truth, {lid: d}))
    assert a.moved == [lid] and a.luminaires[lid].placed and not a.radius_off
    assert np.linalg.norm(a.luminaires[lid].offset_m + d) < 0.01


def test_cli_a_wrong_radius_text_json_and_corrected_map(survey_files, capsys) -> None:
    """The command on the 10-pose survey with luminaire 2's radius 2 % large and its mark given in the map: the
    radius line, the corrected map's radius (its given mark stays; N, P, Q move), JSON fields; then exit 0."""
    from arclight.positioning.integrity import with_radius
    from arclight.positioning.map import load_map

    root, poses = survey_files
    truth = load_map(root / "map.json")
    marked = with_radius(_corrected(truth, {}), "2", 0.153)
    d = marked.to_dict()
    d["luminaires"][1]["mark_mm"] = [6000, 2150, 3000]  # where M was: given explicitly
    (root / "radius.json").write_text(json.dumps(d))
    out = root / "radius-fixed.json"
    assert cli.main(["audit", "--map", str(root / "radius.json"), *poses, "--corrected-map", str(out)]) == 1
    text = capsys.readouterr().out
    assert "luminaire 2: radius: its map radius 15.30 cm disagrees with the survey: 14.9" in text
    assert "luminaire 2's radius set to 14.9" in text and "rim points N, P, Q move with it" in text
    assert "(largest: luminaire 2)" in text
    fixed = load_map(out)
    assert abs(fixed["2"].radius_m - 0.15) < 1e-3 and np.allclose(fixed["2"].mark, [6, 2.15, 3])
    assert cli.main(["audit", "--map", str(root / "radius.json"), *poses, "--json"]) == 1
    j = {x["id"]: x for x in json.loads(capsys.readouterr().out)["luminaires"]}
    assert j["2"]["verdict"] == "radius" and j["2"]["fault"] == "radius" and j["2"]["placed"]
    assert j["2"]["radius_map_mm"] == 153.0 and abs(j["2"]["radius_mm"] - 150) < 1
    assert j["2"]["rim_points_moved"] == ["N", "P", "Q"] and "offset_mm" not in j["2"]
    assert all(j[k]["verdict"] == "consistent" for k in "134")
    assert cli.main(["audit", "--map", str(out), *poses]) == 0


def test_the_radius_study_scores_a_survey_against_the_truth() -> None:
    """`studies.audit.evaluate_radius`: survey 1's entry 2 with its radius 2 % off (the sign drawn per survey):
    the row names its radius, the set radius's error, fresh fixes; the case's shares and its table."""
    row = study.evaluate_radius(1, SEED, 10, 2)
    assert row["faulty"] == "2" and row["radius_off"] == ["2"] and not row["moved"] and row["placed"]
    assert abs(row["factor"] - 1) == pytest.approx(0.02) and row["radius_error_mm"] < 1
    assert row["fresh_accepted"] >= 4 and row["fresh_accepted_gt_5cm"] == 0
    res = study.summarise_radius([row, {**row, "radius_off": [], "moved": ["4"], "placed": False}])
    assert res["right_radius"] == res["right_placed"] == res["any_moved"] == res["wrong_named"] == 0.5
    text = study.radius_table({"s1-radius:poses=10:radius=2%": res, "s1:poses=10:shift=5cm": {}})
    assert "s1-radius:poses=10:radius=2%" in text and "s1:poses" not in text
    assert "s1-radius" not in study.table({"s1-radius:poses=10:radius=2%": res, "s1:poses=10:shift=5cm": {}})


# --- an entry both moved and with the wrong radius -------------------------------------------------------------


def test_an_entry_moved_with_the_wrong_radius_is_named_both_ways(survey20) -> None:
    """Luminaire 2 installed 10 cm away and its map radius 2 % large (another model): before, the audit found one
    of the two (the other held, `_verdicts` reported the first); now both, each corrected and checked."""
    from arclight.positioning.audit import PLACE_MAX_SIGMA_RADIUS_M
    from arclight.positioning.integrity import with_radius

    truth = survey20[0].lum_map
    d = np.array([0.06, -0.08, 0.0])
    a = audit_map(_obs(survey20), with_radius(_corrected(truth, {"2": d}), "2", 0.153))
    assert a.moved == ["2"] and a.radius_off == ["2"] and not a.consistent
    assert all(v.verdict == "consistent" for k, v in a.luminaires.items() if k != "2")
    v = a.luminaires["2"]
    assert v.verdict == "moved" and v.placed and np.max(v.sigma_m) <= PLACE_MAX_SIGMA_M
    assert v.radius_sigma_m <= PLACE_MAX_SIGMA_RADIUS_M and v.radius_map_m == pytest.approx(0.153)
    assert np.linalg.norm(v.offset_m + d) < 0.01 and abs(v.radius_m - 0.15) < 5e-4
    assert v.radius_statistic > v.radius_threshold and v.statistic > v.threshold
    assert "m: 9.9 cm off (" in v.reason and "and its map radius 15.30 cm disagrees with the survey: 14.9" in v.reason
    assert "check its map entry and the luminaire model in it" in v.reason
    fixed = a.corrected_map  # both applied: the centre within 1 cm, the radius within 0.5 mm, the rim with them
    assert np.linalg.norm(fixed["2"].centre_m - truth["2"].centre_m) < 0.01 and abs(fixed["2"].radius_m - 0.15) < 5e-4
    assert np.linalg.norm(fixed["2"].points()["N"] - truth["2"].points()["N"]) < 0.01
    assert audit_map(_obs(survey20), fixed).consistent  # the corrected map passes the same survey


def test_cli_moved_and_radius_text_json_and_corrected_map(survey_files, capsys) -> None:
    """The command on the 10-pose survey with luminaire 2 both 5 cm off and its radius 2 % large: one line says
    both, the corrected map both, `--json` the offset's fields as for a move and the radius's beside them."""
    from arclight.positioning.integrity import with_radius
    from arclight.positioning.map import load_map

    root, poses = survey_files
    truth = load_map(root / "map.json")
    (root / "both.json").write_text(json.dumps(with_radius(load_map(root / "wrong.json"), "2", 0.153).to_dict()))
    out = root / "both-fixed.json"
    assert cli.main(["audit", "--map", str(root / "both.json"), *poses, "--corrected-map", str(out)]) == 1
    text = capsys.readouterr().out
    assert "luminaire 2: moved: the survey puts it at" in text
    assert "and its map radius 15.30 cm disagrees with the survey: 14.9" in text
    assert "luminaire 2 corrected; luminaire 2's radius set to 14.9" in text
    fixed = load_map(out)
    assert np.linalg.norm(fixed["2"].centre_m - truth["2"].centre_m) < 0.015 and abs(fixed["2"].radius_m - 0.15) < 1e-3
    assert cli.main(["audit", "--map", str(root / "both.json"), *poses, "--json"]) == 1
    j = {x["id"]: x for x in json.loads(capsys.readouterr().out)["luminaires"]}
    assert j["2"]["verdict"] == "moved" and j["2"]["fault"] == "moved+radius" and j["2"]["placed"]
    assert np.linalg.norm(np.array(j["2"]["offset_mm"]) - [29, 41, 0]) < 15 and len(j["2"]["sigma_mm"]) == 3
    assert j["2"]["statistic"] > j["2"]["threshold"] and j["2"]["radius_statistic"] > j["2"]["radius_threshold"]
    assert j["2"]["radius_map_mm"] == 153.0 and abs(j["2"]["radius_mm"] - 150) < 1 and j["2"]["radius_sigma_mm"] < 1
    assert j["2"]["rim_points_moved"] == ["M", "N", "P", "Q"]
    assert all(j[k]["verdict"] == "consistent" for k in "134")
    assert cli.main(["audit", "--map", str(out), *poses]) == 0


def test_the_combined_study_scores_a_survey_against_the_truth() -> None:
    """`studies.audit.evaluate_combined`: survey 1's entry 2 moved 5 cm with its radius 2 % off: the row names it
    both ways and scores the corrected entry; the case's shares and its table."""
    row = study.evaluate_combined(1, SEED, 10, 5, 2)
    assert row["faulty"] == "2" and row["moved"] == row["radius_off"] == ["2"] and row["placed"]
    assert row["centre_error_mm"] < 15 and row["radius_error_mm"] < 1 and row["fresh_accepted_gt_5cm"] == 0
    res = study.summarise_combined([row, {**row, "radius_off": [], "placed": False}])
    assert res["right_both"] == res["right_placed"] == res["moved_only"] == 0.5 and res["radius_only"] == 0
    assert res["wrong_named"] == res["missed"] == 0 and res["centre_error_mm_median"] == row["centre_error_mm"]
    text = study.combined_table({"s1-combined:poses=10:shift=5cm:radius=2%": res, "s1-radius:poses=10:radius=2%": {}})
    assert "s1-combined:poses=10:shift=5cm:radius=2%" in text and "s1-radius" not in text


def test_a_moved_and_radius_placement_the_poses_disagree_with_is_withdrawn(bridged) -> None:
    """`_checked_placements` on an entry found both ways: its centre right but its radius 10 % off in the
    corrected map, the poses that see it fail their per-fix test and it is not corrected; the truth keeps it."""
    from dataclasses import replace

    from arclight.positioning.audit import AuditParams, _checked_placements, _linearise_all, _Pose
    from arclight.positioning.integrity import with_radius

    truth = bridged[0].lum_map
    poses = [_Pose(i, s.obs, s.R_c_w, s.t_c_w) for i, s in enumerate(bridged)]
    _linearise_all(poses, truth, AuditParams())
    a = audit_map(_obs(bridged), truth)
    claimed = {**a.luminaires, "2": replace(a.luminaires["2"], verdict="moved", placed=True, statistic=400.0,
                                            radius_m=0.15, radius_map_m=0.153, radius_sigma_m=3e-4)}
    out = _checked_placements(claimed, poses, with_radius(truth, "2", 0.165), AuditParams())
    assert not out["2"].placed and "do not agree on where it is and its radius" in out["2"].reason
    assert _checked_placements(claimed, poses, truth, AuditParams())["2"].placed


def test_the_outline_noise_mean_is_its_curvature_term() -> None:
    """A noisy point lies outside a convex outline on average: `audit.noise_mean` (var / 2 times the Laplacian
    of the distance to the conic) matches a Monte Carlo mean of the residuals at the true pose of a pose of the
    3 cm plan (tilted 40 deg), outline by outline, and is outward; named points have none."""
    from scipy.spatial.transform import Rotation

    from arclight.positioning.audit import noise_mean
    from arclight.positioning.integrity import _monitored_ids
    from arclight.positioning.ml import Problem
    from arclight.studies.scenes import S1Params, s1_sample_at

    R = Rotation.from_matrix([[-0.381618, -0.664223, -0.642788], [0.867081, -0.498167, 0.0],
                              [-0.320216, -0.557349, 0.766044]]).as_matrix()
    clean = s1_sample_at(SEED, 0, R, np.array([7.846, 3.0, 0.8]), S1Params(sigma_px=0.0))
    sig = S1Params().sigma_eff_px
    obs = replace(clean.obs, pixel_sigma_px=sig)
    prob = Problem(obs, clean.lum_map, _monitored_ids(obs, clean.lum_map))
    r0, mean = prob.residuals(R, clean.t_c_w), noise_mean(prob, R, clean.t_c_w, sig**2)
    rng, draws, acc = np.random.default_rng(0), 1500, np.zeros_like(r0)
    noisy = copy(prob)
    for _ in range(draws):
        noisy.x, noisy.y = prob.x + rng.normal(0, sig, len(prob.x)), prob.y + rng.normal(0, sig, len(prob.x))
        acc += noisy.residuals(R, clean.t_c_w)
    mc, n = acc / draws - r0, len(prob.x)
    assert len(prob.contour_ids) == 3 and np.all(mean[n:] == 0)
    for g in range(len(prob.contour_ids)):
        rows = np.flatnonzero(prob.idx == g)
        se, want, got = 1 / np.sqrt(draws * len(rows)), mean[rows].mean(), mc[rows].mean()
        assert want > 3 * se and abs(want - got) < 4 * se, (prob.contour_ids[g], want, got, se)  # outward, as MC


@pytest.fixture(scope="module")
def plan3():
    """S1's 3 cm survey plan as it was when these surveys were flagged (9 poses, `data/`; the plan is 8 now)."""
    from pathlib import Path
    from types import SimpleNamespace

    from arclight.positioning.survey_plan import PlannedPose

    poses = []
    for q in json.loads((Path(__file__).parent / "data" / "s1_plan_3cm_9poses.json").read_text())["poses"]:
        U, _, Vt = np.linalg.svd(np.array(q["R_c_w"]))  # the file's 6 decimals, made a rotation again
        poses.append(PlannedPose(np.array(q["t_c_w"]), U @ Vt, np.array(q["aim_m"]), tuple(q["ids"])))
    return SimpleNamespace(poses=tuple(poses))


@pytest.mark.parametrize("k", [210, 512, 783])
def test_honest_surveys_of_the_3cm_plan_are_consistent(plan3, k: int) -> None:
    """Honest surveys the audit flagged before (seed 2): 210 and 512 "ambiguous" from a radius found 0.5 mm
    large (4 sigma: the outlines' noise mean, `audit._expected_residual`, not taken off), 783 from an offset
    between the thresholds of p_fa shared over the entries and over every hypothesis (offsets and radii)."""
    samples = study.planned_survey(SEED, k, plan3)
    a = audit_map(_obs(samples), samples[0].lum_map)
    assert a.consistent, {x: (v.verdict, v.statistic) for x, v in a.luminaires.items() if v.verdict != "consistent"}


def test_the_studys_false_alarms_count_a_radius_named() -> None:
    """An honest survey with an entry's radius named (and nothing moved or ambiguous) is a false alarm."""
    rows = [{"moved": [], "radius_off": ["2"], "ambiguous": [], "s": 0.1, "iterations": 3, "fresh_fixes": 0,
             "fresh_accepted": 0, "fresh_accepted_gt_5cm": 0, "fresh_pl_exceeded": 0},
            {"moved": [], "radius_off": [], "ambiguous": [], "s": 0.1, "iterations": 1, "fresh_fixes": 0,
             "fresh_accepted": 0, "fresh_accepted_gt_5cm": 0, "fresh_pl_exceeded": 0}]
    assert study.summarise(rows, 0)["false_alarm"] == 0.5


def test_a_planned_survey_is_rendered_and_audited(tmp_path, capsys) -> None:
    """`render --plan`: a plan's poses rendered as a surveyor's captures, one folder a pose, which the audit reads.
    S2 from the floor, its 3.5 cm luminaires spanning 77 rows (a beacon 112): without the site's schedule the pose
    is not audited, saying why and what to give; given it (long bursts, folded across captures) 205's 5 cm is
    named and placed."""
    from arclight.commands.captures import load_map_arg

    ids = [str(k) for k in range(201, 213)]
    pose = {"t_c_w": [0.25, 1.2, 0.0], "R_c_w": np.eye(3).tolist(), "aim_m": [0.25, 1.2, 2.84], "ids": ids}
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"schema": "arclight.survey-plan/1", "poses": [pose]}))
    caps = tmp_path / "caps"
    assert cli.main(["render", "--site", "s2", "--plan", str(plan), "--pairs", "3", "--singles", "6",
                     "--out", str(caps)]) == 0
    assert capsys.readouterr().out.strip() == f"{caps / 'pose-0'}: 12 captures, luminaires in view: {', '.join(ids)}"
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(_corrected(load_map_arg("s2"), {"205": np.array([0.05, 0, 0])}).to_dict()))
    assert cli.main(["audit", "--map", str(wrong), str(caps / "pose-0")]) == 1
    out = capsys.readouterr().out
    assert "survey: 0 of 1 poses used" in out and "not audited: 12 luminaires found, 0 identified" in out
    assert "spans 7" in out and "(--schedule)" in out
    assert cli.main(["audit", "--map", str(wrong), str(caps / "pose-0"), "--plan", "--min-rows", "140"]) == 1
    assert "next pose 0: camera at" in capsys.readouterr().out  # no pose used: planned from scratch, --camera's
    assert cli.main(["audit", "--map", str(wrong), str(caps / "pose-0"), "--schedule", "255,2,50000", "--json"]) == 1
    d = {x["id"]: x for x in json.loads(capsys.readouterr().out)["luminaires"]}
    assert d["205"]["verdict"] == "moved" and d["205"]["placed"]
    assert np.linalg.norm(np.array(d["205"]["offset_mm"]) + [50, 0, 0]) < 5
    assert all(x["verdict"] == "consistent" for k, x in d.items() if k != "205")


def test_render_takes_a_site_layout(tmp_path, capsys) -> None:
    """`render --site LAYOUT`: the layout's own luminaires (docs/site-layout.toml numbers S2's grid otherwise than
    the s2 preset: 206 at (0.85, 1.2) where s2 has 205), each with its settings' light."""
    out, layout = tmp_path / "caps", Path(__file__).resolve().parents[2] / "docs" / "site-layout.toml"
    assert cli.main(["render", "--site", str(layout), "--pose", "0.85,1.2,1.3", "--pairs", "1", "--out", str(out)]) == 0
    side = json.loads(sorted(out.glob("*.json"))[0].read_text())
    seen = [x for x in side["truth"]["luminaires"] if x["in_view"]]
    centre = min(seen, key=lambda x: np.hypot(x["G_px"][0] - 2080, x["G_px"][1] - 1560))
    assert centre["id"] == "206" and len(seen) >= 4


def test_render_takes_each_poses_captures_from_the_plan(tmp_path, capsys) -> None:
    """A plan made with the site's schedule gives each pose its fringe captures: `render --plan` takes them (the
    plan's pairs, the rest as fringe captures; a pose no count names gets 48), unless --pairs or --singles say.
    The poses keep one clock: each starts a walk (WALK_BETWEEN_POSES_S) after the last capture before it."""
    from arclight.commands.render import WALK_BETWEEN_POSES_S

    pose = {"t_c_w": [0.9, 0.9, 1.27], "R_c_w": np.eye(3).tolist(), "aim_m": [0.9, 0.9, 2.84], "ids": ["205"]}
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"schema": "arclight.survey-plan/1", "pairs": 2,
                                "poses": [{**pose, "fringe_captures": 5}, {**pose, "fringe_captures": 1}]}))
    for extra, counts in (([], (7, 4)), (["--singles", "1"], (9, 9))):
        assert cli.main(["render", "--plan", str(plan), "--camera", "s1", "--out", str(tmp_path / "caps"), *extra]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert [int(ln.split(": ")[1].split()[0]) for ln in lines] == list(counts), lines
        times = [sorted(json.loads(p.read_text())["t0_s"] for p in (tmp_path / "caps" / f"pose-{k}").glob("*.json"))
                 for k in range(2)]
        assert times[1][0] - times[0][-1] == pytest.approx(WALK_BETWEEN_POSES_S)


def test_an_entry_whose_record_disagrees_is_placed_by_the_survey(bridged) -> None:
    """The luminaire's decoded record (the controller's provisioning) says where it is and the map says 5 cm
    elsewhere, in every pose that sees it: the audit keeps it (a single fix leaves it out), so the geometry says
    which is right. The map off: named and placed, flagged. The controller off (its record 5 cm away, the map
    right): consistent, flagged."""
    truth, d = bridged[0].lum_map, np.array([0.05, 0.0, 0.0])

    def with_record(centre: np.ndarray) -> list:
        return [replace(s.obs, luminaires=tuple(replace(lo, record_centre_m=centre) if lo.id == "1" else lo
                                                for lo in s.obs.luminaires)) for s in bridged]

    a = audit_map(with_record(truth["1"].centre_m), _corrected(truth, {"1": d}))
    assert a.moved == ["1"] and a.luminaires["1"].placed and np.linalg.norm(a.luminaires["1"].offset_m + d) < 0.01
    assert any("its record says centre" in f for f in a.luminaires["1"].flags)
    b = audit_map(with_record(truth["1"].centre_m + d), truth)
    assert b.consistent and b.luminaires["1"].verdict == "consistent"
    assert any("5.0 cm apart" in f for f in b.luminaires["1"].flags)
