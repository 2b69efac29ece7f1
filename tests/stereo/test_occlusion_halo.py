"""The background beside an occluder: the occluded band and the matcher's halo beyond it.

A window matcher reads the background left of an occluded band through counterpart windows
that hold the occluder, so its disparity ramps up towards the occluder's, consistently in both
images (it passes the left-right check). :func:`occlusion_halo` turns that halo into
occlusion, and the fill gives the band and the halo the background behind them.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo import DenseMatcher
from motionstereo.stereo.refine import fill_invalid
from motionstereo.stereo.result import AMBIGUOUS, BORDER, MISMATCH, OCCLUDED
from motionstereo.stereo.validate import occlusion_halo
from tests.helpers.stereo_pairs import sample, texture

BOX_D_PX = 14  # the occluder's disparity; the background's is 0


def _occluder_pair(h: int = 64, w: int = 160, x0: int = 80, x1: int = 130):
    """A box at disparity BOX_D_PX over columns ``[x0, x1)`` of the left image, in front of a
    background at disparity 0, each with its own texture; exact occlusion geometry: the right
    image sees the box at ``x - BOX_D_PX`` and the background where the box is not."""
    back, front = texture(h, w + 64, seed=3), texture(h, w + 64, seed=8)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    box_left = (xs >= x0) & (xs < x1)
    left = np.where(box_left, sample(front, xs + 32, ys), sample(back, xs + 32, ys))
    box_right = (xs >= x0 - BOX_D_PX) & (xs < x1 - BOX_D_PX)
    right = np.where(box_right, sample(front, xs + BOX_D_PX + 32, ys), sample(back, xs + 32, ys))
    truth = np.where(box_left, np.float32(BOX_D_PX), np.float32(0.0))
    return left.astype(np.uint8), right.astype(np.uint8), truth


def _row(values: list[float]) -> np.ndarray:
    return np.array([values], np.float32)


def test_the_halo_left_of_an_occluded_run_becomes_occlusion() -> None:
    # left: background 0, a ramp (x 4-6) that passed the check, a mismatch (7), the occluded
    # run (8-10), the occluder (11-14) at 6 px; right: the occluder at x - 6 = 5..8
    dl = _row([0, 0, 0, 0, 0.4, 1.2, 2.0, 3.0, 0, 0, 0, 6, 6, 6, 6])
    dr = _row([0, 0, 0, 0, 0, 6, 6, 6, 6, 0, 0, 0, 0, 0, 0])
    flags = np.zeros(dl.shape, np.uint16)
    flags[0, 7] = MISMATCH | AMBIGUOUS
    flags[0, 8:11] = OCCLUDED
    before = flags.copy()
    added = occlusion_halo(flags, dl, dr, half_width_px=2, tolerance=1.0)
    occluded = (flags[0] & OCCLUDED) != 0
    # 3-6: their counterpart windows (x - d +/- 2) reach right pixels 5-8, nearer by 6 px;
    # 2's does not (0..4), and the walk stops there; the mismatch becomes occluded, its
    # MISMATCH and AMBIGUOUS bits cleared
    assert occluded.tolist() == [False] * 3 + [True] * 8 + [False] * 4
    assert added == 5
    assert flags[0, 7] == OCCLUDED
    # nothing happens right of the run (the occluder) or with the halo off
    assert (flags[0, 11:] == 0).all()
    off = before.copy()
    assert occlusion_halo(off, dl, dr, half_width_px=0) == 0
    np.testing.assert_array_equal(off, before)


def test_short_and_border_runs_have_no_halo_and_bad_input_is_refused() -> None:
    dl = _row([0, 0, 0, 3, 3, 3, 3])
    dr = _row([3, 3, 3, 3, 3, 3, 3])
    flags = np.zeros(dl.shape, np.uint16)
    flags[0, 3:6] = OCCLUDED | BORDER
    assert occlusion_halo(flags, dl, dr, half_width_px=3) == 0
    # a run of 2 (< 2 * tolerance + 1) is the check's scatter on a steep slope: no halo
    flags[0, 3:6] = 0
    flags[0, 3:5] = OCCLUDED
    assert occlusion_halo(flags, dl, dr, half_width_px=3, tolerance=1.0) == 0
    with pytest.raises(InputError, match="uint16"):
        occlusion_halo(flags.astype(np.int32), dl, dr, half_width_px=3)
    with pytest.raises(InputError, match="shape"):
        occlusion_halo(flags, dl[:, :4], dr, half_width_px=3)
    with pytest.raises(InputError, match="half_width_px"):
        occlusion_halo(flags, dl, dr, half_width_px=-1)


def test_an_occluded_band_takes_a_robust_background() -> None:
    # the nearest reliable pixel left of the band is an outlier (2.5); the median of the five
    # nearest is the background (0.1); right of the band is the occluder (9)
    d = _row([0.1, 0.0, 0.2, 0.1, 0.1, 2.5, 0, 0, 0, 9, 9, 9])
    reliable = np.ones(d.shape, bool)
    reliable[0, 6:9] = False
    occluded = ~reliable
    none = np.zeros(d.shape, bool)
    out = fill_invalid(d, reliable, mismatch=none, occluded=occluded)
    np.testing.assert_allclose(out[0, 6:9], 0.1)
    nearest = fill_invalid(d, reliable, mismatch=none, occluded=occluded, background_samples=1)
    np.testing.assert_allclose(nearest[0, 6:9], 2.5)
    with pytest.raises(InputError, match="background_samples"):
        fill_invalid(d, reliable, mismatch=none, occluded=occluded, background_samples=0)


def test_the_background_beside_a_box_reads_as_background() -> None:
    """Matched with the ``motion`` preset (images blurred by 0.8 px and given 3 DN of noise,
    as a camera would): the background over three occlusion widths left of the box reads
    within 0.25 px of 0 (the exact truth) in 99 % of its pixels, and the box keeps its
    disparity; without the halo 7 % of that background ramps up towards the box (measured:
    0.8 % and 6.8 %)."""
    left, right, truth = _occluder_pair()
    rng = np.random.default_rng(1)
    left, right = (
        np.clip(cv2.GaussianBlur(im.astype(np.float32), (0, 0), 0.8)
                + rng.normal(0.0, 3.0, im.shape), 0, 255).astype(np.uint8)
        for im in (left, right))
    band = np.zeros(truth.shape, bool)
    band[:, 80 - 3 * BOX_D_PX:78] = True  # the box's own edge pixel fattens by one: not here
    box = truth > 0
    box[:, 80:84] = False

    def wrong(halo_px: int | None) -> tuple[float, float]:
        matcher = DenseMatcher("motion")
        matcher.config = matcher.config.replace(occlusion_halo_px=halo_px)
        d = matcher.match(left, right, min_disparity=-2, num_disparities=24).disparity_px
        return (float(np.mean(~(np.abs(d[band]) <= 0.25))),
                float(np.mean(~(np.abs(d[box] - BOX_D_PX) <= 0.5))))

    band_wrong, box_wrong = wrong(None)
    assert band_wrong < 0.02
    assert box_wrong < 0.02
    no_halo_band, _ = wrong(0)
    assert no_halo_band > 0.04
