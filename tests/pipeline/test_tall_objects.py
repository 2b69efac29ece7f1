"""A tall object beside the belt (issues 19 and 13): what the belt next to it reads.

mixed-grey-sd with its objects replaced by a 100 mm-diameter x 260 mm cylinder textured like
the belt, searched to 300 mm. Left of the cylinder (in the later frame) lies the belt the
cylinder hid in the earlier frame: an occluded band as wide as the top's parallax (about 22 px
here). The matcher's smoothing ramps the belt beside it up towards the top over a few pixels,
and those pixels pass the left-right check; the band is filled from the nearest of them
(13-43 mm), so the belt beside the cylinder reads 3-95 mm and becomes part of it. Given the
pair's baseline, measure_objects leaves that band out of the objects' length and width
(reconstruct.measure.below_an_occluding_edge); their heights and labels still hold it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.io.products import load_grid
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.16, "mean": 0.5}
BESIDE_PX = 30  # "beside": within this many pixels of the cylinder


@pytest.mark.slow
def test_the_belt_beside_a_tall_cylinder_and_its_footprint(tmp_path: Path) -> None:
    """Ten frames (seven pairs) searched to 300 mm. Pins today's heights (not fixed): belt
    within 30 px of the cylinder reads above 5 mm in 9.8 % of its pixels (an occluded
    band filled from the top of the matcher's smoothing ramp beside it, 13-43 mm; a fill from
    the ramp's foot brought it to 6.2 % but split a 15 mm fragment off as a phantom object in
    test_an_object_taller_than_the_heights_searched_is_said_so, so it is not in). The
    footprint of the 100 mm cylinder, its outline less that band, reads 98-101 mm wide and
    100-107 mm long (126-140 x 185-241 mm with the band)."""
    scene = load_scene("mixed-grey-sd", {"frames": 10, "objects": [
        {"kind": "cylinder", "size_mm": [100.0, 260.0], "position_mm": [-200.0, 60.0],
         "texture": TEXTURE, "tint": [0.8, 0.8, 0.8]}]})
    clip = render_clip(scene, tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    truth = load_truth(clip)
    out = tmp_path / "run"
    run_clip(clip / "clip.mp4", geometry, out, workers=1,
             config=PipelineConfig(max_height_mm=300.0, write_clouds=False))
    grid = load_grid(out)
    with open(out / "pairs.csv", newline="") as fh:
        pairs = list(csv.DictReader(fh))
    wrong = beside = 0
    for row in pairs:
        name = f"{int(row['pair']):06d}"
        height = np.load(out / "height_mm" / f"{name}.npy")
        mask = grid.resample(truth.mask(int(row["left_frame"])))
        cylinder = (mask == 1).astype(np.uint8)
        if not cylinder.any():
            continue
        k = 2 * BESIDE_PX + 1
        near = cv2.dilate(cylinder, np.ones((k, k), np.uint8)).astype(bool)
        belt = near & (mask == 0) & np.isfinite(height)
        beside += int(belt.sum())
        wrong += int((belt & (height > 5.0)).sum())
    assert beside > 10000
    assert 0.08 < wrong / beside < 0.11  # pinned: 0.098
    with open(out / "objects.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["whole_in_view"] == "True"]
    cylinder_rows = [r for r in rows if float(r["max_height_mm"]) > 200.0]
    assert len(cylinder_rows) >= 6
    heights = np.array([float(r["max_height_mm"]) for r in cylinder_rows])
    assert np.median(heights) == pytest.approx(260.0, abs=5.0)
    lengths = np.array([float(r["length_mm"]) for r in cylinder_rows])
    widths = np.array([float(r["width_mm"]) for r in cylinder_rows])
    # true 100 x 100: with the occluded band beside the top left out of the outline (given
    # the pair's baseline, measure.below_an_occluding_edge) 98-101 x 100-107 mm; without it
    # 126-140 wide and 185-241 long (the band's fill), 155-165 wide before the 3 px rule
    assert np.median(widths) == pytest.approx(100.0, abs=3.0)
    assert 96.0 < widths.min() and widths.max() < 104.0
    assert np.median(lengths) == pytest.approx(100.0, abs=5.0)
    assert 96.0 < lengths.min() and lengths.max() < 112.0


@pytest.mark.slow  # a 5-frame render and a run of 2 pairs
def test_a_tall_box_beside_low_objects_measures_its_own_footprint(tmp_path: Path) -> None:
    """lab-sd with a 150 x 60 x 25 mm green box, a 60 x 60 x 200 mm grey box and a 50 mm x
    40 mm red cylinder, threshold segmenter (it misses the grey box: the heights keep it),
    searched to 250 mm. The tall box read 121-135 x 77-96 mm (8 frames, 5 pairs), whole in
    view, with no warning: the belt its top hid in the earlier frame, read 3-37 mm up to
    19 px from the top, was in its outline. Now 64-74 x 61-72 mm (60-66 in these two pairs);
    what is left is the top's disparity given to the belt at its corner and to the wall
    facing the camera (they reproject at the top's height, a few mm outside it). The low
    objects kept part of the matcher's ring of fattened belt (160-185 x 70-85 mm for the green
    box); the belt-consistent rim test takes most of it off."""
    texture = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.3, "mean": 0.6}
    scene = load_scene("lab-sd", {"frames": 5, "objects": [
        {"kind": "box", "size_mm": [150.0, 60.0, 25.0], "position_mm": [-140.0, -90.0],
         "tint": [0.3, 0.8, 0.3], "texture": texture},
        {"kind": "box", "size_mm": [60.0, 60.0, 200.0], "position_mm": [-60.0, 70.0],
         "tint": [0.6, 0.6, 0.6], "texture": texture},
        {"kind": "cylinder", "size_mm": [50.0, 40.0], "position_mm": [60.0, -60.0],
         "tint": [0.9, 0.2, 0.2], "texture": texture}]})
    clip = render_clip(scene, tmp_path / "clip")
    geometry = true_belt_geometry(clip)
    out = tmp_path / "run"
    run_clip(clip / "clip.mp4", geometry, out, segmenter=make_segmenter_for("threshold", geometry),
             config=PipelineConfig(max_height_mm=250.0, write_clouds=False))
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    pairs = sorted({r["pair"] for r in rows})
    assert len(pairs) == 2
    for pair in pairs:
        own = sorted((r for r in rows if r["pair"] == pair),
                     key=lambda r: float(r["max_height_mm"]))
        assert len(own) == 3 and all(r["whole_in_view"] == "True" for r in own), own
        green, red, grey = ({k: float(r[k]) for k in ("length_mm", "width_mm", "max_height_mm")}
                            for r in own)
        assert grey["max_height_mm"] == pytest.approx(200.0, rel=0.03)
        assert grey["length_mm"] == pytest.approx(60.0, rel=0.1), grey  # 121-135 before
        assert grey["width_mm"] == pytest.approx(60.0, rel=0.1), grey  # 77-96 before
        assert red["max_height_mm"] == pytest.approx(40.0, rel=0.05)
        assert 50.0 < red["width_mm"] <= red["length_mm"] < 62.0, red  # 64-68 before
        # 26.9-28.2 mm on this 5-frame clip (25.4-25.7 on 8 frames): not looked into
        assert green["max_height_mm"] == pytest.approx(25.0, rel=0.15)
        # the ring of belt read 3-8 mm beside the 25 mm box (true 150 x 60) made it 160-185 x
        # 70-85; most of it is proven belt now (foreground.belt_consistent_rim): pinned, what
        # is left are crumbs at its upstream corners
        assert 150.0 <= green["length_mm"] < 172.0 and 60.0 <= green["width_mm"] < 76.0, green
