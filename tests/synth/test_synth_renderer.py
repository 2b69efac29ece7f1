"""Ground-truth renderer: geometry, timing and truth files checked against independent code.

OpenCV (projectPoints, fisheye.projectPoints, findChessboardCornersSB, calibrateCamera,
phaseCorrelate) is the independent reference: the renderer's own projection code is never
used to check itself.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.synth import (
    Renderer,
    camera_pose_from_scene,
    load_scene,
    plan_captures,
)
from motionstereo.synth.scene import BeltProfile


def _cv_project(renderer: Renderer, pts_world: np.ndarray, view: str = "left") -> np.ndarray:
    pose = camera_pose_from_scene(renderer.scene, view)
    rvec = cv2.Rodrigues(pose.rotation_cam_from_world)[0]
    tvec = pose.translation_cam_from_world_mm
    cam = renderer.camera
    if cam.model == "fisheye":
        uv, _ = cv2.fisheye.projectPoints(
            pts_world.reshape(-1, 1, 3), rvec, tvec, cam.camera_matrix, cam.dist_coeffs
        )
    else:
        uv, _ = cv2.projectPoints(pts_world, rvec, tvec, cam.camera_matrix, cam.dist_coeffs)
    return uv.reshape(-1, 2)


def _detect(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    found, corners = cv2.findChessboardCornersSB(gray, pattern, flags=cv2.CALIB_CB_ACCURACY)
    assert found, "chessboard not found in the rendered image"
    # the saddle-point refinement is unbiased on curved (distorted) squares
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    refined = cv2.cornerSubPix(gray, corners.astype(np.float32), (4, 4), (-1, -1), criteria)
    return refined.reshape(-1, 2)


def _match_order(detected: np.ndarray, expected: np.ndarray) -> np.ndarray:
    """Detected corners may come in reverse order; pick the order closest to expected."""
    forward = np.linalg.norm(detected - expected, axis=1)
    backward = np.linalg.norm(detected[::-1] - expected, axis=1)
    return forward if forward.mean() < backward.mean() else backward


@pytest.mark.slow
@pytest.mark.parametrize("lens", ["pinhole", "fisheye"])
def test_board_corners_land_where_opencv_projects_them(lens: str) -> None:
    preset = "chessboard-intrinsics" if lens == "pinhole" else "chessboard-intrinsics-fisheye"
    scene = load_scene(preset, {"frames": 4, "camera": {"read_noise_dn": 0.0,
                                                         "shot_noise_gain_dn": 0.0}})
    renderer = Renderer(scene)
    board = renderer.boards[0]
    errors = []
    for k in range(4):
        image, _ = renderer.render(0.0, frame_index=k)
        R, t = board.poses[k]
        pts = np.column_stack([board.corners_mm, np.zeros(len(board.corners_mm))]) @ R.T + t
        expected = _cv_project(renderer, pts)
        errors.append(_match_order(_detect(image, (9, 6)), expected))
    err = np.concatenate(errors)
    assert np.median(err) < 0.05, f"median corner error {np.median(err):.3f} px"
    assert err.max() < 0.15, f"largest corner error {err.max():.3f} px"


def _expected_belt_corners(renderer: Renderer, t_start_s: float) -> np.ndarray:
    """Where OpenCV projects the belt board's corners, each at its own row's instant."""
    corners = renderer.belt_board_corners_mm
    v = np.full(len(corners), renderer.camera.height / 2)
    for _ in range(8):  # the row decides the instant, the instant decides the row
        t = t_start_s + v * renderer.line_time_s + renderer.exposure_s / 2
        pts = np.column_stack([corners[:, 0] + renderer.profile.travel_mm(t), corners[:, 1],
                               np.zeros(len(corners))])
        uv = _cv_project(renderer, pts)
        v = uv[:, 1]
    return uv


@pytest.mark.slow
@pytest.mark.parametrize("line_time_s", [0.0, 4.0e-5])
def test_belt_points_move_exactly_the_commanded_travel(line_time_s: float) -> None:
    """Tilted, distorted lab camera; rolling shutter shears the board by row."""
    scene = load_scene("chessboard-belt", {"frames": 2, "camera": {
        "line_time_s": line_time_s, "read_noise_dn": 0.0, "shot_noise_gain_dn": 0.0}})
    renderer = Renderer(scene)
    positions = []
    for t_s in (0.75, 0.85):
        image, truth = renderer.render(t_s)
        expected = _expected_belt_corners(renderer, t_s)
        detected = _detect(image, (9, 6))
        if np.linalg.norm(detected[0] - expected[0]) > np.linalg.norm(detected[-1] - expected[0]):
            detected = detected[::-1]
        err = np.linalg.norm(detected - expected, axis=1)
        assert np.median(err) < 0.05 and err.max() < 0.15, (np.median(err), err.max())
        assert np.abs((detected - expected).mean(axis=0)).max() < 0.01  # no bias at all
        assert np.all(truth.height_mm[truth.mask == 0] == 0.0)
        positions.append((detected, expected))
    moved = positions[1][0] - positions[0][0]
    commanded = positions[1][1] - positions[0][1]
    assert np.abs(moved - commanded).max() < 0.2
    assert np.median(np.linalg.norm(moved, axis=1)) > 50  # the board really travelled
    if line_time_s > 0:
        # the shear is real and matches: corners on lower rows were exposed later
        still = load_scene("chessboard-belt", {"frames": 2, "camera": {
            "read_noise_dn": 0.0, "shot_noise_gain_dn": 0.0}})
        reference = _expected_belt_corners(Renderer(still), 0.75)
        shear = positions[0][0][:, 0] - reference[:, 0]
        rows = reference[:, 1]
        slope = np.polyfit(rows, shear, 1)[0]
        speed_px_s = np.median(np.linalg.norm(commanded, axis=1)) / 0.1
        assert slope == pytest.approx(speed_px_s * line_time_s, rel=0.05)


@pytest.mark.slow
def test_heights_depths_and_rig_geometry_agree() -> None:
    scene = load_scene("lab-sd", {"frames": 1})
    renderer = Renderer(scene)
    t0 = 0.8
    image, truth = renderer.render(t0)
    assert image.shape == (360, 640, 3) and image.dtype == np.uint8
    mask, height, depth = truth.mask, truth.height_mm, truth.depth_mm
    assert np.all(height[mask == 0] == 0.0) and np.all(height[mask == 255] == 0.0)
    # every pixel's depth, pushed along its ray into the world, lands at its height
    rays = renderer.camera.pixel_rays()
    pose = camera_pose_from_scene(scene)
    pts_world = (rays * depth[..., None]) @ pose.rotation_world_from_cam.T
    pts_world += pose.centre_world_mm
    ok = np.isfinite(depth)
    assert ok.mean() > 0.99
    np.testing.assert_allclose(pts_world[ok][:, 2], height[ok], atol=2e-3)
    # the apex, cast exactly: projected with OpenCV, its ray's height is 140 mm
    obj = renderer.objects[0]
    t_mid = t0 + renderer.exposure_s / 2
    apex_world = np.array([obj.position_mm[0] + renderer.profile.travel_mm(t_mid),
                           obj.position_mm[1], 140.0])
    uv = _cv_project(renderer, apex_world[None])
    _, h_apex, ids = renderer.cast(uv, t_mid)
    assert ids[0] == 1
    assert abs(h_apex[0] - 140.0) < 0.5
    assert 138.0 < np.nanmax(height[mask == 1]) <= 140.0 + 1e-3


def test_a_sliding_object_moves_over_the_belt_by_its_own_velocity() -> None:
    """An object with ``slide_mm_s`` (a fish sliding as the vessel rolls) is where the belt
    and its own velocity put it: its apex, projected with OpenCV, is cast there at 140 mm;
    where the belt alone would carry it, the ray meets the pyramid's side far lower."""
    slide = np.array([-40.0, 25.0])
    scene = load_scene("lab-sd", {"frames": 1})
    scene["objects"][0]["slide_mm_s"] = slide.tolist()
    renderer = Renderer(scene)
    obj = renderer.objects[0]
    for t_s in (0.6, 1.0):
        at_rest = np.array([obj.position_mm[0] + renderer.profile.travel_mm(t_s),
                            obj.position_mm[1], 140.0])
        apex = at_rest + np.array([*(slide * t_s), 0.0])
        _, h_apex, ids = renderer.cast(_cv_project(renderer, apex[None]), t_s)
        assert ids[0] == 1 and abs(h_apex[0] - 140.0) < 0.5
        _, h_rest, _ = renderer.cast(_cv_project(renderer, at_rest[None]), t_s)
        assert h_rest[0] < 140.0 - 20.0  # moved by 29 and 47 mm: down the pyramid's side
    still = load_scene("lab-sd", {"frames": 1})
    assert Renderer(still).objects[0].slides is False and obj.slides


