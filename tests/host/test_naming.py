"""How many fringe captures name a luminaire (`receiver.naming`), and the captures a planned pose needs
(`arclight plan-survey --schedule`): S2's 3.5 cm luminaires from the floor span 77 rows, under a whole beacon's 112.
Given S2's long-burst schedule the receiver folds the cut beacons and names them within one pose's captures; not
given it, never (what the rendered rehearsal shows: `tests/host/test_audit.py`)."""

from __future__ import annotations

import json

import numpy as np

from arclight import cli
from arclight.camera import preset
from arclight.commands.captures import load_map_arg
from arclight.receiver.naming import captures_needed, fringe_frame, named_share
from arclight.studies.sites import s2_settings

SHUTTER = preset("s2").shutter


def test_a_long_burst_site_given_its_schedule_names_77_rows_within_a_pose() -> None:
    s = s2_settings()[4]
    told = named_share(s, 77, SHUTTER, True, captures=9, trials=20)
    assert told[-1] == 1.0 and np.all(np.diff(told) >= 0)
    assert not named_share(s, 77, SHUTTER, False, captures=9, trials=20).any()  # a beacon needs 112 rows
    assert captures_needed(s, 77, SHUTTER, False, captures=9, trials=20) is None


def test_the_fringe_captures_of_a_pose_are_its_pairs_then_the_rest() -> None:
    """As `capture.session` takes them: long, short, long, short, ... then one fringe capture a frame."""
    assert [fringe_frame(k, 3) for k in range(1, 7)] == [1, 3, 5, 6, 7, 8]
    assert [fringe_frame(k, 0) for k in range(1, 4)] == [0, 1, 2]


def test_plan_survey_says_the_captures_a_pose_needs(tmp_path, capsys) -> None:
    """--schedule: each pose gets the fringe captures that name its luminaires (S2's one pose: 77 rows, folded
    long bursts, a few captures), in the text and in the plan file; without it, none is claimed. Without
    --min-rows the plan keeps to the rows the schedule names a luminaire at within MAX_CAPTURES: named there,
    not ROWS_STEP fewer."""
    from arclight.positioning.survey_plan import ROWS_STEP
    from arclight.receiver.codebook import Codebook

    out = tmp_path / "plan.json"
    assert cli.main(["plan-survey", "--map", "s2", "--camera", "s2", "--schedule", "255,2,50000", "--out", str(out),
                     "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    d = json.loads(out.read_text())
    assert d["schedule"] == [255, 2, 50000, "full"] and d["pairs"] == 3
    n = [q["fringe_captures"] for q in d["poses"]]
    assert n and all(isinstance(k, int) and 1 <= k <= 9 for k in n), n
    assert "pose 0: captures: 3 dual-exposure pairs and" in text and "note:" not in text
    rows = d["min_rows"]
    assert f"--min-rows {rows}: on schedule 255,2,50000,full" in text and 77 >= rows >= ROWS_STEP
    book = Codebook.for_site(load_map_arg("s2"), (255, 2, 50000, "full"))
    s = s2_settings()[0]
    assert captures_needed(s, rows, SHUTTER, True, book) is not None
    assert captures_needed(s, rows - ROWS_STEP, SHUTTER, True, book) is None


def test_audit_gives_the_next_poses_their_captures() -> None:
    """`audit --plan --schedule` on an image survey: each next pose's fringe captures, as plan-survey's; none
    without the schedule, or on a map with no controller's luminaire."""
    import argparse

    from arclight.commands.audit import _next_captures
    from arclight.commands.captures import load_map_arg
    from arclight.positioning.survey_plan import PlannedPose, PlanParams, SurveyPlan

    lm = load_map_arg("s2")
    floor = PlannedPose(np.array([0.25, 1.2, 0.0]), np.eye(3), np.array([0.25, 1.2, 2.84]), tuple(lm.luminaires))
    plan = SurveyPlan((floor,), {}, PlanParams())
    told = argparse.Namespace(schedule=(255, 2, 50000, "full"), camera="s2")
    n = _next_captures(told, plan, lm)
    assert n is not None and len(n) == 1 and 1 <= n[0] <= 9
    assert _next_captures(argparse.Namespace(schedule=None, camera="s2"), plan, lm) is None
    assert _next_captures(told, plan, load_map_arg("s5")) is None
