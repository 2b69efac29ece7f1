"""The pair stages' shortcuts in ``pipeline.monocular`` give exactly what they replace: the
shared grey frames (``MotionStereoPipeline._grey``: each aligned frame converted once for the
pair's stages that test grey levels) and the one-pass masked marks (``_mark``)."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from motionstereo.pipeline import monocular
from motionstereo.pipeline.monocular import MotionStereoPipeline


def test_grey_is_opencvs_conversion_made_once_per_frame() -> None:
    rng = np.random.default_rng(2)
    frames = [rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
              for _ in range(monocular._GREY_KEPT + 2)]
    pipe = SimpleNamespace(_grey_lock=threading.Lock(), _grey_frames=[])
    first = MotionStereoPipeline._grey(pipe, frames[0])
    assert np.array_equal(first, cv2.cvtColor(frames[0], cv2.COLOR_BGR2GRAY))
    assert not first.flags.writeable  # shared by the frame's pairs and stages
    assert MotionStereoPipeline._grey(pipe, frames[0]) is first  # converted once
    # a copy of the frame (another array) is converted anew, to the same pixels
    again = MotionStereoPipeline._grey(pipe, frames[0].copy())
    assert again is not first and np.array_equal(again, first)
    for f in frames[1:]:
        assert np.array_equal(MotionStereoPipeline._grey(pipe, f),
                              cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    assert len(pipe._grey_frames) == monocular._GREY_KEPT  # only the last frames kept
    grey = frames[1][..., 0].copy()
    assert MotionStereoPipeline._grey(pipe, grey) is grey  # a grey frame as it is


def test_mark_is_numpys_masked_assignments() -> None:
    """``_mark`` (one pass) sets what numpy's three masked assignments set: float64 and
    float32 disparities, NaN and a travel that float32 rounds, bits set and cleared, and
    views (numpy's path) alike."""
    from motionstereo.errors import InputError
    from motionstereo.stereo import result as vbits

    rng = np.random.default_rng(4)
    shape = (61, 83)
    mask = rng.random(shape) < 0.4
    mask[:5] = True
    for dtype in (np.float64, np.float32):
        for value, set_bits, clear_bits in ((np.nan, vbits.BORDER, vbits.VALID),
                                            (12.345678912345, vbits.VALID, 0)):
            disparity = rng.uniform(0, 30, shape).astype(dtype)
            confidence = rng.random(shape).astype(np.float32)
            validity = rng.integers(0, 1 << 11, shape).astype(np.uint16)
            want = [a.copy() for a in (disparity, confidence, validity)]
            want[0][mask] = value
            want[1][mask] = 0.5
            want[2][mask] = (want[2][mask] | set_bits) & ~np.uint16(clear_bits)
            for view in (False, True):
                got = [a.copy() for a in (disparity, confidence, validity)]
                parts = [a[:, 3:] if view else a for a in got]
                m = mask[:, 3:] if view else mask
                monocular._mark(m, parts[0], value, parts[1], 0.5, parts[2], set_bits,
                                clear_bits)
                for g, w in zip(got, want, strict=True):
                    if view:
                        g, w = g[:, 3:], w[:, 3:]
                    assert g.dtype == w.dtype and np.array_equal(g.view(np.uint8),
                                                                 w.view(np.uint8))
    with pytest.raises(InputError):
        monocular._mark(mask[1:], disparity, 0.0, confidence, 0.0, validity, vbits.VALID)
