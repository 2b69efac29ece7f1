"""Objects that move over the belt on their own (a fish sliding as the vessel rolls).

Motion stereo takes everything to ride on the belt. An object sliding *with* the travel is
exactly a scaled copy of itself, at rest and floating above the belt (each point's image
motion is that of a point further up its ray), so only its contact with the belt, where
visible, could show it. One sliding *back* reads below the belt, which nothing resting on it
can: at 20 mm/s on lab-sd's belt the pyramid read 23 mm low, 90-99 % of it more than 20 mm
off, its lower half blended into the belt, and nothing was said. Those regions are now
blanked (validity bit ``BELOW_BELT``), counted per pair and warned about.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.io.products import load_grid
from motionstereo.stereo.result import BELOW_BELT, unmeasured_parts
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import load_truth
from tests.helpers.pipeline_runs import run_default


@pytest.mark.slow  # a render and a run: about 15 s on the shared 2 CPUs
def test_an_object_sliding_back_over_the_belt_is_blanked_and_warned_about(
        tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 10, "camera": {"motion_blur_samples": 1}})
    scene["objects"][0]["slide_mm_s"] = [-20.0, 0.0]
    clip = render_clip(scene, tmp_path / "clip")
    out = tmp_path / "run"
    summary = run_default(clip / "clip.mp4", clip, out)
    assert summary["pairs_with_regions_below_belt"] == summary["pairs"] >= 5
    warning = [w for w in summary["warnings"] if "below the belt" in w]
    assert len(warning) == 1 and "slid back" in warning[0]
    with open(out / "pairs.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    truth, grid = load_truth(clip), load_grid(out)
    for row in rows:
        assert float(row["below_belt_mm2"]) > 3000  # of the pyramid's 36 100 mm²
        stem = f"{int(row['pair']):06d}"
        validity = cv2.imread(str(out / "validity" / f"{stem}.png"), cv2.IMREAD_UNCHANGED)
        below = (validity & BELOW_BELT) != 0
        pyramid = grid.resample(truth.mask(int(row["left_frame"]))) == 1
        # the blanked region is the pyramid's low sides (2-17 mm true), and a band of a few
        # px around them (the coarse match's half resolution and window)
        near = cv2.dilate(pyramid.astype(np.uint8), np.ones((25, 25), np.uint8)) > 0
        assert (below & pyramid).sum() > 2000
        assert (below & ~near).sum() <= 0.01 * below.sum()
        heights = np.load(out / "height_mm" / f"{stem}.npy")
        assert np.all(np.isnan(heights[below]))  # not made belt at the travel
        assert unmeasured_parts(validity)[below].all()
    record = json.loads((out / "pairs" / f"{int(rows[0]['pair']):06d}.json").read_text())
    assert record["below_belt_mm2"] == float(rows[0]["below_belt_mm2"])
    with open(out / "objects.csv", newline="") as fh:
        assert not any(r["whole_in_view"] == "True" for r in csv.DictReader(fh))
