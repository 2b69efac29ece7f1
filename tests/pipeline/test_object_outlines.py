"""Object outlines at the object's true footprint (issues 13 and 19): the matcher's window
carries a low object's disparity a few pixels onto the belt beside its edges, and the belt
the object hid in the earlier frame reads its height; those rims are proven belt by the
earlier frame at the belt's travel (:func:`~motionstereo.pipeline.foreground.
belt_consistent_rim`) and leave the outline."""

from __future__ import annotations

import csv
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.pipeline.foreground import belt_consistent_rim
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.run import run_clip
from motionstereo.synth import load_scene, render_clip
from motionstereo.synth.truth import true_belt_geometry

TEXTURE = {"kind": "noise", "feature_mm": 2.0, "contrast": 0.16, "mean": 0.5}
H, W, PAD = 100, 160, 40
BOX = (30, 70, 60, 110)  # rows y0:y1, columns x0:x1 of the box in the later frame
TRAVEL_PX, BOX_D_PX = 20.3, 22.0  # a box 58 mm high at Z = 750 mm
PX_PER_MM, Z_MM = 0.667, 750.0


def _noise(rng: np.random.Generator) -> np.ndarray:
    """Smooth noise (features of about 2 px), wider than the frames by ``PAD`` each side."""
    raw = rng.uniform(0.0, 255.0, (H, W + 2 * PAD)).astype(np.float32)
    return cv2.normalize(cv2.GaussianBlur(raw, (0, 0), 1.0), None, 40, 215, cv2.NORM_MINMAX)


def _sample(image: np.ndarray, shift_px: float) -> np.ndarray:
    """``image`` (padded) seen at ``x + shift_px`` for each frame column ``x`` (bicubic)."""
    xs = np.broadcast_to(PAD + np.arange(W, dtype=np.float32) + shift_px, (H, W))
    ys = np.broadcast_to(np.arange(H, dtype=np.float32)[:, None], (H, W))
    return cv2.remap(image, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_CUBIC)


def _pair(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(later, earlier, box mask)``: a textured belt moved by the travel and a box of
    another texture moved by its own disparity (left pixel ``x`` shows what the earlier
    frame showed at ``x - d``); the box hides the belt upstream of it in the earlier frame."""
    rng = np.random.default_rng(seed)
    belt, top = _noise(rng), _noise(rng)
    y0, y1, x0, x1 = BOX
    box = np.zeros((H, W), bool)
    box[y0:y1, x0:x1] = True
    later = np.where(box, _sample(top, 0.0), _sample(belt, 0.0))
    # the earlier frame: belt at u + travel, the box at u + d over its columns then
    columns = np.arange(W)[None, :]
    box_then = np.zeros((H, W), bool)
    box_then[y0:y1] = (columns >= x0 - BOX_D_PX) & (columns < x1 - BOX_D_PX)
    earlier = np.where(box_then, _sample(top, BOX_D_PX), _sample(belt, TRAVEL_PX))
    noise = rng.normal(0.0, 1.0, (2, H, W))
    return ((later + noise[0]).clip(0, 255).astype(np.uint8),
            (earlier + noise[1]).clip(0, 255).astype(np.uint8), box)


def _fattened(box: np.ndarray, px: int) -> np.ndarray:
    return cv2.dilate(box.astype(np.uint8), np.ones((2 * px + 1,) * 2, np.uint8)).astype(bool)


def test_a_fattened_rim_of_belt_is_proven_belt_and_the_object_keeps_its_own_pixels() -> None:
    """The box's outline fattened by 4 px, its disparity carried onto that ring (as the
    census window and SGM do): the ring's pixels match the earlier frame at the travel, the
    box's do not; the belt upstream that the box hid in the earlier frame matches nothing."""
    later, earlier, box = _pair()
    foreground = _fattened(box, 4)
    disparity = np.where(foreground, BOX_D_PX, TRAVEL_PX).astype(np.float32)
    belt = belt_consistent_rim(later, earlier, TRAVEL_PX, disparity, foreground,
                               px_per_mm=PX_PER_MM, belt_distance_mm=Z_MM)
    ring = foreground & ~box
    assert not (belt & box).any()  # the box keeps every pixel of its own
    assert (belt & ring).sum() >= 0.9 * ring.sum()


