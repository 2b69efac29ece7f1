"""Belt geometry without a board on the belt: from a binocular clip of the running belt
(``calibrate-belt CLIP --rig``), and from four corners scaled by the belt's measured travel
(``--corners`` with ``--travel-mm`` / ``--belt-speed-mm-s``), against the renderer's truth.

One small tilted binocular clip (640x360, 12 frames, the camera 8 x 4 degrees off vertical,
the belt 15 degrees across the image) and a 4-frame clip of a belt standing still.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.belt.from_rig import (
    binocular_clip_paths,
    common_translation_inliers,
    fit_disparity_plane,
    plane_from_disparity_plane,
    sample_frame_starts,
)
from motionstereo.belt.geometry import load_belt
from motionstereo.camera.formats import load_camera
from motionstereo.camera.rig import save_rig
from motionstereo.cli import main
from motionstereo.errors import InputError
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry, true_rig
from motionstereo.video.source import open_source

SMALL = {"image_size": [640, 360], "focal_px": [500.0, 500.0],
         "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


@pytest.fixture(scope="module")
def tilted(tmp_path_factory) -> tuple[Path, Path]:
    """The tilted binocular clip and its exact rig.yaml."""
    folder = tmp_path_factory.mktemp("tilted")
    render_clip(load_scene("binocular", {"frames": 12, "camera": {
        **SMALL, "tilt_deg": [8.0, 4.0], "belt_direction_deg": 15.0}}), folder)
    return folder, save_rig(true_rig(folder), folder / "rig.yaml")


@pytest.mark.slow
def test_calibrate_belt_from_rig_matches_truth(tilted, tmp_path: Path, capsys) -> None:
    folder, rig_path = tilted
    out = tmp_path / "belt.yaml"
    assert main(["calibrate-belt", str(folder), "--rig", str(rig_path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "plane RMS" in printed and "mm per frame" in printed
    geo = load_belt(out)  # the camera is embedded: the file stands alone
    truth = true_belt_geometry(folder)
    assert abs(geo.belt_distance_mm / truth.belt_distance_mm - 1) < 0.003
    assert _angle_deg(geo.belt_normal, truth.belt_normal) < 0.2  # the plane's tilt
    assert _angle_deg(geo.belt_direction, truth.belt_direction) < 0.3
    assert np.allclose(geo.camera.camera_matrix, load_camera(folder / "camera.yaml").camera_matrix)
    # the ROI lies on the belt: nearly the truth's (which keeps 15 mm off the belt edges)
    x, y, w, h = geo.roi
    tx, ty, tw, th = truth.roi
    overlap = max(0, min(x + w, tx + tw) - max(x, tx)) * max(0, min(y + h, ty + th) - max(y, ty))
    assert overlap > 0.85 * tw * th and w * h < 1.2 * tw * th


@pytest.mark.slow
def test_rig_diagnostics_and_explicit_right_clip(tilted) -> None:
    from motionstereo.belt.from_rig import estimate_from_rig_clip
    from motionstereo.camera.rig import load_rig

    folder, rig_path = tilted
    geo = estimate_from_rig_clip(folder / "left.mp4", load_rig(rig_path),
                                 right=folder / "right.mp4", n_samples=3, gap_frames=2)
    e = geo.extra
    speed = json.loads((folder / "truth" / "rig.json").read_text())["belt_speed"]["speed_mm_s"]
    assert e["frames_used"] == 3 and e["inliers"] > 1000
    assert e["plane_rms_mm"] < 2.0 and e["disparity_rms_px"] < 0.1
    assert abs(e["travel_per_frame_mm"] * 30.0 / speed - 1) < 0.003
    assert abs(e["tilt_deg"] - math.degrees(math.acos(true_belt_geometry(folder).belt_normal[2]))
               ) < 0.2


@pytest.mark.slow
def test_image_folders_timed_by_fps(tilted, tmp_path: Path, capsys) -> None:
    """A binocular recording as two image folders (left/, right/), timed by --fps."""
    folder, rig_path = tilted
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
        for i, (_, frame) in enumerate(open_source(folder / f"{side}.mp4")):
            cv2.imwrite(str(tmp_path / side / f"frame_{i:03d}.png"), frame)
    out = tmp_path / "belt.yaml"
    assert main(["calibrate-belt", str(tmp_path), "--rig", str(rig_path), "--fps", "30",
                 "--samples", "3", "--out", str(out)]) == 0
    speed_mm_s = float(re.search(r"\(([\d.]+) mm/s\)", capsys.readouterr().out).group(1))
    assert abs(speed_mm_s / 620.0 - 1) < 0.005  # the folder's frame times, from --fps
    geo, truth = load_belt(out), true_belt_geometry(folder)
    assert abs(geo.belt_distance_mm / truth.belt_distance_mm - 1) < 0.003
    assert _angle_deg(geo.belt_normal, truth.belt_normal) < 0.2
    assert main(["calibrate-belt", str(tmp_path), "--rig", str(rig_path), "--out",
                 str(out)]) == 1  # a folder needs a timing
    assert "--fps" in capsys.readouterr().err


@pytest.mark.slow
def test_unsynchronised_right_camera_is_compensated(tmp_path: Path) -> None:
    from motionstereo.belt.from_rig import estimate_from_rig_clip

    folder = tmp_path / "offset"
    render_clip(load_scene("binocular", {
        "frames": 8, "binocular": {"baseline_mm": 62.0, "right_time_offset_s": 0.005},
        "camera": {**SMALL, "tilt_deg": [8.0, 4.0], "belt_direction_deg": 15.0}}), folder)
    rig, truth = true_rig(folder), true_belt_geometry(folder)
    plain = estimate_from_rig_clip(folder, rig, n_samples=3)
    # the belt moves 3.1 mm between the two exposures: 5 % off in Z_b
    assert abs(plain.belt_distance_mm / truth.belt_distance_mm - 1) > 0.02
    geo = estimate_from_rig_clip(folder, rig, n_samples=3, time_offset_s=0.005)
    assert abs(geo.belt_distance_mm / truth.belt_distance_mm - 1) < 0.003
    assert _angle_deg(geo.belt_normal, truth.belt_normal) < 0.2
    assert _angle_deg(geo.belt_direction, truth.belt_direction) < 0.3
    assert geo.extra["time_offset_s"] == 0.005 and geo.extra["offset_passes"] >= 2


@pytest.mark.slow
def test_belt_standing_still_is_refused(tmp_path: Path, capsys) -> None:
    folder = tmp_path / "still"
    render_clip(load_scene("binocular", {
        "frames": 4, "belt": {"speed": {"profile": "constant", "speed_mm_s": 0.0}},
        "camera": {"image_size": [320, 180], "focal_px": [250.0, 250.0],
                   "principal_point_px": [160.4, 89.3], "motion_blur_samples": 1}}), folder)
    rig = save_rig(true_rig(folder), tmp_path / "rig.yaml")
    rc = main(["calibrate-belt", str(folder), "--rig", str(rig), "--out",
               str(tmp_path / "belt.yaml")])
    err = capsys.readouterr().err
    assert rc == 1 and "does not move" in err and str(folder) in err
    assert not (tmp_path / "belt.yaml").exists()


@pytest.mark.slow
def test_plain_belt_under_objects_is_refused_not_fitted_to_them(tmp_path: Path, capsys) -> None:
    """The oblique plain blue belt (about 1 DN of texture after H.264) with the box and the
    cylinder in view: every stereo point that moves lies on them, and their dominant plane
    (the box's faces) has nearly half of them beneath it. Refused by name, no belt.yaml
    (fitted to the objects it read Z_b 703 mm for 780)."""
    folder = tmp_path / "oblique"
    texture = {"kind": "noise", "feature_mm": 2.5, "contrast": 0.26, "mean": 0.6}
    render_clip(load_scene("oblique-binocular-sd", {"frames": 8, "objects": [
        {"kind": "box", "size_mm": [200.0, 150.0, 150.0], "position_mm": [-250.0, 60.0],
         "yaw_deg": 0.0, "texture": texture, "tint": [0.9, 0.76, 0.58]},
        {"kind": "cylinder", "size_mm": [110.0, 220.0], "position_mm": [-600.0, 150.0],
         "yaw_deg": 0.0, "texture": texture, "tint": [0.92, 0.9, 0.84]}]}), folder)
    rig = save_rig(true_rig(folder), tmp_path / "rig.yaml")
    out = tmp_path / "belt.yaml"
    assert main(["calibrate-belt", str(folder), "--rig", str(rig), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    share = int(re.search(r"(\d+) % of the \d+ points that move like the belt lie beneath",
                          err).group(1))
    assert share > 20 and str(folder) in err and "--board" in err
    assert not out.exists()


def _truth_corners(folder: Path, length_mm: float = 500.0, width_mm: float = 200.0
                   ) -> np.ndarray:
    """Raw left pixels of a belt rectangle about the camera's nadir (c0 -> c1 along travel)."""
    cam = json.loads((folder / "truth" / "rig.json").read_text())["cameras"]["left"]
    R, t = np.asarray(cam["R_cam_from_world"]), np.asarray(cam["t_cam_from_world_mm"])
    x, y = length_mm / 2, width_mm / 2
    rect = np.array([[-x, -y, 0], [x, -y, 0], [x, y, 0], [-x, y, 0]], float)
    camera = load_camera(folder / "camera.yaml")
    uv = camera.project(rect @ R.T + t)
    assert np.all((uv > 0) & (uv < camera.image_size))
    return uv


@pytest.mark.slow
def test_plain_belt_is_refused_by_name(tmp_path: Path, capsys) -> None:
    """A belt without texture: no stereo points on it, no travel to scale corners by."""
    folder = tmp_path / "plain"
    render_clip(load_scene("binocular", {
        "frames": 6, "belt": {"texture": {"kind": "plain", "mean": 0.6, "contrast": 0.01,
                                          "feature_mm": 4.0}},
        "camera": {"image_size": [320, 180], "focal_px": [250.0, 250.0],
                   "principal_point_px": [160.4, 89.3], "motion_blur_samples": 1}}), folder)
    rig = save_rig(true_rig(folder), tmp_path / "rig.yaml")
    out = tmp_path / "belt.yaml"
    assert main(["calibrate-belt", str(folder), "--rig", str(rig), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    # the objects' points are matched but lie on a plane their motion leaves: not the belt
    assert "no belt plane found" in err and str(folder) in err and "--board" in err
    corners = ",".join(f"{v:.4f}" for v in _truth_corners(folder, 300.0, 160.0).ravel())
    assert main(["calibrate-belt", str(folder / "left.mp4"), "--camera",
                 str(folder / "camera.yaml"), "--corners", corners, "--travel-mm", "100",
                 "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "travel was measured between only" in err and "left.mp4" in err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("scale", ["--travel-mm", "--belt-speed-mm-s"])
def test_corners_scaled_by_belt_travel(tilted, tmp_path: Path, scale: str, capsys) -> None:
    folder, _ = tilted
    truth = load_truth(folder)
    value = (truth.belt_mm(len(truth.frames["frame"]) - 1) - truth.belt_mm(0)
             if scale == "--travel-mm" else truth.rig["belt_speed"]["speed_mm_s"])
    out = tmp_path / "belt.yaml"
    corners = ",".join(f"{v:.4f}" for v in _truth_corners(folder).ravel())
    rc = main(["calibrate-belt", str(folder / "left.mp4"), "--camera",
               str(folder / "camera.yaml"), "--corners", corners, scale, f"{value:.6f}",
               "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0 and "belt travel" in printed
    length_mm, width_mm = (float(v) for v in re.search(
        r"rectangle ([\d.]+) x ([\d.]+) mm", printed).groups())
    assert abs(length_mm / 500 - 1) < 0.005 and abs(width_mm / 200 - 1) < 0.005
    geo = load_belt(out)
    true_geo = true_belt_geometry(folder)
    assert abs(geo.px_per_mm / true_geo.px_per_mm - 1) < 0.005
    assert abs(geo.belt_distance_mm / true_geo.belt_distance_mm - 1) < 0.005


def test_corners_need_one_scale(tilted, tmp_path: Path, capsys) -> None:
    folder, _ = tilted
    corners = ",".join(f"{v:.4f}" for v in _truth_corners(folder).ravel())
    base = ["calibrate-belt", "--camera", str(folder / "camera.yaml"), "--corners", corners,
            "--out", str(tmp_path / "b.yaml")]
    assert main(base) == 1 and "one scale" in capsys.readouterr().err
    assert main([*base, "--belt-width-mm", "440", "--travel-mm", "100"]) == 1
    assert "one scale" in capsys.readouterr().err
    assert main([*base, "--travel-mm", "100"]) == 1  # no clip to measure the travel on
    assert "needs CLIP" in capsys.readouterr().err


# ------------------------------------------------------------------------------ helpers
def test_disparity_plane_round_trip_and_ransac(tilted) -> None:
    folder, _ = tilted
    rig = true_rig(folder)
    truth = true_belt_geometry(folder)
    n, zb = truth.belt_normal, truth.belt_distance_mm
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [639, 359], (600, 2))
    K = rig.P1[:, :3]
    rays = (np.linalg.solve(K, np.column_stack([uv, np.ones(len(uv))]).T).T) @ rig.R1
    z_rect = ((rays * (zb / (rays @ n))[:, None]) @ rig.R1.T)[:, 2]
    d = rig.focal_px * rig.baseline_mm / z_rect + rng.normal(0, 0.05, len(uv))
    d[:100] += rng.uniform(1.5, 6.0, 100)  # objects above the belt
    coef, inl = fit_disparity_plane(uv, d)
    assert inl[:100].sum() == 0 and inl[100:].mean() > 0.95
    normal, distance = plane_from_disparity_plane(rig, coef)
    assert _angle_deg(normal, n) < 0.05 and abs(distance - zb) < 0.5
    with pytest.raises(InputError, match="too few"):
        fit_disparity_plane(uv[:2], d[:2])


def test_a_plane_with_moving_points_beneath_is_not_the_belt() -> None:
    from motionstereo.belt.from_rig import RigBeltSettings, _check_nothing_beneath

    rng = np.random.default_rng(3)
    uv = rng.uniform([0, 0], [639, 359], (500, 2))
    coef = np.array([0.01, 0.04, 30.0])  # the belt's disparity plane
    d = np.column_stack([uv, np.ones(len(uv))]) @ coef + rng.normal(0, 0.05, len(uv))
    d[:150] += rng.uniform(2.0, 8.0, 150)  # objects, nearer than the belt
    d[150:155] -= 3.0  # a few mismatches beyond it
    settings = RigBeltSettings()
    _check_nothing_beneath(uv, d, coef, settings, "clip.mp4")  # the belt: nothing raised
    top = coef + [0.0, 0.0, 5.0]  # a plane through the objects: the belt lies beneath it
    with pytest.raises(InputError, match=r"clip.mp4: .* 8\d % of the 500 points .* beneath"):
        _check_nothing_beneath(uv, d, top, settings, "clip.mp4")


def test_common_translation_and_frame_sampling() -> None:
    rng = np.random.default_rng(2)
    D = np.array([20.0, 1.0, -0.5]) + rng.normal(0, 0.2, (200, 3))
    D[:30] = rng.normal(0, 0.2, (30, 3))  # static points
    T, ok = common_translation_inliers(D)
    assert not ok[:30].any() and ok[30:].mean() > 0.95
    assert np.allclose(T, [20.0, 1.0, -0.5], atol=0.1)
    assert sample_frame_starts(12, 6, 1) == [0, 2, 4, 6, 8, 10]
    assert sample_frame_starts(3, 6, 1) == [0, 1]
    assert sample_frame_starts(1, 6, 1) == []


def test_binocular_clip_paths(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="binocular clip folder"):
        binocular_clip_paths(tmp_path / "missing.mp4")
    (tmp_path / "left.mp4").write_bytes(b"x")
    with pytest.raises(InputError, match="no right clip"):
        binocular_clip_paths(tmp_path)
    (tmp_path / "right").mkdir()
    assert binocular_clip_paths(tmp_path) == (tmp_path / "left.mp4", tmp_path / "right")
