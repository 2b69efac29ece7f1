"""An interlaced frame made whole at its first field's instant.

The second field of an interlaced frame (its other rows) is exposed half a frame interval
after the first (:mod:`motionstereo.video.interlace` tells which comes first). Over a
moving belt its rows show the belt that much further on. Each of them is resampled along
the belt's image motion back to the first field's instant, in the raw image (the belt
plane's own displacement field, through the aligner's geometry), and put back between the
first field's rows: the frame is then what a progressive camera would have seen at the first
field's instant, exactly on the belt. A point ``h`` above the belt moves
``Z_b / (Z_b - h)`` times as far, so its second-field rows keep ``(Z_b / (Z_b - h) - 1)`` of
the half interval's travel (1.6 px at the top of lab-sd's 140 mm pyramid); that rest is the
same in both frames of a pair (the same speed, the same height), so its disparity is kept.
"""

from __future__ import annotations

import cv2
import numpy as np

from motionstereo.belt.align import FrameAligner
from motionstereo.errors import InputError
from motionstereo.video.interlace import field_frame


class FieldWeaver:
    """Makes interlaced frames whole (see the module).

    Args:
        aligner: the run's aligner (its camera and belt plane).
        first_parity: 0 when the even (top) rows are exposed first, 1 for the odd rows.
    """

    def __init__(self, aligner: FrameAligner, first_parity: int) -> None:
        if first_parity not in (0, 1):
            raise InputError(f"field parity must be 0 or 1, got {first_parity!r}")
        self.first_parity = first_parity
        width, height = aligner.geometry.camera.image_size
        rows = np.arange(1 - first_parity, height, 2, dtype=np.float64)
        vv, uu = np.meshgrid(rows, np.arange(width, dtype=np.float64), indexing="ij")
        raw = np.stack([uu.ravel(), vv.ravel()], axis=1)
        on_belt = aligner.raw_to_aligned(raw)
        # the raw displacement of a belt point per aligned px of travel (+u), at each of the
        # second field's pixels; 0 where the pixel sees no belt plane
        moved = aligner.aligned_to_raw(on_belt + np.array([1.0, 0.0]))
        step = np.where(np.isfinite(moved), moved - raw, 0.0)
        self.rows = rows.astype(np.intp)
        self._u = uu.astype(np.float32)
        self._v = vv.astype(np.float32)
        self._step_u = step[:, 0].reshape(uu.shape).astype(np.float32)
        self._step_v = step[:, 1].reshape(uu.shape).astype(np.float32)

    def weave(self, frame: np.ndarray, travel_px: float) -> np.ndarray:
        """The frame with its second field moved back by the belt's travel between the
        fields.

        Args:
            frame: ``(H, W)`` or ``(H, W, C)`` raw interlaced frame.
            travel_px: the belt's travel between the two fields, aligned px.

        Returns:
            The whole frame at the first field's instant, shape and dtype of ``frame``.
        """
        second = field_frame(frame, 1 - self.first_parity)
        t = np.float32(travel_px)
        rows = cv2.remap(second, self._u + t * self._step_u, self._v + t * self._step_v,
                         cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        out = np.array(frame, copy=True)
        out[self.rows] = rows
        return out
