"""Threshold + morphology segmenter on rendered lab and sea frames, and its input checks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import ThresholdSegmenter
from tests.helpers.segment_truth import iou, recall


def test_lab_pyramid_iou_and_recall(lab_clip):
    core_seg = ThresholdSegmenter(margin_px=0)
    safe_seg = ThresholdSegmenter(margin_px=3)
    for fr in lab_clip:
        core = core_seg.segment(fr.image, frame_index=fr.index)
        safe = safe_seg.segment(fr.image, frame_index=fr.index)
        assert core.shape == fr.ids.shape and core.dtype == bool
        assert iou(core, fr.objects) > 0.95
        assert recall(core, fr.objects) > 0.98
        assert recall(safe, fr.objects) > 0.999
        # the dilation is a margin, not a blow-up
        assert safe.sum() < 1.3 * fr.objects.sum()


def test_sea_fish_iou_and_recall(sea_clip):
    core_seg = ThresholdSegmenter(margin_px=0)
    safe_seg = ThresholdSegmenter(margin_px=3)
    for fr in sea_clip:
        core = core_seg.segment(fr.image, frame_index=fr.index)
        safe = safe_seg.segment(fr.image, frame_index=fr.index)
        assert iou(core, fr.objects) > 0.85
        assert recall(core, fr.objects) > 0.98
        assert recall(safe, fr.objects) > 0.999
        # every fish is found, each by most of its pixels
        for obj in np.unique(fr.ids[fr.objects]):
            assert recall(core, fr.ids == obj) > 0.95, f"fish {obj}"


def jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    """RGB image after a JPEG round trip (block artefacts, 4:2:0 chroma, like H.264)."""
    ok, buf = cv2.imencode(".jpg", image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return np.ascontiguousarray(cv2.imdecode(buf, cv2.IMREAD_COLOR)[:, :, ::-1])


@pytest.mark.parametrize(("clip", "min_iou"), [("lab_clip", 0.93), ("sea_clip", 0.75)])
def test_compressed_frames_keep_recall(request, clip, min_iou):
    for fr in request.getfixturevalue(clip)[:2]:
        image = jpeg(fr.image, 60)
        core = ThresholdSegmenter(margin_px=0).segment(image, frame_index=fr.index)
        safe = ThresholdSegmenter(margin_px=3).segment(image, frame_index=fr.index)
        assert recall(core, fr.objects) > 0.97
        assert recall(safe, fr.objects) > 0.999
        assert iou(core, fr.objects) > min_iou


def test_color_order_flag_and_otsu(lab_clip):
    fr = lab_clip[0]
    rgb = ThresholdSegmenter(margin_px=0).segment(fr.image, frame_index=0)
    bgr = ThresholdSegmenter(margin_px=0, color_order="bgr").segment(
        np.ascontiguousarray(fr.image[:, :, ::-1]), frame_index=0
    )
    assert iou(rgb, bgr) > 0.999
    otsu = ThresholdSegmenter(margin_px=0, method="otsu").segment(fr.image, frame_index=0)
    assert iou(otsu, fr.objects) > 0.9
    assert recall(otsu, fr.objects) > 0.97


def test_plain_belt_has_no_foreground():
    rng = np.random.default_rng(3)
    h, w = 200, 320
    base = np.array([90, 110, 135], np.float64)
    # textured belt plus a brightness gradient (vignetting); no object
    grad = np.linspace(-15, 15, w)[None, :, None]
    belt = base + rng.normal(0, 12, (h, w, 1)) + rng.normal(0, 2, (h, w, 3)) + grad
    image = np.clip(belt, 0, 255).astype(np.uint8)
    mask = ThresholdSegmenter(margin_px=3).segment(image, frame_index=0)
    assert mask.mean() < 0.002
    # a grey (belt-level) frame is accepted too
    grey = ThresholdSegmenter().segment(image[:, :, 1], frame_index=0)
    assert grey.shape == (h, w)


def test_running_model_follows_the_clip(lab_clip):
    seg = ThresholdSegmenter(margin_px=0, learn_rate=0.3)
    for fr in lab_clip:
        mask = seg.segment(fr.image, frame_index=fr.index)
        assert recall(mask, fr.objects) > 0.98
    assert seg.model is not None and seg.model.inlier_fraction > 0.5
    seg.reset()
    assert seg.model is None


@pytest.mark.parametrize(
    "frame",
    [
        np.zeros((20, 30, 3), np.float32),
        np.zeros((20, 30, 4), np.uint8),
        np.zeros((20,), np.uint8),
        [[1, 2], [3, 4]],
    ],
)
def test_bad_frames(frame):
    with pytest.raises(InputError):
        ThresholdSegmenter().segment(frame, frame_index=0)


@pytest.mark.parametrize(
    "params",
    [
        {"k_low": 5.0, "k_high": 3.0},
        {"method": "kmeans"},
        {"margin_px": -1},
        {"min_area_px": 2.5},
        {"color_order": "hsv"},
        {"learn_rate": 0},
        {"k_low": float("nan")},
    ],
)
def test_bad_params(params):
    with pytest.raises(InputError):
        ThresholdSegmenter(**params)


def test_frame_without_belt_is_an_error(lab_clip):
    image = lab_clip[0].image
    exclude = np.ones(image.shape[:2], bool)  # nothing left to learn the belt from
    exclude[:8, :8] = False
    with pytest.raises(InputError, match="belt"):
        ThresholdSegmenter().core(image, exclude=exclude)
    with pytest.raises(InputError, match="exclude"):
        ThresholdSegmenter().core(image, exclude=exclude[:-1])
