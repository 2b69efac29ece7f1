"""The segmenter interface, its factory and the mask helpers every segmenter shares.

A segmenter turns an aligned belt frame (the belt moves along +u, see
:mod:`motionstereo.belt.align`) into an ``(H, W)`` bool foreground mask: ``True`` wherever the
pixel is *not* belt (objects, and anything else that does not move with the belt surface).
The pipeline paints the non-foreground pixels of a stereo pair with one shared synthetic
texture, so an object pixel wrongly called belt costs much more than a belt pixel called
object: every segmenter ends with a conservative dilation by ``margin_px``.

Segmenters that know instances (an instance-segmentation model, label-image masks) also leave
an ``(H, W)`` int32 instance image of their last call in ``last_labels`` (0 = belt), which
:class:`~motionstereo.segment.tracking.InstanceTracker` accepts.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np

from motionstereo.errors import InputError

COLOR_ORDERS = ("rgb", "bgr")


@runtime_checkable
class Segmenter(Protocol):
    """Foreground segmentation of aligned belt frames (a small streaming stage).

    A segmenter whose ``uses_travel`` is False promises that its masks do not depend on the
    ``travel_px`` it is given, so the pipeline may segment frames before their travel is
    measured (in a read-ahead thread); one without the attribute is assumed to use it.

    A segmenter that grows its masks by a safety margin says so in ``margin_px`` (px): the
    objects are measured without it (:func:`label_cores`); one without the attribute grows
    nothing.
    """

    last_labels: np.ndarray | None
    uses_travel: bool

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """Foreground mask of one aligned frame.

        Args:
            frame: ``(H, W, 3)`` uint8 aligned frame (colour order per the segmenter's
                ``color_order``) or ``(H, W)`` uint8 grey.
            frame_index: index of the frame in the clip (names external mask files; a value
                that does not follow the previous call's resets motion-based state).
            travel_px: belt travel along +u in aligned pixels since the previous call's
                frame (sub-pixel); ``None`` where unknown.

        Returns:
            ``(H, W)`` bool mask, ``True`` = not belt.
        """
        ...

    def reset(self) -> None:
        """Forget all state carried between frames."""
        ...


class NoSegmenter:
    """No segmentation: every pixel is foreground, so nothing of the frame gets painted."""

    #: whether :meth:`segment` uses ``travel_px`` (if not, frames may be segmented ahead)
    uses_travel = False

    def __init__(self) -> None:
        self.last_labels: np.ndarray | None = None

    def segment(
        self, frame: np.ndarray, *, frame_index: int, travel_px: float | None = None
    ) -> np.ndarray:
        """All-``True`` ``(H, W)`` mask (see :meth:`Segmenter.segment`)."""
        image = check_frame(frame)
        return np.ones(image.shape[:2], bool)

    def reset(self) -> None:
        """Nothing to forget."""


# --------------------------------------------------------------------------- factory
def _registry() -> dict[str, Callable[..., Segmenter]]:
    from motionstereo.segment.belt_model import BeltModelSegmenter
    from motionstereo.segment.external import ExternalMaskSegmenter
    from motionstereo.segment.onnx import OnnxSegmenter
    from motionstereo.segment.threshold import ThresholdSegmenter

    return {
        "threshold": ThresholdSegmenter,
        "belt-model": BeltModelSegmenter,
        "masks": ExternalMaskSegmenter,
        "onnx": OnnxSegmenter,
        "none": NoSegmenter,
    }


SEGMENTER_NAMES = ("threshold", "belt-model", "masks", "onnx", "none")


def make_segmenter(name: str, **params: Any) -> Segmenter:
    """Build a segmenter by name.

    Args:
        name: ``"threshold"`` (:class:`ThresholdSegmenter`), ``"belt-model"``
            (:class:`BeltModelSegmenter`), ``"masks"`` (:class:`ExternalMaskSegmenter`, needs
            ``folder``), ``"onnx"`` (:class:`OnnxSegmenter`, needs ``model_path``) or
            ``"none"`` (everything foreground).
        **params: the chosen class's constructor arguments.

    Returns:
        The segmenter.

    Raises:
        InputError: unknown name, unknown or missing parameter, or a bad parameter value.
    """
    registry = _registry()
    if name not in registry:
        raise InputError(
            f"unknown segmenter {name!r}; choose one of {', '.join(SEGMENTER_NAMES)}",
            "segmenter",
        )
    cls = registry[name]
    sig = inspect.signature(cls)
    accepted = [p for p in sig.parameters]
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        raise InputError(
            f"unknown parameter(s) {', '.join(unknown)} for segmenter {name!r}; accepted: "
            f"{', '.join(accepted) or 'none'}",
            "segmenter",
        )
    missing = [
        p.name
        for p in sig.parameters.values()
        if p.default is inspect.Parameter.empty and p.name not in params
    ]
    if missing:
        raise InputError(f"segmenter {name!r} needs parameter(s) {', '.join(missing)}", "segmenter")
    return cls(**params)


# --------------------------------------------------------------------------- helpers
def check_frame(frame: np.ndarray, *, name: str = "frame") -> np.ndarray:
    """Validate an aligned frame and return it as ``(H, W, 3)`` uint8 (grey is replicated).

    Raises:
        InputError: not an array, wrong rank/channels, empty, or not uint8.
    """
    if not isinstance(frame, np.ndarray):
        raise InputError(f"expected a numpy array, got {type(frame).__name__}", name)
    if frame.dtype != np.uint8:
        raise InputError(f"expected uint8 pixels, got {frame.dtype}", name)
    if frame.ndim == 2:
        frame = np.repeat(frame[:, :, None], 3, axis=2)
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise InputError(f"expected an (H, W, 3) or (H, W) image, got shape {frame.shape}", name)
    if frame.shape[0] < 2 or frame.shape[1] < 2:
        raise InputError(f"image too small: {frame.shape}", name)
    return frame


def check_color_order(color_order: str) -> str:
    """Validate ``color_order`` (``"rgb"`` or ``"bgr"``)."""
    if color_order not in COLOR_ORDERS:
        raise InputError(f"color_order must be 'rgb' or 'bgr', got {color_order!r}", "segmenter")
    return color_order


def check_number(
    value: float,
    name: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    integer: bool = False,
) -> float:
    """Validate one numeric tuning parameter; raises :class:`InputError` naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise InputError(f"{name} must be a number, got {value!r}", "segmenter")
    if integer and int(value) != value:
        raise InputError(f"{name} must be an integer, got {value!r}", "segmenter")
    if not np.isfinite(value):
        raise InputError(f"{name} must be finite, got {value!r}", "segmenter")
    if minimum is not None and value < minimum:
        raise InputError(f"{name} must be >= {minimum}, got {value!r}", "segmenter")
    if maximum is not None and value > maximum:
        raise InputError(f"{name} must be <= {maximum}, got {value!r}", "segmenter")
    return value


def to_lab(frame: np.ndarray, color_order: str) -> np.ndarray:
    """CIE L*a*b* of a uint8 frame: ``(H, W, 3)`` float32, L in 0..100, a/b about -128..127."""
    code = cv2.COLOR_RGB2Lab if color_order == "rgb" else cv2.COLOR_BGR2Lab
    # one pass: the same float32 values as frame.astype(np.float32) * np.float32(1 / 255)
    return cv2.cvtColor(np.multiply(frame, np.float32(1.0 / 255.0), dtype=np.float32), code)


def disk(radius_px: int) -> np.ndarray:
    """Elliptical structuring element of the given radius (``2r+1`` square)."""
    r = int(radius_px)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def remove_small(mask: np.ndarray, min_area_px: int) -> np.ndarray:
    """Drop 8-connected components of ``mask`` with fewer than ``min_area_px`` pixels."""
    if min_area_px <= 1 or not mask.any():
        return mask
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area_px
    keep[0] = False
    return keep[labels]


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """Fill background regions of ``mask`` not connected to the image border."""
    if not mask.any():
        return mask
    h, w = mask.shape
    # flood the (padded) background from the border; what it cannot reach is a hole
    bg = np.zeros((h + 2, w + 2), np.uint8)
    bg[1:-1, 1:-1] = ~mask
    bg[0, :] = bg[-1, :] = 1
    bg[:, 0] = bg[:, -1] = 1
    ff = np.zeros((h + 4, w + 4), np.uint8)
    cv2.floodFill(bg, ff, (0, 0), 2, flags=4)
    return bg[1:-1, 1:-1] != 2


def finish_mask(
    mask: np.ndarray,
    *,
    close_px: int = 0,
    open_px: int = 0,
    holes: bool = True,
    min_area_px: int = 0,
    margin_px: int = 0,
) -> np.ndarray:
    """The shared clean-up: open, close, hole fill, small-component removal, dilation.

    Args:
        mask: ``(H, W)`` bool raw foreground.
        close_px: radius of the morphological closing (0 = none).
        open_px: radius of the opening that removes speckle (0 = none; it also trims thin
            object parts, so the lab presets leave it off and rely on ``min_area_px``).
        holes: fill holes.
        min_area_px: components smaller than this are dropped (before the dilation).
        margin_px: radius of the final conservative dilation.

    Returns:
        ``(H, W)`` bool mask.
    """
    # everything happens near the mask: the steps run on its bounding box, grown so far
    # that no step reaches the crop's edge where it is not the image's (the same result)
    mask = np.asarray(mask, bool)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return np.zeros(mask.shape, bool)
    cols = np.flatnonzero(mask.any(axis=0))
    pad = 2 * (int(open_px) + int(close_px)) + max(int(margin_px), 0) + 2
    y0, y1 = max(0, int(rows[0]) - pad), min(mask.shape[0], int(rows[-1]) + 1 + pad)
    x0, x1 = max(0, int(cols[0]) - pad), min(mask.shape[1], int(cols[-1]) + 1 + pad)
    if (y1 - y0) * (x1 - x0) < mask.size:
        out = np.zeros(mask.shape, bool)
        out[y0:y1, x0:x1] = _finish(mask[y0:y1, x0:x1], close_px=close_px, open_px=open_px,
                                    holes=holes, min_area_px=min_area_px,
                                    margin_px=margin_px)
        return out
    return _finish(mask, close_px=close_px, open_px=open_px, holes=holes,
                   min_area_px=min_area_px, margin_px=margin_px)


def _finish(mask: np.ndarray, *, close_px: int, open_px: int, holes: bool, min_area_px: int,
            margin_px: int) -> np.ndarray:
    """:func:`finish_mask` on the whole of ``mask``."""
    m = mask.astype(np.uint8)
    if open_px > 0:
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, disk(open_px))
    if close_px > 0:
        # pad so that closing does not erode objects cut by the image border
        p = int(close_px) + 1
        padded = cv2.copyMakeBorder(m, p, p, p, p, cv2.BORDER_REPLICATE)
        m = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, disk(close_px))[p:-p, p:-p]
    out = m.astype(bool)
    if holes:
        out = fill_holes(out)
    out = remove_small(out, int(min_area_px))
    if margin_px > 0 and out.any():
        out = cv2.dilate(out.astype(np.uint8), disk(margin_px)).astype(bool)
    return out


