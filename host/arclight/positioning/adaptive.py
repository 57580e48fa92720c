"""Published V-PA: per capture, V-PCA when a complete luminaire with G' and M' plus a second are seen,
otherwise OA-V-PA (the paper's 'dynamic integration', end of Section IV)."""

from __future__ import annotations

from dataclasses import replace

from arclight.positioning import oavpa, vpca
from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations

NAME = "vpa"


def solve(obs: Observations, lum_map: LuminaireMap, fit_method: str = "auto") -> Fix:
    """V-PCA if applicable, else OA-V-PA; `details['chosen']` says which ran."""
    chosen = vpca if not vpca.applicable(obs, lum_map) else oavpa
    fix = chosen.solve(obs, lum_map, fit_method)
    return replace(fix, algorithm=NAME, details={**fix.details, "chosen": chosen.NAME})
