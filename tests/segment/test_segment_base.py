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
from motionstereo.segment.base import fill_holes, finish_mask, remove_small, shift_along_u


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
