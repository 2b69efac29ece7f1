"""A plain belt whose objects the segmenter misses (issues 13, 19): the scale is not theirs.

Rendered lab-sd with the belt made plain near-white and no segmenter: SIFT finds keypoints
only on the objects, which the run took for the belt (before: baseline 81.5 mm for a true
62, +31 %, with a travel sigma of 0.03 px; the 180 mm box read as 2-3 fragments 14-56 mm
high). Now the keypoints are found to lie off the plain belt's texture, the travel is the
objects', and the pair's scale comes from where the objects meet the belt; a box seen
straight from above shows no such place, and its pairs say that nothing anchors them;
keypoints on a flat label printed on the belt, under a box that stands above it, keep their
(right) travel.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}
PLAIN = {"kind": "plain", "mean": 0.85, "contrast": 0.01, "feature_mm": 4.0}


def _run(tmp_path: Path, objects: list[dict]) -> tuple[dict, list[dict], list[dict], Path]:
    scene = load_scene("lab-sd", {"frames": 4, "camera": {"motion_blur_samples": 1},
                                  "belt": {"texture": PLAIN}, "objects": objects})
    clip = render_clip(scene, tmp_path / "clip")
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
                       config=PipelineConfig(write_clouds=False, max_height_mm=220.0))
    pairs = list(csv.DictReader(open(out / "pairs.csv", newline="")))
    frames = list(csv.DictReader(open(out / "frames.csv", newline="")))
    return summary, pairs, frames, clip


def _true_baseline_mm(clip: Path, left: int, right: int) -> float:
    truth = load_truth(clip)
    row = truth.height_mm(left).shape[0] / 2
    return truth.belt_mm_at_row(left, row) - truth.belt_mm_at_row(right, row)


def _keypoints_on_objects(summary: dict, frames: list[dict]) -> None:
    measured = frames[1:]
    assert measured and all(f["source"] == "objects" for f in measured)
    assert all(f["note"].startswith("keypoints on objects") for f in measured)
    assert any("keypoints were found on it" in w for w in summary["warnings"])


@pytest.mark.slow
def test_keypoints_on_missed_objects_scale_from_their_feet(tmp_path: Path) -> None:
    summary, pairs, frames, clip = _run(tmp_path, [
        {"kind": "fish", "size_mm": [260.0, 60.0, 35.0], "position_mm": [-60.0, 205.0],
         "yaw_deg": 70.0, "tint": [0.5, 0.55, 0.6], "texture": TEXTURE},
        {"kind": "box", "size_mm": [80.0, 80.0, 180.0], "position_mm": [-60.0, -160.0],
         "tint": [0.9, 0.6, 0.4], "texture": TEXTURE}])
    _keypoints_on_objects(summary, frames)
    assert pairs and summary["scale_from_objects"]["from_objects_feet"] == [
        int(p["pair"]) for p in pairs]
    assert any("meet the belt" in w for w in summary["warnings"])
    for p in pairs:
        true_mm = _true_baseline_mm(clip, int(p["left_frame"]), int(p["right_frame"]))
        measured_mm = float(p["travel_px"]) / summary["px_per_mm"]
        assert measured_mm > 1.25 * true_mm  # the box top's travel, not the belt's
        assert p["status"] == "ok" and "objects' feet" in p["scale_check"]
        assert float(p["baseline_mm"]) == pytest.approx(true_mm, rel=0.015)
        # the uncertainty covers the error and says it is no belt measurement
        assert abs(float(p["baseline_mm"]) - true_mm) * summary["px_per_mm"] \
            < 3 * float(p["baseline_sigma_px"])
    boxes = [o for o in csv.DictReader(open(tmp_path / "run" / "objects.csv", newline=""))
             if float(o["centroid_y_mm"]) < 0]
    assert len(boxes) == len(pairs)  # one box per pair, not fragments
    for box in boxes:
        assert float(box["max_height_mm"]) == pytest.approx(180.0, abs=10.0)


@pytest.mark.slow
def test_a_box_seen_from_above_leaves_the_scale_unanchored(tmp_path: Path) -> None:
    summary, pairs, frames, _ = _run(tmp_path, [
        {"kind": "box", "size_mm": [90.0, 90.0, 150.0], "position_mm": [0.0, 0.0],
         "tint": [0.9, 0.6, 0.4], "texture": TEXTURE}])
    _keypoints_on_objects(summary, frames)
    assert pairs and all(p["status"] == "scale-unanchored" for p in pairs)
    assert all("UNANCHORED" in p["scale_check"] for p in pairs)
    assert summary["scale_from_objects"]["unanchored"] == [int(p["pair"]) for p in pairs]
    assert any("nothing anchors their scale" in w for w in summary["warnings"])


@pytest.mark.slow
def test_keypoints_on_a_mark_of_the_belt_keep_the_travel(tmp_path: Path) -> None:
    # a flat printed label (1 mm) holds the keypoints; a 120 mm box stands beside it
    summary, pairs, frames, clip = _run(tmp_path, [
        {"kind": "box", "size_mm": [200.0, 120.0, 1.0], "position_mm": [-40.0, 90.0],
         "tint": [0.8, 0.8, 0.8], "texture": TEXTURE},
        {"kind": "box", "size_mm": [80.0, 80.0, 120.0], "position_mm": [-60.0, -140.0],
         "tint": [0.9, 0.6, 0.4],
         "texture": {"kind": "noise", "feature_mm": 6.0, "contrast": 0.1, "mean": 0.6}}])
    _keypoints_on_objects(summary, frames)
    assert pairs and summary["scale_from_objects"]["kept"] == [int(p["pair"]) for p in pairs]
    assert any("so their travel is kept" in w for w in summary["warnings"])
    for p in pairs:
        true_mm = _true_baseline_mm(clip, int(p["left_frame"]), int(p["right_frame"]))
        assert p["status"] == "ok" and "travel kept" in p["scale_check"]
        assert float(p["baseline_mm"]) == pytest.approx(true_mm, rel=0.005)
