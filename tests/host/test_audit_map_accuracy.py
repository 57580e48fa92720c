"""The map audit on a map as measured: each entry's stated accuracy (`sigma_mm`, `arclight audit --map-sigma`)
is a random effect the survey's tests integrate out, so an entry is called off only beyond it; the corrected
map states the accuracy the survey placed an entry to."""

import json

import numpy as np
import pytest

from arclight import cli
from arclight.positioning.audit import _corrected, _System, audit_map
from arclight.positioning.map import LuminaireMap, load_map
from arclight.studies.audit import fault, survey
from arclight.studies.integrity import measured_map

SEED, POSES, SIGMA_M = 2, 10, 0.005


def _stating(m: LuminaireMap, sigma_m: float) -> LuminaireMap:
    """Map m with every entry stating sigma_m on both axes."""
    return m.with_accuracy((sigma_m, sigma_m))


def _taped(k: int):  # noqa: ANN202 - (samples, LuminaireMap)
    """Survey k (S1, 10 poses) and its map with every entry off by N(0, 5 mm) per axis."""
    samples = survey(SEED, k, POSES)
    return samples, measured_map(samples[0].lum_map, SIGMA_M, np.random.default_rng([k, 99]))


def test_a_free_offsets_cost_over_its_prior_is_its_estimate_against_estimate_and_prior_covariance() -> None:
    """`_System` with one entry stating Sigma: freeing it removes b^T (C + Sigma)^-1 b^ (b^, C: its estimate and
    covariance with the map exact), chi-square(3) under "within its accuracy"; a fixed value of it is its
    prior's centre; another entry's estimate is conditioned on it; without priors nothing changes."""
    rng = np.random.default_rng(4)
    A = {u: rng.normal(0, 1, (40, 3)) for u in ("a", "b")}
    e = rng.normal(0, 1, 40)
    blocks = {(u, w): A[u].T @ A[w] for u in A for w in A}
    g = {u: A[u].T @ e for u in A}
    exact = _System(blocks, g, float(e @ e), 34)
    Sigma = np.diag([0.3, 0.3, 0.7]) ** 2
    stated = _System(blocks, g, float(e @ e), 34, {"a": np.linalg.inv(Sigma)})
    _, b_hat, C, _ = exact.gain(["a"])
    expected = b_hat @ np.linalg.solve(C + Sigma, b_hat)
    assert stated.cost_with({}, []) - stated.cost_with({}, ["a"]) == pytest.approx(expected, rel=1e-9)
    v = np.array([0.1, -0.2, 0.05])  # set to v: the prior is centred there
    shifted = _System(blocks, {u: g[u] + blocks[(u, "a")] @ v for u in g}, float(e @ e) + 2 * g["a"] @ v
                      + v @ blocks[("a", "a")] @ v, 34, {"a": np.linalg.inv(Sigma)})
    assert stated.cost_with({"a": v}, []) == pytest.approx(shifted.cost_with({}, []), rel=1e-9)
    _, step_b, cov_b, _ = stated.gain(["b"])
    _, _, cov_ab, _ = exact.gain(["a", "b"])
    assert np.all(np.diag(cov_b) < np.diag(cov_ab)[3:])  # a's prior informs b
    assert stated.gain(["a", "b"])[0] > 0 and np.all(np.isfinite(step_b))
    for units in (["a"], ["b"], ["a", "b"]):  # no prior: g^T N^-1 g, as before
        gu, Nu = exact._g(units), exact._normal(units)
        assert exact.gain(units)[0] == pytest.approx(float(gu @ np.linalg.solve(Nu, gu)), rel=1e-12)


def test_a_taped_map_fails_the_audit_unless_it_states_its_accuracy() -> None:
    """Honest survey 0 on a map measured to 5 mm: taken as exact, entries are called off (the survey resolves
    a few mm); stated, every entry is consistent."""
    samples, m = _taped(0)
    obs = [s.obs for s in samples]
    assert not audit_map(obs, m).consistent
    stated = audit_map(obs, _stating(m, SIGMA_M))
    assert stated.consistent, {k: v.reason for k, v in stated.luminaires.items()}


def test_an_entry_moved_5cm_on_a_taped_map_is_still_named_and_placed_and_states_its_placement() -> None:
    """Survey 0 with its fault (5 cm) on top of the 5 mm map, stated: the entry is called moved and placed, and
    the corrected map states the accuracy it was placed to (the larger horizontal 1-sigma, the vertical)."""
    samples, m = _taped(0)
    lid, d = fault(SEED, 0, sorted(m.luminaires), 0.05)
    a = audit_map([s.obs for s in samples], _stating(_corrected(m, {lid: d}), SIGMA_M))
    got = a.luminaires[lid]
    assert a.moved == [lid] and got.placed, {k: v.reason for k, v in a.luminaires.items()}
    assert a.corrected_map[lid].sigma_m == (max(got.sigma_m[0], got.sigma_m[1]), got.sigma_m[2])
    assert all(a.corrected_map[k].sigma_m == (SIGMA_M, SIGMA_M) for k in m.luminaires if k != lid)


