"""Survey planning (`positioning.survey_plan`, `arclight plan-survey`): S1's plan is short, keeps every pose
feasible, and a survey taken from it (with the surveyor's pose errors) lets the audit name and place a 5 cm
error of any entry, where poses that see only the pairs leave them ambiguous; the plan's sigma is the audit's;
a corridor (no triangulation) plans too; the command's output and its bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from arclight import cli
from arclight.camera import S1_CAMERA
from arclight.positioning.audit import _corrected, audit_map
from arclight.positioning.map import Luminaire, LuminaireMap, s1_map
from arclight.positioning.survey_plan import (
    PlanParams,
    aim_points,
    entry_checks,
    next_poses,
    plan_survey,
    pose_blocks,
    required_noncentrality,
    rows_spanned,
    sum_blocks,
    survey_blocks,
)
from arclight.studies import audit as study
from arclight.studies.scenes import s1_sample_at

SEED = 2


@pytest.fixture(scope="module")
def plan():
    return study.s1_plan()


def test_s1_plan_is_short_and_every_pose_feasible(plan) -> None:
    p = plan.params
    assert plan.resolved and 3 <= len(plan.poses) <= 8
    for q in plan.poses:
        assert len(q.ids) >= 3  # the pairs 1-3 and 2-4 are bridged, not only seen
        x, y, z = q.t_c_w
        assert 0 <= x <= 8 and 0 <= y <= 6 and min(abs(z - h) for h in p.heights_m) < 1e-9
        assert q.tilt_deg <= max(p.tilts_deg) + 1e-6
        R = q.R_c_w
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
        lm = s1_map(0.15)
        for lid in q.ids:  # whole in the image with the margin, recomputed here
            uv = S1_CAMERA.project(lm[lid].rim(np.linspace(0, 2 * np.pi, 180)), R, q.t_c_w)
            assert np.all(S1_CAMERA.inside(uv, p.margin_px - 1e-6)), (q.instruction(), lid)
    for e in plan.entries.values():
        assert e.ok and e.resolvable_m <= 0.05 and np.max(e.sigma_m) <= 0.01


@pytest.mark.parametrize("lid", ["1", "2", "3", "4"])
def test_a_survey_from_the_plan_names_and_places_a_5cm_error(plan, lid) -> None:
    samples = study.planned_survey(SEED, int(lid), plan)  # the surveyor's pose errors (AIM_ERROR) included
    truth = samples[0].lum_map
    d = 0.05 * np.array([np.cos(int(lid)), np.sin(int(lid)), 0.0])
    a = audit_map([s.obs for s in samples], _corrected(truth, {lid: d}))
    assert a.moved == [lid], {k: v.reason for k, v in a.luminaires.items()}
    v = a.luminaires[lid]
    assert v.placed and np.all(np.abs(v.offset_m + d) <= 4 * v.sigma_m + 1e-3), (v.offset_m + d, v.sigma_m)


def test_pair_only_heights_cannot_resolve_and_the_audit_agrees() -> None:
    """At 1.2 m S1's camera sees 1 with 3 and 2 with 4 only: the plan says so, and a survey from it is
    ambiguous, as the plan predicts."""
    pp = PlanParams(heights_m=(1.2,), area_m=study.S1_AREA_M)
    plan = plan_survey(s1_map(0.15), S1_CAMERA, pp)
    assert not plan.resolved and plan.poses
    assert {q.ids for q in plan.poses} <= {("1", "3"), ("2", "4")}
    for e in plan.entries.values():
        assert not np.isfinite(e.resolvable_m) and np.isfinite(e.detectable_m)
        assert e.alike == {"1": "3", "3": "1", "2": "4", "4": "2"}[e.id]
    samples = [s1_sample_at(SEED, j, q.R_c_w, q.t_c_w) for j, q in enumerate(plan.poses)]
    a = audit_map([s.obs for s in samples], _corrected(samples[0].lum_map, {"1": np.array([0.1, 0, 0])}))
    assert a.luminaires["1"].verdict == "ambiguous" and a.luminaires["3"].verdict == "ambiguous"


def test_a_plan_takes_each_candidate_once() -> None:
    """From S1's corner (1-2 m by 1-2 m) every pose sees 1 with 3 or 2 with 4: the target is out of reach, and
    the plan ends on the candidates it has instead of repeating one pose (it took pose 8 99 times: the same
    geometry again is the receiver's same errors, not the noise of new captures)."""
    plan = plan_survey(s1_map(0.15), S1_CAMERA, PlanParams(area_m=(1.0, 1.0, 2.0, 2.0)))
    poses = [json.dumps(q.to_dict()) for q in plan.poses]
    assert not plan.resolved and 1 < len(poses) <= plan.candidates
    assert len(set(poses)) == len(poses)


def test_next_poses_resolve_an_ambiguous_survey(tmp_path, capsys) -> None:
    """A pair-only survey leaves 1 and 3 ambiguous; `audit --plan` gives the poses to add, and the survey with
    them names 1 and places it."""
    pp = PlanParams(heights_m=(1.2,), area_m=study.S1_AREA_M)
    samples = [s1_sample_at(SEED, j, q.R_c_w, q.t_c_w)
               for j, q in enumerate(plan_survey(s1_map(0.15), S1_CAMERA, pp).poses)]
    d = np.array([0.05, 0.0, 0.0])
    wrong = _corrected(samples[0].lum_map, {"1": d})
    (tmp_path / "wrong.json").write_text(json.dumps(wrong.to_dict()))
    files = []
    for j, s in enumerate(samples):
        files.append(str(tmp_path / f"pose{j:02d}.json"))
        (tmp_path / f"pose{j:02d}.json").write_text(json.dumps(s.obs.to_dict()))
    args = ["audit", "--map", str(tmp_path / "wrong.json"), *files, "--plan", "--area", "0,0,8,6"]
    assert cli.main(args) == 1
    text = capsys.readouterr().out
    assert "luminaire 1: ambiguous" in text and "reach the target" in text and "next pose 0: camera at" in text
    assert cli.main([*args, "--json"]) == 1
    nxt = json.loads(capsys.readouterr().out)["next_poses"]
    assert nxt["resolved"] and nxt["poses"]
    more = [s1_sample_at(SEED, 100 + j, np.array(q["R_c_w"]), np.array(q["t_c_w"])) for j, q in enumerate(nxt["poses"])]
    assert not any(set(q["ids"]) <= {"1", "3"} or set(q["ids"]) <= {"2", "4"} for q in nxt["poses"])  # bridges
    a = audit_map([s.obs for s in samples + more], wrong)
    assert a.moved == ["1"] and a.luminaires["1"].placed, {k: v.reason for k, v in a.luminaires.items()}
    assert np.linalg.norm(a.luminaires["1"].offset_m + d) < 0.01
    again = next_poses(a, wrong, S1_CAMERA, PlanParams(area_m=study.S1_AREA_M))  # the survey's own evidence counts
    assert again.resolved and not again.poses
    rows = [min(rows_spanned(S1_CAMERA, wrong, _pose(q)).values()) for q in nxt["poses"]]
    n = int(min(rows)) + 1  # --min-rows as plan-survey's: above the fewest rows a next pose's luminaire spans
    assert cli.main([*args, "--json", "--min-rows", str(n)]) == 1
    nxt = json.loads(capsys.readouterr().out)["next_poses"]
    assert nxt["min_rows"] == n and nxt["poses"]
    assert min(min(rows_spanned(S1_CAMERA, wrong, _pose(q)).values()) for q in nxt["poses"]) >= n


def _pose(q: dict):  # noqa: ANN202 - PlannedPose
    """A planned pose from its JSON form."""
    from arclight.positioning.survey_plan import PlannedPose

    return PlannedPose(np.array(q["t_c_w"]), np.array(q["R_c_w"]), np.array(q["aim_m"]), tuple(q["ids"]))


def test_the_plans_sigma_is_the_audits(plan) -> None:
    """The plan's 1-sigma of each entry's offset is the one the audit reports for a survey at those poses,
    when the plan is told the observations' named points."""
    _assert_sigma_is_the_audits(plan.poses, s1_map(0.15), {})


def _assert_sigma_is_the_audits(poses, lm: LuminaireMap, accuracy: dict) -> None:  # noqa: ANN001 - PlannedPose list
    """The plan's 1-sigma per entry and axis against the audit's on 3 honest surveys at these poses (the plan
    told the observations' named points): about 1, never far (the audit scales by the noise it estimates); on
    a stated map so is the 1-sigma the refined map states (horizontal, vertical) against the plan's."""
    pts = PlanParams(area_m=study.S1_AREA_M, points=("G", "M", "N", "P", "Q"))
    ids = list(lm.luminaires)
    lam_req = required_noncentrality(8, pts)
    checks = {c.id: c for c in entry_checks(ids, ids, survey_blocks(S1_CAMERA, lm, poses, pts), lam_req, pts, accuracy)}
    ratios, refined = [], []
    for rep in range(3):
        samples = [s1_sample_at(SEED, 1000 * rep + j, q.R_c_w, q.t_c_w) for j, q in enumerate(poses)]
        a = audit_map([s.obs for s in samples], lm)
        assert a.consistent
        ratios += [a.luminaires[lid].sigma_m / checks[lid].sigma_m for lid in ids]
        if accuracy:  # what the refined map states, against what the plan says it will
            refined += [np.array(a.refined_map[lid].sigma_m) / checks[lid].refined_m for lid in ids]
        else:
            assert a.refined_map is None and all(c.refined_m is None for c in checks.values())
    for r in (np.array(ratios), np.array(refined)):
        if r.size:
            assert np.all((r > 0.8) & (r < 1.25)), r
            assert abs(np.median(r) - 1) < 0.1, np.median(r)


def test_a_corridor_plans_without_a_triangulation() -> None:
    """Five luminaires in a line (Delaunay has no triangle): pairs and their neighbours still resolve."""
    lums = {str(k): Luminaire(str(k), np.array([1.5 * k, 0.0, 2.8]), 0.15) for k in range(1, 6)}
    aims = aim_points(LuminaireMap(lums), reach_m=2.0)  # the 5 centres and the 4 neighbours' midpoints
    assert sorted(round(float(a[0]), 2) for a, _ in aims) == [1.5, 2.25, 3.0, 3.75, 4.5, 5.25, 6.0, 6.75, 7.5]
    plan = plan_survey(LuminaireMap(lums), S1_CAMERA, PlanParams(area_m=(0, -1.0, 9, 1.0)))
    assert plan.resolved, {k: (e.resolvable_m, e.alike) for k, e in plan.entries.items()}
    assert all(len(q.ids) >= 2 for q in plan.poses)


def test_cli_prints_the_plan_and_writes_it(tmp_path, capsys) -> None:
    out = tmp_path / "plan.json"
    assert cli.main(["plan-survey", "--map", "s1", "--area", "0,0,8,6", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "reach the target" in text and "pose 0: camera at" in text and text.count("luminaire ") >= 4
    d = json.loads(out.read_text())
    assert d["schema"] == "arclight.survey-plan/1" and d["resolved"] and len(d["poses"]) >= 3
    assert all(len(p["ids"]) >= 2 and len(p["R_c_w"]) == 3 for p in d["poses"])
    assert cli.main(["plan-survey", "--map", "s1", "--heights", "1.2", "--area", "0,0,8,6", "--json"]) == 1
    d = json.loads(capsys.readouterr().out)
    assert not d["resolved"] and all(e["resolvable_m"] is None for e in d["entries"])


def test_cli_bad_input_one_line_exit_2(tmp_path, capfd) -> None:
    binary = tmp_path / "map.json"
    binary.write_bytes(bytes(range(256)) * 4)
    cases = [
        (["--map", str(tmp_path / "missing.json")], "not found"),
        (["--map", str(binary)], "map"),
        (["--map", "s1", "--area", "1,2,3"], "--area"),
        (["--map", "s1", "--area", "5,0,1,6"], "X0 < X1"),
        (["--map", "s1", "--heights", "3.5"], "below the luminaires"),
        (["--map", "s1", "--heights", "a,b"], "--heights"),
        (["--map", "s1", "--max-poses", "0"], "--max-poses"),
        (["--map", "s1", "--resolve-cm", "-1"], "--resolve-cm"),
        (["--map", "s1", "--model-error", "x"], "--model-error"),
        (["--map", "s1", "--camera", str(binary)], "not a text file"),
        (["--map", "s1", "--out", str(tmp_path / "no" / "plan.json")], "does not exist"),
    ]
    for args, words in cases:
        assert cli.main(["plan-survey", *args]) == 2, args
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and "Traceback" not in err[0], (args, err)
    # audit --plan refuses a bad area before the work
    assert cli.main(["audit", "--map", "s1", str(binary), "--plan", "--area", "5,0,1,6"]) == 2
    err = capfd.readouterr()
    assert "X0 < X1" in err.err and not err.out


def test_study_audit_planned_writes_its_rows(tmp_path, capsys) -> None:
    assert cli.main(["study", "audit-planned", "--samples", "1", "--jobs", "1", "--no-progress",
                     "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "audit-planned.json").read_text())["results"]
    n = len(study.s1_plan(5.0).poses)
    five = d[f"s1-planned:resolve=5cm:poses={n}:shift=5cm"]
    assert five["right_placed"] == 1.0 and five["wrong_moved"] == 0.0 and len(five["plan"]) == n
    assert d[f"s1-planned:resolve=5cm:poses={n}:shift=0cm"]["false_alarm"] == 0.0
    assert (tmp_path / "audit-planned.png").stat().st_size > 10_000
    assert "s1-planned:resolve=5cm" in capsys.readouterr().out


def test_a_compromise_basin_does_not_hold_a_30cm_offset(plan) -> None:
    """Planned survey 71, luminaire 4 off by 30 cm: fitted to the partly found offset, poses settled in a
    compromise that held it 3 cm short and named 1 too; searched again without the found entry they do not."""
    samples = study.planned_survey(SEED, 71, plan)
    truth = samples[0].lum_map
    lid, d = study.fault(SEED, 71, sorted(truth.luminaires), 0.30)
    a = audit_map([s.obs for s in samples], _corrected(truth, {lid: d}))
    assert lid == "4" and a.moved == ["4"] and a.luminaires["4"].placed, {k: v.reason for k, v in a.luminaires.items()}
    assert np.linalg.norm(a.luminaires["4"].offset_m + d) < 0.005


def test_the_plan_shares_p_fa_as_the_audit_does() -> None:
    """The plan's power is for the audit's threshold: p_fa shared over every offset and every outline's radius."""
    from arclight.positioning.survey_plan import audit_tests

    lm = s1_map(0.15)
    assert audit_tests(lm) == 8  # 4 offsets, 4 radii
    point = Luminaire("9", np.array([1.0, 1.0, 2.8]), 0.0)
    assert point.is_point and audit_tests(LuminaireMap({**lm.luminaires, "9": point})) == 9


def test_gains_equal_but_for_rounding_tie_to_the_first_candidate() -> None:
    """Mirror poses' gains differ in their last bits: the heap ranks them equal (the lower index first), so a
    change of summation order does not reorder the plan."""
    from arclight.positioning.survey_plan import _rank

    g = 0.7310585786300049
    assert _rank(g) == _rank(g * (1 + 4e-16)) == _rank(g * (1 - 4e-16))
    assert sorted([(_rank(g * (1 + 4e-16)), 5), (_rank(g), 2)])[0][1] == 2
    assert _rank(g + 1e-6) < _rank(g)  # a real difference still ranks


def test_with_accuracy_is_the_inverse_sum_and_keeps_a_null_space() -> None:
    """(M^-1 + Sigma)^-1 for full information; a direction no pose informs stays uninformed."""
    from arclight.positioning.survey_plan import _with_accuracy

    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    M, Sig = A @ A.T + np.eye(3), np.diag([4e-2, 1e-2, 9e-2])
    assert np.allclose(_with_accuracy(M[None], Sig[None])[0], np.linalg.inv(np.linalg.inv(M) + Sig))
    v = np.array([1.0, 2.0, 0.0]) / np.sqrt(5)
    singular = M - (v @ M @ v) * np.outer(v, v)  # no information along v
    singular = singular - np.outer(singular @ v, v) - np.outer(v, v @ singular) + (v @ singular @ v) * np.outer(v, v)
    out = _with_accuracy(singular[None], Sig[None])[0]
    assert abs(v @ out @ v) < 1e-12 and np.allclose(out, out.T)


def _stated_grid(ids: list[str], blocks: dict, acc: dict) -> tuple[np.ndarray, dict]:
    """`_stated_system`'s D per entry and S per pair (row, column) that shares a pose, every entry tried."""
    from arclight.positioning.survey_plan import _stated_system

    pairs = [(r, j) for r, i in enumerate(ids) for j in ids if j != i and (i, j) in blocks]
    z = np.zeros((len(pairs), 3, 3))
    D, S, _ = _stated_system(ids, pairs, blocks, acc, np.zeros((len(ids), 3, 3)), z)
    return D, {(r, ids.index(j)): S[k] for k, (r, j) in enumerate(pairs)}


def _whole_information(N: np.ndarray, r: int, keep: list[int], free: int | None, sig: float) -> np.ndarray:
    """Entry r's information in the full normal matrix N (3x3 blocks) with the entries `keep` eliminated, each a
    random effect of 1-sigma sig but `free` (no prior): the brute force the plan's elimination is checked by."""
    M = N[3 * r:3 * r + 3, 3 * r:3 * r + 3]
    o = [3 * k + x for k in keep for x in range(3)]
    if not o:
        return M
    prior = np.diag([0.0 if k == free else sig**-2 for k in keep for _ in range(3)])
    return M - N[3 * r:3 * r + 3, o] @ np.linalg.pinv(N[np.ix_(o, o)] + prior) @ N[o, 3 * r:3 * r + 3]


def test_a_stated_map_eliminates_its_partners_as_the_whole_system_does(plan) -> None:
    """On S1 every entry is every other's partner, so the local system is the whole one: entry i's information
    with the others random effects (candidate) and with j free too (ambiguity), against the full normal matrix."""
    from arclight.positioning.survey_plan import map_accuracy

    sig = 0.005
    lm = s1_map(0.15).with_accuracy((sig, sig))
    pp = PlanParams(area_m=study.S1_AREA_M)
    blocks = survey_blocks(S1_CAMERA, lm, plan.poses, pp)
    ids = list(lm.luminaires)
    N = np.block([[blocks.get((a, b), np.zeros((3, 3))) for b in ids] for a in ids])
    D, S = _stated_grid(ids, blocks, map_accuracy(lm))
    for r in range(4):
        for free in [None, *[c for c in range(4) if c != r]]:
            want = _whole_information(N, r, [c for c in range(4) if c != r], free, sig)
            got = D[r] if free is None else S[r, free]
            assert np.allclose(got, want, rtol=1e-9, atol=1e-6 * np.abs(want).max()), (r, free)


def test_the_plans_sigma_is_the_audits_on_a_stated_map() -> None:
    """On a map stating 5 mm, the plan's 1-sigma of each entry's offset (the others random effects) is the one
    the audit reports for a survey at those poses."""
    from arclight.positioning.survey_plan import map_accuracy

    lm = s1_map(0.15).with_accuracy((0.005, 0.005))
    stated = plan_survey(lm, S1_CAMERA, PlanParams(area_m=study.S1_AREA_M, resolve_m=0.08))
    _assert_sigma_is_the_audits(stated.poses, lm, map_accuracy(lm))


def test_a_stated_map_needs_more_poses_and_says_its_limit(tmp_path, capsys) -> None:
    """5 mm stated: 10 cm takes more poses than on the exact map; 3 cm is below what any survey resolves (the
    stated entries hold the frame), so the plan says the limit and what to do, exit 1."""
    exact = plan_survey(s1_map(0.15), S1_CAMERA, PlanParams(area_m=study.S1_AREA_M, resolve_m=0.04))
    stated = plan_survey(s1_map(0.15).with_accuracy((0.005, 0.005)), S1_CAMERA,
                         PlanParams(area_m=study.S1_AREA_M, resolve_m=0.08))
    assert exact.resolved and stated.resolved and len(stated.poses) > len(exact.poses)
    assert all(e.limit_m == 0 for e in exact.entries.values())
    assert all(0.03 < e.limit_m < 0.08 for e in stated.entries.values())
    args = ["plan-survey", "--map", "s1", "--area", "0,0,8,6", "--map-sigma", "5mm", "--resolve-cm", "3"]
    assert cli.main([*args, "--out", str(tmp_path / "plan.json")]) == 1  # the text, and the JSON --json prints
    out = capsys.readouterr().out
    assert "let no survey resolve less than" in out and "measure luminaires 1, 2, 3, 4 better" in out
    assert out.count("the refined map (audit --refined-map) states 1-sigma") == 4
    entries = json.loads((tmp_path / "plan.json").read_text())["entries"]
    assert all(e["limit_m"] > 0.03 and not e["ok"] for e in entries)
    assert all(0.001 < v < 0.005 for e in entries for v in e["refined_sigma_m"])  # the survey measures the map
    assert cli.main([*args[:-4], "--json"]) == 0
    assert all(e["refined_sigma_m"] is None for e in json.loads(capsys.readouterr().out)["entries"])
    assert cli.main([*args[:-4], "--map-sigma", "five"]) == 2
    assert "--map-sigma 'five'" in capsys.readouterr().err


def test_a_stated_maps_limit_scales_with_its_accuracy() -> None:
    """The limit is what the stated accuracies alone leave, so it scales with them: the same multiple of sigma
    from 0.1 mm to 1 m (a fixed repetition of the candidates fell short of "however long" at 0.1 mm)."""
    ratios = []
    for sig in (1e-4, 5e-3, 1.0):
        p = plan_survey(s1_map(0.15).with_accuracy((sig, sig)), S1_CAMERA,
                        PlanParams(area_m=study.S1_AREA_M, resolve_m=10 * sig, max_poses=1))
        ratios += [e.limit_m / sig for e in p.entries.values()]
    assert np.ptp(ratios) < 0.005 * np.mean(ratios) and 6.7 < np.mean(ratios) < 12, ratios  # >= sqrt(lam_req)


def _dense_survey(lm: LuminaireMap, pp: PlanParams) -> dict:
    """The normal blocks of four poses under the dense room's grid, each seeing a few of its twelve entries, so
    that entries have partners' partners (a chain of poses), and its partners' partners' partners."""
    from arclight.positioning.survey_plan import _rotation, rim_points, whole_in_view

    ids, rims = rim_points(lm)
    blocks: dict = {}
    for t, aim in [((0.5, 1.0, 0.8), (2.25, 2.25)), ((6.5, 2.0, 0.8), (4.5, 2.25)),
                   ((3.75, 5.5, 0.4), (3.75, 3.75)), ((1.0, 4.0, 0.8), (2.25, 3.75))]:
        t, aim = np.array(t), np.array([*aim, 3.0])
        R = _rotation(aim - t, np.array([1.0, 0.0, 0.0]))
        seen = whole_in_view(S1_CAMERA, ids, rims, R, t, pp.margin_px)
        assert len(seen) >= 2, seen
        sum_blocks(blocks, pose_blocks(S1_CAMERA, lm, R, t, seen, pp))
    return blocks


@pytest.mark.parametrize("exact", [(), ("D11", "D22")])
def test_a_stated_map_is_one_system_beyond_the_partners(exact) -> None:
    """On a grid, where partners have partners of their own, entry i's information with every stated entry a
    random effect (candidate) and with j free too (ambiguity) is the whole normal matrix's, not a local
    system's; entries that state no accuracy are exact (not eliminated) unless tested or tried."""
    from arclight.positioning.survey_plan import map_accuracy
    from arclight.studies.integrity import dense_map

    sig = 0.005
    lm = dense_map(0.15).with_accuracy((sig, sig))
    lm = LuminaireMap({k: (Luminaire(k, v.centre_m, v.radius_m) if k in exact else v)
                       for k, v in lm.luminaires.items()})
    pp = PlanParams(area_m=(0, 0, 7.5, 6))
    blocks = _dense_survey(lm, pp)
    ids = [i for i in lm.luminaires if (i, i) in blocks]
    n = len(ids)
    assert n >= 8
    N = np.block([[blocks.get((a, b), np.zeros((3, 3))) for b in ids] for a in ids])
    acc = map_accuracy(lm)
    D, S = _stated_grid(ids, blocks, acc)
    tried = 0
    for r, i in enumerate(ids):
        for c in [None, *range(n)]:
            j = None if c is None else ids[c]
            if j == i or (j is not None and (i, j) not in blocks):
                continue
            keep = [k for k, e in enumerate(ids) if e != i and (e in acc or e == j)]
            want = _whole_information(N, r, keep, c, sig)
            got = D[r] if c is None else S[r, c]
            assert np.allclose(got, want, rtol=1e-7, atol=1e-7 * np.abs(want).max()), (i, j)
            tried += 1
    assert tried > 3 * n


def test_a_stated_designs_candidate_update_is_the_new_systems() -> None:
    """A candidate's checks on a stated map come from the design's C updated by Woodbury; they are those of
    the system with the candidate's blocks added and inverted anew (a pose that sees a new entry too)."""
    from arclight.positioning.survey_plan import _Design, _rotation, _Sum, map_accuracy, rim_points, whole_in_view
    from arclight.studies.integrity import dense_map

    lm = dense_map(0.15).with_accuracy((0.005, 0.005))
    pp = PlanParams(area_m=(0, 0, 7.5, 6))
    prior = _dense_survey(lm, pp)
    design = _Design(list(lm.luminaires), prior, pp, 24, map_accuracy(lm))
    ids, rims = rim_points(lm)
    t, aim = np.array([7.2, 0.3, 0.4]), np.array([5.25, 2.25, 3.0])
    R = _rotation(aim - t, np.array([1.0, 0.0, 0.0]))
    seen = whole_in_view(S1_CAMERA, ids, rims, R, t, pp.margin_px)
    extra = pose_blocks(S1_CAMERA, lm, R, t, seen, pp)
    assert len(seen) >= 2 and any((i, i) not in prior for i in seen), seen  # it brings an entry not seen yet
    rows = design._affected(extra)
    got = design._checks(rows, _Sum(design.blocks, extra), extra)
    cols = sorted({b for a in rows for b in design.partners.get(a, ())} | set(seen))
    want = entry_checks(rows, cols, _Sum(design.blocks, extra), design.lam_req, pp, design.accuracy, {})
    for g, w in zip(got, want, strict=True):
        assert g.id == w.id and g.alike == w.alike
        assert np.isclose(g.resolvable_m, w.resolvable_m, rtol=1e-8) or g.resolvable_m == w.resolvable_m
        assert np.allclose(g.sigma_m, w.sigma_m, rtol=1e-8) and np.allclose(g.refined_m, w.refined_m, rtol=1e-8)


@pytest.mark.parametrize("stated", [False, True])
def test_an_entrys_check_is_the_least_told_apart_of_its_partners(stated) -> None:
    """On a grid, what an entry resolves and the entry it is least told apart from are the least over every
    other entry freed in turn in the whole normal matrix (exact: none other eliminated; stated: every stated one
    a random effect), and an entry that shares no pose takes nothing."""
    from arclight.positioning.survey_plan import _with_accuracy, map_accuracy
    from arclight.studies.integrity import dense_map

    sig = 0.005
    lm = dense_map(0.15).with_accuracy((sig, sig)) if stated else dense_map(0.15)
    pp = PlanParams(area_m=(0, 0, 7.5, 6))
    blocks = _dense_survey(lm, pp)
    ids = [i for i in lm.luminaires if (i, i) in blocks]
    n, acc, lam_req = len(ids), map_accuracy(lm), 30.0
    N = np.block([[blocks.get((a, b), np.zeros((3, 3))) for b in ids] for a in ids])
    got = {c.id: c for c in entry_checks(ids, ids, blocks, lam_req, pp, acc)}
    alone = 0
    for r, i in enumerate(ids):
        least, alike = np.inf, None
        for c in [None, *range(n)]:
            if c == r:
                continue
            M = _whole_information(N, r, [k for k in range(n) if k != r and (stated or k == c)], c, sig)
            lam = np.linalg.eigvalsh(_with_accuracy(M[None], acc[i][None])[0] if stated else M)[0]
            if lam < 1e-6 * np.abs(M).max():  # only seen together with j: nothing tells them apart
                lam = 0.0
            if lam < least * (1 - 1e-9):
                least, alike = lam, (None if c is None else ids[c])
        alone += alike is None
        assert got[i].alike == alike, (i, got[i].alike, alike)
        want = np.sqrt(lam_req / least) if least > 0 else np.inf
        assert np.isclose(got[i].resolvable_m, want, rtol=1e-6) or got[i].resolvable_m == want, (i, want)
    assert alone < n  # most entries are least told apart from a partner


@pytest.mark.parametrize("stated", [False, True])
def test_a_plan_is_the_same_on_several_cores(stated) -> None:
    """Worker processes (each owning a share of the candidates, its design replaying every pose taken) give
    the plan that one process gives: the same poses, the same checks."""
    lm = s1_map(0.15).with_accuracy((0.005, 0.005)) if stated else s1_map(0.15)
    pp = PlanParams(area_m=study.S1_AREA_M, resolve_m=0.08 if stated else 0.03)
    one = plan_survey(lm, S1_CAMERA, pp, jobs=1)
    two = plan_survey(lm, S1_CAMERA, pp, jobs=2)
    assert len(one.poses) >= 5 and one.to_dict() == two.to_dict()


def test_the_workers_stream_every_candidates_blocks_in_order() -> None:
    """The limits' pass gets candidate k's own blocks at place k from the worker owning it (chunks dealt in turn),
    as computed and as kept."""
    from arclight.positioning.survey_pool import CHUNK, Pool

    def blocks_of(k: int) -> dict:
        return {(a, b): np.full((3, 3), 10.0 * k + 2 * m + n) for m, a in enumerate("xy") for n, b in enumerate("xy")}

    n = 2 * CHUNK + 57
    with Pool(2, n, blocks_of, lambda limits: None) as pool:
        for _ in range(2):  # computed, then kept
            got = list(pool.all_blocks(lambda m: None))
            assert len(got) == n and all(got[k].keys() == blocks_of(k).keys() for k in range(n))
            assert all(np.array_equal(got[k][key], v) for k in range(n) for key, v in blocks_of(k).items())


def test_a_failing_worker_is_one_error_and_no_process_is_left() -> None:
    """A worker's exception reaches the plan as a WorkerError naming it; the workers are gone after."""
    import multiprocessing as mp

    from arclight.positioning.survey_pool import Pool, WorkerError

    def blocks_of(k: int) -> dict:
        if k == 300:
            raise ValueError("candidate 300 has no blocks")
        return {}

    with pytest.raises(WorkerError, match="ValueError: candidate 300 has no blocks"):
        with Pool(2, 600, blocks_of, lambda limits: None) as pool:
            list(pool.all_blocks(lambda n: None))
    assert not mp.active_children()


def _design(lm: LuminaireMap, pp: PlanParams):  # noqa: ANN202 - (candidates, their blocks, survey_plan._Design)
    """A map's candidates, their normal blocks and an empty design, as `plan_survey` starts them."""
    from arclight.positioning import survey_plan as sp

    cands = sp.candidate_poses(S1_CAMERA, lm, pp)
    B = [sp.pose_blocks(S1_CAMERA, lm, c.R_c_w, c.t_c_w, c.ids, pp) for c in cands]
    ids, acc, n_tests = list(lm.luminaires), sp.map_accuracy(lm), sp.audit_tests(lm)
    return cands, B, sp._Design(ids, {}, pp, n_tests, acc, sp._limits(ids, {}, B, pp, n_tests, acc) if acc else {})


def _s1_design(sigma_mm: float):  # noqa: ANN202 - (map, params, candidates, their blocks, survey_plan._Design)
    """S1's map exact (0) or stating sigma_mm, the plan's parameters for 5 cm, and `_design` of them."""
    lm = s1_map(0.15).with_accuracy((sigma_mm / 1000,) * 2) if sigma_mm else s1_map(0.15)
    pp = PlanParams(area_m=study.S1_AREA_M, resolve_m=0.05)
    return lm, pp, *_design(lm, pp)


def _full_gain(d, b) -> float:  # noqa: ANN001 - survey_plan._Design, Blocks
    """A pose's gain by its definition: every entry's progress with the pose's blocks added, less its progress
    now (no entry left out as far or as at the target)."""
    from arclight.positioning import survey_plan as sp

    rows = sorted(d.ids, key=sp._id_order)
    return sum(sp._progress(c, d.params) - d.progress[c.id] for c in d._checks(rows, sp._Sum(d.blocks, b), b))


def _brute_force_greedy(d, B, each_round=lambda gains, k: None) -> list[int]:  # noqa: ANN001 - _Design, blocks
    """The greedy plan by brute force: every candidate's gain by its definition (`_full_gain`) every round, the
    largest not taken yet (ties to the first) while it beats `_worth`; each_round(gains, k) sees each round's."""
    from arclight.positioning import survey_plan as sp

    want: list[int] = []
    while min(d.progress.values()) < 1.0 and len(want) < len(B):
        gains = [_full_gain(d, b) for b in B]
        k = min((q for q in range(len(B)) if q not in want), key=lambda q: (sp._rank(gains[q]), q))
        each_round(gains, k)
        if gains[k] <= sp._worth(d):
            break
        d.add(B[k])
        want.append(k)
    return want


@pytest.mark.parametrize("sigma_mm", [0.0, 2.0])
def test_the_plan_is_the_greedy_one(sigma_mm) -> None:
    """Each pose taken is the candidate of the largest gain over every candidate evaluated anew (a lazy greedy
    is not: a pose's gain grows once another has named the entries it tells apart, so a stale gain is no bound).
    Exact map and stated; on the exact map the plan re-evaluates only the poses near the one taken."""
    lm, pp, cands, B, d = _s1_design(sigma_mm)
    want = _brute_force_greedy(d, B)
    got = plan_survey(lm, S1_CAMERA, pp).poses
    assert [cands[k].to_dict() for k in want] == [q.to_dict() for q in got] and len(got) >= 4


@pytest.mark.parametrize("sigma_mm", [0.0, 5.0])
def test_a_gain_leaves_out_only_the_entries_it_cannot_move(sigma_mm) -> None:
    """A gain evaluates only the entries short of the target, and those at it that the pose gives a new partner
    (more data adds to an entry's information with the same entries tried): the same gain as every entry's,
    for every candidate, part way through the plan, with entries left out."""
    _, _, _, B, d = _s1_design(sigma_mm)
    taken = 0
    while sum(p >= 1.0 for p in d.progress.values()) < 2:  # greedily, until two entries are at the target
        k = int(np.argmax([d.gain(b) for b in B]))
        d.add(B[k])
        taken += 1
    left_out = 0
    for b in B:
        assert abs(d.gain(b) - _full_gain(d, b)) < 1e-12
        left_out += len(d._open(d._affected(b), b)) < len(d._affected(b))
    assert taken >= 1 and left_out > len(B) // 4, (taken, left_out, len(B))


def test_the_plan_evaluates_only_the_gains_that_can_win(monkeypatch) -> None:
    """A corridor (a pose reaches few entries): the plan is the greedy one (every candidate's gain by its
    definition, every round), yet it evaluates fewer gains: a candidate whose bound (what the rows it reaches still
    miss) is below the best gain found is left, and no bound is ever below its gain."""
    from arclight.positioning import survey_plan as sp

    lums = {str(k): Luminaire(str(k), np.array([1.5 * k, 0.0, 2.8]), 0.15) for k in range(1, 6)}
    lm, pp = LuminaireMap(lums), PlanParams(area_m=(0, -1.0, 9, 1.0))
    cands, B, d = _design(lm, pp)
    below = []

    def bounds_hold(gains: list[float], k: int) -> None:
        bounds = [d.bound(c.ids) for c in cands]
        assert all(u >= v - 1e-12 for u, v in zip(bounds, gains, strict=True))
        below.extend(u < gains[k] for u in bounds)

    want = _brute_force_greedy(d, B, bounds_hold)
    evaluated = []
    local_gains = sp._Local.gains
    monkeypatch.setattr(sp._Local, "gains", lambda self, ks: evaluated.extend(ks) or local_gains(self, ks))
    got = plan_survey(lm, S1_CAMERA, pp).poses
    assert [cands[k].to_dict() for k in want] == [q.to_dict() for q in got] and len(got) >= 3
    assert sum(below) > len(B) // 2 and len(evaluated) < len(B) * len(got), (sum(below), len(evaluated), len(got))


def test_an_entry_no_pose_sees_leaves_the_plan_as_it_was(plan) -> None:
    """A luminaire 30 m away that no candidate sees: the plan is S1's own and stops there (no candidate's bound
    reaches a gain worth a pose: none is evaluated, none taken, rather than max_poses of them); the entry says
    it is not resolved."""
    lums = dict(s1_map(0.15).luminaires)
    lums["9"] = Luminaire("9", np.array([30.0, 3.0, 3.0]), 0.15)
    far = plan_survey(LuminaireMap(lums), S1_CAMERA, plan.params)  # `plan`: S1's own, the same parameters
    assert [q.to_dict() for q in far.poses] == [q.to_dict() for q in plan.poses] and plan.resolved
    assert not far.resolved and not far.entries["9"].ok and far.entries["9"].resolvable_m == np.inf


def test_a_pose_taken_makes_stale_the_gains_two_partners_away() -> None:
    """Entries 0-1-2 in a chain of poses (0 with 1, 1 with 2), a candidate that sees 2 and 3, a pose taken that
    sees 0 alone: entry 1 is tried against 0 and 2, so taking the pose (0 told apart from 1 better) makes the
    pair 1-2 the one that binds, and the candidate (which tells 2 from 1 better) now gains through entry 1
    though it sees nothing the pose does nor its partners: its gain is stale. A far candidate's is not."""
    from arclight.positioning import survey_plan as sp

    eye = np.eye(3)

    def seen_together(a: str, b: str, s: float, c: float) -> dict:
        return {(a, a): s * eye, (b, b): s * eye, (a, b): -c * eye, (b, a): -c * eye}

    prior = seen_together("0", "1", 3000.0, 2500.0)
    sp.sum_blocks(prior, seen_together("1", "2", 3000.0, 1500.0))
    pp = PlanParams(resolve_m=0.05)
    d = sp._Design(["0", "1", "2", "3", "8", "9"], prior, pp, 4, {})
    cand, far = seen_together("2", "3", 3000.0, 1000.0), seen_together("8", "9", 3000.0, 1000.0)
    taken = {("0", "0"): 30000.0 * eye}
    before = d.gain(cand), d.gain(far)
    assert d.progress["1"] < 1.0
    d.add(taken)
    after = d.gain(cand), d.gain(far)  # the set-up does what it says
    assert abs(after[0] - before[0]) > 1e-3 and after[1] == before[1] > 0, (before, after)
    assert sp._stale(d, taken, [{"2", "3"}, {"8", "9"}]) == [0]


def test_a_plan_for_min_rows_sees_only_luminaires_that_span_them() -> None:
    """--min-rows: S2's 3.5 cm luminaires span 77 rows from the floor, under the 112 of a whole beacon; planned
    with 140, every luminaire of every pose spans 140 rows or more (the plan still resolves), and the command's
    note, given for a pose that does not, is gone."""
    from arclight.camera import preset
    from arclight.commands.captures import load_map_arg
    from arclight.commands.plan_survey import _rows_note
    from arclight.positioning.survey_plan import PlannedPose, SurveyPlan, rows_spanned

    model, lm = preset("s2"), load_map_arg("s2")
    cam = model.intrinsics
    floor = PlannedPose(np.array([0.25, 1.2, 0.0]), np.eye(3), np.array([0.25, 1.2, 2.84]), tuple(lm.luminaires))
    assert 70 < min(rows_spanned(cam, lm, floor).values()) < 112
    note = _rows_note(SurveyPlan((floor,), {}, PlanParams()), lm, model)
    assert note is not None and "pose 0: luminaires span 7" in note and "--min-rows 140" in note
    plan = plan_survey(lm, cam, PlanParams(min_rows=140))
    assert plan.resolved and plan.poses
    assert all(min(rows_spanned(cam, lm, q).values()) >= 140 for q in plan.poses)
    assert _rows_note(plan, lm, model) is None
