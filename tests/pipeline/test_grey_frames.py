"""The pipeline's shared grey frames (``MotionStereoPipeline._grey``): each aligned frame is
converted once for the pair's stages that test grey levels, the same pixels as converting it
where it is used."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import cv2
import numpy as np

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
