"""Objects' outlines placed at their colour edges (the edge's half contrast), and how far
those edges are spread (the frames' blur: :func:`edge_blur_px`).

A segmenter that tests each pixel against the belt's spread (the threshold segmenter's
4-sigma test of a plain belt) takes an object's edge from its first rise: the edge's grey
rises over 3-4 aligned px (the grid samples an SD frame about twice), so the outline lies
1-3 px out on the belt. Those pixels carry the object's heights: beside a tall top a plain
belt matches itself at the top's disparity as well as at its own (and the belt the top hid
in the earlier frame cannot be matched at all), so their points stand at the top's level
past its end and lengthen it (``oblique-sd``'s box: 207.4 mm long for 200, 5.2 mm of it such
belt; docs/results.md, 2026-12-21, session 19). Where an edge's two sides differ clearly, the
edge lies where the colour is half way between them: an outline pixel nearer in colour to
the belt just outside than to the object just inside is belt.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import ndimage

from motionstereo.errors import InputError
from motionstereo.segment.base import label_cores

#: at most this many px are taken off an outline (the edge's blur: 1-3 px past the truth)
COLOUR_EDGE_MAX_PX = 2
#: the belt's and the object's mean colours are taken within this radius of an outline pixel,
#: the belt's 2 px or more outside the outline, the object's 3 px or more inside it
COLOUR_EDGE_RING_PX = 3
#: ... and the edge is clear where those means lie this far apart (Euclidean, 8-bit levels)
#: and further than the two sides' spreads together (their texture: ``oblique-sd``'s box
#: 22 levels, its plain belt 7, the means 68 apart); a grey object on a grey belt, or a
#: textured object as varied as its difference from the belt, keeps its outline
COLOUR_EDGE_MIN_LEVELS = 20.0
COLOUR_EDGE_SPREADS = 1.0
#: fewest pixels of each side within the radius for the means to count
COLOUR_EDGE_MIN_PIXELS = 3
#: given the heights, only outline pixels that read their object's top level are tested:
#: within this share below its height at this quantile. Beside a top the belt reads the
#: top's level (the match's fattening); a body's rim, lower than its top, stays whatever its
#: colour (a fish's side shaded or lit unlike its back: tested there too, a
#: `sea-fish-round` fish read 25.9 % low in volume, and a `sea` fish 6.3 mm short once more)
COLOUR_EDGE_TOP_SHARE = 0.08
COLOUR_EDGE_TOP_QUANTILE = 0.98
#: an edge whose blur is read lies between sides this far apart in grey (8-bit levels) and
#: further than their spreads together (a textured side's own gradients would pass for a
#: sharp edge): their means within this radius of the outline pixel, the belt's
#: :data:`EDGE_BLUR_SIDE_PX` or more outside, the object's as far inside (beyond a blurred
#: edge's ramp)
EDGE_BLUR_MIN_LEVELS = 20.0
EDGE_BLUR_SPREADS = 1.0
EDGE_BLUR_RING_PX = 8
EDGE_BLUR_SIDE_PX = 4
#: the edge's steepest grey is looked for within this square around an outline pixel, px
#: (a blurred edge's outline may lie a few pixels off its middle)
EDGE_BLUR_WINDOW_PX = 7
#: fewest such edge pixels for a blur to be read
EDGE_BLUR_MIN_PIXELS = 20


def object_outlines(labels: np.ndarray, margin_px: int, colour: np.ndarray,
                    height_mm: np.ndarray | None) -> np.ndarray:
    """The objects as they are measured: a segmenter's instance labels less its safety margin
    (:func:`~motionstereo.segment.base.label_cores`), at their colour edges
    (:func:`cores_at_colour_edges`).

    The one place both a pair's measurements (:mod:`motionstereo.pipeline.writer`) and its
    per-object models (:mod:`motionstereo.reconstruct.model_files`, from the written
    products) take their outlines, so the two agree to the pixel: give it the pair's heights
    as written (every matched pixel, filled ones too).

    Args:
        labels: ``(H, W)`` int instance labels with the margin (0 = belt).
        margin_px: the segmenter's margin, px.
        colour: ``(H, W, C)`` or ``(H, W)`` image the labels were drawn on (8-bit levels).
        height_mm: ``(H, W)`` heights (NaN: none), or None.

    Returns:
        ``(H, W)`` labels, a subset of ``labels``.
    """
    return cores_at_colour_edges(label_cores(labels, margin_px), colour, height_mm)


def cores_at_colour_edges(cores: np.ndarray, colour: np.ndarray,
                          height_mm: np.ndarray | None = None) -> np.ndarray:
    """Instance labels with their outlines moved in to their colour edges.

    Up to :data:`COLOUR_EDGE_MAX_PX` times, every labelled pixel on the labels' outline
    (8-connected to an unlabelled one) that reads its object's top level (given
    ``height_mm``: within :data:`COLOUR_EDGE_TOP_SHARE` of its object's
    :data:`COLOUR_EDGE_TOP_QUANTILE` height) is unlabelled where its colour is nearer the mean of
    the unlabelled pixels around it (2-:data:`COLOUR_EDGE_RING_PX` px outside) than the mean
    of the labelled ones 3 px or more inside, and those two means differ clearly
    (:data:`COLOUR_EDGE_MIN_LEVELS`, :data:`COLOUR_EDGE_SPREADS`). Only the outline moves:
    heights are not touched, an object never grows, and a pixel with too few of either side
    near it (a thin part, the image's border) stays.

    Args:
        cores: ``(H, W)`` int instance labels (0 = belt), a segmenter's mask less its margin
            (:func:`~motionstereo.segment.base.label_cores`).
        colour: ``(H, W, C)`` or ``(H, W)`` image the labels were drawn on (8-bit levels).
        height_mm: ``(H, W)`` heights (NaN: none), or None: every outline pixel is tested.

    Returns:
        ``(H, W)`` labels of the same type, a subset of ``cores``.

    Raises:
        InputError: shapes that disagree, or labels that are not integers.
    """
    lab = np.asarray(cores)
    img = np.asarray(colour)
    if img.ndim == 2:
        img = img[..., None]
    if lab.ndim != 2 or not np.issubdtype(lab.dtype, np.integer):
        raise InputError(f"cores must be a 2-D integer image, got {lab.dtype} {lab.shape}")
    if img.ndim != 3 or img.shape[:2] != lab.shape:
        raise InputError(f"colour {np.shape(colour)} does not match the labels {lab.shape}")
    if height_mm is not None and np.shape(height_mm) != lab.shape:
        raise InputError(f"height_mm {np.shape(height_mm)} does not match the labels "
                         f"{lab.shape}")
    out = lab.copy()
    grow = COLOUR_EDGE_RING_PX + COLOUR_EDGE_MAX_PX + 2
    for index, found in enumerate(ndimage.find_objects(np.maximum(lab, 0))):
        if found is None:
            continue
        # each object's box, grown; every label in it is object (none is belt), but only
        # this object's pixels are taken here
        box = tuple(slice(max(s.start - grow, 0), s.stop + grow) for s in found)
        sub, pixels = out[box], img[box].astype(np.float64)
        squares = pixels * pixels
        tested = _at_top_level(sub == index + 1, None if height_mm is None
                               else np.asarray(height_mm)[box])
        for _ in range(COLOUR_EDGE_MAX_PX):
            belt = _colour_edge_belt(sub != 0, pixels, squares) & (sub == index + 1) & tested
            if not belt.any():
                break
            sub[belt] = 0
    return out


def _at_top_level(own: np.ndarray, height_mm: np.ndarray | None) -> np.ndarray:
    """Of an object's pixels (``own``), those reading its top level: within
    :data:`COLOUR_EDGE_TOP_SHARE` below its :data:`COLOUR_EDGE_TOP_QUANTILE` height
    (``height_mm``; None: all of them)."""
    if height_mm is None:
        return own
    h = np.asarray(height_mm, np.float64)
    finite = own & np.isfinite(h)
    if not finite.any():
        return np.zeros_like(own)
    top = float(np.quantile(h[finite], COLOUR_EDGE_TOP_QUANTILE))
    return finite & (h >= (1.0 - COLOUR_EDGE_TOP_SHARE) * top) & (top > 0)


def _colour_edge_belt(objects: np.ndarray, pixels: np.ndarray, squares: np.ndarray
                      ) -> np.ndarray:
    """The outline pixels of ``objects`` (``(h, w)`` bool) that are belt by their colour
    (``pixels``, ``(h, w, C)`` float64, and their ``squares``): one step of
    :func:`cores_at_colour_edges`."""
    obj = objects.astype(np.uint8)
    outline = _outline(obj)
    result = np.zeros_like(outline)
    rows, cols = np.nonzero(outline)
    if not len(rows):
        return result
    belt = cv2.dilate(obj, np.ones((3, 3), np.uint8)) == 0
    inner = cv2.erode(obj, np.ones((5, 5), np.uint8), borderType=cv2.BORDER_REPLICATE) > 0
    belt_side, inner_side = (_side_stats(pixels, squares, side, rows, cols,
                                         COLOUR_EDGE_RING_PX) for side in (belt, inner))
    _, clear = _clear_edges(belt_side, inner_side, COLOUR_EDGE_MIN_LEVELS,
                            COLOUR_EDGE_SPREADS)
    own = pixels[rows, cols]
    nearer_belt = (np.linalg.norm(own - belt_side[1], axis=1)
                   < np.linalg.norm(own - inner_side[1], axis=1))
    result[rows, cols] = clear & nearer_belt
    return result


def _outline(obj: np.ndarray) -> np.ndarray:
    """``(h, w)`` bool: the pixels of ``obj`` (uint8 0/1) 8-connected to one outside it."""
    return (obj > 0) & (cv2.erode(obj, np.ones((3, 3), np.uint8),
                                  borderType=cv2.BORDER_REPLICATE) == 0)


def _side_stats(pixels: np.ndarray, squares: np.ndarray, side: np.ndarray, rows: np.ndarray,
                cols: np.ndarray, radius_px: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One side of an edge around each outline pixel ``(rows, cols)``: how many of the
    ``side`` pixels (``(h, w)`` bool) lie within ``radius_px``, their mean of ``pixels``
    (``(h, w, C)`` float64, ``squares`` their squares) and its spread (the channels'
    standard deviations summed): ``(n,)``, ``(n, C)``, ``(n,)``."""
    weight = side.astype(np.float64)[..., None]
    n = np.maximum(_window_sums(weight, rows, cols, radius_px)[:, 0], 1.0)[:, None]
    mean = _window_sums(pixels * weight, rows, cols, radius_px) / n
    square_mean = _window_sums(squares * weight, rows, cols, radius_px) / n
    spread = np.sqrt(np.maximum(square_mean - mean * mean, 0.0).sum(axis=1))
    return n[:, 0], mean, spread


def _clear_edges(belt_side: tuple[np.ndarray, ...], inner_side: tuple[np.ndarray, ...],
                 min_levels: float, spreads: float) -> tuple[np.ndarray, np.ndarray]:
    """How far the two sides' means lie apart (:func:`_side_stats`), and where that is a
    clear edge: enough pixels of each side, at least ``min_levels`` apart and further than
    ``spreads`` times their spreads together."""
    (n_belt, belt_mean, belt_spread), (n_inner, inner_mean, inner_spread) = belt_side, inner_side
    apart = np.linalg.norm(belt_mean - inner_mean, axis=1)
    clear = ((n_belt >= COLOUR_EDGE_MIN_PIXELS) & (n_inner >= COLOUR_EDGE_MIN_PIXELS)
             & (apart >= np.maximum(min_levels, spreads * (belt_spread + inner_spread))))
    return apart, clear


def _window_sums(values: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                 r: int = COLOUR_EDGE_RING_PX) -> np.ndarray:
    """``(n, C)`` sums of ``values`` (``(h, w, C)``) over the square of radius ``r`` around
    each pixel ``(rows, cols)``, cut by the image's edge (an integral image, read at those
    pixels only)."""
    h, w, c = values.shape
    table = cv2.integral(values).reshape(h + 1, w + 1, c)
    y0, y1 = np.clip(rows - r, 0, h), np.clip(rows + r + 1, 0, h)
    x0, x1 = np.clip(cols - r, 0, w), np.clip(cols + r + 1, 0, w)
    return table[y1, x1] - table[y0, x1] - table[y1, x0] + table[y0, x0]


def edge_blur_px(cores: np.ndarray, colour: np.ndarray) -> tuple[float | None, int]:
    """How far the objects' edges are spread in the image: the sigma of a Gaussian blur
    that gives each clear edge its steepest slope, the median over the edge pixels.

    A step of contrast ``C`` blurred by a Gaussian of sigma ``s`` rises at most ``C / (s
    sqrt(2 pi))`` a pixel. At every outline pixel of ``cores`` whose two sides differ
    clearly in grey (:data:`EDGE_BLUR_MIN_LEVELS` and :data:`EDGE_BLUR_SPREADS` times their
    spreads: the means within :data:`EDGE_BLUR_RING_PX` of the belt
    :data:`EDGE_BLUR_SIDE_PX` or more outside and of the object as far inside), ``C`` is
    their difference and the slope the largest grey gradient (Sobel) within
    :data:`EDGE_BLUR_WINDOW_PX`. The central
    difference reaches about 0.6 px itself (a blurred edge reads its blur and that in
    quadrature), a texture's own gradients beside the edge read lower: sharp renders read
    0.5-0.95 px (motion blur, the video's compression and the aligned grid's resampling
    included), `sea` through a lens defocused by 1.5 px 1.60.

    Args:
        cores: ``(H, W)`` int instance labels (0 = belt), the objects as measured
            (:func:`object_outlines`).
        colour: ``(H, W, 3)`` BGR or ``(H, W)`` grey image they were drawn on.

    Returns:
        ``(sigma px or None, edge pixels used)``: None with fewer than
        :data:`EDGE_BLUR_MIN_PIXELS` clear edge pixels (grey objects on a grey belt, a
        textured belt, no object).

    Raises:
        InputError: shapes that disagree.
    """
    lab = np.asarray(cores)
    img = np.asarray(colour)
    if img.shape[:2] != lab.shape or img.ndim not in (2, 3):
        raise InputError(f"colour {img.shape} does not match the labels {lab.shape}")
    ys, xs = np.nonzero((lab > 0).any(axis=1))[0], np.nonzero((lab > 0).any(axis=0))[0]
    if not len(ys):
        return None, 0
    pad = EDGE_BLUR_RING_PX + EDGE_BLUR_SIDE_PX + 2  # the objects' box, and around it
    box = (slice(max(ys[0] - pad, 0), ys[-1] + pad + 1),
           slice(max(xs[0] - pad, 0), xs[-1] + pad + 1))
    lab, img = lab[box], img[box]
    grey = (cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img).astype(np.float32)
    obj = (lab > 0).astype(np.uint8)
    rows, cols = np.nonzero(_outline(obj))
    if len(rows) < EDGE_BLUR_MIN_PIXELS:
        return None, 0
    g = grey.astype(np.float64)[..., None]
    square_px = np.ones((2 * EDGE_BLUR_SIDE_PX + 1,) * 2, np.uint8)
    sides = (cv2.dilate(obj, square_px) == 0,
             cv2.erode(obj, square_px, borderType=cv2.BORDER_REPLICATE) > 0)
    belt_side, inner_side = (_side_stats(g, g * g, side, rows, cols, EDGE_BLUR_RING_PX)
                             for side in sides)
    contrast, clear = _clear_edges(belt_side, inner_side, EDGE_BLUR_MIN_LEVELS,
                                   EDGE_BLUR_SPREADS)
    used = int(clear.sum())
    if used < EDGE_BLUR_MIN_PIXELS:
        return None, used
    slope = np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3),
                     cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)) / 8.0  # levels a pixel
    steepest = cv2.dilate(slope, np.ones((EDGE_BLUR_WINDOW_PX,) * 2, np.uint8))[rows, cols]
    sigma = contrast[clear] / (math.sqrt(2.0 * math.pi) * np.maximum(steepest[clear], 1e-3))
    return float(np.median(sigma)), used
