"""Camera calibration: real OpenCV / ROS data, rendered boards, outliers, video, ChArUco."""

from __future__ import annotations

from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from motionstereo.camera.calibrate import (
    BoardDetector,
    BoardSpec,
    BoardView,
    OutlierRule,
    calibrate_camera,
    calibrate_views,
    collect_views,
    project_board,
)
from motionstereo.camera.formats import load_camera
from motionstereo.camera.model import CameraModel
from motionstereo.errors import InputError
from tests.helpers.camera_render import ChessboardRenderer, rot, spread_poses

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
SAMPLES = DATA / "opencv-samples"
needs_data = pytest.mark.skipif(not SAMPLES.is_dir(), reason="shared data not present")

CAMERAS = {
    "pinhole": CameraModel(
        np.array([[700.0, 0, 318.5], [0, 701.5, 201.2], [0, 0, 1]]),
        np.array([-0.28, 0.09, 0.0006, -0.0004, -0.012]),
        (640, 400),
    ),
    "fisheye": CameraModel(
        np.array([[260.0, 0, 322.5], [0, 259.0, 198.2], [0, 0, 1]]),
        np.array([0.05, -0.02, 0.01, -0.003]),
        (640, 400),
        "fisheye",
    ),
}
BOARD = BoardSpec(9, 6, 20.0)


def truth_reprojection_px(res, truth: CameraModel, poses) -> float:
    """Largest distance between truth-projected board corners and their projection with the
    estimated intrinsics and the estimated pose of each view (px)."""
    obj = BOARD.object_points()
    worst = 0.0
    for view, rvec, tvec in zip(res.views, res.rvecs, res.tvecs, strict=True):
        R, t = poses[int(view.name)]
        true_uv = truth.project(obj @ R.T + t)
        est_uv = project_board(res.camera, view.object_points, rvec, tvec)
        if np.linalg.norm(est_uv[0] - true_uv[0]) > np.linalg.norm(est_uv[0] - true_uv[-1]):
            est_uv = est_uv[::-1]  # the detector numbered the corners from the other end
        worst = max(worst, float(np.max(np.linalg.norm(est_uv - true_uv, axis=1))))
    return worst


# ---------------------------------------------------------------------------------- real data
@needs_data
def test_opencv_left_reference_pipeline() -> None:
    """OpenCV's sample pipeline (fixed 11 px sub-pixel window) reproduces its reference."""
    ref = load_camera(SAMPLES / "left_intrinsics.yml")
    det = BoardDetector(BoardSpec(9, 6, 25.0), window_fraction=None)
    views, size, _ = collect_views(SAMPLES, det.board, pattern="left*.jpg", detector=det)
    assert len(views) == 13
    res = calibrate_views(views, size, fix_aspect_ratio=True)
    assert not res.rejected
    assert res.camera.focal_px[0] == pytest.approx(ref.focal_px[0], rel=0.005)
    assert abs(res.rms_px - ref.rms_px) < 0.05


@needs_data
def test_opencv_left_default() -> None:
    """Default corner refinement: the window never spans two corners, so RMS drops well below
    the reference (its left02 corners move by up to ~6 px with an 11 px window)."""
    ref = load_camera(SAMPLES / "left_intrinsics.yml")
    res = calibrate_camera(SAMPLES, BoardSpec(9, 6, 25.0), pattern="left*.jpg")
    assert len(res.views) == 13
    assert res.camera.focal_px[0] == pytest.approx(ref.focal_px[0], rel=0.005)
    assert res.camera.focal_px[1] == pytest.approx(ref.focal_px[1], rel=0.005)
    assert res.rms_px < ref.rms_px
    assert len(res.per_view_rms_px) == 13 and np.all(res.per_view_rms_px < 0.5)
    assert 0.2 < res.coverage < 0.9
    assert any("corner" in w for w in res.warnings)  # the board never reached 3 corners
    assert "per-view RMS" in res.report()


@pytest.mark.slow
@needs_data
def test_fisheye_ros() -> None:
    ref = load_camera(DATA / "fisheye-ros" / "ost.yaml")
    res = calibrate_camera(DATA / "fisheye-ros", BoardSpec(8, 6, 1.0), model="fisheye")
    assert res.camera.model == "fisheye" and len(res.views) >= 20
    assert res.camera.focal_px[0] == pytest.approx(ref.focal_px[0], rel=0.01)
    assert res.camera.focal_px[1] == pytest.approx(ref.focal_px[1], rel=0.01)


@needs_data
def test_charuco_detection_real_photo() -> None:
    board = BoardSpec(5, 7, 40.0, "charuco", marker_mm=20.0)
    view = BoardDetector(board).detect(cv2.imread(str(SAMPLES / "choriginal.jpg"), 0))
    assert view is not None and len(view.ids) >= 20
    np.testing.assert_allclose(view.object_points, board.object_points()[view.ids])


# ---------------------------------------------------------------------------------- rendered
@pytest.fixture(scope="module", params=["pinhole", "fisheye"])
def rendered(request) -> tuple[CameraModel, list[np.ndarray], list]:
    cam = CAMERAS[request.param]
    poses = spread_poses(cam, BOARD, 14, distance_mm=cam.focal_px[0] * 0.5, seed=3)
    renderer = ChessboardRenderer(cam, BOARD)
    return cam, [renderer.render(R, t, seed=i) for i, (R, t) in enumerate(poses)], poses


@pytest.mark.slow
def test_rendered_calibration_accuracy(rendered) -> None:
    truth, images, poses = rendered
    det = BoardDetector(BOARD)
    views = [v for i, g in enumerate(images) if (v := det.detect(g, str(i))) is not None]
    assert len(views) >= 10
    res = calibrate_views(views, truth.image_size, model=truth.model)
    for est_f, true_f in zip(res.camera.focal_px, truth.focal_px, strict=True):
        assert est_f == pytest.approx(true_f, rel=0.003)
    assert truth_reprojection_px(res, truth, poses) < 0.2
    assert res.rms_px < 0.2


