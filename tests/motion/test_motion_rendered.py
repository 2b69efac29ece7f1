"""Belt motion on clips from the renderer (motionstereo.synth), against its exact truth.

Small clips keep the suite short; the full-size acceptance figures are measured by
``benchmarks``-style runs reported in the issue.
"""

from __future__ import annotations

import csv
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.belt.align import FrameAligner
from motionstereo.belt.geometry import save_belt
from motionstereo.camera.formats import load_camera
from motionstereo.motion.measure import BeltMotion
from motionstereo.motion.tracker import BeltTracker
from motionstereo.video.source import open_source
from tests.helpers.motion_clips import read_frames_csv, render, truth_geometry

# six boxes over a 440 mm belt: ~40 % of the belt in view is covered at mid-clip
BOXES = [
    {"kind": "box", "size_mm": [170.0, 165.0, h], "position_mm": [x, y], "yaw_deg": yaw}
    for (x, y, h, yaw) in [
        (-560.0, -105.0, 60.0, 5.0), (-560.0, 105.0, 110.0, -8.0), (-300.0, -100.0, 40.0, 0.0),
        (-300.0, 110.0, 90.0, 12.0), (-40.0, -105.0, 120.0, -3.0), (-40.0, 100.0, 70.0, 20.0),
    ]
]


def _measure(out: Path, *, markers: str | None = None, use_masks: bool = True,
             margin_mm: float = 15.0, keypoint_interval: int = 0):
    camera = load_camera(out / "camera.yaml")
    geometry = truth_geometry(out, margin_mm=margin_mm)
    aligner = FrameAligner(geometry, crop_to_roi=True)
    x, y, w, h = geometry.roi
    motion = BeltMotion(marker_dictionary=markers, keypoint_interval=keypoint_interval)
    times, estimates = [], []
    for i, (t_s, frame) in enumerate(open_source(out / "clip.mp4")):
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        fg = None
        if use_masks:
            m = cv2.imread(str(out / "truth" / "mask" / f"{i:06d}.png"), cv2.IMREAD_UNCHANGED)
            mx, my = aligner.map_x[y : y + h, x : x + w], aligner.map_y[y : y + h, x : x + w]
            fg = cv2.remap((m != 0).astype(np.uint8), mx, my, cv2.INTER_NEAREST,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=1) != 0
        estimates.append(motion.measure(aligner.align(gray), foreground=fg))
        times.append(t_s)
    assert camera.image_size == geometry.camera.image_size
    truth = read_frames_csv(out)
    true_px = np.diff(truth["belt_mid_mm"]) * geometry.px_per_mm
    return np.array(times), estimates, true_px, geometry, motion


@pytest.fixture(scope="module")
def loaded_clip(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "lab-sd-loaded"
    return render("lab-sd", out, {"frames": 14, "objects": BOXES,
                                  "camera": {"motion_blur_samples": 1}})


@pytest.mark.slow
def test_textured_belt_with_objects(loaded_clip: Path) -> None:
    masks = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
             for p in sorted((loaded_clip / "truth" / "mask").glob("*.png"))]
    belt_or_obj = np.array([(m != 255).sum() for m in masks])
    cover = np.array([((m > 0) & (m < 255)).sum() for m in masks]) / belt_or_obj
    assert cover.max() > 0.3  # the scene really is loaded
    t, est, true_px, geometry, _motion = _measure(loaded_clip)
    travel = np.array([e.travel_px for e in est[1:]])
    assert all(e.ok for e in est[1:])
    err = travel - true_px
    rms = float(np.sqrt(np.mean(err**2)))
    assert rms < 0.05, f"per-frame travel RMS {rms:.4f} px"
    assert abs(err.sum()) < 0.5  # accumulated position error over the clip
    tracker = BeltTracker(px_per_mm=geometry.px_per_mm)
    for ti, e in zip(t, est, strict=True):
        tracker.step(ti, e)
    states = tracker.smoothed()
    pos_err = np.array([s.position_px for s in states[1:]]) - np.cumsum(true_px)
    assert np.max(np.abs(pos_err)) < 0.5
    speed = np.array([s.speed_mm_s for s in states])
    true_speed = read_frames_csv(loaded_clip)["speed_mm_s"]
    assert np.all(np.abs(speed - true_speed) < 3.0)


