"""Belt background model that uses the known belt motion (parallax) plus the belt's colour.

In an aligned frame the belt surface moves rigidly along +u by the measured travel, so the
previous frame shifted by ``travel_px`` predicts every belt pixel of the current one.
Anything above the belt moves faster (``travel * Z_b / (Z_b - h)``), and static surroundings
do not move at all, so their compensated difference is large wherever they are textured. A
median over a small window keeps the test robust to noise and to isolated interpolation
errors; its threshold is the belt's own robust difference level in this frame. Belt-coloured
but textured objects are found this way; the colour model
(:class:`~motionstereo.segment.threshold.ThresholdSegmenter`) finds untextured objects and
object parts too low to show parallax. The colour model is refitted on each frame without
the pixels the motion test called foreground (a running belt-appearance model). The first
frame, a frame without a known travel, and a frame whose index does not follow the previous
one use the colour model alone. The median compensated difference (``last_belt_residual``)
tells how well the given travel explains the belt: a wrong travel raises it several-fold.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import cv2
import numpy as np

from motionstereo.errors import InputError
from motionstereo.segment.base import (
    check_color_order,
    check_frame,
    check_number,
    finish_mask,
    shift_along_u,
    shift_valid,
    to_lab,
)
from motionstereo.segment.threshold import ThresholdSegmenter


class BeltModelSegmenter:
    """Motion-compensated belt background model combined with the belt colour model.

    Args:
        color_order: channel order of the frames, ``"rgb"`` or ``"bgr"``.
        k: threshold of the compensated difference in robust belt sigmas (MAD) above its
            median.
        min_diff: lowest threshold of the compensated difference (L* units, 0..100).
        window_px: side of the median window over the compensated difference (odd, 3 or 5).
        blur_sigma_px: Gaussian blur of both frames before differencing (makes the sub-pixel
            interpolation of the previous frame comparable with the unshifted current one).
        lag_frames: compare with the frame this many calls back (more travel, more parallax);
            the travels of the calls in between are summed.
        use_color: combine with the colour model (recommended: the motion test cannot see
            untextured objects or object parts at belt level).
        close_px: radius of the morphological closing of the combined mask.
        fill: fill holes.
        min_area_px: smallest object kept, in pixels.
        margin_px: radius of the final conservative dilation.
        threshold_params: keyword arguments of the colour model
            (:class:`~motionstereo.segment.threshold.ThresholdSegmenter`); its ``margin_px``
            is ignored.
    """

    #: whether :meth:`segment` uses ``travel_px`` (if not, frames may be segmented ahead)
    uses_travel = True

    def __init__(
        self,
        *,
        color_order: str = "rgb",
        k: float = 5.0,
        min_diff: float = 1.0,
        window_px: int = 5,
        blur_sigma_px: float = 0.8,
        lag_frames: int = 3,
        use_color: bool = True,
        close_px: int = 2,
        fill: bool = True,
        min_area_px: int = 64,
        margin_px: int = 3,
        threshold_params: dict[str, Any] | None = None,
    ) -> None:
        self.color_order = check_color_order(color_order)
        self.k = float(check_number(k, "k", minimum=0.5))
        self.min_diff = float(check_number(min_diff, "min_diff", minimum=0))
        self.window_px = int(check_number(window_px, "window_px", minimum=1, integer=True))
        if self.window_px not in (1, 3, 5):
            raise InputError(f"window_px must be 1, 3 or 5, got {window_px!r}", "segmenter")
        self.blur_sigma_px = float(check_number(blur_sigma_px, "blur_sigma_px", minimum=0))
        self.lag_frames = int(check_number(lag_frames, "lag_frames", minimum=1, integer=True))
        self.use_color = bool(use_color)
        self.close_px = int(check_number(close_px, "close_px", minimum=0, integer=True))
        self.fill = bool(fill)
        self.min_area_px = int(check_number(min_area_px, "min_area_px", minimum=0, integer=True))
        self.margin_px = int(check_number(margin_px, "margin_px", minimum=0, integer=True))
        if not isinstance(threshold_params, dict | None):
            raise InputError("threshold_params must be a mapping", "segmenter")
        params = dict(threshold_params or {})
        params.pop("margin_px", None)
        params.setdefault("color_order", self.color_order)
        params.setdefault("min_area_px", self.min_area_px)
        self.color = ThresholdSegmenter(margin_px=0, **params)
        self.last_labels: np.ndarray | None = None
        self.last_motion: np.ndarray | None = None
        self.last_belt_residual: float | None = None
        self._history: deque[tuple[np.ndarray, float]] = deque(maxlen=self.lag_frames)
        self._last_index: int | None = None

    def reset(self) -> None:
        """Forget the previous frames and the running colour model."""
        self._history.clear()
        self._last_index = None
        self.last_motion = None
        self.last_belt_residual = None
        self.color.reset()

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """Foreground mask (see :meth:`motionstereo.segment.base.Segmenter.segment`).

        Args:
            frame: ``(H, W, 3)`` uint8 aligned frame.
            frame_index: index of the frame; not following the previous call resets the
                motion history.
            travel_px: belt travel along +u since the previous call's frame, aligned pixels.

        Returns:
            ``(H, W)`` bool mask.
        """
        image = check_frame(frame)
        if travel_px is not None:
            check_number(travel_px, "travel_px")
        lum = to_lab(image, self.color_order)[:, :, 0]
        if self.blur_sigma_px > 0:
            lum = cv2.GaussianBlur(lum, (0, 0), self.blur_sigma_px)
        follows = self._last_index is not None and frame_index == self._last_index + 1
        if not follows or travel_px is None:
            self._history.clear()
        if self._history and self._history[0][0].shape != lum.shape:
            previous = self._history[0][0].shape
            self.reset()  # the next frame starts afresh
            raise InputError(
                f"frame shape {image.shape[:2]} differs from the previous frame's {previous}",
                "belt-model segmenter",
            )
        motion = None
        self.last_belt_residual = None
        if self._history and travel_px is not None:
            # the oldest kept frame; total travel from it to now
            total = float(travel_px) + sum(t for _, t in list(self._history)[1:])
            motion = self._motion(lum, self._history[0][0], total)
        self.last_motion = motion
        raw = np.zeros(lum.shape, bool) if motion is None else motion
        if self.use_color or motion is None:
            raw = raw | self.color.raw(image, exclude=motion)
        mask = finish_mask(
            raw,
            close_px=self.close_px,
            holes=self.fill,
            min_area_px=self.min_area_px,
            margin_px=self.margin_px,
        )
        # history entries: (luminance, travel from the previous entry to this one)
        self._history.append((lum, 0.0 if travel_px is None else float(travel_px)))
        self._last_index = int(frame_index)
        return mask

    def _motion(self, lum: np.ndarray, prev: np.ndarray, travel_px: float) -> np.ndarray:
        """Pixels whose motion-compensated difference is above the belt's own level."""
        h, w = lum.shape
        shifted = shift_along_u(prev, travel_px, interpolation=cv2.INTER_CUBIC)
        valid_cols = shift_valid(w, travel_px)
        diff = np.abs(lum - shifted).astype(np.float32)
        if self.window_px > 1:
            diff = cv2.medianBlur(diff, self.window_px)
        sample = diff[:, valid_cols]
        if sample.size < 16:
            return np.zeros((h, w), bool)
        med = float(np.median(sample))
        self.last_belt_residual = med
        mad = float(np.median(np.abs(sample - med))) * 1.4826
        thr = max(med + self.k * mad, self.min_diff)
        out = diff > thr
        out[:, ~valid_cols] = False
        return out