@pytest.mark.slow
@pytest.mark.parametrize("rendered", ["pinhole"], indirect=True)
def test_video_frame_selection(tmp_path: Path, rendered) -> None:
    """Sharp frames are preferred over blurred ones, and a video calibrates like images."""
    truth, images, _ = rendered
    path = tmp_path / "board.mp4"
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=10)
        stream.width, stream.height = truth.image_size
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "4"}
        for img in images:
            blurred = cv2.GaussianBlur(img, (0, 0), 3.0)
            for frame in (img, blurred, img, blurred):
                rgb = cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB)
                out.mux(stream.encode(av.VideoFrame.from_ndarray(rgb, format="rgb24")))
        out.mux(stream.encode())
    views, size, searched = collect_views(path, BOARD, max_views=12)
    assert size == truth.image_size and searched == 4 * len(images)
    assert len(views) == 12
    idx = [int(v.name.split()[1]) for v in views]
    assert all(i % 2 == 0 for i in idx)  # never a blurred frame
    assert len({i // 4 for i in idx}) >= 10  # spread over the poses, not duplicates
    res = calibrate_views(views, size)
    assert res.camera.focal_px[0] == pytest.approx(truth.focal_px[0], rel=0.005)


# ---------------------------------------------------------------------------------- projected
def _projected_views(
    cam: CameraModel, n: int, *, noise: float, seed: int = 0, centred: bool = False
) -> list[BoardView]:
    rng = np.random.default_rng(seed)
    obj = BOARD.object_points()
    if centred:
        poses = [(rot(*rng.uniform(-30, 30, 2), 0.0), None) for _ in range(n)]
        out = []
        for R, _ in poses:
            t = np.array([0.0, 0.0, 450.0]) - R @ obj.mean(0)
            out.append((R, t))
        poses = out
    else:
        poses = spread_poses(cam, BOARD, n, distance_mm=cam.focal_px[0] * 0.5, seed=seed)
    views = []
    for i, (R, t) in enumerate(poses):
        uv = cam.project(obj @ R.T + t) + rng.normal(0, noise, (len(obj), 2))
        views.append(BoardView(f"v{i}", uv, obj.copy(), np.arange(len(obj)), 1.0))
    return views


def test_outlier_view_rejected() -> None:
    cam = CAMERAS["pinhole"]
    views = _projected_views(cam, 14, noise=0.05)
    rng = np.random.default_rng(1)
    views[5].image_points = views[5].image_points + rng.normal(0, 3.0, (54, 2))
    res = calibrate_views(views, cam.image_size)
    assert [name for name, _ in res.rejected] == ["v5"]
    assert all(v.name != "v5" for v in res.views)
    assert res.camera.focal_px[0] == pytest.approx(700.0, rel=0.002)
    assert any("outlier" in w for w in res.warnings)


def test_corner_warning_and_coverage() -> None:
    cam = CAMERAS["pinhole"]
    central = calibrate_views(
        _projected_views(cam, 10, noise=0.05, centred=True), cam.image_size,
        outliers=OutlierRule(max_rejections=0),
    )
    assert not any(central.corners_reached.values())
    assert any("never reached" in w for w in central.warnings)
    spread = calibrate_views(_projected_views(cam, 14, noise=0.05), cam.image_size)
    assert spread.coverage > central.coverage


def test_too_few_views_and_bad_board() -> None:
    cam = CAMERAS["pinhole"]
    with pytest.raises(InputError, match="at least"):
        calibrate_views(_projected_views(cam, 2, noise=0.0), cam.image_size)
    with pytest.raises(InputError, match="square"):
        BoardSpec(9, 6, 0.0)
    with pytest.raises(InputError, match="not found"):
        collect_views([str(SAMPLES / "aloeL.jpg")], BoardSpec(9, 6, 25.0))


def test_charuco_synthetic_calibration() -> None:
    """ChArUco boards: detection of partial views and calibration (ideal pinhole warps)."""
    board = BoardSpec(7, 5, 30.0, "charuco", marker_mm=22.0)
    px_per_mm = 4.0
    art = board.charuco_board().generateImage((int(7 * 30 * px_per_mm), int(5 * 30 * px_per_mm)))
    art = cv2.GaussianBlur(art, (0, 0), 0.25 * px_per_mm)  # against aliasing in the warp
    K = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    S = np.diag([1 / px_per_mm, 1 / px_per_mm, 1.0])  # art pixel -> board mm
    det = BoardDetector(board)
    rng = np.random.default_rng(4)
    views = []
    for i in range(14):
        R = rot(*rng.uniform(-40, 40, 2), rng.uniform(-20, 20))
        centre = np.array([105.0, 75.0, 0.0])
        target = np.array([rng.uniform(-90, 90), rng.uniform(-60, 60), rng.uniform(420, 650)])
        t = target - R @ centre
        H = K @ np.stack([R[:, 0], R[:, 1], t], axis=1) @ S
        # art pixel centres sit at (i + 0.5) / px_per_mm mm
        H = H @ np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
        img = cv2.warpPerspective(art, H, (640, 480), flags=cv2.INTER_LINEAR, borderValue=128)
        v = det.detect(img, f"c{i}")
        if v is not None:
            views.append(v)
    assert len(views) >= 8
    res = calibrate_views(views, (640, 480), zero_tangent=True, fix_k3=True)
    assert res.camera.focal_px[0] == pytest.approx(600.0, rel=0.005)
