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

Once a pair is matched, :meth:`FieldWeaver.weave_at` weaves a frame again with each
second-field pixel moved back by its own point's travel: ``k`` times the belt's, ``k`` the
point's disparity over the belt's (``Z_b / (Z_b - h)``), given on the aligned grid at the
first field's instant.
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
        # where each second-field pixel lies in the aligned image (far off: no belt plane)
        seen = np.where(np.isfinite(on_belt), on_belt, -1e6)
        self._aligned_u = seen[:, 0].reshape(uu.shape).astype(np.float32)
        self._aligned_v = seen[:, 1].reshape(uu.shape).astype(np.float32)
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
        return self._woven(frame, np.float32(travel_px))

    def weave_at(self, frame: np.ndarray, travel_px: float, ratio: np.ndarray,
                 origin_px: tuple[int, int]) -> np.ndarray:
        """The frame with each second-field pixel moved back by its own point's travel
        between the fields: ``ratio`` times the belt's.

        Args:
            frame: ``(H, W)`` or ``(H, W, C)`` raw interlaced frame.
            travel_px: the belt's travel between the two fields, aligned px.
            ratio: ``(h, w)`` float, the travel of the point seen at each pixel of an aligned
                grid (at the first field's instant) over the belt's (1 on the belt).
            origin_px: ``(x, y)`` of that grid's first pixel in the aligned image.

        Returns:
            The whole frame at the first field's instant, shape and dtype of ``frame``;
            where ``ratio`` is 1 (and beyond its grid) the same as :meth:`weave`.
        """
        ratio = np.asarray(ratio, dtype=np.float32)
        if ratio.ndim != 2:
            raise InputError(f"a travel ratio is an (h, w) map, got shape {ratio.shape}")
        x0, y0 = np.float32(origin_px[0]), np.float32(origin_px[1])
        at = cv2.remap(ratio, self._aligned_u - x0, self._aligned_v - y0, cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
        return self._woven(frame, np.float32(travel_px) * at)

    def _woven(self, frame: np.ndarray, travel_px: np.float32 | np.ndarray) -> np.ndarray:
        second = field_frame(frame, 1 - self.first_parity)
        t = travel_px
        rows = cv2.remap(second, self._u + t * self._step_u, self._v + t * self._step_v,
                         cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
        out = np.array(frame, copy=True)
        out[self.rows] = rows
        return out


def _holes_filled(values: np.ndarray) -> np.ndarray:
    """``values`` (``(h, w)``, NaN holes) with each hole the smaller of the nearest values to
    its left and right along its row (the farther surface: a hole beside an object is what
    the object hides), 1 in a row without any."""
    h, w = values.shape
    known = np.isfinite(values)
    cols = np.arange(w)
    last = np.maximum.accumulate(np.where(known, cols, -1), axis=1)
    nxt = np.minimum.accumulate(np.where(known, cols, w)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(h)[:, None]
    left = np.where(last >= 0, values[rows, np.maximum(last, 0)], np.inf)
    right = np.where(nxt < w, values[rows, np.minimum(nxt, w - 1)], np.inf)
    fill = np.minimum(left, right)
    fill = np.where(np.isfinite(fill), fill, 1.0)
    return np.where(known, values, fill)


def travel_ratios(disparity_px: np.ndarray, travel_px: float, *,
                  bounds: tuple[float, float] = (0.5, 4.0)
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Each point's travel over the belt's (its disparity over the belt's travel, ``Z_b /
    (Z_b - h)``) on the grids of a pair's two frames, for :meth:`FieldWeaver.weave_at`.

    The disparity is on the later frame's grid: the point seen at its ``(x, y)`` is seen at
    ``(x - d, y)`` in the earlier frame, where the ratio is carried (the nearer point where
    two meet there); a pixel of either grid without one takes the smaller of the nearest
    along its row (the farther surface: what an object hides), 1 in a row without any.

    Args:
        disparity_px: ``(h, w)`` disparities of the pair (later frame's grid; NaN, or <= 0,
            where none).
        travel_px: the belt's travel between the frames (> 0).
        bounds: the ratios kept (beyond: clipped).

    Returns:
        ``(later, earlier)``: float32 ratio maps of the grids.
    """
    if not (np.isfinite(travel_px) and travel_px > 0):
        raise InputError(f"a pair's travel must be > 0 px, got {travel_px}")
    d = np.asarray(disparity_px, dtype=np.float64)
    good = np.isfinite(d) & (d > 0)
    ratio = np.where(good, d / float(travel_px), np.nan)
    ratio = np.where(good, np.clip(ratio, *bounds), np.nan)
    later = _holes_filled(ratio)
    h, w = d.shape
    ys, xs = np.nonzero(good)
    at = xs - d[ys, xs]
    col = np.rint(at)
    inside = (col >= 0) & (col <= w - 1)
    carried = np.full(h * w, -np.inf)
    np.maximum.at(carried, ys[inside] * w + col[inside].astype(np.intp),
                  ratio[ys[inside], xs[inside]])
    carried = np.where(np.isfinite(carried), carried, np.nan).reshape(h, w)
    return later.astype(np.float32), _holes_filled(carried).astype(np.float32)
