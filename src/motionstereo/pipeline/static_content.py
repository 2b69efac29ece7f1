"""Static content over the belt: what does not move although the belt under it does.

CCTV footage burns a clock and a camera name into every frame; a guard rail, a chute's edge
or dirt on the lens can stand between the camera and the belt. Such content has texture but
stays put in the image while the belt moves, so a motion-stereo pair matches it at a
disparity of zero: far below the belt's travel, where the search does not reach, and the
match there is noise that reads as objects of any height (phantom objects along a clock's
line of text). Its pixels are found per pair (both frames hold the same textured
neighbourhood at the same place) and left unmeasured; an object seen across a thin band of
them is bridged (its disparity interpolated across the band, marked filled) so that it is
neither split nor cut short, and an object that reaches a broad static region is not seen
whole there.

Only arrays: the pipeline (:mod:`motionstereo.pipeline.monocular`) decides where the belt is.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np

from motionstereo.errors import InputError

#: window of the test, px (square; a 3 px window finds scattered pixels of a moving random
#: texture, a 7 px one misses thin text over a textured object)
STATIC_WINDOW_PX = 5
#: a neighbourhood counts as unchanged when its two frames correlate at least this much
#: (zero-mean normalised cross-correlation: immune to flicker and automatic exposure)
MIN_STATIC_ZNCC = 0.9
#: ... unless the neighbourhood looks the same shifted by the belt's travel along the row
#: (correlation with itself at least this): it would match whether or not it moved
MAX_SELF_ZNCC = 0.5
#: ... and holds texture: a plain neighbourhood (a plain belt, an object's smooth face) is the
#: same in both frames whether or not it moved (grey levels, std over the window, both frames)
MIN_STATIC_TEXTURE_DN = 5.0
#: static pixels this close along a row are one region (the changing digits of a clock
#: between its fixed characters), px
STATIC_JOIN_PX = 24
#: static regions smaller than this (px, as found) are chance agreements of a smooth moving
#: texture, not content (at 1280x720 such specks on lab's belt and pyramid reach 20 px)
MIN_STATIC_REGION_PX = 48
#: a gap along a row between static pixels, up to this long (px), is static too where none
#: of it changed between the frames: the plain inside of a smooth bar whose edges are found
#: (too faint for the texture test; its edges are not)
STATIC_FILL_PX = 128
#: "did not change": the mean absolute difference of the two frames over the window, each
#: less its window mean (flicker and automatic exposure shift the mean), grey levels
MAX_UNCHANGED_DN = 3.0


def static_textured(left: np.ndarray, right: np.ndarray, travel_px: float, *,
                    region: np.ndarray | None = None,
                    window_px: int = STATIC_WINDOW_PX,
                    min_zncc: float = MIN_STATIC_ZNCC,
                    max_self_zncc: float = MAX_SELF_ZNCC,
                    min_texture_dn: float = MIN_STATIC_TEXTURE_DN,
                    join_px: int = STATIC_JOIN_PX,
                    min_region_px: int = MIN_STATIC_REGION_PX,
                    fill_px: int = STATIC_FILL_PX) -> np.ndarray:
    """Pixels whose textured neighbourhood is the same in two frames of a moving belt.

    The test, on grey levels over a ``window_px`` square: the two frames' zero-mean
    normalised cross-correlation at zero shift is at least ``min_zncc``, both frames vary
    (std) by at least ``min_texture_dn``, and the later frame's neighbourhood does not look
    the same shifted by the belt's travel along the row (its correlation with itself
    ``travel_px`` to either side stays below ``max_self_zncc``: a pattern that does, such as
    an edge or a groove along the travel, matches whether or not it moved). Of the pixels
    found, regions under ``min_region_px`` are dropped (chance), the rest joined along rows
    across gaps of up to ``join_px``, and across gaps of up to ``fill_px`` where the frames
    did not change (mean absolute difference over the window, less the window means, under
    :data:`MAX_UNCHANGED_DN`: the plain inside of a smooth bar whose edges were found), and
    grown by the window's half-width (the test's support); regions that reach the band
    along the region's and the frame's edges that no window fits in go on to those edges.

    Args:
        left, right: ``(H, W)`` grey or ``(H, W, 3)`` BGR uint8 frames of the same view
            (the aligned later and earlier frame of a pair: not shifted).
        travel_px: the belt's travel between them, px along the rows.
        region: ``(H, W)`` bool, where to look (the belt; default: everywhere); a window
            must lie inside it and the frame, a window's width from their edges.
        window_px: side of the test's window (odd, >= 3).
        min_zncc: the correlation above which a neighbourhood counts as unchanged.
        max_self_zncc: the correlation of the neighbourhood with itself shifted by the
            travel at which it is too self-similar to tell.
        min_texture_dn: the std (grey levels) both frames need over the window.
        join_px: gap along a row closed between static regions (0: none).
        min_region_px: the smallest region kept.
        fill_px: gap along a row, then along a column, closed between static regions
            where nothing changed (0: none).

    Returns:
        ``(H, W)`` bool.

    Raises:
        InputError: frames or region of different shapes, or a bad window.
    """
    if left.shape != right.shape or left.ndim not in (2, 3):
        raise InputError(f"static_textured: frames of shapes {left.shape} and {right.shape}; "
                         "expected two images of the same shape")
    if region is not None and region.shape != left.shape[:2]:
        raise InputError(f"static_textured: region of shape {region.shape}, frames "
                         f"{left.shape[:2]}")
    if window_px < 3 or window_px % 2 == 0:
        raise InputError(f"static_textured: window_px must be odd and >= 3, got {window_px}")
    a, b = ((im if im.ndim == 2 else cv2.cvtColor(im, cv2.COLOR_BGR2GRAY)).astype(np.float32)
            for im in (left, right))
    k = (window_px, window_px)
    # a window must lie inside the region and the frame, a window's width from their edges
    # (an aligned frame's edge is the same in every frame: interpolated, or the view's end)
    inside = np.ones(a.shape, np.uint8) if region is None else region.astype(np.uint8)
    tested = cv2.erode(inside, np.ones((2 * window_px + 1,) * 2, np.uint8),
                       borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    mean_a, mean_b = cv2.blur(a, k), cv2.blur(b, k)
    found, var_a = _textured_alike(
        mean_a, cv2.blur(a * a, k), mean_b, cv2.blur(b * b, k), cv2.blur(a * b, k), tested,
        np.float32(min_texture_dn) ** 2, np.float32(min_zncc))
    # chance agreements of a smooth moving texture are specks of a few pixels
    found = _without_specks(found, min_region_px)
    shift = round(abs(travel_px))
    if found.any() and 0 < shift < a.shape[1]:
        # the rows holding what was found, and a window's reach around them
        rows = np.flatnonzero(found.any(axis=1))
        band = slice(max(0, rows[0] - window_px), rows[-1] + window_px + 1)
        found[band] &= ~_self_similar(a[band], mean_a[band], var_a[band], shift, k,
                                      max_self_zncc)
        found = _without_specks(found, min_region_px)
    if not found.any():
        return found
    mask = found.astype(np.uint8)
    if join_px > 0 and mask.any():
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((1, join_px + 1), np.uint8))
    if fill_px > join_px:
        mask |= _unchanged_gaps(mask.astype(bool), a, b, mean_a, mean_b, k, fill_px)
    out = cv2.dilate(mask, np.ones(k, np.uint8)).astype(bool)
    out |= _to_the_edge(out, inside.astype(bool) & ~tested, window_px)
    return out if region is None else out & region


def _to_the_edge(found: np.ndarray, untested: np.ndarray, window_px: int) -> np.ndarray:
    """The ``untested`` pixels (the band along the region's and the frame's edges that no
    window fits in) straight across that band from ``found`` pixels: content that reaches
    the edge of where it could be tested goes on to the edge (a bar across the belt covers
    the belt's rims too; left out, their match of it is noise beside the bar)."""
    reach = 2 * window_px + 1
    grown = cv2.dilate(found.astype(np.uint8), np.ones((reach, 1), np.uint8))
    grown |= cv2.dilate(found.astype(np.uint8), np.ones((1, reach), np.uint8))
    return grown.astype(bool) & untested


def _unchanged_gaps(found: np.ndarray, a: np.ndarray, b: np.ndarray, mean_a: np.ndarray,
                    mean_b: np.ndarray, k: tuple[int, int], max_gap_px: int) -> np.ndarray:
    """The gaps along rows, then along columns, between ``found`` pixels, up to
    ``max_gap_px`` long, where the two grey frames ``a`` and ``b`` (window means ``mean_a``,
    ``mean_b`` over ``k``) did not change (see :data:`MAX_UNCHANGED_DN`); uint8 0/1."""
    changed = cv2.blur(np.abs((a - mean_a) - (b - mean_b)), k) >= MAX_UNCHANGED_DN
    out = found.astype(np.uint8)
    # along the rows, then the columns (rows where only one of a bar's edges was found)
    for line in ((1, max_gap_px + 1), (max_gap_px + 1, 1)):
        gaps = cv2.morphologyEx(out, cv2.MORPH_CLOSE, np.ones(line, np.uint8)).astype(bool)
        gaps &= out == 0
        if not gaps.any():
            continue
        if line[0] == 1:
            _fill_unchanged_runs(gaps, changed, out)
        else:
            _fill_unchanged_runs(gaps.T, changed.T, out.T)
    out[found] = 0
    return out


@numba.njit(cache=True, nogil=True)
def _fill_unchanged_runs(gaps, changed, out):  # pragma: no cover
    h, w = gaps.shape
    for y in range(h):
        x = 0
        while x < w:
            if not gaps[y, x]:
                x += 1
                continue
            x0 = x
            clean = True
            while x < w and gaps[y, x]:
                clean = clean and not changed[y, x]
                x += 1
            if clean:
                out[y, x0:x] = 1


def _without_specks(mask: np.ndarray, min_region_px: int) -> np.ndarray:
    """``mask`` without its 8-connected regions under ``min_region_px``
    (:func:`without_small_regions`)."""
    return without_small_regions(mask, min_region_px)


#: :func:`without_small_regions` labels the mask in segments of rows split where at least
#: this many rows hold no pixel of it (fewer, smaller labellings: no region crosses a row
#: without pixels)
_SPLIT_ROWS = 16


def without_small_regions(mask: np.ndarray, min_px: int) -> np.ndarray:
    """``mask`` less its 8-connected regions of fewer than ``min_px`` pixels.

    The same pixels as labelling the whole mask (``cv2.connectedComponentsWithStats``) and
    keeping the regions whose area reaches ``min_px``: no 8-connected region crosses a row
    that holds none of the mask's pixels, so the mask is labelled in segments of rows split
    at runs of at least :data:`_SPLIT_ROWS` such rows, each on the columns its pixels span;
    the labelling is Wu's (SAUF, no statistics) and the areas are counted over the mask's
    pixels only (3-4x faster than the statistics on the scattered specks of a whole frame).

    Args:
        mask: ``(H, W)`` bool.
        min_px: the smallest region kept, px.

    Returns:
        ``(H, W)`` bool (``mask`` itself where it is empty).
    """
    if mask.ndim != 2:
        raise InputError(f"without_small_regions: a 2-D mask needed, got {mask.shape}")
    mask = np.asarray(mask, bool)
    rows = np.flatnonzero(mask.any(axis=1))
    if not rows.size:
        return mask
    out = np.zeros(mask.shape, bool)
    cuts = np.flatnonzero(np.diff(rows) > _SPLIT_ROWS) + 1
    for first, last in zip(np.r_[0, cuts], np.r_[cuts, rows.size] - 1, strict=True):
        y0, y1 = int(rows[first]), int(rows[last]) + 1
        cols = np.flatnonzero(mask[y0:y1].any(axis=0))
        box = (slice(y0, y1), slice(int(cols[0]), int(cols[-1]) + 1))
        part = mask[box]
        n, labels = cv2.connectedComponentsWithAlgorithm(part.astype(np.uint8), 8, cv2.CV_32S,
                                                         cv2.CCL_WU)
        on = labels[part]
        keep = np.bincount(on, minlength=n) >= min_px
        keep[0] = False
        out[box][part] = keep[on]
    return out


@numba.njit(cache=True, nogil=True)
def _textured_alike(mean_a, sq_a, mean_b, sq_b, ab, tested, floor, min_zncc
                    ):  # pragma: no cover - numba
    """The first test of :func:`static_textured` from the window means of two grey frames
    (``cv2.blur`` of a, a*a, b, b*b, a*b): where both windows' variances
    ``max(mean(a*a) - mean(a)^2, 0)`` reach ``floor`` and the frames' covariance reaches
    ``min_zncc`` times the square root of their product (inside ``tested``), and ``a``'s
    variances: ``(found, var_a)``; in float32, numpy's operations one by one."""
    h, w = mean_a.shape
    found = np.zeros((h, w), np.bool_)
    var_a = np.empty((h, w), np.float32)
    zero = np.float32(0.0)
    for y in range(h):
        for x in range(w):
            ma = mean_a[y, x]
            mb = mean_b[y, x]
            va = max(np.float32(sq_a[y, x] - np.float32(ma * ma)), zero)
            vb = max(np.float32(sq_b[y, x] - np.float32(mb * mb)), zero)
            var_a[y, x] = va
            if tested[y, x] and va >= floor and vb >= floor:
                cov = np.float32(ab[y, x] - np.float32(ma * mb))
                found[y, x] = cov >= np.float32(min_zncc * np.sqrt(np.float32(va * vb)))
    return found, var_a


def _self_similar(image: np.ndarray, mean: np.ndarray, var: np.ndarray, shift: int,
                  k: tuple[int, int], max_zncc: float) -> np.ndarray:
    """Pixels whose neighbourhood correlates by ``max_zncc`` or more with the one ``shift``
    px to its left or to its right along the row; pixels with neither in the image count
    as self-similar (nothing tells)."""
    best = np.full(image.shape, np.nan, np.float32)
    later, earlier = np.s_[:, shift:], np.s_[:, :-shift]
    cov = cv2.blur(image[later] * image[earlier], k) - mean[later] * mean[earlier]
    zncc = cov / np.sqrt(np.maximum(var[later] * var[earlier], 1e-6))
    best[later] = np.fmax(best[later], zncc)
    best[earlier] = np.fmax(best[earlier], zncc)
    return ~(best < max_zncc)


def bridge_static_gaps(disparity_px: np.ndarray, static: np.ndarray,
                       foreground: np.ndarray, *, max_gap_px: int) -> np.ndarray:
    """Interpolate (in place) an object's disparity across thin bands of static pixels.

    A run of ``static`` pixels along a column (or, where shorter, along a row) of at most
    ``max_gap_px`` whose both ends are ``foreground`` pixels with a finite disparity takes
    the linear interpolation between those ends.

    Args:
        disparity_px: ``(H, W)`` float64, NaN where not measured; written in place.
        static: ``(H, W)`` bool, the static pixels (their disparity is ignored).
        foreground: ``(H, W)`` bool, the objects' pixels.
        max_gap_px: the longest run bridged.

    Returns:
        ``(H, W)`` bool, the pixels bridged (they belong to the object).

    Raises:
        InputError: maps of different shapes.
    """
    if not (disparity_px.shape == static.shape == foreground.shape) or disparity_px.ndim != 2:
        raise InputError("bridge_static_gaps: disparity, static and foreground maps differ "
                         f"in shape: {disparity_px.shape}, {static.shape}, {foreground.shape}")
    bridged = np.zeros(static.shape, bool)
    if not static.any() or not foreground.any() or max_gap_px < 1:
        return bridged
    ends = foreground & ~static & np.isfinite(disparity_px)
    gap_v = np.full(static.shape, np.iinfo(np.int32).max, np.int32)
    gap_h = np.full(static.shape, np.iinfo(np.int32).max, np.int32)
    value_v = np.full(static.shape, np.nan)
    value_h = np.full(static.shape, np.nan)
    _bridge_columns(disparity_px, static, ends, max_gap_px, gap_v, value_v)
    _bridge_columns(disparity_px.T, static.T, ends.T, max_gap_px, gap_h.T, value_h.T)
    use_h = gap_h < gap_v
    value = np.where(use_h, value_h, value_v)
    bridged = static & np.isfinite(value)
    disparity_px[bridged] = value[bridged]
    return bridged


@numba.njit(cache=True, nogil=True)
def _bridge_columns(disparity, static, ends, max_gap, gap_out, value_out):  # pragma: no cover
    h, w = static.shape
    for x in range(w):
        y = 0
        while y < h:
            if not static[y, x]:
                y += 1
                continue
            y0 = y
            while y < h and static[y, x]:
                y += 1
            n = y - y0
            if n > max_gap or y0 == 0 or y >= h or not ends[y0 - 1, x] or not ends[y, x]:
                continue
            a, b = disparity[y0 - 1, x], disparity[y, x]
            for i in range(n):
                t = (i + 1) / (n + 1)
                gap_out[y0 + i, x] = n
                value_out[y0 + i, x] = a + (b - a) * t
