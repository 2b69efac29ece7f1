"""A tall object beside the belt (issues 19 and 13): the belt next to it stays the belt.

mixed-grey-sd with its objects replaced by a 100 mm-diameter x 260 mm cylinder textured like
the belt, searched to 300 mm. Left of the cylinder (in the later frame) lies the belt the
cylinder hid in the earlier frame: an occluded band as wide as the top's parallax (about 22 px
here). The matcher's smoothing ramps the belt beside it up towards the top over a few pixels,
and those pixels pass the left-right check; the band used to be filled from the nearest of
them (13-43 mm), so the belt beside the cylinder read 3-95 mm and became part of it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.io.products import load_grid
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth, true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.16, "mean": 0.5}
BESIDE_PX = 30  # "beside": within this many pixels of the cylinder


@pytest.mark.slow
def test_the_belt_beside_a_tall_cylinder_stays_the_belt(tmp_path: Path) -> None:
    """Ten frames (seven pairs) searched to 300 mm. Belt within 30 px of the cylinder reading
    above 5 mm: 9.8 % before the occlusion fill took the ramp's foot, 6.2 % now (its
    remaining part: reliable pixels the smoothing fattened the top onto, and filled
    mismatches). The footprint is still too long along the belt: the cylinder (100 mm
    diameter) measures 178-246 mm long (before 189-239) and 100-137 mm wide (before
    155-165); the length is pinned here, not fixed (the fattened pixels left of the top read
    30-260 mm, far above any threshold that would tell them from the object)."""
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
    assert wrong / beside < 0.08  # 0.098 before, 0.062 now
    with open(out / "objects.csv", newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["whole_in_view"] == "True"]
    cylinder_rows = [r for r in rows if float(r["max_height_mm"]) > 200.0]
    assert len(cylinder_rows) >= 6
    heights = np.array([float(r["max_height_mm"]) for r in cylinder_rows])
    assert np.median(heights) == pytest.approx(260.0, abs=5.0)
    lengths = np.array([float(r["length_mm"]) for r in cylinder_rows])
    widths = np.array([float(r["width_mm"]) for r in cylinder_rows])
    # width: 100-137 mm (median 112), before 155-165
    assert np.median(widths) == pytest.approx(100.0, abs=20.0)
    assert widths.min() > 90.0
    # length: pinned, not fixed (178-246 mm, median 220, before 189-239): fattening left of
    # the top in the later frame
    assert 150.0 < np.median(lengths) < 260.0
