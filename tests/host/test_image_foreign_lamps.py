"""Lamps on the ceiling that are not arclight luminaires: a steady one and one pulsing at 100 Hz beside S2's.
Each is reported for what it is, neither is taken for a frequency beacon or blamed on the camera's clock, and
the fix uses the map's luminaires alone."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import preset
from arclight.capture.render import SceneLuminaire
from arclight.capture.session import CapturePlan, capture_session, receive
from arclight.commands.render import build_scene, pose_from_args
from arclight.light.waveform import square_wave
from arclight.positioning import locate_checked
from arclight.positioning.integrity import IMAGE_PARAMS
from arclight.receiver.image.pipeline import ImageReceiver, ReceiverParams
from arclight.studies.sites import S2_SCHEDULE

CAM = preset("s2")
POSE = np.array([0.9, 0.9, 1.27])


def _near(report: list[dict], where_m: tuple[float, float]) -> dict:
    """The report entry of the lamp whose image is nearest where a lamp at (x, y) on S2's ceiling appears."""
    u = 2080 + CAM.intrinsics.fx_px * (where_m[0] - POSE[0]) / (2.84 - POSE[2])
    v = 1560 + CAM.intrinsics.fy_px * (where_m[1] - POSE[1]) / (2.84 - POSE[2])
    return min(report, key=lambda e: np.hypot(e["centroid_px"][0] - u, e["centroid_px"][1] - v))


@pytest.fixture(scope="module")
def received():  # noqa: ANN201 - (report, fix, t)
    rng = np.random.default_rng(3)
    scene, lum_map = build_scene("s2", 50, None, rng)
    g = scene.luminaires[0].geometry

    def lamp(x: float, y: float, light) -> SceneLuminaire:  # noqa: ANN001 - Waveform | None
        c = np.array([x, y, 2.84])
        return SceneLuminaire(replace(g, id="999", centre_m=c, mark_m=c + [0, g.radius_m, 0]), light)

    foreign = (lamp(1.15, 0.80, None), lamp(1.15, 1.00, square_wave(100.0, 0.3)))
    scene = replace(scene, luminaires=scene.luminaires + foreign)
    R, t = pose_from_args(POSE, 0, 0.0)
    caps = capture_session(CAM, scene, R, t, CapturePlan(pairs=2, singles=6), rng)
    rx = receive(CAM, caps, ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE)))
    obs, report = rx.observations()
    return report, locate_checked("ml", obs, lum_map, IMAGE_PARAMS), t


def test_a_steady_lamp_is_not_taken_for_a_frequency_beacon(received) -> None:
    """Its strips give every fringe capture the same row pattern, whose spectrum has a clean peak (1.7 kHz):
    a pattern on the lamp, not a tone; it was reported as a frequency beacon."""
    report, _, _ = received
    steady = _near(report, (1.15, 0.80))
    assert steady["id"] is None and steady["freq_hz"] is None
    assert "show the same pattern in all 8 fringe captures: no chips" in steady["why"]


def test_a_pulsing_lamp_is_named_as_such_not_the_cameras_clock(received) -> None:
    """Lit in some fringe captures only (100 Hz at 30 % duty): its own light, not the camera's row time (the
    hint `arclight row-time` was given for it)."""
    report, _, _ = received
    pulsing = _near(report, (1.15, 1.00))
    assert pulsing["id"] is None
    assert "fringe captures, though in view: a lamp whose light pulses" in pulsing["why"]
    assert "row-time" not in pulsing["why"]


def test_the_fix_uses_the_maps_luminaires_alone(received) -> None:
    report, fix, t = received
    assert fix.integrity.status == "ok" and "999" not in fix.luminaires_used
    assert len(fix.luminaires_used) == 6 and np.linalg.norm(fix.t_c_w - t) < 5e-4


def test_a_fringe_exposure_too_long_for_the_chips_is_named() -> None:
    """An auto-exposed "fringe" capture of 100 us (5 chips at 50 kchips/s) averages the chips out: no ID, and
    the reason names the exposure and the setting that works, not the lamp's size or the camera's clock."""
    rng = np.random.default_rng(4)
    scene, _ = build_scene("s2", 50, None, rng)
    R, t = pose_from_args(POSE, 0, 0.0)
    caps = capture_session(CAM, scene, R, t, CapturePlan(pairs=1, singles=3, fringe_exposure_s=100e-6,
                                                         fringe_iso=0.1), rng)
    rx = receive(CAM, caps, ImageReceiver(ReceiverParams(schedule=S2_SCHEDULE)))
    _, report = rx.observations()
    assert report and all(e["id"] is None for e in report)
    assert all("exposure (100 us) spans 5.0 chips of 20 us" in e["why"] and "set it to 10 us" in e["why"]
               for e in report), report[0]["why"]
