"""Camera files users bring (OpenCV, ROS camera_info, arclight's own) and the lens model."""

import json

import cv2
import numpy as np
import pytest

from arclight.camera import CameraFileError, load_camera, preset
from arclight.camera.model import CameraModel
from arclight.camera.pinhole import S1_CAMERA

K = np.array([[3091.0, 0, 2080.5], [0, 3092.0, 1559.5], [0, 0, 1]])
D = np.array([0.11, -0.23, 0.001, -0.002, 0.05])


def test_opencv_filestorage_yaml_and_xml(tmp_path):
    for name in ("calib.yaml", "calib.xml"):
        fs = cv2.FileStorage(str(tmp_path / name), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", 4160)
        fs.write("image_height", 3120)
        fs.write("camera_matrix", K)
        fs.write("distortion_coefficients", D.reshape(1, 5))
        fs.release()
        cam = load_camera(tmp_path / name)
        assert cam.width_px == 4160 and cam.height_px == 3120
        assert np.allclose(cam.intrinsics.K, K)
        assert np.allclose(cam.distortion, D)


def test_ros_camera_info(tmp_path):
    p = tmp_path / "ost.yaml"
    p.write_text("image_width: 640\nimage_height: 480\ncamera_name: narrow\n"
                 "camera_matrix: {rows: 3, cols: 3, data: [500, 0, 321, 0, 501, 239, 0, 0, 1]}\n"
                 "distortion_model: plumb_bob\n"
                 "distortion_coefficients: {rows: 1, cols: 5, data: [-0.1, 0.01, 0, 0, 0]}\n")
    cam = load_camera(p)
    assert (cam.intrinsics.fx_px, cam.intrinsics.fy_px, cam.intrinsics.cx_px) == (500, 501, 321)
    assert cam.distortion == (-0.1, 0.01, 0.0, 0.0, 0.0)


def test_arclight_camera_file_adds_shutter_and_sensor(tmp_path):
    p = tmp_path / "phone.json"
    p.write_text(json.dumps({"schema": "arclight.camera/1", "base": "s2",
                             "shutter": {"readout_skew_s": 0.0312, "exposure_s": 2e-5, "readout": "bottom-up"},
                             "sensor": {"bit_depth": 10, "bayer": "RGGB"}}))
    cam = load_camera(p)
    assert cam.shutter.row_time_s == pytest.approx(0.0312 / 3119)
    assert cam.shutter.readout == "bottom-up" and cam.sensor.bit_depth == 10 and cam.sensor.bayer == "RGGB"
    # bottom-up: the last image row is read first
    assert cam.shutter.row_start_s(np.array([3119]), 3120)[0] == 0.0


@pytest.mark.parametrize("content, words", [
    (b"\x00\x01\xff\xfe binary", "not a text file"),
    (b"{\"schema\": \"arclight.camera/1\", \"base\": \"s2\", \"sensor\": {\"bits\": 8}}", "unknown field(s) bits"),
    (b"{\"schema\": \"arclight.camera/1\", \"base\": \"s2\", \"shutter\": {\"row_time_s\": -1}}", "positive"),
    (b"camera_matrix: {rows: 3, cols: 3, data: [1, 2]}\nimage_width: 10\nimage_height: 10\n", "expected 9 numbers"),
    (b"camera_matrix: [[1,0,0],[0,1,0],[0,0,1]]\nimage_width: ten\nimage_height: 10\n", "image_width"),
    (b"just: text\n", "no camera_matrix"),
])
def test_bad_camera_files_name_the_problem(tmp_path, content, words):
    p = tmp_path / "cam.json" if content.startswith(b"{") else tmp_path / "cam.yaml"
    p.write_bytes(content)
    with pytest.raises(CameraFileError, match=words.replace("(", r"\(").replace(")", r"\)")):
        load_camera(p)


def test_unknown_preset_and_missing_file():
    with pytest.raises(CameraFileError, match="presets: s1, s2, s3, s5"):
        load_camera("s9")
    assert preset("S2").width_px == 4160


def test_distortion_round_trip_and_projection():
    cam = CameraModel(S1_CAMERA, (-0.25, 0.07, 0.001, -0.0015, -0.01))
    uv = np.array([[5.0, 7.0], [320.0, 240.0], [630.0, 470.0], [100.0, 400.0]])
    raw = cam.distort(uv)
    assert np.abs(raw - uv).max() > 1.0  # the lens really moves the corners
    assert np.allclose(cam.undistort(raw), uv, atol=1e-6)


@pytest.mark.parametrize("text", [
    "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1, 0, abc\n",
    '<?xml version="1.0"?>\n<opencv_storage>\n<camera_matrix type_id="opencv-matrix"><rows>3</rows><cols>3</cols>'
    "<dt>d</dt><data>1 0 320</data></camera_matrix>\n</opencv_storage>\n",
])
def test_a_malformed_opencv_calibration_is_a_camera_file_error_for_library_callers(tmp_path, text):
    """OpenCV's own cv2.error (or a SystemError around one) does not escape `load_camera`."""
    path = tmp_path / ("calib.xml" if text.startswith("<?xml") else "calib.yaml")
    path.write_text(text)
    with pytest.raises(CameraFileError, match="not a calibration OpenCV can read"):
        load_camera(path)
