"""Binocular rig: real OpenCV stereo samples and a synthetic rig with a known baseline."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.camera.calibrate import BoardDetector, BoardSpec, BoardView
from motionstereo.camera.model import CameraModel
from motionstereo.camera.rig import calibrate_rig, calibrate_rig_from_images, load_rig, save_rig
from motionstereo.cli import main
from motionstereo.errors import InputError
from tests.helpers.camera_render import rot

SAMPLES = Path(__file__).resolve().parents[3] / "shared" / "data" / "opencv-samples"
needs_data = pytest.mark.skipif(not SAMPLES.is_dir(), reason="shared data not present")


@pytest.fixture(scope="module")
def sample_rig():
    return calibrate_rig_from_images(
        SAMPLES,
        SAMPLES,
        BoardSpec(9, 6, 25.0),
        left_pattern="left*.jpg",
        right_pattern="right*.jpg",
    )


@needs_data
def test_opencv_stereo_samples(sample_rig, tmp_path: Path) -> None:
    rig = sample_rig
    assert rig.extra["n_pairs"] == 13
    assert rig.extra["epipolar_rms_px"] < 0.5
    assert 60.0 < rig.baseline_mm < 110.0  # a hand-held 640x480 stereo head
    assert abs(rig.T[0]) > 0.95 * rig.baseline_mm  # horizontal rig
    assert rig.P2[0, 3] < 0  # right camera at +x: disparity u_left - u_right > 0
    assert "warning" not in rig.extra
    back = load_rig(save_rig(rig, tmp_path / "rig.yaml"))
    np.testing.assert_allclose(back.Q, rig.Q)
    assert back.baseline_mm == pytest.approx(rig.baseline_mm)
    assert back.left.model == "pinhole"


@needs_data
def test_rectified_images_rows_epipolar(sample_rig) -> None:
    """Corners found again in the rectified images lie on the same rows, left right of right."""
    rig = sample_rig
    det = BoardDetector(BoardSpec(9, 6, 25.0))
    dys, disps = [], []
    for k in ("01", "03", "06", "12"):
        left = cv2.imread(str(SAMPLES / f"left{k}.jpg"), 0)
        right = cv2.imread(str(SAMPLES / f"right{k}.jpg"), 0)
        rl, rr = rig.rectify(left, right)
        vl, vr = det.detect(rl), det.detect(rr)
        if vl is None or vr is None:
            continue
        a, b = vl.image_points, vr.image_points
        if np.linalg.norm(a[0] - b[0]) > np.linalg.norm(a[0] - b[-1]):
            b = b[::-1]
        dys.append(a[:, 1] - b[:, 1])
        disps.append(a[:, 0] - b[:, 0])
    assert len(dys) >= 3
    assert np.sqrt(np.mean(np.concatenate(dys) ** 2)) < 0.5
    assert np.all(np.concatenate(disps) > 0)


def _synthetic_pairs(left: CameraModel, right: CameraModel, R: np.ndarray, T: np.ndarray):
    board = BoardSpec(9, 6, 30.0)
    obj = board.object_points()
    rng = np.random.default_rng(2)
    pairs = []
    while len(pairs) < 12:
        Rb = rot(*rng.uniform(-30, 30, 2), rng.uniform(-20, 20))
        tb = np.array([rng.uniform(-150, 150), rng.uniform(-80, 80), rng.uniform(600, 900)])
        tb = tb - Rb @ obj.mean(0)
        pl = obj @ Rb.T + tb
        pr = pl @ R.T + T
        ul = left.project(pl) + rng.normal(0, 0.05, (54, 2))
        ur = right.project(pr) + rng.normal(0, 0.05, (54, 2))
        w, h = left.image_size
        if min(ul.min(), ur.min()) < 0 or max(ul[:, 0].max(), ur[:, 0].max()) > w - 1:
            continue
        if max(ul[:, 1].max(), ur[:, 1].max()) > h - 1:
            continue
        ids = np.arange(54)
        pairs.append((BoardView("l", ul, obj, ids), BoardView("r", ur, obj, ids)))
    return pairs


@pytest.mark.parametrize("model", ["pinhole", "fisheye"])
def test_synthetic_rig_baseline_and_depth(model: str) -> None:
    if model == "pinhole":
        K = np.array([[800.0, 0, 639.5], [0, 800.0, 359.5], [0, 0, 1]])
        d_left, d_right = np.array([-0.1, 0.03, 0, 0, 0]), np.array([-0.09, 0.02, 0, 0, 0])
    else:
        K = np.array([[500.0, 0, 639.5], [0, 500.0, 359.5], [0, 0, 1]])
        d_left, d_right = np.array([0.05, -0.02, 0.004, -0.001]), np.array([0.04, -0.01, 0.003, 0])
    left = CameraModel(K, d_left, (1280, 720), model)
    right = CameraModel(K * [[1.01], [1.01], [1]], d_right, (1280, 720), model)
    R = cv2.Rodrigues(np.radians([0.5, -2.0, 0.3]))[0]
    centre_right = np.array([62.0, 1.0, -0.5])  # right camera centre in the left frame, mm
    T = -R @ centre_right
    rig = calibrate_rig(_synthetic_pairs(left, right, R, T), (1280, 720), model=model)
    assert rig.baseline_mm == pytest.approx(np.linalg.norm(centre_right), rel=0.005)
    assert rig.extra["epipolar_rms_px"] < 0.1
    # a point at known depth: rectified disparity gives it back through the same convention
    p = np.array([[40.0, -30.0, 750.0]])
    ul = left.project(p)
    ur = right.project(p @ R.T + T)
    d = rig.rectify_points(ul, "left")[:, 0] - rig.rectify_points(ur, "right")[:, 0]
    assert d[0] > 0
    z_rect = (rig.R1 @ p[0])[2]
    assert rig.depth_from_disparity(d)[0] == pytest.approx(z_rect, rel=0.01)


def test_swapped_rig_warns() -> None:
    K = np.array([[800.0, 0, 639.5], [0, 800.0, 359.5], [0, 0, 1]])
    cam = CameraModel(K, np.zeros(5), (1280, 720))
    R = np.eye(3)
    T = np.array([60.0, 0.0, 0.0])  # 'right' camera actually 60 mm to the left
    rig = calibrate_rig(_synthetic_pairs(cam, cam, R, T), (1280, 720), left=cam, right=cam)
    assert "swap" in rig.extra.get("warning", "")


def test_load_rig_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="rig file not found"):
        load_rig(tmp_path / "none.yaml")
    K = np.array([[800.0, 0, 639.5], [0, 800.0, 359.5], [0, 0, 1]])
    cam = CameraModel(K, np.zeros(5), (1280, 720))
    T = np.array([-60.0, 0.0, 0.0])
    rig = calibrate_rig(_synthetic_pairs(cam, cam, np.eye(3), T), (1280, 720), left=cam, right=cam)
    text = save_rig(rig, tmp_path / "rig.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("\nQ:", "\nQQ:"))
    with pytest.raises(InputError, match=r"bad\.yaml.*'Q'"):
        load_rig(bad)
    bad.write_text(text.replace("right:", "rechts:"))
    with pytest.raises(InputError, match=r"bad\.yaml.*'right'"):
        load_rig(bad)


@needs_data
def test_cli_calibrate_rig(tmp_path: Path, capsys) -> None:
    out = tmp_path / "rig.yaml"
    rc = main(
        [
            "calibrate-rig",
            str(SAMPLES),
            str(SAMPLES),
            "--left-pattern",
            "left*.jpg",
            "--right-pattern",
            "right*.jpg",
            "--board",
            "9x6",
            "--square-mm",
            "25",
            "--out",
            str(out),
        ]
    )
    assert rc == 0 and out.is_file()
    assert "epipolar" in capsys.readouterr().out
