"""External mask folders: raw-coordinate files mapped to the aligned frame."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.segment import ExternalMaskSegmenter, make_segmenter
from tests.helpers.segment_truth import iou


def write_raw_masks(folder, clip, *, labels: bool = False, name="{:06d}.png"):
    """Truth masks of the raw (uncropped) frames: the aligned crop is rows ``crop`` of them."""
    folder.mkdir(exist_ok=True)
    for fr in clip:
        r0, r1 = fr.crop
        raw = np.zeros((r1 + 7 + r0, fr.ids.shape[1]), np.uint8)  # rows beyond the belt too
        raw[r0:r1] = np.where(fr.objects, fr.ids if labels else 255, 0)
        cv2.imwrite(str(folder / name.format(fr.index)), raw)


@pytest.mark.slow
def test_raw_masks_mapped_to_aligned(tmp_path, sea_clip):
    write_raw_masks(tmp_path / "m", sea_clip)
    r0, r1 = sea_clip[0].crop
    calls = []

    def to_aligned(mask: np.ndarray) -> np.ndarray:
        calls.append(mask.shape)
        return mask[r0:r1]

    seg = make_segmenter("masks", folder=tmp_path / "m", to_aligned=to_aligned)
    for fr in sea_clip:
        mask = seg.segment(fr.image, frame_index=fr.index)
        assert np.array_equal(mask, fr.objects)
        assert seg.last_labels is None
    assert len(calls) == len(sea_clip) and calls[0][0] > r1
    dilated = ExternalMaskSegmenter(tmp_path / "m", to_aligned=to_aligned, margin_px=2)
    fr = sea_clip[0]
    big = dilated.segment(fr.image, frame_index=fr.index)
    assert (big & fr.objects).sum() == fr.objects.sum() and big.sum() > fr.objects.sum()


def test_label_images_give_instances(tmp_path, sea_clip):
    write_raw_masks(tmp_path / "l", sea_clip, labels=True, name="mask_{:04d}.png")
    r0, r1 = sea_clip[0].crop
    seg = ExternalMaskSegmenter(
        tmp_path / "l", pattern="mask_%04d.png", to_aligned=lambda m: m[r0:r1]
    )
    fr = sea_clip[1]
    mask = seg.segment(fr.image, frame_index=fr.index)
    assert iou(mask, fr.objects) == 1.0
    assert seg.last_labels is not None and seg.last_labels.dtype == np.int32
    assert np.array_equal(seg.last_labels, np.where(fr.objects, fr.ids, 0))


def test_missing_file_and_bad_sizes(tmp_path, sea_clip):
    write_raw_masks(tmp_path / "m", sea_clip[:1])
    fr = sea_clip[0]
    seg = ExternalMaskSegmenter(tmp_path / "m", to_aligned=lambda m: m[fr.crop[0] : fr.crop[1]])
    with pytest.raises(InputError, match=r"000099\.png"):
        seg.segment(fr.image, frame_index=99)
    raw_size = ExternalMaskSegmenter(tmp_path / "m")  # raw masks, no mapping: wrong size
    with pytest.raises(InputError, match="to_aligned"):
        raw_size.segment(fr.image, frame_index=fr.index)
    (tmp_path / "m" / "000005.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match=r"000005\.png"):
        seg.segment(fr.image, frame_index=5)


@pytest.mark.parametrize(
    "params",
    [
        {"folder": "/nonexistent/masks"},
        {"pattern": "mask.png"},
        {"pattern": "{frame:06d}.png"},
        {"to_aligned": 3},
        {"margin_px": -2},
    ],
)
def test_bad_params(tmp_path, params):
    params = {"folder": tmp_path, **params}
    with pytest.raises(InputError):
        ExternalMaskSegmenter(**params)
