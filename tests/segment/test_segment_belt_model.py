"""Belt background model: motion-compensated differences on straight-down clips."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import BeltModelSegmenter, ThresholdSegmenter
from tests.helpers.segment_truth import iou, recall


def run(seg, clip, *, travel_error_px: float = 0.0):
    """Segment a clip in order with the true travel (plus an error); masks and motion masks."""
    masks, motions = [], []
    for i, fr in enumerate(clip):
        travel = None if i == 0 else fr.position_px - clip[i - 1].position_px + travel_error_px
        masks.append(seg.segment(fr.image, frame_index=fr.index, travel_px=travel))
        motions.append(seg.last_motion)
    return masks, motions


@pytest.mark.slow
def test_lab_clip_iou_and_recall(lab_clip):
    masks, motions = run(BeltModelSegmenter(margin_px=0), lab_clip)
    assert motions[0] is None  # first frame: colour model only
    assert all(m is not None for m in motions[1:])
    for fr, mask in zip(lab_clip, masks, strict=True):
        assert iou(mask, fr.objects) > 0.95
        assert recall(mask, fr.objects) > 0.98
    safe, _ = run(BeltModelSegmenter(margin_px=3), lab_clip)
    assert all(recall(m, fr.objects) > 0.999 for m, fr in zip(safe, lab_clip, strict=True))
    # the parallax alone sees the raised part of the pyramid and (almost) no belt
    fr, motion = lab_clip[-1], motions[-1]
    tall = fr.objects & (fr.height_mm > 20)
    assert recall(motion, tall) > 0.95
    assert (motion & ~fr.objects).sum() < 0.05 * fr.objects.sum()


@pytest.mark.slow
def test_finds_a_belt_coloured_object_by_parallax(camo_clip):
    fr = camo_clip[-1]
    colour = ThresholdSegmenter(margin_px=0).segment(fr.image, frame_index=fr.index)
    assert recall(colour, fr.objects) < 0.3  # the colour cannot tell it from the belt
    masks, _ = run(BeltModelSegmenter(margin_px=0), camo_clip)
    tall = fr.objects & (fr.height_mm > 20)
    assert recall(masks[-1], tall) > 0.95
    assert recall(masks[-1], fr.objects) > 0.75
    assert (masks[-1] & ~fr.objects).sum() < 0.1 * fr.objects.sum()


def test_wrong_travel_is_visible(camo_clip):
    fr = camo_clip[-1]
    good_seg, bad_seg = BeltModelSegmenter(margin_px=0), BeltModelSegmenter(margin_px=0)
    good, _ = run(good_seg, camo_clip)
    bad, _ = run(bad_seg, camo_clip, travel_error_px=3.0)
    assert bad_seg.last_belt_residual > 3 * good_seg.last_belt_residual
    assert recall(bad[-1], fr.objects) < recall(good[-1], fr.objects) - 0.2


def test_gaps_and_unknown_travel_fall_back_to_colour(lab_clip):
    seg = BeltModelSegmenter()
    a, b = lab_clip[0], lab_clip[1]
    seg.segment(a.image, frame_index=10)
    seg.segment(b.image, frame_index=12, travel_px=13.0)  # not the next frame
    assert seg.last_motion is None
    seg.segment(b.image, frame_index=13, travel_px=None)
    assert seg.last_motion is None
    seg.segment(b.image, frame_index=14, travel_px=0.0)
    assert seg.last_motion is not None
    seg.reset()
    seg.segment(b.image, frame_index=15, travel_px=1.0)
    assert seg.last_motion is None


def test_bad_inputs(lab_clip):
    with pytest.raises(InputError):
        BeltModelSegmenter(window_px=4)
    with pytest.raises(InputError):
        BeltModelSegmenter(lag_frames=0)
    with pytest.raises(InputError):
        BeltModelSegmenter(threshold_params={"k_low": -1})
    with pytest.raises(InputError):
        BeltModelSegmenter(threshold_params=[1, 2])
    seg = BeltModelSegmenter()
    img = lab_clip[0].image
    seg.segment(img, frame_index=0)
    with pytest.raises(InputError):
        seg.segment(img, frame_index=1, travel_px=float("inf"))
    with pytest.raises(InputError, match="shape"):
        seg.segment(np.ascontiguousarray(img[:-4]), frame_index=1, travel_px=1.0)
    # after the error the segmenter starts afresh with the new size
    small = np.ascontiguousarray(img[:-4])
    assert seg.segment(small, frame_index=2, travel_px=1.0).shape == small.shape[:2]
