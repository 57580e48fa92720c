"""A commissioning survey rehearsed end to end: a site's survey plan (`arclight plan-survey`), every planned pose
rendered as the surveyor's captures (as `arclight render --plan` renders them, kept in memory), decoded by the
image receiver with what `arclight audit` gives it (the schedule when told, and then the map's codebook), and
audited against the site's map with each entry in turn moved by 5 cm. Per case: how many of the luminaires the
plan counts on the receiver names, how many poses the audit can use, and how often it names and places the moved
entry. What it shows: whether a plan's poses deliver IDs on that site's schedule (a plan counts whole luminaires;
IDs are read from the rows they span, `PlanParams.min_rows`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arclight.paths import repo_root
from arclight.positioning.audit import AuditParams, _corrected, audit_map
from arclight.positioning.integrity import IMAGE_PARAMS
from arclight.positioning.map import LuminaireMap
from arclight.protocol.settings import Settings
from arclight.receiver.naming import MAX_CAPTURES, PAIRS

FAULT_M = 0.05  # each entry in turn moved by this, in a random horizontal direction


@dataclass(frozen=True)
class Case:
    """One rehearsal: the site (s2, or a layout file under the repository), the plan's --min-rows, whether the
    receiver is given the site's schedule (`arclight audit --schedule`), and the fringe captures a pose beside
    the pairs' (`--singles`)."""

    site: str
    min_rows: int
    schedule_given: bool
    singles: int | None  # None: as many as the plan says the pose needs (`survey_plan.fringe_captures`)
    schedule: tuple[int, int, int, str] | None = None  # burst, chunk, rate, record over the site's own
    jpeg: int | None = None  # the captures as a phone leaves them: JPEG of this quality, EXIF, no sidecar

    @property
    def key(self) -> str:
        """The results key."""
        sent = "" if self.schedule is None else f":sent={','.join(map(str, self.schedule))}"
        photos = "" if self.jpeg is None else f":photos=jpeg{self.jpeg}-exif"
        return (f"rehearsal:site={Path(self.site).name}{sent}:min_rows={self.min_rows}:"
                f"schedule={'given' if self.schedule_given else 'none'}:"
                f"singles={'planned' if self.singles is None else self.singles}{photos}")


LAYOUT = "docs/site-layout.toml"  # S2's grid, on burst 1 chunk 2 at 50 000 chips/s
RECORD_TILES = (0, 9, 72727, "compact")  # SPEC §3.4's schedules for reading records quickly ...
MAPPED_FAST = (1, 6, 72727, "compact")  # ... and for phones that carry the map
CASES = (Case("s2", 0, False, 6), Case("s2", 0, True, 6), Case(LAYOUT, 140, True, 6), Case(LAYOUT, 140, True, 24),
         Case(LAYOUT, 140, True, None), Case(LAYOUT, 140, True, None, RECORD_TILES),
         Case(LAYOUT, 140, True, 3, RECORD_TILES), Case(LAYOUT, 140, True, None, MAPPED_FAST),
         Case(LAYOUT, 140, True, 0, MAPPED_FAST), Case(LAYOUT, 140, True, None, jpeg=90))


def site_settings(site: str, schedule: tuple[int, int, int, str] | None = None) -> list[Settings]:
    """The luminaires as their controllers hold them: S2's (its long bursts), or a layout file's; on `schedule`
    (burst, chunk, rate, record) instead of their own when given."""
    from dataclasses import replace

    from arclight.layout import load_layout
    from arclight.studies.sites import s2_settings

    out = s2_settings() if site == "s2" else [p.settings for p in load_layout(repo_root() / site).luminaires]
    if schedule is None:
        return out
    burst, chunk, rate, record = schedule
    return [replace(s, burst=burst, chunk=chunk, rate=rate, record=record) for s in out]


