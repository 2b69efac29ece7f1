"""The factory, the protocol and the shared mask helpers."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import (
    SEGMENTER_NAMES,
    BeltModelSegmenter,
    ExternalMaskSegmenter,
    NoSegmenter,
    Segmenter,
    ThresholdSegmenter,
    make_segmenter,
)
from motionstereo.segment.base import (
    disk,
    fill_holes,
    finish_mask,
    label_cores,
    mask_cores,
    remove_small,
    shift_along_u,
)


def test_factory_builds_each_kind(tmp_path):
    assert isinstance(make_segmenter("threshold", k_low=3.0), ThresholdSegmenter)
    assert isinstance(make_segmenter("belt-model", lag_frames=2), BeltModelSegmenter)
    assert isinstance(make_segmenter("masks", folder=tmp_path), ExternalMaskSegmenter)
    none = make_segmenter("none")
    assert isinstance(none, NoSegmenter)
    for seg in (none, make_segmenter("threshold")):
        assert isinstance(seg, Segmenter)
    assert none.segment(np.zeros((5, 7, 3), np.uint8), frame_index=0).all()
    assert set(SEGMENTER_NAMES) == {"threshold", "belt-model", "masks", "onnx", "none"}


@pytest.mark.parametrize(
    ("name", "params", "match"),
    [
        ("grabcut", {}, "unknown segmenter"),
        ("threshold", {"sigma": 3}, "unknown parameter"),
        ("masks", {}, "needs parameter"),
        ("onnx", {}, "needs parameter"),
        ("threshold", {"margin_px": "three"}, "margin_px"),
        ("belt-model", {"k": -1}, "k must be"),
    ],
)
def test_factory_errors(name, params, match):
    with pytest.raises(InputError, match=match):
        make_segmenter(name, **params)


def test_mask_helpers():
    m = np.zeros((20, 20), bool)
    m[2:12, 2:12] = True
    m[5:8, 5:8] = False  # a hole
    m[15, 15] = True  # a speck
    filled = fill_holes(m)
    assert filled[6, 6] and filled[2:12, 2:12].all() and not filled[0, 0]
    assert not remove_small(m, 2)[15, 15] and remove_small(m, 2)[2, 2]
    out = finish_mask(m, holes=True, min_area_px=5, margin_px=1)
    assert out[1, 5] and out[12, 6] and not out[15, 15] and out[6, 6]
    # a region open to the border is not a hole
    edge = np.zeros((10, 10), bool)
    edge[:, 3] = edge[:, 6] = True
    assert not fill_holes(edge)[5, 4]
    img = np.arange(50, dtype=np.float32).reshape(5, 10)
    shifted = shift_along_u(img, 2.0, interpolation=0)
    np.testing.assert_array_equal(shifted[:, 2:], img[:, :-2])


def _cores_by_definition(labels: np.ndarray, margin_px: int) -> np.ndarray:
    """Each label keeps the pixels whose whole disk (within the image) carries it."""
    h, w = labels.shape
    offsets = np.argwhere(disk(margin_px) > 0) - margin_px
    keep = labels != 0
    for dy, dx in offsets:
        shifted = np.full((h + 2 * margin_px, w + 2 * margin_px), -1, np.int64)
        shifted[margin_px:margin_px + h, margin_px:margin_px + w] = labels
        seen = shifted[margin_px + dy:margin_px + dy + h, margin_px + dx:margin_px + dx + w]
        keep &= (seen == labels) | (seen == -1)  # beyond the border: no erosion
    return np.where(keep, labels, 0)


@pytest.mark.parametrize("top", [3, 300, 70_000])
def test_label_and_mask_cores_keep_the_pixels_whose_whole_disk_is_theirs(top):
    """On blobby labels that touch each other and the border, and a small object far from
    the others (a small box: the crop), the cores are those of the definition, for labels
    of every width (uint8, uint16 and float32 tests)."""
    rng = np.random.default_rng(top)
    labels = np.zeros((70, 90), np.int64)
    for _ in range(12):
        y, x = rng.integers(0, 70), rng.integers(0, 90)
        labels[max(0, y - 9):y + 9, max(0, x - 12):x + 12] = rng.integers(1, top + 1)
    labels[rng.random(labels.shape) < 0.03] = 0  # holes
    for margin in (1, 3):
        assert np.array_equal(label_cores(labels, margin), _cores_by_definition(labels, margin))
        one = labels == labels[labels > 0][0]
        expected = _cores_by_definition(one.astype(np.int64), margin) > 0
        assert np.array_equal(mask_cores(one, margin), expected)
        assert np.array_equal(label_cores(one.astype(np.int32), margin) > 0, expected)
    small = np.zeros((40, 50), bool)
    small[30:36, 20:27] = True
    assert np.array_equal(mask_cores(small, 2), _cores_by_definition(small.astype(np.int64), 2)
                          > 0)
    assert mask_cores(small, 2).sum() == 2 * 3  # a 6 x 7 box less 2 px on every side
    assert np.array_equal(mask_cores(small, 0), small)
    assert not mask_cores(np.zeros((5, 5), bool), 2).any()
    with pytest.raises(InputError, match="margin_px"):
        mask_cores(small, -1)
    with pytest.raises(InputError, match="2-D"):
        mask_cores(np.zeros(5, bool), 1)
