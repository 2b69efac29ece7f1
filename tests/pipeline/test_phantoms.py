"""Phantom objects and overconfident travel from a compressed video (docs/results.md,
2026-12-21: compressed archives).

An H.264 encoder at a low bit rate moves blocks of the belt's texture by its own motion:
a block displaced along the belt reads as an object the segmenter cannot see (it has the
belt's colours). The pipeline matches such an object again with a frame between the pair's
(a second, shorter baseline): a real object's height stays, the block's does not, and it is
dropped, counted in ``pairs.csv``, ``summary.json`` and a warning. The travels' frame-to-
frame scatter beyond their sigmas widens the pairs' travel sigma.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motionstereo.motion.scatter import TravelScatter
from motionstereo.pipeline.buffer import BufferedFrame, FrameBuffer
from motionstereo.pipeline.monocular import PipelineConfig
from motionstereo.pipeline.phantoms import parallax_verdicts, unseen_objects
from motionstereo.pipeline.run import make_segmenter_for, run_clip
from motionstereo.synth import load_scene
from motionstereo.synth.truth import true_belt_geometry
from tests.helpers.pipeline_runs import read_pairs_csv, render_preset

Z_BELT_MM = 750.0


def _height_mm(disparity_px: np.ndarray, travel_px: float) -> np.ndarray:
    """Height above a belt at Z_BELT_MM of a disparity at a belt travel (Z = f B / d)."""
    return Z_BELT_MM * (1.0 - travel_px / disparity_px)


def test_a_displaced_block_changes_height_with_the_baseline_and_an_object_does_not() -> None:
    """Two objects the segmenter did not see, read at a 40 px travel and at a 20 px one: a
    30 mm box (excess disparity proportional to the travel) is kept; a block of texture
    displaced by 1.5 px in the later frame (the same excess at both) reads 28 mm at the
    first and 52 mm at the second, and is a phantom; so is one displaced in the earlier
    frame only (no excess at the second baseline). A low real object within the height
    noise is kept."""
    rng = np.random.default_rng(3)
    labels = np.zeros((60, 200), np.int32)
    labels[10:50, 10:50], labels[10:50, 70:110], labels[10:50, 130:170] = 1, 2, 3
    labels[52:58, 10:190] = 4  # 1080 px, 3 mm high
    t1, t2 = 40.0, 20.0
    d1 = np.full(labels.shape, t1)
    d2 = np.full(labels.shape, t2)
    box = labels == 1
    d1[box] *= Z_BELT_MM / (Z_BELT_MM - 30.0)
    d2[box] *= Z_BELT_MM / (Z_BELT_MM - 30.0)
    d1[labels == 2] += 1.5
    d2[labels == 2] += 1.5
    d1[labels == 3] += 1.5  # displaced in the earlier frame of the pair only
    low = labels == 4
    d1[low] *= Z_BELT_MM / (Z_BELT_MM - 3.0)
    d2[low] *= Z_BELT_MM / (Z_BELT_MM - 3.0)
    h1 = _height_mm(d1 + rng.normal(0, 0.05, d1.shape), t1)
    h2 = _height_mm(d2 + rng.normal(0, 0.05, d2.shape), t2)
    verdicts = parallax_verdicts(labels, h1, [h2])
    assert [v.phantom for v in verdicts] == [False, True, True, False]
    assert abs(verdicts[0].height_mm - 30) < 1 and abs(verdicts[0].other_heights_mm[0] - 30) < 2
    assert abs(verdicts[1].other_heights_mm[0] - 2 * verdicts[1].height_mm) < 6
    assert abs(verdicts[2].other_heights_mm[0]) < 3
    assert [v.pixels for v in verdicts] == [1600, 1600, 1600, 1080]
    # one baseline that agrees does not save an object another one gives away
    assert [v.phantom for v in parallax_verdicts(labels, h1, [h1, h2])] == [
        False, True, True, False]


def test_a_pair_carries_the_frames_between_its_own_as_shorter_baselines() -> None:
    """Frames 20 px apart and a 60 px baseline: pair 3-0 carries frames 2 and 1 (a third and
    two thirds of its travel); with 30 px steps (pair 2-0) the one frame between; adjacent
    frames carry none."""
    def frame(i: int, pos: float) -> BufferedFrame:
        return BufferedFrame(i, i / 30, np.zeros((4, 4), np.uint8), np.zeros((4, 4), bool),
                             pos, 0.01)

    buf = FrameBuffer(60.0)
    pair = [buf.push(frame(i, 20.0 * i)) for i in range(4)][3]
    assert [f.index for f in pair.between] == [2, 1]
    assert [pair.travel_from(f) for f in pair.between] == [20.0, 40.0]
    buf = FrameBuffer(60.0)
    pair = [buf.push(frame(i, 30.0 * i)) for i in range(3)][2]
    assert [f.index for f in pair.between] == [1]
    buf = FrameBuffer(60.0)
    pair = [buf.push(frame(i, 60.0 * i)) for i in range(2)][1]
    assert pair.between == ()


def test_only_objects_the_segmenter_did_not_see_are_judged() -> None:
    """An object mostly under the segmenter's mask is seen (the colours confirm it); one
    beside it is not; fragments under ``min_px`` are left alone; with ``core_px``, a broad
    part of a seen object beyond the mask is judged on its own, its thin rim is not."""
    fg = np.zeros((60, 160), bool)
    fg[5:25, 5:25] = fg[5:25, 60:80] = fg[40:43, 100:103] = True
    fg[30:58, 110:150] = True  # seen over 28 x 20 px, a 28 x 18 px part beyond the mask
    seg = np.zeros_like(fg)
    seg[5:25, 5:20] = True
    seg[30:58, 110:130] = True
    unseen, objects = unseen_objects(fg, seg, min_px=20)
    assert objects == 1 and set(np.unique(unseen[fg])) == {0, 1}
    assert (unseen[5:25, 60:80] == 1).all() and not unseen[5:25, 5:25].any()
    unseen, objects = unseen_objects(fg, seg, min_px=20, core_px=3)
    assert objects == 1 and set(np.unique(unseen[fg])) == {0, 1, 2}
    assert (unseen[30:58, 133:150] == 2).all() and not unseen[30:58, 110:130].any()
    assert not unseen[5:25, 20:25].any()  # the 5 px rim of the first object


def test_scatter_beyond_the_sigmas_widens_and_agreeing_travels_do_not() -> None:
    """Travels of 13.77 px per frame whose sigmas (0.001 px) explain their scatter give no
    excess; the same with 0.04 px of encoder-like scatter give about 0.04 px; a single
    speed change (a belt starting up) among agreeing travels gives none."""
    rng = np.random.default_rng(0)
    for scatter, lo, hi in ((0.001, 0.0, 0.0), (0.04, 0.025, 0.06)):
        s = TravelScatter()
        for _ in range(30):
            s.add(1 / 30, 13.77 + rng.normal(0, scatter), 0.001)
        assert lo <= s.excess_px() <= hi
    s = TravelScatter()
    for i in range(30):
        s.add(1 / 30, (13.77 if i < 15 else 15.0) + rng.normal(0, 0.001), 0.001)
    assert s.excess_px() == 0.0
    s.add(1 / 30, None, None)  # an unmeasured frame breaks the chain, nothing more
    assert s.excess_px() == 0.0
    s = TravelScatter()  # estimators with different biases: the chain breaks between them
    for i in range(8):
        s.add(1 / 30, 13.77 + (0.05 if i % 2 else 0.0), 0.001,
              "keypoints" if i % 2 else "phase")
    assert s.excess_px() == 0.0


def _with_displaced_block(clip: Path, folder: Path, *, frame: int, box: tuple[slice, slice],
                          shift_px: int) -> Path:
    """The clip's frames as PNGs with its recorded times; in ``frame`` the belt texture of
    ``box`` replaced by the texture ``shift_px`` columns before it (moved along the belt, as
    an encoder's wrong motion vector moves a block)."""
    with open(clip / "truth" / "frames.csv", newline="") as fh:
        times_s = [float(r["t_recorded_s"]) for r in csv.DictReader(fh)]
    capture = cv2.VideoCapture(str(clip / "clip.mp4"))
    folder.mkdir(parents=True)
    lines = ["file,t_s"]
    for index, t_s in enumerate(times_s):
        ok, image = capture.read()
        assert ok
        if index == frame:
            rows, cols = box
            moved = slice(cols.start - shift_px, cols.stop - shift_px)
            image[rows, cols] = image[rows, moved].copy()
        cv2.imwrite(str(folder / f"{index:06d}.png"), image)
        lines.append(f"{index:06d}.png,{t_s:.9f}")
    capture.release()
    (folder / "timestamps.csv").write_text("\n".join(lines) + "\n")
    return folder


@pytest.mark.slow  # a 5-frame render and a 2-pair run: about 20 s on the shared 2 CPUs
def test_a_displaced_block_of_belt_is_dropped_loudly_and_the_pyramid_kept(
        tmp_path: Path) -> None:
    """lab-sd (5 frames: pairs 3-0 and 4-1, the pyramid whole in view) with a 60 x 60 px
    block of the belt in frame 3 moved 2 px along the belt (an encoder's displaced block,
    as at CRF 32): the old code made it a 36 mm, 108 x 94 mm object in pair 0; now it is
    dropped, and said so, while the pyramid is measured as before in both pairs."""
    pyramid = {**load_scene("lab-sd")["objects"][0], "position_mm": [-60.0, 10.0]}
    clip = render_preset(tmp_path / "clip", "lab-sd", frames=5, objects=[pyramid])
    geometry = true_belt_geometry(clip)
    frames = _with_displaced_block(clip, tmp_path / "frames", frame=3,
                                   box=(slice(60, 120), slice(400, 460)), shift_px=2)
    out = tmp_path / "run"
    # (a clean clip's travels do not scatter, so "auto" would not test it: one displaced
    # block is not an encoder's drift)
    summary = run_clip(frames, geometry, out, config=PipelineConfig(phantom_check="always"),
                       segmenter=make_segmenter_for("threshold", geometry))
    rows = read_pairs_csv(out)
    assert [r["objects"] for r in rows] == ["1", "1"]
    assert "1 phantom(s)" in rows[0]["segmentation_check"]
    assert "phantom" not in rows[1]["segmentation_check"]
    assert summary["foreground"]["phantoms_dropped"]["objects"] == 1
    assert summary["foreground"]["phantoms_dropped"]["pairs"] == [0]
    assert any("dropped as phantoms" in w for w in summary["warnings"])
    record = json.loads((out / "pairs" / "000000.json").read_text())
    assert record["phantoms_dropped"] == 1 and record["segmenter_missed_objects"] == 0
    with open(out / "objects.csv", newline="") as fh:
        heights = [float(o["max_height_mm"]) for o in csv.DictReader(fh)]
    assert len(heights) == 2 and all(125 < h < 150 for h in heights)  # the 140 mm pyramid


@pytest.mark.slow  # a 14-frame 320x180 render and its run: about 10 s
def test_a_clean_clip_keeps_every_object_the_segmenter_did_not_see(tmp_path: Path) -> None:
    """On a clean clip at 320x180 (no segmenter: every object unseen) an 80 x 70 x 40 mm box
    read 34 mm at the pair's baseline and 15-17 mm at the frame a third of it away (a
    sub-pixel excess the match smooths towards the belt), and was dropped as a phantom in 4
    of 11 pairs. The test runs only where the travels scatter (``phantom_check="auto"``)."""
    camera = {"image_size": [320, 180], "focal_px": [250.0, 250.0],
              "principal_point_px": [160.45, 89.3], "motion_blur_samples": 1}
    objects = [{**load_scene("lab-sd")["objects"][0]},
               {"kind": "box", "size_mm": [80.0, 70.0, 40.0], "position_mm": [-250.0, 90.0],
                "yaw_deg": 20.0}]
    clip = render_preset(tmp_path / "clip", "lab-sd", frames=14, seed=1, camera=camera,
                         objects=objects)
    out = tmp_path / "run"
    summary = run_clip(clip / "clip.mp4", true_belt_geometry(clip), out,
                       config=PipelineConfig(clouds="none"), segmenter=None)
    assert "phantoms_dropped" not in summary["foreground"]
    rows = read_pairs_csv(out)
    assert len(rows) == 11 and all("phantom" not in r["segmentation_check"] for r in rows)
    assert all(int(r["objects"]) >= 2 for r in rows[2:])  # both, once the box is in view