def test_cli_map_sigma_and_the_files_sigma_mm(tmp_path, capsys) -> None:
    """`arclight audit`: the taped map taken as exact exits 1; with --map-sigma 5mm, or the map file stating
    sigma_mm 5, it exits 0; a bad --map-sigma is one line and exit 2."""
    samples, m = _taped(0)
    poses = []
    for j, s in enumerate(samples):
        poses.append(tmp_path / f"pose{j}.json")
        poses[-1].write_text(json.dumps(s.obs.to_dict()))
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps(m.to_dict()))
    args = ["audit", "--map", str(mp), *map(str, poses)]
    assert cli.main(args) == 1
    assert cli.main([*args, "--map-sigma", "5mm"]) == 0
    mp.write_text(json.dumps({**m.to_dict(), "sigma_mm": 5}))
    assert cli.main(args) == 0
    capsys.readouterr()
    assert cli.main([*args, "--map-sigma", "five"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--map-sigma 'five'" in err[0]


def test_a_survey_refines_a_taped_map() -> None:
    """On a map stating 5 mm, a settled audit's refined map has every entry at the survey's estimate: nearer
    the truth relative to the others than the tape put it, stating less than 5 mm; none on an exact map, none
    when the survey leaves an entry unsettled."""
    rel_tape, rel_refined = [], []
    for k in range(3):
        samples, m = _taped(k)
        truth = samples[0].lum_map
        a = audit_map([s.obs for s in samples], _stating(m, SIGMA_M))
        assert a.settled and a.refined_map is not None
        for got, out in ((m, rel_tape), (a.refined_map, rel_refined)):
            e = np.array([got[lid].centre_m - truth[lid].centre_m for lid in truth.luminaires])
            out += list(np.linalg.norm(e - e.mean(axis=0), axis=1))  # relative: what a fix sees of the map
        assert all(max(a.refined_map[lid].sigma_m) < SIGMA_M for lid in truth.luminaires)
    assert np.median(rel_refined) < 0.7 * np.median(rel_tape), (np.median(rel_refined), np.median(rel_tape))
    assert audit_map([s.obs for s in samples], truth).refined_map is None  # nothing stated: nothing to refine
    pair = survey(SEED, 2, 10)  # 1 and 3 only seen together: 3 off by 5 cm is ambiguous
    wrong = _stating(_corrected(pair[0].lum_map, {"3": np.array([0.05, 0.0, 0.0])}), SIGMA_M)
    unsettled = audit_map([s.obs for s in pair], wrong)
    assert not unsettled.settled and unsettled.refined_map is None


def test_cli_refined_map(tmp_path, capsys) -> None:
    """`arclight audit --refined-map`: written on a stated map, with what it did; a map that states nothing is
    one line and exit 2 before any work, nothing written."""
    samples, m = _taped(0)
    poses = []
    for j, s in enumerate(samples):
        poses.append(tmp_path / f"pose{j}.json")
        poses[-1].write_text(json.dumps(s.obs.to_dict()))
    mp, out = tmp_path / "map.json", tmp_path / "refined.json"
    mp.write_text(json.dumps(m.to_dict()))
    args = ["audit", "--map", str(mp), *map(str, poses), "--refined-map", str(out)]
    assert cli.main(args) == 2 and not out.exists()
    assert "states no accuracy" in capsys.readouterr().err
    assert cli.main([*args, "--map-sigma", "5mm"]) == 0
    assert f"wrote {out}: 4 entries at the survey's estimate" in capsys.readouterr().out
    refined = load_map(out)
    assert all(max(lum.sigma_m) < SIGMA_M for lum in refined.luminaires.values())


def test_the_study_checks_fresh_fixes_on_the_refined_map(monkeypatch) -> None:
    """`studies.audit`: a settled survey on a stated map counts its deployed fixes on the refined map (entries
    stating the survey's posterior, below 5 mm), its other fresh fixes on the corrected map (the tape's 5 mm)."""
    from arclight.studies import audit as study

    maps = []
    fresh = study._fresh
    monkeypatch.setattr(study, "_fresh", lambda seed, k, lum_map: maps.append(lum_map) or fresh(seed, k, lum_map))
    row = study.evaluate_measured(0, SEED, 0, True)
    assert row["settled"] and len(maps) == 2
    assert all(lum.sigma_m == (SIGMA_M, SIGMA_M) for lum in maps[0].luminaires.values())
    assert all(max(lum.sigma_m) < SIGMA_M for lum in maps[1].luminaires.values())
    assert row["deployed"] == fresh(SEED, 0, maps[1]) and row["deployed_map_err_mm"] > 0
