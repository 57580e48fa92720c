"""The camera: pinhole intrinsics (`Camera`), and the full model a rolling-shutter receiver needs (`CameraModel`).

`Camera` (pinhole, undistorted, px) is what observations and positioning use. `CameraModel` adds the lens
distortion (OpenCV's coefficients), the shutter (row time, exposure, readout direction, frame interval) and
the sensor (bit depth, black level, gain, full well, noise, Bayer pattern, blur, vignetting). Camera files
(OpenCV calibration, ROS camera_info, arclight's own) are read by `load_camera`; presets by name.
"""

from arclight.camera.files import CameraFileError, load_camera
from arclight.camera.model import CameraModel, Sensor, Shutter
from arclight.camera.pinhole import S1_CAMERA, Camera
from arclight.camera.presets import PRESETS, preset

__all__ = ["Camera", "CameraModel", "CameraFileError", "PRESETS", "S1_CAMERA", "Sensor", "Shutter",
           "load_camera", "preset"]
