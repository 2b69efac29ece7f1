"""Stereo pre-processing of a motion-stereo pair.

The right (earlier) frame is shifted by the integer part of the belt travel, so the belt
lies at a residual disparity below one pixel and objects at small positive residuals: the
matcher searches a short range. Belt pixels of both frames are painted with one shared
pseudo-random texture, which forces zero residual disparity on the belt; the post-processor
puts the exact (sub-pixel) travel back on belt pixels, and adds the integer shift elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from motionstereo.errors import InputError


@dataclass(frozen=True)
class PreparedPair:
    """Matcher input made from a pair.

    Attributes:
        left, right: ``(H, W[, 3])`` uint8 images for the matcher.
        shift_px: integer part of the shift applied to the right frame.
        painted: ``(H, W)`` bool, True where the left image was painted (belt).
        right_valid: ``(H, W)`` bool, False where the shifted right frame has no data.
        offset_px: the exact shift of a sub-pixel shifted right frame (None: ``shift_px``).
        window: ``(rows, cols)`` slices of the frames these arrays are (None: the whole
            frames); see ``prepare_pair(window=...)``.
    """

    left: np.ndarray
    right: np.ndarray
    shift_px: int
    painted: np.ndarray
    right_valid: np.ndarray
    offset_px: float | None = None
    window: tuple[slice, slice] | None = None

    @property
    def disparity_offset_px(self) -> float:
        """What to add to a residual disparity: the shift the right frame was given."""
        return float(self.shift_px if self.offset_px is None else self.offset_px)


def belt_texture(
    shape: tuple[int, ...], *, seed: int = 12345, feature_px: float = 1.2
) -> np.ndarray:
    """A pseudo-random, well-matchable texture (uint8) of ``shape``; the same for a seed."""
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(shape[:2]).astype(np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), feature_px)
    noise = (noise - noise.mean()) / (noise.std() + 1e-9)
    tex = np.clip(128 + 45 * noise, 0, 255).astype(np.uint8)
    if len(shape) == 3:
        tex = np.repeat(tex[:, :, None], shape[2], axis=2)
    return tex


def shift_right_image(image: np.ndarray, shift_px: int, fill: int = 0) -> np.ndarray:
    """``out[:, u] = image[:, u - shift_px]`` (content moves to larger u); fill where empty."""
    out = np.full_like(image, fill)
    w = image.shape[1]
    s = int(shift_px)
    if s >= w or -s >= w:
        return out
    if s >= 0:
        out[:, s:] = image[:, : w - s]
    else:
        out[:, : w + s] = image[:, -s:]
    return out


def without_right_counterpart(disparity_px: np.ndarray, right_has_data: np.ndarray
                              ) -> np.ndarray:
    """Left pixels whose match ``x - d`` falls where the (shifted) right frame has no data.

    After the right frame is shifted by the belt travel, its first columns are empty: an
    object pixel of the left frame there was outside the camera's view in the right frame,
    so whatever the matcher found for it is not a measurement.

    Args:
        disparity_px: ``(H, W)`` residual disparity of the matcher (NaN: none).
        right_has_data: ``(H, W)`` bool, True where the matcher's right image holds data.

    Returns:
        ``(H, W)`` bool, True where either pixel neighbouring ``x - d`` has no data.
    """
    if disparity_px.shape != right_has_data.shape:
        raise InputError(f"disparity {disparity_px.shape} and right mask "
                         f"{right_has_data.shape} differ")
    out = np.zeros(disparity_px.shape, bool)
    _without_counterpart(np.asarray(disparity_px, np.float32),
                         np.ascontiguousarray(right_has_data, bool), out)
    return out


@numba.njit(cache=True, nogil=True)
def _without_counterpart(disparity, has_data, out):  # pragma: no cover - numba
    h, w = disparity.shape
    for y in range(h):
        for x in range(w):
            d = disparity[y, x]
            if not np.isfinite(d):
                continue
            src = x - d
            lo = int(np.floor(src))
            hi = int(np.ceil(src))
            out[y, x] = lo < 0 or hi > w - 1 or not (has_data[y, lo] and has_data[y, hi])


def prepare_pair(
    left: np.ndarray,
    right: np.ndarray,
    left_foreground: np.ndarray,
    right_foreground: np.ndarray,
    travel_px: float,
    *,
    paint_belt: bool = True,
    texture: np.ndarray | None = None,
    never_paint: np.ndarray | None = None,
    subpixel: bool = False,
    window: tuple[slice, slice] | None = None,
) -> PreparedPair:
    """Shift the right frame by ``floor(travel_px)`` and paint the belt of both frames.

    Args:
        left, right: ``(H, W[, 3])`` uint8 aligned frames, left = the later one.
        left_foreground, right_foreground: ``(H, W)`` bool object masks of each frame.
        travel_px: belt travel from right to left (aligned px, > 0).
        paint_belt: paint non-foreground pixels with the shared texture.
        texture: the shared texture (default :func:`belt_texture` of the image's shape).
        never_paint: ``(H, W)`` bool, columns of the left frame (and of the shifted right
            frame) never painted in either frame, whatever the masks say (pixels that did
            not move like the belt).
        subpixel: shift the right frame by the exact travel (cubic interpolation) instead of
            its integer part, so the belt lies at a residual of exactly 0, where a matcher's
            sub-pixel estimate has no pixel-locking bias (unpainted matching of the belt).
        window: ``(rows, cols)`` slices (steps of 1, within the frames): make only this part
            of the pair (what is matched), the same pixels as that part of the whole; the
            arrays returned are the window's.

    Returns:
        The :class:`PreparedPair`.
    """
    if left.shape != right.shape:
        raise InputError(f"pair images differ in shape: {left.shape} vs {right.shape}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise InputError("pair images must be uint8")
    for name, m in (("left_foreground", left_foreground), ("right_foreground", right_foreground)):
        if m.shape != left.shape[:2]:
            raise InputError(f"{name} has shape {m.shape}, expected {left.shape[:2]}")
    if not (math.isfinite(travel_px) and travel_px > 0):
        raise InputError(f"belt travel must be a positive number of pixels, got {travel_px}")
    if never_paint is not None and never_paint.shape != left.shape[:2]:
        raise InputError(f"never_paint has shape {never_paint.shape}, expected "
                         f"{left.shape[:2]}")
    tex = None
    if paint_belt:
        tex = belt_texture(left.shape) if texture is None else texture
        if tex.shape != left.shape:
            raise InputError(f"texture has shape {tex.shape}, expected {left.shape}")
    h, w = left.shape[:2]
    rows, cols = window if window is not None else (slice(0, h), slice(0, w))
    y0, y1, x0, x1 = rows.start or 0, rows.stop, cols.start or 0, cols.stop
    if not (0 <= y0 < y1 <= h and 0 <= x0 < x1 <= w and rows.step in (None, 1)
            and cols.step in (None, 1)):
        raise InputError(f"window {window} is not a part of the {h}x{w} frames")
    shift = math.floor(travel_px)
    if subpixel:
        # OpenCV's cubic warp gives pixel values that depend on the column where the warped
        # image starts (by 1 DN, now and then), so the warp starts at column 0; the window's
        # rows alone (a shift along the rows: every row's vertical weights are 0, 1, 0, 0)
        # and the columns up to its end and the cubic support's 2 beyond give the whole
        # warp's values there (tests/pipeline/test_foreground_shortcuts.py)
        M = np.array([[1.0, 0.0, float(travel_px)], [0.0, 1.0, 0.0]])
        source = np.ascontiguousarray(right[y0:y1, : min(w, x1 + 3)])
        right_shifted = cv2.warpAffine(source, M, (x1, y1 - y0), flags=cv2.INTER_CUBIC,
                                       borderMode=cv2.BORDER_CONSTANT)[:, x0:x1]
        shift = math.ceil(travel_px) + 1  # the first columns with a whole cubic support
    else:
        right_shifted = _shift_window(right, shift, y0, y1, x0, x1)
    right_fg = _shift_window(right_foreground.astype(np.uint8), shift, y0, y1, x0, x1
                             ).astype(bool)
    right_valid = np.broadcast_to(np.arange(x0, x1) >= shift, (y1 - y0, x1 - x0)).copy()
    painted = ~left_foreground[y0:y1, x0:x1].astype(bool)
    right_belt = ~right_fg & right_valid
    if never_paint is not None:
        painted &= ~never_paint[y0:y1, x0:x1]
        right_belt &= ~never_paint[y0:y1, x0:x1]
    left = left[y0:y1, x0:x1]
    if tex is not None:
        tex = tex[y0:y1, x0:x1]
        left = painted_with(left, tex, painted)
        right_shifted = painted_with(right_shifted, tex, right_belt)
    else:
        left = left.copy()
    part = None if window is None else (slice(y0, y1), slice(x0, x1))
    return PreparedPair(left, right_shifted, math.floor(travel_px),
                        painted if paint_belt else np.zeros_like(painted), right_valid,
                        offset_px=float(travel_px) if subpixel else None, window=part)


def _shift_window(image: np.ndarray, shift_px: int, y0: int, y1: int, x0: int, x1: int
                  ) -> np.ndarray:
    """``shift_right_image(image, shift_px)[y0:y1, x0:x1]``, made for that part only."""
    out = np.zeros((y1 - y0, x1 - x0) + image.shape[2:], image.dtype)
    s0, s1 = max(x0 - shift_px, 0), min(x1 - shift_px, image.shape[1])
    if s1 > s0:
        out[:, s0 + shift_px - x0 : s1 + shift_px - x0] = image[y0:y1, s0:s1]
    return out


def painted_with(image: np.ndarray, texture: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of ``image`` with ``texture``'s pixels where ``mask`` is set: the values of
    ``np.where(mask[..., None], texture, image)``, by OpenCV's masked copy (that broadcast
    takes 5 ms on a 300x250 colour box, the copy under 0.2).

    Args:
        image, texture: ``(H, W[, C])`` arrays of one shape and dtype.
        mask: ``(H, W)`` bool.
    """
    if image.shape != texture.shape or image.dtype != texture.dtype:
        raise InputError(f"image {image.shape} {image.dtype} and texture {texture.shape} "
                         f"{texture.dtype} differ")
    if mask.shape != image.shape[:2]:
        raise InputError(f"mask {mask.shape} does not fit the image {image.shape}")
    out = np.array(image, copy=True, order="C")
    if mask.any():
        out = cv2.copyTo(np.ascontiguousarray(texture), mask.astype(np.uint8), out)
    return out
