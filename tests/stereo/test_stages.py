"""Each stage on its own: known answers on tiny inputs, and clear errors on bad input."""

from __future__ import annotations

import numpy as np
import pytest

from motionstereo.errors import InputError
from motionstereo.stereo import match
from motionstereo.stereo.aggregate import cross_aggregate, cross_arms
from motionstereo.stereo.cost import available_costs, make_cost
from motionstereo.stereo.cost.census import census_transform, hamming_volume
from motionstereo.stereo.disparity import right_disparity, winner_takes_all
from motionstereo.stereo.refine import (
    bilateral_filter,
    fill_invalid,
    gradient_subpixel,
    median_filter,
    subpixel_offset,
    subpixel_refine,
)
from motionstereo.stereo.result import MISMATCH, OCCLUDED, DisparityResult
from motionstereo.stereo.sgm import sgm, sgm_wta
from motionstereo.stereo.validate import left_right_check
from tests.helpers.stereo_pairs import synthetic_pair

RNG = np.random.default_rng(42)
IMG = RNG.integers(0, 256, (24, 40), dtype=np.uint8)
IMG3 = RNG.integers(0, 256, (24, 40, 3), dtype=np.uint8)


def test_costs_registered() -> None:
    assert {"census", "adcensus"} <= set(available_costs())


def test_census_matches_brute_force() -> None:
    bits = census_transform(IMG, window=(5, 3))
    y, x = 10, 17
    expected = 0
    for dy in (-1, 0, 1):
        for dx in range(-2, 3):
            if dx == 0 and dy == 0:
                continue
            expected = (expected << 1) | int(IMG[y + dy, x + dx] < IMG[y, x])
    assert int(bits[y, x]) == expected


