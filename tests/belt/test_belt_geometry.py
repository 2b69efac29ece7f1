"""Belt geometry from projected board corners, from four belt corners; aligner; belt.yaml."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.estimate import estimate_belt_geometry, largest_rectangle
from motionstereo.belt.geometry import (
    BeltGeometry,
    geometry_from_belt_corners,
    geometry_from_plane,
    load_belt,
    save_belt,
)
from motionstereo.camera.calibrate import BoardSpec
from motionstereo.camera.formats import save_camera
from motionstereo.errors import InputError
from tests.helpers.belt_scenes import belt_scene, board_views, make_camera

BOARD = BoardSpec(9, 6, 25.0)


def score(geo: BeltGeometry, R: np.ndarray, t: np.ndarray, *, distance_mm: float) -> dict:
    """Row drift of belt-fixed points over the full aligned width, scale and Z_b errors."""
    aligner = FrameAligner(geo)
    _, y, _, h = geo.roi
    uu, vv = np.meshgrid(np.linspace(0, geo.aligned_width - 1, 15), np.linspace(y, y + h - 1, 7))
    pc = geo.belt_point_to_camera(np.stack([uu.ravel(), vv.ravel()], 1))
    pw = (pc - t) @ R
    pw[:, 2] = 0.0
    steps = np.linspace(-200, 200, 9)
    tr = []
    for s in steps:
        uv = geo.camera.project((pw + [s, 0, 0]) @ R.T + t)
        w, hh = geo.camera.image_size
        inside = (uv >= 0).all(1) & (uv[:, 0] <= w - 1) & (uv[:, 1] <= hh - 1)
        al = aligner.raw_to_aligned(uv)
        al[~inside] = np.nan
        tr.append(al)
    tr = np.stack(tr)
    ok = np.all(np.isfinite(tr), axis=2)
    drift = [np.ptp(tr[ok[:, j], j, 1]) for j in range(tr.shape[1]) if ok[:, j].sum() > 1]
    scale = [
        np.polyfit(steps[ok[:, j]], tr[ok[:, j], j, 0], 1)[0]
        for j in range(tr.shape[1])
        if ok[:, j].sum() > 1
    ]
    span = np.nanmax(tr[..., 0]) - np.nanmin(tr[..., 0])
    return {
        "drift_px": float(np.max(drift)),
        "span_px": float(span),
        "scale_rel": float(np.median(scale)) / geo.px_per_mm - 1,
        "zb_err_mm": geo.belt_distance_mm - distance_mm,
    }


@pytest.mark.parametrize("model", ["pinhole", "fisheye"])
@pytest.mark.parametrize(("tilt", "yaw"), [(0.0, 0.0), (10.0, 30.0)])
def test_board_clip_estimation(model: str, tilt: float, yaw: float) -> None:
    cam = make_camera(model, (960, 600))
    R, t, D = belt_scene(tilt_deg=tilt, yaw_deg=yaw, distance_mm=600.0)
    views = board_views(cam, BOARD, R, t, travel_mm=np.linspace(0, 300, 24), noise_px=0.05)
    assert len(views) >= 10
    geo = estimate_belt_geometry(views, cam)
    sc = score(geo, R, t, distance_mm=D)
    assert sc["span_px"] > 0.8 * geo.aligned_width * 0.5
    assert sc["drift_px"] < 0.05
    assert abs(sc["scale_rel"]) < 0.002
    assert abs(sc["zb_err_mm"]) < 1.0
    assert geo.belt_direction @ (R @ [1.0, 0, 0]) > np.cos(np.radians(0.05))
    assert geo.extra["bundle_rms_px"] < 0.1


def test_board_thickness_and_flip() -> None:
    """A board order flipped by the detector in some frames and a 3 mm thick board."""
    cam = make_camera("pinhole", (960, 600))
    R, t, D = belt_scene(tilt_deg=5.0, yaw_deg=-20.0, distance_mm=700.0)
    # the board surface (world z = 0 of board_views) is 3 mm above the belt, so the camera is
    # D - 3 mm above it
    views = board_views(cam, BOARD, R, t + R @ [0, 0, 3.0], travel_mm=np.linspace(0, 250, 16))
    for v in views[::3]:
        v.image_points = v.image_points[::-1].copy()
    geo = estimate_belt_geometry(views, cam, board_thickness_mm=3.0)
    assert geo.belt_distance_mm == pytest.approx(D, abs=0.05)
    assert geo.belt_direction @ (R @ [1.0, 0, 0]) > 0.99999


def test_board_must_move() -> None:
    cam = make_camera("pinhole", (960, 600))
    R, t, _ = belt_scene(tilt_deg=0.0, yaw_deg=0.0)
    views = board_views(cam, BOARD, R, t, travel_mm=np.zeros(6))
    assert len(views) == 6
    with pytest.raises(InputError, match="did not move"):
        estimate_belt_geometry(views, cam)


@pytest.mark.parametrize("model", ["pinhole", "fisheye"])
def test_four_corners(model: str) -> None:
    cam = make_camera(model, (960, 600))
    R, t, D = belt_scene(tilt_deg=10.0, yaw_deg=25.0, distance_mm=800.0)
    width = 400.0
    rect_w = np.array([[-200, -200, 0], [200, -200, 0], [200, 200, 0], [-200, 200, 0]], float)
    corners = cam.project(rect_w @ R.T + t)
    geo = geometry_from_belt_corners(cam, corners, width)
    assert geo.belt_distance_mm == pytest.approx(D, abs=1e-6)
    assert geo.extra["rectangle_length_mm"] == pytest.approx(400.0, abs=1e-6)
    assert geo.extra["orthogonality_deg"] < 1e-6
    assert geo.belt_direction @ (R @ [1.0, 0, 0]) == pytest.approx(1.0, abs=1e-12)
    sc = score(geo, R, t, distance_mm=D)
    assert sc["drift_px"] < 1e-6 and abs(sc["scale_rel"]) < 1e-9
    _, _, w, h = geo.roi
    assert w == pytest.approx(400 * geo.px_per_mm, abs=2) and h == pytest.approx(
        width * geo.px_per_mm, abs=2
    )
    with pytest.raises(InputError, match="--corners"):
        geometry_from_belt_corners(cam, corners[:3], width)


def test_aligner_single_remap_matches_two_steps() -> None:
    cam = make_camera("pinhole", (640, 400))
    R, _, _ = belt_scene(tilt_deg=8.0, yaw_deg=15.0, distance_mm=500.0)
    geo = geometry_from_plane(cam, R @ [0, 0, -1.0], 500.0, R @ [1.0, 0, 0])
    aligner = FrameAligner(geo)
    rng = np.random.default_rng(0)
    raw = cv2.GaussianBlur(rng.uniform(0, 255, (400, 640)).astype(np.float32), (0, 0), 4)
    one = aligner.align(raw)
    mx, my = cam.undistort_maps()
    und = cv2.remap(raw, mx, my, cv2.INTER_LINEAR)
    two = cv2.warpPerspective(und, geo.homography, geo.aligned_size, flags=cv2.INTER_LINEAR)
    inner = cv2.erode(aligner.valid_mask.astype(np.uint8), np.ones((15, 15), np.uint8)) > 0
    assert inner.mean() > 0.3
    assert np.median(np.abs(one - two)[inner]) < 0.3  # interpolating twice vs once
    # points both ways
    pts = np.array([[100.5, 50.25], [320.0, 200.0], [600.0, 380.0]])
    back = aligner.aligned_to_raw(aligner.raw_to_aligned(pts))
    np.testing.assert_allclose(back, pts, atol=1e-6)
    # the aligned image at the mapped points holds the raw image's values there
    from scipy.ndimage import map_coordinates

    q = aligner.raw_to_aligned(pts)
    raw_val = map_coordinates(raw, [pts[:, 1], pts[:, 0]], order=1)
    al_val = map_coordinates(one, [q[:, 1], q[:, 0]], order=1)
    np.testing.assert_allclose(al_val, raw_val, atol=0.5)
    aligner_roi = FrameAligner(geo, crop_to_roi=True)
    assert aligner_roi.align(raw).shape[::-1] == tuple(geo.roi[2:])


def test_belt_yaml_roundtrip(tmp_path: Path) -> None:
    cam = make_camera("fisheye", (640, 400))
    R, _, _ = belt_scene(tilt_deg=10.0, yaw_deg=30.0, distance_mm=650.0)
    geo = geometry_from_plane(cam, R @ [0, 0, -1.0], 650.0, R @ [1.0, 0, 0], roi=(5, 6, 70, 80))
    emb = load_belt(save_belt(geo, tmp_path / "embedded.yaml"))
    cam_path = save_camera(cam, tmp_path / "cams" / "camera.yaml")
    ref = load_belt(save_belt(geo.with_camera_path(cam_path), tmp_path / "belt.yaml"))
    assert "cams/camera.yaml" in (tmp_path / "belt.yaml").read_text()
    for back in (emb, ref):
        np.testing.assert_allclose(back.homography, geo.homography, rtol=1e-12)
        assert back.aligned_size == geo.aligned_size and back.roi == (5, 6, 70, 80)
        assert back.px_per_mm == pytest.approx(geo.px_per_mm)
        assert back.belt_distance_mm == pytest.approx(650.0)
        assert back.camera.model == "fisheye"
        np.testing.assert_allclose(back.belt_direction, geo.belt_direction, atol=1e-12)
    # direction and normal are recovered from the homography when a file lacks them
    text = (tmp_path / "embedded.yaml").read_text()
    lines = text.splitlines()
    keep = []
    skip = False
    for ln in lines:
        if ln.startswith(("belt_direction:", "belt_normal:")):
            skip = True
            continue
        if skip and ln.startswith(" "):
            continue
        skip = False
        keep.append(ln)
    (tmp_path / "minimal.yaml").write_text("\n".join(keep) + "\n")
    mini = load_belt(tmp_path / "minimal.yaml")
    np.testing.assert_allclose(mini.belt_direction, geo.belt_direction, atol=1e-9)
    np.testing.assert_allclose(mini.belt_normal, geo.belt_normal, atol=1e-9)


@pytest.mark.parametrize(
    "key",
    [
        "homography",
        "aligned_width",
        "aligned_height",
        "px_per_mm",
        "belt_distance_mm",
        "roi",
        "camera",
    ],
)
def test_belt_yaml_missing_key(tmp_path: Path, key: str) -> None:
    cam = make_camera("pinhole", (640, 400))
    geo = geometry_from_plane(cam, [0, 0.1, 1.0], 600.0, [1.0, 0, 0])
    text = save_belt(geo, tmp_path / "belt.yaml").read_text()
    bad = tmp_path / "bad_belt.yaml"
    bad.write_text(text.replace(f"\n{key}:", f"\nx_{key}:"))
    with pytest.raises(InputError) as info:
        load_belt(bad)
    assert "bad_belt.yaml" in str(info.value) and repr(key) in str(info.value)


def test_belt_yaml_bad_values(tmp_path: Path) -> None:
    cam = make_camera("pinhole", (640, 400))
    geo = geometry_from_plane(cam, [0, 0.1, 1.0], 600.0, [1.0, 0, 0])
    text = save_belt(geo, tmp_path / "belt.yaml").read_text()
    bad = tmp_path / "neg.yaml"
    bad.write_text(text.replace("px_per_mm: ", "px_per_mm: -"))
    with pytest.raises(InputError, match=r"neg\.yaml.*'px_per_mm'"):
        load_belt(bad)
    bad.write_text(text.replace("belt_distance_mm: ", "belt_distance_mm: abc #"))
    with pytest.raises(InputError, match=r"neg\.yaml.*'belt_distance_mm'"):
        load_belt(bad)
    missing_cam = tmp_path / "ref.yaml"
    save_belt(geo.with_camera_path(tmp_path / "gone.yaml"), missing_cam)
    with pytest.raises(InputError, match=r"gone\.yaml"):
        load_belt(missing_cam)


def test_largest_rectangle() -> None:
    m = np.zeros((40, 50), bool)
    m[5:20, 3:45] = True
    m[2:38, 20:25] = True
    assert largest_rectangle(m) == (3, 5, 42, 15)
    assert largest_rectangle(np.zeros((4, 4), bool))[2] == 0


def test_cli_corners_mode(tmp_path: Path, capsys) -> None:
    from motionstereo.cli import main

    cam = make_camera("pinhole", (960, 600))
    cam_path = save_camera(cam, tmp_path / "camera.yaml")
    R, t, D = belt_scene(tilt_deg=6.0, yaw_deg=-12.0, distance_mm=750.0)
    rect = np.array([[-250, -220, 0], [250, -220, 0], [250, 220, 0], [-250, 220, 0]], float)
    c = cam.project(rect @ R.T + t)
    out = tmp_path / "belt.yaml"
    rc = main(
        [
            "calibrate-belt",
            "--camera",
            str(cam_path),
            "--corners",
            ",".join(f"{v:.6f}" for v in c.ravel()),
            "--belt-width-mm",
            "440",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    assert "rectangle 500.0 x 440.0 mm" in capsys.readouterr().out
    geo = load_belt(out)
    assert geo.belt_distance_mm == pytest.approx(D, abs=0.01)
    assert geo.camera_path is not None and Path(geo.camera_path).name == "camera.yaml"
    rc = main(
        [
            "calibrate-belt",
            "--camera",
            str(cam_path),
            "--corners",
            "1,2,3",
            "--belt-width-mm",
            "440",
            "--out",
            str(out),
        ]
    )
    assert rc == 1 and "--corners" in capsys.readouterr().err


def _seen_above_belt(geo, uv_aligned: np.ndarray, height_mm: float) -> np.ndarray:
    """Where the camera sees (aligned px, ``(N, 2)``, those inside its raw frame only) the
    points ``height_mm`` straight above the belt points seen at ``uv_aligned`` (not on
    those pixels' rays: a tall point is seen elsewhere)."""
    on_belt = geo.belt_point_to_camera(uv_aligned, 0.0)
    normal = np.asarray(geo.belt_normal, float) / np.linalg.norm(geo.belt_normal)
    points = on_belt - height_mm * normal  # the normal points from the camera to the belt
    raw = geo.camera.project(points)
    width, height = geo.camera.image_size
    visible = ((raw[:, 0] >= 0) & (raw[:, 0] <= width - 1) & (raw[:, 1] >= 0)
               & (raw[:, 1] <= height - 1))
    return geo.camera_point_to_aligned(points)[visible]


def test_object_room_holds_every_tall_point_the_camera_sees() -> None:
    """A point up to max height above any belt-ROI position, seen by the camera, lies in the
    room; with a zero height the room is the belt ROI."""
    from motionstereo.belt.align import object_room_roi, with_object_room

    cam = make_camera("pinhole", (640, 400))
    R, _, _ = belt_scene(tilt_deg=30.0, yaw_deg=5.0, distance_mm=600.0)
    geo = geometry_from_plane(cam, R @ [0, 0, -1.0], 600.0, R @ [1.0, 0, 0])
    aligner = FrameAligner(geo)
    inside = aligner.valid_mask
    x, y, w, h = largest_rectangle(cv2.erode(inside.astype(np.uint8), np.ones((101, 101))) > 0)
    geo.roi = (x, y, w, h)
    assert object_room_roi(aligner, 0.0) == geo.roi
    rx, ry, rw, rh = object_room_roi(aligner, 250.0)
    assert rw * rh > 1.2 * w * h  # an oblique camera sees tall objects far beyond the belt
    uu, vv = np.meshgrid(np.linspace(x, x + w, 21), np.linspace(y, y + h, 21))
    base = np.stack([uu.ravel(), vv.ravel()], 1)
    for height in (50.0, 150.0, 250.0):
        s = _seen_above_belt(geo, base, height)
        assert len(s) > 50
        outside = ((s[:, 0] < x) | (s[:, 0] > x + w) | (s[:, 1] < y) | (s[:, 1] > y + h))
        assert outside.sum() > 10, height  # seen beyond the belt ROI: the room's reason
        assert np.all((s[:, 0] >= rx - 1) & (s[:, 0] <= rx + rw + 1) & (s[:, 1] >= ry - 1)
                      & (s[:, 1] <= ry + rh + 1))
    roomy = with_object_room(aligner, 250.0)
    assert roomy.geometry.roi == (rx, ry, rw, rh) and roomy.map_x is aligner.map_x
    assert roomy.align(np.zeros((400, 640), np.uint8)).shape == (rh, rw)
    assert aligner.geometry.roi == (x, y, w, h)  # the belt geometry is left as it was
    with pytest.raises(InputError, match="between the belt and the camera"):
        object_room_roi(aligner, 600.0)


def test_object_room_reaches_along_the_belt_for_an_oblique_camera() -> None:
    """Beside the belt, 45 degrees off vertical (issue 19's `oblique`), the belt ROI's ends
    along the belt are set by its near edge, where the view is narrowest; a tall object
    near an end shows past it, and the room holds it there too (the room used to widen the
    ROI across the travel only, and stopped at its ends)."""
    from motionstereo.belt.align import object_room_roi

    cam = make_camera("pinhole", (640, 360))
    R, _, _ = belt_scene(tilt_deg=45.0, yaw_deg=0.0, distance_mm=780.0)
    geo = geometry_from_plane(cam, R @ [0, 0, -1.0], 780.0, R @ [1.0, 0, 0])
    aligner = FrameAligner(geo)
    # the belt: a band of aligned rows (the view's nearest row to the nadir is its
    # narrowest along the belt), as far along as the view allows
    rows = np.zeros_like(aligner.valid_mask)
    rows[200:500] = True
    x, y, w, h = largest_rectangle(aligner.valid_mask & rows)
    geo.roi = (x, y, w, h)
    rx, ry, rw, rh = object_room_roi(aligner, 250.0)
    assert rx < x - 50 and rx + rw > x + w + 50  # it reaches past both ends of the ROI
    # points up to 250 mm above the belt's rows, anywhere along the ROI and 100 mm past its
    # ends, that the camera sees, lie in the room
    ends_mm = 100.0 * geo.px_per_mm
    uu, vv = np.meshgrid(np.linspace(x - ends_mm, x + w + ends_mm, 41),
                         np.linspace(y, y + h, 21))
    base = np.stack([uu.ravel(), vv.ravel()], 1)
    for height in (0.0, 150.0, 250.0):
        s = _seen_above_belt(geo, base, height)
        beyond = (s[:, 0] < x) | (s[:, 0] > x + w)
        assert beyond.sum() > 20, height  # the camera sees them past the ROI's ends
        assert np.all((s[:, 0] >= rx - 1) & (s[:, 0] <= rx + rw + 1) & (s[:, 1] >= ry - 1)
                      & (s[:, 1] <= ry + rh + 1)), height
    # the room stays within what the camera sees: every column holds a pixel in view
    assert aligner.valid_mask[ry : ry + rh, rx : rx + rw].any(axis=0).all()



def test_object_room_holds_every_tall_object_the_camera_sees_on_the_belt(tmp_path: Path
                                                                         ) -> None:
    """The belt goes on past the ROI's ends along the belt: `oblique-sd`'s camera (45 degrees
    off vertical, beside the belt) sees its far edge 177 px past the ROI's end, which the
    near edge sets. A tall object standing there, which the camera sees, lies in the room
    too (issue 19: the room reached only as far as the ROI's corners lifted to the maximum
    height, and the cylinder, 13 px past the ROI's end, showed its top past the room's end
    in the earlier frame of pairs 20-23: cut, though the camera saw all of it)."""
    from motionstereo.belt.align import object_room_roi
    from motionstereo.synth import load_scene, render_clip
    from motionstereo.synth.truth import true_belt_geometry

    render_clip(load_scene("oblique-sd", {"frames": 1, "camera": {"motion_blur_samples": 1}}),
                tmp_path)
    geo = true_belt_geometry(tmp_path)
    aligner = FrameAligner(geo)
    x, y, w, h = geo.roi
    top_mm = 250.0
    rx, ry, rw, rh = object_room_roi(aligner, top_mm)
    # feet on the belt's rows wherever along the belt the camera sees them
    valid = aligner.valid_mask
    seen_cols = np.flatnonzero(valid[y : y + h].any(axis=0))
    uu, vv = np.meshgrid(np.arange(seen_cols[0], seen_cols[-1] + 1, 4.0),
                         np.arange(y, y + h, 10.0))
    feet = np.stack([uu.ravel(), vv.ravel()], 1)
    feet = feet[valid[feet[:, 1].astype(int), feet[:, 0].astype(int)]]
    # how far the ROI's corners lifted to the top reach (the room's ends before)
    nadir_u = geo.aligned_camera_matrix[0, 2]
    z_b = geo.belt_distance_mm
    lifted = nadir_u + (np.array([x, x + w]) - nadir_u) * z_b / (z_b - top_mm)
    past_lifted = 0
    width, height_px = geo.camera.image_size
    for height in (100.0, 175.0, top_mm):
        # the point ``height`` straight above each foot (the normal points to the belt)
        points = geo.belt_point_to_camera(feet) - height * np.asarray(geo.belt_normal)
        raw = geo.camera.project(points)
        visible = ((raw[:, 0] >= 0) & (raw[:, 0] <= width - 1) & (raw[:, 1] >= 0)
                   & (raw[:, 1] <= height_px - 1))
        s = geo.camera_point_to_aligned(points)[visible]
        past_lifted += int(((s[:, 0] < lifted[0] - 5) | (s[:, 0] > lifted[1] + 5)).sum())
        inside = ((s[:, 0] >= rx - 1) & (s[:, 0] <= rx + rw + 1) & (s[:, 1] >= ry - 1)
                  & (s[:, 1] <= ry + rh + 1))
        assert inside.all(), (height, s[~inside][:5], (rx, ry, rw, rh))
    assert past_lifted > 100, past_lifted  # tops the old room's ends cut
    assert valid[ry : ry + rh, rx : rx + rw].any(axis=0).all()