def label_cores(labels: np.ndarray, margin_px: int) -> np.ndarray:
    """Undo the conservative dilation of a segmenter on an instance image.

    Each label keeps the pixels whose whole disk of radius ``margin_px`` carries that label: the
    region eroded by the disk the segmenter dilated with. Eroding a dilation gives the closing
    of the segmenter's own mask, so an object's outline and extents are those the segmenter
    saw, without the safety margin of belt around it (whose heights are belt noise or matcher
    fattening, and which made objects measure two margins too long and too wide). The image
    border does not erode: an object cut by it still touches it.

    Args:
        labels: ``(H, W)`` int instance labels, 0 = belt.
        margin_px: the segmenter's ``margin_px`` (0 returns the labels unchanged).

    Returns:
        ``(H, W)`` int64 labels of the cores, 0 elsewhere.

    Raises:
        InputError: labels not 2-D, negative, above 2**24, or a negative margin.
    """
    lab = np.asarray(labels)
    if lab.ndim != 2 or not np.issubdtype(lab.dtype, np.integer):
        raise InputError(f"labels must be a 2-D integer image, got {lab.dtype} {lab.shape}")
    margin = int(margin_px)
    if margin < 0:
        raise InputError(f"margin_px must be >= 0, got {margin_px}")
    out = lab.astype(np.int64)
    if margin == 0 or not out.any():
        return out
    top = int(out.max())
    if out.min() < 0 or top >= 2**24:
        raise InputError("labels must lie in [0, 2**24) (exact in float32)")
    # only the labelled pixels' disks matter: the box around them, grown by the margin, is
    # tested (a disk never reaches past it but where the frame's border does, which does
    # not erode either way), in the narrowest type the labels fit (erosion and dilation are
    # minima and maxima: the same in any type)
    y0, y1, x0, x1 = _grown_box(out != 0, margin)
    box = out[y0:y1, x0:x1]
    f = box.astype(np.uint8 if top < 256 else np.uint16 if top < 65536 else np.float32)
    k = disk(margin)
    same = (cv2.erode(f, k) == f) & (cv2.dilate(f, k) == f)
    cores = np.zeros_like(out)
    cores[y0:y1, x0:x1] = np.where(same, box, 0)
    return cores


