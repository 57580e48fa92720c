"""Benchmark sites as maps and transmitter settings (`../shared/notes/benchmarks.md`): S2's 12-luminaire
prototype ceiling and S5's frequency-beacon ceiling, defined once for the renderer, the demo and the benches."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from arclight.positioning.map import Luminaire, LuminaireMap
from arclight.protocol.settings import Settings

S2_XS_M = (0.25, 0.85, 1.45, 2.05)
S2_YS_M = (0.40, 1.20, 2.00)
S2_HEIGHT_M = 2.84
S2_RADIUS_M = 0.035
S5_FREQS_HZ = (1000.0, 2500.0, 4000.0, 5500.0, 7000.0, 8500.0)
# S2's 3.5 cm luminaires span about 140 rows of the S2 camera: SPEC §3.4's long bursts give the ID from any 60
# chips (bench/results/protocol.json `s4_targets`); positioning there takes the map, not the records
S2_SCHEDULE = (255, 2, 50_000)  # burst, chunk, rate


def s2_settings(dim: int = 50) -> list[Settings]:
    """The S2 ceiling's luminaires (IDs 201..212) as the firmware holds them, with `S2_SCHEDULE`; marks towards
    world +y."""
    out = []
    r_mm = int(round(S2_RADIUS_M * 1000))
    for k, (x, y) in enumerate((x, y) for x in S2_XS_M for y in S2_YS_M):
        gx, gy, gz = (int(round(v * 1000)) for v in (x, y, S2_HEIGHT_M))
        out.append(Settings(id=201 + k, gx=gx, gy=gy, gz=gz, mx=gx, my=gy + r_mm, mz=gz, radius=r_mm, dim=dim,
                            burst=S2_SCHEDULE[0], chunk=S2_SCHEDULE[1], rate=S2_SCHEDULE[2]))
    return out


def grid_site(s: Settings, columns: int = 20, rows: int = 10, pitch_mm: int = 1200) -> list[Settings]:
    """A ceiling of luminaires like `s` (height, radius, mark direction, schedule) on a square grid with `s` at
    its second column and row, IDs from `s.id` up: the map a map-aided receiver holds (receiver.codebook), as
    regular as real ceilings are (neighbours share their x or y, so their lights share those bytes)."""
    out = []
    for i in range(columns):
        for j in range(rows):
            dx, dy = (i - 1) * pitch_mm, (j - 1) * pitch_mm
            out.append(replace(s, gx=s.gx + dx, gy=s.gy + dy, mx=s.mx + dx, my=s.my + dy))
    out.sort(key=lambda o: (o.gx, o.gy) != (s.gx, s.gy))
    return [replace(o, id=s.id + k) for k, o in enumerate(out)]


def map_from_settings(settings: list[Settings]) -> LuminaireMap:
    """The positioning map that a list of luminaire settings describes (IDs as strings)."""
    return LuminaireMap({str(s.id): Luminaire(str(s.id), np.array([s.gx, s.gy, s.gz]) / 1e3, s.radius / 1e3,
                                              mark_m=np.array([s.mx, s.my, s.mz]) / 1e3) for s in settings})


def s5_map() -> LuminaireMap:
    """S5: six 12 cm diffuser lamps on a 2 x 3 grid, 0.9 m pitch at 2.7 m; and each one's frequency (Hz)."""
    lums = {}
    k = 0
    for y in (0.0, 0.9):
        for x in (0.0, 0.9, 1.8):
            lid = f"F{k + 1}"
            lums[lid] = Luminaire(lid, np.array([x, y, 2.7]), 0.06, freq_hz=S5_FREQS_HZ[k])
            k += 1
    return LuminaireMap(lums)