def run_case(case: Case, seed: int) -> dict:
    """Plan, render, decode and audit one case (`CASES`); its row of results."""
    from arclight.camera import preset
    from arclight.capture.render import Scene
    from arclight.capture.session import CapturePlan, capture_session, receive
    from arclight.positioning.survey_plan import PlanParams, fringe_captures, plan_survey
    from arclight.receiver.codebook import Codebook
    from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams
    from arclight.studies.sites import map_from_settings

    cam, settings = preset("s2"), site_settings(case.site, case.schedule)
    lum_map, rng = map_from_settings(settings), np.random.default_rng(seed)
    t0 = time.perf_counter()
    plan = plan_survey(lum_map, cam.intrinsics, PlanParams(min_rows=case.min_rows))
    plan_s = time.perf_counter() - t0
    scene = Scene.of_settings(settings, lum_map, rng)
    s = settings[0]
    schedule = (s.burst, s.chunk, s.rate, s.record) if case.schedule_given else None
    params = ReceiverParams(schedule=schedule, codebook=Codebook.for_site(lum_map, schedule))
    singles = [case.singles] * len(plan.poses)
    if case.singles is None:
        told = (s.burst, s.chunk, s.rate, s.record)
        singles = [max(0, (n or MAX_CAPTURES) - PAIRS) for n in fringe_captures(plan, lum_map, cam, told, PAIRS)]
    surveys, planned, named = [], 0, 0
    for q, k in zip(plan.poses, singles, strict=True):
        caps = capture_session(cam, scene, q.R_c_w, q.t_c_w, CapturePlan(pairs=PAIRS, singles=k), rng)
        rx = ImageReceiver(params) if case.jpeg is None else _from_photos(cam, caps, case.jpeg, ImageReceiver(params))
        obs, _ = (receive(cam, caps, rx) if case.jpeg is None else rx).observations()
        ids = {lo.id for lo in obs.luminaires}
        planned, named = planned + len(q.ids), named + len(ids & set(q.ids))
        if len(ids) >= 2:
            surveys.append(obs)
    render_s = time.perf_counter() - t0 - plan_s
    return {"poses": len(plan.poses), "plan_resolved": plan.resolved, "planned_luminaires": planned,
            "named_luminaires": named, "named_share": named / planned if planned else 0.0,
            "poses_audited": len(surveys), **_faults(surveys, lum_map, plan, seed), "plan_s": plan_s,
            "render_decode_s": render_s, "seed": seed, "pairs": PAIRS, "burst_chunk_rate": [s.burst, s.chunk, s.rate],
            "record": s.record,
            "singles_per_pose": singles, **vars(case)}


def _from_photos(cam, caps: list, quality: int, rx):  # noqa: ANN001, ANN202 - CameraModel, ImageReceiver
    """The captures written as a phone leaves them (JPEG with EXIF, no sidecar: `capture.session.encode_image`)
    and read back as `arclight audit` reads a folder (`commands.captures.load_captures`) into `rx`."""
    import tempfile

    from arclight.capture.session import encode_image
    from arclight.commands.captures import load_captures

    with tempfile.TemporaryDirectory(prefix="arclight-rehearsal-") as tmp:
        paths = [Path(tmp) / f"photo-{i:03d}.jpg" for i in range(len(caps))]
        for p, r in zip(paths, caps, strict=True):
            p.write_bytes(encode_image(cam, r, quality))
        for c in load_captures(paths, cam):
            rx.add(c)
    return rx


def _faults(surveys: list, lum_map: LuminaireMap, plan, seed: int) -> dict:  # noqa: ANN001 - SurveyPlan
    """Each planned entry in turn moved by FAULT_M: the audit's verdicts on the decoded poses; and the honest map's."""
    params = AuditParams(integrity=IMAGE_PARAMS)
    ids = sorted({i for q in plan.poses for i in q.ids}, key=lambda i: (len(i), i))
    right = placed = wrong = 0
    for k, lid in enumerate(ids):
        a = np.random.default_rng([seed, k, 3]).uniform(0, 2 * np.pi)
        d = FAULT_M * np.array([np.cos(a), np.sin(a), 0.0])
        audit = audit_map(surveys, _corrected(lum_map, {lid: d}), params)
        right += audit.moved == [lid]
        placed += audit.moved == [lid] and bool(audit.luminaires[lid].placed) and float(
            np.linalg.norm(audit.luminaires[lid].offset_m + d)) < 0.01
        wrong += any(m != lid for m in audit.moved)
    honest = audit_map(surveys, lum_map, params)
    return {"faults": len(ids), "right_named": right, "right_placed": placed, "wrong_named": wrong,
            "honest_consistent": bool(honest.consistent and honest.poses_used)}


def run(seed: int = 1, cases: tuple[Case, ...] = CASES) -> dict:
    """Every case's row, keyed `Case.key`."""
    return {c.key: run_case(c, seed) for c in cases}


def table(results: dict) -> str:
    """The rows as a table."""
    head = (f"{'case':90} {'poses':>5} {'named':>11} {'audited':>7} {'5 cm named':>10} {'placed':>6} "
            f"{'wrong':>5} {'honest ok':>9} {'s':>5}")
    lines = [head]
    for key, r in results.items():
        if key.startswith("rehearsal:"):
            lines.append(_row(key[len("rehearsal:"):], r))
    return "\n".join(lines)


def _row(case: str, r: dict) -> str:
    """One case's line of `table`."""
    named = f"{r['named_luminaires']:4d} / {r['planned_luminaires']:4d}"
    faults = f"{r['right_named']:4d} / {r['faults']:3d}"
    return (f"{case:90} {r['poses']:5d} {named} {r['poses_audited']:7d} {faults} {r['right_placed']:6d} "
            f"{r['wrong_named']:5d} {str(r['honest_consistent']):>9} {r['plan_s'] + r['render_decode_s']:5.0f}")
