"""S4 on rendered images: one large luminaire's fringes decode to the values sent, over dimming, ambient
light, saturation, row time and tilt; wrong IDs are never accepted."""

from dataclasses import replace

import numpy as np
import pytest

from arclight.camera import preset
from arclight.camera.model import Shutter
from arclight.capture.render import Exposure, Scene, SceneLuminaire, render
from arclight.light.waveform import transmission_waveform
from arclight.positioning.map import Luminaire
from arclight.protocol.settings import Settings
from arclight.receiver.image.load import LoadedImage
from arclight.receiver.image.pipeline import Capture, ImageReceiver


def _captures(dim: int, ambient: float, iso: float, row_time_s: float, tilt_deg: float, n: int, seed: int):
    rate = int(round(1 / (2 * row_time_s)))  # two rows per chip (fewer is the small-luminaire receiver's case)
    s = Settings(id=4321, gx=1000, gy=1000, gz=3000, mx=1000, my=1150, mz=3000, radius=150, dim=dim, rate=rate)
    cam = preset("s2")
    cam = replace(cam, shutter=Shutter(row_time_s=row_time_s, exposure_s=row_time_s))
    lum = SceneLuminaire(Luminaire("4321", np.array([1.0, 1.0, 3.0]), 0.15, mark_m=np.array([1.0, 1.15, 3.0])),
                         transmission_waveform(s, 0.5))
    from arclight.geometry.rotations import rot_y

    R = rot_y(np.deg2rad(tilt_deg))
    t = np.array([1.0 - 0.5 * np.sin(np.deg2rad(tilt_deg)), 1.0, 0.5])  # about 2.5 m from the luminaire
    scene = Scene((lum,), ambient_e_per_s=ambient)
    rng = np.random.default_rng(seed)
    for _ in range(n):
        r = render(cam, scene, R, t, Exposure(rng.uniform(0, 0.5), row_time_s, iso), rng)
        yield cam, r


@pytest.mark.parametrize("dim, ambient, iso, row_time_s, tilt", [
    (10, 2e5, 1.0, 10e-6, 0.0),
    (50, 2e5, 1.0, 10e-6, 20.0),
    (90, 2e5, 1.0, 10e-6, 0.0),
    (50, 1.5e8, 1.0, 10e-6, 0.0),  # ambient light half as bright as the lamp
    (50, 2e5, 2.2, 10e-6, 0.0),  # over-exposed: the lit rows saturate and bloom
    (50, 2e5, 1.0, 20e-6, 0.0),
])
def test_single_captures_decode_to_the_sent_id(dim, ambient, iso, row_time_s, tilt):
    decoded = 0
    n = 6
    for cam, r in _captures(dim, ambient, iso, row_time_s, tilt, n, seed=dim + int(tilt)):
        rx = ImageReceiver()
        rx.add(Capture(LoadedImage("r", r.image, 8, 1), cam, r.exposure.t0_s, row_time_s))
        assert len(rx.tracks) == 1
        ids = set(rx.tracks[0].fringe.ids)
        assert ids <= {4321}  # never a wrong ID
        decoded += bool(ids)
    # 380 rows per capture: most single captures hold a whole beacon (the share is a bench figure, S4-image)
    assert decoded >= n - 2
