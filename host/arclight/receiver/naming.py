"""How many fringe captures name a luminaire: the image receiver's fringe stage (`decode_fringes` into a
`LuminaireTrack`, configured as `ImageReceiver` configures it for the site's schedule and map) fed the 1-D
rolling-shutter captures (`capture.rolling_shutter`) of a luminaire spanning R rows, one frame apart from a random
start, until its ID comes. Over many trials: the share named within K captures, and the K that names the asked
share. What it is for: telling a surveyor how many fringe captures a pose needs (`arclight plan-survey
--schedule`), which on a short-burst site decides whether the survey names its luminaires at all."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from arclight.camera.model import Shutter
from arclight.capture.rolling_shutter import RollingShutter
from arclight.light.waveform import transmission_waveform
from arclight.protocol.schedule import LONG_BURST_MIN
from arclight.protocol.settings import Settings
from arclight.receiver.codebook import Codebook
from arclight.receiver.folding import BeaconFold
from arclight.receiver.fringes import LuminaireTrack
from arclight.receiver.timeline import CycleStitcher

PEAK_DN = 180.0  # a fringe capture's lit level (10 us at full ISO: about 70 % of an 8-bit range)
TRIALS = 100
MAX_CAPTURES = 48
PAIRS = 3  # dual-exposure pairs a pose is planned with (`plan-survey --pairs`), its first fringe captures


def captures_to_name(s: Settings, rows: int, shutter: Shutter, schedule_given: bool, codebook: Codebook | None,
                     rng: np.random.Generator, max_captures: int = MAX_CAPTURES, pairs: int = PAIRS) -> int | None:
    """One trial: the fringe captures (taken as a pose is, `fringe_frame`, from a random time) after which the
    receiver names `s`'s luminaire spanning `rows` rows; None if `max_captures` do not."""
    from arclight.receiver.image.pipeline import decode_fringes

    long_burst = schedule_given and s.burst >= LONG_BURST_MIN
    track = LuminaireTrack(codebook=codebook)
    if schedule_given:
        track.cycle = CycleStitcher.for_schedule(s.burst, s.chunk, s.rate, s.record)
        if long_burst:
            track.fold = BeaconFold(track.cycle.chip_period_s)
    rs = RollingShutter(t_row_s=shutter.row_time_s, t_exp_s=shutter.exposure_s)
    w = _waveform(s)
    t0 = rng.uniform(0.0, 1.0)
    for k in range(1, max_captures + 1):
        t = t0 + shutter.frame_interval_s * fringe_frame(k, pairs)
        level = rs.capture(w, t, rows, PEAK_DN, rng)
        track.add(decode_fringes(level, shutter, (float(s.rate),), t, track.luminaire_id is None, long_burst))
        if track.luminaire_id == s.id:
            return k
    return None


def fringe_frame(k: int, pairs: int) -> int:
    """The frame of the k-th fringe capture (from 1) of a pose taken as `capture.session` takes it: `pairs`
    dual-exposure pairs (long, short: the short ones in frames 1, 3, ...), then fringe captures frame after frame."""
    return 2 * k - 1 if k <= pairs else pairs + k - 1


@lru_cache(maxsize=8)
def _waveform(s: Settings):  # noqa: ANN202 - light.waveform.Waveform
    """The luminaire's light (reference), kept: a plan asks for the same settings at many row counts."""
    return transmission_waveform(s)


PROBE = 10  # trials: none of them named within the captures asked, the rest are not run (all would fail alike)


def named_share(s: Settings, rows: int, shutter: Shutter, schedule_given: bool, codebook: Codebook | None = None,
                captures: int = MAX_CAPTURES, trials: int = TRIALS, seed: int = 0, pairs: int = PAIRS) -> np.ndarray:
    """Share of trials named within k fringe captures, k = 1..captures (the first `pairs` in dual-exposure pairs);
    zeros when none of the first PROBE trials is named at all."""
    rng = np.random.default_rng([seed, rows])
    need: list[int] = []
    for j in range(trials):
        n = captures_to_name(s, rows, shutter, schedule_given, codebook, rng, captures, pairs)
        if n is not None:
            need.append(n)
        if j + 1 == PROBE and not need:
            return np.zeros(captures)
    k = np.array(need, dtype=int)
    return np.array([(k <= c).sum() / trials for c in range(1, captures + 1)])


def captures_needed(s: Settings, rows: int, shutter: Shutter, schedule_given: bool, codebook: Codebook | None = None,
                    share: float = 0.99, captures: int = MAX_CAPTURES, trials: int = TRIALS, seed: int = 0,
                    pairs: int = PAIRS) -> int | None:
    """The fewest fringe captures (the pairs' included) that name the luminaire in `share` of trials; None if
    `captures` do not."""
    got = named_share(s, rows, shutter, schedule_given, codebook, captures, trials, seed, pairs)
    hit = np.flatnonzero(got >= share)
    return int(hit[0]) + 1 if hit.size else None
