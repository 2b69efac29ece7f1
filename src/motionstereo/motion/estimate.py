"""The value every belt-travel estimator returns, and the helpers they share.

All estimators work on *aligned* belt images (the belt moves along +u, rows are epipolar lines).
They never touch files: they take arrays and return a :class:`TravelEstimate`. A failed
estimation is a value (``ok=False`` with a ``reason``), never an exception, so a stream can go
on and the tracker can predict through the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from motionstereo.errors import InputError

#: ``(x0, y0, width, height)`` in pixels of the aligned image.
Roi = tuple[int, int, int, int]


#: label of static surroundings in foreground label maps (the renderer's convention); a
#: boolean foreground map has no such label, so the object fallback sees only the ROI
STATIC_LABEL = 255

@dataclass(frozen=True)
class TravelEstimate:
    """Belt travel between two aligned frames.

    Attributes:
        travel_px: displacement of the belt along +u from the earlier to the later frame, px
            (NaN when ``ok`` is False).
        dv_px: displacement along v, px; should be ~0 on well aligned frames (diagnostic).
        sigma_px: one-sigma uncertainty of ``travel_px`` (standard error), px; ``inf`` when
            unknown.
        n_inliers: number of measurements (keypoint matches, marker corners, pixels / 1000 for
            dense methods) behind the estimate.
        source: the estimator: ``"keypoints"``, ``"phase"``, ``"markers"`` or ``"predicted"``.
        ok: whether the estimate is usable.
        reason: why it is not usable, or a note (e.g. a disagreement), empty when all is well.
    """

    travel_px: float
    dv_px: float
    sigma_px: float
    n_inliers: int
    source: str
    ok: bool
    reason: str = ""

    @classmethod
    def failed(cls, source: str, reason: str, *, n_inliers: int = 0) -> TravelEstimate:
        """An estimate that did not work, saying why."""
        return cls(math.nan, math.nan, math.inf, int(n_inliers), source, False, reason)


def as_gray(frame: np.ndarray, name: str = "frame") -> np.ndarray:
    """A frame as a 2-D uint8 or float32 grey image.

    Args:
        frame: ``(H, W)`` or ``(H, W, 3)`` BGR image, uint8/uint16/float.
        name: name used in error messages.

    Returns:
        ``(H, W)`` uint8 image (float inputs are clipped to 0..255 and rounded).
    """
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a[..., :3] if a.dtype == np.uint8 else a[..., :3].astype(np.float32),
                         cv2.COLOR_BGR2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim != 2 or a.size == 0:
        raise InputError(f"{name} must be (H, W) or (H, W, 3), got shape {np.shape(frame)}")
    if a.dtype == np.uint8:
        return a
    if a.dtype == np.uint16:
        return (a >> 8).astype(np.uint8)
    return np.clip(np.rint(a), 0, 255).astype(np.uint8)


def as_float_gray(frame: np.ndarray, name: str = "frame") -> np.ndarray:
    """A frame as a 2-D float32 grey image (no quantisation for float inputs)."""
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] >= 3:
        a = cv2.cvtColor(a[..., :3].astype(np.float32), cv2.COLOR_BGR2GRAY)
    elif a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim != 2 or a.size == 0:
        raise InputError(f"{name} must be (H, W) or (H, W, 3), got shape {np.shape(frame)}")
    return a.astype(np.float32, copy=False)


def same_frame(kept: np.ndarray | None, frame: np.ndarray | None) -> bool:
    """Whether ``frame`` holds what ``kept`` (a copy made earlier) holds: lets an estimator
    reuse per-frame work for the next pair, even when a caller refills one buffer."""
    if kept is None or frame is None:
        return kept is None and frame is None
    return kept.shape == frame.shape and kept.dtype == frame.dtype and np.array_equal(kept, frame)


def belt_pixels(
    shape: tuple[int, int],
    *,
    foreground: np.ndarray | None = None,
    roi: Roi | None = None,
    dilate_px: int = 0,
) -> np.ndarray:
    """Boolean map of the pixels that show the belt and may be measured.

    Args:
        shape: ``(H, W)`` of the aligned image.
        foreground: optional ``(H, W)`` map, non-zero on objects (excluded); instance-id maps
            are fine.
        roi: optional ``(x0, y0, w, h)``; pixels outside it are excluded.
        dilate_px: grow the foreground by this many pixels (keeps descriptor supports and
            correlation windows off object edges and shadows).

    Returns:
        ``(H, W)`` bool, True where the belt may be measured.
    """
    h, w = int(shape[0]), int(shape[1])
    ok = np.zeros((h, w), dtype=bool)
    if roi is None:
        ok[:] = True
    else:
        x0, y0, rw, rh = (int(v) for v in roi)
        if rw <= 0 or rh <= 0:
            raise InputError(f"roi must have positive size, got {roi!r}")
        ok[max(y0, 0) : max(y0 + rh, 0), max(x0, 0) : max(x0 + rw, 0)] = True
    if foreground is not None:
        fg = np.asarray(foreground)
        if fg.shape[:2] != (h, w):
            raise InputError(f"foreground mask shape {fg.shape} does not match frame {(h, w)}")
        fg = (fg if fg.ndim == 2 else fg[..., 0]) != 0
        if dilate_px > 0 and fg.any():
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_px + 1,) * 2)
            fg = cv2.dilate(fg.astype(np.uint8), k) != 0
        ok &= ~fg
    return ok