def test_an_outline_that_is_right_keeps_its_pixels() -> None:
    """The box's own outline, read at its disparity: its edge pixels match the box better
    than the belt, so they stay; only a corner pixel upstream may go (no line of three
    pixels through it lies on the box, and the belt it hid does not match it either)."""
    for seed in (0, 1, 2, 3):
        later, earlier, box = _pair(seed)
        disparity = np.where(box, BOX_D_PX, TRAVEL_PX).astype(np.float32)
        belt = belt_consistent_rim(later, earlier, TRAVEL_PX, disparity, box,
                                   px_per_mm=PX_PER_MM, belt_distance_mm=Z_MM)
        y0, y1, x0, _ = BOX
        corners = {(y0, x0), (y1 - 1, x0)}
        rows, cols = np.nonzero(belt)
        assert set(zip(rows.tolist(), cols.tolist(), strict=True)) <= corners


def test_an_object_all_rim_is_never_emptied_nor_split() -> None:
    """A foreground that is nothing but belt (a wrong object) loses at most its rim, never
    all of itself: an object never vanishes here (the heights decide elsewhere)."""
    later, earlier, _ = _pair(2)
    blob = np.zeros((H, W), bool)
    blob[10:22, 10:40] = True  # belt only, thinner than two rims
    disparity = np.where(blob, BOX_D_PX, TRAVEL_PX).astype(np.float32)
    belt = belt_consistent_rim(later, earlier, TRAVEL_PX, disparity, blob,
                               px_per_mm=PX_PER_MM, belt_distance_mm=Z_MM)
    assert not belt.any()


@pytest.mark.slow
def test_a_low_textured_box_measures_its_own_footprint(tmp_path: Path) -> None:
    """lab-grey-sd, 5 frames (2 pairs): an 80 x 60 x 30 mm box textured like the belt,
    found by its heights (geometric foreground). Before its rims were tested it read
    92.6-95.6 x 66.4-69.1 mm (mean 94.1 x 67.7; on 8 frames 87-97 x 64-75): the census
    window and SGM ramp the top's height down over 3-6 px of belt beside it, and upstream
    lies the belt it hid in the earlier frame (1.7 px of parallax), all in its outline.
    Now 84.2-88.6 x 62.6-64.2. The bound, 10 % on each side's mean (8 mm = 5 px long, 6 mm
    = 4 px wide at 0.667 px/mm), leaves a pixel at each edge that mixes box and belt, the
    1-2 px of the hidden band no test proves, and the edge pixels' reprojection at heights
    between the top's and the belt's; the box never reads smaller than it is."""
    clip = render_clip(load_scene("lab-grey-sd", {"frames": 5, "camera": {
        "motion_blur_samples": 1}, "objects": [
        {"kind": "box", "size_mm": [80.0, 60.0, 30.0], "position_mm": [-40.0, -100.0],
         "tint": [0.8, 0.8, 0.8], "texture": TEXTURE}]}), tmp_path / "clip")
    out = tmp_path / "run"
    run_clip(clip / "clip.mp4", true_belt_geometry(clip), out, workers=1,
             config=PipelineConfig(write_clouds=False))
    with open(out / "pairs.csv", newline="") as fh:
        pairs = list(csv.DictReader(fh))
    with open(out / "objects.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(pairs) == 2  # the box in every pair, and nothing else
    assert all(r["whole_in_view"] == "True" for r in rows)
    assert all(29.0 < float(r["max_height_mm"]) < 37.0 for r in rows)
    lengths = np.array([float(r["length_mm"]) for r in rows])
    widths = np.array([float(r["width_mm"]) for r in rows])
    assert lengths.mean() <= 80.0 * 1.10 and lengths.min() >= 78.0
    assert widths.mean() <= 60.0 * 1.10 and widths.min() >= 58.0