@pytest.mark.slow
def test_masks_depth_and_meshes_agree() -> None:
    import open3d as o3d

    scene = load_scene("sea", {"frames": 1, "camera": {"image_size": [640, 360],
                                                      "focal_px": [280.0, 280.0],
                                                      "principal_point_px": [323.0, 176.0]}})
    renderer = Renderer(scene)
    t0 = 1.2
    _, truth = renderer.render(t0)
    mask, height, depth = truth.mask, truth.height_mm, truth.depth_mm
    objects = (mask > 0) & (mask < 255)
    assert objects.sum() > 500, "the sea scene should show fish at t = 1.2 s"
    assert np.all(np.isfinite(height[objects])) and np.all(height[objects] > 0)
    rays = renderer.camera.pixel_rays()
    pose = camera_pose_from_scene(scene)
    pts = (rays * depth[..., None]) @ pose.rotation_world_from_cam.T + pose.centre_world_mm
    rows = np.broadcast_to(np.arange(mask.shape[0])[:, None], mask.shape)
    belt = renderer.profile.travel_mm(renderer.row_times_s(t0))[rows]
    for obj in renderer.objects:
        sel = mask == obj.index
        if sel.sum() < 20:
            continue
        p_belt = pts[sel].copy()
        p_belt[:, 0] -= belt[sel]
        p_obj = (p_belt - np.array([*obj.position_mm, 0.0])) @ obj.rotation
        mesh = o3d.t.geometry.TriangleMesh()
        mesh.vertex.positions = o3d.core.Tensor(obj.vertices.astype(np.float32))
        mesh.triangle.indices = o3d.core.Tensor(obj.triangles)
        rc = o3d.t.geometry.RaycastingScene()
        rc.add_triangles(mesh)
        dist = rc.compute_distance(o3d.core.Tensor(p_obj.astype(np.float32))).numpy()
        assert np.percentile(dist, 99.5) < 0.02, (obj.index, dist.max())


