"""Protocol and fringe-decoding benchmark: false accepts (SPEC §2.4) and S4 (rolling-shutter captures).

S4: the share of single captures whose ID decodes against rows spanned (60-600) for row times 10-30 µs,
exposures, dimming 10-90 % and noise, with the threshold decoder alone (`threshold_id_share`, the decoder
before issue 8) and with the capture's timing (sequence detector and cyclic beacons, `id_share`); payload bits
per capture against the row-rate limit; captures to the whole record (p50, p95); wrong IDs and records
accepted; wrong cyclic beacons over every window of many random luminaires' exact chips.
Writes bench/results/protocol.json and bench/results/s4_id_share.png.
Run: `.venv/bin/python bench/protocol_bench.py [--streams N] [--captures N] [--only PART ...]`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from arclight.capture.rolling_shutter import RollingShutter
from arclight.light.waveform import Waveform, reference_waveform
from arclight.protocol import F_CPU
from arclight.protocol.decoder import DecodedFrame, decode_chips, find_delimiters
from arclight.protocol.frames import FrameType, LongFrame, ShortBeacon
from arclight.protocol.record import RecordAssembler
from arclight.protocol.robustness import corrupted_frames, random_streams
from arclight.protocol.schedule import LONG_BURST_MIN, chip_period, cycle_chips
from arclight.protocol.settings import Settings
from arclight.receiver.cyclic import cyclic_beacons
from arclight.receiver.folding import BeaconFold
from arclight.receiver.fringes import CaptureDecode, LuminaireTrack, chip_frames, decode_rows
from arclight.receiver.timeline import CycleStitcher

RESULTS = Path(__file__).resolve().parent / "results"


SITE = Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150)
ROWS = (60, 100, 140, 200, 300, 400, 600)
PEAK_DN = 200.0
# (label, row time s, exposure s, settings changes, noise scale)
CONDITIONS = (
    ("S2 10us rows, t_exp 10us", 10e-6, 10e-6, {}, 1.0),
    ("10us rows, t_exp 20us = t_chip", 10e-6, 20e-6, {}, 1.0),
    ("15us rows, t_exp 10us", 15e-6, 10e-6, {}, 1.0),
    ("20us rows, t_exp 10us", 20e-6, 10e-6, {}, 1.0),
    ("20us rows, t_exp 20us", 20e-6, 20e-6, {}, 1.0),
    ("30us rows, t_exp 10us, rate 25000", 30e-6, 10e-6, {"rate": 25000}, 1.0),
    ("S2, dim 10", 10e-6, 10e-6, {"dim": 10}, 1.0),
    ("S2, dim 90", 10e-6, 10e-6, {"dim": 90}, 1.0),
    ("S2, noise x4", 10e-6, 10e-6, {}, 4.0),
    ("S2, burst 8 chunk 2", 10e-6, 10e-6, {"burst": 8, "chunk": 2}, 1.0),
    ("20us rows, t_exp 20us, burst 8 chunk 2", 20e-6, 20e-6, {"burst": 8, "chunk": 2}, 1.0),
)
# SPEC §3.4's long bursts, for small luminaires (the receiver is told: `long_burst`)
SMALL_SCHEDULES = (("long burst 255 chunk 2", {"burst": 255, "chunk": 2}),
                   ("long burst 64 chunk 8", {"burst": 64, "chunk": 8}))
SMALL_CONDITIONS = ("S2 10us rows, t_exp 10us", "20us rows, t_exp 10us", "20us rows, t_exp 20us",
                    "30us rows, t_exp 10us, rate 25000", "S2, dim 10", "S2, dim 90", "S2, noise x4")
CONDITIONS += tuple((label + ", " + name, t_row, t_exp, {**change, **sched}, noise) for name, sched in SMALL_SCHEDULES
                    for label, t_row, t_exp, change, noise in CONDITIONS if label in SMALL_CONDITIONS)
# The single-capture targets: (label, row time, exposure, rows, share) on the default and the small-
# luminaire schedule (SPEC §3.4), with more captures per cell than the grid.
TARGETS = (("S2 10us rows, t_exp 10us", 10e-6, 10e-6, 140, 0.95), ("S2 10us rows, t_exp 10us", 10e-6, 10e-6, 200, 0.99),
           ("20us rows, t_exp 10us", 20e-6, 10e-6, 140, 0.90), ("20us rows, t_exp 20us", 20e-6, 20e-6, 140, 0.90))
# ... and the shortest non-beacon stretch a long burst has (chunk 1: a 76-chip fragment), for the targets only
SCHEDULES = (("default (burst 2 chunk 4)", {}), *SMALL_SCHEDULES,
             ("long burst 255 chunk 1", {"burst": 255, "chunk": 1}))


def _shutter(t_row: float, t_exp: float, noise: float) -> RollingShutter:
    return RollingShutter(t_row_s=t_row, t_exp_s=t_exp, read_noise_dn=2.0 * noise, photons_per_dn=20.0 / noise ** 2)


def _decode(rs: RollingShutter, w: Waveform, s: Settings, rows: int, rng: np.random.Generator,
            clock_ppm: float = 0.0, t0: float | None = None) -> tuple[CaptureDecode, CaptureDecode]:
    """One capture at a random time (or at `t0`): (threshold decoder alone, with the capture's timing). The
    luminaire's clock runs `clock_ppm` fast against the capture clock, which dates the capture."""
    t0 = rng.uniform(0, 1) if t0 is None else t0
    y = rs.capture(w, t0 * (1 + clock_ppm * 1e-6), rows, PEAK_DN, rng)
    rpc = rs.rows_per_chip(s.rate)
    long_burst = s.burst >= LONG_BURST_MIN  # the receiver is told the site's schedule (SPEC §3.4)
    return (decode_rows(y, rpc, long_burst=long_burst),
            decode_rows(y, rpc, t_exp_s=rs.t_exp_s, t_row_s=rs.t_row_s, t_start_s=t0, long_burst=long_burst))


def _settings(change: dict) -> Settings:
    s = SITE
    for key, value in change.items():
        s = s.with_value(key, value)
    return s


def _payload_bits(d: CaptureDecode) -> int:
    """Payload bits of the distinct frames a capture gave (ID 16 bits, fragment data 8 per byte)."""
    return sum(16 if f.luminaire_id is not None else 8 * (len(f.payload) - 1) for f in d.frames
               if f.luminaire_id is not None or f.frame_type == FrameType.FRAGMENT)


def _wrong(d: CaptureDecode, s: Settings) -> int:
    record = s.location_record().pack()
    bad = len(d.beacon_ids - {s.id})
    for f in d.frames:
        if f.frame_type == FrameType.FRAGMENT and len(f.payload) >= 2:
            bad += _bytes_not_of(f.payload, record)
    return bad


def _bytes_not_of(payload: bytes, record: bytes) -> bool:
    """True if a fragment's record bytes are not the record's at its SEQ's offset (SPEC §3.2)."""
    offset = payload[0] & 0x1F
    return record[offset : offset + len(payload) - 1] != payload[1:]


def s4_id_grid(captures: int, seed: int) -> list[dict]:
    """Share of single captures whose ID decodes (before and after), bits per capture, wrong frames."""
    out = []
    for label, t_row, t_exp, change, noise in tqdm(CONDITIONS, desc="S4 conditions"):
        s = _settings(change)
        w = reference_waveform(s)
        rs = _shutter(t_row, t_exp, noise)
        rng = np.random.default_rng(seed)
        for rows in ROWS:
            old = new = wrong = bits = 0
            for _ in range(captures):
                a, b = _decode(rs, w, s, rows, rng)
                old += s.id in a.beacon_ids
                new += s.id in b.beacon_ids
                wrong += _wrong(a, s) + _wrong(b, s)
                bits += _payload_bits(b)
            out.append({"condition": label, "rows": rows, "rows_per_chip": round(rs.rows_per_chip(s.rate), 3),
                        "t_row_us": t_row * 1e6, "t_exp_us": t_exp * 1e6, "rate": s.rate, "dim": s.dim,
                        "noise_scale": noise, "burst": s.burst, "chunk": s.chunk, "captures": captures,
                        "threshold_id_share": old / captures, "id_share": new / captures, "wrong_frames": wrong,
                        "payload_bits_per_capture": round(bits / captures, 1), "row_rate_limit_bits": rows // 2,
                        "share_of_row_rate_limit": round(bits / captures / (rows // 2), 3)})
    return out


def s4_targets(captures: int, seed: int) -> list[dict]:
    """The issue's single-capture ID targets, each schedule, `captures` captures per cell (wrong IDs too)."""
    out = []
    for name, sched in SCHEDULES:
        s = _settings(sched)
        w = reference_waveform(s)
        for label, t_row, t_exp, rows, target in tqdm(TARGETS, desc=f"S4 targets {name}"):
            rs = _shutter(t_row, t_exp, 1.0)
            rng = np.random.default_rng(seed)
            got = [_decode(rs, w, s, rows, rng)[1] for _ in range(captures)]
            share = sum(s.id in d.beacon_ids for d in got) / captures
            out.append({"schedule": name, "condition": label, "rows": rows, "burst": s.burst, "chunk": s.chunk,
                        "captures": captures, "id_share": share, "target": target, "met": share >= target,
                        "wrong_ids": sum(len(d.beacon_ids - {s.id}) for d in got),
                        "payload_bits_per_capture": round(sum(map(_payload_bits, got)) / captures, 1),
                        "row_rate_limit_bits": rows // 2})
    return out


def s4_records(trials: int, seed: int, max_captures: int, clock_ppm: float = 60.0) -> list[dict]:
    """Captures to the whole record (p50, p95), S2 camera, captures at random times with the luminaire's clock
    `clock_ppm` fast: fragments joined by delimiters alone (`LuminaireTrack()`) and also with the captures
    placed on the cycle by their times (`LuminaireTrack(cycle=...)`, receiver.timeline), on the same captures."""
    out = []
    for change, all_rows in (({}, (140, 200, 300, 400, 600)), ({"burst": 1, "chunk": 8}, (300, 600))):
        s = _settings(change)
        w = reference_waveform(s)
        rs = _shutter(10e-6, 10e-6, 1.0)
        rng = np.random.default_rng(seed)
        for rows in tqdm(all_rows, desc=f"S4 records {change or 'default'}"):
            needed: dict[str, list] = {"delimiters": [], "by_time": []}
            wrong = 0
            for _ in range(trials):
                by_time = CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record)
                tracks = {"delimiters": LuminaireTrack(), "by_time": LuminaireTrack(cycle=by_time)}
                for _ in range(max_captures):
                    if all(tr.record is not None for tr in tracks.values()):
                        break
                    d = _decode(rs, w, s, rows, rng, clock_ppm)[1]
                    for tr in tracks.values():
                        if tr.record is None:
                            tr.add(d)
                for name, tr in tracks.items():
                    wrong += tr.record is not None and tr.record != s.location_record()
                    wrong += tr.luminaire_id not in (None, s.id)
                    needed[name].append(tr.captures if tr.record else None)
            row = {"rows": rows, "burst": s.burst, "chunk": s.chunk, "trials": trials, "clock_ppm": clock_ppm}
            for name, got in needed.items():
                done = [k for k in got if k is not None]
                key = "record_captures" if name == "by_time" else "delimiters_only_captures"
                row[f"{key}_p50"] = float(np.percentile(done, 50)) if done else None
                row[f"{key}_p95"] = float(np.percentile(done, 95)) if done else None
                row[f"{key}_not_in_{max_captures}"] = got.count(None)
            tiled = [_tiled_record(rs, w, s, rows, rng, clock_ppm, max_captures) for _ in range(trials)]
            done = [k for k in tiled if k is not None]
            row["tiled_record_captures_p50"] = float(np.percentile(done, 50)) if done else None
            row["tiled_record_captures_p95"] = float(np.percentile(done, 95)) if done else None
            row[f"tiled_record_captures_not_in_{max_captures}"] = tiled.count(None)
            row["tiling_interval_ms"] = round(1e3 * (_tiling_interval(s, rows) or 1 / 30), 2)
            row["wrong_records_or_ids"] = int(wrong)
            out.append(row)
    return out


FAST_RATE = 72727  # SPEC §1.2 v1.2: the top chip rate (P = 220, 1.375 rows per chip at 10 us rows)
FAST_SCHEDULES = (("default (burst 2 chunk 4)", {}), ("burst 1 chunk 8", {"burst": 1, "chunk": 8}),
                  SMALL_SCHEDULES[1])


def s4_fast(captures: int, trials: int, seed: int, max_captures: int = 250) -> list[dict]:
    """S2 camera (10 us rows, 10 us exposure) at the v1.2 top rate: the ID share of one capture at 140 and 200
    rows, payload bits per capture against the row-rate limit, and the tiled captures to the whole record
    (p50, p95) at 140, 300 and 464 rows, for the default and two small-luminaire schedules; wrong IDs/records."""
    out = []
    rs = _shutter(10e-6, 10e-6, 1.0)
    for name, sched in FAST_SCHEDULES:
        s = _settings({**sched, "rate": FAST_RATE})
        w = reference_waveform(s)
        for rows in (140, 200):
            rng = np.random.default_rng(seed)
            got = [_decode(rs, w, s, rows, rng)[1] for _ in range(captures)]
            bits = sum(map(_payload_bits, got)) / captures
            out.append({"schedule": name, "part": "id", "rate": s.rate, "rows": rows,
                        "rows_per_chip": round(rs.rows_per_chip(s.rate), 3), "captures": captures,
                        "id_share": sum(s.id in d.beacon_ids for d in got) / captures,
                        "wrong_frames": sum(_wrong(d, s) for d in got),
                        "payload_bits_per_capture": round(bits, 1), "row_rate_limit_bits": rows // 2,
                        "share_of_row_rate_limit": round(bits / (rows // 2), 3)})
        for rows in (140, 300, 464):  # 464 / 309 rows: an R = 15 cm luminaire at 2 / 3 m (issue 7's record target)
            rng = np.random.default_rng(seed)
            tiled = [_tiled_record(rs, w, s, rows, rng, 60.0, max_captures) for _ in range(trials)]
            done = [k for k in tiled if k is not None]
            out.append({"schedule": name, "part": "record", "rate": s.rate, "rows": rows, "trials": trials,
                        "tiled_record_captures_p50": float(np.percentile(done, 50)) if done else None,
                        "tiled_record_captures_p95": float(np.percentile(done, 95)) if done else None,
                        f"not_in_{max_captures}_or_wrong": tiled.count(None),
                        "tiling_interval_ms": round(1e3 * (_tiling_interval(s, rows) or 1 / 30), 2)})
    return out


V13_SCHEDULES = (("burst 0 chunk 9", {"burst": 0, "chunk": 9}), ("burst 0 chunk 12", {"burst": 0, "chunk": 12}),
                 ("burst 1 chunk 9", {"burst": 1, "chunk": 9}), ("burst 1 chunk 12", {"burst": 1, "chunk": 12}))
V14_SCHEDULES = tuple((f"{name} compact", {**sched, "record": "compact"}) for name, sched in V13_SCHEDULES
                      if name != "burst 1 chunk 12")  # v1.4: the 18-byte record (SPEC §3.1)


def s4_v13(captures: int, trials: int, seed: int, max_captures: int = 100) -> list[dict]:
    """Protocol v1.3's record-heavy schedules (SPEC §3.3: `burst` 0, `chunk` up to 12) on the S2 camera (10 us
    rows and exposure) at 72 727 and 50 000 chips/s: the ID from one capture at 140 and 200 rows (on `burst` 0
    from fragment 0), payload bits per capture against the row-rate limit (rows / 2) counted from the whole
    frames of one capture and as record bits / tiled captures to the record; tiled captures to the ID and to the
    whole record (p50, p95) at 140, 200 and 300 rows; wrong IDs, frames and records (must be 0)."""
    return _s4_schedules(V13_SCHEDULES, captures, trials, seed, max_captures)


def s4_v14(captures: int, trials: int, seed: int, max_captures: int = 100) -> list[dict]:
    """Protocol v1.4's compact record (SPEC §3.1: 18 bytes, M as an azimuth) on v1.3's record-heavy schedules,
    measured as `s4_v13` is; its record bits are 144 (the same fields less Mz and M's distance from G)."""
    return _s4_schedules(V14_SCHEDULES, captures, trials, seed, max_captures)


S4_CODEBOOK_SCHEDULES = (("burst 0 chunk 9 compact", {"burst": 0, "chunk": 9, "record": "compact"}),
                         ("burst 1 chunk 6 compact", {"burst": 1, "chunk": 6, "record": "compact"}),
                         ("burst 1 chunk 9 compact", {"burst": 1, "chunk": 9, "record": "compact"}))


def s4_codebook(captures: int, seed: int) -> list[dict]:
    """Single captures at 72 727 chips/s (S2 camera, 10 us rows and exposure, dim 50): the ID from the frames
    alone (beacons, fragment 0 on `burst` 0) and with the site's map (SPEC §3.5: a 200-luminaire grid site, this
    luminaire among them, `receiver.codebook`), at 140 / 200 / 300 rows."""
    from arclight.receiver.codebook import Codebook
    from arclight.studies.sites import grid_site

    rs = _shutter(10e-6, 10e-6, 1.0)
    out = []
    for name, sched in S4_CODEBOOK_SCHEDULES:
        s = _settings({**sched, "rate": FAST_RATE})
        book = Codebook(grid_site(s))
        w = reference_waveform(s)
        for rows in (140, 200, 300):
            rng = np.random.default_rng(seed)
            got = [_decode(rs, w, s, rows, rng)[1] for _ in range(captures)]
            frames = [d.record_only_ids if s.burst == 0 else d.beacon_ids for d in got]
            named = [book.identify(d.chip_values) if d.chip_values else None for d in got]
            out.append({"schedule": name, "rate": FAST_RATE, "rows": rows, "captures": captures,
                        "id_share_frames": sum(s.id in i for i in frames) / captures,
                        "id_share_with_map": sum(s.id in i or n == s.id for i, n in zip(frames, named, strict=True))
                        / captures,
                        "wrong_ids": sum(len(i - {s.id}) for i in frames) + sum(n not in (None, s.id) for n in named)})
    return out


def _s4_schedules(schedules: tuple, captures: int, trials: int, seed: int, max_captures: int) -> list[dict]:
    """`s4_v13`'s cells for each (name, settings change) of `schedules`."""
    out = []
    rs = _shutter(10e-6, 10e-6, 1.0)
    for name, sched in schedules:
        for rate in (FAST_RATE, 50_000):
            s = _settings({**sched, "rate": rate})
            w = reference_waveform(s)
            record_bits = 8 * len(s.location_record().pack())  # 200, or 144 compact
            for rows in (140, 200):
                rng = np.random.default_rng(seed)
                got = [_decode(rs, w, s, rows, rng)[1] for _ in range(captures)]
                ids = [d.record_only_ids if s.burst == 0 else d.beacon_ids for d in got]
                bits = sum(map(_payload_bits, got)) / captures
                out.append({"schedule": name, "part": "id", "rate": rate, "rows": rows,
                            "rows_per_chip": round(rs.rows_per_chip(rate), 3), "captures": captures,
                            "cycle_chips": len(cycle_chips(s)), "id_share": sum(s.id in i for i in ids) / captures,
                            "wrong_ids": sum(len(i - {s.id}) for i in ids),
                            "wrong_frames": sum(_wrong(d, s) for d in got),
                            "payload_bits_per_capture": round(bits, 1), "row_rate_limit_bits": rows // 2,
                            "share_of_row_rate_limit": round(bits / (rows // 2), 3)})
            for rows in (140, 200, 300):
                rng = np.random.default_rng(seed)
                runs = [_tiled_run(rs, w, s, rows, rng, 60.0, max_captures) for _ in range(trials)]
                rec = [r["record"] for r in runs if r["record"] is not None]
                to_id = [r["id"] for r in runs if r["id"] is not None]
                row = {"schedule": name, "part": "record", "rate": rate, "rows": rows, "trials": trials,
                       "cycle_chips": len(cycle_chips(s)),
                       "tiled_id_captures_p50": _pct(to_id, 50), "tiled_id_captures_p95": _pct(to_id, 95),
                       "tiled_record_captures_p50": _pct(rec, 50), "tiled_record_captures_p95": _pct(rec, 95),
                       "tiled_record_captures_mean": round(float(np.mean(rec)), 2) if rec else None,
                       f"records_not_in_{max_captures}": trials - len(rec),
                       "wrong_ids": sum(r["wrong_ids"] for r in runs),
                       "wrong_records": sum(r["wrong_record"] for r in runs),
                       "tiling_interval_ms": round(1e3 * (_tiling_interval(s, rows) or 1 / 30), 2),
                       "row_rate_limit_bits": rows // 2}
                if rec:
                    row["record_bits"] = record_bits
                    row["record_bits_per_tiled_capture"] = round(record_bits / float(np.mean(rec)), 1)
                    row["record_share_of_row_rate_limit"] = round(record_bits / float(np.mean(rec)) / (rows // 2), 3)
                out.append(row)
    return out


def _pct(values: list, q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _tiled_run(rs: RollingShutter, w: Waveform, s: Settings, rows: int, rng: np.random.Generator,
               clock_ppm: float, max_captures: int) -> dict:
    """One luminaire's captures, each a tiling frame interval after the last (capture.session), until its record
    is whole: the captures to its first ID and to the record, and whether either was wrong."""
    tr = LuminaireTrack(cycle=CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record))
    dt = _tiling_interval(s, rows, rs.t_row_s) or 1 / 30
    t = rng.uniform(0, 1)
    first_id, wrong_ids = None, 0
    for _ in range(max_captures):
        tr.add(_decode(rs, w, s, rows, rng, clock_ppm, t)[1])
        wrong_ids += len(set(tr.ids) - {s.id})
        if first_id is None and tr.luminaire_id is not None:
            first_id = tr.captures
        if tr.record is not None:
            break
        t += dt
    wrong_record = tr.record is not None and tr.record != s.location_record()
    return {"id": first_id, "record": tr.captures if tr.record is not None and not wrong_record else None,
            "wrong_ids": int(wrong_ids > 0), "wrong_record": int(wrong_record)}


def _tiling_interval(s: Settings, rows: int, t_row_s: float = 10e-6) -> float | None:
    from arclight.capture.session import tiling_frame_interval

    cycle = CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record)
    return tiling_frame_interval(cycle.cycle, 1 / cycle.chip_period_s, rows * t_row_s / cycle.chip_period_s, 1 / 30)


def _tiled_record(rs: RollingShutter, w: Waveform, s: Settings, rows: int, rng: np.random.Generator,
                  clock_ppm: float, max_captures: int) -> int | None:
    """Captures to the whole record when each comes a tiling frame interval after the last (capture.session):
    consecutive windows meet with a seam instead of revisiting the cycle as 30 fps does. None: wrong or none."""
    return _tiled_run(rs, w, s, rows, rng, clock_ppm, max_captures)["record"]


def timeline_false_accepts(luminaires: int, windows: int, seed: int) -> dict:
    """Random luminaires' exact chips through dated windows (60-160 chips at random times in 2 s, the clock
    ±150 ppm off, the chip phase ±0.1 chip, chips flipped at 0 or 1 %) into the cycle stitcher: frames it
    gave and records assembled from them, right and wrong."""
    rng = np.random.default_rng(seed)
    given = given_wrong = records = records_wrong = 0
    for k in tqdm(range(luminaires), desc="stitched by time, exact chips"):
        s = _random_site(rng)
        if k % 4 == 3:
            s = s.with_value("burst", int(rng.integers(LONG_BURST_MIN, 256)))
        record = s.location_record().pack()
        chips = np.array(cycle_chips(s), dtype=np.uint8)
        period = 20e-6 * (1 + rng.uniform(-150, 150) * 1e-6)
        flip = 0.01 if k % 2 else 0.0
        stitcher = CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record)
        assembler = RecordAssembler()
        for _ in range(windows):
            n, length = int(rng.integers(0, 100_000)), int(rng.integers(60, 161))
            window = chips[(n + np.arange(length)) % chips.size] ^ (rng.random(length) < flip)
            t = (n + rng.uniform(-0.1, 0.1)) * period
            for f in stitcher.add(t, tuple(window.tolist())):
                given += 1
                if f.luminaire_id is not None:
                    given_wrong += f.luminaire_id != s.id
                    continue
                given_wrong += _bytes_not_of(f.payload, record)
                got = assembler.add(f.payload)
                if got is not None:
                    records += 1
                    records_wrong += got != s.location_record()
                    assembler = RecordAssembler()
    return {"luminaires": luminaires, "windows": luminaires * windows, "frames_given": given,
            "frames_given_wrong": given_wrong, "records_from_stitched_frames": records, "records_wrong": records_wrong}


def v13_false_accepts(luminaires: int, windows: int, seed: int, record: str = "full") -> dict:
    """Random luminaires on v1.3's schedules (half `burst` 0, the record-only one, half `burst` 1, `chunk` 1..12,
    50 000 or 72 727 chips/s), exact chips through dated windows (60-300 chips at random times in 2 s, the clock
    ±150 ppm off, the chip phase ±0.1 chip, chips flipped at 0 or 1 %) into the receiver's track told the
    schedule (`LuminaireTrack(cycle=...)`: fragment 0 gives the ID on `burst` 0): IDs and records, right and
    wrong. `record`: the record they send (v1.4: `compact`)."""
    rng = np.random.default_rng(seed)
    ids = ids_wrong = frames_wrong = records = records_wrong = 0
    for k in tqdm(range(luminaires), desc=f"v1.3 schedules through the track, exact chips, record {record}"):
        s = _random_site(rng).with_value("burst", k % 2).with_value("chunk", int(rng.integers(1, 13)))
        s = s.with_value("record", record)
        s = s.with_value("rate", FAST_RATE if k % 4 >= 2 else 50_000)
        if s.burst == 0 and s.chunk == 1:
            s = s.with_value("chunk", 2)  # the ID whole in fragment 0 (chunk 1 gives it only with the record)
        chips = np.array(cycle_chips(s), dtype=np.uint8)
        period = chip_period(s.rate) / 16e6 * (1 + rng.uniform(-150, 150) * 1e-6)
        flip = 0.01 if k % 8 >= 4 else 0.0
        track = LuminaireTrack(cycle=CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record))
        span = int(2.0 / period)
        for _ in range(windows):
            n, length = int(rng.integers(0, span)), int(rng.integers(60, 301))
            window = chips[(n + np.arange(length)) % chips.size] ^ (rng.random(length) < flip)
            values = tuple(int(c) for c in window)
            decoded = CaptureDecode(tuple(chip_frames(list(values))), length, values,
                                    (n + rng.uniform(-0.1, 0.1)) * period)
            frames_wrong += _wrong(decoded, s)
            before = track.record
            track.add(decoded)
            if track.record is not None and track.record is not before:
                records += 1
                records_wrong += track.record != s.location_record()
        ids += sum(track.ids.values())
        ids_wrong += sum(v for i, v in track.ids.items() if i != s.id)
    return {"luminaires": luminaires, "windows": luminaires * windows, "record": record, "ids_given": ids,
            "ids_wrong": ids_wrong, "single_window_frames_wrong": frames_wrong, "records_assembled": records,
            "records_wrong": records_wrong}


CODEBOOK_SCHEDULES = ((0, 9, "compact"), (1, 9, "compact"), (0, 12, "compact"), (1, 4, "compact"), (1, 9, "full"),
                      (2, 4, "full"))  # (burst, chunk, record) of the sites whose maps the receiver holds
CODEBOOK_KINDS = ("own light, exact", "own light, chips wrong", "outside the map", "reprovisioned ID", "moved",
                  "random chips", "manchester noise", "square wave")


def _codebook_transmitter(kind: str, site: list[Settings], rng: np.random.Generator) -> Settings | None:
    """Who sends the light of one window kind (None: no luminaire): a map luminaire, a neighbouring site's, a
    map luminaire's place with an ID the map does not hold, a map luminaire moved 1-200 mm in x or y."""
    s = site[int(rng.integers(len(site)))]
    if kind == "outside the map":  # the next room's ceiling: the same luminaires, offset by half the pitch
        return s.with_value("id", s.id + 20_000).with_value("gx", s.gx + 600).with_value("mx", s.mx + 600) \
            .with_value("gy", s.gy + 600).with_value("my", s.my + 600)
    if kind == "reprovisioned ID":
        return s.with_value("id", s.id ^ (1 << int(rng.integers(9, 16))))  # one bit: 101 -> 613 .. 32869
    if kind == "moved":
        axis, d = ("gx", "mx") if rng.random() < 0.5 else ("gy", "my"), int(rng.integers(1, 201))
        return s.with_value(axis[0], getattr(s, axis[0]) + d).with_value(axis[1], getattr(s, axis[1]) + d)
    return s if kind.startswith("own") else None


def _codebook_window(kind: str, chips: np.ndarray | None, n: int, rng: np.random.Generator) -> np.ndarray:
    """n chips of one window of that kind."""
    if chips is not None:
        w = np.tile(chips, 2 + n // chips.size)[(p := int(rng.integers(chips.size))) : p + n].copy()
        if kind == "own light, chips wrong":
            if rng.random() < 0.5:
                w[rng.integers(0, n, int(rng.integers(1, 5)))] ^= 1
            else:  # a chip lost or gained (a run-length slip)
                k = int(rng.integers(8, n - 8))
                w = np.concatenate([w[:k], w[k + 1 :]]) if rng.random() < 0.5 else np.insert(w, k, w[k])
        return w
    if kind == "random chips":
        return rng.integers(0, 2, n).astype(np.uint8)
    if kind == "manchester noise":
        return (rng.integers(0, 2, n // 2 + 1)[:, None] == np.array([0, 1])).reshape(-1)[:n].astype(np.uint8)
    half = int(rng.integers(1, 9))  # a square wave of 2-16 chips a period, any phase
    return (((np.arange(n) + int(rng.integers(2 * half))) // half) % 2).astype(np.uint8)


def codebook_false_accepts(windows: int, seed: int) -> dict:
    """Map-aided identification (SPEC §3.5) on exact chips: windows of 92-400 chips of each CODEBOOK_KINDS kind,
    the receiver holding a 200-luminaire grid site's map (`studies.sites.grid_site`, 1.2 m apart) for each of
    CODEBOOK_SCHEDULES: windows named, and named wrong (any name but the transmitter's own ID)."""
    from arclight.loopback import site as demo_site
    from arclight.receiver.codebook import Codebook, luminaire_cycle
    from arclight.studies.sites import grid_site

    rng = np.random.default_rng(seed)
    per = windows // (len(CODEBOOK_SCHEDULES) * len(CODEBOOK_KINDS))
    out: dict = {"windows": 0, "named": {}, "named_wrong": {}, "by_schedule": {}}
    with tqdm(total=per * len(CODEBOOK_SCHEDULES) * len(CODEBOOK_KINDS), desc="map-aided IDs, exact chips") as bar:
        for burst, chunk, record in CODEBOOK_SCHEDULES:
            site = grid_site(demo_site()[0].with_value("burst", burst).with_value("chunk", chunk)
                             .with_value("record", record))
            book = Codebook(site)
            cell = {}
            for kind in CODEBOOK_KINDS:
                named = wrong = 0
                sender, chips = None, None
                for i in range(per):
                    if i % 20 == 0:  # a new transmitter every 20 windows
                        sender = _codebook_transmitter(kind, site, rng)
                        chips = luminaire_cycle(sender)[0] if sender is not None else None
                    got = book.identify(_codebook_window(kind, chips, int(rng.integers(92, 401)), rng))
                    named += got is not None
                    wrong += got is not None and (sender is None or got != sender.id)
                    bar.update()
                cell[kind] = {"windows": per, "named": named, "named_wrong": wrong}
                out["named"][kind] = out["named"].get(kind, 0) + named
                out["named_wrong"][kind] = out["named_wrong"].get(kind, 0) + wrong
                out["windows"] += per
            out["by_schedule"][f"burst {burst} chunk {chunk} record {record}"] = cell
    out["named_wrong_total"] = sum(out["named_wrong"].values())
    out["note"] = ("windows of 92-400 chips at random cycle starts; own light exact, or 1-4 chips flipped, or one "
                   "chip lost or gained; outside the map: a neighbouring grid offset 0.6 m in x and y, IDs + 20000; "
                   "reprovisioned: a map luminaire's place with one ID bit changed; moved: a map luminaire 1-200 "
                   "mm off in x or y (its own ID is the right name); noise: random chips, random Manchester bits, "
                   "square waves of 2-16 chips a period")
    return out


SESSION_KINDS = ("exact", "flips 1 %", "flips 3 %", "chip slips", "another luminaire's windows", "random windows",
                 "clock 0.03-0.5 % off")  # the last: a ceramic resonator, not a crystal (the Uno R3's): within the
# stitcher's ±0.6 % search since session 7 (beyond its ±200 ppm before)


def _window_at(chips: np.ndarray, t: float, t0: float, period: float, length: int,
               rng: np.random.Generator) -> tuple[float, np.ndarray]:
    """The window of `length` chips a capture starting at time t sees of a cycle started at t0 (chip period
    `period`): its first whole chip's time (dated within ±0.1 chip, as the sequence detector dates it) and chips."""
    n = int(np.ceil((t - t0) / period))
    return t0 + (n + rng.uniform(-0.1, 0.1)) * period, chips[(n + np.arange(length)) % chips.size]


def _session_windows(kind: str, a: np.ndarray, b: np.ndarray, period: float, rng: np.random.Generator
                     ) -> list[tuple[float, np.ndarray, bool]]:
    """One phone session's dated windows onto luminaire A's cycle `a` (2-40 captures a frame interval of
    20-50 ms apart with 0.1 ms jitter, 30-200 chips each), spoilt as `kind` says; `b` is another luminaire's
    cycle of the same schedule (same length), for windows a tracker wrongly gave to A (flagged True)."""
    frame, t0a, t0b = rng.uniform(0.02, 0.05), rng.uniform(0, 1), rng.uniform(0, 1)
    period_b = period * (1 + rng.uniform(-150, 150) * 1e-6)
    out = []
    for k in range(int(rng.integers(2, 41))):
        t, length = 2.0 + k * frame + rng.normal(0, 1e-4), int(rng.integers(30, 201))
        foreign = kind == "another luminaire's windows" and rng.random() < 0.3
        ts, w = _window_at(b if foreign else a, t, t0b if foreign else t0a, period_b if foreign else period,
                           length, rng)
        w = w.copy()
        if kind.startswith("flips"):
            w ^= (rng.random(length) < (0.01 if "1 %" in kind else 0.03)).astype(np.uint8)
        elif kind == "chip slips" and rng.random() < 0.3:  # a chip lost or doubled where a run was misread
            i = int(rng.integers(1, length - 1))
            w = np.delete(w, i) if rng.random() < 0.5 else np.insert(w, i, w[i])
        elif kind == "random windows" and rng.random() < 0.3:
            w = rng.integers(0, 2, length).astype(np.uint8)
        out.append((ts, w, foreign))
    return out


def _not_of(f: DecodedFrame, lid: int, record: bytes) -> bool:
    """True if frame f is not luminaire `lid`'s: another ID, or fragment bytes not those of its record."""
    if f.luminaire_id is not None:
        return f.luminaire_id != lid
    if f.frame_type != FrameType.FRAGMENT or len(f.payload) < 2:
        return True
    return _bytes_not_of(f.payload, record)


def _session(j: int, seed: int, record: str = "full") -> tuple[str, dict, list[dict]]:
    """Phone session j (its own generator, so any session can be rerun alone): its kind, counts, wrong frames.
    `record`: the record both luminaires send (v1.4: `compact`)."""
    rng = np.random.default_rng([seed, j])
    kind = SESSION_KINDS[j % len(SESSION_KINDS)]
    s = _random_site(rng).with_value("rate", int(rng.choice([10000, 20000, 50000, 62500, 72727])))
    s = s.with_value("record", record)
    if j % 4 == 3:
        s = s.with_value("burst", int(rng.integers(LONG_BURST_MIN, 256)))
    elif j % 8 == 1:  # v1.3's record-only schedule: fragment 0 is the ID
        s = s.with_value("burst", 0).with_value("chunk", int(rng.integers(2, 13)))
    other = _random_site(rng).with_value("burst", s.burst).with_value("chunk", s.chunk).with_value("rate", s.rate)
    other = other.with_value("record", record)
    a, b = (np.array(cycle_chips(x), dtype=np.uint8) for x in (s, other))
    record, other_record = s.location_record().pack(), other.location_record().pack()
    period = chip_period(s.rate) / F_CPU * (1 + rng.uniform(-150, 150) * 1e-6)
    if kind.startswith("clock"):
        period *= 1 + rng.choice([-1, 1]) * rng.uniform(3e-4, 5e-3)
    stitcher, assembler = CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record), RecordAssembler()
    c = dict.fromkeys(("windows", "frames_given", "frames_wrong", "ids_wrong", "frames_of_the_other_luminaire",
                       "records", "records_wrong", "records_of_the_other_luminaire"), 0)
    wrong = []
    for ts, w, foreign in _session_windows(kind, a, b, period, rng):
        c["windows"] += 1
        chips = tuple(w.tolist())
        stitched = stitcher.add(ts, chips)
        c["frames_given"] += len(stitched)
        alien = [f for f in stitched if _not_of(f, s.id, record)]
        theirs = [f for f in alien if not _not_of(f, other.id, other_record)]  # B's own, from B's windows
        c["frames_of_the_other_luminaire"] += len(theirs)
        c["frames_wrong"] += len(alien) - len(theirs)
        c["ids_wrong"] += sum(f not in theirs and (f.luminaire_id is not None or (
            s.burst == 0 and f.payload[:1] == b"\x00" and (f.frame_type, f.payload, f.short) not in stitcher.weak))
            for f in alien)  # beacons, and on a record-only site fragment 0 unless stitched weakly (no ID then)
        wrong += [{"session": j, "kind": kind, "burst": s.burst, "chunk": s.chunk, "rate": s.rate,
                   "type": int(f.frame_type), "short": f.short, "payload": f.payload.hex()}
                  for f in alien if f not in theirs]
        # the track's assembler takes the capture's own whole fragments too (a tracker's wrong window
        # gives the other luminaire's own frames: the tracker's error, not the stitcher's, so left out)
        whole = [] if foreign else [f for f in decode_chips(chips) if f.frame_type == FrameType.FRAGMENT]
        for f in [f for f in stitched if f.luminaire_id is None] + whole:
            got = assembler.add(f.payload)
            if got is not None:
                theirs_whole = got == other.location_record()  # B's own record from B's own frames: as above
                c["records_of_the_other_luminaire"] += theirs_whole
                c["records"] += not theirs_whole
                c["records_wrong"] += got != s.location_record() and not theirs_whole
                assembler = RecordAssembler()
    return kind, c, wrong


def timeline_sessions(sessions: int, seed: int, record: str = "full") -> dict:
    """Phone sessions through the cycle stitcher (`receiver.timeline`): random luminaires on every schedule
    (short and long bursts, 10 000-72 727 chips/s, the clock ±150 ppm off), windows exact, with flipped chips,
    slipped chips, windows of another luminaire B of the same schedule, random chips, or the luminaire's clock
    0.03-0.5 % off (a ceramic resonator's; the stitcher searches ±0.6 %); frames given and
    records assembled, right and wrong. A frame neither A's nor B's is wrong (made up by stitching); B's own
    frames, stitched from B's windows alone, are counted apart: chips cannot tell whose light a window saw,
    so keeping B's captures out of A's track is the tracker's job (and A's record CRC16 refuses B's bytes).
    `record`: the record the luminaires send (v1.4: `compact`)."""
    kinds: dict[str, dict] = {}
    wrong: list[dict] = []
    for j in tqdm(range(sessions), desc=f"phone sessions through the cycle stitcher, record {record}"):
        kind, c, w = _session(j, seed, record)
        total = kinds.setdefault(kind, {"sessions": 0, **dict.fromkeys(c, 0)})
        total["sessions"] += 1
        for key, value in c.items():
            total[key] += value
        wrong += w
    out = {key: sum(c[key] for c in kinds.values()) for key in next(iter(kinds.values()))}
    return {**out, "record": record, "by_kind": kinds, "wrong_cases": wrong}


def fold_false_accepts(luminaires: int, sequences: int, seed: int, clock_ppm: float = 150.0) -> dict:
    """Random long-burst luminaires' exact chips through sequences of 2-12 dated windows of 10-70 chips (a frame
    or a random 10-100 ms apart, anywhere in the cycle, so across bursts, fragments and long BEACONs too; the
    clock ±`clock_ppm` off (5000: a ceramic resonator's), the chip phase ±0.1 chip, chips flipped at 0, 1 or 5 %)
    into the beacon fold (receiver.folding): IDs it gave, right and wrong; and as many sequences of random
    chips."""
    rng = np.random.default_rng(seed)
    right = wrong = noise = windows = 0
    for k in tqdm(range(luminaires), desc="beacon folds"):
        s = _random_site(rng).with_value("burst", int(rng.integers(LONG_BURST_MIN, 256)))
        chips = np.array(cycle_chips(s), dtype=np.uint8)
        period = 20e-6 * (1 + rng.uniform(-clock_ppm, clock_ppm) * 1e-6)
        flip = (0.0, 0.01, 0.05)[k % 3]
        for _ in range(sequences):
            fold, blind = BeaconFold(20e-6), BeaconFold(20e-6)
            n = int(rng.integers(0, chips.size))
            for _ in range(int(rng.integers(2, 13))):
                length = int(rng.integers(10, 71))
                window = chips[(n + np.arange(length)) % chips.size] ^ (rng.random(length) < flip)
                t = (n + rng.uniform(-0.1, 0.1)) * period
                for f in fold.add(t, tuple(window.tolist())):
                    right += f.luminaire_id == s.id
                    wrong += f.luminaire_id != s.id
                noise += len(blind.add(t, tuple(rng.integers(0, 2, length).tolist())))
                windows += 1
                n += int(round((1 / 30 if rng.random() < 0.5 else rng.uniform(0.01, 0.1)) / period))
    return {"luminaires": luminaires, "sequences": luminaires * sequences, "windows": windows,
            "clock_ppm": clock_ppm, "ids_right": right, "ids_wrong": wrong, "ids_from_random_chips": noise}


def cyclic_false_accepts(luminaires: int, seed: int, long_burst: bool = False, flip: float = 0.0) -> dict:
    """Windows of random luminaires' exact chip cycles that cut a short beacon's body: cyclic beacons found.

    Only a window ending inside a short beacon's body can give a cyclic beacon (`cyclic_beacons` completes
    cut bodies only), so those are the windows tried: every start, lengths 60-200 chips. `long_burst`: the
    luminaires send SPEC §3.4's long bursts (burst 9..255) and the receiver is told so (at most 40 of each
    cycle's beacons tried); `flip`: the share of chips flipped in each window.
    """
    rng = np.random.default_rng(seed)
    windows = cut = wrong = right = 0
    for _ in tqdm(range(luminaires), desc=f"cyclic beacons{', long bursts' if long_burst else ''}, flip {flip}"):
        s = _random_site(rng)
        if long_burst:
            s = s.with_value("burst", int(rng.integers(LONG_BURST_MIN, 256)))
        chips = cycle_chips(s)
        n = len(chips)
        stream = np.array(chips * 3, dtype=np.uint8)
        sfds = [i + n for i, short in find_delimiters(chips) if short]
        if long_burst:
            sfds = [int(x) for x in rng.choice(sfds, size=min(40, len(sfds)), replace=False)]
        for length in (60, 70, 84, 100, 140, 200):
            for sfd in sfds:
                for end in range(sfd + 8, sfd + 56):
                    window = stream[end - length : end]
                    window = window ^ (rng.random(length) < flip) if flip else window
                    found = cyclic_beacons(window.tolist(), long_burst=long_burst)
                    windows += 1
                    cut += bool(found)
                    right += sum(f.luminaire_id == s.id for f in found)
                    wrong += sum(f.luminaire_id != s.id for f in found)
    return {"luminaires": luminaires, "long_burst": long_burst, "chips_flipped": flip,
            "windows_cutting_a_beacon": windows, "windows_with_cyclic_beacons": cut,
            "cyclic_beacons_right": right, "cyclic_beacons_wrong": wrong}


def _random_site(rng: np.random.Generator) -> Settings:
    def coord() -> int:
        return int(rng.integers(-9999, 9999))

    return Settings(id=int(rng.integers(1, 65535)), gx=coord(), gy=coord(), mx=coord(), my=coord(),
                    burst=int(rng.integers(1, 9)), chunk=int(rng.integers(1, 9)))


def stitch_false_accepts(luminaires: int, windows: int, seed: int) -> dict:
    """Random luminaires' chip cycles seen through random windows (90-300 chips, chips flipped at 0 or 1 %):
    fragments joined across windows and records assembled, right and wrong."""
    rng = np.random.default_rng(seed)
    joined = joined_wrong = records = records_wrong = 0
    for k in tqdm(range(luminaires), desc="stitched fragments, exact chips"):
        s = _random_site(rng)
        record = s.location_record().pack()
        chips = np.array(cycle_chips(s), dtype=np.uint8)
        stream = np.concatenate([chips, chips])
        flip = 0.01 if k % 2 else 0.0
        track = LuminaireTrack()
        for _ in range(windows):
            start, length = int(rng.integers(0, chips.size)), int(rng.integers(90, 300))
            window = stream[start : start + length] ^ (rng.random(length) < flip)
            for f in track.stitcher.add(window.tolist()):
                joined += 1
                joined_wrong += _bytes_not_of(f.payload, record)
                got = track.assembler.add(f.payload)
                if got is not None:
                    records += 1
                    records_wrong += got != s.location_record()
                    track.assembler = type(track.assembler)()
    return {"luminaires": luminaires, "windows": luminaires * windows, "fragments_joined": joined,
            "fragments_joined_wrong": joined_wrong, "records_from_joined_fragments": records,
            "records_wrong": records_wrong}


def schedule_ceiling(step: int = 5) -> list[dict]:
    """Share of windows of W exact chips (every `step`-th start on the cycle) that hold the ID: the most any
    receiver gets from one capture of W chips on this schedule (W = rows spanned / rows per chip)."""
    out = []
    rng = np.random.default_rng(1)
    for burst, chunk in ((2, 4), (8, 4), (8, 2), (8, 1), (64, 8), (255, 2), (255, 1)):
        s = SITE.with_value("burst", burst).with_value("chunk", chunk)
        chips = cycle_chips(s)
        stream = chips * 2
        long_burst = burst >= LONG_BURST_MIN
        for length in (50, 60, 70, 76, 84, 100, 116, 140, 200, 300):
            starts = range(0, len(chips), step) if len(chips) < 20000 else rng.integers(0, len(chips), 4000)
            hit = sum(any(f.luminaire_id == s.id for f in decode_chips(w) + cyclic_beacons(w, long_burst=long_burst))
                      for w in (stream[a : a + length] for a in starts))
            out.append({"burst": burst, "chunk": chunk, "window_chips": length, "id_share": round(hit / len(starts), 3),
                        "rows_at_2_rows_per_chip": 2 * length, "rows_at_1.2_rows_per_chip": round(1.2 * length)})
    return out


def noise_captures(captures: int, seed: int) -> dict:
    """Rows of noise alone (no luminaire's modulation) through the decoder with timing: frames accepted."""
    rng = np.random.default_rng(seed)
    accepted = 0
    for _ in range(captures):
        rows = int(rng.integers(60, 600))
        y = 100 + rng.normal(0, rng.uniform(1, 40), rows)
        accepted += len(decode_rows(y, 2.0, t_exp_s=10e-6, t_row_s=10e-6, t_start_s=0.0).frames)
    return {"captures": captures, "frames_accepted": accepted}


def plot_id_share(grid: list[dict], path: Path) -> None:
    """Share of single captures whose ID decodes against rows spanned, one curve per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 5.4))
    bases = [label for label, *_ in CONDITIONS if not any(label.endswith(n) for n, _ in SMALL_SCHEDULES)]
    colours = dict(zip(bases, plt.cm.tab20(np.linspace(0, 1, len(bases))), strict=True))
    styles = {"": "-", **{n: s for (n, _), s in zip(SMALL_SCHEDULES, (":", "-."), strict=True)}}
    for label, *_ in CONDITIONS:
        small = next((n for n, _ in SMALL_SCHEDULES if label.endswith(n)), "")
        base = label[: len(label) - len(small) - 2] if small else label
        cells = [c for c in grid if c["condition"] == label]
        line, = ax.plot([c["rows"] for c in cells], [c["id_share"] for c in cells], marker="o", ms=3, label=label,
                        color=colours[base], ls=styles[small])
        if label == CONDITIONS[0][0]:
            ax.plot([c["rows"] for c in cells], [c["threshold_id_share"] for c in cells], ls="--",
                    color=line.get_color(), label=label + " (threshold decoder)")
    ax.set_xlabel("rows spanned by the luminaire")
    ax.set_ylabel("share of single captures with the ID")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=5.5, ncol=2)
    ax.set_title("S4: ID from one capture (50 000 chips/s unless noted; dotted/dash-dot: SPEC 3.4 long bursts;"
                 " shared 2-core machine)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    """Run every part (or those named by --only, keeping the others from the last protocol.json) and write it."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--streams", type=int, default=1_000_000)
    parser.add_argument("--captures", type=int, default=40, help="captures per S4 cell")
    parser.add_argument("--target-captures", type=int, default=200, help="captures per S4 target cell")
    parser.add_argument("--record-trials", type=int, default=6)
    parser.add_argument("--luminaires", type=int, default=400, help="random luminaires for cyclic beacons")
    parser.add_argument("--sessions", type=int, default=48_000,
                        help="phone sessions through the cycle stitcher (about 21 windows each)")
    parser.add_argument("--codebook-windows", type=int, default=1_200_000,
                        help="windows of exact chips for map-aided identification (SPEC §3.5)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--only", nargs="+", metavar="PART", help="recompute these parts (keys of protocol.json)")
    args = parser.parse_args()
    parts = {
        "random_streams": lambda: random_streams(args.streams, 120, seed=args.seed).as_dict(),
        "corrupted_frames": lambda: [corrupted_frames(ShortBeacon(17).chips() * 2, 20000, p, seed=args.seed)
                                     for p in (0.005, 0.02)]
        + [corrupted_frames(LongFrame(1, b"\x84\x01\x02\x03\x04").chips() * 2, 20000, 0.01)],
        "s4_id": lambda: s4_id_grid(args.captures, args.seed),
        "s4_targets": lambda: s4_targets(args.target_captures, args.seed),
        "s4_records": lambda: s4_records(args.record_trials, args.seed, 250),
        "s4_fast": lambda: s4_fast(args.target_captures, 4 * args.record_trials, args.seed),
        "s4_v13": lambda: s4_v13(args.target_captures, max(200, 4 * args.record_trials), args.seed),
        "s4_v14": lambda: s4_v14(args.target_captures, max(200, 4 * args.record_trials), args.seed),
        "v13_exact_chips": lambda: v13_false_accepts(args.luminaires, 250, args.seed),
        "v14_exact_chips": lambda: v13_false_accepts(args.luminaires // 2, 250, args.seed, "compact"),
        "cyclic_exact_chips": lambda: cyclic_false_accepts(args.luminaires, args.seed),
        "cyclic_long_bursts": lambda: [cyclic_false_accepts(args.luminaires // 4, args.seed, True, flip)
                                       for flip in (0.0, 0.01)],
        "stitch_exact_chips": lambda: stitch_false_accepts(args.luminaires // 2, 500, args.seed),
        "timeline_exact_chips": lambda: timeline_false_accepts(args.luminaires // 8, 200, args.seed),
        "timeline_sessions": lambda: timeline_sessions(args.sessions, args.seed),
        "timeline_sessions_compact": lambda: timeline_sessions(args.sessions, args.seed, "compact"),
        "fold_exact_chips": lambda: fold_false_accepts(args.luminaires // 4, 500, args.seed),
        "fold_exact_chips_resonator": lambda: fold_false_accepts(args.luminaires // 4, 500, args.seed, 5000.0),
        "noise_captures": lambda: noise_captures(500, args.seed),
        "codebook_exact_chips": lambda: codebook_false_accepts(args.codebook_windows, args.seed),
        "s4_codebook": lambda: s4_codebook(args.target_captures, args.seed),
        "schedule_ceiling_exact_chips": schedule_ceiling,
    }
    unknown = set(args.only or ()) - set(parts)
    if unknown:
        parser.error(f"unknown part(s) {', '.join(sorted(unknown))}; choose from {', '.join(parts)}")
    path = RESULTS / "protocol.json"
    result = json.loads(path.read_text()) if args.only and path.exists() else {}
    result["machine"] = "shared 2-core"
    seconds = result.setdefault("seconds_per_part", {})
    for name, run in parts.items():
        if args.only and name not in args.only:
            continue
        t = time.perf_counter()
        result[name] = run()
        seconds[name] = round(time.perf_counter() - t, 1)
    result["seconds"] = round(sum(seconds.values()), 1)
    RESULTS.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    plot_id_share(result["s4_id"], RESULTS / "s4_id_share.png")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