def mask_cores(mask: np.ndarray, margin_px: int) -> np.ndarray:
    """:func:`label_cores` of a single object mask: the pixels whose whole disk of radius
    ``margin_px`` lies in ``mask`` (the image border does not erode).

    The same pixels as ``label_cores(mask.astype(np.int32), margin_px) > 0``, eroded on the
    mask's bounding box (grown by the margin) only.

    Args:
        mask: ``(H, W)`` bool (or 0/non-zero) mask.
        margin_px: the segmenter's ``margin_px`` (0 returns the mask).

    Returns:
        ``(H, W)`` bool.

    Raises:
        InputError: mask not 2-D, or a negative margin.
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise InputError(f"mask must be 2-D, got shape {m.shape}")
    margin = int(margin_px)
    if margin < 0:
        raise InputError(f"margin_px must be >= 0, got {margin_px}")
    m = m.astype(bool, copy=False)
    if margin == 0 or not m.any():
        return m.copy()
    y0, y1, x0, x1 = _grown_box(m, margin)
    cores = np.zeros(m.shape, bool)
    cores[y0:y1, x0:x1] = cv2.erode(m[y0:y1, x0:x1].view(np.uint8), disk(margin)) != 0
    return cores


def _grown_box(mask: np.ndarray, grow_px: int) -> tuple[int, int, int, int]:
    """``(y0, y1, x0, x1)``: the bounding box of a non-empty ``mask`` grown by ``grow_px``
    on every side (within the image)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (max(0, int(rows[0]) - grow_px), min(h, int(rows[-1]) + 1 + grow_px),
            max(0, int(cols[0]) - grow_px), min(w, int(cols[-1]) + 1 + grow_px))


def segmentation_margin_px(segmenter: Any) -> int:
    """The safety margin a segmenter dilates its masks by (0 for none or one without it)."""
    margin = getattr(segmenter, "margin_px", 0) if segmenter is not None else 0
    return int(margin or 0)


def shift_along_u(image: np.ndarray, shift_px: float, *, interpolation: int) -> np.ndarray:
    """Translate an image by ``shift_px`` along +u (``out[v, u] = image[v, u - shift]``).

    Pixels with no source are 0 (or NaN for float images with linear/cubic interpolation:
    use :func:`shift_valid` for the valid region).
    """
    h, w = image.shape[:2]
    M = np.array([[1.0, 0.0, float(shift_px)], [0.0, 1.0, 0.0]], np.float64)
    return cv2.warpAffine(
        image, M, (w, h), flags=interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )


def shift_valid(width: int, shift_px: float) -> np.ndarray:
    """``(W,)`` bool: columns of a shifted image whose whole interpolation support exists."""
    u = np.arange(width, dtype=np.float64) - float(shift_px)
    return (u >= 1.0) & (u <= width - 2.0)
