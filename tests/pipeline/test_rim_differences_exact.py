"""The rim test's differences (``foreground._RimDifferences``) are exactly the tiles'.

``_RimDifferences`` computes only the tiles around an object's rim (each with its windows'
halo), each box pixel sampled once and the tiles' overlapping halos gathered from those
samples: it must give the same float32 numbers as the tiles sampled one by one, stacked
(the computation before the samples were shared, written out here: the earlier frame sampled
bicubically at ``x - d``, the absolute difference, no data beyond the earlier frame, the
window's mean and the best window holding the pixel, or the better of a column and a row),
at a scalar disparity and at a disparity per pixel, for both windows; and, where no window
reaches a pixel without data, the whole box's numbers (float32 rounding of the running sums
aside).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.pipeline import foreground as fg_mod
from motionstereo.pipeline.foreground import _NO_DATA_DN, _RimDifferences


def _finish(difference: np.ndarray, window_px: int, line: bool) -> np.ndarray:
    """The window's mean and the best window holding each pixel (or the better line)."""
    if line:
        return np.minimum(*(cv2.boxFilter(difference, -1, k, borderType=cv2.BORDER_REPLICATE)
                            for k in ((1, window_px), (window_px, 1))))
    k = (window_px, window_px)
    mean = cv2.boxFilter(difference, -1, k, borderType=cv2.BORDER_REPLICATE)
    return cv2.erode(mean, np.ones(k, np.uint8), borderType=cv2.BORDER_REPLICATE)


