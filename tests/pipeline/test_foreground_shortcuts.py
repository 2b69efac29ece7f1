"""The foreground's shortcuts (issue 18) give exactly what the plain computations give.

The height noise's medians come from an exact histogram selection instead of ``np.median``;
``fill_holes``, ``geometric_foreground`` and the fill of the pixels next to the earlier
frame's edge work on their mask's box instead of the whole frame, and a window of a sub-pixel
shifted pair is warped from that window's rows only. Each is checked against the plain
computation (``np.median``, SciPy's hole filling, the whole-frame foreground, a per-pixel
fill, the whole pair's warp) on data that exercise their edges: ties, outliers, infinities,
even and odd counts, masks touching the frame's border.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage

from motionstereo.pipeline import foreground as fg_mod
from motionstereo.pipeline.foreground import (
    _median_f32,
    _median_radix_f32,
    _select_two_f32,
    belt_texture_std_dn,
    fill_holes,
    geometric_foreground,
    height_noise_mm,
)
from motionstereo.pipeline.monocular import _fill_from_the_right
from motionstereo.pipeline.preprocess import painted_with, prepare_pair


def _noise_by_numpy(height_mm: np.ndarray, region: np.ndarray) -> float:
    values = height_mm[region & np.isfinite(height_mm)]
    if values.size < 100:
        return 0.0
    med = np.median(values)
    return float(1.4826 * np.median(np.abs(values - med)))


def _heights(kind: str, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    if kind == "normal":
        out = rng.normal(0.0, 0.8, shape)
    elif kind == "ties":
        out = rng.integers(-3, 4, shape).astype(float)
    elif kind == "outlier":
        out = np.where(rng.random(shape) < 0.01, 1e30, rng.normal(0.0, 1.0, shape))
    elif kind == "constant":
        out = np.full(shape, 2.5)
    elif kind == "cauchy":
        out = 5.0 * rng.standard_cauchy(shape)
    else:
        out = 3.0 + rng.normal(0.0, 1e-6, shape)
    return out.astype(np.float32)


@pytest.mark.parametrize("kind", ["normal", "ties", "outlier", "constant", "cauchy", "tiny"])
def test_height_noise_is_numpys_median_of_absolute_deviations(kind: str) -> None:
    rng = np.random.default_rng(["normal", "ties", "outlier", "constant", "cauchy",
                                 "tiny"].index(kind))
    for _ in range(25):
        shape = tuple(rng.integers(8, 160, 2))
        heights = _heights(kind, rng, shape)
        heights[rng.random(shape) < 0.1] = np.nan
        heights[rng.random(shape) < 0.02] = np.inf
        region = rng.random(shape) < rng.uniform(0.05, 1.0)
        assert height_noise_mm(heights, region) == _noise_by_numpy(heights, region)


@pytest.mark.parametrize("kind", ["normal", "ties", "outlier", "constant", "cauchy", "tiny"])
def test_two_middle_values_in_one_selection_are_the_sorted_ones(kind: str) -> None:
    """``_select_two_f32`` (both middle values of an even count at once) against a sort: at
    every rank near the middle and at the ends, counts small (sorted) and large (narrowed by
    histograms; the two values in one bin or in neighbouring or distant bins)."""
    rng = np.random.default_rng(11 + ["normal", "ties", "outlier", "constant", "cauchy",
                                      "tiny"].index(kind))
    straddled = 0
    for n in (2, 3, 2048, 2049, 5000, 60_001, 250_000):
        values = _heights(kind, rng, (n,))
        values[~np.isfinite(values)] = 0.0
        ordered = np.sort(values)
        for k in sorted({0, n // 2 - 1, n // 2, n - 2, *rng.integers(0, n - 1, 4).tolist()}):
            k = min(max(k, 0), n - 2)
            first, second = _select_two_f32(values, k)
            assert (first, second) == (ordered[k], ordered[k + 1])
            straddled += ordered[k] != ordered[k + 1]
        assert _median_f32(values) == np.median(values)
    assert straddled > 0 or kind == "constant"


@pytest.mark.parametrize("kind", ["normal", "ties", "outlier", "constant", "cauchy", "tiny"])
def test_the_radix_median_is_numpys(kind: str) -> None:
    """``_median_radix_f32`` (the medians of many values by their bits' histograms) equals
    ``np.median``: odd and even counts, the two middle values equal, in one upper-bits bin
    (neighbouring floats), in the next bin that holds any after empty ones, negative and
    positive, -0.0 beside 0.0 (the same number)."""
    rng = np.random.default_rng(31 + ["normal", "ties", "outlier", "constant", "cauchy",
                                      "tiny"].index(kind))
    for n in (1, 2, 3, 1000, 65_536, 65_537, 200_000):
        values = _heights(kind, rng, (n,))
        values[~np.isfinite(values)] = 0.0
        assert _median_radix_f32(values.copy()) == np.median(values)
    half = 40_000
    one = np.float32(1.0)
    cases = [np.r_[np.full(half, 1.0), np.full(half, 1000.0)],  # distant bins, gaps between
             np.r_[np.full(half, -7.5), np.full(half, 3.25)],  # across the sign
             np.r_[np.full(half, one), np.full(half, np.nextafter(one, np.float32(2)))],
             np.r_[np.full(half, one), np.full(half - 1, 5.0), [one + np.float32(2 ** -10)]],
             np.r_[np.full(half, -0.0), np.full(half + 1, 0.0), np.full(half, 1e-40)]]
    for values in cases:
        values = rng.permutation(values.astype(np.float32))
        assert _median_radix_f32(values.copy()) == np.median(values)
        assert _median_radix_f32(values[:-1].copy()) == np.median(values[:-1])


@pytest.mark.parametrize("kind", ["normal", "ties", "cauchy"])
def test_height_noise_of_many_heights_is_numpys(kind: str) -> None:
    """The height noise of regions of :data:`_RADIX_MIN_VALUES` heights or more (the radix
    medians) and just fewer (the histogram selections) equals numpy's."""
    rng = np.random.default_rng(["normal", "ties", "cauchy"].index(kind))
    heights = _heights(kind, rng, (300, 400))
    heights[rng.random(heights.shape) < 0.05] = np.nan
    finite = np.isfinite(heights)
    order = np.flatnonzero(finite.ravel())
    for count in (fg_mod._RADIX_MIN_VALUES - 1, fg_mod._RADIX_MIN_VALUES, order.size):
        region = np.zeros(heights.size, bool)
        region[order[:count]] = True
        region = region.reshape(heights.shape)
        region |= ~finite  # NaN heights in the region do not count
        assert height_noise_mm(heights, region) == _noise_by_numpy(heights, region)


def test_belt_texture_is_numpys_median() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        shape = tuple(rng.integers(6, 200, 2))
        grey = rng.integers(0, 256, shape).astype(np.uint8)
        belt = rng.random(shape) < rng.uniform(0.1, 1.0)
        g = np.ascontiguousarray(grey[::2, ::2], np.float32)
        m = belt[::2, ::2]
        mean = cv2.boxFilter(g, -1, (4, 4))
        sq = cv2.boxFilter(g * g, -1, (4, 4))
        std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
        expected = float(np.median(std[m])) if m.any() else 0.0
        assert belt_texture_std_dn(grey, belt) == expected


def test_fill_holes_is_scipys_on_masks_anywhere_in_the_frame() -> None:
    rng = np.random.default_rng(3)
    for _ in range(60):
        shape = tuple(rng.integers(5, 90, 2))
        mask = ndimage.binary_dilation(rng.random(shape) < 0.04, iterations=2)
        if rng.random() < 0.3:  # rings, some cut by the frame's border
            y, x = np.ogrid[: shape[0], : shape[1]]
            cy, cx = rng.integers(0, shape[0]), rng.integers(0, shape[1])
            r = np.hypot(y - cy, x - cx)
            mask |= (r > 4) & (r < 7)
        assert np.array_equal(fill_holes(mask), ndimage.binary_fill_holes(mask))
    assert not fill_holes(np.zeros((5, 5), bool)).any()


def test_geometric_foreground_of_a_small_region_is_the_whole_frames() -> None:
    """A region in one corner (the box path) against the same region plus two belt pixels
    at the far corners (box = whole frame, the plain path): the same objects."""
    rng = np.random.default_rng(11)
    h, w = 240, 320
    heights = rng.normal(0.0, 0.5, (h, w)).astype(np.float32)
    y, x = np.ogrid[:h, :w]
    heights += np.where(np.hypot(y - 40, x - 50) < 18, 30.0, 0.0).astype(np.float32)
    heights += np.where(np.hypot(y - 95, x - 90) < 9, 12.0, 0.0).astype(np.float32)
    heights[60:63, 20:25] = np.nan
    region = (y < 130) & (x < 150) & (np.hypot(y - 70, x - 150) > 20)
    wide = region.copy()
    wide[h - 1, w - 1] = wide[0, w - 1] = wide[h - 1, 0] = True
    heights[h - 1, w - 1] = heights[0, w - 1] = heights[h - 1, 0] = 0.0
    for noise in (None, 0.7):
        small, n_small = geometric_foreground(heights, region, px_per_mm=1.0, noise_mm=noise)
        whole, _ = geometric_foreground(heights, wide, px_per_mm=1.0,
                                        noise_mm=n_small if noise is None else noise)
        assert small.any() and np.array_equal(small, whole & region)
        assert not (whole & ~region).any()
    empty, noise = geometric_foreground(heights, np.zeros((h, w), bool), px_per_mm=1.0)
    assert not empty.any() and noise == 0.0


def test_painted_with_is_numpys_where_on_windows_of_frames() -> None:
    rng = np.random.default_rng(5)
    for channels in ((), (3,)):
        for _ in range(30):
            h, w = (int(v) for v in rng.integers(1, 80, 2))
            frame = rng.integers(0, 256, (100, 100, *channels)).astype(np.uint8)
            texture = rng.integers(0, 256, (120, 120, *channels)).astype(np.uint8)
            image, tex = frame[3 : 3 + h, 5 : 5 + w], texture[1 : 1 + h, 2 : 2 + w]
            mask = (rng.random((200, 200)) < rng.random())[::2, ::2][:h, :w]
            expected = np.where(mask[:, :, None] if channels else mask, tex, image)
            out = painted_with(image, tex, mask)
            assert np.array_equal(out, expected) and not np.shares_memory(out, frame)


def test_a_window_of_a_subpixel_shifted_pair_is_that_part_of_the_whole() -> None:
    # the window's right frame is warped from its rows and the columns up to its end only
    rng = np.random.default_rng(6)
    for trial in range(40):
        h, w = (int(v) for v in rng.integers(20, 140, 2))
        shape = (h, w, 3) if trial % 2 else (h, w)
        left, right = (cv2.GaussianBlur(rng.integers(0, 256, shape).astype(np.uint8),
                                        (0, 0), 1.5) for _ in range(2))
        fg = [rng.random((h, w)) < 0.3 for _ in range(2)]
        travel = float(rng.uniform(0.02, min(w - 2, 30)))
        y0, x0 = int(rng.integers(0, h - 1)), int(rng.integers(0, w - 1))
        y1, x1 = int(rng.integers(y0 + 1, h + 1)), int(rng.integers(x0 + 1, w + 1))
        if trial < 4:  # windows reaching the frame's last columns and rows
            y1, x1 = h, w
        window = (slice(y0, y1), slice(x0, x1))
        whole = prepare_pair(left, right, *fg, travel, paint_belt=False, subpixel=True)
        part = prepare_pair(left, right, *fg, travel, paint_belt=False, subpixel=True,
                            window=window)
        assert np.array_equal(part.right, whole.right[window])
        assert np.array_equal(part.left, whole.left[window])
        assert np.array_equal(part.right_valid, whole.right_valid[window])
        assert part.disparity_offset_px == whole.disparity_offset_px == travel


def _fill_by_pixels(disparity: np.ndarray, holes: np.ndarray, reach_px: int) -> np.ndarray:
    out = disparity.copy()
    w = disparity.shape[1]
    for y, x in zip(*np.nonzero(holes), strict=True):
        out[y, x] = np.nan
        for k in range(1, reach_px + 1):
            if x + k < w and not holes[y, x + k] and np.isfinite(disparity[y, x + k]):
                out[y, x] = disparity[y, x + k]
                break
    return out


def test_filling_from_the_right_takes_the_nearest_measured_pixel_within_reach() -> None:
    # the fill works on the holes' box: holes anywhere, up to the frame's last column
    rng = np.random.default_rng(7)
    for trial in range(60):
        h, w = (int(v) for v in rng.integers(1, 60, 2))
        disparity = rng.normal(20.0, 3.0, (h, w))
        disparity[rng.random((h, w)) < 0.2] = np.nan
        holes = np.zeros((h, w), bool)
        if trial:
            y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
            holes[y0 : y0 + int(rng.integers(1, 9)), x0 : x0 + int(rng.integers(1, 12))] = (
                rng.random() < 0.8)
            holes |= rng.random((h, w)) < 0.02 * (trial % 3)
        reach = int(rng.integers(1, 10))
        expected = _fill_by_pixels(disparity, holes, reach)
        _fill_from_the_right(disparity, holes, reach_px=reach)
        assert np.array_equal(disparity, expected, equal_nan=True)