@pytest.mark.slow
def test_chessboard_intrinsics_clip_calibrates_to_the_truth() -> None:
    scene = load_scene("chessboard-intrinsics", {"frames": 14})
    renderer = Renderer(scene)
    obj_pts, img_pts = [], []
    board = renderer.boards[0]
    grid = np.column_stack([board.corners_mm, np.zeros(len(board.corners_mm))]).astype(
        np.float32
    )
    for k in range(14):
        image, _ = renderer.render(0.0, frame_index=k)
        obj_pts.append(grid)
        img_pts.append(_detect(image, (9, 6)).astype(np.float32))
    size = renderer.camera.image_size
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_pts, img_pts, size, None, None)
    fx_true = renderer.camera.focal_px[0]
    assert abs(K[0, 0] / fx_true - 1) < 0.005, (K[0, 0], fx_true)
    assert rms < 0.2
    # distortion: the two models place image points within a fraction of a pixel
    xy = np.random.default_rng(0).uniform([-0.6, -0.33], [0.6, 0.33], (500, 2))
    true_uv = renderer.camera.normalized_to_pixels(renderer.camera.distort_normalized(xy))
    pts = np.column_stack([xy, np.ones(len(xy))])
    est_uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    # compare shapes of the distortion, not K: project with the true K and estimated dist
    est_uv_true_k, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3),
                                         renderer.camera.camera_matrix, dist)
    assert np.abs(est_uv_true_k.reshape(-1, 2) - true_uv).max() < 1.0
    assert np.median(np.linalg.norm(est_uv.reshape(-1, 2) - true_uv, axis=1)) < 0.5