def _sampled_difference(left: np.ndarray, right: np.ndarray, ys: np.ndarray, xs: np.ndarray,
                        d: float | np.ndarray) -> np.ndarray:
    """The absolute difference of ``left`` at ``(ys, xs)`` and ``right`` at ``x - d``."""
    map_x = (xs.astype(np.float32) - d).astype(np.float32)
    sampled = cv2.remap(right.astype(np.float32), map_x, ys.astype(np.float32),
                        cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    difference = np.abs(left[ys, xs].astype(np.float32) - sampled)
    difference[(map_x < 1.0) | (map_x > right.shape[1] - 3.0)] = _NO_DATA_DN
    return difference


def _stacked_tiles(left: np.ndarray, right: np.ndarray, box: tuple[slice, slice],
                   band: np.ndarray, d: float | np.ndarray, window_px: int, line: bool
                   ) -> np.ndarray:
    """The band's tiles sampled one by one, stacked, and put back in the box."""
    rows, cols = box
    h, w = band.shape
    t, halo = fg_mod._TILE_PX, window_px - 1
    side = t + 2 * halo
    out = np.full((h, w), _NO_DATA_DN, np.float32)
    tiles = [(ty, tx) for ty in range(0, h, t) for tx in range(0, w, t)
             if band[ty:ty + t, tx:tx + t].any()]
    by = np.concatenate([np.clip(ty + np.arange(side) - halo, 0, h - 1) for ty, _ in tiles])
    bx = np.stack([np.clip(tx + np.arange(side) - halo, 0, w - 1) for _, tx in tiles])
    by_img = np.broadcast_to(by[:, None], (by.size, side))
    bx_img = np.repeat(bx, side, axis=0)
    dd = d if np.isscalar(d) else np.asarray(d, np.float32)[by_img, bx_img]
    stacked = _finish(_sampled_difference(left, right, by_img + rows.start,
                                          bx_img + cols.start, dd), window_px, line)
    for k, (ty, tx) in enumerate(tiles):
        inner = stacked[k * side + halo:k * side + halo + t, halo:halo + t]
        part = out[ty:ty + t, tx:tx + t]
        part[...] = inner[:part.shape[0], :part.shape[1]]
    return out


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two textured frames (the later one the earlier moved by 7.3 px) and a ring band."""
    h, w = 90, 160
    right = cv2.GaussianBlur(rng.integers(0, 256, (h, w)).astype(np.float32), (0, 0), 1.2)
    m = np.float32([[1, 0, 7.3], [0, 1, 0]])
    left = cv2.warpAffine(right, m, (w, h), flags=cv2.INTER_CUBIC)
    left = np.clip(left + rng.normal(0, 2, (h, w)), 0, 255).astype(np.uint8)
    right = np.clip(right, 0, 255).astype(np.uint8)
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(yy - 40, xx - 75)
    band = (r > 18) & (r < 27)
    band[:, :3] |= True  # reaches the frame's left edge (no data in the earlier frame)
    return left, right, band


@pytest.mark.parametrize("window_px", [3, 5])
@pytest.mark.parametrize("box", [(slice(0, 90), slice(0, 160)), (slice(9, 77), slice(0, 117)),
                                 (slice(5, 85), slice(30, 150))])
def test_differences_equal_the_tiles(window_px: int, box: tuple[slice, slice]) -> None:
    rng = np.random.default_rng(7)
    left, right, band_full = _scene(rng)
    band = band_full[box]
    differences = _RimDifferences(left, right, box, band, window_px=window_px)
    per_pixel_d = (7.3 + rng.uniform(-1.0, 4.0, band.shape)).astype(np.float32)
    ys, xs = np.mgrid[box]
    for d in (7.3, 7.55, 0.4, per_pixel_d):
        for line in (False, True):
            got = differences.at(d, line=line)
            assert got.dtype == np.float32 and got.shape == band.shape
            np.testing.assert_array_equal(
                got, _stacked_tiles(left, right, box, band, d, window_px, line))
            whole = _finish(_sampled_difference(left, right, ys, xs, d), window_px, line)
            if box[1].start >= 30:  # no window reaches the earlier frame's missing columns
                np.testing.assert_allclose(got[band], whole[band], rtol=0, atol=2e-3)
    # the belt matches at the travel, and not 2 px off it
    at_travel = float(np.median(differences.at(7.3)[band]))
    assert at_travel < 3 and float(np.median(differences.at(9.3)[band])) > 3 * at_travel
    assert np.any(differences.at(7.3)[band] >= _NO_DATA_DN / window_px) == (box[1].start == 0)


def test_many_samples_in_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """More box pixels than one sampling row holds (the rows of cv2.remap's image, the last
    padded): the same numbers."""
    rng = np.random.default_rng(3)
    left, right, band = _scene(rng)
    box = (slice(0, 90), slice(0, 160))
    want = _RimDifferences(left, right, box, band).at(7.55)
    monkeypatch.setattr(fg_mod, "_SAMPLE_ROW_PX", 37)
    differences = _RimDifferences(left, right, box, band)
    assert differences.xs.shape[0] > 10 and differences.xs.shape[1] == 37
    np.testing.assert_array_equal(differences.at(7.55), want)


def test_empty_band() -> None:
    rng = np.random.default_rng(1)
    left, right, _ = _scene(rng)
    box = (slice(0, 90), slice(0, 160))
    got = _RimDifferences(left, right, box, np.zeros((90, 160), bool)).at(7.3)
    assert got.shape == (90, 160) and np.all(got == _NO_DATA_DN)


@pytest.mark.parametrize("window_px", [3, 5])
def test_least_difference_is_the_least_of_the_steps(window_px: int) -> None:
    """The least difference over the searched disparities, taken on the tiles' own pixels
    and put back in the box once, equals the least of each step's whole box
    (:meth:`_RimDifferences.at`), for a short and the longest search, and with no band."""
    rng = np.random.default_rng(11)
    left, right, band = _scene(rng)
    box = (slice(5, 85), slice(0, 150))
    for above_px in (0.0, 2.3, 99.0):
        differences = _RimDifferences(left, right, box, band[box], window_px=window_px)
        top = min(max(above_px, fg_mod.RIM_STEP_PX), fg_mod.RIM_SEARCH_ABOVE_PX)
        want = np.full(band[box].shape, np.inf, np.float32)
        for step in np.arange(-fg_mod.RIM_SEARCH_BELOW_PX, top + 1e-6, fg_mod.RIM_STEP_PX):
            want = np.minimum(want, differences.at(7.3 + float(step)))
        got = fg_mod._least_difference(differences, 7.3, above_px)
        assert got.dtype == np.float32 and np.array_equal(got, want)
        assert (got == _NO_DATA_DN).any() and (got < 3).any()
    empty = _RimDifferences(left, right, box, np.zeros(band[box].shape, bool))
    assert np.all(fg_mod._least_difference(empty, 7.3, 2.0) == _NO_DATA_DN)
