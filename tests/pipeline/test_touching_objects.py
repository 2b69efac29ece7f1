"""Two objects close together in the belt direction (issues 13, 19): the run's products say
two objects, or flag the one they were read as, and warn; never a silent merge."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.reconstruct.model_files import build_object_models
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}


@pytest.mark.slow  # a render and a run: 13 s on the shared 2 CPUs
def test_a_box_and_a_cylinder_close_together_are_two_objects_or_flagged(tmp_path: Path
                                                                         ) -> None:
    """A 100 x 90 x 100 mm box and a 80 mm x 160 mm cylinder 20 mm behind it on the lab-sd
    belt, found by their heights alone (no segmenter). In every pair each object is measured
    on its own (its height within 8 mm of the truth) or the object holding both says it holds
    two tops, and then the run warns. Today the band between them joins them into one object
    (on a 6-frame clip: 227-268 x 103-121 x 161-209 mm in each of its 3 pairs, each with 2
    tops); with the threshold segmenter they are two, 106-108 and 166-170 mm high (not run
    here: it costs another run)."""
    clip = render_clip(load_scene("lab-sd", {"frames": 5, "camera": {"motion_blur_samples": 1},
                                             "objects": [
        {"kind": "box", "size_mm": [100.0, 90.0, 100.0], "position_mm": [-110.0, 0.0],
         "tint": [0.9, 0.7, 0.5], "texture": TEXTURE},
        {"kind": "cylinder", "size_mm": [80.0, 160.0], "position_mm": [0.0, 0.0],
         "tint": [0.9, 0.7, 0.5], "texture": TEXTURE}]}), tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", geometry, out,
                       config=PipelineConfig(write_clouds=False, max_height_mm=250.0))
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert summary["pairs"] >= 2
    merged_pairs = 0
    for pair in {r["pair"] for r in rows}:
        own = [r for r in rows if r["pair"] == pair and float(r["max_height_mm"]) > 50.0]
        flagged = [r for r in own if int(r["peaks"]) >= 2]
        if flagged:
            merged_pairs += 1
            continue
        tops = sorted(float(r["max_height_mm"]) for r in own)
        assert len(tops) == 2, f"pair {pair}: {tops}"
        assert abs(tops[0] - 100.0) < 8.0 and abs(tops[1] - 160.0) < 8.0, tops
    warned = [w for w in summary["warnings"] if "separate tops" in w]
    assert bool(warned) == (merged_pairs > 0), (merged_pairs, summary["warnings"])
    # tracks.csv carries it: each track's pairs with two or more tops
    build_object_models(out, render=False)
    with open(out / "tracks.csv", newline="") as fh:
        tracks = {t["track_id"]: int(t["merged_pairs"]) for t in csv.DictReader(fh)}
    for tid, n in tracks.items():
        assert n == sum(int(r["peaks"]) >= 2 for r in rows if r["track_id"] == tid)


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_an_object_the_segmenter_misses_beside_one_it_sees_does_not_vanish(tmp_path: Path
                                                                           ) -> None:
    """The same two objects, the cylinder whitish (tint 0.8, 0.8, 0.9, like the belt), with
    the threshold segmenter (what ``--segmentation auto`` gives on this belt), which sees only
    the box. At half resolution the heights join the two into one object the segmenter
    mostly covers: until 2026-12-20 the pair counted as "the segmenter saw every object",
    was matched the colour way with the cylinder painted as belt, and the cylinder read 0 mm
    in every pair, in no output, with no warning (issue 13). Now the cylinder's part beyond
    the mask holds a top of its own (:func:`tops_beyond_mask`): every pair stays geometric,
    and in each the cylinder stands where it is (about 110 mm beyond the box in x) and is not
    flattened, or is held by an object flagged with two tops; and the run says the segmenter
    missed an object. (Today: 161 mm joined and flagged in one pair, 214 mm alone in the
    other: a 4 px strip of mismatches on the cylinder's edge sets its top; not mended.)"""
    clip = render_clip(load_scene("lab-sd", {"frames": 5, "camera": {"motion_blur_samples": 1},
                                             "objects": [
        {"kind": "box", "size_mm": [100.0, 90.0, 100.0], "position_mm": [-110.0, 0.0],
         "tint": [0.9, 0.7, 0.5], "texture": TEXTURE},
        {"kind": "cylinder", "size_mm": [80.0, 160.0], "position_mm": [0.0, 0.0],
         "tint": [0.8, 0.8, 0.9], "texture": TEXTURE}]}), tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", geometry, out,
                       segmenter=make_segmenter_for("threshold", geometry),
                       config=PipelineConfig(write_clouds=False, max_height_mm=250.0))
    assert summary["pairs"] >= 2
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    for pair in range(summary["pairs"]):
        own = [r for r in rows if int(r["pair"]) == pair]
        boxes = [r for r in own if abs(float(r["max_height_mm"]) - 100.0) < 8.0]
        box_x = float(boxes[0]["centroid_x_mm"]) if boxes else None
        cylinders = [r for r in own if float(r["max_height_mm"]) > 152.0
                     and (box_x is None or abs(float(r["centroid_x_mm"]) - box_x - 110.0) < 25.0)]
        joined = [r for r in own if int(r["peaks"]) >= 2 and float(r["max_height_mm"]) > 140.0]
        assert cylinders or joined, (pair, own)
    with open(out / "pairs.csv", newline="") as fh:
        assert {r["foreground"] for r in csv.DictReader(fh)} == {"geometry"}
    assert any("segmenter called belt were kept by their height" in w
               for w in summary["warnings"]), summary["warnings"]
