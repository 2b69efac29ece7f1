"""Pixel locking (issue 13): the sub-pixel fit to the matching cost at SGM's winner.

The pairs are :func:`tests.helpers.stereo_pairs.synthetic_pair`'s (a cubic-spline texture
warped exactly), not the belt-like texture of ``benchmarks/subpixel_bias.py`` the fit was
chosen on.
"""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo import DenseMatcher, MatcherConfig, get_preset
from motionstereo.stereo.refine import box_subpixel_refine, subpixel_offset
from tests.helpers.stereo_pairs import synthetic_pair

FRACTIONS = (0.125, 0.25, 0.375, 0.625, 0.75, 0.875)


def _errors(cfg: MatcherConfig, a: float, b: float = 0.0) -> np.ndarray:
    left, right, gt = synthetic_pair(64, 160, a, b, seed=4)
    res = DenseMatcher(cfg).match(left, right, min_disparity=0, num_disparities=16)
    return (res.disparity_px - gt)[8:-8, 24:-8]


@pytest.mark.parametrize("fraction", FRACTIONS)
def test_unlocked_preset_recovers_fractional_shifts(fraction: float) -> None:
    """``motion-unlocked`` reads a plane shifted by ``4 + fraction`` px within 0.03 px on
    average (0.05 px RMS; measured: 0.005-0.013 and 0.021-0.027 px); the fit to the SGM
    costs (``motion``) misses by 0.07-0.2 px, towards 4 or 5."""
    new = _errors(get_preset("motion-unlocked"), 4.0 + fraction)
    old = _errors(get_preset("motion"), 4.0 + fraction)
    assert abs(new.mean()) < 0.03, f"bias {new.mean():+.3f} px"
    assert np.sqrt(np.mean(new**2)) < 0.05
    # the locking this guards against: the old fit's error points to the nearest whole pixel
    assert np.sign(fraction - 0.5) * old.mean() > 0.06


@pytest.mark.parametrize("slope", [0.012, 0.02])
def test_unlocked_preset_on_a_slanted_plane(slope: float) -> None:
    """A slanted plane (disparity 3.4 + slope x) within 0.03 px, RMS below 0.05 px (measured
    0.025-0.028; the SGM fit: 0.11 px)."""
    e = _errors(get_preset("motion-unlocked"), 3.4, slope)
    assert abs(e.mean()) < 0.03 and np.sqrt(np.mean(e**2)) < 0.05


def _reference(vol: np.ndarray, idx: np.ndarray, r: int, min_slope: float) -> np.ndarray:
    """The box fit pixel by pixel."""
    H, W, D = vol.shape
    out = np.zeros((H, W))
    for y in range(H):
        for x in range(W):
            k = idx[y, x]
            if not 0 < k < D - 1:
                continue
            ys, xs = slice(max(y - r, 0), y + r + 1), slice(max(x - r, 0), x + r + 1)
            c = [float(vol[ys, xs, k + j].astype(np.float64).sum()) for j in (-1, 0, 1)]
            n = vol[ys, xs, 0].size
            flat = max(c[0], c[2]) - c[1] < min_slope * n
            out[y, x] = np.nan if flat else subpixel_offset(*c, 2)
    return out


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
@pytest.mark.parametrize(("radius", "min_slope"), [(0, 0.0), (1, 0.0), (3, 0.0), (1, 1.5)])
def test_box_fit_equals_the_pixel_by_pixel_sums(dtype: type, radius: int, min_slope: float) -> None:
    """The rolling column sums, clipped at the border, beside steps of the winners: the
    same offsets as the sums taken one by one (NaN where the box's cost is flat, or higher
    at the winner than at both neighbours)."""
    rng = np.random.default_rng(radius)
    vol = rng.integers(0, 35, (30, 41, 7)).astype(dtype)
    idx = rng.integers(0, 7, (30, 41)).astype(np.int32)
    idx[:, :20] = 3
    idx[:15, :20] = 2
    idx[20:, 5:12] = 5  # a step of 2 inside the block of 3s
    out = box_subpixel_refine(vol, idx, radius=radius, min_slope=min_slope)
    assert out.dtype == np.float32 and out.shape == idx.shape
    ref = _reference(vol, idx, radius, min_slope)
    np.testing.assert_allclose(out, ref, atol=1e-6)
    assert np.isnan(ref).any() or min_slope == 0
    assert (out[(idx == 0) | (idx == 6)] == 0).all()


def test_box_fit_bad_input() -> None:
    vol = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(InputError, match="radius"):
        box_subpixel_refine(vol, np.zeros((4, 5), np.int32), radius=-1)
    with pytest.raises(InputError, match="index"):
        box_subpixel_refine(vol, np.zeros((4, 4), np.int32))
    with pytest.raises(InputError, match="subpixel_source"):
        MatcherConfig(subpixel_source="box")
    with pytest.raises(InputError, match="subpixel_radius"):
        MatcherConfig(subpixel_radius=-1)
