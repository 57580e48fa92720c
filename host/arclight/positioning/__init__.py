"""Positioning: the published algorithms (V-PCA, OA-V-PA, V-PA, GOPA), baselines (PnP, V-IMU, AoA) and
arclight's maximum-likelihood estimator, all on the observation dataclasses of `observations`.

`ALGORITHMS` maps a name (as given to `arclight locate --algorithm`) to its module path and function;
`locate(name, obs, lum_map)` runs one; `locate_checked(name, obs, lum_map)` runs it with integrity
monitoring (consistency tests, exclusion of a faulty luminaire, protection levels: `integrity`). Modules
are imported lazily.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from arclight.positioning.map import LuminaireMap
from arclight.positioning.observations import Fix, Observations

DEFAULT_ALGORITHM = "ml"

ALGORITHMS: dict[str, tuple[str, str, str]] = {
    "vpca": ("vpca", "solve", "published V-PCA: one complete luminaire with G', M' + a second for eq. (16)"),
    "oavpa": ("oavpa", "solve", "published OA-V-PA: two arcs, ellipse centres for G' (eq. 24-26)"),
    "vpa": ("adaptive", "solve", "published V-PA: V-PCA when it applies, else OA-V-PA"),
    "pnp": ("pnp", "solve", "baseline: OpenCV PnP on the rim points M, N, P, Q"),
    "vimu": ("vimu", "solve", "baseline: V-IMU, orientation from the IMU, range from the projected radius"),
    "aoa": ("aoa", "solve", "baseline: Luxapose-style least-squares angle of arrival from lamp centres"),
    "ml": ("ml", "solve", "arclight: maximum-likelihood 6-DoF over every contour and point (default)"),
    "gopa": ("gopa", "solve", "published GOPA: colour-coded LED landmark, accelerometer tilt"),
    "gopa-ml": ("gopa", "solve_ml", "arclight: all LEDs of a landmark + gravity, maximum likelihood"),
}


def get_algorithm(name: str) -> Callable[[Observations, LuminaireMap], Fix]:
    """The solve function registered under `name`; KeyError when unknown."""
    module, func, _ = ALGORITHMS[name]
    return getattr(importlib.import_module(f"arclight.positioning.{module}"), func)


def locate(name: str, obs: Observations, lum_map: LuminaireMap) -> Fix:
    """Run the algorithm `name` on the observations."""
    return get_algorithm(name)(obs, lum_map)


def locate_checked(name: str, obs: Observations, lum_map: LuminaireMap, params: object = None) -> Fix:
    """Run the algorithm `name` with integrity monitoring; the Fix carries `integrity` (see
    `arclight.positioning.integrity`), a refused fix has no pose and says which luminaires disagree."""
    from arclight.positioning import integrity

    return integrity.locate_checked(name, obs, lum_map, params or integrity.IntegrityParams())