@pytest.mark.parametrize("window", [(3, 3), (7, 5), (9, 7), (1, 3), (11, 5)])
def test_census_whole_image_equals_brute_force(window: tuple[int, int]) -> None:
    wx, wy = window
    bits = census_transform(IMG, window=window)
    padded = np.pad(IMG, ((wy // 2,), (wx // 2,)), mode="edge").astype(np.int32)
    h, w = IMG.shape
    expected = np.zeros((h, w), np.uint64)
    for dy in range(wy):
        for dx in range(wx):
            if (dy, dx) != (wy // 2, wx // 2):
                darker = padded[dy : dy + h, dx : dx + w] < IMG
                expected = (expected << np.uint64(1)) | darker.astype(np.uint64)
    np.testing.assert_array_equal(bits, expected)


def test_hamming_volume_convention_and_invalid() -> None:
    cost = make_cost("census", window=(5, 5))
    lf, rf = cost.features(IMG), cost.features(np.roll(IMG, -3, axis=1))
    vol = cost.volume(lf, rf, 1, 5)
    assert vol.shape == (24, 40, 5) and vol.dtype == np.uint8
    # cost[y, x, k] compares left x with right x - (1 + k); k = 2 -> disparity 3 is exact
    # except where np.roll wrapped the image or the window clamps
    assert (vol[:, 6:30, 2] == 0).all()
    assert (vol[:, 0, :] == cost.invalid_cost).all()  # x - d < 0 for every d >= 1
    assert (vol[:, 3, 3:] == cost.invalid_cost).all() and (vol[:, 3, :3] < 64).all()
    popc = bin(int(lf[5, 10]) ^ int(rf[5, 8])).count("1")
    assert vol[5, 10, 1] == popc


@pytest.mark.parametrize("min_d", [-50, -41, -3, 0, 5, 39, 40, 100])
@pytest.mark.parametrize("num_d", [1, 7, 36, 90])
def test_hamming_volume_equals_brute_force_for_any_range(min_d: int, num_d: int) -> None:
    rng = np.random.default_rng(min_d + 1000 * num_d)
    lf, rf = (rng.integers(0, 2**62, (3, 40), dtype=np.uint64) for _ in range(2))
    vol = hamming_volume(lf, rf, min_d, num_d, invalid_cost=77)
    expected = np.full((3, 40, num_d), 77, np.uint8)
    for x in range(40):
        for k in range(num_d):
            xr = x - (min_d + k)
            if 0 <= xr < 40:
                expected[:, x, k] = [bin(int(a) ^ int(b)).count("1")
                                     for a, b in zip(lf[:, x], rf[:, xr], strict=True)]
    np.testing.assert_array_equal(vol, expected)


def test_adcensus_volume_range_and_zero_at_truth() -> None:
    cost = make_cost("adcensus")
    vol = cost.volume(cost.features(IMG3), cost.features(np.roll(IMG3, -2, axis=1)), 0, 4)
    assert vol.dtype == np.float32 and vol.min() >= 0 and vol.max() <= 2.0
    assert np.allclose(vol[:, 8:30, 2], 0.0)
    assert (vol[:, 1, 2:] == 2.0).all()


def test_cross_arms_follow_colour_limits() -> None:
    img = np.zeros((10, 60), np.uint8)
    img[:, 30:] = 200  # a strong edge at x = 30
    arms = cross_arms(img, L1=34, L2=17, tau1=20, tau2=6)
    assert arms.shape == (4, 10, 60) and arms.dtype == np.int16
    assert arms[1, 5, 25] == 4  # right arm stops before the edge
    assert arms[0, 5, 35] == 5  # left arm stops at the edge
    assert arms[0, 5, 29] == 29  # inside a flat region, up to the image border
    assert arms[2, 5, 10] == 5 and arms[3, 5, 10] == 4


def test_cross_aggregate_is_regional_mean() -> None:
    vol = RNG.random((10, 60, 3)).astype(np.float32)
    img = np.zeros((10, 60), np.uint8)
    img[:, 30:] = 200
    out = cross_aggregate(vol, img, iterations=1)
    # on a flat half, the two-pass mean over the full half (arms limited by L1=34 anyway)
    np.testing.assert_allclose(out[4, 10], vol[:, :30].mean(axis=(0, 1)), rtol=1e-5)
    assert out.shape == vol.shape and out.dtype == np.float32


def test_sgm_smooths_and_fused_equals_separate() -> None:
    left, right, _ = synthetic_pair(40, 80, 5.0, 0.0)
    cost = make_cost("census")
    vol = cost.volume(cost.features(left), cost.features(right), 0, 12)
    for paths in (4, 8):
        S = sgm(vol, left, paths=paths, P1=10, P2=120, gamma=10)
        assert S.shape == vol.shape and S.dtype == np.float32
        w = winner_takes_all(S, 0, uniqueness=0.05, subpixel="equiangular", with_right=True)
        S2, w2 = sgm_wta(
            vol,
            left,
            0,
            paths=paths,
            P1=10,
            P2=120,
            gamma=10,
            uniqueness=0.05,
            subpixel="equiangular",
            with_right=True,
        )
        np.testing.assert_array_equal(S, S2)
        np.testing.assert_array_equal(w.disparity_px, w2.disparity_px)
        np.testing.assert_array_equal(w.right_disparity_px, w2.right_disparity_px)
        assert np.mean(w.index[4:-4, 16:-4] == 5) > 0.99
    # one path of constant cost: SGM adds nothing but the sum of the paths
    flat = np.ones((5, 6, 3), np.uint8)
    np.testing.assert_allclose(sgm(flat, IMG[:5, :6], paths=4, P1=1, P2=2), 4.0)


def test_wta_uniqueness_subpixel_and_right() -> None:
    vol = np.full((1, 6, 5), 10.0, np.float32)
    vol[0, :, 2] = 1.0
    vol[0, :, 1] = 2.0
    vol[0, :, 3] = 4.0
    vol[0, 5, 4] = 1.05  # pixel 5 has a near-equal competitor 2 indices away
    w = winner_takes_all(vol, 3, uniqueness=0.1, subpixel="parabola", with_right=True)
    assert (w.index == 2).all()
    np.testing.assert_allclose(w.disparity_px[0, 0], 3 + 2 + 0.5 * (2 - 4) / (2 - 2 + 4))
    assert w.unique[0, :5].all() and not w.unique[0, 5]
    # a V through (d-1, d, d+1) = (1.3, 0.3, 0.7) has its apex at +0.3
    assert abs(subpixel_offset(1.3, 0.3, 0.7, 2) - 0.3) < 1e-9
    assert abs(subpixel_offset(1.3, 0.3, 0.7, 1) - 0.5 * 0.6 / 1.4) < 1e-9
    r = right_disparity(vol, 3)
    np.testing.assert_array_equal(r, w.right_disparity_px)
    assert np.isnan(r[0, 3:]).all()  # xr + 3 + k >= 6 for every k
    off = subpixel_refine(vol, w.index, mode="equiangular")
    assert off.shape == (1, 6) and np.abs(off).max() <= 0.5


def test_lr_check_occlusion_vs_mismatch() -> None:
    dl = np.array([[2, 2, 2, 2, 2, 2, 2, 2]], np.float32)
    dr = np.array([[2, 2, 2, 2, 2, 2, 2, 2]], np.float32)
    dl[0, 5] = 4  # maps to xr = 1 (dR = 2): inconsistent, but d = 2 is consistent: mismatch
    dr[0, 4] = 5  # right pixel 4 claims disparity 5: left pixel 6 with d = 2 fails
    flags = left_right_check(dl, dr, min_disparity=0, num_disparities=6, tolerance=0.5)
    assert flags[0, 5] == MISMATCH
    assert flags[0, 2] == 0 and flags[0, 3] == 0
    assert flags[0, 0] & OCCLUDED  # x - d < 0
    # pixel 6: d = 2 -> xr = 4 with dR = 5; dR(6 - d') != d' for every d' in 0..5 (only
    # dR(4) = 5 differs from 2, and 6 - 5 = 1 has dR = 2): no right pixel maps back: occluded
    assert flags[0, 6] == OCCLUDED


def test_fill_mismatch_median_and_occlusion_background() -> None:
    d = np.full((9, 9), 5.0, np.float32)
    d[:, 6:] = 9.0
    reliable = np.ones((9, 9), bool)
    reliable[4, 4] = False
    reliable[2, 5] = False
    mism = ~reliable & (np.arange(9)[None, :] == 4)
    occ = ~reliable & ~mism
    out = fill_invalid(np.where(reliable, d, np.nan), reliable, mismatch=mism, occluded=occ)
    assert out[4, 4] == 5.0  # median of 16 rays, mostly 5
    assert out[2, 5] == 5.0  # background (smaller) of the row neighbours 5 and 9


def test_median_and_bilateral_filters() -> None:
    d = np.full((12, 12), 4.0, np.float32)
    d[6, 6] = 40.0
    assert median_filter(d, size=5)[6, 6] == 4.0
    d[3, 3] = np.nan
    m = median_filter(d, size=3)
    assert np.isnan(m[3, 3]) and m[6, 6] == 4.0
    ramp = np.tile(np.arange(12, dtype=np.float32), (12, 1))
    guide = np.zeros((12, 12), np.uint8)
    guide[:, 6:] = 255
    b = bilateral_filter(ramp, guide, radius=3, sigma_space=2, sigma_colour=5, sigma_disparity=0)
    assert b[5, 5] < 5.0 and b[5, 6] > 6.0  # no averaging across the image edge


def test_gradient_subpixel_removes_bias() -> None:
    left, right, gt = synthetic_pair(40, 100, 7.35, 0.0)
    start = np.full(gt.shape, 7.0, np.float32)
    out = gradient_subpixel(start, left, right, radius=2, iterations=4)
    assert np.abs(out - gt)[5:-5, 20:-5].mean() < 0.05


def test_result_validates_arrays() -> None:
    z = np.zeros((3, 4), np.float32)
    DisparityResult(z, z, np.zeros((3, 4), np.uint16))
    with pytest.raises(InputError, match="validity"):
        DisparityResult(z, z, np.zeros((3, 4), np.int64))
    with pytest.raises(InputError, match="shape"):
        DisparityResult(z, z[:2], np.zeros((3, 4), np.uint16))


# ---------------------------------------------------------------- bad input, every stage
BAD_IMAGE_CALLS = {
    "census": lambda im: census_transform(im),
    "adcensus": lambda im: make_cost("adcensus").features(im),
    "arms": lambda im: cross_arms(im),
    "match-left": lambda im: match(im, IMG, min_disparity=0, num_disparities=8),
}


@pytest.mark.parametrize("name", sorted(BAD_IMAGE_CALLS))
@pytest.mark.parametrize(
    ("bad", "msg"),
    [
        (IMG.astype(np.float32), "uint8"),
        (IMG.astype(np.uint16), "uint8"),
        (np.zeros((4, 5, 2), np.uint8), "HxW"),
        (np.zeros((0, 5), np.uint8), "empty"),
        ([[1, 2]], "numpy array"),
    ],
)
def test_image_checks(name: str, bad: object, msg: str) -> None:
    with pytest.raises(InputError, match=msg):
        BAD_IMAGE_CALLS[name](bad)


def test_pair_and_range_checks() -> None:
    with pytest.raises(InputError, match="differ in size"):
        match(IMG, IMG[:, :-1], min_disparity=0, num_disparities=8)
    with pytest.raises(InputError, match="differ in size"):
        match(IMG, IMG3, min_disparity=0, num_disparities=8)
    with pytest.raises(InputError, match="empty disparity range"):
        match(IMG, IMG, min_disparity=0, num_disparities=0)
    with pytest.raises(InputError, match="integer"):
        match(IMG, IMG, min_disparity=0.5, num_disparities=8)
    lb, rb = census_transform(IMG), census_transform(IMG[:, :-2])
    with pytest.raises(InputError, match="differ in size"):
        hamming_volume(lb, rb, 0, 4)
    with pytest.raises(InputError, match="empty disparity range"):
        hamming_volume(lb, lb, 0, 0)
    with pytest.raises(InputError, match="uint64"):
        hamming_volume(lb.astype(np.int64), lb, 0, 4)
    cost = make_cost("adcensus")
    with pytest.raises(InputError, match="differ in size"):
        cost.volume(cost.features(IMG3), cost.features(IMG3[:-1]), 0, 4)
    with pytest.raises(InputError, match="odd"):
        make_cost("census", window=(4, 3))
    with pytest.raises(InputError, match="more than 64"):
        make_cost("census", window=(9, 9))


def test_volume_stage_checks() -> None:
    vol = np.zeros((24, 40, 4), np.float32)
    with pytest.raises(InputError, match=r"\(H, W, D\)"):
        sgm(vol[..., 0], IMG)
    with pytest.raises(InputError, match="empty"):
        sgm(vol[..., :0], IMG)
    with pytest.raises(InputError, match="differ in size"):
        sgm(vol[:-1], IMG)
    with pytest.raises(InputError, match=r"float64|uint8/uint16"):
        sgm(vol.astype(np.float64), IMG)
    with pytest.raises(InputError, match="paths"):
        sgm(vol, IMG, paths=3)
    with pytest.raises(InputError, match="P1 <= P2"):
        sgm(vol, IMG, P1=10, P2=5)
    with pytest.raises(InputError, match="differ in size"):
        cross_aggregate(vol[:, :-1], IMG)
    with pytest.raises(InputError, match="iterations"):
        cross_aggregate(vol, IMG, iterations=0)
    with pytest.raises(InputError, match="empty"):
        winner_takes_all(vol[..., :0], 0)
    with pytest.raises(InputError, match="uniqueness"):
        winner_takes_all(vol, 0, uniqueness=-1)
    with pytest.raises(InputError, match="sub-pixel mode"):
        winner_takes_all(vol, 0, subpixel="spline")
    with pytest.raises(InputError, match="shape"):
        subpixel_refine(vol, np.zeros((3, 3), np.int32))


def test_map_stage_checks() -> None:
    d = np.zeros((24, 40), np.float32)
    with pytest.raises(InputError, match="differ in size"):
        left_right_check(d, d[:, :-1], min_disparity=0, num_disparities=4)
    with pytest.raises(InputError, match="empty disparity range"):
        left_right_check(d, d, min_disparity=0, num_disparities=0)
    with pytest.raises(InputError, match="tolerance"):
        left_right_check(d, d, min_disparity=0, num_disparities=4, tolerance=-1)
    ok = np.ones((24, 40), bool)
    with pytest.raises(InputError, match="mismatch mask"):
        fill_invalid(d, ok, mismatch=ok[:-1], occluded=ok)
    with pytest.raises(InputError, match="bool"):
        fill_invalid(d, ok.astype(np.uint8), mismatch=ok, occluded=ok)
    with pytest.raises(InputError, match="odd"):
        median_filter(d, size=4)
    with pytest.raises(InputError, match="differ in size"):
        bilateral_filter(d[:, :-1], IMG)
    with pytest.raises(InputError, match="differ in size"):
        gradient_subpixel(d, IMG, IMG[:, :-1])
    with pytest.raises(InputError, match="shape"):
        gradient_subpixel(d[:-1], IMG, IMG)


def _sgm_reference(
    C: np.ndarray, gray: np.ndarray, paths: int, P1: float, P2: float, gamma: float
) -> np.ndarray:
    """Plain-Python SGM (Hirschmüller's recursion path by path), for tiny volumes."""
    H, W, D = C.shape
    dirs = [(1, 0), (-1, 0), (0, 1), (0, -1)]
    if paths == 8:
        dirs += [(1, 1), (-1, -1), (-1, 1), (1, -1)]
    S = np.zeros((H, W, D))
    for dx, dy in dirs:
        L = np.zeros((H, W, D))
        ys = range(H) if dy >= 0 else range(H - 1, -1, -1)
        xs = list(range(W)) if dx >= 0 else list(range(W - 1, -1, -1))
        for y in ys:
            for x in xs:
                yp, xp = y - dy, x - dx
                if not (0 <= yp < H and 0 <= xp < W):
                    L[y, x] = C[y, x]
                    continue
                prev = L[yp, xp]
                p2 = P2
                di = abs(int(gray[y, x]) - int(gray[yp, xp]))
                if gamma > 0 and di > gamma:
                    p2 = max(P1, P2 * gamma / di)
                for d in range(D):
                    best = prev[d]
                    if d > 0:
                        best = min(best, prev[d - 1] + P1)
                    if d < D - 1:
                        best = min(best, prev[d + 1] + P1)
                    best = min(best, prev.min() + p2)
                    L[y, x, d] = C[y, x, d] + best - prev.min()
        S += L
    return S


@pytest.mark.slow
@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("gamma", [0.0, 12.0])
def test_sgm_equals_reference(paths: int, gamma: float) -> None:
    rng = np.random.default_rng(paths + int(gamma))
    C = rng.integers(0, 40, (7, 9, 6)).astype(np.uint8)
    gray = rng.integers(0, 256, (7, 9)).astype(np.uint8)
    S = sgm(C, gray, paths=paths, P1=3.0, P2=25.0, gamma=gamma)
    np.testing.assert_allclose(S, _sgm_reference(C, gray, paths, 3.0, 25.0, gamma), rtol=1e-5)


@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("subpixel", ["equiangular", "parabola", "none"])
def test_integer_sgm_wta_equals_float_kernels(paths: int, subpixel: str) -> None:
    """The int16/uint16 kernels (uint8 costs, integer penalties) give exactly the float32
    kernels' sums and winners, right-image winners (taken along the diagonals of the sums)
    included, over random sizes, ranges and uniqueness ratios."""
    rng = np.random.default_rng(7 + paths + len(subpixel))
    for trial in range(12):
        H, W, D = int(rng.integers(1, 20)), int(rng.integers(1, 45)), int(rng.integers(1, 40))
        vol = rng.integers(0, 40, (H, W, D)).astype(np.uint8)
        vol[:, :, rng.integers(0, D)] = vol[:, :, 0]  # ties between disparities
        img = rng.integers(0, 256, (H, W)).astype(np.uint8)
        min_d = int(rng.integers(-12, 12))
        kw = dict(paths=paths, P1=7.0, P2=30.0, uniqueness=[0.0, 0.1][trial % 2])
        Sf, wf = sgm_wta(vol.astype(np.float32), img, min_d, subpixel=subpixel, **kw)
        Si, wi = sgm_wta(vol, img, min_d, subpixel=subpixel, **kw)
        assert Si.dtype == np.uint16 and Sf.dtype == np.float32
        np.testing.assert_array_equal(Si, Sf)
        for name in ("disparity_px", "index", "margin", "unique", "right_disparity_px"):
            np.testing.assert_array_equal(getattr(wi, name), getattr(wf, name), err_msg=name)
        # the separate stages on the sums agree too (right winners: second pass on S)
        w2 = winner_takes_all(Sf, min_d, uniqueness=kw["uniqueness"], subpixel=subpixel)
        np.testing.assert_array_equal(wi.disparity_px, w2.disparity_px)
        np.testing.assert_array_equal(wi.right_disparity_px, right_disparity(Sf, min_d))
        np.testing.assert_array_equal(sgm(vol, img, paths=paths, P1=7, P2=30), Sf)
        if D <= 2:  # no competitor 2 indices away: margin 1 and unique
            assert (wi.margin == 1.0).all() and wi.unique.all()


@pytest.mark.slow
def test_integer_sgm_workspace_and_fallbacks() -> None:
    rng = np.random.default_rng(3)
    vol = rng.integers(0, 30, (9, 30, 8)).astype(np.uint8)
    img = rng.integers(0, 256, (9, 30)).astype(np.uint8)
    S, w = sgm_wta(vol, img, 0, paths=4, P1=5, P2=40)
    ws = np.zeros(vol.shape, np.uint16)
    S2, w2 = sgm_wta(vol, img, 0, paths=4, P1=5, P2=40, keep_volume=False, workspace=ws)
    assert S2 is None and ws.any()  # the first sweep's sums went into the workspace
    np.testing.assert_array_equal(w.disparity_px, w2.disparity_px)
    S3, _ = sgm_wta(vol, img, 0, paths=4, P1=5, P2=40, workspace=ws)
    assert S3 is ws and np.array_equal(S3, S)
    # non-integer penalties, adaptive P2 and float costs take the float32 kernels
    for kw in ({"P1": 5.5, "P2": 40.0}, {"P1": 5.0, "P2": 40.0, "gamma": 8.0}):
        Sf, _ = sgm_wta(vol, img, 0, paths=4, **kw)
        assert Sf.dtype == np.float32
        np.testing.assert_allclose(
            Sf, sgm_wta(vol.astype(np.float32), img, 0, paths=4, **kw)[0], rtol=0
        )
    # uint16 costs too large for uint16 sums fall back as well
    big = (vol.astype(np.uint16) * 2000).astype(np.uint16)
    assert sgm_wta(big, img, 0, paths=4, P1=5, P2=40)[0].dtype == np.float32


def test_wta_without_competitor_has_margin_one() -> None:
    """With 2 disparities nothing is 2 indices away: margin 1, unique (every kernel; the
    float32 one once gave NaN here, comparing to inf under fastmath)."""
    vol = np.random.default_rng(0).integers(0, 9, (4, 7, 2)).astype(np.uint8)
    for v in (vol, vol.astype(np.float32)):
        _, w = sgm_wta(v, IMG[:4, :7], 0, paths=4, P1=2, P2=9)
        assert (w.margin == 1.0).all() and w.unique.all()
        w = winner_takes_all(v, 0)
        assert (w.margin == 1.0).all() and w.unique.all()


def test_specialised_4path_sweeps_equal_general_sweep() -> None:
    """The 4-path integer sweeps with the direction fixed in the code equal the general
    integer sweep (runtime direction) on sums, winners and right winners: also where their
    path costs are padded to whole vectors (20 and 35 disparities, as the pipeline's coarse
    and full matches; 7 and 13), not padded (3: the padding would exceed a pixel's next
    neighbour), and one column or row wide."""
    from motionstereo.stereo import sgm as sgm_module
    from motionstereo.stereo.disparity import _wta_buffers

    rng = np.random.default_rng(11)
    for H, W, D, min_d in ((1, 1, 1, 0), (5, 17, 7, -3), (13, 40, 32, 2), (6, 9, 40, -20),
                           (7, 23, 20, -4), (4, 11, 35, 3), (1, 6, 3, 0), (5, 1, 13, 0),
                           (1, 9, 20, 1), (3, 2, 13, -2)):
        vol = rng.integers(0, 50, (H, W, D)).astype(np.uint8)
        outs, sums = [], []
        for special in (False, True):
            S = np.zeros(vol.shape, np.uint16)
            out = _wta_buffers(H, W, D)
            args = (min_d, 0.05, 2, True, out)
            if special:
                sgm_module._isweep4_first(vol, 6, 45, S)
                sgm_module._isweep4_last(vol, 6, 45, S, True, *args)
            else:
                sgm_module._isweep(vol, 6, 45, 1, False, S, False, False, *args)
                sgm_module._isweep(vol, 6, 45, -1, False, S, True, True, *args)
            outs.append(out[:5])
            sums.append(S)
        np.testing.assert_array_equal(sums[0], sums[1])
        for a, b in zip(*outs, strict=True):
            np.testing.assert_array_equal(a, b)
