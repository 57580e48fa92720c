"""Named cameras of the benchmark scenarios (`../shared/notes/benchmarks.md`): the one place they are defined."""

from __future__ import annotations

from arclight.camera.model import CameraModel, Sensor, Shutter
from arclight.camera.pinhole import S1_CAMERA, Camera

# S2: the V-PA prototype's phone (Realme Q2i rear camera): 4160 x 3120, f = 3.462 mm, 1.12 um pixels, 10 us rows.
S2_CAMERA = Camera(4160, 3120, 3091.07, 3091.07, 2080.0, 1560.0, pixel_pitch_m=1.12e-6, row_time_s=10e-6)
# S3: GOPA's front camera, 640 x 480, f = 500 px.
S3_CAMERA = Camera(640, 480, 500.0, 500.0, 320.0, 240.0)
# S5: a Luxapose-style phone photo: 4032 x 3024, f ~ 3100 px, 20 us rows, 1/16000 s, Bayer, JPEG.
S5_CAMERA = Camera(4032, 3024, 3100.0, 3100.0, 2016.0, 1512.0, pixel_pitch_m=1.4e-6, row_time_s=20e-6)

PRESETS: dict[str, CameraModel] = {
    "s1": CameraModel(S1_CAMERA, (), Shutter(row_time_s=10e-6, exposure_s=10e-6), Sensor(), "s1"),
    "s2": CameraModel(S2_CAMERA, (), Shutter(row_time_s=10e-6, exposure_s=10e-6), Sensor(blur_sigma_px=0.6), "s2"),
    "s3": CameraModel(S3_CAMERA, (), Shutter(row_time_s=27.7e-6, exposure_s=1e-3), Sensor(), "s3"),
    "s5": CameraModel(S5_CAMERA, (), Shutter(row_time_s=20e-6, exposure_s=1 / 16000),
                      Sensor(bayer="RGGB", vignetting=0.2, blur_sigma_px=0.8, transfer="srgb"), "s5"),
}

# The V-PA prototype's long exposure, for the geometry capture of a dual-exposure pair.
LONG_EXPOSURE_S = 6.67e-3


def preset(name: str) -> CameraModel:
    """The preset camera `name` (s1, s2, s3, s5); KeyError lists the names."""
    try:
        return PRESETS[name.lower()]
    except KeyError:
        raise KeyError(f"unknown camera preset {name!r}; presets: {', '.join(PRESETS)}") from None
