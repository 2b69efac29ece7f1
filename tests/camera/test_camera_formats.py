"""Camera file readers and writers: formats, key spellings, and errors naming file and key."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motionstereo.camera.formats import load_camera, save_camera
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


def _pinhole() -> CameraModel:
    K = np.array([[812.5, 0, 640.25], [0, 811.75, 359.5], [0, 0, 1]])
    return CameraModel(K, np.array([-0.21, 0.07, 0.001, -0.0005, -0.01]), (1280, 720), rms_px=0.31)


def _fisheye() -> CameraModel:
    K = np.array([[290.0, 0, 399.9], [0, 289.4, 273.9], [0, 0, 1]])
    return CameraModel(K, np.array([-0.03, -0.02, 0.002, 0.001]), (800, 503), "fisheye")


def _same(a: CameraModel, b: CameraModel) -> None:
    assert a.model == b.model
    assert a.image_size == b.image_size
    np.testing.assert_allclose(a.camera_matrix, b.camera_matrix, rtol=1e-9)
    np.testing.assert_allclose(a.dist_coeffs, b.dist_coeffs, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("suffix", [".yaml", ".xml", ".json"])
@pytest.mark.parametrize("make", [_pinhole, _fisheye])
def test_roundtrip(tmp_path: Path, suffix: str, make) -> None:
    cam = make()
    path = save_camera(cam, tmp_path / f"camera{suffix}")
    _same(load_camera(path), cam)


@pytest.mark.parametrize("make", [_pinhole, _fisheye])
def test_ros_roundtrip(tmp_path: Path, make) -> None:
    cam = make()
    path = save_camera(cam, tmp_path / "ost.yaml", fmt="ros")
    text = path.read_text()
    assert ("equidistant" in text) == (cam.model == "fisheye")
    back = load_camera(path)
    assert back.extra["source_format"] == "ros"
    _same(back, cam)


def test_opencv_sample_files() -> None:
    cam = load_camera(DATA / "opencv-samples" / "left_intrinsics.yml")
    assert cam.model == "pinhole" and cam.image_size == (640, 480)
    assert cam.focal_px[0] == pytest.approx(535.9157, abs=1e-3)
    assert cam.rms_px == pytest.approx(0.3926, abs=1e-3)
    with pytest.raises(InputError, match=r"intrinsics\.yml.*image_width"):
        load_camera(DATA / "opencv-samples" / "intrinsics.yml")  # stores no image size
    m1 = load_camera(DATA / "opencv-samples" / "intrinsics.yml", image_size=(640, 480))
    assert m1.focal_px[0] == pytest.approx(534.803, abs=1e-3)  # read from key 'M1'


def test_ros_fisheye_labelled_plumb_bob() -> None:
    path = DATA / "fisheye-ros" / "ost.yaml"
    cam = load_camera(path)
    assert cam.model == "fisheye"  # 4 coefficients under 'plumb_bob': the documented heuristic
    assert cam.extra["notes"]
    assert cam.focal_px == pytest.approx((290.050152, 289.392837))
    assert load_camera(path, model="pinhole").model == "pinhole"  # explicit override


def test_tool_key_spellings(tmp_path: Path) -> None:
    # OpenCV's calibration sample writes Camera_Matrix / Distortion_Coefficients
    yml = tmp_path / "sample.yml"
    yml.write_text(
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
        "Camera_Matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        "   data: [ 500., 0., 320., 0., 501., 240., 0., 0., 1. ]\n"
        "Distortion_Coefficients: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n"
        "   data: [ -0.1, 0.01, 0., 0., 0. ]\n"
    )
    cam = load_camera(yml)
    assert cam.focal_px == (500.0, 501.0) and cam.dist_coeffs[0] == pytest.approx(-0.1)
    js = tmp_path / "cam.json"
    js.write_text(
        json.dumps(
            {
                "cameraMatrix": [500, 0, 320, 0, 500, 240, 0, 0, 1],
                "dist_coeffs": [[0.1, 0.0, 0.0, 0.0]],
                "image_size": [640, 480],
                "model": "equidistant",
            }
        )
    )
    cam = load_camera(js)
    assert cam.model == "fisheye" and cam.image_size == (640, 480)


def _ros_text(**changes: str) -> str:
    fields = {
        "image_width": "image_width: 800\n",
        "image_height": "image_height: 503\n",
        "camera_matrix": "camera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [290.0, 0.0, 400.0, 0.0, 289.0, 273.0, 0.0, 0.0, 1.0]\n",
        "distortion_model": "distortion_model: plumb_bob\n",
        "distortion_coefficients": "distortion_coefficients:\n  rows: 1\n  cols: 5\n"
        "  data: [-0.03, -0.01, 0.0, 0.0, 0.0]\n",
    }
    fields.update(changes)
    return "".join(fields.values())


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"camera_matrix": ""}, "camera_matrix"),
        ({"image_width": ""}, "image_width"),
        (
            {"camera_matrix": "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 2, 3]\n"},
            "camera_matrix",
        ),
        ({"camera_matrix": "camera_matrix:\n  rows: 3\n  cols: 3\n"}, "camera_matrix"),
        ({"distortion_model": "distortion_model: wobbly\n"}, "distortion_model"),
        ({"image_height": "image_height: -3\n"}, "image_height"),
        (
            {"distortion_coefficients": "distortion_coefficients: [a, b]\n"},
            "distortion_coefficients",
        ),
    ],
)
def test_ros_malformed_names_file_and_key(tmp_path: Path, changes: dict, key: str) -> None:
    path = tmp_path / "bad_ost.yaml"
    path.write_text(_ros_text(**changes))
    with pytest.raises(InputError) as info:
        load_camera(path)
    msg = str(info.value)
    assert str(path) in msg and key in msg


def test_filestorage_malformed(tmp_path: Path) -> None:
    cam = _pinhole()
    good = save_camera(cam, tmp_path / "good.yaml").read_text()
    bad = tmp_path / "no_k.yaml"
    bad.write_text(good.replace("camera_matrix", "kamera"))
    with pytest.raises(InputError, match=r"no_k\.yaml.*'camera_matrix'"):
        load_camera(bad)
    bad2 = tmp_path / "no_w.yaml"
    bad2.write_text(good.replace("image_width", "breite"))
    with pytest.raises(InputError, match=r"no_w\.yaml.*'image_width'"):
        load_camera(bad2)
    bad3 = tmp_path / "k_scalar.yaml"
    lines = [ln for ln in good.splitlines()]
    start = next(i for i, ln in enumerate(lines) if ln.startswith("camera_matrix"))
    end = next(i for i in range(start + 1, len(lines)) if not lines[i].startswith(" "))
    bad3.write_text("\n".join(lines[:start] + ["camera_matrix: 3.5"] + lines[end:]) + "\n")
    with pytest.raises(InputError, match=r"k_scalar\.yaml.*'camera_matrix'"):
        load_camera(bad3)
    xml = save_camera(cam, tmp_path / "cam.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text(xml.read_text()[:120])
    with pytest.raises(InputError, match=r"broken\.xml"):
        load_camera(broken)


def test_json_malformed(tmp_path: Path) -> None:
    path = tmp_path / "cam.json"
    path.write_text("{ not json")
    with pytest.raises(InputError, match=r"cam\.json.*JSON"):
        load_camera(path)
    path.write_text(
        json.dumps({"camera_matrix": [[1, 0, 0], [0, 1, 0]], "image_width": 4, "image_height": 4})
    )
    with pytest.raises(InputError, match=r"cam\.json.*'camera_matrix'"):
        load_camera(path)
    path.write_text(
        json.dumps(
            {
                "camera_matrix": [500, 0, 1, 0, 500, 1, 0, 0, 1],
                "image_width": 4,
                "image_height": 4,
                "rms_px": "low",
            }
        )
    )
    with pytest.raises(InputError, match=r"cam\.json.*'rms_px'"):
        load_camera(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nope\.yaml"):
        load_camera(tmp_path / "nope.yaml")
