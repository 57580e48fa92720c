"""Frame intervals that tile a luminaire's schedule cycle: consecutive fringe windows meet with a seam and cover
the cycle in about cycle / (window − overlap) captures, where 30 fps revisits the same few stretches."""

import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.render import Scene, SceneLuminaire
from arclight.capture.session import (
    MIN_SEAM_CHIPS,
    CapturePlan,
    capture_session,
    receive,
    tiling_frame_interval,
    tiling_interval_for,
    tiling_overlap,
)
from arclight.commands.render import pose_from_args
from arclight.light.waveform import transmission_waveform
from arclight.positioning.map import Luminaire
from arclight.protocol.settings import Settings
from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams
from arclight.receiver.timeline import cycle_length


@pytest.mark.parametrize("cycle, window", [(1240, 195), (1240, 60), (880, 256), (200288, 150), (1240, 900)])
def test_consecutive_windows_tile_the_cycle(cycle, window):
    rate = 50_000.0
    dt = tiling_frame_interval(cycle, rate, window, 1 / 30)
    assert dt >= 1 / 30 - 1e-12
    step = (dt * rate) % cycle
    assert min(step, cycle - step) == pytest.approx(min(window - tiling_overlap(window), cycle / 2))
    n = int(np.ceil(cycle / min(window - tiling_overlap(window), cycle / 2))) + 1
    if n > 50:
        return  # a long-burst cycle: no record is meant to be read from captures (SPEC §3.4)
    covered = np.zeros(cycle, bool)
    for k in range(n):
        start = int(round(k * dt * rate)) % cycle
        covered[(start + np.arange(window)) % cycle] = True
    assert covered.all()


def test_windows_too_short_for_a_seam_keep_the_cameras_interval():
    assert tiling_frame_interval(1240, 50_000.0, MIN_SEAM_CHIPS, 1 / 30) is None


def _records_within(n: int, tiled: bool, rate: int = 50_000, chunk: int = 4) -> int | None:
    """Fringe captures of one R = 15 cm luminaire about 2.7 m from the S2 camera (about 390 rows, 195 chips at
    50 000 chips/s) until its record is whole: the capture count, or None within n."""
    s = Settings(id=777, gx=1000, gy=1000, gz=3000, mx=1000, my=1150, mz=3000, radius=150, burst=1, chunk=chunk,
                 rate=rate)
    lum = Luminaire("777", np.array([1.0, 1.0, 3.0]), 0.15, mark_m=np.array([1.0, 1.15, 3.0]))
    scene = Scene((SceneLuminaire(lum, transmission_waveform(s), t_offset_s=0.37),))
    cam = preset("s2")
    R, t = pose_from_args(np.array([1.0, 1.0, 0.3]), 0, 0)  # looking straight up
    rx = ImageReceiver(ReceiverParams(schedule=(s.burst, s.chunk, s.rate)))
    rng = np.random.default_rng(7)
    t0, weights = 0.2, {}
    for k in range(n):
        receive(cam, capture_session(cam, scene, R, t, CapturePlan(pairs=0, singles=1), rng, t0, weights), rx)
        if rx.tracks[0].record is not None:
            assert rx.tracks[0].record.luminaire_id == 777
            return k + 1
        t0 += (tiling_interval_for(rx, cam) if tiled else None) or cam.shutter.frame_interval_s
    return None


def test_a_record_too_long_for_one_window_completes_when_the_frames_tile_its_cycle():
    window = 195  # chips: about 390 rows at 2 rows per chip
    need = int(np.ceil(cycle_length(1, 4) / (window - tiling_overlap(window)))) + 1
    assert _records_within(need, tiled=False) is None  # at 30 fps the windows keep to three stretches
    got = _records_within(need, tiled=True)
    assert got is not None and got <= need


def test_a_receiver_told_a_fast_schedule_reads_it_at_its_rate():
    # SPEC §1.2 v1.2: 72 727 chips/s is 1.375 rows per chip on the S2 camera; the receiver must try the
    # provisioned rate, not only SPEC's default 50 000 (then no ID came in 16 captures), and tile with windows of
    # the chips it spans at that rate (at 2 rows per chip, as for 50 000, the record took 6 captures, not 4)
    got = _records_within(7, tiled=True, rate=72_727, chunk=8)
    assert got is not None and got <= 5


def test_the_schedule_option_takes_the_consoles_rate_range():
    import argparse

    from arclight.commands.captures import schedule_arg

    assert schedule_arg("1,8,72727") == (1, 8, 72727, "full") and schedule_arg("255,2") == (255, 2, 50_000, "full")
    assert schedule_arg("0,9,72727,Compact") == (0, 9, 72727, "compact")
    with pytest.raises(argparse.ArgumentTypeError, match="rate 1000..72727"):
        schedule_arg("1,8,72728")
    with pytest.raises(argparse.ArgumentTypeError, match="record full or compact"):
        schedule_arg("0,9,72727,short")