def test_recorded_timestamps_differ_exactly_where_frames_were_dropped() -> None:
    scene = load_scene("sea", {"frames": 300})
    captures = plan_captures(scene)
    t_true = np.array([c.t_true_s for c in captures])
    t_rec = np.array([c.t_recorded_s for c in captures])
    dropped = np.array([c.dropped_before for c in captures])
    interval = 1 / scene["camera"]["fps"]
    gap = np.diff(t_true) - np.diff(t_rec)
    assert dropped[1:].sum() > 5, "the sea preset drops frames"
    np.testing.assert_allclose(gap, dropped[1:] * interval, atol=1e-9)
    assert np.all((np.abs(gap) > 1e-6) == (dropped[1:] > 0))
    clean = plan_captures(load_scene("lab", {"frames": 40}))
    assert all(c.dropped_before == 0 and c.t_recorded_s == c.t_true_s for c in clean)


def test_belt_profile_integrates_exactly() -> None:
    prof = BeltProfile({"profile": "keyframes",
                        "keyframes": [[0.0, 100.0], [1.0, 300.0], [2.0, 0.0], [3.0, 0.0]]})
    t = np.linspace(0, 4, 4001)
    numeric = np.concatenate([[0], np.cumsum((prof.speed_mm_s(t)[1:] +
                                              prof.speed_mm_s(t)[:-1]) / 2 * np.diff(t))])
    np.testing.assert_allclose(prof.travel_mm(t), numeric, atol=1e-6)
    assert prof.travel_mm(2.5) == pytest.approx(prof.travel_mm(3.5))  # stopped belt
    sine = BeltProfile({"profile": "sine", "mean_mm_s": 200.0, "amplitude_mm_s": 50.0,
                        "period_s": 2.0})
    numeric = np.concatenate([[0], np.cumsum((sine.speed_mm_s(t)[1:] +
                                              sine.speed_mm_s(t)[:-1]) / 2 * np.diff(t))])
    np.testing.assert_allclose(sine.travel_mm(t), numeric, atol=1e-4)


