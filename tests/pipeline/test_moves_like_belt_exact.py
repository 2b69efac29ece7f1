"""``moves_like_belt``'s shortcuts (shared, cached band-pass weights; the median by exact
selection; the closing and the regions on the differing pixels' box) give exactly what the
whole-frame computation gives."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.pipeline import foreground
from motionstereo.pipeline.foreground import moves_like_belt


def _whole_frame_band_pass(gray: np.ndarray, region: np.ndarray) -> np.ndarray:
    m = region.astype(np.float32)
    g = gray.astype(np.float32) * m
    weight = np.maximum(cv2.GaussianBlur(m, (0, 0), 1.0), 1e-3)
    fine = cv2.GaussianBlur(g, (0, 0), 1.0) / weight
    coarse = cv2.GaussianBlur(g, (0, 0), 6.0) / np.maximum(cv2.GaussianBlur(m, (0, 0), 6.0),
                                                           1e-3)
    return (fine - coarse) * m


def _whole_frame_moves(left: np.ndarray, right: np.ndarray, residual_px: float,
                       region: np.ndarray, min_area_px: int = 30) -> np.ndarray:
    """The test as it was written first: every step on the whole frame, numpy's medians."""
    gl = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY)
    gr = cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    inside = region.copy()
    inside[:, :2] = False
    gl, gr = _whole_frame_band_pass(gl, region), _whole_frame_band_pass(gr, region)
    M = np.array([[1.0, 0.0, float(residual_px)], [0.0, 1.0, 0.0]])
    gr = cv2.warpAffine(gr, M, (gr.shape[1], gr.shape[0]), flags=cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE)
    rms = np.sqrt(cv2.boxFilter((gl - gr) ** 2, -1, (5, 5)))
    values = rms[inside]
    median = float(np.median(values))
    tolerance = max(4.0, median + 6.0 * 1.4826 * float(np.median(np.abs(values - median))))
    differs = ((rms > tolerance) & inside).astype(np.uint8)
    differs = cv2.morphologyEx(differs, cv2.MORPH_CLOSE, cv2.getStructuringElement(
        cv2.MORPH_ELLIPSE, (9, 9))) & inside.astype(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(differs, connectivity=8)
    big = stats[:, cv2.CC_STAT_AREA] >= min_area_px
    big[0] = False
    return ~big[labels]


def _pair(rng: np.random.Generator, shift: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A textured belt and, in the later frame, textured patches that moved on their own:
    one in the middle, one at the frame's right edge, one on the region's first columns,
    one a few px apart from another (the closing joins them)."""
    h, w = 90, 200
    belt = cv2.GaussianBlur(rng.uniform(80, 200, (h, w + 40)), (0, 0), 2.0)
    right = belt[:, 20:20 + w]
    left = belt[:, 20 - shift:20 - shift + w].copy()
    for y, x, ph, pw in ((30, 90, 20, 25), (60, w - 15, 25, 15), (10, shift, 15, 12),
                         (40, 122, 10, 6)):
        left[y:y + ph, x:x + pw] = rng.uniform(0, 255, (ph, pw))
    right_shifted = np.zeros_like(right)
    right_shifted[:, shift:] = right[:, :w - shift]
    region = np.zeros((h, w), bool)
    region[5:h - 3, shift:] = True
    return (np.repeat(left[..., None], 3, axis=2).astype(np.uint8),
            np.repeat(right_shifted[..., None], 3, axis=2).astype(np.uint8), region)


def test_moves_like_belt_equals_the_whole_frame_computation() -> None:
    rng = np.random.default_rng(3)
    foreground._WEIGHTS_CACHE.clear()
    # the same region twice (the second reads the kept weights), then others
    for shift in (12, 12, 17, 12, 9):
        left, right, region = _pair(rng, shift)
        residual = float(rng.uniform(0, 1))
        expected = _whole_frame_moves(left, right, residual, region)
        assert (~expected[region]).sum() > 500  # the patches differ
        np.testing.assert_array_equal(moves_like_belt(left, right, residual, region), expected)
    assert len(foreground._WEIGHTS_CACHE) == foreground._WEIGHTS_CACHE_SIZE


def test_moves_like_belt_of_a_belt_that_moved_alike_is_all_belt() -> None:
    rng = np.random.default_rng(4)
    left, _, region = _pair(rng, 10)
    np.testing.assert_array_equal(_whole_frame_moves(left, left, 0.0, region), True)
    np.testing.assert_array_equal(moves_like_belt(left, left, 0.0, region), True)


@pytest.mark.parametrize("n", [1, 2, 5000, 5001, 65_535, 65_536, 200_000])
def test_median_plus_spreads_is_numpys(n: int) -> None:
    rng = np.random.default_rng(n)
    values = rng.gamma(2.0, 1.0, n).astype(np.float32)
    rounded = np.round(values, 1)  # many ties
    for v in (values, rounded):
        median = float(np.median(v))
        expected = median + 6.0 * 1.4826 * float(np.median(np.abs(v - median)))
        assert foreground._median_plus_spreads(v, 6.0) == expected
    with_nan = values.copy()
    with_nan[n // 2] = np.nan
    assert np.isnan(foreground._median_plus_spreads(with_nan, 6.0))
