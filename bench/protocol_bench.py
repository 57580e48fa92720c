"""Protocol and fringe-decoding benchmark: false accepts (SPEC §2.4) and a first S4 grid (rows spanned).

Writes bench/results/protocol.json. Run: `.venv/bin/python bench/protocol_bench.py [--streams N]`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from arclight.capture.rolling_shutter import RollingShutter
from arclight.light.waveform import reference_waveform
from arclight.protocol.frames import LongFrame, ShortBeacon
from arclight.protocol.robustness import corrupted_frames, random_streams
from arclight.protocol.settings import Settings
from arclight.receiver.fringes import LuminaireTrack, decode_rows

RESULTS = Path(__file__).resolve().parent / "results"


def s4_rows_grid(captures: int, seed: int, chunk: int = 4) -> list[dict]:
    """Share of single captures whose ID decodes, and captures to the whole record, against rows spanned."""
    s = Settings(id=17, gx=2000, gy=4000, mx=2000, my=4150, chunk=chunk, burst=2 if chunk >= 4 else 1)
    w = reference_waveform(s)
    rs = RollingShutter(t_row_s=10e-6, t_exp_s=10e-6)
    rng = np.random.default_rng(seed)
    out = []
    for rows in tqdm((112, 138, 155, 200, 232, 300, 400, 600, 900), desc=f"S4 rows grid, chunk {chunk}"):
        ok, wrong, needed = 0, 0, []
        for _ in range(captures):
            got = decode_rows(rs.capture(w, rng.uniform(0, 1), rows, 200.0, rng), rs.rows_per_chip(s.rate))
            ok += 17 in got.beacon_ids
            wrong += sum(1 for f in got.frames if f.luminaire_id not in (None, 17))
        for _ in range(40):
            track = LuminaireTrack()
            while track.record is None and track.captures < 400:
                track.add(decode_rows(rs.capture(w, rng.uniform(0, 1), rows, 200.0, rng),
                                      rs.rows_per_chip(s.rate)))
            wrong += track.record is not None and track.record != s.record()
            needed.append(track.captures if track.record else None)
        done = [k for k in needed if k is not None]
        out.append({"rows": rows, "chunk": chunk, "burst": s.burst, "id_decode_share": ok / captures,
                    "wrong_frames": wrong,
                    "record_captures_p50": float(np.percentile(done, 50)) if done else None,
                    "record_captures_p95": float(np.percentile(done, 95)) if done else None,
                    "record_trials": len(needed), "record_not_assembled_in_400_captures": needed.count(None),
                    "row_rate_limit_bits": rows // 4})
    return out


def main() -> None:
    """Run and write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--streams", type=int, default=1_000_000)
    parser.add_argument("--captures", type=int, default=400)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    t = time.perf_counter()
    random = random_streams(args.streams, 120, seed=args.seed).as_dict()
    corrupted = [corrupted_frames(ShortBeacon(17).chips() * 2, 20000, p, seed=args.seed) for p in (0.005, 0.02)]
    corrupted += [corrupted_frames(LongFrame(1, b"\x84\x01\x02\x03\x04").chips() * 2, 20000, 0.01)]
    result = {"machine": "shared 2-core", "random_streams": random, "corrupted_frames": corrupted,
              "s4_rows": s4_rows_grid(args.captures, args.seed, 4) + s4_rows_grid(args.captures, args.seed, 2),
              "camera": {"t_row_us": 10, "t_exp_us": 10, "chip_rate": 50000},
              "seconds": round(time.perf_counter() - t, 1)}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "protocol.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