@pytest.mark.slow
def test_scene_errors_name_the_key(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: lab\ncamera: {focal: 3}\n")
    with pytest.raises(InputError, match=r"camera\.focal"):
        load_scene(bad)
    with pytest.raises(InputError, match="no such scene file"):
        load_scene(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match=r"objects\[0\]\.kind"):
        load_scene("lab", {"objects": [{"kind": "teapot"}]})
    # a lens whose distortion folds back inside the image has no ray per pixel
    with pytest.raises(InputError, match="distortion"):
        Renderer(load_scene("sea", {"frames": 1, "camera": {
            "distortion": [-0.30, 0.09, 0.0, 0.0, -0.012]}}))


@pytest.mark.slow
def test_render_clip_writes_the_documented_layout(tmp_path) -> None:
    import av

    from motionstereo.camera.formats import load_camera
    from motionstereo.synth import render_clip

    scene = load_scene("sea", {"frames": 6, "camera": {
        "image_size": [320, 180], "focal_px": [140.0, 140.0],
        "principal_point_px": [161.0, 88.0], "line_time_s": 0.000175},
        "recorder": {"drop_probability": 0.4}})
    out = render_clip(scene, tmp_path / "clip")
    assert (out / "DONE").exists()
    cam = load_camera(out / "camera.yaml")
    assert cam.image_size == (320, 180)
    np.testing.assert_allclose(cam.dist_coeffs, scene["camera"]["distortion"])
    rows = np.genfromtxt(out / "truth/frames.csv", delimiter=",", names=True)
    assert len(rows) == 6
    with av.open(str(out / "clip.mp4")) as container:
        stream = container.streams.video[0]
        pts = [float(f.pts * f.time_base) for f in container.decode(stream)]
    np.testing.assert_allclose(pts, rows["t_recorded_s"], atol=1e-4)
    for k in range(6):
        h = np.load(out / f"truth/height_mm/{k:06d}.npy")
        m = cv2.imread(str(out / f"truth/mask/{k:06d}.png"), cv2.IMREAD_UNCHANGED)
        assert h.dtype == np.float32 and h.shape == (180, 320) and m.shape == (180, 320)
    rig = json.loads((out / "truth/rig.json").read_text())
    assert rig["belt_distance_mm"] == pytest.approx(1290.0)
    objects = json.loads((out / "truth/objects/objects.json").read_text())
    assert len(objects["objects"]) == 6
    assert all(o["volume_mm3"] > 0 for o in objects["objects"])


def test_an_interlaced_camera_exposes_its_second_field_half_an_interval_later() -> None:
    """Each field of an interlaced frame is the progressive camera's image at its own
    instant: the first field's rows at the frame's start, the other rows half a frame
    interval later (the truth is taken per row at the same instants)."""
    camera = {"image_size": [160, 90], "focal_px": [125.0, 125.0],
              "principal_point_px": [80.2, 44.7], "read_noise_dn": 0.0,
              "shot_noise_gain_dn": 0.0, "motion_blur_samples": 1}
    order = "bottom-first"  # (the odd rows first: top-first's offsets are checked below)
    progressive = Renderer(load_scene("lab-sd", {"frames": 1, "camera": camera}))
    interlaced = Renderer(load_scene("lab-sd", {"frames": 1, "camera": {
        **camera, "interlace": order}}))
    t_s, half_s = 0.7, 0.5 / progressive.fps
    image, truth = interlaced.render(t_s)
    first = 0 if order == "top-first" else 1
    at_start, truth_start = progressive.render(t_s)
    later, truth_later = progressive.render(t_s + half_s)
    for rows, (ref_image, ref_truth) in ((slice(first, None, 2), (at_start, truth_start)),
                                         (slice(1 - first, None, 2), (later, truth_later))):
        assert np.array_equal(truth.height_mm[rows], ref_truth.height_mm[rows])
        assert np.array_equal(truth.mask[rows], ref_truth.mask[rows])
        assert np.abs(image[rows].astype(int) - ref_image[rows].astype(int)).max() <= 1
    assert (truth.mask[first::2] == 1).sum() > 500  # the pyramid is in view
    # the two fields do disagree: the pyramid moved by 1/60 s x 620 mm/s between them
    assert not np.array_equal(truth_start.mask[1 - first::2], truth_later.mask[1 - first::2])
    np.testing.assert_allclose(interlaced.row_times_s(t_s) - progressive.row_times_s(t_s),
                               np.where(np.arange(90) % 2 == 1, 0.0, half_s))
    interlaced.interlace = "top-first"
    np.testing.assert_allclose(interlaced.row_offsets_s(), np.where(np.arange(90) % 2 == 0,
                               0.0, half_s))


def test_a_defocused_lens_spreads_the_image_by_its_gaussian_and_leaves_the_truth() -> None:
    """``camera.defocus_px`` spreads each frame by a Gaussian of that sigma before the
    sensor: without noise or vignetting the frame is the sharp one blurred by it, to the
    8-bit rounding; the truth is the sharp scene's."""
    camera = {"image_size": [160, 90], "focal_px": [125.0, 125.0],
              "principal_point_px": [80.2, 44.7], "read_noise_dn": 0.0,
              "shot_noise_gain_dn": 0.0, "vignetting": 0.0, "motion_blur_samples": 1}
    sharp = Renderer(load_scene("lab-sd", {"frames": 1, "camera": camera}))
    soft = Renderer(load_scene("lab-sd", {"frames": 1, "camera": {**camera,
                                                                  "defocus_px": 2.0}}))
    image, truth = sharp.render(0.3)
    blurred, blurred_truth = soft.render(0.3)
    assert np.array_equal(truth.height_mm, blurred_truth.height_mm, equal_nan=True)
    expected = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 2.0,
                                borderType=cv2.BORDER_REFLECT)
    # (the sharp frame was rounded to 8 bits before this blur, the soft one after it)
    assert np.abs(blurred.astype(np.float32) - expected).max() <= 1.5
    # the texture's fine detail is gone: the Laplacian's spread falls several times
    def detail(img: np.ndarray) -> float:
        return float(np.std(cv2.Laplacian(img[..., 1].astype(np.float32), cv2.CV_32F)))
    assert detail(blurred) < 0.3 * detail(image)
    with pytest.raises(InputError, match=r"camera\.defocus_px"):
        load_scene("lab-sd", {"camera": {"defocus_px": -1.0}})