@pytest.mark.slow
def test_dense_tracking_on_a_loaded_belt_beats_keypoints_on_every_frame(loaded_clip: Path
                                                                         ) -> None:
    """The pipeline's belt motion (dense tracking, keypoints every 6th frame pair here) on
    a belt 30-40 % covered by boxes: every frame measured, closer to the truth than SIFT."""
    *_, true_px, _, _ = _measure(loaded_clip)
    errors = {}
    for interval in (0, 6):
        _, est, _, _, motion = _measure(loaded_clip, keypoint_interval=interval)
        assert all(e.ok for e in est[1:])
        errors[interval] = np.array([e.travel_px for e in est[1:]]) - true_px
        if interval:
            assert motion.counts["phase"] >= len(est) - 4  # keypoints: the first pair, checks
    rms = {k: float(np.sqrt(np.mean(e**2))) for k, e in errors.items()}
    assert rms[6] < 0.01 and rms[6] < rms[0], rms
    assert abs(errors[6].sum()) < 0.1  # accumulated over the clip


@pytest.mark.slow
def test_white_belt_with_markers(tmp_path_factory) -> None:
    out = render("markers", tmp_path_factory.mktemp("synth") / "markers",
                 {"frames": 8, "objects": [], "camera": {
                     "image_size": [640, 360], "focal_px": [500.0, 500.0],
                     "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}})
    _, est, true_px, _, _motion = _measure(out, markers="DICT_4X4_100", margin_mm=0.0)
    assert all(e.ok and e.source == "markers" for e in est[1:])
    err = np.array([e.travel_px for e in est[1:]]) - true_px
    assert float(np.sqrt(np.mean(err**2))) < 0.1


@pytest.mark.slow
def test_belt_motion_cli_finds_markers_past_the_rois_inset(tmp_path_factory,
                                                           tmp_path: Path) -> None:
    """``belt-motion`` with the default ``--markers auto`` on a belt whose ROI stops 15 mm
    inside its edges, as the renderer's exact calibration does: the markers along the edges
    reach past it. Its frames were cropped to the ROI, so none was decoded and the travel
    came from the phase correlation and the objects; they now hold room across the belt."""
    from motionstereo.cli import main

    out = render("markers", tmp_path_factory.mktemp("synth") / "markers-cli",
                 {"frames": 6, "objects": [], "camera": {
                     "image_size": [640, 360], "focal_px": [500.0, 500.0],
                     "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}})
    save_belt(truth_geometry(out, margin_mm=15.0), tmp_path / "belt.yaml")
    csv_path = tmp_path / "motion.csv"
    assert main(["belt-motion", str(out / "clip.mp4"), "--camera", str(out / "camera.yaml"),
                 "--belt", str(tmp_path / "belt.yaml"), "--out", str(csv_path),
                 "--quiet"]) == 0
    rows = list(csv.DictReader(open(csv_path, newline="")))
    assert [r["source"] for r in rows[1:]] == ["markers"] * 5
    mm = np.array([float(r["travel_mm"]) for r in rows[1:]])
    np.testing.assert_allclose(mm, np.diff(read_frames_csv(out)["belt_mid_mm"]), atol=0.15)


@pytest.mark.slow
def test_plain_belt_without_markers_warns(tmp_path_factory) -> None:
    out = render("markers", tmp_path_factory.mktemp("synth") / "plain",
                 {"frames": 10, "objects": [], "belt": {"markers": None}, "camera": {
                     "image_size": [640, 360], "focal_px": [500.0, 500.0],
                     "principal_point_px": [320.9, 178.65], "motion_blur_samples": 1}})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, est, true_px, _, _ = _measure(out, margin_mm=0.0)
    messages = " ".join(str(w.message) for w in caught)
    assert "keypoints failed" in messages
    assert "static background" in messages
    measured = 0
    for e, truth in zip(est[1:], true_px, strict=True):
        # never a silent guess: a measured fallback, flagged, or an explicit failure
        if e.ok:
            measured += 1
            assert e.source == "phase" and "fallback" in e.reason
            assert abs(e.travel_px - truth) < max(3 * e.sigma_px, 0.15)
        else:
            assert e.reason and not np.isfinite(e.travel_px)
    assert measured >= 5  # once a few frames give the static background
    assert not est[1].ok  # the first pair (no background yet) would lock at zero: refused


def test_cli_writes_csv_and_plot(loaded_clip: Path, tmp_path: Path, capsys) -> None:
    from motionstereo.cli import main

    save_belt(truth_geometry(loaded_clip), tmp_path / "belt.yaml")
    out = tmp_path / "motion.csv"
    rc = main(["belt-motion", str(loaded_clip / "clip.mp4"), "--camera",
               str(loaded_clip / "camera.yaml"), "--belt", str(tmp_path / "belt.yaml"),
               "--out", str(out), "--masks", str(loaded_clip / "truth" / "mask"), "--quiet",
               "--no-cross-check"])
    assert rc == 0
    rows = list(csv.DictReader(open(out, newline="")))
    assert list(rows[0])[:7] == ["frame", "t_s", "travel_px", "travel_mm", "sigma_px",
                                 "source", "dropped"]
    truth = read_frames_csv(loaded_clip)
    mm = np.array([float(r["travel_mm"]) for r in rows[1:]])
    np.testing.assert_allclose(mm, np.diff(truth["belt_mid_mm"]), atol=0.1)
    assert all(r["dropped"] == "0" for r in rows)
    np.testing.assert_allclose([float(r["t_s"]) for r in rows], truth["t_true_s"], atol=1e-4)
    img = cv2.imread(str(out.with_suffix(".png")))
    assert img is not None and img.shape[0] > 100
    # bad input: a missing clip, a camera of another resolution: clear errors naming them
    assert main(["belt-motion", str(tmp_path / "nope.mp4"), "--camera",
                 str(loaded_clip / "camera.yaml"), "--belt", str(tmp_path / "belt.yaml"),
                 "--out", str(tmp_path / "x.csv")]) == 1
    assert "nope.mp4" in capsys.readouterr().err
    from motionstereo.camera.formats import save_camera

    small = tmp_path / "small.yaml"
    save_camera(load_camera(loaded_clip / "camera.yaml").with_size((320, 180)), small)
    assert main(["belt-motion", str(loaded_clip / "clip.mp4"), "--camera", str(small),
                 "--belt", str(tmp_path / "belt.yaml"), "--out", str(tmp_path / "y.csv")]) == 1
    assert not (tmp_path / "y.csv").exists()
    assert capsys.readouterr().err.strip()


@pytest.mark.slow
def test_rolling_shutter_correction_on_rendered_frames() -> None:
    from motionstereo.belt.rolling_shutter import correct_rolling_shutter, exposure_time_offsets
    from motionstereo.motion.bands import band_travels
    from motionstereo.synth import Renderer, load_scene

    h, L = 180, 160e-6  # 29 ms readout at 30 fps
    cam = {"image_size": [320, h], "focal_px": [250.0, 250.0], "principal_point_px": [159.5, 89.5],
           "tilt_deg": [0.0, 0.0], "distortion": [0.0] * 5, "belt_direction_deg": 0.0,
           "motion_blur_samples": 1, "exposure_s": 0.0005}
    base = {"frames": 2, "objects": [], "camera": {**cam, "line_time_s": L}}
    rs = Renderer(load_scene("lab-sd", base))
    gs = Renderer(load_scene("lab-sd", {**base, "camera": {**cam, "line_time_s": 0.0}}))
    T = 1 / 30
    t0 = 0.2
    gray = lambda im: cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)  # noqa: E731
    f0, tr0 = rs.render(t0)
    f1, _ = rs.render(t0 + T)
    ref_row = (h - 1) / 2
    g_ref, g_truth = gs.render(t0 + ref_row * L)  # global-shutter view at the reference row
    # belt pixels only: the static surroundings must not vote (grown past the shear)
    not_belt = cv2.dilate((g_truth.mask != 0).astype(np.uint8), np.ones((17, 17), np.uint8))
    # speed from the measured travel (the tracker's job in the pipeline)
    motion = BeltMotion()
    motion.measure(gray(f0))
    est = motion.measure(gray(f1))
    assert est is not None and est.ok
    speed_px_s = est.travel_px / T
    true_speed = float(rs.profile.speed_mm_s(t0 + T / 2)) * 250.0 / 750.0
    assert abs(speed_px_s - true_speed) < 0.5
    # row-dependent shear against the global-shutter frame, before and after correction
    kw = {"n_bands": 6, "margin_px": 12, "foreground_prev": not_belt, "foreground_curr": not_belt}
    before, _, _ = band_travels(gray(g_ref), gray(f0), **kw)
    corrected = correct_rolling_shutter(gray(f0), exposure_time_offsets(h, L,
                                        reference_row=ref_row), speed_px_s)
    after, _, _ = band_travels(gray(g_ref), corrected, **kw)
    assert np.ptp(before) > 3.0, before  # the renderer's shear is there
    assert np.max(np.abs(after)) < 0.1, after
    # and the truth agrees with the model: belt position per row is linear in the row
    rows_mm = tr0.belt_mm_rows
    np.testing.assert_allclose(np.diff(rows_mm), float(rs.profile.speed_mm_s(t0)) * L,
                               rtol=1e-6)


@pytest.mark.slow
def test_dropped_frames_found_through_the_cli(tmp_path_factory, tmp_path: Path) -> None:
    """A recorder that drops frames and rewrites timestamps, belt speed varying (no stop)."""
    from motionstereo.cli import main

    out = render("lab-sd", tmp_path_factory.mktemp("synth") / "drops", {
        "frames": 40, "objects": [], "seed": 4,
        "camera": {"image_size": [320, 180], "focal_px": [250.0, 250.0],
                   "principal_point_px": [160.4, 89.3], "motion_blur_samples": 1, "fps": 25.0},
        "belt": {"speed": {"profile": "keyframes",
                           "keyframes": [[0.0, 420.0], [0.8, 520.0], [1.6, 300.0],
                                         [2.4, 450.0]]}},
        "recorder": {"nominal_fps": 25.0, "drop_probability": 0.15, "max_burst": 2,
                     "rewrite_timestamps": True},
    })
    save_belt(truth_geometry(out), tmp_path / "belt.yaml")
    csv_path = tmp_path / "motion.csv"
    assert main(["belt-motion", str(out / "clip.mp4"), "--camera", str(out / "camera.yaml"),
                 "--belt", str(tmp_path / "belt.yaml"), "--out", str(csv_path), "--quiet",
                 "--masks", str(out / "truth" / "mask"), "--no-cross-check"]) == 0
    rows = list(csv.DictReader(open(csv_path, newline="")))
    truth = read_frames_csv(out)
    got = np.array([int(r["dropped"]) for r in rows])
    true = truth["dropped_before"].astype(int)
    assert (true > 0).sum() >= 4  # the clip really drops frames
    assert np.array_equal(got, true), (got, true)
    np.testing.assert_allclose([float(r["t_s"]) for r in rows], truth["t_true_s"], atol=1e-6)
    # travel across a drop is the travel of all the intervals it spans
    mm = np.array([float(r["travel_mm"]) for r in rows[1:]])
    np.testing.assert_allclose(mm, np.diff(truth["belt_mid_mm"]), atol=0.3)  # 0.1 px


@pytest.mark.slow
def test_line_time_estimated_through_the_cli(tmp_path_factory, tmp_path: Path, capsys) -> None:
    from motionstereo.cli import main

    L = 160e-6
    out = render("lab-sd", tmp_path_factory.mktemp("synth") / "rs", {
        "frames": 24, "objects": [],
        "camera": {"image_size": [320, 180], "focal_px": [250.0, 250.0],
                   "principal_point_px": [159.5, 89.5], "tilt_deg": [0.0, 0.0],
                   "distortion": [0.0] * 5, "belt_direction_deg": 0.0,
                   "motion_blur_samples": 1, "exposure_s": 0.0005, "line_time_s": L},
        "belt": {"speed": {"profile": "keyframes",
                           "keyframes": [[0.0, 300.0], [0.3, 900.0], [0.6, 150.0],
                                         [1.0, 800.0]]}},
    })
    save_belt(truth_geometry(out), tmp_path / "belt.yaml")
    assert main(["belt-motion", str(out / "clip.mp4"), "--camera", str(out / "camera.yaml"),
                 "--belt", str(tmp_path / "belt.yaml"), "--out", str(tmp_path / "m.csv"),
                 "--quiet", "--estimate-line-time", "--no-cross-check"]) == 0
    printed = capsys.readouterr().out
    line = next(s for s in printed.splitlines() if s.startswith("line time:"))
    value_us = float(line.split()[2])
    assert abs(value_us * 1e-6 - L) < 0.05 * L, line
    rows = list(csv.DictReader(open(tmp_path / "m.csv", newline="")))
    assert all(r["dropped"] == "0" for r in rows)  # speed changes are not drops


@pytest.mark.slow
def test_cli_times_image_folders_by_fps_and_by_names(loaded_clip: Path, tmp_path: Path) -> None:
    """An image sequence with nanosecond time stamps in its names, as stereo recorders write
    them: the times read from the names, and --fps, give the clip's true belt travel."""
    from motionstereo.cli import main

    save_belt(truth_geometry(loaded_clip), tmp_path / "belt.yaml")
    truth = read_frames_csv(loaded_clip)
    folder = tmp_path / "frames"
    folder.mkdir()
    epoch_ns = 1_700_000_000 * 10**9
    for (_t, frame), t_true in zip(open_source(loaded_clip / "clip.mp4"), truth["t_true_s"],
                                   strict=True):
        s, ns = divmod(epoch_ns + round(t_true * 1e9), 10**9)
        cv2.imwrite(str(folder / f"{s}_{ns}_Left.png"), frame)
    common = ["--camera", str(loaded_clip / "camera.yaml"), "--belt", str(tmp_path / "belt.yaml"),
              "--masks", str(loaded_clip / "truth" / "mask"), "--quiet", "--no-cross-check"]
    for name, timing in (("names", ["--timestamps-from-names", r"(\d+)_(\d+)_Left"]),
                         ("fps", ["--fps", "30"])):
        out = tmp_path / f"{name}.csv"
        assert main(["belt-motion", str(folder), *common, *timing, "--out", str(out)]) == 0
        rows = list(csv.DictReader(open(out, newline="")))
        mm = np.array([float(r["travel_mm"]) for r in rows[1:]])
        np.testing.assert_allclose(mm, np.diff(truth["belt_mid_mm"]), atol=0.1)
        t = np.array([float(r["t_s"]) for r in rows])
        np.testing.assert_allclose(t - t[0], truth["t_true_s"] - truth["t_true_s"][0], atol=1e-4)
    # a folder without any timing: the error names what to give
    assert main(["belt-motion", str(folder), *common, "--out", str(tmp_path / "x.csv")]) == 1
