"""Foreground from geometry: what stands above the belt is an object, whatever its colour.

In motion stereo the parallax itself is the most reliable foreground cue: a point above the
belt has a disparity above the belt's travel. Where the belt has texture, a pair is matched
without painting and its foreground is taken from the heights (:func:`geometric_foreground`);
a colour, ONNX or mask segmenter then only refines the outlines
(:func:`refine_with_segmenter`), it can never flatten an object. Where the belt is plain
there is nothing to match on the belt, painting stays, and only pixels that are belt by
colour *and* whose appearance moves like the belt are painted (:func:`moves_like_belt`).

All functions take arrays on the aligned grid of a pair's left frame and touch no files.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from motionstereo.errors import InputError
from motionstereo.reconstruct.measure import PEAK_AREA_MM2, PEAK_PROMINENCE_MM, STEEP_FACE_SLOPE

FOREGROUND_MODES = ("auto", "geometry", "colour")
#: local grey-level spread (DN, 7x7 std, median over the belt) above which the belt has texture
#: enough to be matched: the rendered lab belts show 14-19, the plain `sea` belt 2-3
TEXTURED_BELT_MIN_STD_DN = 6.0


@dataclass(frozen=True)
class ForegroundThresholds:
    """Hysteresis thresholds of the geometric foreground, mm above the belt.

    Attributes:
        seed_mm: a region is an object when some of it stands this high (at least).
        grow_mm: the object grows into connected pixels this high (its low parts: sloping
            sides, bellies, tails, rims).
        noise_factor_seed, noise_factor_grow: the thresholds are raised to this many times the
            pair's own height noise on the belt, where that is larger.
        min_seed_area_mm2: seeds smaller than this (in belt-plane area) are matcher noise.
        low_seed_mm, low_seed_area_mm2, noise_factor_low_seed: a broad low object (a flat
            fillet, a sheet of cardboard, a tray) seeds at ``low_seed_mm`` (raised to this
            many times the noise) over at least ``low_seed_area_mm2``: matcher noise does
            not stand this high over so large an area.
    """

    seed_mm: float = 8.0
    grow_mm: float = 2.0
    noise_factor_seed: float = 6.0
    noise_factor_grow: float = 2.0
    min_seed_area_mm2: float = 150.0
    low_seed_mm: float = 4.0
    low_seed_area_mm2: float = 2500.0
    noise_factor_low_seed: float = 4.0

    def __post_init__(self) -> None:
        if not 0 < self.grow_mm <= self.low_seed_mm <= self.seed_mm:
            raise InputError(f"foreground thresholds need 0 < grow_mm <= low_seed_mm <= seed_mm,"
                             f" got {self.grow_mm}, {self.low_seed_mm}, {self.seed_mm}")


def belt_texture_std_dn(gray: np.ndarray, belt: np.ndarray) -> float:
    """How much texture the belt shows: median 7x7 grey-level standard deviation over it.

    Args:
        gray: ``(H, W)`` uint8 aligned frame.
        belt: ``(H, W)`` bool, pixels that may be belt (objects and the outside excluded).

    Returns:
        The median local standard deviation in grey levels (DN); 0 for no belt pixel.
    """
    if gray.ndim != 2 or belt.shape != gray.shape:
        raise InputError(f"texture needs a grey image and a mask of its shape, got "
                         f"{gray.shape} and {belt.shape}")
    # every 2nd pixel in each direction: the median moves by < 1 %, 4x less work
    g = np.ascontiguousarray(gray[::2, ::2], np.float32)
    m = belt[::2, ::2]
    if not m.any():
        return 0.0
    mean = cv2.boxFilter(g, -1, (4, 4))
    sq = cv2.boxFilter(g * g, -1, (4, 4))
    std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
    # np.median's value (float32), by an exact selection: 4-6x faster
    return float(_median_f32(np.ascontiguousarray(std[m], np.float32)))


def belt_is_textured(texture_std_dn: float) -> bool:
    """Whether a belt with this :func:`belt_texture_std_dn` can be matched on its own."""
    return bool(texture_std_dn >= TEXTURED_BELT_MIN_STD_DN)


#: texture that repeats from one frame of a pair to the other at the belt's travel (DN, see
#: :func:`repeating_texture_dn`) from which a belt can be matched however noisy its frames:
#: the rendered lab belt 13.4, lab-sd at a quarter of the light with 3 DN of noise 3.4 (its
#: local spread, 4.0 DN, reads as plain); plain belts (`sea`, `sea-fish-round`, `oblique`)
#: 0.0-0.1
REPEATING_TEXTURE_MIN_DN = 1.5
#: a belt matched by geometry only because its texture repeats (its local spread reads
#: plain) whose repeating texture stands less than this many times above the frames' sensor
#: noise (:func:`texture_and_noise_dn`, the median over those pairs) gets outlines the rim
#: test cannot fully clear of the noisy belt beside the objects (:func:`belt_consistent_rim`,
#: ``noisy``): rendered mixed-grey-sd at a quarter of the light with 3 DN of noise reads
#: 1.84 (its 220 mm box 230-240 mm long in every whole view), with 4 DN 1.64 (268 mm in 1 of
#: 26), with 5 DN 1.44 (250-273 mm in 3 of 26); lab-sd with 3 DN 1.67 (its 190 mm pyramid
#: 208 x 201 mm in 1 of 3)
NOISY_OUTLINE_MIN_TEXTURE_TO_NOISE = 1.75
#: rows about the belt's middle :func:`repeating_texture_dn` looks at
_REPEATING_BAND_ROWS = 160


def repeating_texture_dn(left: np.ndarray, right: np.ndarray, travel_px: float,
                         belt: np.ndarray) -> float:
    """The belt texture that repeats between a pair's frames at the travel, DN (the first
    of :func:`texture_and_noise_dn`)."""
    return texture_and_noise_dn(left, right, travel_px, belt)[0]


def texture_and_noise_dn(left: np.ndarray, right: np.ndarray, travel_px: float,
                         belt: np.ndarray) -> tuple[float, float]:
    """The belt texture that repeats from a pair's earlier frame to its later one at the
    belt's travel, DN: the square root of the median over the belt (a band of 160 rows about
    its middle) of the two frames' local covariance (9 x 9) of fine detail (grey levels less
    a 3 px Gaussian), the earlier frame moved by the travel.
    Sensor noise, independent between the frames, drops out of a covariance; a local spread
    counts it as texture, so a dark, noisy frame of a textured belt reads as plain there and
    a noisy plain belt as textured. What the later frame's fine detail holds beyond the
    texture that repeats is the sensor noise (and the warp's interpolation error, some 30 %
    of a strong texture's): the square root of the median local variance (9 x 9) of its
    fine detail less the median covariance.

    Args:
        left: ``(H, W[, 3])`` uint8 later frame (aligned).
        right: ``(H, W[, 3])`` uint8 earlier frame.
        travel_px: the belt's travel from ``right`` to ``left`` along the rows, px.
        belt: ``(H, W)`` bool, belt in both frames (on ``left``'s grid; the earlier frame's
            objects moved by the travel already taken out).

    Returns:
        ``(repeating texture, sensor noise)``, DN (0, 0 when the frames share no belt; the
        texture 0 when they share no texture).
    """
    if left.shape[:2] != belt.shape or right.shape[:2] != belt.shape:
        raise InputError(f"frames {left.shape}, {right.shape} and belt {belt.shape} differ")
    rows = np.flatnonzero(belt.any(axis=1))
    if rows.size == 0:
        return 0.0, 0.0
    # a band of the belt's rows says it as well as the whole belt, at a fraction of the cost
    middle = (int(rows[0]) + int(rows[-1])) // 2
    band = slice(max(middle - _REPEATING_BAND_ROWS // 2, 0), middle + _REPEATING_BAND_ROWS // 2)
    left, right, belt = left[band], right[band], belt[band]
    grey = [(g if g.ndim == 2 else cv2.cvtColor(g, cv2.COLOR_BGR2GRAY)).astype(np.float32)
            for g in (left, right)]
    h, w = belt.shape
    M = np.array([[1.0, 0.0, float(travel_px)], [0.0, 1.0, 0.0]])
    grey[1] = cv2.warpAffine(grey[1], M, (w, h), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
    shared = belt & (grey[1] >= 0)
    shared = cv2.erode(shared.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    shared[1::2] = False  # every other row is enough
    if np.count_nonzero(shared) < 100:
        return 0.0, 0.0
    a, b = (g - cv2.GaussianBlur(np.where(g >= 0, g, 0.0).astype(np.float32), (0, 0), 3.0)
            for g in grey)
    # the median of local covariances: objects the segmenter missed (their texture repeats
    # at their own travel, which may be the one measured) cover a minority of the belt
    local = cv2.boxFilter(a * b, -1, (9, 9))
    covariance = float(np.median(local[shared]))
    variance = float(np.median(cv2.boxFilter(a * a, -1, (9, 9))[shared]))
    return (math.sqrt(max(covariance, 0.0)),
            math.sqrt(max(variance - max(covariance, 0.0), 0.0)))


def height_noise_mm(height_mm: np.ndarray, region: np.ndarray) -> float:
    """Robust spread (1.4826 MAD, mm) of the heights of ``region``, mostly bare belt.

    The same number as ``np.median`` of the finite values and of their absolute deviations
    (float32 heights: the same float32 arithmetic), from one numba pass that gathers them
    and an exact histogram selection (:func:`_select_f32`) instead of two partitions.
    """
    region = np.asarray(region, bool)
    if height_mm.shape != region.shape:
        raise InputError(f"heights {height_mm.shape} and region {region.shape} differ")
    if height_mm.dtype != np.float32:
        values = height_mm[region & np.isfinite(height_mm)]
        if values.size < 100:
            return 0.0
        med = np.median(values)
        return float(1.4826 * np.median(np.abs(values - med)))
    n, mad = _mad_f32(np.ascontiguousarray(height_mm), np.ascontiguousarray(region))
    if n < 100:
        return 0.0
    return float(1.4826 * np.float32(mad))


@numba.njit(cache=True, nogil=True)
def _mad_f32(values, region):  # pragma: no cover - numba
    """``(n, MAD)`` of the finite ``values`` inside ``region`` (float32, like numpy's)."""
    flat_v = values.ravel()
    flat_r = region.ravel()
    buffer = np.empty(flat_v.size, np.float32)
    n = 0
    for i in range(flat_v.size):
        v = flat_v[i]
        if flat_r[i] and np.isfinite(v):
            buffer[n] = v
            n += 1
    if n < 100:
        return n, np.float32(0.0)
    buffer = buffer[:n]
    radix = n >= _RADIX_MIN_VALUES
    med = _median_radix_f32(buffer) if radix else _median_f32(buffer)
    for i in range(n):
        buffer[i] = np.float32(abs(np.float32(buffer[i] - med)))
    return n, (_median_radix_f32(buffer) if radix else _median_f32(buffer))


#: from this many values on, :func:`_mad_f32` selects its medians by the values' bits
#: (:func:`_median_radix_f32`: two passes of 65,536-bin histograms, 2.0 -> 1.3 ms on a coarse
#: match's 207,409 heights), below by :func:`_median_f32` (whose smaller histograms cost
#: less there: 0.38 against 0.42 ms on 16,267)
_RADIX_MIN_VALUES = 65536


@numba.njit(cache=True, nogil=True)
def _radix_key(bits):  # pragma: no cover - numba
    """A float32's bits (uint32) as a key that orders as the numbers do (-0.0 as 0.0)."""
    if bits == np.uint32(0x80000000):
        bits = np.uint32(0)
    if bits >> np.uint32(31):
        return ~bits
    return bits | np.uint32(0x80000000)


@numba.njit(cache=True, nogil=True)
def _radix_value(key, scratch):  # pragma: no cover - numba
    """The float32 whose :func:`_radix_key` is ``key`` (``scratch``: one float32)."""
    bits = scratch.view(np.uint32)
    bits[0] = (key & np.uint32(0x7FFFFFFF)) if key >> np.uint32(31) else ~key
    return scratch[0]


@numba.njit(cache=True, nogil=True)
def _median_radix_f32(values):  # pragma: no cover - numba
    """``np.median`` of a float32 array without NaN (the two middle values' float32 mean),
    by their order keys (:func:`_radix_key`): a histogram of the keys' upper 16 bits finds
    the middle value's bin, one of the lower 16 bits of that bin's keys the value; the next
    value (an even count) is the next key counted there, or the least key of the next
    bin that holds any."""
    n = values.size
    keys = np.empty(n, np.uint32)
    high = np.zeros(65536, np.int64)
    bits = values.view(np.uint32)
    for i in range(n):
        key = _radix_key(bits[i])
        keys[i] = key
        high[key >> np.uint32(16)] += 1
    k = (n - 1) // 2
    top, below = _bin_of_rank(high, k)
    top_bits = np.uint32(top)
    low = np.zeros(65536, np.int64)
    for i in range(n):
        key = keys[i]
        if key >> np.uint32(16) == top_bits:
            low[key & np.uint32(0xFFFF)] += 1
    bottom, below_low = _bin_of_rank(low, k - below)
    first = (top_bits << np.uint32(16)) | np.uint32(bottom)
    scratch = np.empty(1, np.float32)
    a = _radix_value(first, scratch)
    if n % 2:
        return a
    second = first
    if below + below_low + low[bottom] <= k + 1:  # the next value has another key
        found = False
        for b in range(bottom + 1, 65536):
            if low[b]:
                second = (top_bits << np.uint32(16)) | np.uint32(b)
                found = True
                break
        if not found:
            following = top + 1
            while high[following] == 0:
                following += 1
            next_bits = np.uint32(following)
            second = np.uint32(0xFFFFFFFF)
            for i in range(n):
                key = keys[i]
                if key >> np.uint32(16) == next_bits and key < second:
                    second = key
    b = _radix_value(second, scratch)
    return np.float32(np.float32(a + b) * np.float32(0.5))


@numba.njit(cache=True, nogil=True)
def _median_f32(values):  # pragma: no cover - numba
    """``np.median`` of a float32 array without NaN (the two middle values' float32 mean)."""
    n = values.size
    if n % 2:
        return _select_f32(values, n // 2)
    a, b = _select_two_f32(values, n // 2 - 1)
    return np.float32(np.float32(a + b) * np.float32(0.5))


@numba.njit(cache=True, nogil=True)
def _select_two_f32(values, k):  # pragma: no cover - numba
    """The ``k``-th and ``k + 1``-th smallest of ``values`` (0-based, ``k + 1 < size``),
    exactly, in one selection (:func:`_select_f32`'s histograms): where the two fall in
    different bins the first is its bin's largest value and the second the least of the
    next bin that holds any."""
    current = values
    while True:
        lo, hi = _range_f32(current)
        if lo == hi:
            return lo, lo
        if current.size <= 2048:
            ordered = np.sort(current)
            return ordered[k], ordered[k + 1]
        scale = (_BINS - 1) / (np.float64(hi) - np.float64(lo))
        counts = _bin_counts(current, lo, scale)
        target, below = _bin_of_rank(counts, k)
        if below + counts[target] <= k + 1:
            following = target + 1
            while counts[following] == 0:
                following += 1
            return _largest_and_least(current, lo, scale, target, following)
        current = _in_bin(current, lo, scale, target, counts[target])  # both in it
        k -= below


@numba.njit(cache=True, nogil=True)
def _select_f32(values, k):  # pragma: no cover - numba
    """The ``k``-th smallest of ``values`` (0-based), exactly: a histogram of :data:`_BINS`
    bins over the values' range finds the bin holding it (the binning is monotonic), which is
    narrowed the same way until few values are left, and those are sorted."""
    current = values
    while True:
        lo, hi = _range_f32(current)
        if lo == hi:
            return lo
        if current.size <= 2048:
            return np.sort(current)[k]
        scale = (_BINS - 1) / (np.float64(hi) - np.float64(lo))
        counts = _bin_counts(current, lo, scale)
        target, below = _bin_of_rank(counts, k)
        current = _in_bin(current, lo, scale, target, counts[target])
        k -= below


#: the selections' histogram bins
_BINS = 4096


@numba.njit(cache=True, nogil=True)
def _range_f32(values):  # pragma: no cover - numba
    """The least and largest of ``values`` (float32, not empty)."""
    lo = values[0]
    hi = values[0]
    for i in range(values.size):
        v = values[i]
        if v < lo:
            lo = v
        if v > hi:
            hi = v
    return lo, hi


@numba.njit(cache=True, nogil=True)
def _bin_counts(values, lo, scale):  # pragma: no cover - numba
    """How many ``values`` fall in each of :data:`_BINS` bins from ``lo`` (``scale``: bins
    per unit)."""
    counts = np.zeros(_BINS, np.int64)
    for i in range(values.size):
        counts[int((np.float64(values[i]) - np.float64(lo)) * scale)] += 1
    return counts


@numba.njit(cache=True, nogil=True)
def _bin_of_rank(counts, k):  # pragma: no cover - numba
    """The bin holding the ``k``-th smallest value, and how many values lie below it."""
    below = 0
    for b in range(counts.size):
        if below + counts[b] > k:
            return b, below
        below += counts[b]
    return counts.size - 1, below


@numba.njit(cache=True, nogil=True)
def _in_bin(values, lo, scale, target, count):  # pragma: no cover - numba
    """The ``count`` values in bin ``target`` (in their order)."""
    part = np.empty(count, np.float32)
    m = 0
    for i in range(values.size):
        if int((np.float64(values[i]) - np.float64(lo)) * scale) == target:
            part[m] = values[i]
            m += 1
    return part


@numba.njit(cache=True, nogil=True)
def _largest_and_least(values, lo, scale, first_bin, second_bin):  # pragma: no cover - numba
    """The largest value in bin ``first_bin`` and the least in ``second_bin`` (both hold
    values; the first lies below the second)."""
    first = lo
    second = np.float32(np.inf)
    for i in range(values.size):
        v = values[i]
        b = int((np.float64(v) - np.float64(lo)) * scale)
        if b == first_bin and v > first:
            first = v
        elif b == second_bin and v < second:
            second = v
    return first, second


def geometric_foreground(
    height_mm: np.ndarray,
    region: np.ndarray,
    *,
    px_per_mm: float,
    thresholds: ForegroundThresholds | None = None,
    noise_mm: float | None = None,
    filtered_mm: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Objects found by their height alone: seeds above ``seed_mm``, grown down to ``grow_mm``.

    The heights are median-filtered (3x3) first, so single mismatches neither seed nor join an
    object. A seed counts when its area exceeds ``min_seed_area_mm2``, or, for a broad low
    object, when more than ``low_seed_area_mm2`` of it stands above ``low_seed_mm``; the
    object is every pixel above the grow threshold connected to a seed (hysteresis), holes
    filled.

    Args:
        height_mm: ``(H, W)`` float32 height above the belt of an *unpainted* match, NaN
            invalid.
        region: ``(H, W)`` bool, pixels that may hold an object (inside the belt ROI).
        px_per_mm: aligned pixels per mm on the belt plane.
        thresholds: the :class:`ForegroundThresholds`.
        noise_mm: the belt's height noise, where ``region`` is not mostly belt (None: its
            robust spread over ``region``).
        filtered_mm: the median-filtered heights already made by the caller
            (:func:`region_heights_median`, of these heights and region), so they are not
            made twice; None: made here.

    Returns:
        ``(H, W)`` bool foreground and the belt height noise (mm) the thresholds allowed for.
    """
    if height_mm.shape != region.shape:
        raise InputError(f"heights {height_mm.shape} and region {region.shape} differ")
    if filtered_mm is not None and (filtered_mm.shape != region.shape
                                    or filtered_mm.dtype != np.float32):
        raise InputError(f"filtered heights {filtered_mm.dtype} {filtered_mm.shape}: float32 "
                         f"of the region's shape {region.shape} needed")
    # only the region's box (and 2 px of what lies around it, which reads 0 mm as outside
    # it) can hold an object: the same objects at a fraction of the cost for a small region
    # (the median filter's 3x3 reach from the box's edge, 2 px from the region, reads 0 mm
    # in the box and beyond it alike: the box's filtered heights are the whole frame's)
    box = mask_box(region, 2)
    if box is None:
        return np.zeros(region.shape, bool), (0.0 if noise_mm is None else float(noise_mm))
    if (box[0].stop - box[0].start) * (box[1].stop - box[1].start) < 0.8 * region.size:
        part, noise = geometric_foreground(
            height_mm[box], region[box], px_per_mm=px_per_mm, thresholds=thresholds,
            noise_mm=noise_mm, filtered_mm=None if filtered_mm is None else filtered_mm[box])
        out = np.zeros(region.shape, bool)
        out[box] = part
        return out, noise
    th = thresholds or ForegroundThresholds()
    region = np.ascontiguousarray(region, bool)
    h = (region_heights_median(height_mm, region) if filtered_mm is None
         else np.ascontiguousarray(filtered_mm))
    noise = height_noise_mm(h, region) if noise_mm is None else float(noise_mm)
    seed_mm = max(th.seed_mm, th.noise_factor_seed * noise)
    low_mm = min(seed_mm, max(th.low_seed_mm, th.noise_factor_low_seed * noise))
    grow_mm = min(low_mm, max(th.grow_mm, th.noise_factor_grow * noise))
    # numpy compares float32 heights with a Python float in float32: so do the kernels
    grow8, low = _above_f32(h, region, np.float32(grow_mm), np.float32(low_mm))
    if not low.any():
        return np.zeros_like(region), noise
    n, labels = cv2.connectedComponents(grow8, connectivity=8)
    px2 = px_per_mm * px_per_mm
    seed_area = np.bincount(labels[low & (h > seed_mm)], minlength=n)
    low_area = np.bincount(labels[low], minlength=n)
    keep = ((seed_area >= th.min_seed_area_mm2 * px2)
            | (low_area >= th.low_seed_area_mm2 * px2))
    keep[0] = False
    fg = keep[labels]
    return fill_holes(fg), noise


def region_heights_median(height_mm: np.ndarray, region: np.ndarray) -> np.ndarray:
    """The 3x3 median filter (``cv2.medianBlur``) of the heights of ``region``'s finite
    pixels, float32, 0 mm elsewhere: what :func:`geometric_foreground` seeds and grows on.

    Args:
        height_mm: ``(H, W)`` float32 or float64 heights, NaN invalid.
        region: ``(H, W)`` bool.

    Returns:
        ``(H, W)`` float32.
    """
    if height_mm.shape != region.shape:
        raise InputError(f"heights {height_mm.shape} and region {region.shape} differ")
    return cv2.medianBlur(_region_heights_f32(np.ascontiguousarray(height_mm),
                                              np.ascontiguousarray(region, bool)), 3)


@numba.njit(cache=True, nogil=True)
def _region_heights_f32(height_mm, region):  # pragma: no cover - numba
    """``np.where(region & np.isfinite(height_mm), height_mm, 0.0).astype(np.float32)`` in
    one pass (float32 or float64 heights: the same rounding to float32)."""
    out = np.empty(height_mm.shape, np.float32)
    hf = height_mm.reshape(-1)  # views (C-contiguous arrays)
    rf = region.reshape(-1)
    of = out.reshape(-1)
    for i in range(hf.size):
        v = hf[i]
        of[i] = np.float32(v) if rf[i] and np.isfinite(v) else np.float32(0.0)
    return out


@numba.njit(cache=True, nogil=True)
def _above_f32(h, region, grow_mm, low_mm):  # pragma: no cover - numba
    """``((h > grow_mm) & region)`` as uint8 (0/1) and ``(h > low_mm) & that`` as bool, in
    one pass (float32 heights and thresholds)."""
    grow = np.empty(h.shape, np.uint8)
    low = np.empty(h.shape, np.bool_)
    hf = h.reshape(-1)  # views (C-contiguous arrays)
    rf = region.reshape(-1)
    gf = grow.reshape(-1)
    lf = low.reshape(-1)
    for i in range(hf.size):
        v = hf[i]
        g = rf[i] and v > grow_mm
        gf[i] = 1 if g else 0
        lf[i] = g and v > low_mm
    return grow, low


def half_area_u8(image: np.ndarray) -> np.ndarray:
    """``cv2.resize(image, (W // 2, H // 2), interpolation=cv2.INTER_AREA)`` of a uint8
    grey image, the same pixels: for even sizes ``(a + b + c + d + 2) >> 2`` of each 2x2
    block (OpenCV's exact halving) in one serial numba pass, which spares the frame OpenCV's
    thread hand-off; odd sizes (other weights) go to OpenCV.

    Args:
        image: ``(H, W)`` uint8, ``H, W >= 2``.

    Returns:
        ``(H // 2, W // 2)`` uint8.
    """
    if image.dtype != np.uint8 or image.ndim != 2:
        raise InputError(f"a uint8 grey image needed, got {image.dtype} {image.shape}")
    h, w = image.shape
    if h < 2 or w < 2:
        raise InputError(f"an image of at least 2x2 pixels needed, got {image.shape}")
    if h % 2 or w % 2:
        return cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    return _half_area_kernel(np.ascontiguousarray(image))


@numba.njit(cache=True, nogil=True)
def _half_area_kernel(image):  # pragma: no cover - numba
    """The rounded mean of each 2x2 block of an even-sized uint8 image."""
    h, w = image.shape
    out = np.empty((h // 2, w // 2), np.uint8)
    for y in range(h // 2):
        top = image[2 * y]
        bottom = image[2 * y + 1]
        row = out[y]
        for x in range(w // 2):
            total = (np.int32(top[2 * x]) + np.int32(top[2 * x + 1])
                     + np.int32(bottom[2 * x]) + np.int32(bottom[2 * x + 1]) + 2)
            row[x] = np.uint8(total >> 2)
    return out


def residual_shift_px(left: np.ndarray, right: np.ndarray, *, window_px: int = 15,
                      iterations: int = 3) -> np.ndarray:
    """How far each neighbourhood of ``left`` lies right of ``right`` along the rows, px.

    Lucas-Kanade along the rows over a ``window_px`` box: ``dx += -sum(Ix It) / sum(Ix^2)``
    with ``It = left - right`` moved by the shift so far, a few times (each step takes out
    the bias of the discrete derivative). Exact for shifts well under a pixel (a low
    object's parallax left over after the belt's travel is taken out); meaningless beyond a
    pixel or two.

    Args:
        left: ``(H, W)`` grey frame.
        right: ``(H, W)`` grey frame already shifted by the belt's travel (sub-pixel).
        window_px: the box, px (odd).
        iterations: Lucas-Kanade steps.

    Returns:
        ``(H, W)`` float32 residual shift, px (positive: farther along the travel, i.e. above
        the belt).
    """
    if left.shape != right.shape or left.ndim != 2:
        raise InputError(f"grey frames of one shape needed, got {left.shape}, {right.shape}")
    h, w = left.shape
    # the frames in float32 and the passes' work arrays, kept by the thread (fresh ones cost
    # more in page faults than the passes themselves)
    a, b, rowpass, ixx, ixt, sxx, sxt, columns = _work_arrays("residual_shift", (h, w), 8)
    np.copyto(a, left, casting="unsafe")  # as astype(np.float32)
    np.copyto(b, right, casting="unsafe")
    rows = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))
    box = (window_px, window_px)
    dx = np.zeros((h, w), np.float32)
    moved = b
    for step in range(iterations):
        # ix = Sobel((a + moved) / 2) / 8, and its products with itself and a - moved, in
        # one pass (_gradient_products: the same float32 values as those numpy and OpenCV
        # steps); then dx -= box(ix It) / max(box(ix^2), 1e-3) and the map x - dx, in one
        _gradient_products(a, moved, rowpass, ixx, ixt)
        cv2.boxFilter(ixx, -1, box, dst=sxx)
        cv2.boxFilter(ixt, -1, box, dst=sxt)
        more = step < iterations - 1  # the last step's frame moved by its shift is not used
        _lk_step(dx, sxt, sxx, columns, more)
        if more:
            moved = cv2.remap(b, columns, rows, cv2.INTER_CUBIC,
                              borderMode=cv2.BORDER_REPLICATE)
    return dx


@numba.njit(cache=True, nogil=True, inline="always")
def _reflect101(i, n):  # pragma: no cover - numba
    """Index ``i`` of a line of ``n`` samples, reflected at its ends without repeating them
    (OpenCV's ``BORDER_REFLECT_101``; 0 for a single sample)."""
    if n == 1:
        return 0
    if i < 0:
        return -i
    if i >= n:
        return 2 * n - 2 - i
    return i


@numba.njit(cache=True, nogil=True)
def _gradient_products(a, moved, r, ixx, ixt):  # pragma: no cover - numba
    """``ixx = ix * ix`` and ``ixt = ix * (a - moved)`` (written into them; ``r``: work
    array) of ``ix = cv2.Sobel((a + moved) * 0.5, cv2.CV_32F, 1, 0, ksize=3) / 8.0``
    (float32, ``(H, W)`` each), bit for bit: the Sobel filter's
    row pass is ``s[x + 1] - s[x - 1]`` and its column pass ``(r[y - 1] + r[y + 1]) +
    r[y] * 2``, in float32, with OpenCV's default border (reflect 101), as OpenCV rounds
    them (its test compares them with OpenCV's)."""
    h, w = a.shape
    half = np.float32(0.5)
    s = np.empty(w, np.float32)
    for y in range(h):
        ay = a[y]
        my = moved[y]
        for x in range(w):
            s[x] = (ay[x] + my[x]) * half
        ry = r[y]
        for x in range(1, w - 1):  # branch-free: vector lanes
            ry[x] = s[x + 1] - s[x - 1]
        for x in (0, w - 1):
            if x < w:
                ry[x] = s[_reflect101(x + 1, w)] - s[_reflect101(x - 1, w)]
    two = np.float32(2.0)
    eighth = np.float32(0.125)  # a power of 2: x * 0.125 is x / 8 exactly
    for y in range(h):
        ru = r[_reflect101(y - 1, h)]
        rc = r[y]
        rd = r[_reflect101(y + 1, h)]
        ay = a[y]
        my = moved[y]
        xx = ixx[y]
        xt = ixt[y]
        for x in range(w):
            ix = ((ru[x] + rd[x]) + rc[x] * two) * eighth
            xx[x] = ix * ix
            xt[x] = ix * (ay[x] - my[x])


@numba.njit(cache=True, nogil=True)
def _lk_step(dx, sxt, sxx, columns, with_map):  # pragma: no cover - numba
    """``dx -= sxt / np.maximum(sxx, 1e-3)`` in place (float32, as numpy rounds it), and,
    when ``with_map``, the remap's columns ``x - dx`` of the new ``dx`` into ``columns``."""
    h, w = dx.shape
    floor = np.float32(1e-3)
    for y in range(h):
        dy = dx[y]
        ty = sxt[y]
        xy = sxx[y]
        for x in range(w):
            s = xy[x]
            dy[x] = dy[x] - ty[x] / (s if not s < floor else floor)
        if with_map:
            cy = columns[y]
            for x in range(w):
                cy[x] = np.float32(x) - dy[x]


_WORK = threading.local()


def _work_arrays(name: str, shape: tuple[int, ...], count: int) -> list[np.ndarray]:
    """``count`` float32 arrays of ``shape`` kept by the calling thread under ``name`` (their
    contents are the last call's: every caller overwrites them)."""
    kept = getattr(_WORK, name, None)
    if kept is None or kept[0].shape != shape:
        kept = [np.empty(shape, np.float32) for _ in range(count)]
        setattr(_WORK, name, kept)
    return kept


def mask_box(mask: np.ndarray, pad_px: int = 0) -> tuple[slice, slice] | None:
    """The bounding box of a mask's pixels grown by ``pad_px`` (cut to the image), as slices;
    None for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape[:2]
    return (slice(max(0, int(rows[0]) - pad_px), min(h, int(rows[-1]) + 1 + pad_px)),
            slice(max(0, int(cols[0]) - pad_px), min(w, int(cols[-1]) + 1 + pad_px)))


def dilated(mask: np.ndarray, kernel: np.ndarray, *,
            anchor: tuple[int, int] | None = None) -> np.ndarray:
    """``cv2.dilate(mask, kernel, anchor=anchor)`` as bool, computed on the mask's bounding
    box grown by the kernel's reach (pixels beyond it are False in either case): the same
    pixels, at a fraction of the cost for objects that fill little of the frame.

    Args:
        mask: ``(H, W)`` bool.
        kernel: ``(kh, kw)`` uint8 structuring element.
        anchor: ``(x, y)`` of the kernel's anchor (default its centre).

    Returns:
        ``(H, W)`` bool.
    """
    m = np.asarray(mask, bool)
    kh, kw = kernel.shape[:2]
    ax, ay = anchor if anchor is not None else (kw // 2, kh // 2)
    box = mask_box(m, 0)
    out = np.zeros(m.shape, bool)
    if box is None:
        return out
    rows, cols = box
    y0, y1 = max(0, rows.start - (kh - 1 - ay)), min(m.shape[0], rows.stop + ay)
    x0, x1 = max(0, cols.start - (kw - 1 - ax)), min(m.shape[1], cols.stop + ax)
    out[y0:y1, x0:x1] = cv2.dilate(m[y0:y1, x0:x1].astype(np.uint8), kernel,
                                   anchor=(ax, ay)).astype(bool)
    return out


def eroded(mask: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``cv2.erode(mask, kernel)`` as bool (centred kernel, the default border), computed on
    the mask's bounding box grown by the kernel's reach: outside the box the mask is False,
    and so is its erosion.

    Args:
        mask: ``(H, W)`` bool.
        kernel: ``(kh, kw)`` uint8 structuring element, odd sizes.

    Returns:
        ``(H, W)`` bool.
    """
    m = np.asarray(mask, bool)
    kh, kw = kernel.shape[:2]
    box = mask_box(m, 0)
    out = np.zeros(m.shape, bool)
    if box is None:
        return out
    # grown so that every kernel window of a mask pixel lies inside the crop (or meets the
    # image's own border, treated alike)
    rows, cols = box
    y0, y1 = max(0, rows.start - kh), min(m.shape[0], rows.stop + kh)
    x0, x1 = max(0, cols.start - kw), min(m.shape[1], cols.stop + kw)
    out[y0:y1, x0:x1] = cv2.erode(m[y0:y1, x0:x1].astype(np.uint8), kernel).astype(bool)
    return out


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``mask`` with every region it encloses (not connected to the image border) filled.

    Computed on the mask's bounding box grown by a pixel (cut to the image): the ring of
    background around the box is connected to everything outside it, so a region of the box
    reaching its edge is connected to the image border, and one that does not is enclosed,
    exactly as on the whole image.
    """
    mask = np.asarray(mask, bool)
    out = mask.copy()
    box = mask_box(mask, 1)
    if box is None:
        return out
    part = mask[box]
    inverse = (~part).astype(np.uint8)
    n, labels = cv2.connectedComponents(inverse, connectivity=4)
    if n <= 1:
        return out
    hole = np.ones(n, bool)
    hole[0] = False  # label 0 of the inverse is the mask itself
    hole[np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))] = False
    out[box] |= hole[labels]
    return out


@dataclass(frozen=True)
class SegmenterCheck:
    """How a pair's segmentation agreed with its geometry.

    Attributes:
        missed_objects: objects the heights show that the segmenter called belt (kept).
        missed_px: their pixels.
        flat_objects: segmenter objects with nothing above the belt (dropped: not 3D).
        unpainted_px: pixels the segmenter called belt that did not move like the belt, so
            were not painted (colour + paint mode).
        low_unconfirmed: broad regions whose residual shift shows a low object
            (:func:`residual_shift_px`) that the match reads below the seed height: a flat
            object may be missing there (never silently).
        low_unconfirmed_px: their pixels.
        phantoms_dropped: objects the segmenter did not see whose heights changed with the
            baseline (:mod:`motionstereo.pipeline.phantoms`: an encoder's displaced block of
            belt texture, dropped; not counted in ``missed_objects``).
        phantom_px: their pixels.
    """

    missed_objects: int = 0
    missed_px: int = 0
    flat_objects: int = 0
    unpainted_px: int = 0
    low_unconfirmed: int = 0
    low_unconfirmed_px: int = 0
    phantoms_dropped: int = 0
    phantom_px: int = 0

    @property
    def disagrees(self) -> bool:
        """True when the segmentation and the geometry disagreed on an object."""
        return bool(self.missed_objects or self.unpainted_px or self.low_unconfirmed)

    def describe(self) -> str:
        """One short phrase for ``pairs.csv`` (empty when they agreed)."""
        parts = []
        if self.missed_objects:
            parts.append(f"segmenter missed {self.missed_objects} object(s), "
                         f"{self.missed_px} px, kept by their height")
        if self.unpainted_px:
            parts.append(f"{self.unpainted_px} px called belt did not move like the belt, "
                         "not painted")
        if self.flat_objects:
            parts.append(f"{self.flat_objects} segmented region(s) with no height dropped")
        if self.low_unconfirmed:
            parts.append(f"{self.low_unconfirmed} broad low region(s), {self.low_unconfirmed_px}"
                         " px, shift like an object but read below the seed: a flat object "
                         "may be missing")
        if self.phantoms_dropped:
            parts.append(f"{self.phantoms_dropped} phantom(s), {self.phantom_px} px, dropped: "
                         "their heights changed with the baseline (a compression artefact)")
        return "; ".join(parts)


def unconfirmed_low_objects(low: np.ndarray, foreground: np.ndarray, *,
                            min_overlap: float = 0.5) -> dict[str, int]:
    """The broad low regions of ``low`` that ``foreground`` does not mostly cover, counted
    (``low_unconfirmed``, ``low_unconfirmed_px`` of :class:`SegmenterCheck`)."""
    if not low.any():
        return {"low_unconfirmed": 0, "low_unconfirmed_px": 0}
    n, labels = cv2.connectedComponents(low.astype(np.uint8), connectivity=8)
    area = np.bincount(labels.ravel(), minlength=n)
    kept = np.bincount(labels[foreground & low], minlength=n)
    missing = np.flatnonzero(kept[1:] < min_overlap * area[1:]) + 1
    return {"low_unconfirmed": int(missing.size),
            "low_unconfirmed_px": int(area[missing].sum())}


def tops_beyond_mask(geometric: np.ndarray, height_mm: np.ndarray, segmented: np.ndarray, *,
                     px_per_mm: float, min_height_mm: float, height_step_px: int = 1) -> int:
    """How many objects of the geometric foreground hold a top of their own beyond the
    segmenter's mask.

    :func:`refine_with_segmenter` calls an object seen when most of it is covered: two
    objects the heights join (a box and a cylinder 20 mm apart, at half resolution) are
    "seen" when the segmenter sees one of them, and a painted match would read the other as
    belt. Such an object counts here when the highest point of its part beyond the mask
    (more than 2 px from it, opened by a 5 x 5 square) stands :data:`PEAK_PROMINENCE_MM`
    above the saddle that joins it to the part on the mask, and what stands above that
    saddle beyond the mask covers :data:`PEAK_AREA_MM2` (the tests of
    :func:`~motionstereo.reconstruct.measure.count_height_peaks`). A seen object's fattening
    beyond its outline is a rim of its own top: it joins the top on the mask at about its
    own height, and counts not. The heights are median-filtered (5 px) first.

    Args:
        geometric: ``(H, W)`` bool, the objects the heights show.
        height_mm: their heights, NaN invalid: ``(H, W)``, or one per ``height_step_px``
            square of the masks (``(H // step, W // step)``, give or take one: the coarse
            match's half resolution is step 2), taken to the masks' pixels only where needed.
        segmented: ``(H, W)`` bool, the segmenter's mask (with its margin).
        px_per_mm: aligned pixels per mm on the belt of the masks (for the tops' areas).
        min_height_mm: the lowest height looked at (the foreground's threshold).
        height_step_px: the masks' pixels per height, each way.

    Returns:
        The number of such objects (0: every top the heights show is on the mask).
    """
    step = int(height_step_px)
    if step < 1 or geometric.shape != segmented.shape or height_mm.ndim != 2 or any(
            abs(n * step - m) >= step
            for n, m in zip(height_mm.shape, geometric.shape, strict=True)):
        raise InputError(f"masks and heights differ in shape: {geometric.shape}, "
                         f"{segmented.shape}, {height_mm.shape} (one height per "
                         f"{height_step_px} px)")
    near = cv2.dilate(segmented.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    rest = cv2.morphologyEx((geometric & ~near).astype(np.uint8), cv2.MORPH_OPEN,
                            np.ones((5, 5), np.uint8)).astype(bool)
    min_px = PEAK_AREA_MM2 * px_per_mm**2  # a part smaller than a top holds none
    if rest.sum() < min_px:
        return 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(geometric.astype(np.uint8),
                                                           connectivity=8)
    beyond = np.bincount(labels[rest], minlength=n)
    beyond[0] = 0
    on_mask = np.bincount(labels[near & geometric], minlength=n)
    found = 0
    for label in np.flatnonzero((beyond >= min_px) & (on_mask > 0)):
        x, y, w, h = stats[label, :4]
        box = np.s_[y:y + h, x:x + w]
        region = labels[box] == label
        heights = cv2.medianBlur(np.where(region, _heights_in(height_mm, step, x, y, w, h),
                                          0.0).astype(np.float32), 5)
        found += int(_stands_on_its_own(heights, region, rest[box] & region, near[box] & region,
                                        min_px=min_px, min_height_mm=min_height_mm))
    return found


def _heights_in(height_mm: np.ndarray, step: int, x: int, y: int, w: int, h: int
                ) -> np.ndarray:
    """The heights of the masks' pixels in the box at ``(x, y)``, ``w`` x ``h`` (one height
    per ``step`` square, repeated; 0 where invalid or beyond the heights)."""
    sub = np.nan_to_num(height_mm[y // step:(y + h - 1) // step + 1,
                                  x // step:(x + w - 1) // step + 1], nan=0.0)
    if step > 1:
        sub = np.repeat(np.repeat(sub, step, axis=0), step, axis=1)
    out = np.zeros((h, w), np.float32)
    part = sub[y % step:y % step + h, x % step:x % step + w]
    out[:part.shape[0], :part.shape[1]] = part
    return out


def _stands_on_its_own(heights: np.ndarray, region: np.ndarray, beyond: np.ndarray,
                       on_mask: np.ndarray, *, min_px: float, min_height_mm: float) -> bool:
    """Whether the highest point of ``beyond`` is a top of its own (:func:`tops_beyond_mask`):
    the saddle joining it to ``on_mask`` (found to 0.5 mm by bisection: what stands above a
    level and holds that point reaches the mask or not) lies :data:`PEAK_PROMINENCE_MM` below
    it, and what stands above the saddle and holds it covers ``min_px``."""
    top = float(heights[beyond].max())
    r, c = np.unravel_index(np.argmax(np.where(beyond, heights, -np.inf)), heights.shape)

    def holding_top(level: float) -> np.ndarray:
        _, parts = cv2.connectedComponents((region & (heights >= level)).astype(np.uint8),
                                           connectivity=8)
        return parts == parts[r, c]

    lo, hi = float(min_height_mm), top  # the saddle lies in [lo, hi] (lo: it may never join)
    if on_mask[holding_top(lo)].any():
        while hi - lo > 0.5:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if on_mask[holding_top(mid)].any() else (lo, mid)
    else:
        hi = lo
    return top - lo >= PEAK_PROMINENCE_MM and int(holding_top(hi).sum()) >= min_px


def refine_with_segmenter(
    geometric: np.ndarray,
    segmented: np.ndarray,
    *,
    margin_px: int,
    min_missed_px: int = 0,
    min_covered: float = 0.5,
) -> tuple[np.ndarray, SegmenterCheck]:
    """The geometric foreground refined by a segmenter's mask, and how far they agreed.

    The segmenter's regions (eroded by its safety margin) join the foreground where they
    touch an object the heights found (it may know an outline the heights blur); a region
    with nothing above the belt is no 3D object and is left out (counted); an object the
    heights show is kept whatever the segmenter said (counted as missed when less than
    ``min_covered`` of it lies on a segmented pixel or within 2 px of one).

    Args:
        geometric: ``(H, W)`` bool, :func:`geometric_foreground`.
        segmented: ``(H, W)`` bool, the segmenter's mask (with its margin).
        margin_px: the segmenter's safety margin.
        min_missed_px: smaller objects the segmenter did not see are kept but not counted
            as missed (fragments of a seen object cut off by the earlier frame's edge).
        min_covered: the share of an object the segmenter must cover to have seen it.

    Returns:
        ``(H, W)`` bool foreground and the :class:`SegmenterCheck`.
    """
    if geometric.shape != segmented.shape:
        raise InputError(f"masks differ in shape: {geometric.shape} vs {segmented.shape}")
    # everything below happens on the two masks' pixels and a few px around them
    box = mask_box(geometric | segmented, max(int(margin_px), 0) + 3)
    if box is None:
        return np.zeros(geometric.shape, bool), SegmenterCheck()
    if (box[0].stop - box[0].start) * (box[1].stop - box[1].start) < geometric.size:
        fg, check = refine_with_segmenter(geometric[box], segmented[box], margin_px=margin_px,
                                          min_missed_px=min_missed_px,
                                          min_covered=min_covered)
        out = np.zeros(geometric.shape, bool)
        out[box] = fg
        return out, check
    core = segmented
    if margin_px > 0 and segmented.any():
        disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin_px + 1,) * 2)
        core = cv2.erode(segmented.astype(np.uint8), disk,
                         borderType=cv2.BORDER_REPLICATE).astype(bool)
    n_s, seg_labels = cv2.connectedComponents(core.astype(np.uint8), connectivity=8)
    supported = np.zeros(n_s, bool)
    supported[np.unique(seg_labels[core & geometric])] = True
    supported[0] = False
    n_g, geo_labels = cv2.connectedComponents(geometric.astype(np.uint8), connectivity=8)
    # an object counts as seen where the segmenter's mask (with its margin, and 2 px more: a
    # sloping rim just outside its outline is the same object) covers most of it: one of the
    # belt's own colours may show only its shaded sides, and a painted match of the rest
    # would flatten its top
    near = cv2.dilate(segmented.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    area = np.bincount(geo_labels.ravel(), minlength=n_g)
    covered = np.bincount(geo_labels[near & geometric], minlength=n_g)
    seen = covered >= min_covered * np.maximum(area, 1)
    seen &= covered > 0
    missed = np.flatnonzero(~seen[1:] & (area[1:] >= min_missed_px)) + 1
    missed_px = int(np.isin(geo_labels, missed).sum()) if missed.size else 0
    flat = int(n_s - 1 - supported[1:].sum())
    fg = geometric | supported[seg_labels]
    return fg, SegmenterCheck(missed_objects=int(missed.size), missed_px=missed_px,
                              flat_objects=flat)


#: side of the square window over which :func:`moves_like_belt` sums squared differences,
#: px: the sensor noise averages down over it (a pixel-wise test, at a dark frame's 3 DN of
#: noise, passed the low parts of a textured object as belt)
MOVES_WINDOW_PX = 5
#: side of the elliptic closing of :func:`moves_like_belt`'s differing pixels, px
_MOVES_CLOSING_PX = 9


def moves_like_belt(
    left: np.ndarray,
    right_shifted: np.ndarray,
    residual_px: float,
    region: np.ndarray,
    *,
    tolerance_dn: float | None = None,
    min_area_px: int = 30,
    window_px: int = MOVES_WINDOW_PX,
    explained: np.ndarray | None = None,
) -> np.ndarray:
    """Pixels whose appearance moves with the belt between the two frames of a pair.

    The right (earlier) frame, already shifted by the integer travel, is shifted by the
    remaining ``residual_px`` and compared with the left frame, both band-passed (a
    difference of Gaussians, so the slow brightness changes of vignetting and lighting across
    the view do not count), as the root mean square difference over a ``window_px`` square
    (the sensor noise averages down over it); a pixel whose difference exceeds the tolerance
    did not move like the belt (it stands above it, or it moved on its own). Isolated
    differing pixels are ignored.

    Args:
        left: ``(H, W[, 3])`` uint8 left frame.
        right_shifted: ``(H, W[, 3])`` uint8 right frame shifted by ``floor(travel)``.
        residual_px: ``travel - floor(travel)``, in [0, 1).
        region: ``(H, W)`` bool, where both frames have data.
        tolerance_dn: largest windowed band-passed difference of belt pixels, DN (None: the
            median over ``region`` plus 6 robust spreads, at least 4).
        min_area_px: differing regions smaller than this are noise.
        window_px: side of the comparison window, px.
        explained: ``(H, W)`` bool or None, pixels whose difference something else accounts
            for (the objects seen in either frame): it is set to 0 before the band-pass (a
            linear filter, so the frames' difference is band-passed once), so that its spread
            over the belt beside them does not count, and the tolerance is taken without
            them. The band-pass's coarse Gaussian spread the change of a dark box's edge,
            displaced 2-3 px by its height, 10-13 px onto a plain belt beside it.

    Returns:
        ``(H, W)`` bool, True where the pixel moved like the belt (or lies outside
        ``region``).
    """
    if left.shape != right_shifted.shape or region.shape != left.shape[:2]:
        raise InputError(f"frames {left.shape}, {right_shifted.shape} and region "
                         f"{region.shape} differ")
    gl = left if left.ndim == 2 else cv2.cvtColor(left, cv2.COLOR_BGR2GRAY)
    gr = right_shifted if right_shifted.ndim == 2 else cv2.cvtColor(right_shifted,
                                                                    cv2.COLOR_BGR2GRAY)
    inside = region.copy()
    inside[:, :2] = False
    if not inside.any():
        return np.ones(region.shape, bool)
    # the two frames share the region, so the normalised convolution's weights too
    weights = _band_pass_weights(region)
    M = np.array([[1.0, 0.0, float(residual_px)], [0.0, 1.0, 0.0]])
    if explained is None:
        gl, gr = _band_pass(gl, weights), _band_pass(gr, weights)
        gr = cv2.warpAffine(gr, M, (gr.shape[1], gr.shape[0]), flags=cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
        difference = gl - gr
    else:
        if explained.shape != region.shape:
            raise InputError(f"explained {explained.shape} and region {region.shape} differ")
        gr = cv2.warpAffine(gr.astype(np.float32), M, (gr.shape[1], gr.shape[0]),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        difference = np.subtract(gl, gr, dtype=np.float32)
        # (and where the sub-pixel shift mixed in the empty columns beyond the region)
        whole = cv2.warpAffine(region.astype(np.float32), M, (gr.shape[1], gr.shape[0]),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        difference[explained | (whole < 0.999) | ~region] = 0.0
        difference = _band_pass(difference, weights)
        inside &= ~explained
        if not inside.any():
            return np.ones(region.shape, bool)
    # (the box filter's running sums leave rounding residues that can be slightly negative)
    rms = np.sqrt(np.maximum(cv2.boxFilter(difference ** 2, -1, (int(window_px),) * 2), 0.0))
    if tolerance_dn is None:
        tolerance_dn = max(4.0, _median_plus_spreads(rms[inside], 6.0))
    differs = (rms > tolerance_dn) & inside
    moves = np.ones(region.shape, bool)
    # the closing and the regions on the differing pixels' box, grown by the closing's reach
    # (dilation then erosion, 4 px each): the same pixels as on the whole frame
    box = mask_box(differs, 2 * (_MOVES_CLOSING_PX // 2))
    if box is None:
        return moves
    differs = differs[box].astype(np.uint8)
    # a texture displaced by a few px differs at its edges and blobs, not everywhere: close
    # the gaps so what did not move like the belt is one solid region
    differs = cv2.morphologyEx(differs, cv2.MORPH_CLOSE, cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (_MOVES_CLOSING_PX, _MOVES_CLOSING_PX))) & inside[box].astype(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(differs, connectivity=8)
    big = stats[:, cv2.CC_STAT_AREA] >= min_area_px
    big[0] = False
    moves[box] = ~big[labels]
    return moves


def _median_plus_spreads(values: np.ndarray, spreads: float) -> float:
    """``median + spreads * 1.4826 * MAD`` of ``values`` (``np.median``'s values: for
    float32 values without NaN by :func:`_median_f32`'s exact selection, 4-5x faster; from
    :data:`_RADIX_MIN_VALUES` values on by :func:`_median_radix_f32`, whose passes over
    continuous values such as these cost less: 1.19 -> 0.67 ms for 700,000 of them; over
    values with few distinct ones, such as quantised heights, they cost more)."""
    if values.dtype == np.float32 and values.size and not np.isnan(values).any():
        select = _median_radix_f32 if values.size >= _RADIX_MIN_VALUES else _median_f32
        median = float(select(values))
        # the same float32 differences as numpy's ``values - median`` (NEP 50)
        mad = float(select(np.abs(values - np.float32(median))))
        return median + spreads * 1.4826 * mad
    median = float(np.median(values))
    return median + spreads * 1.4826 * float(np.median(np.abs(values - median)))


#: the last few regions' :func:`_band_pass_weights` (a pair's region is its frames' overlap,
#: which repeats while the belt's travel per pair stays within a pixel), with its lock
_WEIGHTS_CACHE: OrderedDict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = OrderedDict()
_WEIGHTS_CACHE_SIZE = 2
_WEIGHTS_LOCK = threading.Lock()


def _band_pass_weights(region: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``region`` as float32 and its fine and coarse Gaussian weights of :func:`_band_pass`
    (at least 1e-3), which every frame band-passed over that region shares (read-only
    arrays; the last :data:`_WEIGHTS_CACHE_SIZE` regions' are kept)."""
    key = (region.shape, region.tobytes())
    with _WEIGHTS_LOCK:
        if key in _WEIGHTS_CACHE:
            _WEIGHTS_CACHE.move_to_end(key)
            return _WEIGHTS_CACHE[key]
    m = region.astype(np.float32)
    fine = np.maximum(cv2.GaussianBlur(m, (0, 0), 1.0), np.float32(1e-3))
    coarse = np.maximum(cv2.GaussianBlur(m, (0, 0), 6.0), np.float32(1e-3))
    for a in (m, fine, coarse):
        a.flags.writeable = False
    with _WEIGHTS_LOCK:
        _WEIGHTS_CACHE[key] = (m, fine, coarse)
        while len(_WEIGHTS_CACHE) > _WEIGHTS_CACHE_SIZE:
            _WEIGHTS_CACHE.popitem(last=False)
    return m, fine, coarse


def _band_pass(gray: np.ndarray, weights: tuple[np.ndarray, np.ndarray, np.ndarray]
               ) -> np.ndarray:
    """Difference of Gaussians over a region only (normalised convolution, ``weights`` of
    :func:`_band_pass_weights`), so the empty columns of a shifted frame do not bleed into
    it."""
    m, fine_weight, coarse_weight = weights
    g = np.multiply(gray, m, dtype=np.float32)
    return _band_pass_combine(cv2.GaussianBlur(g, (0, 0), 1.0), fine_weight,
                              cv2.GaussianBlur(g, (0, 0), 6.0), coarse_weight, m)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _band_pass_combine(fine, fine_weight, coarse, coarse_weight, m):  # pragma: no cover - numba
    """``(fine / fine_weight - coarse / coarse_weight) * m`` in one pass (float32, the same
    operations as numpy's)."""
    out = np.empty_like(fine)
    for y in range(fine.shape[0]):
        for x in range(fine.shape[1]):
            out[y, x] = (fine[y, x] / fine_weight[y, x]
                         - coarse[y, x] / coarse_weight[y, x]) * m[y, x]
    return out


#: how far in from an object's outline the belt-consistency test looks, px: the matcher's
#: census window reaches 3 px (7 x 5), and SGM's paths carry a top's disparity up to 3 px
#: further onto the belt beside it (the ring of belt read 4-7 mm high beside a 25 mm box on
#: lab-sd reached 6 px from the box)
RIM_PX = 6
#: the tiny window the hypotheses are compared over, px (a 3 x 3 box of absolute
#: differences: a belt pixel next to the object's edge still has two thirds of its window on
#: the belt)
RIM_WINDOW_PX = 3
#: the re-match of a rim pixel over that window: disparities from this far below the travel
#: ...
RIM_SEARCH_BELOW_PX = 0.5
#: ... to this far above it (or the object's disparity next to it, if less) ...
RIM_SEARCH_ABOVE_PX = 1.5
#: ... in steps of this (4.5 mm at lab-grey-sd's 41 px travel, 2.3 mm at 1280 x 720); the
#: pixel is belt where its difference at the travel is within the belt's own (median) of
#: the least ...
RIM_STEP_PX = 0.25
#: ... and below this many times the belt's own difference (median over the belt beside the
#: objects: compression noise, rendering, vignetting), and the belt's own below its
#: difference at the disparity of the object's core nearest to it (the top it was fattened
#: from)
RIM_BELT_NOISE_FACTOR = 3.0
#: under sensor noise (``noisy``: a dim belt whose texture shows only as it repeats between
#: the frames, :func:`repeating_texture_dn`) the hypotheses are compared over this window,
#: px (a 5 x 5 box: the noise of its mean is 0.6 of a 3 x 3 box's) ...
RIM_NOISY_WINDOW_PX = 5
#: ... and the test is run this many times, each on the outline the last one left (a rim
#: read low a few pixels out, as the noise let the heights grow onto the belt, is the core
#: of the first test: the object rises beside it only once it is taken off)
RIM_NOISY_PASSES = 2


def belt_consistent_rim(left: np.ndarray, right: np.ndarray, travel_px: float,
                        disparity_px: np.ndarray, foreground: np.ndarray, *,
                        px_per_mm: float, belt_distance_mm: float, rim_px: int = RIM_PX,
                        min_piece_px: int = 30, noisy: bool = False) -> np.ndarray:
    """The pixels of the objects' rims that are belt: they look like the earlier frame moved
    by the belt's travel (or were hidden in it by the object), not like the object, and
    their object rises beside them more steeply than a face can.

    In motion stereo the belt beside an object is a stereo pair of its own at exactly the
    travel: ``left(x) = right(x - travel)`` pixel for pixel, while a point of the object moved
    further. The matcher's window (census, SGM's paths) carries an object's disparity a few
    pixels onto the belt beside its edge (foreground fattening). Each pixel within ``rim_px``
    of an outline is matched again over a tiny :data:`RIM_WINDOW_PX` window (mean absolute
    grey difference, the earlier frame sampled bicubically) at disparities from
    :data:`RIM_SEARCH_BELOW_PX` below the travel up to :data:`RIM_SEARCH_ABOVE_PX` above it
    in :data:`RIM_STEP_PX` steps, and at the disparity of the nearest pixel of the object's
    core (the outline eroded by ``rim_px``). It is belt when

    - its difference at the travel is within the belt's own (the median over the belt just
      outside the objects) of its least,
    - its difference at the travel is below :data:`RIM_BELT_NOISE_FACTOR` times the belt's
      own, and by the belt's own below its difference at the core's disparity, and
    - the core stands above the pixel's own height (where its own disparity fits it better
      than the travel, by the belt's own difference; else above the belt) by more than a
      face of
      :data:`~motionstereo.reconstruct.measure.STEEP_FACE_SLOPE` rises over the distance
      between them: a sloping side (a pyramid's base, read a little low by the matcher) is
      not belt however weakly its low parts differ from it.

    Beside an object's upstream edge lies the belt it hid in the earlier frame, as wide as
    its parallax above the belt: no disparity matches it there. A rim pixel whose
    counterpart at the travel the object covered in the earlier frame, which matches neither
    the travel nor the core's disparity and beside which the core rises as steeply, is belt
    too (:func:`_hidden_belt`).

    Only such pixels the outside reaches through others are returned (no hole in an object),
    and no object loses all of itself or is cut in two (one whose rest would fall apart into
    pieces of ``min_piece_px`` or more keeps its outline; smaller crumbs go with its rim).
    Where the earlier frame has no data nothing is proven; on a plain belt the test is void
    (every disparity looks alike): callers use it on textured belts only.

    Under sensor noise (``noisy``) the belt's own difference is the mean of the noise, not
    how far its windows scatter: a dim belt's texture barely lifts the difference at a wrong
    disparity above it (dark mixed-grey-sd: 1.2 DN at the travel, 2.8 at a box's top beside
    it), so a margin of the belt's own difference proved no belt, and the noisy heights the
    matcher grew onto it stayed in the outline (the 220 mm box read 260-268 mm long).
    There the hypotheses are compared over :data:`RIM_NOISY_WINDOW_PX` windows, with the
    robust spread of the belt's own difference as the margin (the first three tests; the
    hidden belt's differences stand that spread thrice above the belt's median), a pixel's
    own disparity counts unless it fits clearly worse than the travel (a sloping base read
    a few mm high is no belt however alike the noise makes both), and the test is run
    :data:`RIM_NOISY_PASSES` times, each on what the last one left.

    Args:
        left: ``(H, W)`` grey (or BGR) later frame of the pair, aligned.
        right: the earlier frame, aligned, the same shape.
        travel_px: the belt's travel between them, px.
        disparity_px: ``(H, W)`` the pair's disparity, px (NaN: none).
        foreground: ``(H, W)`` bool, the objects.
        px_per_mm: aligned pixels per mm on the belt.
        belt_distance_mm: camera centre to belt plane, mm (for the heights of disparities).
        rim_px: how far in from an outline pixels are tested.
        min_piece_px: a piece of an object's rest this large makes the object keep its rim.
        noisy: the frames' sensor noise outweighs the belt's texture (see above).

    Returns:
        ``(H, W)`` bool, the rim pixels that are belt.
    """
    fg = np.asarray(foreground, bool)
    if left.shape[:2] != fg.shape or right.shape != left.shape or disparity_px.shape != fg.shape:
        raise InputError(f"frames {left.shape}, {right.shape}, disparity {disparity_px.shape} "
                         f"and foreground {fg.shape} differ")
    frames = (left, right, float(travel_px), disparity_px)
    out = _belt_rim_pass(frames, fg, px_per_mm=px_per_mm, belt_distance_mm=belt_distance_mm,
                         rim_px=rim_px, min_piece_px=min_piece_px, noisy=noisy)
    for _ in range(1, RIM_NOISY_PASSES if noisy and out.any() else 1):
        more = _belt_rim_pass(frames, fg & ~out, px_per_mm=px_per_mm,
                              belt_distance_mm=belt_distance_mm, rim_px=rim_px,
                              min_piece_px=min_piece_px, noisy=True)
        if not more.any():
            break
        out |= more
    return out


def _belt_rim_pass(frames: tuple[np.ndarray, np.ndarray, float, np.ndarray], fg: np.ndarray,
                   *, px_per_mm: float, belt_distance_mm: float, rim_px: int,
                   min_piece_px: int, noisy: bool) -> np.ndarray:
    """One run of :func:`belt_consistent_rim`'s test on the objects ``fg`` (``frames``:
    the later and earlier frame, the travel and the disparity)."""
    left, right, travel_px, disparity_px = frames
    window_px = RIM_NOISY_WINDOW_PX if noisy else RIM_WINDOW_PX
    out = np.zeros(fg.shape, bool)
    pad = rim_px + window_px + 2
    box = mask_box(fg, pad)
    if box is None or rim_px < 1 or not travel_px > 0:
        return out
    f = fg[box]
    core = eroded(f, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * rim_px + 1,) * 2))
    disparity = np.asarray(disparity_px[box], np.float32)
    source = core & np.isfinite(disparity)
    rim = f & ~core
    if not rim.any() or not source.any():
        return out
    grey_l, grey_r = (g if g.ndim == 2 else cv2.cvtColor(g, cv2.COLOR_BGR2GRAY)
                      for g in (left, right))
    # the belt just outside the objects (3 px), for the belt's own difference
    beside = dilated(f, np.ones((7, 7), np.uint8)) & ~f
    differences = _RimDifferences(grey_l, grey_r, box, rim | beside, window_px=window_px)
    at_core_d, distance_px = _nearest_values(disparity, source)
    at_belt = differences.at(travel_px)
    noise = at_belt[beside & (at_belt < _NO_DATA_DN)]
    if noise.size < 50:
        return out
    noise_dn = float(np.median(noise))
    tolerance = RIM_BELT_NOISE_FACTOR * noise_dn
    # how much better one hypothesis must fit than another: the belt's own difference, under
    # sensor noise how far it scatters
    margin_dn = _robust_spread(noise, noise_dn) if noisy else noise_dn
    least = _least_difference(differences, travel_px,
                              float(np.max(at_core_d[rim])) - travel_px)
    # a pixel's own height counts only where its own disparity explains it better than the
    # travel by the belt's own difference (a top's disparity carried onto the belt does not,
    # nor a few mm read on belt that looks alike at both); under noise unless it fits worse
    at_own = differences.at(np.nan_to_num(disparity, nan=travel_px))
    own_fits = (at_own <= at_belt + margin_dn) if noisy else (at_own + noise_dn < at_belt)
    heights = _Rise(float(belt_distance_mm), travel_px, at_core_d, distance_px / px_per_mm)
    at_core = differences.at(at_core_d)  # no data there: nothing is proven
    with np.errstate(invalid="ignore"):
        belt = (rim & heights.above(np.where(own_fits, disparity, travel_px))
                & (at_belt <= least + margin_dn) & (at_belt <= tolerance)
                & (at_belt + margin_dn < np.where(at_core < _NO_DATA_DN, at_core, 0.0)))
    belt |= rim & _hidden_belt(differences, f & ~belt, at_core_d, disparity, travel_px, beside,
                               heights.above(travel_px), noisy=noisy)
    out[box] = _without_splitting(f, _reached_from_outside(belt, f), min_piece_px)
    return out


@dataclass(frozen=True)
class _Rise:
    """The core next to each rim pixel (its disparity, and how far it is, mm) against a
    steep face (:func:`belt_consistent_rim`)."""

    belt_distance_mm: float
    travel_px: float
    core_d: np.ndarray
    distance_mm: np.ndarray

    def above(self, d: float | np.ndarray) -> np.ndarray:
        """Where the core stands above a pixel at disparity ``d`` (NaN: the belt) by more
        than a :data:`~motionstereo.reconstruct.measure.STEEP_FACE_SLOPE` face rises."""
        z, t = self.belt_distance_mm, self.travel_px
        own_mm = np.nan_to_num(z * (1.0 - t / np.asarray(d, np.float64)), nan=0.0)
        return z * (1.0 - t / self.core_d) - own_mm > STEEP_FACE_SLOPE * self.distance_mm


def _nearest_values(values: np.ndarray, source: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``values`` of the ``source`` pixel nearest to each pixel, and how far it is (px)."""
    distance_px, nearest = cv2.distanceTransformWithLabels(
        (~source).astype(np.uint8), cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_PIXEL)
    by_label = np.zeros(int(nearest.max()) + 1, np.float32)
    by_label[nearest[source]] = values[source]
    return by_label[nearest], distance_px


def _reached_from_outside(belt: np.ndarray, objects: np.ndarray) -> np.ndarray:
    """The pixels of ``belt`` (inside ``objects``) that the outside reaches through others
    of it (8-connected): no hole is bored into an object."""
    n, parts = cv2.connectedComponents((belt | ~objects).astype(np.uint8), connectivity=8)
    outside = np.zeros(n, bool)
    outside[np.unique(parts[~objects])] = True
    outside[0] = False
    return belt & outside[parts]


def _robust_spread(values: np.ndarray, median: float) -> float:
    """1.4826 times the median absolute deviation of ``values`` from their ``median``."""
    return 1.4826 * float(np.median(np.abs(values - median)))


def _hidden_belt(differences: _RimDifferences, objects: np.ndarray, core_d: np.ndarray,
                 own_d: np.ndarray, travel_px: float, beside: np.ndarray, rises: np.ndarray,
                 *, noisy: bool = False) -> np.ndarray:
    """The belt an object hid in the earlier frame (upstream of it, as wide as its parallax
    above the belt): pixels whose counterpart at the travel the ``objects`` (what is left of
    them) covered in the earlier frame (the object at ``x + core_d - travel``, at the
    disparity ``core_d`` of the core next to it, moved onto ``x - travel``), which match
    neither the travel, ``core_d`` nor their own disparity ``own_d`` (a steep side read
    right matches that) (over the better of a column and a row of the differences' window:
    a square window by the object's upstream edge would hold the object), and beside which
    the object ``rises`` more steeply than a face. Each match fails by more than
    :data:`RIM_BELT_NOISE_FACTOR` times the belt's own difference (median over ``beside``),
    under sensor noise (``noisy``) by that many robust spreads of it above its median."""
    ys, xs = (a.astype(np.float32) for a in np.mgrid[0:objects.shape[0], 0:objects.shape[1]])
    xs += np.maximum(core_d - travel_px, 0.0)
    covered = cv2.remap(objects.astype(np.uint8), xs, ys,
                        cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0).astype(bool)
    at_belt = differences.at(travel_px, line=True)
    noise = at_belt[beside & (at_belt < _NO_DATA_DN)]
    if noise.size < 50:
        return np.zeros(objects.shape, bool)
    median = float(np.median(noise))
    tolerance = (median + RIM_BELT_NOISE_FACTOR * _robust_spread(noise, median) if noisy
                 else RIM_BELT_NOISE_FACTOR * median)
    at_core = differences.at(core_d, line=True)
    at_own = differences.at(np.nan_to_num(own_d, nan=travel_px), line=True)
    no_data = _NO_DATA_DN / differences.window_px  # one pixel without data in the line
    seen = at_belt < no_data  # the earlier frame has data there
    for at in (at_core, at_own):  # ... nor where the earlier frame does not show them
        seen &= at < no_data
    return (covered & rises & seen & (at_belt > tolerance) & (at_core > tolerance)
            & (at_own > tolerance))


def _least_difference(differences: _RimDifferences, travel_px: float, above_px: float
                      ) -> np.ndarray:
    """Each pixel's least difference over the disparities from :data:`RIM_SEARCH_BELOW_PX`
    below the travel to ``above_px`` above it (at most :data:`RIM_SEARCH_ABOVE_PX`), in
    :data:`RIM_STEP_PX` steps."""
    top = min(max(above_px, RIM_STEP_PX), RIM_SEARCH_ABOVE_PX)
    if not differences.left.size:
        return differences.at(travel_px)
    # the least over the tiles' own pixels, put back in the box once (every step puts
    # them in the same places, and _NO_DATA_DN beyond: the same values as the least of
    # each step's whole box, with a fraction of the work)
    least = None
    for step in np.arange(-RIM_SEARCH_BELOW_PX, top + 1e-6, RIM_STEP_PX):
        own = differences.own(travel_px + float(step))
        least = own if least is None else np.minimum(least, own, out=least)
    return differences.back_own(least)


#: the difference given to a pixel whose counterpart the earlier frame does not show, DN
_NO_DATA_DN = 1e4
#: the rim test samples the earlier frame at its box pixels in rows of this many (cv2.remap
#: takes images below 32767 px a side)
_SAMPLE_ROW_PX = 1024
#: the rim test's tiles, px (each is computed with the reach of its windows around it: a
#: window's mean, then the best of the windows holding a pixel, ``window - 1`` px)
_TILE_PX = 8


class _RimDifferences:
    """The mean absolute difference of a box of the later frame and the earlier frame
    sampled at ``x - d`` (bicubic), over the best ``window_px`` square (default
    :data:`RIM_WINDOW_PX`) that holds each pixel; where the earlier frame has no data the
    difference is huge.

    Only the tiles of :data:`_TILE_PX` square that hold a pixel of ``band`` (``(h, w)`` bool
    of the box: an object's rim and the belt just outside it) are computed, side by side in
    one image with ``window_px - 1`` px of their surroundings (the windows' reach): an
    object's inside costs nothing. Pixels in no tile read :data:`_NO_DATA_DN`."""

    def __init__(self, left: np.ndarray, right: np.ndarray, box: tuple[slice, slice],
                 band: np.ndarray, *, window_px: int = RIM_WINDOW_PX) -> None:
        rows, cols = box
        self.box = box
        self.window_px = int(window_px)
        self.shape = (rows.stop - rows.start, cols.stop - cols.start)
        self.right = right.astype(np.float32)
        t, halo = _TILE_PX, self.window_px - 1
        th, tw = -(-self.shape[0] // t), -(-self.shape[1] // t)
        padded = np.zeros((th * t, tw * t), bool)
        padded[:self.shape[0], :self.shape[1]] = band
        used = np.flatnonzero(padded.reshape(th, t, tw, t).any(axis=(1, 3)))
        ty, tx = used // tw, used % tw
        side = t + 2 * halo
        n = used.size
        offsets = np.arange(side) - halo
        # each tile's pixels with their halo, box coordinates (clamped to the box), stacked
        # (tile k is rows k * side ... (k + 1) * side - 1)
        by = np.clip(ty[:, None] * t + offsets[None, :], 0, self.shape[0] - 1)
        bx = np.clip(tx[:, None] * t + offsets[None, :], 0, self.shape[1] - 1)
        self.by = np.broadcast_to(by[:, :, None], (n, side, side)).reshape(-1, side)
        self.bx = np.broadcast_to(bx[:, None, :], (n, side, side)).reshape(-1, side)
        self.stacked_index = (self.by * self.shape[1] + self.bx).ravel()
        # a stacked pixel's difference depends on its box pixel alone, and the tiles' halos
        # overlap (a box pixel is in up to four tiles): each box pixel is sampled once (in
        # rows of _SAMPLE_ROW_PX, the last one padded with its last pixel: cv2.remap samples
        # each pixel alone, whatever the layout) and the stacked tiles are gathered from those
        # (np.unique's sorted pixels and inverse, by marking them in the box)
        marked = np.zeros(self.shape[0] * self.shape[1], bool)
        marked[self.stacked_index] = True
        unique = np.flatnonzero(marked)
        rank = np.zeros(marked.size, np.int32)
        rank[unique] = np.arange(unique.size, dtype=np.int32)
        self.gather = rank[self.stacked_index]
        width = max(1, min(unique.size, _SAMPLE_ROW_PX))
        self.pixels = np.full(-(-unique.size // width) * width, unique[-1] if unique.size else 0)
        self.pixels[:unique.size] = unique
        uy, ux = (a.reshape(-1, width) for a in np.divmod(self.pixels, self.shape[1]))
        self.ys = (uy + rows.start).astype(np.float32)
        self.xs = (ux + cols.start).astype(np.float32)
        self.left = left[uy + rows.start, ux + cols.start].astype(np.float32)
        # the tiles' own pixels, and where they go back to in the box (inside it)
        inner = np.zeros((side, side), bool)
        inner[halo:halo + t, halo:halo + t] = True
        self.inner = np.tile(inner, (n, 1))
        iy = np.broadcast_to((ty[:, None] * t + np.arange(t))[:, :, None], (n, t, t))
        ix = np.broadcast_to((tx[:, None] * t + np.arange(t))[:, None, :], (n, t, t))
        keep = ((iy < self.shape[0]) & (ix < self.shape[1])).reshape(-1)
        self.source = np.flatnonzero(self.inner.ravel())[keep]
        self.target = (iy.reshape(-1) * self.shape[1] + ix.reshape(-1))[keep]

    def _sampled(self, d: float | np.ndarray) -> np.ndarray | float:
        """``d`` (a number, or ``(h, w)`` of the box) at the sampled box pixels."""
        if np.isscalar(d):
            return d
        return np.asarray(d, np.float32).ravel().take(self.pixels).reshape(self.xs.shape)

    def _back(self, stacked: np.ndarray) -> np.ndarray:
        """The stacked tiles' own pixels put back in the box (:data:`_NO_DATA_DN` beyond)."""
        return self.back_own(stacked.ravel().take(self.source))

    def back_own(self, own: np.ndarray) -> np.ndarray:
        """The tiles' own pixels (:meth:`own`'s order) put back in the box
        (:data:`_NO_DATA_DN` beyond)."""
        out = np.full(self.shape[0] * self.shape[1], _NO_DATA_DN, np.float32)
        out[self.target] = own
        return out.reshape(self.shape)

    def own(self, d: float | np.ndarray) -> np.ndarray:
        """:meth:`at` ``d`` at the tiles' own pixels only (1-D, in the order
        :meth:`back_own` puts them back in the box; there are some)."""
        return self._stacked(d).ravel().take(self.source)

    def at(self, d: float | np.ndarray, *, line: bool = False) -> np.ndarray:
        """The differences at disparities ``d`` (px, a number or ``(h, w)`` of the box);
        ``line``: over the better of the pixel's own column and row of the window's side
        instead (a line along an edge lies on one side of it)."""
        if not self.left.size:
            return np.full(self.shape, _NO_DATA_DN, np.float32)
        return self._back(self._stacked(d, line=line))

    def _stacked(self, d: float | np.ndarray, *, line: bool = False) -> np.ndarray:
        """:meth:`at` on the stacked tiles with their halos (the tiles' own pixels not yet
        put back in the box)."""
        map_x = (self.xs - self._sampled(d)).astype(np.float32)
        sampled = cv2.remap(self.right, map_x, self.ys, cv2.INTER_CUBIC,
                            borderMode=cv2.BORDER_REPLICATE)
        per_pixel = np.abs(self.left - sampled.astype(np.float32))
        # beyond the earlier frame (the cubic's support) counts as a difference no belt shows
        per_pixel[(map_x < 1.0) | (map_x > self.right.shape[1] - 3.0)] = _NO_DATA_DN
        difference = per_pixel.ravel().take(self.gather).reshape(self.by.shape)
        if line:
            return np.minimum(*(
                cv2.boxFilter(difference, -1, k, borderType=cv2.BORDER_REPLICATE)
                for k in ((1, self.window_px), (self.window_px, 1))))
        k = (self.window_px, self.window_px)
        mean = cv2.boxFilter(difference, -1, k, borderType=cv2.BORDER_REPLICATE)
        # the best of the windows that hold the pixel (shiftable windows: a belt pixel next
        # to an object's edge is judged on a window that lies on the belt)
        return cv2.erode(mean, np.ones(k, np.uint8), borderType=cv2.BORDER_REPLICATE)


def _without_splitting(objects: np.ndarray, belt: np.ndarray, min_piece_px: int) -> np.ndarray:
    """``belt`` less the rims of the objects it would empty or cut in two (pieces of their
    rest of ``min_piece_px`` or more besides the largest); crumbs smaller than that are
    added to it."""
    if not belt.any():
        return belt
    n, labels = cv2.connectedComponents(objects.astype(np.uint8), connectivity=8)
    rest = objects & ~belt
    m, pieces, stats, _ = cv2.connectedComponentsWithStats(rest.astype(np.uint8),
                                                           connectivity=8)
    area = stats[:, cv2.CC_STAT_AREA].astype(np.int64)
    area[0] = 0
    # per object: its largest piece, and whether another piece is no crumb
    owner = np.zeros(m, np.int64)
    owner[pieces[rest]] = labels[rest]
    largest = np.zeros(n, np.int64)
    np.maximum.at(largest, owner[1:], area[1:])
    big = np.zeros(n, np.int64)
    np.add.at(big, owner[1:], (area[1:] >= min_piece_px).astype(np.int64))
    keep_rim = (largest == 0) | (big > 1)
    keep_rim[0] = False
    crumbs = np.zeros(m, bool)
    crumbs[1:] = area[1:] < np.maximum(min_piece_px, 1)
    crumbs[1:] &= area[1:] < largest[owner[1:]]
    out = belt & ~keep_rim[labels]
    out |= crumbs[pieces] & rest & ~keep_rim[labels]
    return out