def test_a_flickering_light_scales_each_row_by_the_sine_over_its_exposure() -> None:
    """``camera.flicker_amplitude`` at ``flicker_hz``: each row's brightness is scaled by the
    light's sine averaged over the row's exposure (a global shutter: one gain per frame; a
    rolling one: bands); the truth is the steady scene's."""
    camera = {"image_size": [160, 90], "focal_px": [125.0, 125.0],
              "principal_point_px": [80.2, 44.7], "read_noise_dn": 0.0,
              "shot_noise_gain_dn": 0.0, "vignetting": 0.0, "motion_blur_samples": 1,
              "exposure_s": 0.002}
    for line_time_s in (0.0, 1e-4):
        steady = Renderer(load_scene("lab-sd", {"frames": 1, "camera": {
            **camera, "line_time_s": line_time_s}}))
        image, truth = steady.render(0.3)
        cam = {**camera, "flicker_amplitude": 0.2, "flicker_hz": 100.0,
               "line_time_s": line_time_s}
        lit = Renderer(load_scene("lab-sd", {"frames": 1, "camera": cam}))
        flickered, lit_truth = lit.render(0.3)
        assert np.array_equal(truth.height_mm, lit_truth.height_mm, equal_nan=True)
        t_mid = 0.3 + line_time_s * np.arange(90) + 0.001
        # the sine's mean over [t - e/2, t + e/2] is sin(2 pi f t) sinc(f e)
        gain = 1 + 0.2 * np.sinc(100.0 * 0.002) * np.sin(2 * np.pi * 100.0 * t_mid)
        expected = image.astype(np.float64) * gain[:, None, None]
        bright = (expected > 20) & (expected < 235)
        ratio = flickered.astype(np.float64)[bright] / image.astype(np.float64)[bright]
        # (the steady frame was rounded to 8 bits before this gain: 0.5 x 1.2, then 0.5)
        assert np.abs(flickered.astype(np.float64) - expected)[bright].max() <= 1.15
        assert np.ptp(ratio) > (0.1 if line_time_s else 0.0)  # bands, or one gain
    with pytest.raises(InputError, match=r"camera\.flicker_amplitude"):
        load_scene("lab-sd", {"camera": {"flicker_amplitude": 1.5}})
