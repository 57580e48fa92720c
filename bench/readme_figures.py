"""The measured figures of README.md's Status section and of docs/positioning.md's benchmark block, generated
from bench/results/*.json so that they cannot go stale.

    python bench/readme_figures.py            print both blocks
    python bench/readme_figures.py --write    rewrite them between their markers
    python bench/readme_figures.py --check    exit 1 when a block differs from the results (make test runs it)
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"
VECTORS = ROOT / "protocol" / "vectors"
README = ROOT / "README.md"
POSITIONING_DOC = ROOT / "docs" / "positioning.md"
BEGIN, END = "<!-- figures:begin -->", "<!-- figures:end -->"
BENCH_BEGIN, BENCH_END = "<!-- bench:begin -->", "<!-- bench:end -->"
AUDIT_BEGIN, AUDIT_END = "<!-- audit:begin -->", "<!-- audit:end -->"
RADIUS_BEGIN, RADIUS_END = "<!-- audit-radius:begin -->", "<!-- audit-radius:end -->"
MAP_ERROR_BEGIN, MAP_ERROR_END = "<!-- map-error:begin -->", "<!-- map-error:end -->"
COMBINED_BEGIN, COMBINED_END = "<!-- audit-combined:begin -->", "<!-- audit-combined:end -->"
MEASURED_BEGIN, MEASURED_END = "<!-- audit-measured:begin -->", "<!-- audit-measured:end -->"


def _load(name: str) -> dict:
    """One results file; a clear error naming the command that makes it when it is missing."""
    path = RESULTS / name
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SystemExit(f"readme_figures: cannot read {path.relative_to(ROOT)} ({exc}); run `make bench`") from exc


def _n(x: float) -> str:
    """A count with thousands separators."""
    return f"{int(x):,}"


def figures_table() -> str:
    """README's figures: one row per measured figure, each with the JSON it comes from."""
    proto, pos, fw, size = (_load(n) for n in ("protocol.json", "positioning.json", "firmware.json",
                                               "firmware_size.json"))
    vectors = sum(len(json.loads(p.read_text())["cases"]) for p in sorted(VECTORS.glob("*.json")))
    rs = proto["random_streams"]
    uno = size["boards"]["uno"]
    edges = fw["edge_timing"]
    worst = max(r["error_cycles"]["max"] for r in edges)
    rates = sorted({r["rate"] for r in edges})
    dims = sorted({r["dim"] for r in edges})
    seconds = min(r.get("simulated_s", 0) for r in edges)
    fuzz, power, hang = fw["fuzz"], fw["power_fail"], fw["hang"]
    light = fw["light"]
    spec50 = next(s for s in light["spectra"] if s["rate"] == 50000 and s["dim"] == 50)
    spec10 = next(s for s in light["spectra"] if s["rate"] == 10000 and s["dim"] == 50)
    res = pos["results"]
    s1 = {k.split(":")[1]: v for k, v in res.items() if k.startswith("S1:")}
    semi = {k.split(":")[1]: v for k, v in res.items() if k.startswith("S1-semicircle:")}
    rows = [
        ("protocol test vectors (host and firmware)", f"{vectors} cases", "`arclight vectors`; "
         "`tests/firmware/test_native_vectors.py`"),
        ("random 120-chip streams", f"{_n(rs['streams'])} streams, {_n(rs['delimiters'])} delimiter matches, "
         f"{rs['accepted_frames']} frames accepted", "protocol.json"),
        ("flash / RAM (Uno, Nano the same)", f"{_n(uno['flash_bytes'])} / {_n(size['flash_limit_bytes'])} B flash "
         f"({100 * uno['flash_bytes'] / size['flash_limit_bytes']:.1f} %); {uno['ram_bytes']} B static + "
         f"{uno['stack_peak_bytes']} B stack (painted, simavr) = {uno['ram_with_stack_bytes']} / "
         f"{size['ram_limit_bytes']} B", "firmware_size.json (`make firmware`)"),
        ("chip-edge error, console saturated at 115200 baud", f"max {worst} cycles (target ≤ 16) over "
         f"{len(edges)} runs of ≥ {seconds:.0f} simulated s: rates {', '.join(_n(r) for r in rates)} × dim "
         f"{'/'.join(str(d) for d in dims)}; every edge equal to the reference: "
         f"{'yes' if all(r['edges_equal_reference'] for r in edges) else 'NO'}", "firmware.json `edge_timing`"),
        ("light while a hung firmware waits for the watchdog", "; ".join(
            f"dim {h['dim']}: {h['level_min_pct']:.1f}–{h['level_max_pct']:.1f} %" for h in hang)
         + " in 5-ms windows (target ± 2 points)", "firmware.json `hang`"),
        ("flicker (SPEC §1.4)", f"5-ms means within {light['max_deviation_x_rate_over_20000']:.2f} × 20000/r points; "
         f"worst spectral line {spec50['worst_ratio_to_ieee1789_low_risk']:.3f} × IEEE 1789 low-risk limit at "
         f"50 kchips/s, {spec10['worst_ratio_to_ieee1789_low_risk']:.2f} × at 10 kchips/s", "firmware.json `light`"),
        ("console fuzz (simulated board)", f"{_n(fuzz['lines'])} lines, {fuzz['mismatched_replies']} replies "
         f"differing from the reference, light stopped: {'yes' if fuzz['light_stopped'] else 'no'} "
         "(SAVE/LOAD/FACTORY and SETs of rate, dim, mode, freq, pattern, period left out)", "firmware.json `fuzz`"),
        ("resets during SAVE", f"{power['resets']}: {power['old']} old, {power['new']} new, "
         f"{power['corrupt']} corrupt (simavr writes an EEPROM byte at once, not over 3.4 ms)",
         "firmware.json `power_fail`"),
        ("S1 positioning, full contours", f"V-PCA p90 {s1['vpca']['p90_cm']:.1f} cm ({s1['vpca']['failures']} "
         f"no fix); arclight ML p90 {s1['ml']['p90_cm']:.2f} cm, {100 * s1['ml']['share_gt_50cm']:.2f} % over "
         f"50 cm, {s1['ml']['ms_per_fix_median']:.1f} ms median per fix",
         f"positioning.json ({_n(s1['ml']['samples'])} samples)"),
        ("S1 positioning, two semicircles only", f"OA-V-PA p90 {semi['oavpa']['p90_cm']:.1f} cm; ML p90 "
         f"{semi['ml']['p90_cm']:.2f} cm, {100 * semi['ml']['share_gt_50cm']:.2f} % over 50 cm, "
         f"{semi['ml']['ms_per_fix_median']:.1f} ms median per fix", "positioning.json"),
    ]
    rows += _s4_target_rows(proto)
    rows += _v13_rows(proto) + _v13_rows(proto, "s4_v14")
    rows += _timeline_rows(proto) + _timeline_rows(proto, "timeline_sessions_compact")
    rows += _image_rows()
    rows += _integrity_rows()
    rows += _audit_rows()
    out = ["| figure | measured | from `bench/results/` |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    machine = fw.get("machine", "?")
    out.append("")
    out.append(f"Generated by `python bench/readme_figures.py --write` from the JSON of `make bench`; firmware "
               f"figures on {machine}, a machine shared with other jobs.")
    return "\n".join(out)


def _s4_target_rows(proto: dict) -> list[tuple[str, str, str]]:
    """Issue 8's single-capture ID targets on the 1-D row model, one row per schedule (protocol.json)."""
    by_schedule: dict[str, list[dict]] = {}
    for c in proto.get("s4_targets", []):
        by_schedule.setdefault(c["schedule"], []).append(c)
    rows = []
    for name, cells in by_schedule.items():
        parts = "; ".join(f"{c['condition']}, {c['rows']} rows: {100 * c['id_share']:.1f} % "
                          f"(target {100 * c['target']:.0f}, {'met' if c['met'] else 'missed'})" for c in cells)
        rows.append((f"S4 ID from one capture (1-D row model), {name}",
                     f"{parts}; wrong {sum(c['wrong_ids'] for c in cells)}; {cells[0]['captures']} captures a cell",
                     "protocol.json `s4_targets`"))
    return rows


def _v13_rows(proto: dict, key: str = "s4_v13") -> list[tuple[str, str, str]]:
    """Issue 8's record targets on v1.3's record-heavy schedules at the top chip rate (protocol.json `s4_v13`;
    `s4_v14`: with v1.4's compact record)."""
    rows, v13 = [], proto.get(key, [])
    top = max((c["rate"] for c in v13), default=None)
    for name in dict.fromkeys(c["schedule"] for c in v13):
        cells = [c for c in v13 if c["schedule"] == name and c["rate"] == top]
        rec = [c for c in cells if c["part"] == "record"]
        ids = [c for c in cells if c["part"] == "id"]
        at200 = next((c for c in rec if c["rows"] == 200), None)
        rows.append((f"S4 whole record, tiled captures (1-D row model), {name}, {_n(cells[0]['rate'])} chips/s",
                     "p95 " + " / ".join(f"{c['tiled_record_captures_p95']:.0f}" for c in rec) + " captures at "
                     + " / ".join(str(c["rows"]) for c in rec) + " rows (targets ≤ 6 at 140, ≤ 3 at 300); "
                     + (f"record bits per capture at 200 rows {at200['record_bits_per_tiled_capture']} "
                        f"(of {at200.get('record_bits', 200)}) = "
                        f"{100 * at200['record_share_of_row_rate_limit']:.0f} % of the row-rate limit; "
                        if at200 else "")
                     + "ID from one capture " + " / ".join(f"{100 * c['id_share']:.1f} %" for c in ids) + " at "
                     + " / ".join(str(c["rows"]) for c in ids) + " rows; wrong "
                     + str(sum(c.get("wrong_ids", 0) + c.get("wrong_records", 0) for c in cells)),
                     f"protocol.json `{key}` ({rec[0]['trials'] if rec else 0} trials a cell)"))
    return rows


def _timeline_rows(proto: dict, key: str = "timeline_sessions") -> list[tuple[str, str, str]]:
    """Issue 8's stitched-frame safety: phone sessions through the cycle stitcher (protocol.json; the key
    `timeline_sessions_compact`: luminaires sending v1.4's compact record)."""
    t = proto.get(key)
    if not t:
        return []
    compact = ", the compact record (v1.4)" if t.get("record") == "compact" else ""
    return [("wrong frames and records from captures stitched by their times (phone sessions: exact, flipped, "
             f"slipped, random and another luminaire's windows, clocks 0.03-0.5 % off{compact})",
             f"{t['frames_wrong']} wrong frames ({t.get('ids_wrong', 0)} wrong IDs) and {t['records_wrong']} wrong "
             f"records in {_n(t['windows'])} "
             f"windows of {_n(t['sessions'])} sessions ({_n(t['frames_given'])} frames stitched, "
             f"{_n(t['records'])} records; {t['frames_of_the_other_luminaire']} frames"
             + (f" and {t['records_of_the_other_luminaire']} records" if t.get("records_of_the_other_luminaire")
                else "")
             + " of the other luminaire, from its own windows: keeping them out is the tracker's job)",
             f"protocol.json `{key}`")]


def _image_rows() -> list[tuple[str, str, str]]:
    """The image receiver's figures (bench/image_bench.py), when its results are there."""
    if not (RESULTS / "image.json").exists():
        return []
    res = _load("image.json")["results"]
    rows = []
    if "s2" in res:
        cases = res["s2"]["cases"]
        cells = "; ".join(f"{t}°: mean {c['mean_cm']:.2f} cm, {100 * c['failure_share']:.0f} % no fix"
                          for t, c in cases.items())
        wrong = sum(c["wrong_ids"] for c in cases.values())
        rows.append(("S2 end to end from rendered 4160 × 3120 images (map given, IDs from the fringes)",
                     f"{cells} (no fix: too few luminaires identified); wrong IDs {wrong}; paper's hardware "
                     "3.37 / 3.36 / 3.47 cm", f"image.json `s2` ({res['s2']['fixes_per_point']} fix per point)"))
    if "s5" in res:
        s5 = res["s5"]
        rows.append(("S5 frequency-beacon JPEG photos", f"{s5['lamps_identified']} lamps identified in "
                     f"{s5['photos']} photos, {s5['wrong_ids']} wrong, frequency error max "
                     f"{s5['freq_error_max_pct']:.2f} %; position p50 AoA {s5['aoa']['p50_cm']:.2f} cm / p90 "
                     f"{s5['aoa']['p90_cm']:.2f} cm / max {s5['aoa']['max_cm']:.1f} cm "
                     f"({s5['aoa']['failures']} refused), ML p90 "
                     f"{s5['ml_same_observations']['p90_cm']:.2f} cm", "image.json `s5`"))
    if "timing_one_core" in res:
        tm = res["timing_one_core"]
        stat = "min" if "decode_ms_min_known_luminaires" in tm["640x480"] else "median"
        key, label = f"ms_{stat}", f"{stat} of 10"
        if "decode_cpu_ms_median_known_luminaires" in tm["640x480"]:  # CPU time: the one core's cost under load
            key, label = "cpu_ms_median", "the process's CPU time, median of 10"
        a, b = tm["640x480"], tm["4160x3120"]
        longs = (f"; long (geometry) exposures, with the strip fit: {a['long_exposure_decode_cpu_ms_median']:.0f} / "
                 f"{b['long_exposure_decode_cpu_ms_median']:.0f} ms CPU" if "long_exposure_decode_cpu_ms_median" in a
                 else "")
        rows.append(("image decode time per capture, one core",
                     f"fringe captures: 640 × 480: {a[f'decode_{key}_known_luminaires']:.1f} ms "
                     f"({a[f'decode_{key}_new_luminaires']:.1f} ms with the sequence detector); "
                     f"4160 × 3120: {b[f'decode_{key}_known_luminaires']:.0f} ms "
                     f"({b[f'decode_{key}_new_luminaires']:.0f}); {label}; 33 MP JPEG read + decode "
                     f"{tm['33MP_jpeg_read_and_decode_ms']:.0f} ms{longs} (machine under load"
                     + (f" {a['load_average_1min']})" if "load_average_1min" in a else ")"),
                     "image.json `timing_one_core`"))
    if "s1_image" in res:
        s1 = res["s1_image"]
        img, obs = s1["image"], s1["observation_level_same_poses"]
        got = (f"ML p90 {img['p90_cm']:.2f} cm over {img['fixes']} fixes, {100 * img['failure_share']:.0f} % no fix "
               f"(IDs: {img.get('ids_from_fringes', 0)} of {img.get('luminaires_identified', 0)} from the fringes, "
               f"{img.get('wrong_ids_from_fringes', 0)} wrong, the rest given: S1's luminaires span 25–100 rows, a "
               "beacon 120, so IDs come from long bursts folded across the 9 fringe captures)"
               if img["fixes"] else f"no fix in {s1['samples']} samples ({'; '.join(img.get('reasons', []))})")
        rows.append(("S1 rendered at 640 × 480 (S1's room and poses, firmware light, long bursts)",
                     f"{got}; observation level on the same poses: p90 {obs['p90_cm']:.2f} cm",
                     f"image.json `s1_image` ({s1['samples']} samples)"))
    for name, r in res.get("r15_single_luminaire", {}).items():
        if not isinstance(r, dict):
            continue  # a result of the former single-schedule layout
        p95, most = r["record_captures_p95"], r["records_not_whole_after"]
        record = ("record from the site's map (a long-burst cycle is 4 s)" if most <= 1 else
                  f"whole record in {r['records_whole']} of {r['trials']} trials within {most} captures, p95 "
                  f"{'> ' + str(most) if p95 > most else format(p95, '.1f')} captures")
        rate = r.get("rate", 50_000)
        rows.append((f"R = 15 cm luminaire 2–3 m from the S2 camera, burst {r['burst']} chunk {r['chunk']}"
                     + (" record compact" if r.get("record") == "compact" else "")
                     + (f", {rate:,} chips/s" if rate != 50_000 else "")
                     + (", the receiver holding the site's map (SPEC §3.5)" if name.endswith("_map") else ""),
                     f"ID from one capture {100 * r['id_from_one_capture_share']:.1f} % of {r['trials']}; {record}; "
                     f"wrong {r['wrong_ids_or_records']}", f"image.json `r15_single_luminaire.{name}`"))
    for name in ("default", "long_burst"):
        cells = [c for c in res.get("s4_image", {}).get("cells", []) if c["schedule"] == name]
        if not cells:
            continue
        by_rows = sorted({c["rows"] for c in cells})
        share = [statistics.mean(c["id_share"] for c in cells if c["rows"] == r) for r in by_rows]
        worst = [min(c["id_share"] for c in cells if c["rows"] == r) for r in by_rows]
        rows.append((f"S4 on rendered images, {'burst 255 chunk 2' if name == 'long_burst' else 'burst 2 chunk 4'}",
                     "ID from one capture at " + "/".join(map(str, by_rows)) + " rows: " +
                     "/".join(f"{100 * x:.0f}" for x in share) + " % (mean of the conditions; worst " +
                     "/".join(f"{100 * x:.0f}" for x in worst) + " %); wrong " +
                     str(sum(c["wrong_ids"] for c in cells)), "image.json `s4_image`"))
    if "captures_total" in res.get("false_frames", {}):
        f = res["false_frames"]
        rows.append(("wrong frames accepted from region signals of noise, flicker, other lamps and other "
                     "luminaires at low SNR", f"{sum(f['wrong_frames_accepted'].values())} in "
                     f"{f['captures_total']:,} captures ({f['captures_with_sequence_detector']:,} through the "
                     "sequence detector)", "image.json `false_frames`"))
    for key, f in res.items():  # the same captures through a long-burst site's receiver, or reruns of some kinds
        if key.startswith("false_frames_long_burst") and "captures_total" in f:
            rows.append(("wrong frames accepted by a long-burst site's receiver (cut beacons completed, SPEC §3.4), "
                         "the same kinds, luminaires on burst 9-255",
                         f"{sum(f['wrong_frames_accepted'].values())} in {f['captures_total']:,} captures "
                         f"({f['captures_with_sequence_detector']:,} through the sequence detector)",
                         f"image.json `{key}`"))
        elif key == "false_frames_codebook":
            rows.append(("wrong IDs named from the site's map (SPEC §3.5): noise, flicker, square waves, a "
                         "200-luminaire site's light and a neighbouring site's, through the sequence detector",
                         f"{f['named_wrong_total']} of {sum(f['named'].values()):,} named in {f['captures_total']:,} "
                         "captures", f"image.json `{key}`"))
        elif key.startswith("false_frames_") and "captures_total" in f:
            rows.append((f"wrong frames accepted, {', '.join(f['captures'])} kind of the 10^6 run again",
                         f"{sum(f['wrong_frames_accepted'].values())} in {f['captures_total']:,} captures "
                         f"({f['captures_with_sequence_detector']:,} through the sequence detector)",
                         f"image.json `{key}`"))
    if "false_frames_chip_slips" in res:
        f = res["false_frames_chip_slips"]
        rows.append(("wrong frames from single-chip slips (every chip of random luminaires' cycles)",
                     f"{f['wrong_receiver']} in {f['slips']:,} slips ({f['wrong_frame_layer']} without SPEC §2.1's "
                     "overlapping-delimiter rule)", "image.json `false_frames_chip_slips`"))
    if "row_time" in res:
        rows.append(_row_time_row(res["row_time"]))
    if "hand_held" in res:
        rows.extend(_hand_rows(res["hand_held"]))
    for key, flag in (("demo", ""), ("demo_fast_chips", " --rate 72727"),
                      ("demo_compact", " --schedule 0,9,72727,compact")):
        if key not in res:
            continue
        d = res[key]
        cpu = f", {d['max_cpu_s']:.0f} s of CPU" if "max_cpu_s" in d else ""
        recs = f"; {d['records_whole']} records whole from the luminaires" if "records_whole" in d else ""
        rows.append((f"`arclight demo --firmware native{flag}` over seeds", f"{d['fixes']} of {d['seeds']} seeds "
                     f"fix (the others give their reason){recs}; at most {d['max_s']:.0f} s per seed{cpu} (machine "
                     "under load)", f"image.json `{key}`"))
    return rows


def _hand_rows(r: dict) -> list[tuple[str, str, str]]:
    """S2 held by a trembling hand, each way the turns are handled (image.json `hand_held`)."""
    rows = []
    for case, modes in r["cases"].items():
        cells = []
        walking = any(m.startswith("a fix per long exposure") for m in modes)
        if walking:  # the still pose's ways, taken as one pose: one cell for all
            whole = {m: s for m, s in modes.items() if not m.startswith("a fix per long exposure")}
            best = max(s["statuses"].get("ok", 0) + s["statuses"].get("excluded", 0) for s in whole.values())
            n = max(s["fixes"] + s["failures"] for s in whole.values())
            cells.append(f"as one pose, every way of handling the turns: at most {best} of {n} fixes consistent")
            modes = {m: s for m, s in modes.items() if m not in whole}
        for mode, s in modes.items():
            n = s["fixes"] + s["failures"]
            good = s["statuses"].get("ok", 0) + s["statuses"].get("excluded", 0)
            cell = f"{mode}: {good} of {n} fixes consistent"
            if s["fixes"]:
                cell += f", mean {s['mean_cm']:.2f} cm, max {s['max_cm']:.2f} cm"
            if "rate_error_dps_p50" in s:
                cell += (f" (estimated turn rates off by {s['rate_error_dps_p50']:.2f} deg/s median, "
                         f"{s['rate_error_dps_p95']:.2f} p95)")
            if "velocity_error_mps_p50" in s:
                cell += (f" (its velocity off by {100 * s['velocity_error_mps_p50']:.1f} cm/s median, "
                         f"{100 * s['velocity_error_mps_p95']:.1f} p95)")
            cells.append(cell)
        rows.append((f"S2 held by a hand, {case} (16 level test points; 4 pairs + 8 fringe captures)", "; ".join(cells),
                     f"image.json `hand_held` ({r['fixes_per_point']} fix a point)"))
    if "grouping" in r:
        cells = [f"{case}: {g['split']} of {g['bursts']} split (without the turn allowance "
                 f"{g['split_without_turn_allowance']}, into up to {g['poses_max_without_turn_allowance']})"
                 for case, g in r["grouping"].items()]
        rows.append(("those bursts grouped by pose (`group_by_pose`: 0.5 deg, or a 15 deg/s turn in the time "
                     "between captures up to 1 deg)", "; ".join(cells), "image.json `hand_held` `grouping`"))
    return rows


def _row_time_row(r: dict) -> tuple[str, str, str]:
    """`arclight row-time` over true row times and heights (image.json `row_time`)."""
    cases = r["cases"]
    lo, hi = min(r["ratios"]), max(r["ratios"])
    beyond = [c for c in cases if c["ratio"] >= 1.35 and c["measured_row_time_s"] is not None]
    none = sorted({c["ratio"] for c in cases if c["measured_row_time_s"] is None})
    return (f"a phone's row time measured from its fringe captures (`arclight row-time`): S2 by cameras whose rows "
            f"take {lo:g}-{hi:g} x the calibration's 10 us, from {' and '.join(f'{h:g}' for h in r['heights_m'])} m",
            f"measured in {r['measured']} of {r['of']} renders, within {100 * r['abs_rel_error_max']:.3f} % "
            f"(median {100 * r['abs_rel_error_median']:.3f} %); at 1.35-1.5 x the calibration's camera names "
            f"{sum(c['named_nominal'] for c in beyond)} luminaires and the measured one "
            f"{sum(c['named_measured'] for c in beyond)}; none measured where no luminaire spans a whole beacon "
            f"(ratios {', '.join(f'{x:g}' for x in none)} at one height or both)",
            f"image.json `row_time` ({r['seeds']} renders a case)")


def _integrity_rows() -> list[tuple[str, str, str]]:
    """Issue 11's integrity targets and the wrong-radius naming (integrity.json), when that bench has run."""
    if not (RESULTS / "integrity.json").exists():
        return []
    d = _load("integrity.json")
    t, res = d["targets"], d["results"]
    honest = {sc: res[f"{sc}:shift=0cm:ml"] for sc in ("s1", "dense")}
    rows = [("integrity (RAIM) on every fix, `ml`: S1 (two or more luminaires) / the dense room (three or more), one "
             "luminaire's map entry moved 0-100 cm",
             f"honest flagged {100 * honest['s1']['flagged_or_refused']:.2f} / "
             f"{100 * honest['dense']['flagged_or_refused']:.2f} % (target 0.2); moved >= 15 cm flagged or excluded "
             f">= {100 * t['detected_at_15cm_plus_min']:.1f} % (target 99); accepted beyond the protection level "
             f"{100 * t['pl_exceeded_max']:.1f} % at every shift (target 0.1); accepted > 5 cm off at worst "
             f"{100 * t['accepted_gt_5cm_max_s1']:.1f} / {100 * t['accepted_gt_5cm_max_dense']:.1f} % (target 1: "
             + ("met" if t["met"]["accepted_gt_5cm_le_1pct"] else "not met with two luminaires, docs/positioning.md")
             + "); moved 30 cm with three or more: the right one "
             f"excluded {100 * t['dense_30cm_excluded_right']:.0f} %; {t['integrity_ms_median_honest']:.2f} ms "
             "median added per fix", f"integrity.json ({d.get('samples', '?')} samples a shift)")]
    if "radius_faults" in d:
        rf = d["radius_faults"]
        wrong = [v for k, v in rf.items() if ":radius=" in k and abs(float(k.split("=")[1]) - 1) >= 0.05]
        shifts = [v for k, v in rf.items() if ":shift=" in k]
        right = min(v["radius_named_right"] for v in wrong)
        other = max(v["radius_named_other"] for v in wrong)
        called = max(v["radius_named_right"] + v["radius_named_other"] for v in shifts)
        rows.append(("a wrong radius in the map (x 0.8-0.95, 1.05-1.2), S1 and the dense room",
                     f"named as the radius of the right luminaire in >= {100 * right:.1f} % of fixes, another's in "
                     f"{100 * other:.1f} %; a shift (5-30 cm) called a radius in at most {100 * called:.1f} %",
                     f"integrity.json `radius_faults` ({wrong[0]['samples']} samples a case)"))
    if "map_error" in d:
        rows.append(_map_error_row(d["map_error"], d.get("map_error_samples", "?")))
    return rows


def _map_error_row(me: dict, samples: object) -> tuple[str, str, str]:
    """Honest fixes on maps as measured (integrity.json `map_error`): flagged with the map taken as exact and
    with its error declared (`--map-sigma`), per map error, S1 / the dense room."""
    def flagged(sig: int, how: str) -> str:
        return " / ".join(f"{100 * me[f'{sc}:map={sig}mm:{how}:shift=0cm']['flagged_or_refused']:.1f}"
                          for sc in ("s1", "dense"))

    sigmas = sorted({v["map_sigma_mm"] for v in me.values() if v["map_sigma_mm"]})
    text = "; ".join(f"{sig} mm: {flagged(sig, 'undeclared')} % taken as exact, {flagged(sig, 'declared')} % "
                     "declared" for sig in sigmas)
    return ("integrity on a map as measured (every entry off by N(0, sigma) per axis), honest fixes flagged, S1 / "
            "the dense room", f"{text} (`arclight locate --map-sigma`)",
            f"integrity.json `map_error` ({samples} samples a shift, honest 5x)")


def map_error_block() -> str:
    """docs/positioning.md's table of fixes on maps as measured (integrity.json `map_error`)."""
    from arclight.studies.integrity import map_error_table

    d = _load("integrity.json")
    return _table_block(map_error_table(d["map_error"]), d, f"{d['map_error_samples']} samples a case "
                        f"({5 * d['map_error_samples']} honest), seed {d['seed']}", d["wall_s_map-error"])


def _audit_rows() -> list[tuple[str, str, str]]:
    """The map audit's S1 surveys (audit.json), when that bench has run: per survey size, the 5 cm error."""
    if not (RESULTS / "audit.json").exists():
        return []
    d = _load("audit.json")
    res = {k: v for k, v in d["results"].items() if k.startswith("s1:")}
    sizes = sorted({v["poses"] for v in res.values()})
    five = [res[f"s1:poses={k}:shift=5cm"] for k in sizes]
    honest = [res[f"s1:poses={k}:shift=0cm"] for k in sizes]
    fresh = [max(v["fresh_accepted_gt_5cm"] for v in res.values() if v["poses"] == k) for k in sizes]
    single = ""
    if (RESULTS / "integrity.json").exists():
        per_fix = _load("integrity.json")["results"].get("s1:shift=5cm:ml", {}).get("accepted_gt_5cm")
        single = "" if per_fix is None else (f" (single S1 fixes with it: {100 * per_fix:.0f} % "
                                             "accepted > 5 cm off)")
    return [("map audit (`arclight audit`): S1 surveys of " + " / ".join(map(str, sizes)) + " poses, one entry "
             f"5 cm off{single}",
             "right entry named " + " / ".join(f"{100 * v['right_moved']:.0f}" for v in five) + " %, placed "
             + " / ".join(f"{100 * v['right_placed']:.0f}" for v in five) + " % (median error "
             + " / ".join(f"{v['offset_error_mm_median']:.1f}" if v["offset_error_mm_median"] is not None else "-"
                          for v in five) + " mm), ambiguous (a pair only seen together) "
             + " / ".join(f"{100 * v['right_ambiguous']:.0f}" for v in five) + " %; a wrong entry named at most "
             f"{100 * max(v.get('wrong_moved', 0.0) for v in res.values()):.1f} % at any shift; honest maps flagged "
             + " / ".join(f"{100 * v['false_alarm']:.1f}" for v in honest) + " %; fresh fixes on the corrected map "
             "accepted > 5 cm off at most " + " / ".join(f"{100 * x:.1f}" for x in fresh)
             + " % at any shift (0-100 cm)",
             f"audit.json ({d['samples']} surveys a case, honest {d['samples'] * d['honest_factor']})"),
            *_audit_image_rows(d), *_audit_planned_rows(d), *_audit_measured_rows(d), *_rehearsal_rows(d)]


def _singles(v: dict) -> str:
    """A rehearsal case's fringe captures beside the pairs: a number, or those the plan gave each pose."""
    if v["singles"] is not None:
        return str(v["singles"])
    lo, hi = min(v["singles_per_pose"]), max(v["singles_per_pose"])
    return f"the {lo if lo == hi else f'{lo}-{hi}'} the plan gives (`plan-survey --schedule`)"


def _rehearsal_rows(d: dict) -> list[tuple[str, str, str]]:
    """The commissioning survey rehearsed through images (audit.json `rehearsal:`), a row a case."""
    rows = []
    for key, v in d["results"].items():
        if not key.startswith("rehearsal:"):
            continue
        burst, chunk, rate = v["burst_chunk_rate"]
        record = ", compact record" if v.get("record") == "compact" else ""
        site = (f"{'S2' if v['site'] == 's2' else '`' + v['site'] + '`'} (burst {burst} chunk {chunk}, {rate} chips/s"
                f"{record})")
        told = "given" if v["schedule_given"] else "not given"
        photos = (f", as a phone leaves them (JPEG {v['jpeg']} with EXIF, no sidecar)" if v.get("jpeg") else "")
        honest = ("consistent" if v["honest_consistent"] else "not audited" if not v["poses_audited"]
                  else "flagged")
        rows.append((f"survey rehearsed (`plan-survey --min-rows {v['min_rows']}` → `render --plan` → `audit`), "
                     f"{site}, the schedule {told} to the receiver, {v['pairs']} pairs + {_singles(v)} fringe "
                     f"captures a pose{photos}",
                     f"{v['poses']} pose{'s' if v['poses'] != 1 else ''}; {v['named_luminaires']} of "
                     f"{v['planned_luminaires']} planned luminaires "
                     f"named, {v['poses_audited']} pose{'s' if v['poses_audited'] != 1 else ''} audited; "
                     "each entry in turn 5 cm off: named "
                     f"{v['right_named']} of {v['faults']}, placed {v['right_placed']}, a wrong one named "
                     f"{v['wrong_named']}; the honest map {honest}",
                     f"audit.json `{key}`"))
    return rows


def _audit_measured_rows(d: dict) -> list[tuple[str, str, str]]:
    """The audit on a map measured to 5 mm and stating it, from S1's plans for that map (audit.json
    `s1-measured:...:plan=`): one row per plan, with the fresh fixes on the deployed (refined) map."""
    from arclight.studies.audit import MEASURED_PLANNED_KEY, MEASURED_SIGMA_MM

    rows = []
    for resolve, cases, faults, honest in _by_plan(d, MEASURED_PLANNED_KEY, needs="settled"):
        text = ("right entry named " + " / ".join(f"{100 * v['right_moved']:.0f}" for v in faults) + " % at "
                + " / ".join(f"{v['shift_cm']:g}" for v in faults) + " cm (ambiguous "
                + " / ".join(f"{100 * v['right_ambiguous']:.0f}" for v in faults) + " %)")
        if honest:
            text += f"; honest maps flagged {100 * honest[0]['false_alarm']:.1f} % of {honest[0]['surveys']}"
        text += ("; fresh fixes accepted > 5 cm off at most "
                 f"{100 * max(v['fresh_accepted_gt_5cm'] for v in cases):.1f} % on the corrected map, "
                 f"{100 * max(v['settled_fresh_gt_5cm'] for v in cases):.1f} % on the refined map of the settled "
                 f"surveys ({100 * min(v['settled'] for v in cases):.0f}-{100 * max(v['settled'] for v in cases):.0f}"
                 " % of them; its entries "
                 f"{max(v.get('deployed_map_err_mm_median', 0.0) for v in cases):.1f} mm off at most, median)")
        rows.append((f"map audit on a map taped to {MEASURED_SIGMA_MM} mm that states it, from S1's plan for it "
                     f"({resolve:g} cm target, {cases[0]['poses']} poses, the surveyor's pose error)", text,
                     f"audit.json `s1-measured:...:plan=` ({d.get('measured_planned_samples', '?')} surveys a case)"))
    return rows


def _by_plan(d: dict, prefix: str, needs: str | None = None) -> list[tuple[float, list, list, list]]:
    """audit.json's cases under `prefix` (with field `needs`, when given) grouped by their plan's target, the
    smallest first: (target cm, every case, the faulty ones by shift, the honest ones)."""
    plans: dict[float, list[dict]] = {}
    for k, v in d["results"].items():
        if k.startswith(prefix) and (needs is None or needs in v):
            plans.setdefault(v["resolve_cm"], []).append(v)
    return [(resolve, cases, sorted((v for v in cases if v["shift_cm"]), key=lambda v: v["shift_cm"]),
             [v for v in cases if not v["shift_cm"]]) for resolve, cases in sorted(plans.items())]


def _audit_planned_rows(d: dict) -> list[tuple[str, str, str]]:
    """The audit from surveys taken from S1's survey plan (audit.json `s1-planned:`, `s1-image-planned:`), one
    row per plan, when those parts have run."""
    rows = []
    for prefix, what in (("s1-planned:", "S1"), ("s1-image-planned:", "S1-image")):
        for resolve, cases, faults, honest in reversed(_by_plan(d, prefix)):
            err = [v["offset_error_mm_median"] for v in faults if v["offset_error_mm_median"] is not None]
            text = ("right entry named " + " / ".join(f"{100 * v['right_moved']:.0f}" for v in faults) + " %, placed "
                    + " / ".join(f"{100 * v['right_placed']:.0f}" for v in faults) + " % at "
                    + " / ".join(f"{v['shift_cm']:g}" for v in faults) + " cm")
            if err:
                lo, hi = f"{min(err):.1f}", f"{max(err):.1f}"
                text += f" (median error {lo if lo == hi else f'{lo}-{hi}'} mm)"
            text += f"; a wrong entry named at most {100 * max(v['wrong_moved'] for v in faults):.1f} %"
            if honest:
                text += f"; honest maps flagged {100 * honest[0]['false_alarm']:.1f} % of {honest[0]['surveys']}"
            if "fresh_accepted_gt_5cm" in cases[0]:
                text += ("; fresh fixes on the corrected map accepted > 5 cm off at most "
                         f"{100 * max(v['fresh_accepted_gt_5cm'] for v in cases):.2f} % at any shift "
                         f"({cases[0]['fresh_fixes']} a shift)")
            n = faults[0]["surveys"] if faults else "?"
            rows.append((f"map audit from S1's survey plan (`arclight plan-survey`, {resolve:g} cm target): "
                         f"{cases[0]['poses']} planned poses taken with the surveyor's pose error, {what}", text,
                         f"audit.json `{prefix.rstrip(':')}` ({n} surveys a case)"))
    return rows


def _audit_image_rows(d: dict) -> list[tuple[str, str, str]]:
    """The audit on S1 rendered and decoded (audit.json `s1-image:`), when that part has run."""
    img = {v["shift_cm"]: v for k, v in d["results"].items() if k.startswith("s1-image:")}
    faults = [v for sh, v in sorted(img.items()) if sh]
    if not faults:
        return []
    err = [v["offset_error_mm_median"] for v in faults if v["offset_error_mm_median"] is not None]
    text = "right entry named " + " / ".join(f"{100 * v['right_moved']:.0f}" for v in faults) + " %"
    text += ", placed " + " / ".join(f"{100 * v['right_placed']:.0f}" for v in faults) + " %"
    if err:
        lo, hi = f"{min(err):.1f}", f"{max(err):.1f}"
        text += f" (median error {lo if lo == hi else f'{lo}-{hi}'} mm)"
    text += ", ambiguous " + " / ".join(f"{100 * v['right_ambiguous']:.0f}" for v in faults) + " %"
    text += f"; a wrong entry named at most {100 * max(v['wrong_moved'] for v in faults):.0f} %"
    if 0 in img:
        text += f"; honest maps flagged {round(img[0]['surveys'] * img[0]['false_alarm'])} of {img[0]['surveys']}"
    return [(f"map audit on S1 rendered and decoded (S1-image), surveys of {faults[0]['poses']} poses, one entry "
             "off by " + " / ".join(str(v["shift_cm"]) for v in faults) + " cm", text,
             f"audit.json `s1-image` ({d.get('image_surveys', '?')} surveys a case)")]


def audit_block() -> str:
    """docs/positioning.md's map audit table, from audit.json."""
    from arclight.studies.audit import table

    d = _load("audit.json")
    return _table_block(table(d["results"]), d, f"{d['samples']} surveys a case ({d['samples'] * d['honest_factor']} "
                        f"on honest maps), seed {d['seed']}, {d['fresh_fixes_per_survey']} fresh fixes a survey",
                        d["wall_s"])


def audit_radius_block() -> str:
    """docs/positioning.md's table of the audit's radius part (audit.json `s1-radius:`)."""
    from arclight.studies.audit import radius_table

    d = _load("audit.json")
    return _table_block(radius_table(d["results"]), d, f"{d['radius_samples']} surveys a case, seed {d['seed']}, "
                        f"{d['fresh_fixes_per_survey']} fresh fixes a survey", d["wall_s_radius"])


def audit_combined_block() -> str:
    """docs/positioning.md's table of the audit's moved-and-radius part (audit.json `s1-combined:`)."""
    from arclight.studies.audit import combined_table

    d = _load("audit.json")
    return _table_block(combined_table(d["results"]), d, f"{d['combined_samples']} surveys a case, seed {d['seed']}, "
                        f"{d['fresh_fixes_per_survey']} fresh fixes a survey", d["wall_s_combined"])


def audit_measured_block() -> str:
    """docs/positioning.md's table of the audit on a map as measured (audit.json `s1-measured:`)."""
    from arclight.studies.audit import MEASURED_POSES, measured_table

    d = _load("audit.json")
    n = d["measured_samples"]
    what = f"{n} surveys of {MEASURED_POSES} poses a case ({n * d['honest_factor']} on honest maps)"
    wall = d["wall_s_measured"]
    if "measured_planned_samples" in d:
        what += (f"; the plan= rows {d['measured_planned_samples']} surveys a case from S1's plans for the map as it "
                 "states itself")
        wall += d["wall_s_measured_planned"]
    return _table_block(measured_table(d["results"]), d, f"{what}, seed {d['seed']}, {d['fresh_fixes_per_survey']} "
                        "fresh fixes a survey", wall)


def _table_block(table: str, d: dict, what: str, wall_s: float) -> str:
    """A generated table in a code block, then what it holds and how long it took on how many shared cores."""
    return "\n".join(["```", table, "```", f"{what}; {wall_s:.0f} s on {d['machine'].get('cpus', '?')} shared "
                       "cores; generated by `python bench/readme_figures.py --write`."])


def positioning_block() -> str:
    """docs/positioning.md's benchmark block, from positioning.json."""
    pos = _load("positioning.json")
    lines = ["```"]
    for key, v in pos["results"].items():
        lines.append(f"{key:22s} p50 {v['p50_cm']:6.2f}  p90 {v['p90_cm']:6.2f} cm  >50cm {v['share_gt_50cm']:.4f}  "
                     f"fail {v['failures']}  {v['ms_per_fix_median']:.2f} ms  (scene wall {v['wall_s']:.0f} s)")
    lines.append("```")
    lines.append(f"{_n(pos['samples'])} samples per scene, {pos['machine'].get('cpus', '?')} cores (shared), "
                 f"{pos['wall_s']:.0f} s in all; generated by `python bench/readme_figures.py --write`.")
    return "\n".join(lines)


def _replace(text: str, begin: str, end: str, body: str, path: Path) -> str:
    if begin not in text or end not in text:
        raise SystemExit(f"readme_figures: {path.relative_to(ROOT)} has no {begin} ... {end} markers")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def main() -> int:
    """Print, write or check the generated blocks."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="rewrite the blocks in README.md and the doc")
    mode.add_argument("--check", action="store_true", help="exit 1 when a block is not what the results give")
    args = parser.parse_args()
    blocks = [(README, BEGIN, END, figures_table()), (POSITIONING_DOC, BENCH_BEGIN, BENCH_END, positioning_block())]
    if (RESULTS / "integrity.json").exists() and "map_error" in _load("integrity.json"):
        blocks.append((POSITIONING_DOC, MAP_ERROR_BEGIN, MAP_ERROR_END, map_error_block()))
    if (RESULTS / "audit.json").exists():
        blocks.append((POSITIONING_DOC, AUDIT_BEGIN, AUDIT_END, audit_block()))
        if "radius_samples" in _load("audit.json"):
            blocks.append((POSITIONING_DOC, RADIUS_BEGIN, RADIUS_END, audit_radius_block()))
        if "combined_samples" in _load("audit.json"):
            blocks.append((POSITIONING_DOC, COMBINED_BEGIN, COMBINED_END, audit_combined_block()))
        if "measured_samples" in _load("audit.json"):
            blocks.append((POSITIONING_DOC, MEASURED_BEGIN, MEASURED_END, audit_measured_block()))
    stale = []
    for path, begin, end, body in blocks:
        text = path.read_text()
        new = _replace(text, begin, end, body, path)
        if args.write and new != text:
            path.write_text(new)
            print(f"readme_figures: wrote {path.relative_to(ROOT)}")
        elif args.check and new != text:
            stale.append(str(path.relative_to(ROOT)))
        elif not args.write and not args.check:
            print(body + "\n")
    if stale:
        print(f"readme_figures: stale figures in {', '.join(stale)}; run `python bench/readme_figures.py --write`",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
