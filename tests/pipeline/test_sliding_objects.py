"""Objects that move over the belt on their own (a fish sliding as the vessel rolls).

Motion stereo takes everything to ride on the belt. An object sliding *with* the travel is
exactly a scaled copy of itself, at rest and floating above the belt (each point's image
motion is that of a point further up its ray), so only its contact with the belt, where
visible, could show it. One sliding *back* reads below the belt, which nothing resting on it
can: at 20 mm/s on lab-sd's belt the pyramid read 23 mm low, 90-99 % of it more than 20 mm
off, its lower half blended into the belt, and nothing was said. Those regions are now
blanked (validity bit ``BELOW_BELT``), counted per pair and warned about.

One sliding forward read 23 mm too tall at 20 mm/s, every view "whole", and nothing was said:
where its faces meet the belt its feet stand 23 mm up (``foot_height_mm``), in every pair;
such a track is now not ``resting_on_belt``, none of its views whole, and the run warns.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.io.products import load_grid
from motionstereo.reconstruct.measure import FOOT_OFF_BELT_MM, tracks_off_belt
from motionstereo.reconstruct.model_files import build_object_models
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


@pytest.mark.slow  # a render and a run: about 10 s on the shared 2 CPUs
def test_an_object_sliding_forward_is_found_standing_off_the_belt(tmp_path: Path) -> None:
    scene = load_scene("lab-sd", {"frames": 9, "camera": {"motion_blur_samples": 1}})
    scene["objects"][0]["slide_mm_s"] = [20.0, 0.0]
    clip = render_clip(scene, tmp_path / "clip")
    out = tmp_path / "run"
    summary = run_default(clip / "clip.mp4", clip, out)
    # it reads as its own copy scaled by 620 / 640 about the camera, resting on nothing:
    # its feet Z_b v / (V + v) = 750 * 20 / 640 = 23.4 mm above the belt
    true_foot_mm = 750.0 * 20.0 / 640.0
    assert summary["objects_not_resting_on_belt"] == 1
    warning = [w for w in summary["warnings"] if "do not rest on the belt" in w]
    assert len(warning) == 1 and "(track 1)" in warning[0]
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) >= 5 and {r["track_id"] for r in rows} == {"1"}
    feet = [float(r["foot_height_mm"]) for r in rows if r["foot_height_mm"]]
    assert len(feet) >= 0.8 * len(rows)  # its faces are seen in (nearly) every pair
    assert np.all(np.abs(np.asarray(feet) - true_foot_mm) < 4.0)
    assert all(r["resting_on_belt"] == "False" and r["whole_in_view"] == "False"
               for r in rows)
    build_object_models(out, min_views=2, render=False)  # tracks.csv: no whole view, no size
    with open(out / "tracks.csv", newline="") as fh:
        (track,) = list(csv.DictReader(fh))
    assert track["resting_on_belt"] == "False" and track["whole_views"] == "0"
    assert track["length_mm"] == "" and abs(float(track["foot_height_mm"]) - true_foot_mm) < 4.0


def _records(*feet_by_pair: list[float | None]) -> list[dict]:
    """Pair records of track 1 whose feet read ``feet_by_pair`` (None: not seen)."""
    return [{"objects": [{"track_id": 1, "foot_height_mm": f}]} for f in feet_by_pair]


def test_only_feet_off_the_belt_along_the_track_mean_an_object_not_resting() -> None:
    off = FOOT_OFF_BELT_MM + 4.0
    assert tracks_off_belt(_records(off, off, None, off + 2.0)) == {1: off}
    assert tracks_off_belt(_records(-off, -off, -off - 1.0, 2.0)) == {1: -off}
    assert tracks_off_belt(_records(off, off)) == {}  # two pairs: not along a track
    assert tracks_off_belt(_records(off, off, 2.0, 1.0, 3.0)) == {}  # mostly on the belt
    assert tracks_off_belt(_records(off, off, -off, -off, off)) == {}  # no consistent side
    assert tracks_off_belt(_records(2.5, 1.9, 2.2, None, 3.0)) == {}
    # feet scattered pair by pair (a resting 260 mm cylinder's curved face, mixed-grey-sd):
    # heights wrong there, not a slide, whose scaled copy keeps its feet at one height
    scattered = (28.9, 9.0, 5.8, 39.6, 7.7, 5.3, 44.5, 19.8, 28.2, 29.3, 41.5)
    assert tracks_off_belt(_records(*scattered)) == {}
